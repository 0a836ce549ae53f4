//! Glue of the `vln_bridge` node: `/vln/action` (vln_msgs/DiscreteAction) becomes velocity
//! commands on `/mobile_base/commands/velocity` closed on `/odom`, through the pure
//! [`vln_bridge::ActionExecutor`]; the achieved motion goes out on `/vln/action_done`. Bumper and
//! cliff events (kobuki_msgs) stop the base at once. The node calls [`BridgeNode`]'s methods from
//! its callbacks and its control timer and publishes what they return.

use serde::{Deserialize, Serialize};
use vln_bridge::{
    ActionExecutor, BridgeConfig, Completion, Hazard, Motion, OdomSample, Outcome, Output, SafetyEvent,
};
use vln_core::{DiscreteAction, Stamp};
use vln_msgs::{geometry_msgs, kobuki_msgs, vln_msgs as vm};

use crate::map_frame::MapPose;

/// Topic names of the bridge (remap them here or in the launch file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeTopics {
    /// Discrete actions in (vln_msgs/DiscreteAction).
    pub action: String,
    /// Completions out (vln_msgs/DiscreteAction).
    pub action_done: String,
    /// Odometry in (nav_msgs/Odometry).
    pub odom: String,
    /// Transforms in (tf2_msgs/TFMessage): the mapper's `map -> odom` when it corrects the pose;
    /// motions are then closed on the corrected pose.
    pub tf: String,
    /// Velocity commands out (geometry_msgs/Twist).
    pub velocity: String,
    /// Bumper events in (kobuki_msgs/BumperEvent).
    pub bumper: String,
    /// Cliff events in (kobuki_msgs/CliffEvent).
    pub cliff: String,
}

impl Default for BridgeTopics {
    fn default() -> Self {
        Self {
            action: "/vln/action".into(),
            action_done: "/vln/action_done".into(),
            odom: "/odom".into(),
            tf: "/tf".into(),
            velocity: "/mobile_base/commands/velocity".into(),
            bumper: "/mobile_base/events/bumper".into(),
            cliff: "/mobile_base/events/cliff".into(),
        }
    }
}

/// The `vln_bridge` node's configuration (`config/vln_bridge.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeNodeConfig {
    /// Speeds, ramps, tolerances, timeouts and the default step sizes of the executor core.
    pub executor: BridgeConfig,
    /// Topic names.
    pub topics: BridgeTopics,
    /// Rate of the control loop (velocity commands and watchdogs), Hz.
    pub control_rate_hz: f64,
    /// Execute the forward distance / turn angle that the action message asks for (the
    /// controller's step sizes, so the turn angle is set once, end to end); when false, or when
    /// the message leaves them at 0, the executor's `steps` are used.
    pub use_requested_motion: bool,
    /// Largest requested forward distance accepted, metres (larger requests are refused).
    pub max_requested_forward_m: f64,
    /// Largest requested turn accepted, degrees.
    pub max_requested_turn_deg: f64,
    /// The odometry frame (`/odom`'s).
    pub odom_frame: String,
    /// The map frame: once `map -> odom` arrives on `/tf`, each forward step and turn is closed on
    /// `map_from_odom * odom_from_base` (odometry between corrections).
    pub map_frame: String,
}

impl Default for BridgeNodeConfig {
    fn default() -> Self {
        Self {
            executor: BridgeConfig::default(),
            topics: BridgeTopics::default(),
            control_rate_hz: 50.0,
            use_requested_motion: true,
            max_requested_forward_m: 1.0,
            max_requested_turn_deg: 180.0,
            odom_frame: "odom".into(),
            map_frame: "map".into(),
        }
    }
}

impl BridgeNodeConfig {
    /// Checks what the executor's own validation does not cover.
    pub fn validate(&self) -> Result<(), String> {
        self.executor.validate().map_err(|e| e.to_string())?;
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.control_rate_hz) || self.control_rate_hz > 1000.0 {
            return Err(format!("control_rate_hz must be in (0, 1000], got {}", self.control_rate_hz));
        }
        if !ok(self.max_requested_forward_m) || !ok(self.max_requested_turn_deg) {
            return Err("max_requested_forward_m and max_requested_turn_deg must be positive".into());
        }
        Ok(())
    }
}

