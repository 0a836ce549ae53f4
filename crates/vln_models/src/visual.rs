//! Pixel-wise visual-language encoders behind the [`VisualEncoder`] trait: a camera frame in, a
//! feature image of C channels (L2-normalised per pixel, in the text embeddings' space) out, at the
//! encoder's own resolution (the mapper samples it per depth pixel).
//!
//! - [`OnnxVisualEncoder`]: the LSeg-style ONNX encoder of the contract. The frame is fitted to the
//!   model's input ([`Preprocess`]: resized, letterboxed, or VLMaps' sliding windows; bilinear on
//!   the 8-bit image as VLMaps' cv2 resize does), normalised as LSeg: `(x / 255 - 0.5) / 0.5` per
//!   channel (mean and std configurable), and the features come back with the [`FeatureGrid`] that
//!   places them exactly over the frame.
//! - [`GroundTruthSemanticEncoder`]: for the simulator only. It turns the simulator's object-id image
//!   into the text embeddings of the objects' labels, measuring the rest of the system without a
//!   vision-language model's errors (the ground-truth-semantics ablation of the literature).

use std::collections::BTreeMap;
use std::path::PathBuf;

use image::{imageops, ImageBuffer, Rgb};
use ort::session::Session;
use ort::value::TensorRef;
use serde::{Deserialize, Serialize};

use vln_core::FeatureGrid;

use crate::contract::{ModelContract, ModelKind};
use crate::runtime::{open_session, RuntimeOptions};
use crate::text::TextEncoder;
use crate::ModelError;

/// A camera frame handed to an encoder.
#[derive(Debug, Clone, Copy)]
pub struct CameraFrame<'a> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGB, 8 bits per channel, row-major, `width * height * 3` bytes.
    pub rgb: &'a [u8],
    /// The simulator's per-pixel object ids (`width * height`), when it provides them.
    pub object_ids: Option<&'a [u32]>,
}

impl CameraFrame<'_> {
    fn check_rgb(&self) -> Result<(), ModelError> {
        let expected = self.width as usize * self.height as usize * 3;
        if self.width == 0 || self.height == 0 || self.rgb.len() != expected {
            return Err(ModelError::InvalidInput(format!(
                "rgb frame {}x{} holds {} bytes, expected {expected}",
                self.width,
                self.height,
                self.rgb.len()
            )));
        }
        Ok(())
    }
}

/// A C x h x w feature image (channel-major, as the model returns it).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureImage {
    /// Channels C.
    pub c: usize,
    /// Rows h.
    pub h: usize,
    /// Columns w.
    pub w: usize,
    /// `c * h * w` values, index `(channel * h + y) * w + x`.
    pub data: Vec<f32>,
    /// Where the features lie over the camera frame; `None`: stretched over all of it.
    pub grid: Option<FeatureGrid>,
}

impl FeatureImage {
    /// A feature image whose size matches its data.
    pub fn new(c: usize, h: usize, w: usize, data: Vec<f32>) -> Result<Self, ModelError> {
        if c == 0 || h == 0 || w == 0 || data.len() != c * h * w {
            return Err(ModelError::InvalidInput(format!(
                "feature image {c}x{h}x{w} holds {} values",
                data.len()
            )));
        }
        Ok(Self { c, h, w, data, grid: None })
    }

    /// One value; `None` outside the image.
    pub fn get(&self, channel: usize, y: usize, x: usize) -> Option<f32> {
        if channel >= self.c || y >= self.h || x >= self.w {
            return None;
        }
        self.data.get((channel * self.h + y) * self.w + x).copied()
    }

    /// The C-vector of pixel (x, y), copied into `out` (length C); false outside the image.
    pub fn pixel_into(&self, x: usize, y: usize, out: &mut [f32]) -> bool {
        if x >= self.w || y >= self.h || out.len() != self.c {
            return false;
        }
        let plane = self.h * self.w;
        let offset = y * self.w + x;
        for (channel, value) in out.iter_mut().enumerate() {
            *value = self.data[channel * plane + offset];
        }
        true
    }
}

