//! The decision step: one discrete action per call, with the reason for it. The map controller
//! re-plans on every call; both controllers share the [`LocalController`] seam so the node can hold
//! either behind one box.

use serde::{Deserialize, Serialize};
use vln_core::{OccupancyGrid, Pose2};

use crate::contact::{BumperSide, ContactLayer};
use crate::costmap::forward_sweep_hit;
use crate::planner::{plan, Path, PlanFailure};
use crate::policy::DepthView;
use crate::{ControllerConfig, ControllerError, DiscreteAction, MAX_FINAL_STEPS, MIN_FINAL_STEP_M};

/// Why the controller chose its action. Terminal reasons come with `Stop`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Reason {
    /// Within the goal radius of the goal.
    GoalReached {
        /// Remaining distance to the goal, metres.
        distance_m: f64,
    },
    /// The goal lies in an obstacle; the robot reached the nearest free cell instead.
    NearestFreeReached {
        /// Remaining distance to the requested goal, metres.
        distance_m: f64,
    },
    /// The goal and every cell near it are obstacles (or too close to one).
    GoalInObstacle,
    /// No path connects the robot to the goal.
    Unreachable,
    /// The step limit for this goal ran out (the paper's timeout).
    StepLimit {
        /// Steps taken for this goal.
        steps: u32,
    },
    /// Turning towards the path's look-ahead point.
    TurnToPath {
        /// Bearing of the look-ahead point, radians, positive to the left.
        heading_error_rad: f64,
    },
    /// Inside the goal radius, a shortened forward step onto the goal (`final_step_radius_m`).
    FinalStep {
        /// The distance to drive, metres (the goal's distance along the heading).
        forward_m: f64,
        /// Distance to the goal before the step, metres.
        distance_m: f64,
    },
    /// Driving along the path.
    FollowPath {
        /// Remaining path length, metres.
        path_length_m: f64,
    },
    /// The path points ahead but an obstacle is within the forward sweep: turn instead.
    ForwardBlocked {
        /// Bearing of the look-ahead point, radians.
        heading_error_rad: f64,
    },
    /// After a blocked forward step: still turning the same way until a step ahead is clear.
    EscapeTurn {
        /// Turns made since forward was blocked.
        turns: u32,
    },
    /// After a blocked forward step: the first clear step, wherever the path points.
    EscapeForward,
    /// Turning in place towards a heading goal (turns, `face`, look-around).
    TurnToHeading {
        /// Signed rotation still to do, radians, positive to the left.
        heading_error_rad: f64,
    },
    /// A heading goal is reached: another turn step would not bring the heading closer.
    HeadingReached {
        /// Remaining signed rotation, radians.
        heading_error_rad: f64,
    },
    /// The point-goal policy chose this action.
    Policy,
    /// The point-goal policy chose to stop.
    PolicyStop,
    /// The policy chose `move_forward` but an obstacle is within the forward sweep: turn instead.
    PolicyForwardVetoed,
}

impl Reason {
    /// Whether this reason ends the controller's work on the current goal.
    pub fn is_terminal(&self) -> bool {
        matches!(
            self,
            Reason::GoalReached { .. }
                | Reason::NearestFreeReached { .. }
                | Reason::HeadingReached { .. }
                | Reason::GoalInObstacle
                | Reason::Unreachable
                | Reason::StepLimit { .. }
                | Reason::PolicyStop
        )
    }

    /// Whether the goal (or the nearest free cell to it) was reached.
    pub fn is_success(&self) -> bool {
        matches!(
            self,
            Reason::GoalReached { .. }
                | Reason::NearestFreeReached { .. }
                | Reason::HeadingReached { .. }
                | Reason::PolicyStop
        )
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Reason::GoalReached { distance_m } => write!(f, "goal reached ({distance_m:.2} m away)"),
            Reason::NearestFreeReached { distance_m } => {
                write!(
                    f,
                    "goal is inside an obstacle; reached the nearest free cell ({distance_m:.2} m away)"
                )
            }
            Reason::GoalInObstacle => f.write_str("goal is inside an obstacle with no free cell near it"),
            Reason::EscapeTurn { turns } => {
                write!(f, "forward blocked, still turning the same way ({turns} turns)")
            }
            Reason::EscapeForward => f.write_str("forward clear again: one step before re-planning"),
            Reason::Unreachable => f.write_str("goal is unreachable on the current map"),
            Reason::StepLimit { steps } => write!(f, "step limit reached after {steps} steps"),
            Reason::TurnToPath { heading_error_rad } => {
                write!(f, "turning to the path ({:.1} deg)", heading_error_rad.to_degrees())
            }
            Reason::FinalStep { forward_m, distance_m } => {
                write!(f, "final step of {forward_m:.2} m onto the goal ({distance_m:.2} m away)")
            }
            Reason::FollowPath { path_length_m } => {
                write!(f, "following the path ({path_length_m:.2} m left)")
            }
            Reason::ForwardBlocked { heading_error_rad } => {
                write!(f, "obstacle ahead, turning ({:.1} deg to the path)", heading_error_rad.to_degrees())
            }
            Reason::TurnToHeading { heading_error_rad } => {
                write!(f, "turning in place ({:.1} deg to go)", heading_error_rad.to_degrees())
            }
            Reason::HeadingReached { heading_error_rad } => {
                write!(f, "heading reached ({:.1} deg off)", heading_error_rad.to_degrees())
            }
            Reason::Policy => f.write_str("policy action"),
            Reason::PolicyStop => f.write_str("policy chose to stop"),
            Reason::PolicyForwardVetoed => f.write_str("policy's forward vetoed: obstacle ahead"),
        }
    }
}

