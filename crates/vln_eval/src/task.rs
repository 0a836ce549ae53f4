//! Task files (DESIGN.md "World and task files"): each task starts the robot at `start` (x, y,
//! yaw in degrees, world frame), gives it the instruction, and scores where it stops against
//! `goal` (x, y, world frame). Unknown fields are errors; everything beyond the required fields
//! has a default.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use vln_sim::SimConfig;

use crate::score::{Checkpoint, GoalRegion};
use crate::EvalError;

/// A task file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// The world: a name (looked up as `config/worlds/NAME.yaml`) or a path (relative to the
    /// task file's folder, then to the working directory). `vln eval --world` overrides it.
    #[serde(default)]
    pub world: Option<String>,
    /// A task succeeds when the robot stops within this distance of the goal, metres.
    #[serde(default = "default_success_radius")]
    pub success_radius_m: f64,
    /// Default step limit of a task (moving actions), when the task has none.
    #[serde(default = "default_max_steps")]
    pub max_steps: u32,
    /// Base seed: task `i` runs with `seed + i` unless it has its own.
    #[serde(default)]
    pub seed: u64,
    /// The simulated LoCoBot (noise levels, camera): any subset of `vln_sim::SimConfig`, laid over
    /// the profile's settings ([`TaskFile::sim_config`]); its `seed` is replaced per task.
    #[serde(default)]
    pub sim: serde_yaml::Value,
    /// The tasks.
    pub tasks: Vec<Task>,
}

/// One task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// A unique name.
    pub id: String,
    /// The instruction given to the robot.
    pub instruction: String,
    /// Start pose in the world: x (m), y (m), yaw (deg, counter-clockwise from +x).
    pub start: [f64; 3],
    /// The point goal in the world, metres: the distance the tables report is measured to it.
    pub goal: [f64; 2],
    /// Where the robot must end ([`GoalRegion`], world frame); without one, within the success
    /// radius of `goal`.
    #[serde(default)]
    pub region: Option<GoalRegion>,
    /// Steps of the plan whose end is checked too (multi-step instructions).
    #[serde(default)]
    pub checkpoints: Vec<Checkpoint>,
    /// This task's success radius around `goal` (tasks without a region), metres; default the
    /// file's.
    #[serde(default)]
    pub success_radius_m: Option<f64>,
    /// Pure motion: the distance the instruction asks for, metres; the result then reports the
    /// distance really travelled and its error, as the paper's Table I does.
    #[serde(default)]
    pub distance_m: Option<f64>,
    /// Step limit (moving actions) of this task.
    #[serde(default)]
    pub max_steps: Option<u32>,
    /// Seed of this task's noise.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Experiment group for the summary tables (e.g. `pure_motion`, `landmark`, `complex`);
    /// defaults to the id up to its last `-`.
    #[serde(default)]
    pub group: Option<String>,
}

fn default_success_radius() -> f64 {
    1.0
}

fn default_max_steps() -> u32 {
    500
}

impl Task {
    /// The task's group for the summary.
    pub fn group(&self) -> String {
        self.group.clone().unwrap_or_else(|| match self.id.rsplit_once('-') {
            Some((head, _)) => head.to_owned(),
            None => self.id.clone(),
        })
    }
}

impl TaskFile {
    /// Parses and checks a task file's text; `file` names it in errors.
    pub fn from_yaml_str(text: &str, file: Option<&Path>) -> Result<Self, EvalError> {
        let name = file.map(|f| f.display().to_string());
        let parsed: TaskFile = serde_yaml::from_str(text).map_err(|e| EvalError::TaskSyntax {
            file: name.clone(),
            line: e.location().map(|l| l.line()),
            message: e.to_string(),
        })?;
        parsed.validate().map_err(|(field, reason)| EvalError::TaskInvalid { file: name, field, reason })?;
        Ok(parsed)
    }

