//! The controller's typed configuration: one struct (with nested sections) read from the node's
//! config file; every field has its default written once, in the `Default` impls below.

use serde::{Deserialize, Serialize};

use crate::{ActionSteps, ContactConfig, ControllerError};

/// Everything the local controller needs to know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// Step sizes of the discrete actions (shared with the bridge and the simulator).
    pub steps: ActionSteps,
    /// The map planner's parameters.
    pub planner: PlannerConfig,
    /// Stop (reason: step limit) after this many decisions for one goal: the paper's "timeout".
    pub max_steps: u32,
    /// Stop (reason: goal reached) once the robot is this close to the goal, metres; keep it above
    /// the localizer's position tolerance (0.12 m). 0.15 gave 0.18 m instead of 0.26 m beside
    /// landmarks in `vln eval`, but then the robot circles a goal snapped to the nearest free cell
    /// (tests/closed_loop.rs): not adopted until that stop is fixed.
    pub goal_radius_m: f64,
    /// Inside `goal_radius_m`, the map controller stops only once this close to the goal; before
    /// that, a goal ahead is approached with a shortened forward step of its distance along the
    /// heading when that brings it at least this much closer, at most [`MAX_FINAL_STEPS`] per goal
    /// (`vln_bridge` and the simulator drive any distance asked), metres. With fixed 0.25 m
    /// steps the robot otherwise stops anywhere up to `goal_radius_m` short of or past a point
    /// ("Move forward 1 meter" ended 0.05-0.12 m off its point under `paper_locobot`). 0: the
    /// paper's fixed steps, stopping anywhere inside `goal_radius_m`.
    pub final_step_radius_m: f64,
    /// Heading-only goals (turns, `face`, look-around) are reached within this, degrees (at least
    /// half the turn step, the tightest tolerance a discrete turn can always meet). It must not
    /// exceed the localizer's `executor.heading_tolerance_deg`, which judges the step done.
    pub heading_tolerance_deg: f64,
    /// A goal whose target moves farther than this from the current one is a new goal (step count
    /// and recurrent state reset), metres; smaller moves just update the target.
    pub new_goal_distance_m: f64,
}

/// Shortened final steps per goal at most (`final_step_radius_m`): a step's own noise can leave
/// the robot outside the radius again, and a second step nearly always lands it; more would
/// dither on noise.
pub const MAX_FINAL_STEPS: u32 = 2;

/// A shortened final step shorter than this is not taken: the base's dead band and the bridge's
/// 1 cm distance tolerance make it mostly noise, metres.
pub const MIN_FINAL_STEP_M: f64 = 0.02;

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            steps: ActionSteps::default(),
            planner: PlannerConfig::default(),
            max_steps: 500,
            goal_radius_m: 0.2,
            final_step_radius_m: 0.05,
            heading_tolerance_deg: 8.0,
            new_goal_distance_m: 0.5,
        }
    }
}

