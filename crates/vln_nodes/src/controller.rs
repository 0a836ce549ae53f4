//! Glue of the `vln_controller` node: the localizer's `/vln/goal` (vln_msgs/PointGoal), odometry,
//! the mapper's occupancy grid and the depth camera in, one `/vln/action` (vln_msgs/DiscreteAction)
//! per completed step out. After each action it waits for the bridge's `/vln/action_done` and for a
//! frame newer than that completion before deciding again, so every decision sees the robot where
//! it stopped. The map planner ([`vln_controller::MapController`]) decides by default; the DD-PPO
//! policy ([`vln_models::PointGoalPolicy`]) when `policy` is configured. Heading-only goals (turns,
//! `face`) are turned in place here. Every stop carries its reason in the action message. A bumper
//! press during a forward step goes to the planner's contact layer, and the goal is re-planned.

use serde::{Deserialize, Serialize};
use vln_controller::{
    BumperSide, ControllerConfig, DepthView, DiscreteAction, FollowGoal, GoalFollower, LocalController,
    Observation, Outcome,
};
use vln_core::{OccupancyGrid, Pose2, Stamp};
use vln_models::PolicyConfig;
use vln_msgs::{kobuki_msgs, vln_msgs as vm};

use crate::map_frame::MapPose;

/// Topic names of the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerTopics {
    /// Point goals in (vln_msgs/PointGoal).
    pub goal: String,
    /// Depth images in (sensor_msgs/Image, 16UC1 mm or 32FC1 m).
    pub depth: String,
    /// The mapper's occupancy grid in (nav_msgs/OccupancyGrid).
    pub occupancy: String,
    /// Odometry in (nav_msgs/Odometry).
    pub odom: String,
    /// Transforms in (tf2_msgs/TFMessage): the mapper's `map -> odom` when it corrects the pose.
    pub tf: String,
    /// The bridge's completions in (vln_msgs/DiscreteAction).
    pub action_done: String,
    /// Bumper events in (kobuki_msgs/BumperEvent): a press during a forward step is marked on the
    /// map planner's contact layer and the goal is re-planned instead of stopped.
    pub bumper: String,
    /// Actions out (vln_msgs/DiscreteAction).
    pub action: String,
    /// The last decision and its reason, latched (std_msgs/String).
    pub status: String,
}

impl Default for ControllerTopics {
    fn default() -> Self {
        Self {
            goal: "/vln/goal".into(),
            depth: "/camera/aligned_depth_to_color/image_raw".into(),
            occupancy: "/vln/vlmap/occupancy".into(),
            odom: "/odom".into(),
            tf: "/tf".into(),
            action_done: "/vln/action_done".into(),
            bumper: "/mobile_base/events/bumper".into(),
            action: "/vln/action".into(),
            status: "~status".into(),
        }
    }
}

/// The `vln_controller` node's configuration (`config/vln_controller.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerNodeConfig {
    /// The controller core: step sizes (`steps.turn_deg` is the turn angle of the whole chain),
    /// the step limit, the goal radius and the map planner.
    pub controller: ControllerConfig,
    /// The DD-PPO policy; when this section is present the policy decides instead of the map
    /// planner. Its `turn_angle_deg` / `forward_step_m` are taken from `controller.steps`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub policy: Option<PolicyConfig>,
    /// Topic names.
    pub topics: ControllerTopics,
    /// The odometry frame. `/vln/goal` targets in it or in `map_frame` are used as given (carried
    /// into `map` once the mapper publishes `map -> odom`); goals in another frame are placed from
    /// their rho / phi and the current pose.
    pub odom_frame: String,
    /// The map frame: once `map -> odom` arrives on `/tf`, the pose and the plans are in it.
    pub map_frame: String,
    /// How often the node checks whether it can decide, Hz.
    pub poll_rate_hz: f64,
    /// After an action is done, wait for a frame (occupancy grid for the planner, depth image for
    /// the policy) stamped after the completion before deciding again.
    pub wait_for_newer_frame: bool,
    /// Decide anyway (with the newest frame, logged) when no newer frame came within this, seconds.
    pub frame_wait_timeout_s: f64,
    /// An action the bridge has not reported within this, seconds, is taken as lost (a bridge
    /// that restarted): decided again, as one of `max_retries_per_goal`. Above the bridge's own
    /// `action_timeout_s` plus `settle_timeout_s`, so a slow action is never cut short.
    pub action_done_timeout_s: f64,
    /// Lost actions and motions the bridge stopped for stale odometry (`/odom` gone for a while)
    /// are decided again, up to this many per goal, once odometry is back; then the goal stops
    /// with the reason. 0 stops at the first.
    pub max_retries_per_goal: u32,
}

