//! The goal follower: what the controller does with the localizer's goals, in one place for the
//! `vln_controller` node and `vln eval`. It decides when a goal is new (the core's step count and
//! recurrent state reset), turns heading goals in place with [`turn_to_heading`] under the same
//! tolerance and step limit as position goals, hands position goals to the decision core, and
//! turns every stop into an [`Outcome`]: done (the goal, or the nearest free cell to it, reached)
//! or failed with the reason (unreachable, goal in an obstacle, step limit, a core error).

use vln_core::{wrap_angle, Pose2};

use crate::controller::{turn_to_heading, Decision, LocalController, Observation};
use crate::{BumperSide, ControllerConfig, ControllerError, DiscreteAction};

/// A goal as the localizer sends it, placed in the odometry frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowGoal {
    /// The plan step the goal serves.
    pub action_index: u32,
    /// The waypoint in the odometry frame, metres.
    pub target_in_odom: [f64; 2],
    /// For heading-only goals (turns, `face`, look-around): the heading to turn to in place.
    pub heading_rad: Option<f64>,
}

/// What the follower says for one decision.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Execute this moving action.
    Act(Decision),
    /// The controller is done with the goal: it was reached (`success`) or it gave up; the
    /// reason is the text that goes to the localizer and the logs.
    Stopped {
        /// Reached (the goal, the nearest free cell to it, or the heading) rather than given up.
        success: bool,
        /// Why.
        reason: String,
    },
}

/// Follows one goal at a time with a decision core.
pub struct GoalFollower {
    core: Box<dyn LocalController + Send>,
    heading_tolerance_deg: f64,
    new_goal_distance_m: f64,
    max_steps: u32,
    goal: Option<FollowGoal>,
    heading_steps: u32,
}

impl std::fmt::Debug for GoalFollower {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GoalFollower")
            .field("goal", &self.goal)
            .field("heading_steps", &self.heading_steps)
            .finish_non_exhaustive()
    }
}

impl GoalFollower {
    /// A follower around `core`, with the tolerances and step limit of `config` (checked).
    pub fn new(
        config: &ControllerConfig,
        core: Box<dyn LocalController + Send>,
    ) -> Result<Self, ControllerError> {
        config.validate()?;
        Ok(Self {
            core,
            heading_tolerance_deg: config.heading_tolerance_deg,
            new_goal_distance_m: config.new_goal_distance_m,
            max_steps: config.max_steps,
            goal: None,
            heading_steps: 0,
        })
    }

    /// The goal being followed.
    pub fn goal(&self) -> Option<&FollowGoal> {
        self.goal.as_ref()
    }

    /// Takes the localizer's goal (it is re-sent at every update). Returns whether it is a new
    /// goal: another plan step, a heading goal instead of a position goal or the reverse, another
    /// heading, or a target moved by more than `new_goal_distance_m`; then the core's step count
    /// and state start again. Smaller moves only update the target.
    pub fn set_goal(&mut self, goal: FollowGoal) -> Result<bool, ControllerError> {
        if !(goal.target_in_odom[0].is_finite() && goal.target_in_odom[1].is_finite()) {
            return Err(ControllerError::InvalidInput(format!(
                "goal target {:?} is not finite",
                goal.target_in_odom
            )));
        }
        if goal.heading_rad.is_some_and(|h| !h.is_finite()) {
            return Err(ControllerError::InvalidInput("a heading goal needs a finite heading".into()));
        }
        let is_new = match &self.goal {
            None => true,
            Some(old) => {
                old.action_index != goal.action_index
                    || old.heading_rad.is_some() != goal.heading_rad.is_some()
                    || (old.target_in_odom[0] - goal.target_in_odom[0])
                        .hypot(old.target_in_odom[1] - goal.target_in_odom[1])
                        > self.new_goal_distance_m
                    || match (old.heading_rad, goal.heading_rad) {
                        (Some(a), Some(b)) => wrap_angle(a - b).abs() > 1e-3,
                        _ => false,
                    }
            }
        };
        if is_new {
            self.core.reset();
            self.heading_steps = 0;
        }
        self.goal = Some(goal);
        Ok(is_new)
    }

    /// Forgets the goal (a new plan, or none).
    pub fn clear(&mut self) {
        self.goal = None;
        self.core.reset();
        self.heading_steps = 0;
    }

    /// One decision towards the current goal; `None` without a goal. `observation.goal_in_odom`
    /// is replaced by the goal's target. A core error stops the goal as failed (the robot must
    /// not drive on a decision it could not make).
    pub fn decide(&mut self, observation: &Observation<'_>) -> Option<Outcome> {
        let goal = self.goal?;
        let decision = match goal.heading_rad {
            Some(heading) => {
                let turn = turn_to_heading(observation.pose, heading, self.heading_tolerance_deg);
                match turn {
                    Ok(d) if d.action != DiscreteAction::Stop && self.heading_steps >= self.max_steps => {
                        return Some(Outcome::Stopped {
                            success: false,
                            reason: format!("step limit reached after {} steps", self.heading_steps),
                        });
                    }
                    Ok(d) => {
                        if d.action != DiscreteAction::Stop {
                            self.heading_steps += 1;
                        }
                        Ok(d)
                    }
                    Err(e) => Err(e),
                }
            }
            None => {
                let obs = Observation { goal_in_odom: goal.target_in_odom, ..*observation };
                self.core.decide(&obs)
            }
        };
        Some(match decision {
            Ok(d) if d.action == DiscreteAction::Stop => {
                Outcome::Stopped { success: d.reason.is_success(), reason: d.reason.to_string() }
            }
            Ok(d) => Outcome::Act(d),
            Err(e) => Outcome::Stopped { success: false, reason: format!("controller error: {e}") },
        })
    }