/// Camera frame -> per-pixel visual-language features.
pub trait VisualEncoder: Send {
    /// Feature dimension C (equal to the text encoder's embedding dimension).
    fn feature_dim(&self) -> usize;
    /// Encodes one frame.
    fn encode(&mut self, frame: &CameraFrame<'_>) -> Result<FeatureImage, ModelError>;
    /// Takes back a feature image once it is fused, so that the next frame's features reuse its
    /// memory (LSeg's 512 x 240 x 240 features are 118 MB: fresh pages every frame cost more than
    /// fusing them). Encoders that do not pool drop it.
    fn recycle(&mut self, features: FeatureImage) {
        drop(features);
    }
}

/// How a camera frame is fitted to the encoder's input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preprocess {
    /// Resize to the input size, squashing the frame when the aspects differ (cheapest; the
    /// features are placed back exactly, but objects look thinner to the model).
    Resize,
    /// Resize to fit inside the input keeping the aspect, centred, the rest padded with black.
    Letterbox,
    /// VLMaps' sliding windows: resize the frame so its long side is `windows.long_side_px`, pad
    /// it (right and bottom, black) to at least the input size, run the model on input-sized
    /// windows `windows.stride_px` apart, and average the overlaps (then L2-normalise again).
    Windows,
}

/// The sliding windows of [`Preprocess::Windows`] (VLMaps' `lseg_utils.py`: base size 520,
/// stride 320 with LSeg's 480 x 480 crop).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindowsConfig {
    /// The frame's long side after resizing, pixels.
    pub long_side_px: u32,
    /// Distance between window origins, pixels (the last window is moved back to end at the edge).
    pub stride_px: u32,
}

impl Default for WindowsConfig {
    fn default() -> Self {
        Self { long_side_px: 520, stride_px: 320 }
    }
}

/// Config of the LSeg-style ONNX visual encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LsegEncoderConfig {
    /// The encoder in the contract's form (`models/export_lseg.py`).
    pub model_path: PathBuf,
    /// Model input size [width, height] for a model whose H and W are dynamic; must equal them
    /// when they are fixed. None: the model's fixed size, or for a dynamic model the frame's own.
    pub input_size: Option<[u32; 2]>,
    /// How a frame is fitted to the input.
    pub preprocess: Preprocess,
    /// The windows of `preprocess: windows`.
    pub windows: WindowsConfig,
    /// Per-channel mean after scaling to 0..1 (LSeg: 0.5).
    pub mean: [f32; 3],
    /// Per-channel standard deviation (LSeg: 0.5).
    pub std: [f32; 3],
    /// Session options.
    pub runtime: RuntimeOptions,
}

impl Default for LsegEncoderConfig {
    fn default() -> Self {
        Self {
            model_path: PathBuf::from("models/lseg_vit_l16_480.onnx"),
            input_size: None,
            preprocess: Preprocess::Letterbox,
            windows: WindowsConfig::default(),
            mean: [0.5; 3],
            std: [0.5; 3],
            runtime: RuntimeOptions::default(),
        }
    }
}

/// Where a frame of one size goes in the model's input: resized, placed on a padded canvas, and
/// cut into model-input windows (one for resize and letterbox).
#[derive(Debug, Clone, PartialEq, Eq)]
struct Layout {
    frame: (u32, u32),
    input: (u32, u32),
    resized: (u32, u32),
    canvas: (u32, u32),
    /// Top-left of the resized frame on the canvas.
    place: (u32, u32),
    /// Top-left of each window on the canvas.
    windows: Vec<(u32, u32)>,
}

