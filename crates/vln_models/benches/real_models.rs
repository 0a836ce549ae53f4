//! The real architectures with random weights (the cost does not depend on the weights), as
//! `scripts/real_models.sh` exports them into `$VLN_REAL_MODELS_DIR`: LSeg's image path (ViT-L/16 +
//! DPT head, fixed 480 x 480 input, 512 x 240 x 240 out) on a 640 x 480 frame letterboxed and in
//! VLMaps' two windows; CLIP ViT-B/32's text tower on one label and on the mapper's 20 default
//! labels in one batch; and, when an export is there, a DD-PPO step (the generated ResNet-50-sized
//! stand-in is in `policy_step`). Without `VLN_REAL_MODELS_DIR` the bench says so and measures
//! nothing. One LSeg frame takes seconds on a 2-core CPU: criterion's minimum of 10 samples makes
//! this a run of several minutes.

// criterion_group! generates an undocumented function; a bench that cannot load its model should stop.
#![allow(missing_docs, clippy::unwrap_used)]

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use vln_core::PolarGoal;
use vln_models::{
    CameraFrame, DepthImage, LsegEncoderConfig, OnnxTextEncoder, OnnxVisualEncoder, PointGoalPolicy,
    PolicyConfig, Preprocess, TextEncoder, TextEncoderConfig, VisualEncoder,
};

/// The export in `$VLN_REAL_MODELS_DIR`, or None (with a message) when it is not there.
fn real_model(name: &str) -> Option<PathBuf> {
    let Some(dir) = std::env::var_os("VLN_REAL_MODELS_DIR") else {
        println!("VLN_REAL_MODELS_DIR is not set: run scripts/real_models.sh first; skipping {name}");
        return None;
    };
    let path = PathBuf::from(dir).join(name);
    if !path.is_file() {
        println!("{} is missing; skipping", path.display());
        return None;
    }
    Some(path)
}

fn lseg(c: &mut Criterion) {
    let Some(model_path) = real_model("lseg_random_480.onnx") else { return };
    let mut group = c.benchmark_group("real_lseg_vit_l16_480");
    group.sample_size(10).measurement_time(Duration::from_secs(60)).warm_up_time(Duration::from_secs(1));
    let rgb: Vec<u8> = (0..640 * 480 * 3).map(|i| (i % 251) as u8).collect();
    for preprocess in [Preprocess::Letterbox, Preprocess::Windows] {
        let config = LsegEncoderConfig { model_path: model_path.clone(), preprocess, ..Default::default() };
        let mut encoder = OnnxVisualEncoder::load(&config).unwrap();
        group.bench_function(format!("640x480 frame, {preprocess:?}"), |b| {
            b.iter(|| {
                let frame = CameraFrame { width: 640, height: 480, rgb: black_box(&rgb), object_ids: None };
                let features = encoder.encode(&frame).unwrap();
                encoder.recycle(features);
            })
        });
    }
    group.finish();
}

fn clip_text(c: &mut Criterion) {
    let Some(model_path) = real_model("clip_text_random.onnx") else { return };
    let config = TextEncoderConfig { model_path, ..Default::default() };
    let mut encoder = OnnxTextEncoder::load(&config).unwrap();
    // The mapper's default layer: what a query of the semantic layer embeds.
    let labels = vln_core::MAP_LAYER_LABELS;
    let mut group = c.benchmark_group("real_clip_text_vit_b32");
    group.sample_size(20);
    // The cache would answer every run after the first: each iteration starts without it.
    group.bench_function("one label", |b| {
        b.iter(|| {
            encoder.clear_cache();
            encoder.encode(black_box(&["the green chair"])).unwrap()
        })
    });
    group.bench_function("20 labels, one batch", |b| {
        b.iter(|| {
            encoder.clear_cache();
            encoder.encode(black_box(&labels)).unwrap()
        })
    });
    group.finish();
}

fn ddppo(c: &mut Criterion) {
    let Some(model_path) = real_model("ddppo_random.onnx") else { return };
    let mut policy = PointGoalPolicy::load(&PolicyConfig { model_path, ..Default::default() }).unwrap();
    let depth: Vec<f32> = (0..640 * 480).map(|i| (i % 500) as f32 * 0.01).collect();
    let goal = PolarGoal { rho_m: 2.0, phi_rad: 0.3 };
    let mut group = c.benchmark_group("real_ddppo_resnet50");
    group.sample_size(20);
    group.bench_function("policy step, 640x480 depth", |b| {
        b.iter(|| {
            policy.step(&DepthImage { width: 640, height: 480, depth_m: black_box(&depth) }, goal).unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, lseg, clip_text, ddppo);
criterion_main!(benches);