/// What to publish after one event.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BridgeOut {
    /// A velocity command.
    pub twist: Option<geometry_msgs::Twist>,
    /// Completions for `/vln/action_done`, in order (header stamps are left for the node to set).
    pub done: Vec<vm::DiscreteAction>,
}

#[derive(Debug, Clone)]
struct Pending {
    step: u32,
    action_index: u32,
    action: u8,
    stop_reason: String,
    stop_success: bool,
}

/// The bridge's state between callbacks.
#[derive(Debug)]
pub struct BridgeNode {
    config: BridgeNodeConfig,
    executor: ActionExecutor,
    pending: Option<Pending>,
    pose: MapPose,
}

/// The end of the reason of an action refused because another motion runs (a controller that
/// restarted while its previous life's motion was under way): the controller decides again.
pub const BUSY_REFUSAL: &str = "is still running";

/// Whether an `action_done` reason is a refusal because another motion was running.
pub fn is_busy_refusal(reason: &str) -> bool {
    reason.ends_with(BUSY_REFUSAL)
}

/// A core twist as its message.
pub fn twist_msg(linear_mps: f64, angular_rps: f64) -> geometry_msgs::Twist {
    let mut t = geometry_msgs::Twist::default();
    t.linear.x = linear_mps;
    t.angular.z = angular_rps;
    t
}

impl BridgeNode {
    /// A bridge with a checked config.
    pub fn new(config: BridgeNodeConfig) -> Result<Self, String> {
        config.validate()?;
        let executor = ActionExecutor::new(config.executor.clone()).map_err(|e| e.to_string())?;
        let pose = MapPose::new(&config.map_frame, &config.odom_frame);
        Ok(Self { config, executor, pending: None, pose })
    }

    /// The config in force.
    pub fn config(&self) -> &BridgeNodeConfig {
        &self.config
    }

    /// One odometry reading (carried into `map` once `map -> odom` is known).
    pub fn on_odometry(&mut self, msg: &vln_msgs::nav_msgs::Odometry) -> Result<(), vln_ros::RosError> {
        let (stamp, odom_from_base) = vln_ros::convert::pose_from_odometry(msg)?;
        let pose = self.pose.on_odometry(odom_from_base);
        self.executor.on_odometry(OdomSample { pose, stamp });
        Ok(())
    }

    /// A `/tf` message: the mapper's `map -> odom`, when it holds one. The next odometry reading
    /// carries it to the executor (odometry comes at 20-50 Hz, corrections at most per frame).
    pub fn on_tf(&mut self, msg: &vln_msgs::tf2_msgs::TFMessage) -> Result<(), String> {
        self.pose.on_tf(msg).map(|_| ())
    }

    fn motion_of(&self, msg: &vm::DiscreteAction, action: DiscreteAction) -> Result<Motion, String> {
        let steps = &self.config.executor.steps;
        let asked = |v: f64, fallback: f64| {
            if self.config.use_requested_motion && v != 0.0 {
                v
            } else {
                fallback
            }
        };
        let motion = match action {
            DiscreteAction::Stop => Motion::Stop,
            DiscreteAction::MoveForward => {
                Motion::Forward { distance_m: asked(msg.forward_m, steps.forward_m) }
            }
            DiscreteAction::TurnLeft => Motion::Turn { angle_rad: asked(msg.turn_rad, steps.turn_rad()) },
            DiscreteAction::TurnRight => Motion::Turn { angle_rad: asked(msg.turn_rad, -steps.turn_rad()) },
        };
        match motion {
            Motion::Forward { distance_m }
                if !(distance_m.is_finite() && distance_m.abs() <= self.config.max_requested_forward_m) =>
            {
                Err(format!(
                    "forward_m {distance_m} is not within +-{} m",
                    self.config.max_requested_forward_m
                ))
            }
            Motion::Turn { angle_rad }
                if !(angle_rad.is_finite()
                    && angle_rad.abs().to_degrees() <= self.config.max_requested_turn_deg) =>
            {
                Err(format!(
                    "turn_rad {angle_rad} is not within +-{} deg",
                    self.config.max_requested_turn_deg
                ))
            }
            Motion::Turn { angle_rad } if (action == DiscreteAction::TurnLeft) != (angle_rad > 0.0) => {
                Err(format!("{action} with turn_rad {angle_rad} turns the wrong way"))
            }
            Motion::Forward { distance_m } if distance_m < 0.0 => {
                Err(format!("move_forward with forward_m {distance_m} would drive backwards"))
            }
            m => Ok(m),
        }
    }

