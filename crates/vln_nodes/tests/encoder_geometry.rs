//! Every encoder input geometry through the mapper: fixed-size and dynamic models, square or not,
//! resized, letterboxed or in VLMaps' sliding windows. A 640 x 480 frame of a camera looking
//! straight down on a grey floor with a red square is encoded and fused; every cell that the red
//! square's pixels fill must hold the red feature, and every cell the grey floor fills the grey
//! one. The cells are found by fusing the same frame with exact per-pixel features, so the check
//! follows the mapper's own projection, not a copy of it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use vln_core::{Cell, Intrinsics, Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, FeatureImage, MapperConfig, VlMap};
use vln_models::{CameraFrame, LsegEncoderConfig, OnnxVisualEncoder, Preprocess, VisualEncoder};

const W: u32 = 640;
const H: u32 = 480;
const HEIGHT_M: f32 = 1.5;
const GREY: [u8; 3] = [128, 128, 128];
const RED: [u8; 3] = [200, 30, 30];
/// The red square, frame pixels [u0, u1) x [v0, v1): off centre in both axes, so a placement
/// error along either one moves it.
const SQUARE: (u32, u32, u32, u32) = (380, 500, 300, 420);

fn model(name: &str) -> PathBuf {
    let dir = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| vln_testkit::repo_root().join("models/generated"));
    let path = dir.join(name);
    assert!(path.is_file(), "{} is missing: run `python3 models/make_test_models.py`", path.display());
    path
}

/// The camera 1.5 m above the base, looking straight down: image right is the robot's right,
/// image down is backwards.
fn base_from_camera() -> Isometry3<f64> {
    let r = Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Translation3::new(0.0, 0.0, f64::from(HEIGHT_M)), rotation)
}

fn scene() -> Vec<u8> {
    let (u0, u1, v0, v1) = SQUARE;
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for v in 0..H {
        for u in 0..W {
            let inside = (u0..u1).contains(&u) && (v0..v1).contains(&v);
            rgb.extend_from_slice(if inside { &RED } else { &GREY });
        }
    }
    rgb
}

fn depth_frame(depth: &[f32]) -> DepthFrame<'_> {
    DepthFrame {
        stamp: Stamp::default(),
        depth: DepthImage::F32M(depth),
        intrinsics: Intrinsics::D435_640X480,
        base_from_camera: base_from_camera(),
        odom_from_base: Pose2::default(),
    }
}