/// One decision: the action to execute and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// The action for the bridge.
    pub action: DiscreteAction,
    /// Why; terminal reasons come with [`DiscreteAction::Stop`].
    pub reason: Reason,
}

impl Decision {
    fn stop(reason: Reason) -> Self {
        Self { action: DiscreteAction::Stop, reason }
    }

    /// The distance a `move_forward` is to drive when it is not the configured step (a shortened
    /// final step); None: the configured step.
    pub fn forward_m(&self) -> Option<f64> {
        match self.reason {
            Reason::FinalStep { forward_m, .. } if self.action == DiscreteAction::MoveForward => {
                Some(forward_m)
            }
            _ => None,
        }
    }
}

/// Everything a controller may look at for one decision (the node fills what it has).
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The robot's pose in the odometry frame.
    pub pose: Pose2,
    /// The goal in the odometry frame (convert the localizer's polar goal once, with the pose it
    /// was computed for: `pose.point_from_base(goal.point_in_base())`).
    pub goal_in_odom: [f64; 2],
    /// The mapper's latest occupancy layer (required by the map controller).
    pub occupancy: Option<&'a OccupancyGrid>,
    /// The latest depth frame (required by the policy controller).
    pub depth: Option<DepthView<'a>>,
}

/// The seam between the controller node and a decision core.
pub trait LocalController {
    /// Starts a new goal: the step count goes back to zero (and a recurrent state is cleared).
    fn reset(&mut self);
    /// One decision for the current observation. On `Err` the node should send `Stop`.
    fn decide(&mut self, observation: &Observation<'_>) -> Result<Decision, ControllerError>;
    /// Moving actions issued since the last reset.
    fn steps_taken(&self) -> u32;
    /// The last action ended against an obstacle (`side` of the bumper pressed) with the robot at
    /// `pose`. Returns whether the contact will shape the next decisions: the map controller
    /// remembers it for its next plans; a controller without a map ignores it.
    fn on_contact(&mut self, pose: Pose2, side: BumperSide) -> Result<bool, ControllerError> {
        let _ = (pose, side);
        Ok(false)
    }
}

/// One decision towards a heading goal (`heading_rad` in the odometry frame): turn the shorter
/// way until the heading is within `tolerance_deg`, then stop (half the turn increment is the
/// tightest tolerance a discrete turn can always meet). Rotations need no map and no policy:
/// point-goal controllers only drive to positions, so the controller node and the evaluation
/// call this for goals that carry a heading.
pub fn turn_to_heading(
    pose: Pose2,
    heading_rad: f64,
    tolerance_deg: f64,
) -> Result<Decision, ControllerError> {
    if !(pose.yaw_rad.is_finite() && heading_rad.is_finite()) {
        return Err(ControllerError::InvalidInput(format!(
            "non-finite heading {heading_rad} or yaw {}",
            pose.yaw_rad
        )));
    }
    let heading_error_rad = vln_core::wrap_angle(heading_rad - pose.yaw_rad);
    if heading_error_rad.abs() <= tolerance_deg.to_radians() {
        return Ok(Decision::stop(Reason::HeadingReached { heading_error_rad }));
    }
    let action = if heading_error_rad > 0.0 { DiscreteAction::TurnLeft } else { DiscreteAction::TurnRight };
    Ok(Decision { action, reason: Reason::TurnToHeading { heading_error_rad } })
}

pub(crate) fn check_finite(pose: Pose2, goal_in_odom: [f64; 2]) -> Result<(), ControllerError> {
    if !(pose.x_m.is_finite() && pose.y_m.is_finite() && pose.yaw_rad.is_finite()) {
        return Err(ControllerError::InvalidInput(format!("non-finite pose {pose:?}")));
    }
    if !(goal_in_odom[0].is_finite() && goal_in_odom[1].is_finite()) {
        return Err(ControllerError::InvalidInput(format!("non-finite goal {goal_in_odom:?}")));
    }
    Ok(())
}

/// The built-in controller: re-plans a path on the occupancy grid at every step and follows it.
/// Bumper contacts ([`MapController::on_contact`]) are laid over the grid as obstacles.
#[derive(Debug, Clone)]
pub struct MapController {
    config: ControllerConfig,
    steps: u32,
    last_path: Option<Path>,
    contacts: ContactLayer,
    /// The resolution of the last grid decided on: contact arcs are sampled at it.
    last_resolution_m: Option<f64>,
    /// After a blocked forward step, the turn being kept and how many were made: the robot keeps
    /// turning that way until a step ahead is clear and takes it, instead of turning back
    /// towards the path into the same obstacle (which alternated left / right forever where the
    /// path hugs a corner the forward sweep cannot pass).
    escape: Option<(DiscreteAction, u32)>,
    /// Shortened final steps taken for this goal (`final_step_radius_m`) and the target they
    /// were taken towards.
    final_steps: u32,
    final_target: Option<[f64; 2]>,
}

impl MapController {
    /// A controller with a validated config.
    pub fn new(config: ControllerConfig) -> Result<Self, ControllerError> {
        config.validate()?;
        let contacts = ContactLayer::new(config.planner.contact.clone(), config.planner.robot_radius_m)?;
        Ok(Self {
            config,
            steps: 0,
            last_path: None,
            contacts,
            last_resolution_m: None,
            escape: None,
            final_steps: 0,
            final_target: None,
        })
    }

