//! The seam for a learned point-goal policy (DD-PPO through ONNX lives in `vln_models`; an adapter
//! implements [`PointGoalPolicy`] for it) and the controller that drives one: step limit, the
//! previous action and episode start handed to the policy, and the same forward-safety veto as the
//! planner when an occupancy grid is at hand.

use vln_core::{OccupancyGrid, PolarGoal, Pose2};

use crate::controller::{check_finite, Decision, LocalController, Observation, Reason};
use crate::costmap::forward_sweep_hit;
use crate::{ControllerConfig, ControllerError, DiscreteAction};

/// A borrowed depth image in metres, row-major; 0 or non-finite means no reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthView<'a> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` depths, metres.
    pub depth_m: &'a [f32],
}

impl<'a> DepthView<'a> {
    /// A view whose size matches its data.
    pub fn new(width: u32, height: u32, depth_m: &'a [f32]) -> Result<Self, ControllerError> {
        if width == 0 || height == 0 || depth_m.len() != width as usize * height as usize {
            return Err(ControllerError::InvalidInput(format!(
                "depth image {width}x{height} holds {} values",
                depth_m.len()
            )));
        }
        Ok(Self { width, height, depth_m })
    }
}

/// What the policy sees at one step.
#[derive(Debug, Clone, Copy)]
pub struct PolicyInput<'a> {
    /// The current depth frame.
    pub depth: DepthView<'a>,
    /// The goal relative to the robot now (phi > 0: to the left).
    pub goal: PolarGoal,
    /// The action executed before this step; `None` on the first step of an episode, where the
    /// policy must start from a fresh recurrent state (DD-PPO: mask 0).
    pub prev_action: Option<DiscreteAction>,
}

/// A point-goal policy: one action per observation, recurrent state kept inside.
pub trait PointGoalPolicy {
    /// The policy's own error type (ONNX Runtime failures, bad shapes).
    type Error: std::error::Error + Send + Sync + 'static;
    /// Chooses the next action.
    fn act(&mut self, input: &PolicyInput<'_>) -> Result<DiscreteAction, Self::Error>;
}

/// A controller that asks a [`PointGoalPolicy`] for each action.
#[derive(Debug)]
pub struct PolicyController<P> {
    policy: P,
    config: ControllerConfig,
    steps: u32,
    prev_action: Option<DiscreteAction>,
}

impl<P: PointGoalPolicy> PolicyController<P> {
    /// A controller around `policy` with a validated config (its step limit and safety radius).
    pub fn new(policy: P, config: ControllerConfig) -> Result<Self, ControllerError> {
        config.validate()?;
        Ok(Self { policy, config, steps: 0, prev_action: None })
    }

    /// The wrapped policy.
    pub fn policy(&self) -> &P {
        &self.policy
    }

    /// Decides the next action. With `occupancy`, a `move_forward` into an obstacle within the
    /// forward sweep is replaced by a turn towards the goal.
    pub fn decide(
        &mut self,
        pose: Pose2,
        goal_in_odom: [f64; 2],
        depth: DepthView<'_>,
        occupancy: Option<&OccupancyGrid>,
    ) -> Result<Decision, ControllerError> {
        check_finite(pose, goal_in_odom)?;
        if self.steps >= self.config.max_steps {
            return Ok(Decision {
                action: DiscreteAction::Stop,
                reason: Reason::StepLimit { steps: self.steps },
            });
        }
        let goal = pose.polar_to(goal_in_odom);
        let input = PolicyInput { depth, goal, prev_action: self.prev_action };
        let chosen = self.policy.act(&input).map_err(|e| ControllerError::Policy(Box::new(e)))?;
        let decision = match chosen {
            DiscreteAction::Stop => Decision { action: chosen, reason: Reason::PolicyStop },
            DiscreteAction::MoveForward
                if occupancy.is_some_and(|grid| {
                    forward_sweep_hit(
                        grid,
                        pose,
                        self.config.forward_check_m(),
                        self.config.planner.robot_radius_m,
                    )
                    .is_some()
                }) =>
            {
                let action =
                    if goal.phi_rad >= 0.0 { DiscreteAction::TurnLeft } else { DiscreteAction::TurnRight };
                Decision { action, reason: Reason::PolicyForwardVetoed }
            }
            other => Decision { action: other, reason: Reason::Policy },
        };
        if decision.action != DiscreteAction::Stop {
            self.steps += 1;
        }
        // The policy is told what was actually executed, not what it asked for.
        self.prev_action = Some(decision.action);
        tracing::trace!(step = self.steps, action = %decision.action, reason = %decision.reason, "policy decision");
        Ok(decision)
    }
}

impl<P: PointGoalPolicy> LocalController for PolicyController<P> {
    fn reset(&mut self) {
        self.steps = 0;
        self.prev_action = None;
    }

