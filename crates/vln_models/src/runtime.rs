//! ONNX Runtime wiring: the one place that finds `libonnxruntime.so`, initialises `ort` once per
//! process, and opens sessions on the configured execution provider.
//!
//! The library is searched, in order, at:
//! 1. `ORT_DYLIB_PATH` (an explicit choice: when it is set and the file is missing, that is an error
//!    rather than a silent fallback to another copy);
//! 2. the repository's fetched copy `.vendor/onnxruntime/libonnxruntime.so`, located from this crate's
//!    source folder at build time (`CARGO_MANIFEST_DIR/../..`);
//! 3. next to the running executable, and the `.vendor` copy two or three folders above it (the
//!    repository root seen from `target/<profile>/` or `target/<profile>/deps/`).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::ep::ExecutionProvider as _;
use ort::session::Session;
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// File name of the library on Linux.
pub const LIBRARY_FILE: &str = "libonnxruntime.so";
/// Environment variable naming the library file (read by `ort` too).
pub const LIBRARY_ENV: &str = "ORT_DYLIB_PATH";
/// The repository-relative folder the setup script fetches the library into.
pub const VENDOR_DIR: &str = ".vendor/onnxruntime";

/// Which ONNX Runtime execution provider runs a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutionProvider {
    /// The CPU provider, in every build of ONNX Runtime.
    #[default]
    Cpu,
    /// NVIDIA CUDA (the onnxruntime-gpu library, CUDA and cuDNN installed).
    Cuda,
    /// NVIDIA TensorRT (the onnxruntime-gpu library with TensorRT installed).
    Tensorrt,
}

impl ExecutionProvider {
    /// The name used in configs and messages.
    pub fn config_name(self) -> &'static str {
        match self {
            ExecutionProvider::Cpu => "cpu",
            ExecutionProvider::Cuda => "cuda",
            ExecutionProvider::Tensorrt => "tensorrt",
        }
    }
}

/// How sessions are created: part of every model config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RuntimeOptions {
    /// Execution provider; a provider the loaded library lacks is an error at load, never a silent
    /// fallback to the CPU.
    pub execution_provider: ExecutionProvider,
    /// GPU index for cuda / tensorrt.
    pub device_id: i32,
    /// Threads inside one operator; 0 lets ONNX Runtime choose (one per core).
    pub intra_threads: usize,
}

impl Default for RuntimeOptions {
    fn default() -> Self {
        Self { execution_provider: ExecutionProvider::Cpu, device_id: 0, intra_threads: 0 }
    }
}

/// The candidate library paths, in search order, given the value of `ORT_DYLIB_PATH` (if set), the
/// crate's source folder at build time and the running executable. Pure, for testing.
pub fn library_candidates(
    env_value: Option<&str>,
    manifest_dir: &Path,
    executable: Option<&Path>,
) -> Vec<PathBuf> {
    if let Some(value) = env_value.filter(|v| !v.is_empty()) {
        return vec![PathBuf::from(value)];
    }
    let mut candidates = Vec::new();
    if let Some(repo) = manifest_dir.parent().and_then(Path::parent) {
        candidates.push(repo.join(VENDOR_DIR).join(LIBRARY_FILE));
    }
    if let Some(exe_dir) = executable.and_then(Path::parent) {
        candidates.push(exe_dir.join(LIBRARY_FILE));
        for up in [2usize, 3] {
            let mut dir = Some(exe_dir);
            for _ in 0..up {
                dir = dir.and_then(Path::parent);
            }
            if let Some(root) = dir {
                candidates.push(root.join(VENDOR_DIR).join(LIBRARY_FILE));
            }
        }
    }
    candidates
}

/// The first candidate that exists, or the error saying where we looked and how to fetch it.
pub fn locate_library(candidates: &[PathBuf]) -> Result<PathBuf, ModelError> {
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| ModelError::RuntimeLibraryMissing {
        searched: candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
    })
}

/// Finds the library from the real environment.
pub fn find_library() -> Result<PathBuf, ModelError> {
    locate_library(&default_candidates())
}

fn default_candidates() -> Vec<PathBuf> {
    let env_value = std::env::var(LIBRARY_ENV).ok();
    let exe = std::env::current_exe().ok();
    library_candidates(env_value.as_deref(), Path::new(env!("CARGO_MANIFEST_DIR")), exe.as_deref())
}

/// The process-wide ONNX Runtime environment.
struct Runtime {
    environment: Environment,
    path: PathBuf,
}

/// Why the one initialisation failed (kept so every later caller gets the same error).
enum InitFailure {
    Missing { searched: String },
    Load { path: PathBuf, reason: String },
}

static RUNTIME: OnceLock<Result<Runtime, InitFailure>> = OnceLock::new();

fn runtime() -> Result<&'static Runtime, ModelError> {
    let result = RUNTIME.get_or_init(|| {
        let candidates = default_candidates();
        let Some(path) = candidates.iter().find(|p| p.is_file()).cloned() else {
            return Err(InitFailure::Missing {
                searched: candidates.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
            });
        };
        init_from_path(&path).map_err(|reason| InitFailure::Load { path, reason })
    });
    match result {
        Ok(runtime) => Ok(runtime),
        Err(InitFailure::Missing { searched }) => {
            Err(ModelError::RuntimeLibraryMissing { searched: searched.clone() })
        }
        Err(InitFailure::Load { path, reason }) => {
            Err(ModelError::RuntimeLoad { path: path.clone(), reason: reason.clone() })
        }
    }
}