    /// Remembers a bumper contact with the robot at `pose` (odometry frame): the next plans treat
    /// the arc in front of the footprint as an obstacle (see [`crate::contact`]). Contacts outlive
    /// [`LocalController::reset`]: the obstacle is still there for the next goal. Returns whether
    /// it was marked (false when `planner.contact.enabled` is off).
    pub fn on_contact(&mut self, pose: Pose2, side: BumperSide) -> Result<bool, ControllerError> {
        let resolution_m = self
            .last_resolution_m
            .ok_or(ControllerError::MissingInput("an occupancy grid before a contact"))?;
        let marked = self.contacts.record(pose, side, resolution_m)?;
        tracing::info!(
            x_m = pose.x_m,
            y_m = pose.y_m,
            ?side,
            marked,
            kept = self.contacts.len(),
            "bumper contact"
        );
        Ok(marked)
    }

    /// The bumper contacts kept.
    pub fn contacts(&self) -> &ContactLayer {
        &self.contacts
    }

    /// The config in force.
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The path of the last decision that planned one (for visualisation).
    pub fn last_path(&self) -> Option<&Path> {
        self.last_path.as_ref()
    }

    /// Decides the next action for the robot at `pose` heading to `goal_in_odom` on `occupancy`.
    pub fn decide(
        &mut self,
        pose: Pose2,
        goal_in_odom: [f64; 2],
        occupancy: &OccupancyGrid,
    ) -> Result<Decision, ControllerError> {
        check_finite(pose, goal_in_odom)?;
        self.last_resolution_m = Some(occupancy.frame.resolution_m);
        // The bumper's obstacles join the map's before inflation for the plan; the forward check
        // tests the map's cells and the contact points themselves (see `ContactLayer::blocks_forward`).
        let merged = self.contacts.overlay(occupancy);
        let decision = self.decide_inner(pose, goal_in_odom, &merged, occupancy)?;
        if decision.action != DiscreteAction::Stop {
            self.steps += 1;
            self.contacts.on_moving_action();
        }
        tracing::trace!(
            step = self.steps,
            action = %decision.action,
            reason = %decision.reason,
            x_m = pose.x_m,
            y_m = pose.y_m,
            "map controller decision"
        );
        Ok(decision)
    }

    /// Whether a disc of `radius_m` swept `distance_m` along the heading meets an obstacle cell or
    /// a bumper contact.
    fn sweep_hits(&self, mapped: &OccupancyGrid, pose: Pose2, distance_m: f64, radius_m: f64) -> bool {
        forward_sweep_hit(mapped, pose, distance_m, radius_m).is_some()
            || self.contacts.blocks_forward(pose, distance_m, radius_m)
    }

