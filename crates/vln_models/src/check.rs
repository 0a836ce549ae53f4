//! Checks a user's exported models against the contracts before they go on the robot (`vln models
//! check`): each model is loaded as the nodes load it (names, element types, shapes), then run on
//! synthetic inputs to check what a shape cannot say: finite outputs, unit-norm features and
//! embeddings, features that depend on the image, CLIP's token ids from the tokenizer the text
//! encoder will be fed with, a text's embedding that does not depend on its batch, a policy that
//! is deterministic after a reset. Every check is reported with what was found, pass or fail.

use serde::Serialize;
use vln_core::PolarGoal;

use crate::policy::{ActionSelection, DepthImage, PointGoalPolicy, PolicyConfig};
use crate::text::{OnnxTextEncoder, TextEncoder, TextEncoderConfig};
use crate::visual::{CameraFrame, LsegEncoderConfig, OnnxVisualEncoder, VisualEncoder};

/// Token ids of open_clip's tokenizer (PLATFORM.md; `crates/vln_models/tests/data/clip_golden.json`
/// holds more): a vocabulary or tokenizer that differs gives the text tower other words.
pub const CLIP_REFERENCE_IDS: [(&str, &[i64]); 4] = [
    ("chair", &[49406, 4269, 49407]),
    ("green chair", &[49406, 1901, 4269, 49407]),
    ("the red chair ahead", &[49406, 518, 736, 4269, 3158, 49407]),
    ("counter", &[49406, 7352, 49407]),
];

/// How far a unit vector's norm may be from 1.
const NORM_TOLERANCE: f32 = 1e-3;

/// One check's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What was checked.
    pub name: String,
    /// Whether it passed.
    pub ok: bool,
    /// What was found (the numbers, or the error).
    pub detail: String,
}

/// The checks of one model file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelReport {
    /// Which model: `visual encoder`, `text encoder`, `policy`.
    pub kind: &'static str,
    /// The file.
    pub path: String,
    /// Every check, in the order run (a failed load ends the list).
    pub checks: Vec<Check>,
}

impl ModelReport {
    fn new(kind: &'static str, path: &std::path::Path) -> Self {
        Self { kind, path: path.display().to_string(), checks: Vec::new() }
    }

    fn push(&mut self, name: &str, ok: bool, detail: String) {
        self.checks.push(Check { name: name.to_string(), ok, detail });
    }

    /// Whether every check passed.
    pub fn ok(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }
}

/// The largest distance of a norm from 1 over `rows` vectors of `dim` values taken by `get`.
fn worst_norm(rows: usize, dim: usize, get: impl Fn(usize, usize) -> f32) -> f32 {
    (0..rows)
        .map(|r| ((0..dim).map(|c| get(r, c).powi(2)).sum::<f32>().sqrt() - 1.0).abs())
        .fold(0.0, f32::max)
}

fn cosine(a: &[f32], b: &[f32]) -> f32 {
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    dot / (na * nb).max(1e-12)
}

/// A 640 x 480 test frame: a colour ramp with a white and a dark square.
fn test_frame() -> Vec<u8> {
    let (w, h) = (640usize, 480usize);
    let mut rgb = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let square = |x0: usize, y0: usize| (x0..x0 + 120).contains(&x) && (y0..y0 + 120).contains(&y);
            let px = if square(80, 80) {
                [250, 250, 250]
            } else if square(420, 280) {
                [20, 30, 120]
            } else {
                [(x * 255 / w) as u8, (y * 255 / h) as u8, 128]
            };
            rgb.extend_from_slice(&px);
        }
    }
    rgb
}