    fn decide(&mut self, observation: &Observation<'_>) -> Result<Decision, ControllerError> {
        let depth = observation.depth.ok_or(ControllerError::MissingInput("depth image"))?;
        PolicyController::decide(
            self,
            observation.pose,
            observation.goal_in_odom,
            depth,
            observation.occupancy,
        )
    }

    fn steps_taken(&self) -> u32 {
        self.steps
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use vln_core::{Cell, MapFrame, Occupancy};

    /// A scripted test policy: replays actions and records what it was shown.
    #[derive(Default)]
    struct Scripted {
        actions: Vec<DiscreteAction>,
        seen: Vec<(PolarGoal, Option<DiscreteAction>)>,
    }

    #[derive(Debug, thiserror::Error)]
    #[error("script ran out")]
    struct OutOfScript;

    impl PointGoalPolicy for Scripted {
        type Error = OutOfScript;
        fn act(&mut self, input: &PolicyInput<'_>) -> Result<DiscreteAction, OutOfScript> {
            self.seen.push((input.goal, input.prev_action));
            let i = self.seen.len() - 1;
            self.actions.get(i).copied().ok_or(OutOfScript)
        }
    }

    fn depth() -> Vec<f32> {
        vec![1.0; 4 * 3]
    }

    #[test]
    fn policy_sees_left_goal_as_positive_phi_and_its_previous_action() {
        let script = Scripted {
            actions: vec![DiscreteAction::TurnLeft, DiscreteAction::MoveForward, DiscreteAction::Stop],
            ..Scripted::default()
        };
        let mut c = PolicyController::new(script, ControllerConfig::default()).unwrap();
        let d = depth();
        let view = DepthView::new(4, 3, &d).unwrap();
        let pose = Pose2::new(1.0, 1.0, 0.0);
        let a = c.decide(pose, [1.0, 3.0], view, None).unwrap();
        assert_eq!(a.action, DiscreteAction::TurnLeft);
        let b = c.decide(pose, [1.0, -1.0], view, None).unwrap();
        assert_eq!(b.action, DiscreteAction::MoveForward);
        let s = c.decide(pose, [1.0, -1.0], view, None).unwrap();
        assert_eq!(s, Decision { action: DiscreteAction::Stop, reason: Reason::PolicyStop });
        let seen = &c.policy().seen;
        assert!((seen[0].0.phi_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "left goal: phi > 0");
        assert!((seen[1].0.phi_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-9, "right goal: phi < 0");
        assert!((seen[0].0.rho_m - 2.0).abs() < 1e-9);
        assert_eq!(seen[0].1, None, "first step of an episode has no previous action");
        assert_eq!(seen[1].1, Some(DiscreteAction::TurnLeft));
        assert_eq!(seen[2].1, Some(DiscreteAction::MoveForward));
        assert_eq!(LocalController::steps_taken(&c), 2);
        // A new goal starts a new episode.
        LocalController::reset(&mut c);
        let _ = c.decide(pose, [2.0, 1.0], view, None);
        assert_eq!(c.policy().seen[3].1, None);
    }

    #[test]
    fn unsafe_forward_is_vetoed_step_limit_and_errors_reported() {
        let frame = MapFrame::new(0.05, 4.0, 4.0).unwrap();
        let mut grid =
            vln_core::OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 80, 80, Occupancy::Free);
        *grid.get_mut(frame.cell_of([0.3, 0.0])).unwrap() = Occupancy::Obstacle;
        let script = Scripted { actions: vec![DiscreteAction::MoveForward; 3], ..Scripted::default() };
        let cfg = ControllerConfig { max_steps: 2, ..ControllerConfig::default() };
        let mut c = PolicyController::new(script, cfg).unwrap();
        let d = depth();
        let view = DepthView::new(4, 3, &d).unwrap();
        let pose = Pose2::new(0.0, 0.0, 0.0);
        let vetoed = c.decide(pose, [1.0, -0.5], view, Some(&grid)).unwrap();
        assert_eq!(
            vetoed,
            Decision { action: DiscreteAction::TurnRight, reason: Reason::PolicyForwardVetoed }
        );
        assert_eq!(c.policy().seen[0].1, None);
        let free = c.decide(Pose2::new(0.0, 1.0, 0.0), [1.0, 1.0], view, Some(&grid)).unwrap();
        assert_eq!(free.action, DiscreteAction::MoveForward);
        let limit = c.decide(pose, [1.0, 0.0], view, Some(&grid)).unwrap();
        assert_eq!(limit.reason, Reason::StepLimit { steps: 2 });
        assert!(DepthView::new(4, 4, &d).is_err());
        // A policy failure surfaces as an error, not a panic.
        let mut empty = PolicyController::new(Scripted::default(), ControllerConfig::default()).unwrap();
        assert!(matches!(empty.decide(pose, [1.0, 0.0], view, None), Err(ControllerError::Policy(_))));
        let obs = Observation { pose, goal_in_odom: [1.0, 0.0], occupancy: None, depth: None };
        assert!(matches!(LocalController::decide(&mut empty, &obs), Err(ControllerError::MissingInput(_))));
    }
}
