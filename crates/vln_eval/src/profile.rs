//! Evaluation profiles (`config/profiles/NAME.yaml`): how hard the simulated world is. A profile
//! sets the simulator's noise (`sim`, a partial `vln_sim::SimConfig`), the semantic stand-in
//! (`semantics`, `vln_models::SemanticsConfig`) and the text encoder whose similarities the
//! stand-in and the queries use (`text_encoder`, relative to the project root) together. In `vln eval` the layers are, lowest
//! first: the defaults, the profile, the task file's `sim:`. `roslaunch vln sim.launch
//! profile:=NAME` reads the same file; there the profile is laid over the nodes' config files
//! (`vln_ros::load_config_with_profile`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vln_models::SemanticsConfig;

use crate::EvalError;

/// The profile `vln eval` and `sim.launch` use when none is named.
pub const DEFAULT_PROFILE: &str = "paper_locobot";

/// A profile file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileFile {
    /// What the profile stands for, one or two sentences.
    pub description: String,
    /// The simulator's settings over its defaults (any subset of `SimConfig`).
    #[serde(default)]
    pub sim: serde_yaml::Value,
    /// The semantics the mapper fuses (default: ground truth).
    #[serde(default)]
    pub semantics: SemanticsConfig,
    /// The text encoder model, relative to the project root (the folder holding `config/`);
    /// unset: the evaluation's default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text_encoder: Option<PathBuf>,
}

/// A loaded profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Its name (the file stem).
    pub name: String,
    /// Where it was read from.
    pub path: PathBuf,
    /// Its content.
    pub file: ProfileFile,
}

impl Profile {
    /// Finds and reads profile `name`: a path as given, else `config/profiles/NAME.yaml` under
    /// one of `bases` (and their ancestors) or the working directory. Errors name the file and
    /// field.
    pub fn load(name: &str, bases: &[&Path]) -> Result<Self, EvalError> {
        let path = Self::resolve(name, bases)?;
        let text = std::fs::read_to_string(&path)
            .map_err(|source| EvalError::Io { path: path.display().to_string(), source })?;
        let file: ProfileFile = serde_yaml::from_str(&text)
            .map_err(|e| EvalError::Profile { path: path.display().to_string(), reason: e.to_string() })?;
        let stem = path.file_stem().map_or_else(|| name.to_owned(), |s| s.to_string_lossy().into_owned());
        let profile = Self { name: stem, path, file };
        // The sim layer must make a valid simulator config on its own.
        crate::task::sim_config_over(&profile.file.sim, &serde_yaml::Value::Null).map_err(|reason| {
            EvalError::Profile { path: profile.path.display().to_string(), reason: format!("sim: {reason}") }
        })?;
        Ok(profile)
    }

    fn resolve(name: &str, bases: &[&Path]) -> Result<PathBuf, EvalError> {
        let mut candidates = vec![PathBuf::from(name)];
        let named = format!("config/profiles/{name}.yaml");
        for base in bases {
            for dir in base.ancestors() {
                candidates.push(dir.join(&named));
            }
        }
        candidates.push(PathBuf::from(&named));
        candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| EvalError::Profile {
            path: name.to_owned(),
            reason: format!("no such profile (tried {candidates:?})"),
        })
    }

    /// The project root the profile's paths are relative to: two folders above the file
    /// (`config/profiles/NAME.yaml`).
    pub fn project_root(&self) -> PathBuf {
        let root = self.path.parent().and_then(Path::parent).and_then(Path::parent);
        root.map_or_else(PathBuf::new, Path::to_path_buf)
    }

    /// The text encoder model, made absolute against the project root.
    pub fn text_encoder_path(&self) -> Option<PathBuf> {
        let path = self.file.text_encoder.as_ref()?;
        Some(if path.is_absolute() { path.clone() } else { self.project_root().join(path) })
    }
}