impl Layout {
    fn new(frame: (u32, u32), input: (u32, u32), preprocess: Preprocess, windows: &WindowsConfig) -> Self {
        let (fw, fh) = (f64::from(frame.0), f64::from(frame.1));
        let scaled = |s: f64| ((fw * s).round().max(1.0) as u32, (fh * s).round().max(1.0) as u32);
        match preprocess {
            Preprocess::Resize => {
                Self { frame, input, resized: input, canvas: input, place: (0, 0), windows: vec![(0, 0)] }
            }
            Preprocess::Letterbox => {
                let s = (f64::from(input.0) / fw).min(f64::from(input.1) / fh);
                let (rw, rh) = scaled(s);
                let resized = (rw.min(input.0), rh.min(input.1));
                let place = ((input.0 - resized.0) / 2, (input.1 - resized.1) / 2);
                Self { frame, input, resized, canvas: input, place, windows: vec![(0, 0)] }
            }
            Preprocess::Windows => {
                let resized = scaled(f64::from(windows.long_side_px) / fw.max(fh));
                let canvas = (resized.0.max(input.0), resized.1.max(input.1));
                let starts = |extent: u32, size: u32| -> Vec<u32> {
                    let stride = windows.stride_px.max(1);
                    let n = (extent - size).div_ceil(stride) + 1;
                    (0..n).map(|k| (k * stride).min(extent - size)).collect()
                };
                let (xs, ys) = (starts(canvas.0, input.0), starts(canvas.1, input.1));
                let windows = ys.iter().flat_map(|&y| xs.iter().map(move |&x| (x, y))).collect();
                Self { frame, input, resized, canvas, place: (0, 0), windows }
            }
        }
    }
}

/// The LSeg-style ONNX encoder.
pub struct OnnxVisualEncoder {
    session: Session,
    channels: usize,
    /// The configured or fixed input size; None: each frame's own size (a dynamic model).
    input_size: Option<(u32, u32)>,
    preprocess: Preprocess,
    windows: WindowsConfig,
    scale: [f32; 3],
    offset: [f32; 3],
    layout: Option<Layout>,
    canvas: Vec<f32>,
    input: Vec<f32>,
    /// Feature buffers given back by [`VisualEncoder::recycle`], reused before allocating.
    spare: Vec<Vec<f32>>,
}

impl std::fmt::Debug for OnnxVisualEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxVisualEncoder")
            .field("channels", &self.channels)
            .field("input_size", &self.input_size)
            .field("preprocess", &self.preprocess)
            .finish_non_exhaustive()
    }
}

impl OnnxVisualEncoder {
    /// Loads the model and checks it against the visual-encoder contract (C must be fixed).
    pub fn load(config: &LsegEncoderConfig) -> Result<Self, ModelError> {
        if config.std.iter().any(|s| !s.is_finite() || *s <= 0.0)
            || config.mean.iter().any(|m| !m.is_finite())
        {
            return Err(ModelError::Config(format!(
                "visual encoder mean {:?} / std {:?}: std must be positive",
                config.mean, config.std
            )));
        }
        if config.preprocess == Preprocess::Windows
            && (config.windows.long_side_px == 0 || config.windows.stride_px == 0)
        {
            return Err(ModelError::Config(format!(
                "visual encoder windows {:?}: long_side_px and stride_px must be positive",
                config.windows
            )));
        }
        let path = &config.model_path;
        let session = open_session(
            path,
            &config.runtime,
            "visual encoder",
            "export it with models/export_lseg.py, see models/README.md",
        )?;
        let contract = ModelContract::of(ModelKind::VisualEncoder);
        let shapes = contract.check(&session, path)?;
        let channels = match shapes.outputs[0][1] {
            c if c > 0 => c as usize,
            _ => {
                return Err(contract.shape_error(
                    path,
                    "features",
                    "f32 [1,C,h,w] with C fixed".into(),
                    "a dynamic C".into(),
                ))
            }
        };
        let (model_h, model_w) = (shapes.inputs[0][2], shapes.inputs[0][3]);
        let input_size = match (config.input_size, model_w > 0 && model_h > 0) {
            (Some([w, h]), true) if (i64::from(w), i64::from(h)) != (model_w, model_h) => {
                return Err(contract.shape_error(
                    path,
                    "image",
                    format!("f32 [1,3,{h},{w}] (the configured input_size)"),
                    format!("f32 [1,3,{model_h},{model_w}]"),
                ))
            }
            (_, true) => Some((model_w as u32, model_h as u32)),
            (Some([w, h]), false) if w > 0 && h > 0 => Some((w, h)),
            (Some([w, h]), false) => {
                return Err(ModelError::Config(format!(
                    "visual encoder input_size [{w}, {h}] must be positive"
                )))
            }
            (None, false) if config.preprocess == Preprocess::Windows => {
                return Err(ModelError::Config(format!(
                    "visual encoder {}: preprocess windows needs a window size; the model's input is \
                     dynamic, so set input_size [width, height]",
                    path.display()
                )))
            }
            (None, false) => None,
        };
        tracing::info!(
            path = %path.display(),
            channels,
            input = %input_size.map_or("the frame's own size".to_string(), |(w, h)| format!("{w}x{h}")),
            preprocess = ?config.preprocess,
            "visual encoder loaded"
        );
        // (x / 255 - mean) / std = x * scale + offset
        let scale = [0, 1, 2].map(|i| 1.0 / (255.0 * config.std[i]));
        let offset = [0, 1, 2].map(|i| -config.mean[i] / config.std[i]);
        Ok(Self {
            session,
            channels,
            input_size,
            preprocess: config.preprocess,
            windows: config.windows.clone(),
            scale,
            offset,
            layout: None,
            canvas: Vec::new(),
            input: Vec::new(),
            spare: Vec::new(),
        })
    }

