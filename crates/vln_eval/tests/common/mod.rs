//! What the evaluation's integration tests share: the repository root and a runner on the
//! generated bag-of-words text encoder (the `ideal` profile's).
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use vln_eval::{EvalConfig, Runner};

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The generated test models (`VLN_TEST_MODELS_DIR`, else `models/generated`).
pub fn models_dir() -> PathBuf {
    std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("models/generated"))
}

/// A runner with the default cores and the generated bag-of-words text encoder.
pub fn runner() -> Runner {
    let models = models_dir();
    let mut config = EvalConfig::default();
    config.text_encoder.model_path = models.join("text_encoder.onnx");
    Runner::new(config).unwrap()
}