impl Default for ControllerNodeConfig {
    fn default() -> Self {
        Self {
            controller: ControllerConfig::default(),
            policy: None,
            topics: ControllerTopics::default(),
            odom_frame: "odom".into(),
            map_frame: "map".into(),
            poll_rate_hz: 50.0,
            wait_for_newer_frame: true,
            frame_wait_timeout_s: 3.0,
            action_done_timeout_s: 15.0,
            max_retries_per_goal: 3,
        }
    }
}

impl ControllerNodeConfig {
    /// Checks the node's own fields (the core checks its config when it is built).
    pub fn validate(&self) -> Result<(), String> {
        self.controller.validate().map_err(|e| e.to_string())?;
        let positive = [
            ("poll_rate_hz", self.poll_rate_hz),
            ("frame_wait_timeout_s", self.frame_wait_timeout_s),
            ("action_done_timeout_s", self.action_done_timeout_s),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be positive and finite, got {v}"));
            }
        }
        Ok(())
    }
}

/// Builds the configured decision core: the DD-PPO policy when `policy` is set, else the planner
/// (`vln_models::policy::build_controller`, as `vln eval` builds it).
pub fn build_core(config: &ControllerNodeConfig) -> Result<Box<dyn LocalController + Send>, String> {
    vln_models::policy::build_controller(&config.controller, config.policy.as_ref())
        .map_err(|e| e.to_string())
}

#[derive(Debug, Clone, PartialEq)]
enum Phase {
    /// A new goal: decide as soon as the inputs are there.
    Ready,
    /// An action is out; waiting for its completion.
    /// `contact`: a bumper press during this (forward) step was marked on the core's contact
    /// layer, so its failure re-plans instead of stopping.
    Waiting { step: u32, sent: Stamp, action: DiscreteAction, contact: bool },
    /// The action is done; waiting for a newer frame.
    Settling { done_at: Stamp },
    /// Stopped for this goal (reason in `last_reason`).
    Stopped,
}