    /// The model's input size (width, height); None: each frame's own size.
    pub fn input_size(&self) -> Option<(u32, u32)> {
        self.input_size
    }

    /// The layout of frames of this size (kept while the size stays).
    fn layout_for(&mut self, frame: (u32, u32)) -> Layout {
        match &self.layout {
            Some(l) if l.frame == frame => l.clone(),
            _ => {
                let input = self.input_size.unwrap_or(frame);
                let layout = Layout::new(frame, input, self.preprocess, &self.windows);
                tracing::debug!(?layout, "visual encoder layout");
                self.layout = Some(layout.clone());
                layout
            }
        }
    }

    /// Fills `self.canvas` with the resized, placed, normalised CHW frame (padding is black).
    fn prepare(&mut self, frame: &CameraFrame<'_>, layout: &Layout) -> Result<(), ModelError> {
        let (rw, rh) = layout.resized;
        let resized;
        let rgb: &[u8] = if (frame.width, frame.height) == (rw, rh) {
            frame.rgb
        } else {
            let source: ImageBuffer<Rgb<u8>, &[u8]> =
                ImageBuffer::from_raw(frame.width, frame.height, frame.rgb)
                    .ok_or_else(|| ModelError::InvalidInput("rgb frame does not match its size".into()))?;
            resized = imageops::resize(&source, rw, rh, imageops::FilterType::Triangle);
            resized.as_raw()
        };
        let (cw, ch) = (layout.canvas.0 as usize, layout.canvas.1 as usize);
        let plane = cw * ch;
        self.canvas.clear();
        for channel in 0..3 {
            self.canvas.extend(std::iter::repeat_n(self.offset[channel], plane));
        }
        let (px, py) = (layout.place.0 as usize, layout.place.1 as usize);
        for (y, row) in rgb.chunks_exact(rw as usize * 3).enumerate() {
            let base = (py + y) * cw + px;
            for (x, pixel) in row.chunks_exact(3).enumerate() {
                for (channel, &value) in pixel.iter().enumerate() {
                    self.canvas[channel * plane + base + x] =
                        f32::from(value) * self.scale[channel] + self.offset[channel];
                }
            }
        }
        Ok(())
    }

