//! Closed-loop evaluation of vln-ros in the simulated LoCoBot (`vln eval`): the task file format
//! of DESIGN.md ([`task`]), an episode runner that drives the simulator, the mapper, the
//! localizer's plan executor and the controller in one process, lockstep and seeded
//! ([`runner`]), the path metrics (SPL over the shortest path in the world's true free space,
//! [`spl`] and [`geodesic`]), and the outputs: per-task results, the summary tables of the paper's
//! experiments, the final map and the trajectory over the world as PNG ([`output`]), and a
//! report a person reads: `report.html` with the paper's tables beside ours ([`report`]). The
//! legend, scale bar and text of every PNG of the project are drawn by [`draw`]. Pure: no ROS.

pub mod draw;
pub mod geodesic;
pub mod output;
pub mod profile;
pub mod report;
pub mod runner;
pub mod score;
pub mod spl;
pub mod task;
pub mod trajectory;

pub use output::{summarise, write_map_png, write_trajectory_png, GroupSummary, Summary};
pub use profile::{Profile, ProfileFile, DEFAULT_PROFILE};
pub use report::{write_report, ReportInput, TaskImages};
pub use runner::{error_result, EpisodeRecord, EvalConfig, InProcessQuery, NodeTimings, Runner, TaskResult};
pub use score::{score, wrong_object, Checkpoint, EpisodeEnd, Footprint, GoalRegion, Score};
pub use spl::{path_metrics, PathMetrics};
pub use task::{Task, TaskFile};

/// Errors of the evaluation.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The task file is not valid YAML for the format (unknown field, wrong type, ...).
    #[error("{}task file{}: {message}", file.as_deref().map(|f| format!("{f}: ")).unwrap_or_default(), line.map(|l| format!(" line {l}")).unwrap_or_default())]
    TaskSyntax {
        /// The file, when read from one.
        file: Option<String>,
        /// 1-based line, when known.
        line: Option<usize>,
        /// serde_yaml's message (it names the field).
        message: String,
    },
    /// The task file parses but a value is unusable.
    #[error("{}task file: {field}: {reason}", file.as_deref().map(|f| format!("{f}: ")).unwrap_or_default())]
    TaskInvalid {
        /// The file, when read from one.
        file: Option<String>,
        /// The field, e.g. `tasks[2].goal ("left-of-chair-1")`.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// Neither the command line nor the task file names a world that exists.
    #[error("world {world:?} not found (tried {tried:?})")]
    WorldNotFound {
        /// The world as given.
        world: String,
        /// The paths tried.
        tried: Vec<std::path::PathBuf>,
    },
    /// A task cannot be run (its start pose is inside an obstacle, ...).
    #[error("task {task}: {reason}")]
    Task {
        /// The task's id.
        task: String,
        /// Why.
        reason: String,
    },
    /// A profile that cannot be found or read.
    #[error("profile {path}: {reason}")]
    Profile {
        /// The file (or the name looked up).
        path: String,
        /// Why.
        reason: String,
    },
    /// A configuration value out of range.
    #[error("invalid eval config: {0}")]
    Config(String),
    /// The simulator refused its world or config.
    #[error(transparent)]
    Sim(#[from] vln_sim::SimError),
    /// The mapper failed.
    #[error(transparent)]
    Map(#[from] vln_mapper::MapError),
    /// A model failed to load or run.
    #[error(transparent)]
    Model(#[from] vln_models::ModelError),
    /// The localizer refused its config or plan.
    #[error(transparent)]
    Localizer(#[from] vln_localizer::LocalizerError),
    /// The controller failed.
    #[error(transparent)]
    Controller(#[from] vln_controller::ControllerError),
    /// The embedded font could not be read.
    #[error("the embedded font: {0}")]
    Font(String),
    /// An output image could not be written.
    #[error("writing {path}: {source}")]
    Image {
        /// The file.
        path: String,
        /// Why.
        source: image::ImageError,
    },
}