/// Parameters of the occupancy-grid planner and of the forward-safety check.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Radius of the robot's footprint, metres; the forward-safety check sweeps a disc of this radius.
    pub robot_radius_m: f64,
    /// Extra clearance added to the robot radius when inflating obstacles for planning, metres, so
    /// that a robot a few centimetres off its path still passes the forward-safety check.
    pub inflation_margin_m: f64,
    /// Cells closer than this to an obstacle cost extra, so that paths keep a margin where there
    /// is room (a 15 deg heading grid cannot follow a path that hugs a corner), metres.
    pub clearance_radius_m: f64,
    /// Extra cost, relative to a free cell, of a cell at the inflation edge; it falls linearly to
    /// 0 at the clearance radius.
    pub clearance_cost: f64,
    /// Whether paths may cross unobserved cells.
    pub allow_unknown: bool,
    /// Cost of crossing an unobserved cell relative to an observed free one (>= 1).
    pub unknown_cost: f64,
    /// Distance along the path to the point the robot steers at, metres.
    pub lookahead_m: f64,
    /// Turn while the heading error to the look-ahead point exceeds this, degrees; must be at least
    /// half the turn step or the robot would turn back and forth.
    pub heading_tolerance_deg: f64,
    /// In open floor (the forward sweep clear of obstacle cells and bumper contacts by the
    /// inflated radius, `robot_radius_m + inflation_margin_m`) and farther from the goal than
    /// `lookahead_m` plus a forward step along the path, drive forward at heading errors up to
    /// this, degrees; at least `heading_tolerance_deg` (equal: one tolerance everywhere, as
    /// before). Under habitat's LoCoBot noise one forward step swings the heading to the look-ahead
    /// point by about 20 deg (0.15 m lateral at 0.5 m, 9 deg of yaw), so a turn to within 10 deg
    /// in open floor is mostly undone by the next step.
    pub open_heading_tolerance_deg: f64,
    /// Never drive forward when an obstacle cell is within this distance ahead of the footprint,
    /// metres (the forward step is used when it is longer).
    pub forward_clearance_m: f64,
    /// When the goal lies in an obstacle (or its inflation), plan to the nearest free cell within
    /// this distance of it, metres; farther than that the goal is reported as blocked.
    pub goal_snap_radius_m: f64,
    /// Cells outside the map window searched around the robot and the goal, metres.
    pub border_m: f64,
    /// Largest planning area in cells; a goal so far away that the area would be bigger is refused.
    pub max_plan_cells: usize,
    /// When no path keeps out of the inflation band, plan once more through it (only obstacle
    /// and unknown cells closed, the band at twice the clearance cost) before calling the goal
    /// unreachable: a robot that touched an object, or stands in its noisy outline, is otherwise
    /// walled in by its own margin. The forward-safety check still guards the footprint.
    pub squeeze_when_blocked: bool,
    /// Obstacles learned from bumper contacts, laid over the map before inflation.
    pub contact: ContactConfig,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.18,
            inflation_margin_m: 0.06,
            clearance_radius_m: 0.5,
            clearance_cost: 3.0,
            allow_unknown: true,
            unknown_cost: 3.0,
            lookahead_m: 0.5,
            heading_tolerance_deg: 10.0,
            open_heading_tolerance_deg: 30.0,
            forward_clearance_m: 0.25,
            goal_snap_radius_m: 1.0,
            border_m: 1.0,
            max_plan_cells: 4_000_000,
            squeeze_when_blocked: true,
            contact: ContactConfig::default(),
        }
    }
}

fn positive(name: &str, value: f64) -> Result<(), ControllerError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ControllerError::InvalidConfig(format!("{name} must be positive and finite, got {value}")))
    }
}

fn non_negative(name: &str, value: f64) -> Result<(), ControllerError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ControllerError::InvalidConfig(format!("{name} must be >= 0 and finite, got {value}")))
    }
}