    /// The shortened forward step onto a goal inside the goal radius, if one is due: farther than
    /// `final_step_radius_m`, ahead, the step bringing it at least that much closer, between
    /// [`MIN_FINAL_STEP_M`] and a full step, its sweep clear of obstacles and contacts by the
    /// robot's radius and the inflation margin, steps left for the goal.
    fn final_step(&self, pose: Pose2, goal_in_odom: [f64; 2], mapped: &OccupancyGrid) -> Option<f64> {
        let cfg = &self.config;
        let polar = pose.polar_to(goal_in_odom);
        let along_m = polar.rho_m * polar.phi_rad.cos();
        let across_m = polar.rho_m * polar.phi_rad.sin().abs();
        let due = cfg.final_step_radius_m > 0.0
            && polar.rho_m > cfg.final_step_radius_m
            && self.final_steps < MAX_FINAL_STEPS
            && self.steps < cfg.max_steps
            // As asked, the step ends `across_m` from the goal: worth it if that is at least the
            // final radius closer.
            && polar.rho_m - across_m >= cfg.final_step_radius_m
            && (MIN_FINAL_STEP_M..=cfg.steps.forward_m).contains(&along_m);
        // Clear of the inflation band too, all the way: ending a step nearer to the furniture
        // beside a landmark than the planner would go cost the next step of an instruction 35-56
        // more steps in the complex instruction of tests/tasks/paper.yaml.
        let radius_m = cfg.planner.robot_radius_m + cfg.planner.inflation_margin_m;
        (due && !self.sweep_hits(mapped, pose, along_m, radius_m)).then_some(along_m)
    }

    fn decide_inner(
        &mut self,
        pose: Pose2,
        goal_in_odom: [f64; 2],
        occupancy: &OccupancyGrid,
        mapped: &OccupancyGrid,
    ) -> Result<Decision, ControllerError> {
        let cfg = &self.config;
        let position = [pose.x_m, pose.y_m];
        let distance_m = (goal_in_odom[0] - position[0]).hypot(goal_in_odom[1] - position[1]);
        // A target re-grounded since the final steps (moved more than the final radius) is
        // approached afresh.
        if self
            .final_target
            .is_some_and(|t| (t[0] - goal_in_odom[0]).hypot(t[1] - goal_in_odom[1]) > cfg.final_step_radius_m)
        {
            self.final_steps = 0;
            self.final_target = None;
        }
        // After a final step the goal is not planned for again, wherever the step's noise put
        // the robot: re-planning from just outside the goal radius cost 5-19 more steps for a
        // few centimetres in tests/tasks/paper.yaml under `paper_locobot`.
        if distance_m <= cfg.goal_radius_m || self.final_steps > 0 {
            if let Some(forward_m) = self.final_step(pose, goal_in_odom, mapped) {
                self.final_steps += 1;
                self.final_target = Some(goal_in_odom);
                return Ok(Decision {
                    action: DiscreteAction::MoveForward,
                    reason: Reason::FinalStep { forward_m, distance_m },
                });
            }
            return Ok(Decision::stop(Reason::GoalReached { distance_m }));
        }
        if self.steps >= cfg.max_steps {
            return Ok(Decision::stop(Reason::StepLimit { steps: self.steps }));
        }
        let mut path = match plan(occupancy, position, goal_in_odom, &cfg.planner)? {
            Ok(path) => path,
            Err(PlanFailure::GoalBlocked) => {
                self.last_path = None;
                return Ok(Decision::stop(Reason::GoalInObstacle));
            }
            Err(PlanFailure::Unreachable) => {
                self.last_path = None;
                return Ok(Decision::stop(Reason::Unreachable));
            }
        };
        let to_planned = (path.goal_in_odom[0] - position[0]).hypot(path.goal_in_odom[1] - position[1]);
        if path.goal_shift_m > 0.0 && to_planned <= cfg.goal_radius_m {
            self.last_path = Some(path);
            return Ok(Decision::stop(Reason::NearestFreeReached { distance_m }));
        }
        path.steer_at_least(position, cfg.steps.forward_m);
        let heading_error_rad = pose.polar_to(path.steer_in_odom).phi_rad;
        tracing::trace!(
            x_m = pose.x_m,
            y_m = pose.y_m,
            yaw_deg = pose.yaw_rad.to_degrees(),
            steer_x_m = path.steer_in_odom[0],
            steer_y_m = path.steer_in_odom[1],
            path_points = path.points_in_odom.len(),
            "steering"
        );
        let turn =
            if heading_error_rad >= 0.0 { DiscreteAction::TurnLeft } else { DiscreteAction::TurnRight };
        let blocked = self.sweep_hits(mapped, pose, cfg.forward_check_m(), cfg.planner.robot_radius_m);
        // Near obstacles the path is followed closely; in open floor a coarser heading does (the
        // next step's noise undoes a fine one), but not on the last look-ahead and step before the
        // goal, where the heading decides where the robot ends (under `slippery` 2 m ended 0.29 m
        // beside the goal with the coarse heading to the end). The open-floor sweep is only run
        // for an error between the two tolerances.
        let error_deg = heading_error_rad.abs().to_degrees();
        let off_heading = error_deg > cfg.planner.heading_tolerance_deg
            && (error_deg > cfg.planner.open_heading_tolerance_deg
                || path.length_m <= cfg.planner.lookahead_m + cfg.steps.forward_m
                || self.sweep_hits(
                    mapped,
                    pose,
                    cfg.forward_check_m(),
                    cfg.planner.robot_radius_m + cfg.planner.inflation_margin_m,
                ));
        // One full circle of turns; more finds no clear heading.
        let circle = (std::f64::consts::TAU / cfg.steps.turn_deg.to_radians()).ceil() as u32;
        let decision = if let Some((kept, turns)) = self.escape {
            if !blocked {
                self.escape = None;
                Decision { action: DiscreteAction::MoveForward, reason: Reason::EscapeForward }
            } else if turns >= circle {
                self.escape = None;
                self.last_path = Some(path);
                return Ok(Decision::stop(Reason::Unreachable));
            } else {
                self.escape = Some((kept, turns + 1));
                Decision { action: kept, reason: Reason::EscapeTurn { turns: turns + 1 } }
            }
        } else if off_heading {
            Decision { action: turn, reason: Reason::TurnToPath { heading_error_rad } }
        } else if blocked {
            self.escape = Some((turn, 1));
            Decision { action: turn, reason: Reason::ForwardBlocked { heading_error_rad } }
        } else {
            Decision {
                action: DiscreteAction::MoveForward,
                reason: Reason::FollowPath { path_length_m: path.length_m },
            }
        };
        self.last_path = Some(path);
        Ok(decision)
    }
}

impl LocalController for MapController {
    fn reset(&mut self) {
        self.steps = 0;
        self.last_path = None;
        self.escape = None;
        self.final_steps = 0;
        self.final_target = None;
    }