fn new_map(dim: usize) -> VlMap {
    VlMap::new(MapperConfig { feature_dim: dim, depth_filter_radius_px: 0, ..MapperConfig::default() })
        .unwrap()
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The encoder's feature of a uniform frame of one colour (its centre pixel).
fn uniform_feature(encoder: &mut OnnxVisualEncoder, colour: [u8; 3]) -> Vec<f32> {
    let rgb: Vec<u8> = (0..W * H).flat_map(|_| colour).collect();
    let f = encoder.encode(&CameraFrame { width: W, height: H, rgb: &rgb, object_ids: None }).unwrap();
    let mut px = vec![0.0; f.c];
    assert!(f.pixel_into(f.w / 2, f.h / 2, &mut px));
    px
}

/// Cells filled only by red pixels at least `margin` px inside the square, and cells filled
/// only by grey pixels at least `margin` px outside it (an encoder blurs edges over a feature
/// pixel or two): fuse a two-channel per-pixel image with the mapper's own projection.
fn reference_cells(depth: &[f32], margin: u32) -> (Vec<Cell>, Vec<Cell>) {
    let mut map = new_map(2);
    let (u0, u1, v0, v1) = SQUARE;
    let plane = (W * H) as usize;
    let mut data = vec![0.0f32; 2 * plane];
    for v in 0..H {
        for u in 0..W {
            let i = (v * W + u) as usize;
            let inside =
                |m: u32, u: u32, v: u32| (u0 + m..u1 - m).contains(&u) && (v0 + m..v1 - m).contains(&v);
            let outside = !((u0.saturating_sub(margin)..u1 + margin).contains(&u)
                && (v0.saturating_sub(margin)..v1 + margin).contains(&v));
            if inside(margin, u, v) {
                data[i] = 1.0;
            } else if outside {
                data[plane + i] = 1.0;
            }
        }
    }
    let frame = depth_frame(depth);
    map.integrate_depth(&frame).unwrap();
    let view = FeatureImage { channels: 2, height: H as usize, width: W as usize, data: &data, grid: None };
    map.fuse_features(&frame, &view).unwrap();
    let (mut red, mut grey) = (Vec::new(), Vec::new());
    for rec in map.records() {
        match map.feature(rec.cell) {
            Some(f) if f[0] == 1.0 => red.push(rec.cell),
            Some(f) if f[1] == 1.0 => grey.push(rec.cell),
            _ => {}
        }
    }
    (red, grey)
}

/// Encodes the scene with `encoder`, fuses it, and checks the red and grey cells.
fn check(name: &str, config: LsegEncoderConfig, expected_features: (usize, usize)) {
    let mut encoder = OnnxVisualEncoder::load(&config).unwrap();
    let red_f = uniform_feature(&mut encoder, RED);
    let grey_f = uniform_feature(&mut encoder, GREY);
    assert!(dot(&red_f, &grey_f) < 0.9, "{name}: the two colours must give different features");

    let rgb = scene();
    let features = encoder.encode(&CameraFrame { width: W, height: H, rgb: &rgb, object_ids: None }).unwrap();
    assert_eq!((features.w, features.h), expected_features, "{name}: feature image size");
    // Edges blur over about a feature pixel (plus the resize filter): keep 1.5 of them clear.
    let grid = features.grid.expect("the encoder places its features");
    let margin = (1.5 / grid.scale_x.min(grid.scale_y)).ceil() as u32;
    let depth = vec![HEIGHT_M; (W * H) as usize];
    let (red_cells, grey_cells) = reference_cells(&depth, margin);
    // 120 px at 1.5 m is 0.29 m: cells in the square's middle are filled by red pixels alone.
    assert!(
        red_cells.len() >= 2 && grey_cells.len() > 100,
        "{name}: {} {}",
        red_cells.len(),
        grey_cells.len()
    );
    let mut map = new_map(features.c);
    let frame = depth_frame(&depth);
    map.integrate_depth(&frame).unwrap();
    let view = FeatureImage {
        channels: features.c,
        height: features.h,
        width: features.w,
        data: &features.data,
        grid: features.grid,
    };
    let stats = map.fuse_features(&frame, &view).unwrap_or_else(|e| panic!("{name}: frame rejected: {e}"));
    assert!(stats.samples as u32 > W * H * 9 / 10, "{name}: {} samples", stats.samples);
    let colour_of = |cell: Cell| {
        let f = map.feature(cell).unwrap_or_else(|| panic!("{name}: cell {cell:?} has no feature"));
        (dot(&f, &red_f), dot(&f, &grey_f))
    };
    for &cell in &red_cells {
        let (red, grey) = colour_of(cell);
        assert!(red > 0.99 && red > grey, "{name}: red cell {cell:?} holds cos {red} red, {grey} grey");
    }
    for &cell in &grey_cells {
        let (red, grey) = colour_of(cell);
        assert!(grey > 0.99 && grey > red, "{name}: grey cell {cell:?} holds cos {red} red, {grey} grey");
    }
}

fn config(name: &str, input_size: Option<[u32; 2]>, preprocess: Preprocess) -> LsegEncoderConfig {
    LsegEncoderConfig { model_path: model(name), input_size, preprocess, ..Default::default() }
}

#[test]
fn fixed_480_lseg_contract_model_letterboxed() {
    // 640 x 480 -> 480 x 360 on a 480 x 480 input, 60 rows of padding above and below; the
    // features are 240 x 240 with the frame on rows 30..210.
    check(
        "lseg480 letterbox",
        config("visual_encoder_lseg480.onnx", None, Preprocess::Letterbox),
        (240, 240),
    );
}

#[test]
fn fixed_480_lseg_contract_model_squashed() {
    check("lseg480 resize", config("visual_encoder_lseg480.onnx", None, Preprocess::Resize), (240, 240));
}

#[test]
fn fixed_480_lseg_contract_model_in_vlmaps_windows() {
    // VLMaps: 640 x 480 -> 520 x 390, padded to 520 x 480, windows at x = 0 and 40 (stride 320,
    // the last moved back to the edge): a 260 x 240 feature canvas.
    check("lseg480 windows", config("visual_encoder_lseg480.onnx", None, Preprocess::Windows), (260, 240));
}

#[test]
fn dynamic_model_at_the_frame_size_and_at_a_configured_size() {
    check("dynamic frame size", config("visual_encoder.onnx", None, Preprocess::Letterbox), (160, 120));
    // A configured input of another aspect: letterboxed left and right.
    check(
        "dynamic 320x320",
        config("visual_encoder.onnx", Some([320, 320]), Preprocess::Letterbox),
        (80, 80),
    );
    check(
        "dynamic 200x240 resize",
        config("visual_encoder.onnx", Some([200, 240]), Preprocess::Resize),
        (50, 60),
    );
    check(
        "dynamic windows 160x160",
        LsegEncoderConfig {
            windows: vln_models::WindowsConfig { long_side_px: 400, stride_px: 96 },
            ..config("visual_encoder.onnx", Some([160, 160]), Preprocess::Windows)
        },
        (100, 75),
    );
}

#[test]
fn windows_off_the_feature_grid_are_a_clear_error() {
    let mut encoder = OnnxVisualEncoder::load(&LsegEncoderConfig {
        windows: vln_models::WindowsConfig { long_side_px: 521, stride_px: 320 },
        ..config("visual_encoder_lseg480.onnx", None, Preprocess::Windows)
    })
    .unwrap();
    let rgb = scene();
    let err = encoder.encode(&CameraFrame { width: W, height: H, rgb: &rgb, object_ids: None }).unwrap_err();
    assert!(err.to_string().contains("stride_px"), "{err}");
}