impl ControllerConfig {
    /// Checks every field; the controllers refuse a config that fails this.
    pub fn validate(&self) -> Result<(), ControllerError> {
        self.steps.validate().map_err(|e| ControllerError::InvalidConfig(e.to_string()))?;
        positive("goal_radius_m", self.goal_radius_m)?;
        if !(self.final_step_radius_m.is_finite()
            && self.final_step_radius_m >= 0.0
            && self.final_step_radius_m < self.goal_radius_m)
        {
            return Err(ControllerError::InvalidConfig(format!(
                "final_step_radius_m must be in [0, goal_radius_m = {}), got {}",
                self.goal_radius_m, self.final_step_radius_m
            )));
        }
        positive("new_goal_distance_m", self.new_goal_distance_m)?;
        let half = self.steps.turn_deg / 2.0;
        if !(self.heading_tolerance_deg.is_finite()
            && self.heading_tolerance_deg >= half
            && self.heading_tolerance_deg < 90.0)
        {
            return Err(ControllerError::InvalidConfig(format!(
                "heading_tolerance_deg must be in [turn_deg / 2 = {half}, 90), got {}",
                self.heading_tolerance_deg
            )));
        }
        if self.max_steps == 0 {
            return Err(ControllerError::InvalidConfig("max_steps must be at least 1".into()));
        }
        let p = &self.planner;
        positive("planner.robot_radius_m", p.robot_radius_m)?;
        non_negative("planner.inflation_margin_m", p.inflation_margin_m)?;
        if p.robot_radius_m + p.inflation_margin_m > 2.0 {
            return Err(ControllerError::InvalidConfig(
                "planner.robot_radius_m + inflation_margin_m must be at most 2 m".into(),
            ));
        }
        if !(p.unknown_cost.is_finite() && p.unknown_cost >= 1.0 && p.unknown_cost <= 1000.0) {
            return Err(ControllerError::InvalidConfig(format!(
                "planner.unknown_cost must be in [1, 1000], got {}",
                p.unknown_cost
            )));
        }
        positive("planner.lookahead_m", p.lookahead_m)?;
        if !(p.clearance_radius_m.is_finite() && p.clearance_radius_m >= 0.0 && p.clearance_radius_m <= 3.0) {
            return Err(ControllerError::InvalidConfig(format!(
                "planner.clearance_radius_m must be in [0, 3], got {}",
                p.clearance_radius_m
            )));
        }
        if !(p.clearance_cost.is_finite() && p.clearance_cost >= 0.0 && p.clearance_cost <= 1000.0) {
            return Err(ControllerError::InvalidConfig(format!(
                "planner.clearance_cost must be in [0, 1000], got {}",
                p.clearance_cost
            )));
        }
        positive("planner.forward_clearance_m", p.forward_clearance_m)?;
        non_negative("planner.goal_snap_radius_m", p.goal_snap_radius_m)?;
        non_negative("planner.border_m", p.border_m)?;
        let half_turn = self.steps.turn_deg / 2.0;
        if !(p.heading_tolerance_deg.is_finite()
            && p.heading_tolerance_deg >= half_turn
            && p.heading_tolerance_deg < 90.0)
        {
            return Err(ControllerError::InvalidConfig(format!(
                "planner.heading_tolerance_deg must be in [turn_deg / 2 = {half_turn}, 90), got {}",
                p.heading_tolerance_deg
            )));
        }
        if !(p.open_heading_tolerance_deg.is_finite()
            && p.open_heading_tolerance_deg >= p.heading_tolerance_deg
            && p.open_heading_tolerance_deg < 90.0)
        {
            return Err(ControllerError::InvalidConfig(format!(
                "planner.open_heading_tolerance_deg must be in [heading_tolerance_deg = {}, 90), got {}",
                p.heading_tolerance_deg, p.open_heading_tolerance_deg
            )));
        }
        if p.max_plan_cells == 0 {
            return Err(ControllerError::InvalidConfig("planner.max_plan_cells must be at least 1".into()));
        }
        p.contact.validate()
    }

    /// Length of the forward sweep checked before every `move_forward`, metres.
    pub fn forward_check_m(&self) -> f64 {
        self.planner.forward_clearance_m.max(self.steps.forward_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_partial_yaml_keeps_defaults() {
        ControllerConfig::default().validate().unwrap();
        let cfg: ControllerConfig =
            serde_yaml::from_str("max_steps: 40\nplanner:\n  unknown_cost: 5.0\nsteps:\n  turn_deg: 10\n")
                .unwrap();
        assert_eq!(cfg.max_steps, 40);
        assert_eq!(cfg.planner.unknown_cost, 5.0);
        assert_eq!(cfg.planner.robot_radius_m, PlannerConfig::default().robot_radius_m);
        assert_eq!(cfg.steps.turn_deg, 10.0);
        cfg.validate().unwrap();
    }

    #[test]
    fn unknown_fields_and_bad_values_are_rejected() {
        assert!(serde_yaml::from_str::<ControllerConfig>("max_step: 3").is_err());
        assert!(serde_yaml::from_str::<ControllerConfig>("planner:\n  radius: 3").is_err());
        let mut cfg = ControllerConfig::default();
        cfg.planner.heading_tolerance_deg = 5.0; // below half of the 15 deg turn: would oscillate
        assert!(matches!(cfg.validate(), Err(ControllerError::InvalidConfig(_))));
        let mut cfg = ControllerConfig::default();
        cfg.planner.unknown_cost = 0.5;
        assert!(cfg.validate().is_err());
        let cfg = ControllerConfig { goal_radius_m: f64::NAN, ..ControllerConfig::default() };
        assert!(cfg.validate().is_err());
        let cfg = ControllerConfig { max_steps: 0, ..ControllerConfig::default() };
        assert!(cfg.validate().is_err());
    }
}