/// Checks a visual encoder as the mapper loads it (`config`'s input size and preprocessing) on a
/// 640 x 480 frame, the D435's. Returns the report and the feature dimension when it ran.
pub fn check_visual_encoder(config: &LsegEncoderConfig) -> (ModelReport, Option<usize>) {
    let mut report = ModelReport::new("visual encoder", &config.model_path);
    let mut encoder = match OnnxVisualEncoder::load(config) {
        Ok(e) => e,
        Err(e) => {
            report.push("loads with the contract", false, e.to_string());
            return (report, None);
        }
    };
    let c = encoder.feature_dim();
    let input = encoder.input_size().map_or("the frame's size".into(), |(w, h)| format!("{w}x{h}"));
    report.push(
        "loads with the contract",
        true,
        format!("image [1,3,H,W] -> features [1,{c},h,w]; input {input}, {:?}", config.preprocess),
    );
    let rgb = test_frame();
    let frame = CameraFrame { width: 640, height: 480, rgb: &rgb, object_ids: None };
    let started = std::time::Instant::now();
    let features = match encoder.encode(&frame) {
        Ok(f) => f,
        Err(e) => {
            report.push("runs on a 640x480 frame", false, e.to_string());
            return (report, Some(c));
        }
    };
    let ms = started.elapsed().as_secs_f64() * 1e3;
    let placed = features.grid.map_or(String::new(), |g| {
        let (x0, y0) = (g.offset_x, g.offset_y);
        let (x1, y1) = (x0 + 640.0 * g.scale_x, y0 + 480.0 * g.scale_y);
        format!(", the frame on columns {x0:.0}..{x1:.0}, rows {y0:.0}..{y1:.0}")
    });
    report.push(
        "runs on a 640x480 frame",
        true,
        format!("{}x{} features{placed}, {ms:.0} ms (first run)", features.w, features.h),
    );
    let finite = features.data.iter().all(|v| v.is_finite());
    report.push("features are finite", finite, if finite { "yes".into() } else { "NaN or infinity".into() });
    let plane = features.w * features.h;
    let worst = worst_norm(plane, c, |p, ch| features.data[ch * plane + p]);
    report.push(
        "features are L2-normalised per pixel",
        finite && worst <= NORM_TOLERANCE,
        format!("largest |norm - 1| = {worst:.2e} (limit {NORM_TOLERANCE:.0e})"),
    );
    // A pixel in the white square against one in the dark square: a model that ignores its input
    // (or was fed the wrong normalisation and saturates) gives them one feature.
    let at = |fx: f64, fy: f64| -> Option<Vec<f32>> {
        let g = features.grid?;
        let (x, y) = ((g.offset_x + fx * g.scale_x) as usize, (g.offset_y + fy * g.scale_y) as usize);
        let mut px = vec![0.0; c];
        features.pixel_into(x, y, &mut px).then_some(px)
    };
    match (at(140.0, 140.0), at(480.0, 340.0)) {
        (Some(white), Some(dark)) => {
            let cos = cosine(&white, &dark);
            report.push(
                "features depend on the image",
                cos < 0.999,
                format!("cosine between a white and a dark-blue patch {cos:.4} (must be < 0.999)"),
            );
        }
        _ => {
            report.push("features depend on the image", false, "the patches fall outside the features".into())
        }
    }
    (report, Some(c))
}

/// Checks a CLIP text tower with the tokenizer it is loaded with. Returns the report and C.
pub fn check_text_encoder(config: &TextEncoderConfig) -> (ModelReport, Option<usize>) {
    let mut report = ModelReport::new("text encoder", &config.model_path);
    let mut encoder = match OnnxTextEncoder::load(config) {
        Ok(e) => e,
        Err(e) => {
            report.push("loads with the contract", false, e.to_string());
            return (report, None);
        }
    };
    let c = encoder.dim();
    report.push("loads with the contract", true, format!("token_ids [K,77] -> embeddings [K,{c}]"));
    let mut wrong = Vec::new();
    for (text, ids) in CLIP_REFERENCE_IDS {
        match encoder.tokenizer().encode_unpadded(text) {
            Ok(got) if got == ids => {}
            Ok(got) => wrong.push(format!("{text:?} -> {got:?}, open_clip {ids:?}")),
            Err(e) => wrong.push(format!("{text:?}: {e}")),
        }
    }
    let vocab =
        config.vocab_path.as_ref().map_or("the built-in vocabulary".into(), |p| p.display().to_string());
    report.push(
        "the tokenizer gives CLIP's token ids",
        wrong.is_empty(),
        if wrong.is_empty() {
            format!("{} reference texts agree ({vocab})", CLIP_REFERENCE_IDS.len())
        } else {
            format!("{vocab}: {}", wrong.join("; "))
        },
    );
    let texts = ["chair", "box", "a photo of a green chair next to the window"];
    let batch = match encoder.encode(&texts) {
        Ok(e) => e,
        Err(e) => {
            report.push("runs on a batch of texts", false, e.to_string());
            return (report, Some(c));
        }
    };
    let finite = batch.data.iter().all(|v| v.is_finite());
    let worst = worst_norm(batch.len(), c, |r, ch| batch.data[r * c + ch]);
    report.push(
        "embeddings are finite and L2-normalised",
        finite && worst <= NORM_TOLERANCE,
        format!("largest |norm - 1| = {worst:.2e} (limit {NORM_TOLERANCE:.0e})"),
    );
    let (chair, boxed) = (batch.row(0).unwrap_or(&[]), batch.row(1).unwrap_or(&[]));
    let cos = cosine(chair, boxed);
    report.push(
        "different texts give different embeddings",
        cos < 0.999,
        format!("cosine(\"chair\", \"box\") = {cos:.4}"),
    );
    // Alone, "chair" must embed as it did in the batch (padding masked, no batch coupling).
    encoder.clear_cache();
    match encoder.encode(&["chair"]) {
        Ok(alone) => {
            let diff =
                alone.row(0).unwrap_or(&[]).iter().zip(chair).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            report.push(
                "a text's embedding does not depend on its batch",
                diff <= 1e-4,
                format!("largest difference {diff:.2e} between \"chair\" alone and in a batch of 3"),
            );
        }
        Err(e) => report.push("a text's embedding does not depend on its batch", false, e.to_string()),
    }
    (report, Some(c))
}