    /// Runs the model on the input-sized window at `origin` of the canvas.
    fn run_window(&mut self, layout: &Layout, origin: (u32, u32)) -> Result<FeatureImage, ModelError> {
        let (iw, ih) = (layout.input.0 as usize, layout.input.1 as usize);
        let buffer = if layout.canvas == layout.input {
            &self.canvas
        } else {
            let (cw, ch) = (layout.canvas.0 as usize, layout.canvas.1 as usize);
            let (ox, oy) = (origin.0 as usize, origin.1 as usize);
            self.input.clear();
            for channel in 0..3 {
                for y in 0..ih {
                    let start = channel * cw * ch + (oy + y) * cw + ox;
                    self.input.extend_from_slice(&self.canvas[start..start + iw]);
                }
            }
            &self.input
        };
        let shape = [1usize, 3, ih, iw];
        let input = TensorRef::from_array_view((shape, buffer.as_slice()))
            .map_err(|e| ModelError::ort("preparing the image tensor", e))?;
        let outputs = self
            .session
            .run(ort::inputs!["image" => input])
            .map_err(|e| ModelError::ort("running the visual encoder", e))?;
        let (shape, data) = outputs["features"]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::ort("reading the visual features", e))?;
        if shape.len() != 4
            || shape[0] != 1
            || shape[1] as usize != self.channels
            || shape[2] < 1
            || shape[3] < 1
        {
            return Err(ModelError::InvalidInput(format!(
                "visual encoder returned shape {:?}, expected [1,{},h,w]",
                &shape[..],
                self.channels
            )));
        }
        tracing::trace!(h = shape[2], w = shape[3], "visual encoder ran");
        let mut out = self.spare.pop().unwrap_or_default();
        out.clear();
        out.extend_from_slice(data);
        FeatureImage::new(self.channels, shape[2] as usize, shape[3] as usize, out)
    }

    /// A zeroed buffer of `len` values, from the spares when there is one.
    fn zeroed(&mut self, len: usize) -> Vec<f32> {
        let mut out = self.spare.pop().unwrap_or_default();
        out.clear();
        out.resize(len, 0.0);
        out
    }
}

/// Feature pixels of each of `positions` (window origins and the canvas extent, in input
/// pixels) along one axis, when they all fall on the feature grid; else the error names them.
fn feature_steps(
    input: u32,
    feature: usize,
    positions: &[u32],
    axis: &str,
) -> Result<Vec<usize>, ModelError> {
    positions
        .iter()
        .map(|&p| {
            let scaled = p as usize * feature;
            if scaled % input as usize == 0 {
                Ok(scaled / input as usize)
            } else {
                Err(ModelError::Config(format!(
                    "visual encoder windows: {axis} position {p} of a {input}-pixel input does not fall on \
                     the model's {feature}-pixel feature grid; choose windows.stride_px and \
                     long_side_px so window origins are multiples of {}",
                    input as usize / gcd(input as usize, feature)
                )))
            }
        })
        .collect()
}

fn gcd(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

impl VisualEncoder for OnnxVisualEncoder {
    fn feature_dim(&self) -> usize {
        self.channels
    }

    fn recycle(&mut self, features: FeatureImage) {
        // Two cover the windows' sum and one window's output.
        if self.spare.len() < 2 {
            self.spare.push(features.data);
        }
    }

    fn encode(&mut self, frame: &CameraFrame<'_>) -> Result<FeatureImage, ModelError> {
        frame.check_rgb()?;
        let layout = self.layout_for((frame.width, frame.height));
        self.prepare(frame, &layout)?;
        let (iw, ih) = layout.input;
        let first = self.run_window(&layout, layout.windows[0])?;
        let (fw, fh) = (first.w, first.h);
        let (rw, rh) = (f64::from(layout.resized.0), f64::from(layout.resized.1));
        let (qx, qy) = (fw as f64 / f64::from(iw), fh as f64 / f64::from(ih));
        // Feature x of frame x: (place + x * resized / frame) * features / input.
        let grid = FeatureGrid {
            scale_x: rw / f64::from(frame.width) * qx,
            scale_y: rh / f64::from(frame.height) * qy,
            offset_x: f64::from(layout.place.0) * qx,
            offset_y: f64::from(layout.place.1) * qy,
        };
        if layout.windows.len() == 1 {
            return Ok(FeatureImage { grid: Some(grid), ..first });
        }
        // Windows: each one's features go to their place on the canvas' feature grid; overlaps
        // are averaged and normalised again (the contract's unit features).
        let mut xs: Vec<u32> = layout.windows.iter().map(|w| w.0).collect();
        let mut ys: Vec<u32> = layout.windows.iter().map(|w| w.1).collect();
        xs.push(layout.canvas.0);
        ys.push(layout.canvas.1);
        let fx = feature_steps(iw, fw, &xs, "x")?;
        let fy = feature_steps(ih, fh, &ys, "y")?;
        let (cw, ch) = (fx[fx.len() - 1], fy[fy.len() - 1]);
        let c = self.channels;
        let plane = cw * ch;
        let mut sum = self.zeroed(c * plane);
        let mut count = vec![0u16; plane];
        let mut first = Some(first);
        for (k, &origin) in layout.windows.iter().enumerate() {
            let window = match first.take() {
                Some(f) => f,
                None => self.run_window(&layout, origin)?,
            };
            if (window.w, window.h) != (fw, fh) {
                return Err(ModelError::InvalidInput(format!(
                    "visual encoder returned {}x{} features for one window and {fw}x{fh} for another",
                    window.w, window.h
                )));
            }
            let (ox, oy) = (fx[k], fy[k]);
            for y in 0..fh {
                let row = (oy + y) * cw + ox;
                count[row..row + fw].iter_mut().for_each(|n| *n += 1);
                for channel in 0..c {
                    let src = &window.data[(channel * fh + y) * fw..][..fw];
                    let dst = &mut sum[channel * plane + row..][..fw];
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += s);
                }
            }
            self.recycle(window);
        }
        for (i, &n) in count.iter().enumerate() {
            if n < 2 {
                continue;
            }
            let norm = (0..c).map(|channel| sum[channel * plane + i].powi(2)).sum::<f32>().sqrt().max(1e-12);
            (0..c).for_each(|channel| sum[channel * plane + i] /= norm);
        }
        Ok(FeatureImage { grid: Some(grid), ..FeatureImage::new(c, ch, cw, sum)? })
    }
}

