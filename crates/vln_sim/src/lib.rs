//! The simulated LoCoBot, the stand-in for the robot in every test and in `vln eval`: world files
//! (rooms of labelled boxes and cylinders), a D435 renderer (RGB, aligned depth in millimetres with
//! stereo-like noise, ground-truth label ids) and the Kobuki base's kinematics (discrete actions and
//! velocity commands with actuation noise, exact collisions, drifting odometry). It is a pure core:
//! time is injected, all randomness comes from one seed, and ROS publishing lives in the node.

pub mod collision;
pub mod config;
pub mod habitat_noise;
pub mod render;
pub mod sim;
pub mod world;

pub use collision::{object_footprint, Footprint, Obstacle};
pub use config::{
    ActuationConfig, ActuationNoiseModel, CameraConfig, DepthNoiseConfig, DepthNoiseModel, HabitatController,
    HeadingSource, OdometryConfig, SimConfig,
};
pub use render::{Frame, Gray16Image, Renderer};
pub use sim::{world_from_camera, Bumper, MotionOutcome, Odometry, Simulator};
pub use vln_core::DiscreteAction;
pub use world::{Object, Shape, Wall, World, FIRST_OBJECT_ID, LABEL_FLOOR, LABEL_NONE, LABEL_WALL};

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The world file is not valid YAML for the world format (unknown field, wrong type, ...).
    #[error("{}world file{}: {message}", file.as_deref().map(|f| format!("{f}: ")).unwrap_or_default(), line.map(|l| format!(" line {l}{}", column.map(|c| format!(" column {c}")).unwrap_or_default())).unwrap_or_default())]
    WorldSyntax {
        /// The file, when read from one.
        file: Option<String>,
        /// 1-based line of the error, when known.
        line: Option<usize>,
        /// 1-based column of the error, when known.
        column: Option<usize>,
        /// serde_yaml's message (it names the field).
        message: String,
    },
    /// The world file parses but describes an impossible room.
    #[error("{}world file{}: {field}: {reason}", file.as_deref().map(|f| format!("{f}: ")).unwrap_or_default(), line.map(|l| format!(" line {l}")).unwrap_or_default())]
    WorldInvalid {
        /// The file, when read from one.
        file: Option<String>,
        /// 1-based line of the offending entry, when found.
        line: Option<usize>,
        /// The field, e.g. `objects[2].size ("box")`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration value the simulator cannot work with.
    #[error("invalid simulator config: {0}")]
    InvalidConfig(String),
    /// A pose where the base's disk overlaps a wall or an object.
    #[error("the base at ({x_m:.3}, {y_m:.3}) overlaps an obstacle by {overlap_m:.3} m")]
    PoseInCollision {
        /// Position x, metres.
        x_m: f64,
        /// Position y, metres.
        y_m: f64,
        /// Depth of the overlap, metres.
        overlap_m: f64,
    },
    /// A command with values that cannot be executed (not finite, negative time step, ...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
}

impl SimError {
    /// The same error, naming the file it came from.
    pub(crate) fn in_file(self, path: &std::path::Path) -> Self {
        let name = Some(path.display().to_string());
        match self {
            SimError::WorldSyntax { line, column, message, .. } => {
                SimError::WorldSyntax { file: name, line, column, message }
            }
            SimError::WorldInvalid { line, field, reason, .. } => {
                SimError::WorldInvalid { file: name, line, field, reason }
            }
            other => other,
        }
    }
}
