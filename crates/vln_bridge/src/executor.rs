//! The action executor: a state machine fed odometry, safety events and ticks of the injected
//! clock, producing velocity commands that drive one motion to its end and then reporting what was
//! achieved.

use serde::{Deserialize, Serialize};
use vln_controller::DiscreteAction;
use vln_core::{wrap_angle, Pose2, Stamp};

use crate::{BridgeConfig, BridgeError};

/// A velocity command for the base: forward speed and counter-clockwise turn rate.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Forward speed, m/s (`geometry_msgs/Twist.linear.x`).
    pub linear_mps: f64,
    /// Turn rate, rad/s, positive counter-clockwise (`angular.z`).
    pub angular_rps: f64,
}

impl Twist {
    /// Standing still.
    pub const ZERO: Twist = Twist { linear_mps: 0.0, angular_rps: 0.0 };
}

/// One odometry reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomSample {
    /// The base's pose in the odometry frame.
    pub pose: Pose2,
    /// When the pose was measured.
    pub stamp: Stamp,
}

/// A motion to execute, in the robot's base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Motion {
    /// Stand still (completes at once).
    Stop,
    /// Drive straight; negative drives backwards.
    Forward {
        /// Distance, metres.
        distance_m: f64,
    },
    /// Rotate in place; positive is to the left.
    Turn {
        /// Angle, radians.
        angle_rad: f64,
    },
}

/// A safety sensor of the base.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hazard {
    /// A bumper is pressed.
    Bumper,
    /// A cliff sensor sees no floor.
    Cliff,
    /// A wheel lost contact with the floor.
    WheelDrop,
}

/// A change of a safety sensor (kobuki_msgs' BumperEvent / CliffEvent / WheelDropEvent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SafetyEvent {
    /// Which sensor.
    pub hazard: Hazard,
    /// Pressed / cliff seen / wheel dropped (true) or released (false).
    pub active: bool,
}

/// Why a motion did not complete.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum FailureReason {
    /// A safety sensor fired during the motion, or was already active for a motion it forbids.
    Hazard {
        /// Which sensor.
        hazard: Hazard,
    },
    /// Odometry stopped arriving.
    StaleOdometry {
        /// Age of the newest odometry reading, seconds.
        age_s: f64,
    },
    /// No odometry arrived to start the motion from.
    NoOdometry,
    /// The motion did not finish in time.
    Timeout {
        /// Time spent, seconds.
        elapsed_s: f64,
    },
    /// The bridge is shutting down.
    Shutdown,
    /// The motion was cancelled by the caller.
    Cancelled,
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureReason::Hazard { hazard } => write!(f, "safety stop: {hazard:?}"),
            FailureReason::StaleOdometry { age_s } => write!(f, "odometry is stale ({age_s:.2} s old)"),
            FailureReason::NoOdometry => f.write_str("no odometry to start from"),
            FailureReason::Timeout { elapsed_s } => write!(f, "action timed out after {elapsed_s:.1} s"),
            FailureReason::Shutdown => f.write_str("bridge shut down"),
            FailureReason::Cancelled => f.write_str("action cancelled"),
        }
    }
}

/// Whether a failure reason, as [`FailureReason`]'s `Display` writes it in `/vln/action_done`,
/// says odometry was missing (stale, or none to start from): an input fault that passes, not a
/// verdict on the motion, so the controller may decide again once odometry is back.
pub fn is_stale_odometry(reason: &str) -> bool {
    reason.starts_with("odometry is stale") || reason == FailureReason::NoOdometry.to_string()
}

impl Hazard {
    /// The hazard named by a failure reason as [`FailureReason`]'s `Display` writes it in
    /// `/vln/action_done` (`"safety stop: Bumper"`), so a subscriber can tell a bumper stop from
    /// other failures without a second message.
    pub fn from_reason(reason: &str) -> Option<Hazard> {
        let name = reason.strip_prefix("safety stop: ")?;
        [Hazard::Bumper, Hazard::Cliff, Hazard::WheelDrop].into_iter().find(|h| format!("{h:?}") == name)
    }
}