/// A depth frame in metres.
#[derive(Debug, Clone)]
pub struct DepthFrame {
    /// When it was taken.
    pub stamp: Stamp,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` depths, metres (0 = no reading).
    pub depth_m: Vec<f32>,
}

/// The controller's state between callbacks.
pub struct ControllerNode {
    config: ControllerNodeConfig,
    follower: GoalFollower,
    uses_policy: bool,
    pose: MapPose,
    occupancy: Option<(Stamp, OccupancyGrid)>,
    depth: Option<DepthFrame>,
    phase: Phase,
    step: u32,
    last_reason: String,
    waited_warned: bool,
    /// Whether this node has heard the bumper pressed and not released since.
    bumper_held: bool,
    /// Whether the press now held (if any) is marked on the core's contact layer.
    held_press_marked: bool,
    /// Retries used for the current goal (`max_retries_per_goal`).
    retries: u32,
    /// Since when a retry waits for odometry to come back (cleared by the next message).
    awaiting_odometry_since: Option<Stamp>,
    /// Whether a `map -> odom` came after the newest occupancy grid: the mapper corrects the pose
    /// on the frame that grid is stamped with, so a decision in `map` waits for the transform
    /// sent after it, not one from before that frame.
    map_to_odom_since_grid: bool,
}

impl std::fmt::Debug for ControllerNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerNode")
            .field("phase", &self.phase)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl ControllerNode {
    /// A controller node around a decision core (see [`build_core`]).
    pub fn new(config: ControllerNodeConfig, core: Box<dyn LocalController + Send>) -> Result<Self, String> {
        config.validate()?;
        let uses_policy = config.policy.is_some();
        let follower = GoalFollower::new(&config.controller, core).map_err(|e| e.to_string())?;
        Ok(Self {
            pose: MapPose::new(&config.map_frame, &config.odom_frame),
            config,
            follower,
            uses_policy,
            occupancy: None,
            depth: None,
            phase: Phase::Stopped,
            step: 0,
            last_reason: "no goal yet".into(),
            waited_warned: false,
            bumper_held: false,
            held_press_marked: false,
            retries: 0,
            awaiting_odometry_since: None,
            map_to_odom_since_grid: false,
        })
    }

    /// The config in force.
    pub fn config(&self) -> &ControllerNodeConfig {
        &self.config
    }

    /// The reason of the last decision (or of the stop), for `~status`.
    pub fn last_reason(&self) -> &str {
        &self.last_reason
    }

    /// Whether the DD-PPO policy decides (the node then subscribes to depth).
    pub fn uses_policy(&self) -> bool {
        self.uses_policy
    }

    /// The newest odometry pose (carried into `map` once `map -> odom` is known).
    pub fn on_odometry(&mut self, odom_from_base: Pose2) {
        self.pose.on_odometry(odom_from_base);
        self.awaiting_odometry_since = None;
    }

    /// A `/tf` message: the mapper's `map -> odom`, when it holds one.
    pub fn on_tf(&mut self, msg: &vln_msgs::tf2_msgs::TFMessage) -> Result<(), String> {
        if self.pose.on_tf(msg)? {
            self.map_to_odom_since_grid = true;
        }
        Ok(())
    }

    /// Numbers this node's actions from `first` on: a node that restarts numbers them apart from
    /// its previous life's, whose completions may still arrive.
    pub fn number_steps_from(&mut self, first: u32) {
        self.step = first.saturating_sub(1);
    }

    /// The newest occupancy grid and its stamp.
    pub fn on_occupancy(&mut self, stamp: Stamp, grid: OccupancyGrid) {
        self.occupancy = Some((stamp, grid));
        self.map_to_odom_since_grid = false;
    }

    /// The newest depth frame.
    pub fn on_depth(&mut self, frame: DepthFrame) {
        self.depth = Some(frame);
    }

    /// A goal from the localizer (re-sent every update; only a real change starts a new goal).
    pub fn on_goal(&mut self, msg: &vm::PointGoal) -> Result<(), String> {
        let target_in_odom = if let Some(target) =
            self.pose.point_in_frame(&msg.header.frame_id, [msg.target.x, msg.target.y])
        {
            target
        } else {
            let pose = self.pose.pose().ok_or("a goal outside the odometry frame needs odometry first")?;
            let polar = vln_core::PolarGoal { rho_m: msg.rho_m, phi_rad: msg.phi_rad };
            pose.point_from_base(polar.point_in_base())
        };
        if !(target_in_odom[0].is_finite() && target_in_odom[1].is_finite()) {
            return Err(format!("goal target {target_in_odom:?} is not finite"));
        }
        let heading_rad = if msg.heading_only {
            if !msg.target_yaw_rad.is_finite() {
                return Err("a heading-only goal needs a finite target_yaw_rad".into());
            }
            Some(msg.target_yaw_rad)
        } else {
            None
        };
        let goal = FollowGoal { action_index: msg.action_index, target_in_odom, heading_rad };
        if self.follower.set_goal(goal).map_err(|e| e.to_string())? {
            tracing::info!(action_index = goal.action_index, x = target_in_odom[0], y = target_in_odom[1], heading = ?heading_rad, "new goal");
            if matches!(self.phase, Phase::Stopped) {
                self.phase = Phase::Ready;
            }
            self.retries = 0;
        }
        Ok(())
    }

    /// A bumper event (kobuki_msgs/BumperEvent's `bumper` and `state`). A press
    /// while a forward step is out is handed to the core with the newest pose; when the core marks
    /// it (the map planner's contact layer), that step's failure re-plans instead of stopping.
    pub fn on_bumper(&mut self, bumper: u8, state: u8) -> Result<(), String> {
        // An unknown bumper or state is refused before it changes anything: read as a press or a
        // release, it would hide a real one.
        let side = BumperSide::from_kobuki(bumper).ok_or_else(|| format!("unknown bumper {bumper}"))?;
        let pressed = match state {
            kobuki_msgs::BumperEvent::PRESSED => true,
            kobuki_msgs::BumperEvent::RELEASED => false,
            other => return Err(format!("unknown bumper state {other}")),
        };
        self.bumper_held = pressed;
        if !pressed {
            return Ok(());
        }
        self.held_press_marked = false;
        // Only a forward step's press is marked ahead of the robot: a press during a turn comes
        // from an obstacle beside it, and marking it ahead (as the simulator then reported every
        // press, on the centre bumper) put obstacles where there were none
        // (docs/navigation_nodes.md).
        let Phase::Waiting { step, action: DiscreteAction::MoveForward, ref mut contact, .. } = self.phase
        else {
            return Ok(());
        };
        let pose = self.pose.pose().ok_or("a bumper press before any odometry")?;
        if self.follower.on_contact(pose, side).map_err(|e| e.to_string())? {
            tracing::info!(
                step,
                ?side,
                x_m = pose.x_m,
                y_m = pose.y_m,
                "bumper contact marked; will re-plan"
            );
            *contact = true;
            self.held_press_marked = true;
        }
        Ok(())
    }

    /// The bridge finished an action. A failed motion stops the controller for this goal (the
    /// returned stop action tells the bridge and the localizer why), except a forward step stopped
    /// by a bumper contact that the planner marked: then it re-plans round the contact.
    ///
    /// The bridge and this node both hear the bumper, on their own threads, so the bridge's
    /// failed `action_done` may come first. A forward step that failed with the bridge's bumper
    /// reason before this node saw the press is marked here, as a centre contact at the newest
    /// pose (the press's side is not known yet). A bumper failure while this node knows the
    /// bumper is held is the bridge refusing to drive into it: the contact is marked and the goal
    /// decided again, as one of `max_retries_per_goal`.
    pub fn on_action_done(&mut self, msg: &vm::DiscreteAction, now: Stamp) -> Option<vm::DiscreteAction> {
        let Phase::Waiting { step, contact, action, .. } = self.phase else { return None };
        if msg.step != step {
            return None;
        }
        let bumper_failure =
            !msg.success && vln_bridge::Hazard::from_reason(&msg.reason) == Some(vln_bridge::Hazard::Bumper);
        let bumper_stop = bumper_failure && action == DiscreteAction::MoveForward;
        let contact = contact || (bumper_stop && !self.bumper_held && self.mark_contact_here());
        if !msg.success && contact {
            tracing::info!(step, reason = %msg.reason, "forward step ended at a marked contact: re-planning");
        }
        if msg.success || contact {
            // Settled from when the motion ended (the bridge's stamp), not from when this node
            // heard of it: a frame taken in between already shows the robot where it stopped.
            let done_at =
                vln_ros::convert::stamp_if_set(msg.header.stamp).filter(|ended| *ended <= now).unwrap_or(now);
            self.phase = Phase::Settling { done_at };
            self.waited_warned = false;
            None
        } else if vln_bridge::is_stale_odometry(&msg.reason) {
            // The bridge stopped the base because /odom went quiet: decide again once it is back.
            self.awaiting_odometry_since = Some(now);
            self.retry(now, format!("action {step} failed: {}", msg.reason))
        } else if crate::bridge::is_busy_refusal(&msg.reason) {
            // This node restarted while its previous life's motion was still running: decide
            // again after it (the bridge's action_timeout_s bounds it), not counted as a retry.
            tracing::info!(step, reason = %msg.reason, "the bridge is finishing an earlier motion: deciding again");
            self.phase = Phase::Settling { done_at: now };
            self.waited_warned = false;
            None
        } else if bumper_failure && matches!(action, DiscreteAction::TurnLeft | DiscreteAction::TurnRight) {
            // A turn in place stopped by a press: the base grazed something beside it (a real
            // base rolls a little off its turn; habitat's LoCoBot model does too). Nothing is
            // marked ahead (the press is not there) and the goal is decided again, as one of its
            // retries: ending the goal here ended whole episodes next to furniture.
            self.retry(now, format!("action {step} failed: {}", msg.reason))
        } else if bumper_stop && self.bumper_held {
            // The bridge refused to drive into a bumper still held. Turning stays allowed, so
            // with the press marked (once: a press heard outside a forward step is marked here)
            // a new plan can turn away from it, and a release may come meanwhile: decided
            // again, as one of the goal's retries (a robot pinned in place still stops).
            if !self.held_press_marked {
                self.mark_contact_here();
            }
            self.retry(now, format!("action {step} failed: {}", msg.reason))
        } else {
            Some(self.stop(now, false, format!("action {step} failed: {}", msg.reason)))
        }
    }

    /// Marks a centre contact at the newest pose (the press's side is not known here); whether
    /// the core marked it.
    fn mark_contact_here(&mut self) -> bool {
        let Some(pose) = self.pose.pose() else { return false };
        let marked = self.follower.on_contact(pose, BumperSide::Centre).unwrap_or_else(|e| {
            tracing::warn!(error = %e, "bumper contact not marked");
            false
        });
        self.held_press_marked |= marked;
        marked
    }

    /// Decides the goal again after a failure that says nothing about the goal (a lost action,
    /// stale odometry), or stops with `why` once the goal's retries are used.
    fn retry(&mut self, now: Stamp, why: String) -> Option<vm::DiscreteAction> {
        if self.retries >= self.config.max_retries_per_goal {
            let reason = format!("{why} ({} retries used)", self.retries);
            return Some(self.stop(now, false, reason));
        }
        self.retries += 1;
        tracing::warn!(retry = self.retries, of = self.config.max_retries_per_goal, %why, "deciding again");
        self.phase = Phase::Settling { done_at: now };
        self.waited_warned = false;
        None
    }

    fn stop(&mut self, now: Stamp, success: bool, reason: String) -> vm::DiscreteAction {
        tracing::info!(success, %reason, "controller stopped");
        self.phase = Phase::Stopped;
        self.step += 1;
        self.last_reason = reason.clone();
        let index = self.follower.goal().map_or(0, |g| g.action_index);
        action_msg(self.step, index, DiscreteAction::Stop, 0.0, 0.0, success, reason, now)
    }

    /// Decides when it is time to: returns the action to publish, if any.
    pub fn poll(&mut self, now: Stamp) -> Option<vm::DiscreteAction> {
        self.follower.goal()?;
        if let Some(since) = self.awaiting_odometry_since {
            if matches!(self.phase, Phase::Stopped) {
                return None;
            }
            let waited_s = now.secs_since(since);
            if waited_s > self.config.action_done_timeout_s {
                self.awaiting_odometry_since = None;
                return Some(self.stop(now, false, format!("no odometry for {waited_s:.1} s")));
            }
            return None;
        }
        match self.phase {
            Phase::Stopped => return None,
            Phase::Waiting { step, sent, .. } => {
                if now.secs_since(sent) > self.config.action_done_timeout_s {
                    let why = format!(
                        "no action_done for step {step} within {} s (is the bridge running?)",
                        self.config.action_done_timeout_s
                    );
                    return self.retry(now, why);
                }
                return None;
            }
            Phase::Settling { done_at } if self.config.wait_for_newer_frame => {
                let newest = if self.uses_policy {
                    self.depth.as_ref().map(|d| d.stamp)
                } else {
                    self.occupancy.as_ref().map(|o| o.0)
                };
                // In `map`, the planner also waits for the correction made on the grid's frame.
                let pose_behind = !self.uses_policy && self.pose.in_map() && !self.map_to_odom_since_grid;
                if newest.is_none_or(|s| s <= done_at) || pose_behind {
                    if now.secs_since(done_at) <= self.config.frame_wait_timeout_s {
                        return None;
                    }
                    if !self.waited_warned {
                        tracing::warn!(
                            waited_s = now.secs_since(done_at),
                            "no frame newer than the last action: deciding on the newest one"
                        );
                        self.waited_warned = true;
                    }
                }
            }
            Phase::Settling { .. } | Phase::Ready => {}
        }
        self.decide(now)
    }

    fn decide(&mut self, now: Stamp) -> Option<vm::DiscreteAction> {
        let goal = *self.follower.goal()?;
        let pose = self.pose.pose()?;
        let steps = self.config.controller.steps;
        let depth = match &self.depth {
            Some(d) => Some(DepthView::new(d.width, d.height, &d.depth_m).ok()?),
            None => None,
        };
        let position_goal = goal.heading_rad.is_none();
        if position_goal
            && ((self.uses_policy && depth.is_none()) || (!self.uses_policy && self.occupancy.is_none()))
        {
            return None; // inputs not there yet
        }
        let obs = Observation {
            pose,
            goal_in_odom: goal.target_in_odom,
            occupancy: self.occupancy.as_ref().map(|o| &o.1),
            depth,
        };
        let decision = match self.follower.decide(&obs)? {
            Outcome::Stopped { success, reason } => return Some(self.stop(now, success, reason)),
            Outcome::Act(d) => d,
        };
        let (nominal_forward_m, turn_rad) = decision.action.nominal_motion(&steps);
        // A shortened final step asks the bridge for its own distance.
        let forward_m = decision.forward_m().unwrap_or(nominal_forward_m);
        self.step += 1;
        self.last_reason = decision.reason.to_string();
        self.phase = Phase::Waiting { step: self.step, sent: now, action: decision.action, contact: false };
        tracing::debug!(step = self.step, action = %decision.action, reason = %decision.reason, "decision");
        let reason = decision.reason.to_string();
        Some(action_msg(
            self.step,
            goal.action_index,
            decision.action,
            forward_m,
            turn_rad,
            true,
            reason,
            now,
        ))
    }
}

#[allow(clippy::too_many_arguments)] // one message, field by field
fn action_msg(
    step: u32,
    action_index: u32,
    action: DiscreteAction,
    forward_m: f64,
    turn_rad: f64,
    success: bool,
    reason: String,
    now: Stamp,
) -> vm::DiscreteAction {
    let mut msg = vm::DiscreteAction {
        step,
        action_index,
        action: action.index(),
        forward_m,
        turn_rad,
        success,
        reason,
        ..Default::default()
    };
    msg.header.stamp = vln_ros::convert::time_from_stamp(now);
    msg
}

#[cfg(test)]
mod tests {
    use super::*;
    use vln_core::{Cell, MapFrame, Occupancy};

    fn node() -> ControllerNode {
        let cfg = ControllerNodeConfig::default();
        let core = build_core(&cfg).unwrap();
        ControllerNode::new(cfg, core).unwrap()
    }

    fn free_grid() -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 200, 200, Occupancy::Free)
    }

    fn goal(x: f64, y: f64, index: u32) -> vm::PointGoal {
        let mut g = vm::PointGoal { action_index: index, target_yaw_rad: f64::NAN, ..Default::default() };
        g.header.frame_id = "odom".into();
        g.target.x = x;
        g.target.y = y;
        g
    }

    #[test]
    fn one_action_per_completed_step_and_a_newer_frame() {
        let mut n = node();
        let t = |s: f64| Stamp::from_secs_f64(s);
        n.on_odometry(Pose2::default());
        n.on_goal(&goal(2.0, 0.0, 0)).unwrap();
        assert!(n.poll(t(1.0)).is_none(), "no map yet: no decision");
        n.on_occupancy(t(1.0), free_grid());
        let a = n.poll(t(1.1)).unwrap();
        assert_eq!((a.action, a.step), (1, 1));
        assert!((a.forward_m - 0.25).abs() < 1e-12);
        assert!(n.poll(t(1.2)).is_none(), "waits for action_done");
        let done = vm::DiscreteAction { step: 1, action: 1, success: true, ..Default::default() };
        assert!(n.on_action_done(&done, t(2.0)).is_none());
        assert!(n.poll(t(2.1)).is_none(), "waits for a frame newer than the completion");
        n.on_occupancy(t(2.2), free_grid());
        assert_eq!(n.poll(t(2.3)).unwrap().step, 2);
        // A failed motion stops with the bridge's reason.
        let failed = vm::DiscreteAction {
            step: 2,
            action: 1,
            success: false,
            reason: "action timed out after 10.0 s".into(),
            ..Default::default()
        };
        let stop = n.on_action_done(&failed, t(3.0)).unwrap();
        assert_eq!(stop.action, 0);
        assert!(!stop.success && stop.reason.contains("timed out"), "{stop:?}");
        assert!(n.poll(t(3.5)).is_none(), "stays stopped for this goal");
        // A new step of the plan starts again.
        n.on_goal(&goal(0.0, 2.0, 1)).unwrap();
        assert_eq!(n.poll(t(4.0)).unwrap().action, 2, "goal to the left: turn left");
    }

    /// With pose correction the mapper corrects `map -> odom` on the frame its grid is stamped
    /// with: a grid taken after the motion ended (even before this node heard of the end) is the
    /// one to wait for, and the decision waits for the transform sent after it too, or it would
    /// read the robot where an older correction put it (under wheel slip, ahead of where it is).
    #[test]
    fn in_map_a_decision_waits_for_a_frame_after_the_stop_and_the_correction_after_that() {
        let mut n = node();
        let t = |s: f64| Stamp::from_secs_f64(s);
        let map_to_odom = |x: f64| {
            crate::mapper_node::map_to_odom_msg("map", "odom", Stamp::default(), Pose2::new(x, 0.0, 0.0))
        };
        n.on_tf(&map_to_odom(0.0)).unwrap();
        n.on_odometry(Pose2::default());
        n.on_goal(&goal(2.0, 0.0, 0)).unwrap();
        n.on_occupancy(t(1.0), free_grid());
        assert_eq!(n.poll(t(1.2)).unwrap().step, 1, "a new goal is decided at once");
        // The motion ended at 2.0 (the bridge's stamp); this node hears of it at 2.5.
        let mut done = vm::DiscreteAction { step: 1, action: 1, success: true, ..Default::default() };
        done.header.stamp = vln_ros::convert::time_from_stamp(t(2.0));
        n.on_odometry(Pose2::new(0.3, 0.0, 0.0));
        assert!(n.on_action_done(&done, t(2.5)).is_none());
        n.on_occupancy(t(1.9), free_grid());
        n.on_tf(&map_to_odom(0.0)).unwrap();
        assert!(n.poll(t(2.6)).is_none(), "a grid from during the motion is not the one");
        n.on_occupancy(t(2.1), free_grid());
        assert!(n.poll(t(2.7)).is_none(), "taken after the stop, but its correction is not in");
        // The correction says odometry over-reported: the robot is 0.25 m behind it.
        n.on_tf(&map_to_odom(-0.05)).unwrap();
        let second = n.poll(t(2.8)).expect("decides on the corrected pose");
        assert_eq!((second.step, second.action), (2, 1));
        assert_eq!(n.pose.pose(), Some(Pose2::new(0.25, 0.0, 0.0)));
    }

    #[test]
    fn stale_odometry_and_lost_actions_are_decided_again_within_the_retries() {
        let mut n = forward_step_out();
        let t = |s: f64| Stamp::from_secs_f64(s);
        let stale = |step: u32| vm::DiscreteAction {
            step,
            action: 1,
            success: false,
            reason: vln_bridge::FailureReason::StaleOdometry { age_s: 0.6 }.to_string(),
            ..Default::default()
        };
        // /odom went quiet: no stop, and no decision until odometry is back.
        assert!(n.on_action_done(&stale(1), t(2.0)).is_none());
        n.on_occupancy(t(2.2), free_grid());
        assert!(n.poll(t(3.0)).is_none(), "waits for odometry");
        n.on_odometry(Pose2::new(0.1, 0.0, 0.0));
        let again = n.poll(t(4.1)).expect("decided again once odometry is back");
        assert_eq!((again.action, again.step), (1, 2));
        // A lost action (no action_done: the bridge restarted) is decided again after the timeout.
        let timeout = ControllerNodeConfig::default().action_done_timeout_s;
        assert!(n.poll(t(4.1 + timeout - 0.1)).is_none(), "still waiting");
        assert!(n.poll(t(4.2 + timeout)).is_none(), "taken as lost: settling");
        n.on_occupancy(t(4.3 + timeout), free_grid());
        let third = n.poll(t(4.4 + timeout)).expect("decided again");
        assert_eq!(third.step, 3);
        // The third retry is the last; the fourth failure stops with the reason.
        assert!(n.on_action_done(&stale(3), t(30.0)).is_none());
        n.on_odometry(Pose2::new(0.1, 0.0, 0.0));
        n.on_occupancy(t(30.1), free_grid());
        let fourth = n.poll(t(30.2)).expect("decided again");
        let stop = n.on_action_done(&stale(fourth.step), t(31.0)).expect("retries used: stop");
        assert!(
            !stop.success && stop.reason.contains("odometry is stale") && stop.reason.contains("3 retries"),
            "{stop:?}"
        );
        // A restarted controller's first action refused because its previous life's motion still
        // runs: decided again, numbered apart from that life's.
        let mut n = forward_step_out();
        let busy = vm::DiscreteAction {
            step: 1,
            action: 1,
            success: false,
            reason: format!("move_forward while step 4 {}", crate::bridge::BUSY_REFUSAL),
            ..Default::default()
        };
        for k in 0..5 {
            // However often: the earlier motion ends within the bridge's action_timeout_s.
            let busy = vm::DiscreteAction { step: n.step, ..busy.clone() };
            assert!(n.on_action_done(&busy, t(2.0 + f64::from(k))).is_none(), "not a stop");
            n.on_occupancy(t(2.1 + f64::from(k)), free_grid());
            assert!(n.poll(t(2.2 + f64::from(k))).is_some(), "decided again");
        }
        assert_eq!(n.retries, 0, "busy refusals use no retries");
        let mut m = node();
        m.number_steps_from(1 << 20);
        m.on_odometry(Pose2::default());
        m.on_goal(&goal(2.0, 0.0, 0)).unwrap();
        m.on_occupancy(t(1.0), free_grid());
        assert_eq!(m.poll(t(1.1)).unwrap().step, 1 << 20);
        // Odometry that never comes back stops the goal too.
        let mut n = forward_step_out();
        assert!(n.on_action_done(&stale(1), t(2.0)).is_none());
        let stop = n.poll(t(2.0 + timeout + 0.1)).expect("no odometry: stop");
        assert!(stop.reason.contains("no odometry"), "{stop:?}");
    }

    /// A node on the free floor with a goal 2 m ahead, whose first forward step is out and has
    /// moved 0.1 m.
    fn forward_step_out() -> ControllerNode {
        let mut n = node();
        let t = |s: f64| Stamp::from_secs_f64(s);
        n.on_odometry(Pose2::default());
        n.on_goal(&goal(2.0, 0.0, 0)).unwrap();
        n.on_occupancy(t(1.0), free_grid());
        let a = n.poll(t(1.1)).unwrap();
        assert_eq!(a.action, 1, "forward on the free floor");
        n.on_odometry(Pose2::new(0.1, 0.0, 0.0));
        n
    }

    /// The bridge's report that step 1 (forward) stopped at the bumper.
    fn bumper_stop() -> vm::DiscreteAction {
        vm::DiscreteAction {
            step: 1,
            action: 1,
            success: false,
            reason: "safety stop: Bumper".into(),
            ..Default::default()
        }
    }

    #[test]
    fn a_bumper_press_during_a_forward_step_re_plans_round_the_contact() {
        let mut n = forward_step_out();
        let t = |s: f64| Stamp::from_secs_f64(s);
        assert!(n.on_bumper(9, kobuki_msgs::BumperEvent::PRESSED).is_err(), "an unknown bumper is refused");
        assert!(n.on_bumper(kobuki_msgs::BumperEvent::CENTER, 7).is_err(), "an unknown state is refused");
        assert!(!n.bumper_held, "and neither was taken as a press");
        n.on_bumper(kobuki_msgs::BumperEvent::CENTER, kobuki_msgs::BumperEvent::PRESSED).unwrap();
        let failed = bumper_stop();
        assert!(n.on_action_done(&failed, t(2.0)).is_none(), "no stop: the contact is marked");
        n.on_occupancy(t(2.2), free_grid());
        let next = n.poll(t(2.3)).unwrap();
        // Without the contact the free floor ahead would mean another forward.
        assert!(next.action == 2 || next.action == 3, "turns away from the contact: {next:?}");
        // A press during a turn is not marked ahead; the turn is decided again, as one of the
        // goal's retries, and once they are used the goal stops with the reason.
        n.on_bumper(kobuki_msgs::BumperEvent::LEFT, kobuki_msgs::BumperEvent::PRESSED).unwrap();
        let mut turn = next;
        let mut clock = 3.0;
        let stop = loop {
            let turn_failed = vm::DiscreteAction { step: turn.step, action: turn.action, ..failed.clone() };
            if let Some(stop) = n.on_action_done(&turn_failed, t(clock)) {
                break stop;
            }
            n.on_occupancy(t(clock + 0.2), free_grid());
            turn = n.poll(t(clock + 0.3)).expect("decided again after a grazed turn");
            assert!(turn.action == 2 || turn.action == 3, "still turning away, not forward: {turn:?}");
            clock += 1.0;
            assert!(clock < 10.0, "more grazed turns than retries");
        };
        assert!(stop.action == 0 && stop.reason.contains("3 retries used"), "{stop:?}");
    }

    #[test]
    fn a_bumper_stop_heard_from_the_bridge_before_the_press_re_plans_too() {
        let mut n = forward_step_out();
        let t = |s: f64| Stamp::from_secs_f64(s);
        let failed = bumper_stop();
        assert!(n.on_action_done(&failed, t(2.0)).is_none(), "no stop: the contact is marked");
        // The press itself, heard late, changes nothing.
        n.on_bumper(kobuki_msgs::BumperEvent::CENTER, kobuki_msgs::BumperEvent::PRESSED).unwrap();
        n.on_occupancy(t(2.2), free_grid());
        let next = n.poll(t(2.3)).unwrap();
        assert!(next.action == 2 || next.action == 3, "turns away from the contact: {next:?}");
        // The bumper still held, the bridge refuses the next forward: that stops.
        let turned =
            vm::DiscreteAction { step: next.step, action: next.action, success: true, ..failed.clone() };
        assert!(n.on_action_done(&turned, t(3.0)).is_none());
        n.on_occupancy(t(3.2), free_grid());
        let mut forward = n.poll(t(3.3)).unwrap();
        while forward.action != 1 {
            let done = vm::DiscreteAction {
                step: forward.step,
                action: forward.action,
                success: true,
                ..failed.clone()
            };
            assert!(n.on_action_done(&done, t(3.4)).is_none());
            n.on_occupancy(t(3.5), free_grid());
            forward = n.poll(t(3.6)).unwrap();
        }
        // The bumper still held, the bridge refuses each forward: decided again (the planner
        // may turn away) until the goal's retries are used, then it stops with the reason.
        let mut clock = 4.0;
        let mut refusals = 0;
        let mut yaw_rad = 0.0;
        let stop = loop {
            clock += 1.0;
            let reply = if forward.action == 1 {
                refusals += 1;
                vm::DiscreteAction { step: forward.step, ..failed.clone() }
            } else {
                // The turns happen: odometry follows them (the robot stays where it is).
                yaw_rad += if forward.action == 2 { 15f64.to_radians() } else { -15f64.to_radians() };
                n.on_odometry(Pose2::new(0.1, 0.0, yaw_rad));
                vm::DiscreteAction {
                    step: forward.step,
                    action: forward.action,
                    success: true,
                    ..failed.clone()
                }
            };
            if let Some(stop) = n.on_action_done(&reply, t(clock)) {
                break stop;
            }
            assert!(refusals <= 4, "more refusals than retries");
            n.on_occupancy(t(clock + 0.2), free_grid());
            forward =
                n.poll(t(clock + 0.3)).unwrap_or_else(|| panic!("no decision: {n:?}, {}", n.last_reason()));
        };
        assert!(stop.action == 0 && stop.reason.contains("Bumper"), "{stop:?}");
        assert!(stop.reason.contains("3 retries used"), "{stop:?}");
        assert_eq!(refusals, 4, "the first refusal and one per retry");
        // A cliff stop on a forward step is not a contact: it stops.
        let mut n = forward_step_out();
        let cliff = vm::DiscreteAction { reason: "safety stop: Cliff".into(), ..failed };
        assert_eq!(n.on_action_done(&cliff, t(2.0)).unwrap().action, 0);
    }

    #[test]
    fn heading_goals_turn_in_place_and_silence_from_the_bridge_stops() {
        let mut n = node();
        let t = |s: f64| Stamp::from_secs_f64(s);
        n.on_odometry(Pose2::default());
        let mut g = goal(0.0, 0.0, 0);
        g.heading_only = true;
        g.target_yaw_rad = -0.5;
        n.on_goal(&g).unwrap();
        let a = n.poll(t(1.0)).unwrap();
        assert_eq!(a.action, 3, "heading to the right: turn right");
        assert!((a.turn_rad + 15f64.to_radians()).abs() < 1e-12);
        // A silent bridge: each action is taken as lost and decided again, then the goal stops.
        let mut sent = 1;
        let stop = (2..200)
            .find_map(|s| {
                let out = n.poll(t(f64::from(s)))?;
                if out.action == 0 {
                    return Some(out);
                }
                sent += 1;
                None
            })
            .expect("a stop");
        assert!(stop.reason.contains("no action_done") && stop.reason.contains("3 retries"), "{stop:?}");
        assert_eq!(sent, 4, "the first action and three retries");
        n.on_odometry(Pose2::new(0.0, 0.0, -0.45));
        g.target_yaw_rad = -0.46;
        n.on_goal(&g).unwrap();
        let stop = n.poll(t(201.0)).unwrap();
        assert!(stop.action == 0 && stop.success && stop.reason.contains("heading reached"), "{stop:?}");
    }
}