    /// A bumper contact after a forward step, with the robot at `pose`: passed to the core.
    /// Returns whether the core marked it (then the step's failure re-plans instead of stopping).
    pub fn on_contact(&mut self, pose: Pose2, side: BumperSide) -> Result<bool, ControllerError> {
        self.core.on_contact(pose, side)
    }
}

#[cfg(test)]
mod tests {
    use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid};

    use super::*;
    use crate::MapController;

    fn follower() -> GoalFollower {
        let config = ControllerConfig::default();
        GoalFollower::new(&config, Box::new(MapController::new(config.clone()).unwrap())).unwrap()
    }

    fn grid() -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 200, 200, Occupancy::Free)
    }

    fn obs(pose: Pose2, grid: &OccupancyGrid) -> Observation<'_> {
        Observation { pose, goal_in_odom: [0.0, 0.0], occupancy: Some(grid), depth: None }
    }

    #[test]
    fn new_goals_are_told_from_updates_of_the_same_goal() {
        let mut f = follower();
        let g = FollowGoal { action_index: 0, target_in_odom: [1.0, 0.0], heading_rad: None };
        assert!(f.set_goal(g).unwrap());
        assert!(!f.set_goal(FollowGoal { target_in_odom: [1.3, 0.0], ..g }).unwrap(), "moved 0.3 m");
        assert!(f.set_goal(FollowGoal { target_in_odom: [2.0, 0.0], ..g }).unwrap(), "moved 0.7 m");
        assert!(f.set_goal(FollowGoal { action_index: 1, ..g }).unwrap());
        assert!(f.set_goal(FollowGoal { heading_rad: Some(1.0), ..g }).unwrap());
        assert!(f.set_goal(FollowGoal { heading_rad: Some(1.5), ..g }).unwrap());
        assert!(f.set_goal(FollowGoal { target_in_odom: [f64::NAN, 0.0], ..g }).is_err());
    }

    #[test]
    fn headings_turn_within_the_tolerance_and_stop_as_reached() {
        let mut f = follower();
        let g = grid();
        assert!(f.decide(&obs(Pose2::new(1.0, 1.0, 0.0), &g)).is_none(), "no goal, no decision");
        f.set_goal(FollowGoal { action_index: 0, target_in_odom: [1.0, 1.0], heading_rad: Some(-0.5) })
            .unwrap();
        match f.decide(&obs(Pose2::new(1.0, 1.0, 0.0), &g)) {
            Some(Outcome::Act(d)) => assert_eq!(d.action, DiscreteAction::TurnRight),
            other => panic!("{other:?}"),
        }
        // 7 deg off: within the default 8 deg
        match f.decide(&obs(Pose2::new(1.0, 1.0, -0.5 + 7f64.to_radians()), &g)) {
            Some(Outcome::Stopped { success: true, reason }) => assert!(reason.contains("heading reached")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_heading_goal_fails_at_the_step_limit() {
        let config = ControllerConfig { max_steps: 3, ..ControllerConfig::default() };
        let mut f =
            GoalFollower::new(&config, Box::new(MapController::new(config.clone()).unwrap())).unwrap();
        let g = grid();
        f.set_goal(FollowGoal { action_index: 0, target_in_odom: [1.0, 1.0], heading_rad: Some(3.0) })
            .unwrap();
        for _ in 0..3 {
            assert!(matches!(f.decide(&obs(Pose2::new(1.0, 1.0, 0.0), &g)), Some(Outcome::Act(_))));
        }
        match f.decide(&obs(Pose2::new(1.0, 1.0, 0.0), &g)) {
            Some(Outcome::Stopped { success: false, reason }) => {
                assert!(reason.contains("step limit"), "{reason}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn position_goals_go_to_the_core_and_its_failures_are_failures() {
        let mut f = follower();
        let g = grid();
        f.set_goal(FollowGoal { action_index: 0, target_in_odom: [5.0, 5.0], heading_rad: None }).unwrap();
        assert!(matches!(f.decide(&obs(Pose2::new(4.0, 5.0, 0.0), &g)), Some(Outcome::Act(_))));
        match f.decide(&obs(Pose2::new(4.95, 5.0, 0.0), &g)) {
            Some(Outcome::Stopped { success: true, reason }) => {
                assert!(reason.contains("goal reached"), "{reason}")
            }
            other => panic!("{other:?}"),
        }
        // a goal far outside the planning area the core allows: refused, never driven to
        f.set_goal(FollowGoal { action_index: 1, target_in_odom: [5.0e4, 5.0], heading_rad: None }).unwrap();
        match f.decide(&obs(Pose2::new(4.0, 5.0, 0.0), &g)) {
            Some(Outcome::Stopped { success: false, .. }) => {}
            other => panic!("{other:?}"),
        }
    }
}