    /// A new action. A stop cancels any running motion; a motion while another runs is refused
    /// with a failed completion (the controller waits for completions, so this is a protocol error).
    pub fn on_action(&mut self, msg: &vm::DiscreteAction, now: Stamp) -> BridgeOut {
        let refuse = |reason: String| {
            tracing::warn!(step = msg.step, %reason, "action refused");
            let mut done = done_msg(msg.step, msg.action, 0.0, 0.0, false, reason);
            done.action_index = msg.action_index;
            BridgeOut { twist: None, done: vec![done] }
        };
        let action = match DiscreteAction::from_index(i64::from(msg.action)) {
            Ok(a) => a,
            Err(e) => return refuse(e.to_string()),
        };
        let motion = match self.motion_of(msg, action) {
            Ok(m) => m,
            Err(e) => return refuse(e),
        };
        let mut out = BridgeOut::default();
        if action == DiscreteAction::Stop && self.executor.is_busy() {
            // The running motion's completion goes out first, then the stop's.
            let cancelled = self.executor.cancel(now);
            out = self.convert(cancelled);
        } else if self.executor.is_busy() {
            return refuse(format!(
                "{action} while step {} {BUSY_REFUSAL}",
                self.pending.as_ref().map_or(0, |p| p.step)
            ));
        }
        self.pending = Some(Pending {
            step: msg.step,
            action_index: msg.action_index,
            action: msg.action,
            stop_reason: msg.reason.clone(),
            stop_success: msg.success,
        });
        match self.executor.start_motion(motion, now) {
            Ok(o) => {
                let started = self.convert(o);
                tracing::debug!(step = msg.step, %action, ?motion, "action started");
                // A cancelled motion's completion goes out before the new action's.
                out.done.extend(started.done);
                BridgeOut { twist: started.twist.or(out.twist), done: out.done }
            }
            Err(e) => {
                self.pending = None;
                refuse(e.to_string())
            }
        }
    }

    /// A bumper event. One with an unknown bumper or state is refused with the reason: read as
    /// a release, it would clear a real press.
    pub fn on_bumper(&mut self, msg: &kobuki_msgs::BumperEvent, now: Stamp) -> Result<BridgeOut, String> {
        use kobuki_msgs::BumperEvent as E;
        if msg.bumper > E::RIGHT || msg.state > E::PRESSED {
            return Err(format!("unknown bumper {} or state {}", msg.bumper, msg.state));
        }
        let event = SafetyEvent { hazard: Hazard::Bumper, active: msg.state == E::PRESSED };
        let out = self.executor.on_safety_event(event, now);
        Ok(self.convert(out))
    }

    /// A cliff event. One with an unknown sensor or state is refused with the reason.
    pub fn on_cliff(&mut self, msg: &kobuki_msgs::CliffEvent, now: Stamp) -> Result<BridgeOut, String> {
        use kobuki_msgs::CliffEvent as E;
        if msg.sensor > E::RIGHT || msg.state > E::CLIFF {
            return Err(format!("unknown sensor {} or state {}", msg.sensor, msg.state));
        }
        let event = SafetyEvent { hazard: Hazard::Cliff, active: msg.state == E::CLIFF };
        let out = self.executor.on_safety_event(event, now);
        Ok(self.convert(out))
    }

    /// One control step.
    pub fn tick(&mut self, now: Stamp) -> BridgeOut {
        let out = self.executor.tick(now);
        self.convert(out)
    }

    /// Shutting down: the base stops, a running motion fails with "bridge shut down".
    pub fn shutdown(&mut self, now: Stamp) -> BridgeOut {
        let out = self.executor.shutdown(now);
        let mut converted = self.convert(out);
        converted.twist = Some(twist_msg(0.0, 0.0));
        converted
    }

    fn convert(&mut self, out: Output) -> BridgeOut {
        let twist = out.publish.then(|| twist_msg(out.twist.linear_mps, out.twist.angular_rps));
        let done = out.completion.map(|c| self.completion_msg(&c)).into_iter().collect();
        BridgeOut { twist, done }
    }