/// How a motion ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome")]
pub enum Outcome {
    /// The motion reached its target within tolerance.
    Succeeded,
    /// The motion was stopped early.
    Failed {
        /// Why.
        reason: FailureReason,
    },
}

/// The report of one finished motion (the node publishes it as `/vln/action_done`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Completion {
    /// The discrete action, when the motion was started from one.
    pub action: Option<DiscreteAction>,
    /// The motion asked for.
    pub motion: Motion,
    /// How it ended.
    pub outcome: Outcome,
    /// Distance driven along the start heading, metres (odometry).
    pub forward_m: f64,
    /// Angle turned, radians, positive to the left (odometry, unwrapped).
    pub turn_rad: f64,
    /// Time from start to end, seconds.
    pub elapsed_s: f64,
}

/// What the node does after feeding the executor one event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The velocity command.
    pub twist: Twist,
    /// Whether to publish `twist` (true while a motion runs and on the step that ends it).
    pub publish: bool,
    /// The motion that just finished, if any.
    pub completion: Option<Completion>,
}

impl Output {
    fn idle() -> Self {
        Self { twist: Twist::ZERO, publish: false, completion: None }
    }

    fn finished(completion: Completion) -> Self {
        Self { twist: Twist::ZERO, publish: true, completion: Some(completion) }
    }
}

#[derive(Debug, Clone, Copy)]
struct Run {
    action: Option<DiscreteAction>,
    motion: Motion,
    started: Stamp,
    /// Odometry pose the motion is measured from; `None` while waiting for the first reading.
    start_pose: Option<Pose2>,
    last_yaw_rad: f64,
    turned_rad: f64,
    forward_m: f64,
    /// Set once the target is reached: the base is commanded still and settling.
    settle: Option<Settle>,
    /// Set when a bumper press stopped the motion: the base is backing off before the failure
    /// is reported (`bumper_back_off_m`).
    back_off: Option<BackOff>,
}

/// The base backing off from a bumper press before the motion's failure is reported.
#[derive(Debug, Clone, Copy)]
struct BackOff {
    /// When the press came.
    since: Stamp,
    /// The odometry pose at the press (None while no odometry has come): the back-off is
    /// measured from it, along its heading.
    from: Option<Pose2>,
    /// How far the base has backed off so far, metres (odometry).
    backed_m: f64,
}

/// The base coming to rest after its motion's target was reached.
#[derive(Debug, Clone, Copy)]
struct Settle {
    /// When the target was reached (the stop command).
    since: Stamp,
    /// The odometry pose the base is measured against for being at rest, and when it was there.
    anchor: Pose2,
    anchor_stamp: Stamp,
}

#[derive(Debug, Clone, Copy)]
enum State {
    Idle,
    Running(Run),
    ShutDown,
}

/// Executes one motion at a time as velocity commands closed on odometry.
#[derive(Debug, Clone)]
pub struct ActionExecutor {
    config: BridgeConfig,
    state: State,
    last_odom: Option<OdomSample>,
    last_twist: Twist,
    last_tick: Option<Stamp>,
    hazards: [bool; 3],
}

fn hazard_slot(h: Hazard) -> usize {
    match h {
        Hazard::Bumper => 0,
        Hazard::Cliff => 1,
        Hazard::WheelDrop => 2,
    }
}

const HAZARDS: [Hazard; 3] = [Hazard::Bumper, Hazard::Cliff, Hazard::WheelDrop];

/// Moves `current` towards `target` by at most `max_step`.
fn ramp(current: f64, target: f64, max_step: f64) -> f64 {
    current + (target - current).clamp(-max_step, max_step)
}

/// The speed of a trapezoidal profile with `remaining` distance to go: as fast as allowed while
/// still able to brake at `accel` before the end, never slower than `min` (which keeps the base
/// creeping through its dead band), signed like `remaining`.
fn profile_speed(remaining: f64, max: f64, accel: f64, min: f64) -> f64 {
    let speed = (2.0 * accel * remaining.abs()).sqrt().min(max).max(min);
    speed.copysign(remaining)
}