/// Config of the ground-truth semantics encoder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundTruthSemanticsConfig {
    /// Output columns (an encoder works at a lower resolution than the camera).
    pub output_width: u32,
    /// Output rows.
    pub output_height: u32,
    /// The label of ids missing from the table (floor, walls, anything unlabelled).
    pub unknown_label: String,
}

impl Default for GroundTruthSemanticsConfig {
    fn default() -> Self {
        Self { output_width: 160, output_height: 120, unknown_label: "other".to_string() }
    }
}

/// Ground-truth semantics (simulator only): each output pixel gets the text embedding of the label
/// of the object seen at that pixel (nearest sample of the object-id image).
#[derive(Debug, Clone)]
pub struct GroundTruthSemanticEncoder {
    config: GroundTruthSemanticsConfig,
    dim: usize,
    by_id: BTreeMap<u32, Vec<f32>>,
    unknown: Vec<f32>,
}

impl GroundTruthSemanticEncoder {
    /// Embeds every label of `labels_by_id` (and the unknown label) once with `text`.
    pub fn new(
        config: GroundTruthSemanticsConfig,
        labels_by_id: &BTreeMap<u32, String>,
        text: &mut dyn TextEncoder,
    ) -> Result<Self, ModelError> {
        if config.output_width == 0 || config.output_height == 0 {
            return Err(ModelError::Config("ground-truth semantics output size must be positive".into()));
        }
        let mut labels: Vec<&str> = labels_by_id.values().map(String::as_str).collect();
        labels.push(config.unknown_label.as_str());
        let embeddings = text.encode(&labels)?;
        let row = |i: usize| {
            embeddings.row(i).map(<[f32]>::to_vec).ok_or_else(|| {
                ModelError::InvalidInput(format!("text encoder returned {} embeddings", embeddings.len()))
            })
        };
        let mut by_id = BTreeMap::new();
        for (i, id) in labels_by_id.keys().enumerate() {
            by_id.insert(*id, row(i)?);
        }
        let unknown = row(labels_by_id.len())?;
        Ok(Self { config, dim: embeddings.dim, by_id, unknown })
    }
}

/// The frame's object-id image and its size, checked (the simulator's semantic stand-ins need it).
pub(crate) fn object_ids<'a>(
    frame: &CameraFrame<'a>,
    encoder: &str,
) -> Result<(&'a [u32], usize, usize), ModelError> {
    let ids = frame.object_ids.ok_or_else(|| {
        ModelError::InvalidInput(format!("the {encoder} semantics encoder needs the object-id image"))
    })?;
    let (src_w, src_h) = (frame.width as usize, frame.height as usize);
    if src_w == 0 || src_h == 0 || ids.len() != src_w * src_h {
        return Err(ModelError::InvalidInput(format!(
            "object-id image {src_w}x{src_h} holds {} ids",
            ids.len()
        )));
    }
    Ok((ids, src_w, src_h))
}

