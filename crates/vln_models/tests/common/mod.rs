//! Shared helpers of the integration tests: where the generated test models are, and their
//! reference outputs computed by Python onnxruntime.

// Test helpers: a malformed reference file should stop the test.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::PathBuf;

/// The folder of the generated test models (VLN_TEST_MODELS_DIR, set by .cargo/config.toml, else
/// the repository's models/generated). Fails loudly when the generator has not been run.
pub fn models_dir() -> PathBuf {
    let dir = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/generated"));
    assert!(
        dir.join("reference.json").is_file(),
        "the generated test models are missing in {}: run `python3 models/make_test_models.py` \
         (needs the PyPI packages onnx, numpy, onnxruntime; scripts/setup.sh and CI run it)",
        dir.display()
    );
    dir
}

/// A generated model file.
pub fn model(name: &str) -> PathBuf {
    let path = models_dir().join(name);
    assert!(path.is_file(), "{} is missing: run `python3 models/make_test_models.py`", path.display());
    path
}

/// The reference outputs.
pub fn reference() -> serde_json::Value {
    let path = models_dir().join("reference.json");
    let text = std::fs::read_to_string(&path).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of numbers as f32.
pub fn f32s(value: &serde_json::Value) -> Vec<f32> {
    value.as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32).collect()
}

/// A JSON array of integers.
pub fn i64s(value: &serde_json::Value) -> Vec<i64> {
    value.as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect()
}

/// Largest absolute difference, after checking the lengths agree.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "lengths differ");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Dot product.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
