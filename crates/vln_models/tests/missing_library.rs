//! When the ONNX Runtime library cannot be found, loading fails with a message saying how to fetch
//! it. (Its own test binary: the runtime is initialised once per process.)

// Test helpers outside #[test] functions unwrap too.
#![allow(clippy::unwrap_used)]

use vln_models::{runtime, ModelError};

#[test]
fn missing_runtime_library_says_how_to_fetch_it() {
    // The only test in this binary, so changing the environment cannot race another test.
    std::env::set_var(runtime::LIBRARY_ENV, "/nonexistent/onnxruntime/libonnxruntime.so");
    let err = runtime::ensure_loaded().unwrap_err();
    assert!(matches!(err, ModelError::RuntimeLibraryMissing { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("scripts/setup.sh"), "{text}");
    assert!(text.contains("/nonexistent/onnxruntime/libonnxruntime.so"), "{text}");
    // every later use reports the same
    let again = runtime::available_providers().unwrap_err();
    assert!(matches!(again, ModelError::RuntimeLibraryMissing { .. }), "{again}");
}