    /// Reads and checks a task file.
    pub fn from_path(path: &Path) -> Result<Self, EvalError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| EvalError::Io { path: path.display().to_string(), source })?;
        Self::from_yaml_str(&text, Some(path))
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let err = |field: String, reason: &str| Err((field, reason.to_owned()));
        if !(self.success_radius_m.is_finite() && self.success_radius_m > 0.0) {
            return err("success_radius_m".into(), "must be positive");
        }
        if self.max_steps == 0 {
            return err("max_steps".into(), "must be at least 1");
        }
        if self.tasks.is_empty() {
            return err("tasks".into(), "the file has no tasks");
        }
        sim_config_over(&serde_yaml::Value::Null, &self.sim).map_err(|e| ("sim".to_owned(), e))?;
        for (i, t) in self.tasks.iter().enumerate() {
            let at = |f: &str| format!("tasks[{i}].{f} ({:?})", t.id);
            if t.id.trim().is_empty() {
                return err(format!("tasks[{i}].id"), "must not be empty");
            }
            if self.tasks[..i].iter().any(|o| o.id == t.id) {
                return err(at("id"), "is used by an earlier task");
            }
            if t.instruction.trim().is_empty() {
                return err(at("instruction"), "must not be empty");
            }
            if !t.start.iter().all(|v| v.is_finite()) {
                return err(at("start"), "must be three finite numbers [x, y, yaw_deg]");
            }
            if !t.goal.iter().all(|v| v.is_finite()) {
                return err(at("goal"), "must be two finite numbers [x, y]");
            }
            if t.max_steps == Some(0) {
                return err(at("max_steps"), "must be at least 1");
            }
            if t.success_radius_m.is_some_and(|r| !(r.is_finite() && r > 0.0)) {
                return err(at("success_radius_m"), "must be positive");
            }
            if t.distance_m.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
                return err(at("distance_m"), "must be positive");
            }
        }
        Ok(())
    }

    /// Where the world file of `world` is: an existing path as given or relative to `base` (the
    /// task file's folder), else `config/worlds/NAME.yaml` under `base`'s ancestors or the
    /// working directory.
    pub fn resolve_world(world: &str, base: Option<&Path>) -> Result<PathBuf, EvalError> {
        let mut candidates = vec![PathBuf::from(world)];
        let named = format!("config/worlds/{world}.yaml");
        if let Some(base) = base {
            candidates.push(base.join(world));
            for dir in base.ancestors() {
                candidates.push(dir.join(&named));
            }
        }
        candidates.push(PathBuf::from(&named));
        candidates
            .iter()
            .find(|p| p.is_file())
            .cloned()
            .ok_or_else(|| EvalError::WorldNotFound { world: world.to_owned(), tried: candidates })
    }

    /// The simulator's config for this file under `profile`: the defaults, then the profile's
    /// `sim`, then this file's `sim`.
    pub fn sim_config(&self, profile: Option<&crate::Profile>) -> Result<SimConfig, EvalError> {
        let lower = profile.map_or(serde_yaml::Value::Null, |p| p.file.sim.clone());
        sim_config_over(&lower, &self.sim).map_err(|reason| EvalError::TaskInvalid {
            file: None,
            field: "sim".into(),
            reason,
        })
    }

    /// Seed of task `index`.
    pub fn seed_of(&self, index: usize) -> u64 {
        self.tasks.get(index).and_then(|t| t.seed).unwrap_or(self.seed.wrapping_add(index as u64))
    }

    /// Success radius of task `index` (its own, else the file's).
    pub fn success_radius_of(&self, index: usize) -> f64 {
        self.tasks.get(index).and_then(|t| t.success_radius_m).unwrap_or(self.success_radius_m)
    }

    /// Step limit of task `index`.
    pub fn max_steps_of(&self, index: usize) -> u32 {
        self.tasks.get(index).and_then(|t| t.max_steps).unwrap_or(self.max_steps)
    }
}

/// `upper` laid over `lower` (each any subset of `SimConfig`, or null), over the defaults.
pub(crate) fn sim_config_over(
    lower: &serde_yaml::Value,
    upper: &serde_yaml::Value,
) -> Result<SimConfig, String> {
    let json = |v: &serde_yaml::Value| match v {
        serde_yaml::Value::Null => Ok(serde_json::Value::Object(serde_json::Map::new())),
        v => serde_json::to_value(v).map_err(|e| e.to_string()),
    };
    let mut merged = json(lower)?;
    vln_core::layered::merge_over(&mut merged, &json(upper)?);
    let config: SimConfig = serde_json::from_value(merged).map_err(|e| e.to_string())?;
    config.validate().map_err(|e| e.to_string())?;
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str =
        "tasks:\n  - {id: a-1, instruction: go forward 1 m, start: [1, 1, 0], goal: [2, 1]}\n";

    #[test]
    fn defaults_fill_in_and_groups_come_from_ids() {
        let f = TaskFile::from_yaml_str(MINIMAL, None).unwrap();
        assert_eq!(f.success_radius_m, 1.0);
        assert_eq!(f.max_steps_of(0), 500);
        assert_eq!(f.seed_of(0), 0);
        assert_eq!(f.tasks[0].group(), "a");
        assert_eq!(f.sim_config(None).unwrap(), SimConfig::default());
    }

    #[test]
    fn unknown_fields_and_bad_values_name_the_field() {
        let e = TaskFile::from_yaml_str(&MINIMAL.replace("goal", "gaol"), None).unwrap_err().to_string();
        assert!(e.contains("gaol") && e.contains("line"), "{e}");
        let e = TaskFile::from_yaml_str(&format!("succes_radius_m: 1\n{MINIMAL}"), None).unwrap_err();
        assert!(e.to_string().contains("succes_radius_m"), "{e}");
        let e = TaskFile::from_yaml_str(&format!("{MINIMAL}{}", &MINIMAL[7..]), None).unwrap_err();
        assert!(e.to_string().contains("tasks[1].id"), "{e}");
        let e = TaskFile::from_yaml_str(&MINIMAL.replace("[2, 1]", "[2, .nan]"), None).unwrap_err();
        assert!(e.to_string().contains("tasks[0].goal"), "{e}");
        let e = TaskFile::from_yaml_str("tasks: []\n", None).unwrap_err();
        assert!(e.to_string().contains("no tasks"), "{e}");
        let e = TaskFile::from_yaml_str(&format!("sim: {{actuation: {{forward_scal: 1}}}}\n{MINIMAL}"), None)
            .unwrap_err();
        assert!(e.to_string().contains("forward_scal"), "{e}");
    }
}