impl VisualEncoder for GroundTruthSemanticEncoder {
    fn feature_dim(&self) -> usize {
        self.dim
    }

    fn encode(&mut self, frame: &CameraFrame<'_>) -> Result<FeatureImage, ModelError> {
        let (ids, src_w, src_h) = object_ids(frame, "ground-truth")?;
        let (w, h) = (self.config.output_width as usize, self.config.output_height as usize);
        let plane = w * h;
        let mut data = vec![0.0f32; self.dim * plane];
        for y in 0..h {
            // the source pixel under the output pixel's centre
            let sy = ((2 * y + 1) * src_h / (2 * h)).min(src_h - 1);
            for x in 0..w {
                let sx = ((2 * x + 1) * src_w / (2 * w)).min(src_w - 1);
                let embedding = self.by_id.get(&ids[sy * src_w + sx]).unwrap_or(&self.unknown);
                let offset = y * w + x;
                for (channel, value) in embedding.iter().enumerate() {
                    data[channel * plane + offset] = *value;
                }
            }
        }
        FeatureImage::new(self.dim, h, w, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::text::test_support::OneHot;

    #[test]
    fn ground_truth_encoder_gives_each_pixel_its_label_embedding() {
        let labels = BTreeMap::from([(7u32, "chair".to_string()), (9, "box".to_string())]);
        let mut text = OneHot(vec![], 8);
        let config = GroundTruthSemanticsConfig { output_width: 2, output_height: 2, ..Default::default() };
        let mut encoder = GroundTruthSemanticEncoder::new(config, &labels, &mut text).unwrap();
        // 4x4 ids: left half chair, top-right box, bottom-right unlabelled (id 0)
        let ids = [7, 7, 9, 9, 7, 7, 9, 9, 7, 7, 0, 0, 7, 7, 0, 0];
        let rgb = vec![0u8; 4 * 4 * 3];
        let frame = CameraFrame { width: 4, height: 4, rgb: &rgb, object_ids: Some(&ids) };
        let f = encoder.encode(&frame).unwrap();
        assert_eq!((f.c, f.h, f.w), (8, 2, 2));
        let chair = text.0.iter().position(|l| l == "chair").unwrap();
        let other = text.0.iter().position(|l| l == "other").unwrap();
        let b = text.0.iter().position(|l| l == "box").unwrap();
        assert_eq!(f.get(chair, 0, 0), Some(1.0));
        assert_eq!(f.get(chair, 1, 0), Some(1.0));
        assert_eq!(f.get(b, 0, 1), Some(1.0));
        assert_eq!(f.get(other, 1, 1), Some(1.0));
        assert_eq!(f.get(chair, 1, 1), Some(0.0));
    }

    #[test]
    fn ground_truth_encoder_rejects_frames_without_ids() {
        let mut text = OneHot(vec![], 8);
        let mut encoder = GroundTruthSemanticEncoder::new(
            GroundTruthSemanticsConfig::default(),
            &BTreeMap::new(),
            &mut text,
        )
        .unwrap();
        let rgb = vec![0u8; 12];
        let frame = CameraFrame { width: 2, height: 2, rgb: &rgb, object_ids: None };
        assert!(matches!(encoder.encode(&frame), Err(ModelError::InvalidInput(_))));
        let ids = [1u32; 3];
        let frame = CameraFrame { width: 2, height: 2, rgb: &rgb, object_ids: Some(&ids) };
        assert!(matches!(encoder.encode(&frame), Err(ModelError::InvalidInput(_))));
    }

    #[test]
    fn feature_image_checks_its_size() {
        assert!(FeatureImage::new(2, 2, 2, vec![0.0; 7]).is_err());
        let f = FeatureImage::new(2, 1, 2, vec![1.0, 2.0, 3.0, 4.0]).unwrap();
        let mut px = [0.0; 2];
        assert!(f.pixel_into(1, 0, &mut px));
        assert_eq!(px, [2.0, 4.0]);
        assert!(!f.pixel_into(2, 0, &mut px));
        assert_eq!(f.get(1, 0, 0), Some(3.0));
    }
}