impl ActionExecutor {
    /// An executor with a validated config.
    pub fn new(config: BridgeConfig) -> Result<Self, BridgeError> {
        config.validate()?;
        Ok(Self {
            config,
            state: State::Idle,
            last_odom: None,
            last_twist: Twist::ZERO,
            last_tick: None,
            hazards: [false; 3],
        })
    }

    /// The config in force.
    pub fn config(&self) -> &BridgeConfig {
        &self.config
    }

    /// Whether a motion is running.
    pub fn is_busy(&self) -> bool {
        matches!(self.state, State::Running(_))
    }

    /// Starts a discrete action with the configured step sizes.
    pub fn start_action(&mut self, action: DiscreteAction, now: Stamp) -> Result<Output, BridgeError> {
        let (forward_m, turn_rad) = action.nominal_motion(&self.config.steps);
        let motion = match action {
            DiscreteAction::Stop => Motion::Stop,
            DiscreteAction::MoveForward => Motion::Forward { distance_m: forward_m },
            DiscreteAction::TurnLeft | DiscreteAction::TurnRight => Motion::Turn { angle_rad: turn_rad },
        };
        self.start(Some(action), motion, now)
    }

    /// Starts an arbitrary motion (no discrete action attached).
    pub fn start_motion(&mut self, motion: Motion, now: Stamp) -> Result<Output, BridgeError> {
        self.start(None, motion, now)
    }

    fn start(
        &mut self,
        action: Option<DiscreteAction>,
        motion: Motion,
        now: Stamp,
    ) -> Result<Output, BridgeError> {
        match self.state {
            State::ShutDown => return Err(BridgeError::ShutDown),
            State::Running(_) => return Err(BridgeError::Busy),
            State::Idle => {}
        }
        let amount = match motion {
            Motion::Stop => 0.0,
            Motion::Forward { distance_m } => distance_m,
            Motion::Turn { angle_rad } => angle_rad,
        };
        if !amount.is_finite() {
            return Err(BridgeError::InvalidMotion(format!("{motion:?}")));
        }
        let mut run = Run {
            action,
            motion,
            started: now,
            start_pose: None,
            last_yaw_rad: 0.0,
            turned_rad: 0.0,
            forward_m: 0.0,
            settle: None,
            back_off: None,
        };
        tracing::debug!(?action, ?motion, "motion started");
        if motion == Motion::Stop {
            return Ok(Output::finished(self.completion(&run, now, Outcome::Succeeded)));
        }
        // Forward motions are refused while any hazard is active; turning in place stays allowed
        // with a pressed bumper so the robot can turn away from what it touches.
        for hazard in HAZARDS {
            let forbids = match motion {
                Motion::Forward { .. } => true,
                _ => hazard != Hazard::Bumper,
            };
            if self.hazards[hazard_slot(hazard)] && forbids {
                let outcome = Outcome::Failed { reason: FailureReason::Hazard { hazard } };
                return Ok(Output::finished(self.completion(&run, now, outcome)));
            }
        }
        if let Some(odom) = self.last_odom.filter(|o| now.secs_since(o.stamp) <= self.config.odom_timeout_s) {
            run.start_pose = Some(odom.pose);
            run.last_yaw_rad = odom.pose.yaw_rad;
        }
        self.state = State::Running(run);
        self.last_twist = Twist::ZERO;
        self.last_tick = Some(now);
        Ok(Output { twist: Twist::ZERO, publish: true, completion: None })
    }