    fn completion_msg(&mut self, c: &Completion) -> vm::DiscreteAction {
        let pending = self.pending.take();
        let (step, action) =
            pending.as_ref().map_or((0, c.action.map_or(0, DiscreteAction::index)), |p| (p.step, p.action));
        let (mut success, mut reason) = match c.outcome {
            Outcome::Succeeded => (true, String::new()),
            Outcome::Failed { reason } => (false, reason.to_string()),
        };
        // A stop carries the controller's verdict through to the localizer.
        if let (Motion::Stop, Some(p)) = (c.motion, &pending) {
            success = success && p.stop_success;
            reason = if reason.is_empty() { p.stop_reason.clone() } else { reason };
        }
        tracing::info!(step, action, success, forward_m = c.forward_m, turn_deg = c.turn_rad.to_degrees(), elapsed_s = c.elapsed_s, %reason, "action done");
        let mut done = done_msg(step, action, c.forward_m, c.turn_rad, success, reason);
        done.action_index = pending.map_or(0, |p| p.action_index);
        done
    }
}

fn done_msg(
    step: u32,
    action: u8,
    forward_m: f64,
    turn_rad: f64,
    success: bool,
    reason: String,
) -> vm::DiscreteAction {
    vm::DiscreteAction { step, action, forward_m, turn_rad, success, reason, ..Default::default() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odom(x: f64, yaw: f64, t: f64) -> vln_msgs::nav_msgs::Odometry {
        let mut m = vln_msgs::nav_msgs::Odometry::default();
        m.header.stamp = vln_ros::convert::time_from_stamp(Stamp::from_secs_f64(t));
        m.pose.pose.position.x = x;
        m.pose.pose.orientation = vln_ros::convert::quaternion_from_yaw(yaw);
        m
    }

    #[test]
    fn requested_turn_is_executed_and_bad_requests_are_refused() {
        let mut b = BridgeNode::new(BridgeNodeConfig::default()).unwrap();
        b.on_odometry(&odom(0.0, 0.0, 1.0)).unwrap();
        let t = Stamp::from_secs_f64(1.0);
        let ask =
            vm::DiscreteAction { action: 2, step: 7, turn_rad: 10f64.to_radians(), ..Default::default() };
        let out = b.on_action(&ask, t);
        assert!(out.done.is_empty() && out.twist.is_some());
        // Another motion while this one runs is refused with a reason, the first keeps running.
        let out = b.on_action(&vm::DiscreteAction { action: 1, step: 8, ..Default::default() }, t);
        let done = &out.done[0];
        assert!(!done.success && done.step == 8 && done.reason.contains("still running"), "{done:?}");
        // Odometry reaches 10 deg: the turn finishes (not the configured 15), reported once the
        // base has been still for the executor's still window (0.1 s).
        b.on_odometry(&odom(0.0, 10f64.to_radians(), 1.5)).unwrap();
        assert!(b.tick(Stamp::from_secs_f64(1.5)).done.is_empty(), "reported before the base is at rest");
        b.on_odometry(&odom(0.0, 10f64.to_radians(), 1.62)).unwrap();
        let out = b.tick(Stamp::from_secs_f64(1.62));
        let done = &out.done[0];
        assert!(
            done.success && done.step == 7 && (done.turn_rad.to_degrees() - 10.0).abs() < 1e-9,
            "{done:?}"
        );
        let wrong_way = vm::DiscreteAction { action: 3, step: 9, turn_rad: 0.2, ..Default::default() };
        assert!(b.on_action(&wrong_way, t).done[0].reason.contains("wrong way"));
        let bad = vm::DiscreteAction { action: 9, step: 10, ..Default::default() };
        assert!(!b.on_action(&bad, t).done[0].success);
    }

    fn map_to_odom(x: f64) -> vln_msgs::tf2_msgs::TFMessage {
        crate::mapper_node::map_to_odom_msg(
            "map",
            "odom",
            Stamp::default(),
            vln_core::Pose2::new(x, 0.0, 0.0),
        )
    }

    /// A forward step closed on the corrected pose: odometry says 0.25 m, but the mapper has
    /// moved `map -> odom` back by 0.05 m (the wheels slipped), so the step is not done until
    /// odometry reports 0.30 m.
    #[test]
    fn a_forward_step_is_closed_on_the_corrected_pose() {
        let mut b = BridgeNode::new(BridgeNodeConfig::default()).unwrap();
        b.on_tf(&map_to_odom(0.0)).unwrap();
        b.on_odometry(&odom(0.0, 0.0, 1.0)).unwrap();
        let ask = vm::DiscreteAction { action: 1, step: 1, forward_m: 0.25, ..Default::default() };
        assert!(b.on_action(&ask, Stamp::from_secs_f64(1.0)).done.is_empty());
        b.on_tf(&map_to_odom(-0.05)).unwrap();
        let mut t = 1.0;
        let mut done = Vec::new();
        for x in [0.1, 0.2, 0.25, 0.25, 0.25, 0.3, 0.3, 0.3] {
            t += 0.06;
            b.on_odometry(&odom(x, 0.0, t)).unwrap();
            done.extend(b.tick(Stamp::from_secs_f64(t)).done.into_iter().map(|d| (x, d)));
        }
        let (x, d) = done.first().expect("the step finished");
        assert!(*x >= 0.3 - 1e-9 && d.success && (d.forward_m - 0.25).abs() < 0.01, "at odometry {x}: {d:?}");
        // A transform that is not finite is refused; the correction in force stays.
        let mut bad = map_to_odom(0.0);
        bad.transforms[0].transform.translation.y = f64::NAN;
        assert!(b.on_tf(&bad).is_err());
    }

    #[test]
    fn a_stop_carries_the_controller_verdict_and_a_bumper_stops_a_motion() {
        let mut b = BridgeNode::new(BridgeNodeConfig::default()).unwrap();
        b.on_odometry(&odom(0.0, 0.0, 1.0)).unwrap();
        let t = Stamp::from_secs_f64(1.0);
        let stop = vm::DiscreteAction {
            action: 0,
            step: 3,
            success: false,
            reason: "goal is unreachable".into(),
            ..Default::default()
        };
        let out = b.on_action(&stop, t);
        let done = &out.done[0];
        assert!(!done.success && done.reason == "goal is unreachable" && done.step == 3, "{done:?}");
        let fwd = vm::DiscreteAction { action: 1, step: 4, ..Default::default() };
        assert!(b.on_action(&fwd, t).done.is_empty());
        // A stop during a motion reports the cancelled motion first, then the stop.
        let out =
            b.on_action(&vm::DiscreteAction { action: 0, step: 5, success: true, ..Default::default() }, t);
        assert_eq!(out.done.iter().map(|d| (d.step, d.success)).collect::<Vec<_>>(), [(4, false), (5, true)]);
        assert!(b.on_action(&fwd, t).done.is_empty());
        // An unknown bumper or state is refused, not read as a release of the press to come.
        let t2 = Stamp::from_secs_f64(1.1);
        assert!(b.on_bumper(&kobuki_msgs::BumperEvent { bumper: 7, state: 1 }, t2).is_err());
        assert!(b.on_bumper(&kobuki_msgs::BumperEvent { bumper: 1, state: 9 }, t2).is_err());
        assert!(b.on_cliff(&kobuki_msgs::CliffEvent { sensor: 0, state: 4, bottom: 0 }, t2).is_err());
        // A press stops the base at once; with the default back-off the failure comes once the
        // base has backed off (vln_bridge's unicycle tests drive that), so nothing is done yet.
        let out = b.on_bumper(&kobuki_msgs::BumperEvent { bumper: 1, state: 1 }, t2).unwrap();
        assert!(out.done.is_empty(), "{:?}", out.done);
        assert_eq!(out.twist.unwrap().linear.x, 0.0);
        let reversing = b.tick(Stamp::from_secs_f64(1.12)).twist.map(|t| t.linear.x);
        assert!(reversing.is_some_and(|x| x < 0.0), "backing off: {reversing:?}");
        // Without the back-off the press ends the motion at once.
        let mut config = BridgeNodeConfig::default();
        config.executor.bumper_back_off_m = 0.0;
        let mut b = BridgeNode::new(config).unwrap();
        b.on_odometry(&odom(0.0, 0.0, 1.0)).unwrap();
        assert!(b.on_action(&fwd, t).done.is_empty());
        let out = b.on_bumper(&kobuki_msgs::BumperEvent { bumper: 1, state: 1 }, t2).unwrap();
        let done = &out.done[0];
        assert!(!done.success && done.reason.contains("Bumper"), "{done:?}");
        assert_eq!(out.twist.unwrap().linear.x, 0.0);
    }
}
