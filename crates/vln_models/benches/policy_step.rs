//! One DD-PPO policy step (depth preprocessing + model run) with the generated test policy, from a
//! 640 x 480 depth frame (resized and centre-cropped) and from a frame already at the input size;
//! the same with a ResNet-50-sized policy of DD-PPO's architecture (random weights); plus one
//! visual-encoder frame with the generated C = 512 encoder for scale, and a 640 x 480 frame through
//! the exported LSeg's geometry (fixed 480 x 480 input, 512 x 240 x 240 out) letterboxed and in
//! VLMaps' two windows, the output given back as the mapper does.

// criterion_group! generates an undocumented function; a bench that cannot load its model should stop.
#![allow(missing_docs, clippy::unwrap_used)]

use std::path::PathBuf;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use vln_core::PolarGoal;
use vln_models::{
    CameraFrame, DepthImage, LsegEncoderConfig, OnnxVisualEncoder, PointGoalPolicy, PolicyConfig, Preprocess,
    VisualEncoder,
};

fn model(name: &str) -> PathBuf {
    let dir = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/generated"));
    let path = dir.join(name);
    assert!(path.is_file(), "{} is missing: run `python3 models/make_test_models.py`", path.display());
    path
}

fn bench(c: &mut Criterion) {
    let config = PolicyConfig { model_path: model("point_goal_policy.onnx"), ..Default::default() };
    let mut policy = PointGoalPolicy::load(&config).unwrap();
    let (h, w) = policy.depth_input_size();
    let goal = PolarGoal { rho_m: 2.0, phi_rad: 0.3 };
    let small: Vec<f32> = (0..h * w).map(|i| (i % 50) as f32 * 0.1).collect();
    c.bench_function("policy step, depth at input size", |b| {
        b.iter(|| policy.step(&DepthImage { width: w, height: h, depth_m: black_box(&small) }, goal).unwrap())
    });
    let full: Vec<f32> = (0..640 * 480).map(|i| (i % 500) as f32 * 0.01).collect();
    c.bench_function("policy step, 640x480 depth", |b| {
        b.iter(|| {
            policy.step(&DepthImage { width: 640, height: 480, depth_m: black_box(&full) }, goal).unwrap()
        })
    });

    // DD-PPO-sized: ResNet-50 (GroupNorm, 32 base planes) + 2-layer LSTM 512, depth 256 x 256
    let config = PolicyConfig { model_path: model("point_goal_policy_resnet50.onnx"), ..Default::default() };
    let mut big = PointGoalPolicy::load(&config).unwrap();
    let mut group = c.benchmark_group("resnet50");
    group.sample_size(20);
    group.bench_function("policy step, ResNet-50-sized, 640x480 depth", |b| {
        b.iter(|| big.step(&DepthImage { width: 640, height: 480, depth_m: black_box(&full) }, goal).unwrap())
    });
    group.finish();

    let mut encoder = OnnxVisualEncoder::load(&LsegEncoderConfig {
        model_path: model("visual_encoder_c512.onnx"),
        input_size: Some([320, 240]),
        ..Default::default()
    })
    .unwrap();
    let rgb = vec![100u8; 640 * 480 * 3];
    c.bench_function("visual encoder C=512, 640x480 -> 320x240 input", |b| {
        b.iter(|| {
            encoder
                .encode(&CameraFrame { width: 640, height: 480, rgb: black_box(&rgb), object_ids: None })
                .unwrap()
        })
    });
}

fn lseg_geometry(c: &mut Criterion) {
    let mut group = c.benchmark_group("lseg480");
    group.sample_size(20);
    let rgb: Vec<u8> = (0..640 * 480 * 3).map(|i| (i % 251) as u8).collect();
    for preprocess in [Preprocess::Letterbox, Preprocess::Windows] {
        let mut encoder = OnnxVisualEncoder::load(&LsegEncoderConfig {
            model_path: model("visual_encoder_lseg480.onnx"),
            preprocess,
            ..Default::default()
        })
        .unwrap();
        group.bench_function(format!("visual encoder 640x480 frame, {preprocess:?}"), |b| {
            b.iter(|| {
                let f = encoder
                    .encode(&CameraFrame { width: 640, height: 480, rgb: black_box(&rgb), object_ids: None })
                    .unwrap();
                encoder.recycle(f);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench, lseg_geometry);
criterion_main!(benches);
