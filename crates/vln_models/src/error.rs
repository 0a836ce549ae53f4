//! The error type of this crate.

use std::path::PathBuf;

/// Everything that can go wrong when finding the runtime, loading a model or running it.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The ONNX Runtime shared library was not found at any of the places searched.
    #[error(
        "ONNX Runtime library not found (looked for {searched}); run `scripts/setup.sh` to fetch it into \
         .vendor/onnxruntime/, or set ORT_DYLIB_PATH to a libonnxruntime.so of version 1.31 or newer"
    )]
    RuntimeLibraryMissing {
        /// The paths that were tried, in order, joined for display.
        searched: String,
    },
    /// The library was found but could not be loaded or initialised.
    #[error(
        "ONNX Runtime library {path} could not be loaded: {reason} (run `scripts/setup.sh` to fetch a \
         matching copy, or point ORT_DYLIB_PATH at a libonnxruntime.so of version 1.31 or newer)"
    )]
    RuntimeLoad {
        /// The library file.
        path: PathBuf,
        /// What ONNX Runtime or the loader said.
        reason: String,
    },
    /// The configured execution provider is not compiled into the loaded ONNX Runtime library.
    #[error(
        "execution provider `{asked}` is not available in the loaded ONNX Runtime library (available: \
         {available}); use `cpu`, or install a library built with it (e.g. the onnxruntime-gpu wheel's \
         libonnxruntime.so for cuda / tensorrt) and point ORT_DYLIB_PATH at it"
    )]
    ExecutionProviderUnavailable {
        /// The provider asked for in the config.
        asked: String,
        /// The providers the library has, joined for display.
        available: String,
    },
    /// The execution provider is compiled in but failed to start (missing CUDA libraries, no GPU...).
    #[error("execution provider `{asked}` failed to start: {reason}")]
    ExecutionProviderFailed {
        /// The provider asked for in the config.
        asked: String,
        /// What ONNX Runtime said.
        reason: String,
    },
    /// A model file does not exist.
    #[error("{kind} model file {path} does not exist ({hint})")]
    ModelFileMissing {
        /// The model kind, for the message.
        kind: String,
        /// The missing path.
        path: PathBuf,
        /// How to get the file.
        hint: String,
    },
    /// A model's inputs or outputs do not match its contract.
    #[error("{kind} model {path}: tensor `{tensor}`: expected {expected}, found {actual}")]
    ContractViolation {
        /// The model kind.
        kind: String,
        /// The model file.
        path: PathBuf,
        /// The tensor's name.
        tensor: String,
        /// What the contract expects (dtype and shape).
        expected: String,
        /// What the model declares.
        actual: String,
    },
    /// ONNX Runtime failed (session creation, running, extracting an output).
    #[error("ONNX Runtime error while {context}: {message}")]
    Ort {
        /// What was being done.
        context: String,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The tokenizer could not be built or failed on a text.
    #[error("tokenizer: {0}")]
    Tokenizer(String),
    /// An input handed to a model wrapper is malformed (sizes that do not match, empty images...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A configuration value is out of range.
    #[error("invalid config: {0}")]
    Config(String),
    /// Reading a file failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl ModelError {
    /// Wraps an `ort` error with what was being done.
    pub(crate) fn ort(context: impl Into<String>, error: impl std::fmt::Display) -> Self {
        ModelError::Ort { context: context.into(), message: error.to_string() }
    }
}
