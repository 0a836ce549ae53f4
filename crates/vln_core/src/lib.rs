//! Pure geometry shared by every vln-ros node: planar poses in the odometry frame, the D435 camera
//! model and its mount on the LoCoBot, the top-down map frame (5 cm cells, origin top-left, x right,
//! y down), and injected time. Nothing here knows about ROS, ONNX or threads, so every other crate
//! (and its tests) can use it as plain data and functions. Also the one rule by which layered
//! configuration (profile under node or task settings) merges ([`layered`]), and the chamfer
//! distance transform the costmap and the frontier search share ([`chamfer`]).

pub mod action;
pub mod camera;
pub mod chamfer;
pub mod clock;
pub mod grid;
pub mod labels;
pub mod layered;
pub mod pose;
pub mod window;

pub use action::{ActionSteps, DiscreteAction};
pub use camera::{CameraMount, FeatureGrid, Intrinsics};
pub use chamfer::chamfer_distance;
pub use clock::{Clock, ManualClock, Stamp};
pub use grid::{Cell, MapFrame};
pub use labels::{MAP_LAYER_LABELS, MATTERPORT_40, MAX_QUERY_LABELS};
pub use pose::{PolarGoal, Pose2};
pub use window::{GridWindow, LabelGrid, LabelScore, Occupancy, OccupancyGrid, QueryAnswer};

/// Errors from the geometry core.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CoreError {
    /// Camera intrinsics that cannot describe a real camera.
    #[error("invalid camera intrinsics: {0}")]
    InvalidIntrinsics(String),
    /// A map resolution that is not a positive finite number.
    #[error("invalid map resolution {0} m (must be positive and finite)")]
    InvalidResolution(f64),
    /// An action index outside habitat's 0..=3.
    #[error("invalid action index {0} (0 stop, 1 move_forward, 2 turn_left, 3 turn_right)")]
    InvalidActionIndex(i64),
    /// A feature grid that cannot place a frame's pixels.
    #[error("invalid feature grid {0} (scales must be positive, offsets finite)")]
    InvalidFeatureGrid(String),
    /// Step sizes that no base can execute.
    #[error("invalid action steps: {0}")]
    InvalidSteps(String),
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(angle_rad: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut a = angle_rad.rem_euclid(two_pi);
    if a > std::f64::consts::PI {
        a -= two_pi;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_range() {
        use std::f64::consts::PI;
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(2.0 * PI)).abs() < 1e-12);
        assert!((wrap_angle(-3.0 * PI) - PI).abs() < 1e-12);
    }
}