fn init_from_path(path: &Path) -> Result<Runtime, String> {
    let builder = ort::init_from(path).map_err(|e| e.to_string())?;
    let environment = builder.with_name("vln_models").build().map_err(|e| e.to_string())?;
    tracing::info!(library = %path.display(), "ONNX Runtime loaded");
    Ok(Runtime { environment, path: path.to_path_buf() })
}

/// Loads the library (once per process) and returns its path: a cheap way to fail early with the
/// message saying how to fetch it.
pub fn ensure_loaded() -> Result<PathBuf, ModelError> {
    runtime().map(|r| r.path.clone())
}

/// Names of the providers among cpu / cuda / tensorrt that the loaded library has.
pub fn available_providers() -> Result<Vec<&'static str>, ModelError> {
    runtime()?;
    let mut names = Vec::new();
    for (provider, available) in [
        (ExecutionProvider::Cpu, ort::ep::CPU::is_available()),
        (ExecutionProvider::Cuda, ort::ep::CUDA::is_available()),
        (ExecutionProvider::Tensorrt, ort::ep::TensorRT::is_available()),
    ] {
        if available.map_err(|e| ModelError::ort("listing execution providers", e))? {
            names.push(provider.config_name());
        }
    }
    Ok(names)
}

/// Opens a session for the model file at `path` with `options`. `kind` and `hint` only shape the
/// error when the file is missing. The contract is checked by the caller ([`crate::contract`]).
pub fn open_session(
    path: &Path,
    options: &RuntimeOptions,
    kind: &str,
    hint: &str,
) -> Result<Session, ModelError> {
    if !path.is_file() {
        return Err(ModelError::ModelFileMissing {
            kind: kind.to_string(),
            path: path.to_path_buf(),
            hint: hint.to_string(),
        });
    }
    let runtime = runtime()?;
    let asked = options.execution_provider;
    let available = available_providers()?;
    if !available.contains(&asked.config_name()) {
        return Err(ModelError::ExecutionProviderUnavailable {
            asked: asked.config_name().to_string(),
            available: available.join(", "),
        });
    }
    let context = format!("opening {kind} model {}", path.display());
    let mut builder = Session::builder(&runtime.environment).map_err(|e| ModelError::ort(&context, e))?;
    // Each run's tensors come from the CPU arena, which keeps freed memory for the next run; ort's
    // CPU provider leaves the arena off, and the memory pattern plans one fresh block per run. With
    // both defaults an LSeg-sized encoder (512 x 240 x 240 out) touched 345 MB of fresh pages per
    // frame: `vln map` on lab_corner.bag with the generated palette encoder took 219 ms per frame
    // of features and 2.7 M page faults, 87 ms and 0.11 M with the arena and no pattern.
    builder = builder.with_memory_pattern(false).map_err(|e| ModelError::ort(&context, e))?;
    if options.intra_threads > 0 {
        builder =
            builder.with_intra_threads(options.intra_threads).map_err(|e| ModelError::ort(&context, e))?;
    }
    let provider = match asked {
        ExecutionProvider::Cpu => ort::ep::CPU::default().with_arena_allocator(true).build(),
        ExecutionProvider::Cuda => ort::ep::CUDA::default().with_device_id(options.device_id).build(),
        ExecutionProvider::Tensorrt => ort::ep::TensorRT::default().with_device_id(options.device_id).build(),
    };
    builder = builder.with_execution_providers([provider.error_on_failure()]).map_err(|e| {
        ModelError::ExecutionProviderFailed { asked: asked.config_name().to_string(), reason: e.to_string() }
    })?;
    let session = builder.commit_from_file(path).map_err(|e| ModelError::ort(&context, e))?;
    tracing::info!(kind, model = %path.display(), provider = asked.config_name(), "model loaded");
    Ok(session)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explicit_env_path_is_the_only_candidate() {
        let c = library_candidates(
            Some("/opt/ort/libonnxruntime.so"),
            Path::new("/repo/crates/vln_models"),
            None,
        );
        assert_eq!(c, vec![PathBuf::from("/opt/ort/libonnxruntime.so")]);
    }

    #[test]
    fn repo_copy_then_executable_neighbourhood() {
        let c = library_candidates(
            None,
            Path::new("/repo/crates/vln_models"),
            Some(Path::new("/repo/target/release/vln_mapper")),
        );
        assert_eq!(c[0], PathBuf::from("/repo/.vendor/onnxruntime/libonnxruntime.so"));
        assert_eq!(c[1], PathBuf::from("/repo/target/release/libonnxruntime.so"));
        assert_eq!(c[2], PathBuf::from("/repo/.vendor/onnxruntime/libonnxruntime.so"));
        assert_eq!(c[3], PathBuf::from("/.vendor/onnxruntime/libonnxruntime.so"));
    }

    #[test]
    fn missing_library_error_says_how_to_fetch_it() {
        let err = locate_library(&[PathBuf::from("/nonexistent/libonnxruntime.so")]).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("scripts/setup.sh"), "{text}");
        assert!(text.contains("/nonexistent/libonnxruntime.so"), "{text}");
        assert!(text.contains("ORT_DYLIB_PATH"), "{text}");
    }

    #[test]
    fn provider_names_parse_from_config() {
        let p: ExecutionProvider = serde_json::from_str("\"tensorrt\"").unwrap();
        assert_eq!(p, ExecutionProvider::Tensorrt);
        assert!(serde_json::from_str::<ExecutionProvider>("\"rocm\"").is_err());
        let o: RuntimeOptions = serde_json::from_str("{\"execution_provider\": \"cuda\"}").unwrap();
        assert_eq!(o.execution_provider, ExecutionProvider::Cuda);
        assert_eq!(o.intra_threads, 0);
        assert!(serde_json::from_str::<RuntimeOptions>("{\"provider\": \"cuda\"}").is_err());
    }
}
