//! The local controller's pure core: it turns a point goal into one of habitat's four discrete
//! actions per step. The built-in [`MapController`] re-plans a shortest path (8-connected A*) on
//! the mapper's occupancy grid at every step, with obstacles inflated by the robot's radius and
//! unobserved cells at a cost, and never drives forward into an obstacle within the forward sweep;
//! [`PolicyController`] asks a learned [`PointGoalPolicy`] (DD-PPO, plugged in by an adapter)
//! instead. Both stop with a [`Reason`]: goal reached, goal in an obstacle, unreachable, step limit.
//! Nothing here knows about ROS; the `vln_controller` node feeds [`Observation`]s to a
//! [`LocalController`].
//!
//! ```
//! use vln_controller::{ControllerConfig, DiscreteAction, LocalController, MapController, Observation};
//! use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, PolarGoal, Pose2};
//!
//! let frame = MapFrame::new(0.05, 10.0, 10.0).map_err(|e| e.to_string())?;
//! let grid = OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 200, 200, Occupancy::Free);
//! let mut controller: Box<dyn LocalController> = Box::new(MapController::new(ControllerConfig::default())?);
//! // On a new /vln/goal: convert it once to the odometry frame, and reset the step count.
//! let pose = Pose2::new(0.0, 0.0, 0.0);
//! let goal = PolarGoal { rho_m: 2.0, phi_rad: 0.0 };
//! let goal_in_odom = pose.point_from_base(goal.point_in_base());
//! controller.reset();
//! // After each /vln/action_done and a newer map: one decision, published as /vln/action.
//! let obs = Observation { pose, goal_in_odom, occupancy: Some(&grid), depth: None };
//! let decision = controller.decide(&obs)?;
//! assert_eq!(decision.action, DiscreteAction::MoveForward);
//! assert!(!decision.reason.is_terminal());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod action;
pub mod config;
pub mod contact;
pub mod controller;
pub mod costmap;
pub mod follower;
pub mod planner;
pub mod policy;

pub use action::{ActionSteps, DiscreteAction};
pub use config::{ControllerConfig, PlannerConfig, MAX_FINAL_STEPS, MIN_FINAL_STEP_M};
pub use contact::{BumperSide, ContactConfig, ContactLayer};
pub use controller::{turn_to_heading, Decision, LocalController, MapController, Observation, Reason};
pub use costmap::{forward_sweep_hit, CellClass, Costmap};
pub use follower::{FollowGoal, GoalFollower, Outcome};
pub use planner::{plan, Path, PlanFailure};
pub use policy::{DepthView, PointGoalPolicy, PolicyController, PolicyInput};

/// Errors of the controller core.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// A config value out of range.
    #[error("invalid controller config: {0}")]
    InvalidConfig(String),
    /// An input (pose, goal, grid, depth) that cannot be used.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// An input the controller needs was not given.
    #[error("missing input: {0}")]
    MissingInput(&'static str),
    /// A core type refused its input (an action index outside 0..=3, ...).
    #[error(transparent)]
    Core(#[from] vln_core::CoreError),
    /// The robot, the goal and the map span more cells than the planner is allowed to search.
    #[error("planning area of {cells} cells exceeds the limit of {max}")]
    PlanAreaTooLarge {
        /// Cells the area would hold.
        cells: usize,
        /// The configured limit.
        max: usize,
    },
    /// The point-goal policy failed.
    #[error("point-goal policy failed: {0}")]
    Policy(Box<dyn std::error::Error + Send + Sync>),
}