    /// Feeds one odometry reading. Readings older than the newest one are ignored.
    pub fn on_odometry(&mut self, sample: OdomSample) {
        let p = sample.pose;
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()) {
            tracing::warn!(?sample, "non-finite odometry ignored");
            return;
        }
        if self.last_odom.is_some_and(|o| sample.stamp < o.stamp) {
            tracing::debug!(?sample, "out-of-order odometry ignored");
            return;
        }
        self.last_odom = Some(sample);
        if let State::Running(run) = &mut self.state {
            match run.start_pose {
                None => {
                    run.start_pose = Some(p);
                    run.last_yaw_rad = p.yaw_rad;
                }
                Some(start) => {
                    run.turned_rad += wrap_angle(p.yaw_rad - run.last_yaw_rad);
                    run.last_yaw_rad = p.yaw_rad;
                    run.forward_m =
                        (p.x_m - start.x_m) * start.yaw_rad.cos() + (p.y_m - start.y_m) * start.yaw_rad.sin();
                }
            }
            if let Some(back) = &mut run.back_off {
                match back.from {
                    None => back.from = Some(p),
                    Some(from) => {
                        back.backed_m = -((p.x_m - from.x_m) * from.yaw_rad.cos()
                            + (p.y_m - from.y_m) * from.yaw_rad.sin());
                    }
                }
            }
            if let Some(settle) = &mut run.settle {
                let moved = (p.x_m - settle.anchor.x_m).hypot(p.y_m - settle.anchor.y_m)
                    > self.config.still_distance_m
                    || wrap_angle(p.yaw_rad - settle.anchor.yaw_rad).abs()
                        > self.config.still_angle_deg.to_radians();
                if moved {
                    settle.anchor = p;
                    settle.anchor_stamp = sample.stamp;
                }
            }
        }
    }

    /// Feeds a safety sensor change; an activation stops the running motion at once.
    pub fn on_safety_event(&mut self, event: SafetyEvent, now: Stamp) -> Output {
        self.hazards[hazard_slot(event.hazard)] = event.active;
        if !event.active {
            return Output::idle();
        }
        tracing::warn!(hazard = ?event.hazard, "safety event");
        match self.state {
            // A press during a back-off is the same contact (the Kobuki's bumpers face forward).
            State::Running(Run { back_off: Some(_), .. }) if event.hazard == Hazard::Bumper => {
                self.hold_still(now)
            }
            State::Running(run @ Run { back_off: None, .. })
                if event.hazard == Hazard::Bumper && self.config.bumper_back_off_m > 0.0 =>
            {
                let from = self.last_odom.map(|o| o.pose);
                tracing::info!(back_off_m = self.config.bumper_back_off_m, motion = ?run.motion, "bumper pressed: backing off");
                self.state = State::Running(Run {
                    back_off: Some(BackOff { since: now, from, backed_m: 0.0 }),
                    ..run
                });
                self.hold_still(now)
            }
            State::Running(run) => self.fail(run, now, FailureReason::Hazard { hazard: event.hazard }),
            // Idle: make sure the base stands still.
            _ => Output { twist: Twist::ZERO, publish: true, completion: None },
        }
    }

    /// Cancels the running motion (if any) and stands still.
    pub fn cancel(&mut self, now: Stamp) -> Output {
        match self.state {
            State::Running(run) => self.fail(run, now, FailureReason::Cancelled),
            _ => Output::idle(),
        }
    }

    /// Stops for good: the running motion fails with `Shutdown`, later starts are refused.
    pub fn shutdown(&mut self, now: Stamp) -> Output {
        let out = match self.state {
            State::Running(run) => self.fail(run, now, FailureReason::Shutdown),
            _ => Output { twist: Twist::ZERO, publish: true, completion: None },
        };
        self.state = State::ShutDown;
        out
    }

    /// One control step at time `now` (call it at the control rate, e.g. 50 Hz).
    pub fn tick(&mut self, now: Stamp) -> Output {
        let State::Running(run) = self.state else {
            return Output::idle();
        };
        if let Some(back) = run.back_off {
            return self.backing_off(run, back, now);
        }
        let elapsed_s = now.secs_since(run.started);
        if elapsed_s > self.config.action_timeout_s {
            return self.fail(run, now, FailureReason::Timeout { elapsed_s });
        }
        if run.start_pose.is_none() {
            if elapsed_s > self.config.odom_timeout_s {
                return self.fail(run, now, FailureReason::NoOdometry);
            }
            return self.hold_still(now);
        }
        let age_s = self.last_odom.map_or(f64::INFINITY, |o| now.secs_since(o.stamp));
        if age_s > self.config.odom_timeout_s {
            return self.fail(run, now, FailureReason::StaleOdometry { age_s });
        }
        let cfg = &self.config;
        let (target_linear, target_angular, remaining, tolerance) = match run.motion {
            Motion::Stop => (0.0, 0.0, 0.0, 1.0),
            Motion::Forward { distance_m } => {
                let remaining = distance_m - run.forward_m;
                let v =
                    profile_speed(remaining, cfg.max_linear_mps, cfg.linear_accel_mps2, cfg.min_linear_mps);
                // Heading drift since the start: steer it back to zero.
                let drift = wrap_angle(run.turned_rad);
                let w = (-cfg.heading_hold_gain * drift).clamp(-cfg.max_angular_rps, cfg.max_angular_rps);
                (v, w, remaining, cfg.distance_tolerance_m)
            }
            Motion::Turn { angle_rad } => {
                let remaining = angle_rad - run.turned_rad;
                let w = profile_speed(
                    remaining,
                    cfg.max_angular_rps,
                    cfg.angular_accel_rps2,
                    cfg.min_angular_rps,
                );
                (0.0, w, remaining, cfg.angle_tolerance_deg.to_radians())
            }
        };
        if let Some(settle) = run.settle {
            return self.settling(run, settle, now);
        }
        if remaining.abs() <= tolerance {
            let odom = self.last_odom.map_or(Pose2::default(), |o| o.pose);
            let settle = Settle { since: now, anchor: odom, anchor_stamp: now };
            self.state = State::Running(Run { settle: Some(settle), ..run });
            return self.settling(run, settle, now);
        }
        let dt = self.last_tick.map_or(0.0, |t| now.secs_since(t)).clamp(0.0, cfg.max_tick_s);
        let twist = Twist {
            linear_mps: ramp(self.last_twist.linear_mps, target_linear, cfg.linear_accel_mps2 * dt)
                .clamp(-cfg.max_linear_mps, cfg.max_linear_mps),
            angular_rps: ramp(self.last_twist.angular_rps, target_angular, cfg.angular_accel_rps2 * dt)
                .clamp(-cfg.max_angular_rps, cfg.max_angular_rps),
        };
        self.last_twist = twist;
        self.last_tick = Some(now);
        tracing::trace!(
            linear_mps = twist.linear_mps,
            angular_rps = twist.angular_rps,
            remaining,
            "bridge tick"
        );
        Output { twist, publish: true, completion: None }
    }

    /// The target is reached: command the base still and report the motion done once odometry
    /// shows it at rest (or after `settle_timeout_s`).
    fn settling(&mut self, run: Run, settle: Settle, now: Stamp) -> Output {
        let cfg = &self.config;
        let at_rest = now.secs_since(settle.anchor_stamp) >= cfg.still_window_s;
        let waited_s = now.secs_since(settle.since);
        if at_rest || waited_s >= cfg.settle_timeout_s {
            if !at_rest {
                tracing::warn!(waited_s, "base still moving after its motion ended; reporting it done");
            }
            self.state = State::Idle;
            self.last_twist = Twist::ZERO;
            self.last_tick = Some(now);
            let completion = self.completion(&run, now, Outcome::Succeeded);
            tracing::debug!(?completion, settle_s = waited_s, "motion done");
            return Output::finished(completion);
        }
        self.hold_still(now)
    }

    /// After a bumper press: reverse until `bumper_back_off_m` is backed off, then report the
    /// motion failed for the press. Ends early (with a warning) after `settle_timeout_s` or when
    /// odometry goes stale, so a pinned base still reports.
    fn backing_off(&mut self, run: Run, back: BackOff, now: Stamp) -> Output {
        let cfg = &self.config;
        let remaining = cfg.bumper_back_off_m - back.backed_m;
        let waited_s = now.secs_since(back.since);
        let age_s = self.last_odom.map_or(f64::INFINITY, |o| now.secs_since(o.stamp));
        let stale = age_s > cfg.odom_timeout_s;
        if remaining <= cfg.distance_tolerance_m || waited_s >= cfg.settle_timeout_s || stale {
            if remaining > cfg.distance_tolerance_m {
                tracing::warn!(backed_m = back.backed_m, waited_s, odom_age_s = age_s, "back-off cut short");
            }
            return self.fail(run, now, FailureReason::Hazard { hazard: Hazard::Bumper });
        }
        // Reversed like a forward step: ramped up, braking before the end.
        let target = -profile_speed(remaining, cfg.max_linear_mps, cfg.linear_accel_mps2, cfg.min_linear_mps);
        let dt = self.last_tick.map_or(0.0, |t| now.secs_since(t)).clamp(0.0, cfg.max_tick_s);
        let twist = Twist {
            linear_mps: ramp(self.last_twist.linear_mps, target, cfg.linear_accel_mps2 * dt)
                .clamp(-cfg.max_linear_mps, cfg.max_linear_mps),
            angular_rps: 0.0,
        };
        self.last_twist = twist;
        self.last_tick = Some(now);
        tracing::trace!(linear_mps = twist.linear_mps, remaining, "backing off");
        Output { twist, publish: true, completion: None }
    }

    fn hold_still(&mut self, now: Stamp) -> Output {
        self.last_twist = Twist::ZERO;
        self.last_tick = Some(now);
        Output { twist: Twist::ZERO, publish: true, completion: None }
    }

    fn fail(&mut self, run: Run, now: Stamp, reason: FailureReason) -> Output {
        self.state = State::Idle;
        self.last_twist = Twist::ZERO;
        self.last_tick = Some(now);
        tracing::warn!(%reason, motion = ?run.motion, "motion failed");
        Output::finished(self.completion(&run, now, Outcome::Failed { reason }))
    }

    fn completion(&self, run: &Run, now: Stamp, outcome: Outcome) -> Completion {
        Completion {
            action: run.action,
            motion: run.motion,
            outcome,
            forward_m: run.forward_m,
            turn_rad: run.turned_rad,
            elapsed_s: now.secs_since(run.started).max(0.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_brakes_near_the_end_and_keeps_the_sign() {
        assert_eq!(profile_speed(1.0, 0.2, 0.5, 0.02), 0.2);
        assert!((profile_speed(0.01, 0.2, 0.5, 0.02) - 0.1).abs() < 1e-12);
        assert_eq!(profile_speed(-1e-6, 0.2, 0.5, 0.02), -0.02);
        assert_eq!(ramp(0.0, 1.0, 0.1), 0.1);
        assert_eq!(ramp(0.5, 0.45, 0.1), 0.45);
    }

    #[test]
    fn a_hazard_is_read_back_from_the_reason_it_wrote() {
        for hazard in [Hazard::Bumper, Hazard::Cliff, Hazard::WheelDrop] {
            assert_eq!(Hazard::from_reason(&FailureReason::Hazard { hazard }.to_string()), Some(hazard));
        }
        assert_eq!(Hazard::from_reason(&FailureReason::NoOdometry.to_string()), None);
        assert_eq!(Hazard::from_reason("safety stop: Bumpers"), None);
        assert!(is_stale_odometry(&FailureReason::StaleOdometry { age_s: 0.61 }.to_string()));
        assert!(is_stale_odometry(&FailureReason::NoOdometry.to_string()));
        assert!(!is_stale_odometry(&FailureReason::Timeout { elapsed_s: 10.0 }.to_string()));
        assert!(!is_stale_odometry(&FailureReason::Hazard { hazard: Hazard::Bumper }.to_string()));
    }
}