/// Checks a point-goal policy: a few steps on a synthetic corridor, finite logits, a hidden state
/// that moves, and the same decisions after a reset.
pub fn check_policy(config: &PolicyConfig) -> ModelReport {
    let mut report = ModelReport::new("policy", &config.model_path);
    // Argmax, so that a reset must give the same steps whatever the configured sampling.
    let config = PolicyConfig { action_selection: ActionSelection::Argmax, ..config.clone() };
    let mut policy = match PointGoalPolicy::load(&config) {
        Ok(p) => p,
        Err(e) => {
            report.push("loads with the contract", false, e.to_string());
            return report;
        }
    };
    let (h, w) = policy.depth_input_size();
    report.push(
        "loads with the contract",
        true,
        format!(
            "depth {h}x{w}, goal [1,{}], hidden state {} values",
            policy.goal_dims(),
            policy.hidden_state().len()
        ),
    );
    // A D435-sized depth frame: a floor ramp and a wall at 3 m.
    let (dw, dh) = (640u32, 480u32);
    let depth: Vec<f32> = (0..dh)
        .flat_map(|v| (0..dw).map(move |_| if v < 240 { 3.0 } else { 3.0 - (v - 240) as f32 / 100.0 }))
        .collect();
    let frame = DepthImage { width: dw, height: dh, depth_m: &depth };
    let goal = PolarGoal { rho_m: 2.0, phi_rad: 0.3 };
    let run = |policy: &mut PointGoalPolicy| -> Result<Vec<[f32; 4]>, String> {
        policy.reset();
        (0..3).map(|_| policy.step(&frame, goal).map(|d| d.logits).map_err(|e| e.to_string())).collect()
    };
    let first = match run(&mut policy) {
        Ok(l) => l,
        Err(e) => {
            report.push("steps on a 640x480 depth frame", false, e);
            return report;
        }
    };
    let finite = first.iter().flatten().all(|v| v.is_finite());
    report.push(
        "logits are finite",
        finite,
        format!("first step's logits (stop, forward, left, right) {:?}", first[0]),
    );
    let moved = policy.hidden_state().iter().any(|v| *v != 0.0);
    report.push(
        "the hidden state carries over between steps",
        moved,
        if moved { "non-zero after 3 steps".into() } else { "all zero after 3 steps".into() },
    );
    let again = run(&mut policy);
    report.push(
        "the same steps after a reset give the same logits",
        again.as_ref().is_ok_and(|a| a == &first),
        match again {
            Ok(a) if a == first => "yes".into(),
            Ok(a) => format!("{:?} then {:?}", first, a),
            Err(e) => e,
        },
    );
    report
}

/// Whether the visual and text encoders share C (both checked and both loaded).
pub fn check_shared_dim(visual: Option<usize>, text: Option<usize>) -> Option<Check> {
    let (v, t) = (visual?, text?);
    Some(Check {
        name: "visual and text encoders share C".into(),
        ok: v == t,
        detail: format!("visual C = {v}, text C = {t}"),
    })
}