    fn decide(&mut self, observation: &Observation<'_>) -> Result<Decision, ControllerError> {
        let occupancy = observation.occupancy.ok_or(ControllerError::MissingInput("occupancy grid"))?;
        MapController::decide(self, observation.pose, observation.goal_in_odom, occupancy)
    }

    fn steps_taken(&self) -> u32 {
        self.steps
    }

    fn on_contact(&mut self, pose: Pose2, side: BumperSide) -> Result<bool, ControllerError> {
        MapController::on_contact(self, pose, side)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_say_whether_they_end_the_goal() {
        assert!(Reason::Unreachable.is_terminal() && !Reason::Unreachable.is_success());
        assert!(Reason::GoalReached { distance_m: 0.1 }.is_success());
        assert!(!Reason::FollowPath { path_length_m: 1.0 }.is_terminal());
        assert!(Reason::StepLimit { steps: 3 }.to_string().contains("3 steps"));
        assert!(Reason::HeadingReached { heading_error_rad: 0.0 }.is_success());
    }

    #[test]
    fn heading_goals_turn_the_shorter_way_and_stop_within_half_a_step() {
        let pose = Pose2::new(1.0, 2.0, 170f64.to_radians());
        // -170 deg is 20 deg to the left of 170 deg, across the wrap.
        let d = turn_to_heading(pose, (-170f64).to_radians(), 7.5).unwrap();
        assert_eq!(d.action, DiscreteAction::TurnLeft);
        let d = turn_to_heading(pose, 150f64.to_radians(), 7.5).unwrap();
        assert_eq!(d.action, DiscreteAction::TurnRight);
        let d = turn_to_heading(pose, 177f64.to_radians(), 7.5).unwrap();
        assert_eq!(d.action, DiscreteAction::Stop);
        assert!(matches!(d.reason, Reason::HeadingReached { .. }));
        let d = turn_to_heading(pose, 163f64.to_radians(), 7.5).unwrap();
        assert!(d.reason.is_terminal());
        let d = turn_to_heading(pose, 180f64.to_radians() + 8f64.to_radians(), 7.5).unwrap();
        assert_eq!(d.action, DiscreteAction::TurnLeft);
        assert!(turn_to_heading(pose, f64::NAN, 7.5).is_err());
    }
}
