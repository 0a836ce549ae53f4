//! The executor driving a test double of the Kobuki base: a unicycle integrated at 50 Hz that
//! applies each command one tick late (the base's command latency) and publishes odometry every
//! tick. Nothing here is the real base; it only checks the control loop closes.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use vln_bridge::{
    ActionExecutor, BridgeConfig, BridgeError, Completion, FailureReason, Hazard, Motion, OdomSample,
    Outcome, Output, SafetyEvent, Twist,
};
use vln_controller::DiscreteAction;
use vln_core::{wrap_angle, Pose2, Stamp};

const DT_S: f64 = 0.02;

/// The unicycle test double.
struct Base {
    pose: Pose2,
    /// The command being applied during the current tick (the previous tick's output).
    applied: Twist,
    now: Stamp,
    /// Whether the wheels turn at all (false: stalled against something).
    wheels_free: bool,
    /// Whether odometry is published.
    odom_alive: bool,
    /// Total unwrapped rotation, for checking turns across +-pi.
    turned_rad: f64,
    /// After a stop command the base rolls on this far per tick for this many ticks.
    coast: (f64, usize),
    coasting_ticks: usize,
}

impl Base {
    fn new(pose: Pose2) -> Self {
        Self {
            pose,
            applied: Twist::ZERO,
            now: Stamp::from_secs_f64(100.0),
            wheels_free: true,
            odom_alive: true,
            turned_rad: 0.0,
            coast: (0.0, 0),
            coasting_ticks: 0,
        }
    }

    fn odom(&self) -> OdomSample {
        OdomSample { pose: self.pose, stamp: self.now }
    }

    /// Integrates one tick with the applied command (midpoint rule), then queues `next`.
    fn step(&mut self, next: Twist) {
        if self.wheels_free {
            let Twist { linear_mps: v, angular_rps: w } = self.applied;
            let mid = self.pose.yaw_rad + w * DT_S / 2.0;
            self.pose = Pose2::new(
                self.pose.x_m + v * DT_S * mid.cos(),
                self.pose.y_m + v * DT_S * mid.sin(),
                self.pose.yaw_rad + w * DT_S,
            );
            self.turned_rad += w * DT_S;
            if self.coasting_ticks > 0 {
                self.coasting_ticks -= 1;
                let yaw = self.pose.yaw_rad;
                self.pose = Pose2::new(
                    self.pose.x_m + self.coast.0 * yaw.cos(),
                    self.pose.y_m + self.coast.0 * yaw.sin(),
                    yaw,
                );
            }
        }
        if self.applied.linear_mps != 0.0 && next == Twist::ZERO {
            self.coasting_ticks = self.coast.1;
        }
        self.applied = next;
        self.now = self.now.plus_secs(DT_S);
    }
}

struct Trace {
    completion: Completion,
    commands: Vec<Twist>,
}

/// Runs one action to completion (or `max_ticks`), with `hook` called before every tick.
fn execute(
    exec: &mut ActionExecutor,
    base: &mut Base,
    action: DiscreteAction,
    max_ticks: usize,
    mut hook: impl FnMut(usize, &mut Base, &mut ActionExecutor) -> Option<Output>,
) -> Trace {
    exec.on_odometry(base.odom());
    let mut out = exec.start_action(action, base.now).unwrap();
    let mut commands = vec![out.twist];
    for i in 0..max_ticks {
        if let Some(c) = out.completion {
            return Trace { completion: c, commands };
        }
        base.step(out.twist);
        if base.odom_alive {
            exec.on_odometry(base.odom());
        }
        out = match hook(i, base, exec) {
            Some(o) => o,
            None => exec.tick(base.now),
        };
        commands.push(out.twist);
    }
    panic!("action did not finish in {max_ticks} ticks");
}

fn no_hook(_: usize, _: &mut Base, _: &mut ActionExecutor) -> Option<Output> {
    None
}

/// Lets the base coast one more tick (the last command is still applied) and stops.
fn settle(base: &mut Base) {
    base.step(Twist::ZERO);
    base.step(Twist::ZERO);
}

#[test]
fn forward_quarter_metre_within_two_centimetres() {
    let mut exec = ActionExecutor::new(BridgeConfig::default()).unwrap();
    let start = Pose2::new(1.0, -2.0, 0.7);
    let mut base = Base::new(start);
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, no_hook);
    settle(&mut base);
    assert_eq!(trace.completion.outcome, Outcome::Succeeded);
    assert_eq!(trace.completion.action, Some(DiscreteAction::MoveForward));
    let moved = base.pose.distance_to(start);
    println!("forward: moved {moved:.4} m in {:.2} s", trace.completion.elapsed_s);
    assert!((moved - 0.25).abs() < 0.02, "moved {moved}");
    assert!((trace.completion.forward_m - 0.25).abs() <= 0.011, "reported {}", trace.completion.forward_m);
    assert!(wrap_angle(base.pose.yaw_rad - start.yaw_rad).abs() < 1f64.to_radians());
    assert_eq!(*trace.commands.last().unwrap(), Twist::ZERO, "ends with a zero command");
    // 0.25 m at <= 0.2 m/s with a 0.5 m/s^2 ramp takes more than 1.25 s and well under the timeout.
    assert!(
        trace.completion.elapsed_s > 1.25 && trace.completion.elapsed_s < 4.0,
        "{}",
        trace.completion.elapsed_s
    );
}

#[test]
fn a_coasting_base_is_reported_done_where_it_comes_to_rest() {
    // The base rolls on 4 cm over 0.2 s after the stop command: the motion is reported once
    // odometry is still, with the distance the base really covered; without the wait (still
    // window 0) it is reported at the stop command, 4 cm short.
    let start = Pose2::new(0.0, 0.0, 0.0);
    let run = |still_window_s: f64| {
        let mut exec =
            ActionExecutor::new(BridgeConfig { still_window_s, ..BridgeConfig::default() }).unwrap();
        let mut base = Base::new(start);
        base.coast = (0.004, 10);
        let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, no_hook);
        (trace.completion, base.pose.distance_to(start))
    };
    let (done, at_report_m) = run(BridgeConfig::default().still_window_s);
    println!("waiting: reported {:.3} m, base at {at_report_m:.3} m", done.forward_m);
    assert_eq!(done.outcome, Outcome::Succeeded);
    assert!((done.forward_m - 0.29).abs() < 0.012, "{}", done.forward_m);
    assert!((done.forward_m - at_report_m).abs() < 1e-3, "{} vs {at_report_m}", done.forward_m);
    let (early, _) = run(0.0);
    println!("not waiting: reported {:.3} m", early.forward_m);
    assert!((early.forward_m - 0.25).abs() < 0.012, "{}", early.forward_m);
    assert!(done.elapsed_s > early.elapsed_s + 0.2, "{} vs {}", done.elapsed_s, early.elapsed_s);
}

#[test]
fn turns_fifteen_degrees_within_one_degree_both_ways() {
    for (action, sign) in [(DiscreteAction::TurnLeft, 1.0), (DiscreteAction::TurnRight, -1.0)] {
        let mut exec = ActionExecutor::new(BridgeConfig::default()).unwrap();
        let mut base = Base::new(Pose2::new(0.0, 0.0, 3.1)); // across +-pi when turning left
        let trace = execute(&mut exec, &mut base, action, 2000, no_hook);
        settle(&mut base);
        assert_eq!(trace.completion.outcome, Outcome::Succeeded);
        let turned_deg = base.turned_rad.to_degrees();
        println!("{action}: turned {turned_deg:.3} deg in {:.2} s", trace.completion.elapsed_s);
        assert!((turned_deg - sign * 15.0).abs() < 1.0, "{action}: turned {turned_deg} deg");
        assert!((trace.completion.turn_rad.to_degrees() - sign * 15.0).abs() <= 0.51);
        assert!(base.pose.distance_to(Pose2::new(0.0, 0.0, 0.0)) < 1e-9, "turns in place");
    }
}

#[test]
fn a_full_circle_of_turns_accumulates_without_drift() {
    let mut exec = ActionExecutor::new(BridgeConfig::default()).unwrap();
    let mut base = Base::new(Pose2::new(0.0, 0.0, 0.0));
    for _ in 0..24 {
        let trace = execute(&mut exec, &mut base, DiscreteAction::TurnLeft, 2000, no_hook);
        assert_eq!(trace.completion.outcome, Outcome::Succeeded);
    }
    settle(&mut base);
    let err_deg = (base.turned_rad.to_degrees() - 360.0).abs();
    assert!(err_deg < 24.0 * 0.5 + 1.0, "24 turns: {} deg", base.turned_rad.to_degrees());
}

#[test]
fn odometry_stopping_mid_action_stops_with_a_reason() {
    let cfg = BridgeConfig::default();
    let mut exec = ActionExecutor::new(cfg.clone()).unwrap();
    let mut base = Base::new(Pose2::default());
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, |i, b, _| {
        if i == 20 {
            b.odom_alive = false;
        }
        None
    });
    match trace.completion.outcome {
        Outcome::Failed { reason: FailureReason::StaleOdometry { age_s } } => {
            assert!(age_s > cfg.odom_timeout_s && age_s < cfg.odom_timeout_s + 2.0 * DT_S, "{age_s}")
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(*trace.commands.last().unwrap(), Twist::ZERO);
    assert!(trace.completion.forward_m > 0.0 && trace.completion.forward_m < 0.25);
    assert!(!exec.is_busy());
}

#[test]
fn bumper_stops_at_once_and_blocks_forward_but_not_turns() {
    let cfg = BridgeConfig { bumper_back_off_m: 0.0, ..BridgeConfig::default() };
    let mut exec = ActionExecutor::new(cfg).unwrap();
    let mut base = Base::new(Pose2::default());
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, |i, b, e| {
        (i == 30).then(|| e.on_safety_event(SafetyEvent { hazard: Hazard::Bumper, active: true }, b.now))
    });
    assert_eq!(
        trace.completion.outcome,
        Outcome::Failed { reason: FailureReason::Hazard { hazard: Hazard::Bumper } }
    );
    assert!(trace.commands[trace.commands.len() - 2].linear_mps > 0.05, "was moving before the bump");
    assert_eq!(*trace.commands.last().unwrap(), Twist::ZERO, "the bump's output is a zero command");
    // While pressed, forward is refused at once; a turn is allowed.
    let refused = exec.start_action(DiscreteAction::MoveForward, base.now).unwrap();
    assert!(matches!(
        refused.completion.map(|c| c.outcome),
        Some(Outcome::Failed { reason: FailureReason::Hazard { hazard: Hazard::Bumper } })
    ));
    let turn = execute(&mut exec, &mut base, DiscreteAction::TurnRight, 2000, no_hook);
    assert_eq!(turn.completion.outcome, Outcome::Succeeded);
    // Released: forward works again.
    exec.on_safety_event(SafetyEvent { hazard: Hazard::Bumper, active: false }, base.now);
    let fwd = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, no_hook);
    assert_eq!(fwd.completion.outcome, Outcome::Succeeded);
    // A cliff forbids turns too.
    exec.on_safety_event(SafetyEvent { hazard: Hazard::Cliff, active: true }, base.now);
    let cliff = exec.start_action(DiscreteAction::TurnLeft, base.now).unwrap();
    assert!(matches!(cliff.completion.map(|c| c.outcome), Some(Outcome::Failed { .. })));
}

#[test]
fn a_bumper_press_backs_the_base_off_before_the_failure_is_reported() {
    let cfg = BridgeConfig::default();
    assert_eq!(cfg.bumper_back_off_m, 0.05, "the documented default");
    let mut exec = ActionExecutor::new(cfg.clone()).unwrap();
    let mut base = Base::new(Pose2::new(1.0, 1.0, std::f64::consts::FRAC_PI_2));
    let press = SafetyEvent { hazard: Hazard::Bumper, active: true };
    let mut at_press = None;
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, |i, b, e| {
        match i {
            30 => {
                at_press = Some((b.pose.y_m, e.is_busy()));
                Some(e.on_safety_event(press, b.now))
            }
            // The same contact pressed again while backing off changes nothing.
            40 => Some(e.on_safety_event(press, b.now)),
            _ => None,
        }
    });
    assert_eq!(
        trace.completion.outcome,
        Outcome::Failed { reason: FailureReason::Hazard { hazard: Hazard::Bumper } }
    );
    let (y_at_press, busy) = at_press.unwrap();
    assert!(busy);
    settle(&mut base);
    let backed_m = y_at_press - base.pose.y_m;
    assert!((backed_m - cfg.bumper_back_off_m).abs() < 0.015, "backed off {backed_m} m");
    assert!((base.pose.x_m - 1.0).abs() < 1e-9, "straight back along the heading");
    // commands[0] is the start's output, commands[i + 1] the output at hook call i.
    let after_press = &trace.commands[31..];
    assert_eq!(after_press[0], Twist::ZERO, "the press's output stops the base");
    assert!(after_press.iter().all(|t| t.linear_mps <= 0.0 && t.angular_rps == 0.0));
    assert!(after_press.iter().any(|t| t.linear_mps < -0.02), "drove backwards");
    assert_eq!(*trace.commands.last().unwrap(), Twist::ZERO);
    assert!(!exec.is_busy());

    // A cliff during a back-off stops the base at once and is what the failure reports.
    exec.on_safety_event(SafetyEvent { hazard: Hazard::Bumper, active: false }, base.now);
    let trace = execute(&mut exec, &mut base, DiscreteAction::TurnLeft, 2000, |i, b, e| match i {
        10 => Some(e.on_safety_event(press, b.now)),
        14 => Some(e.on_safety_event(SafetyEvent { hazard: Hazard::Cliff, active: true }, b.now)),
        _ => None,
    });
    assert_eq!(
        trace.completion.outcome,
        Outcome::Failed { reason: FailureReason::Hazard { hazard: Hazard::Cliff } }
    );
    assert_eq!(*trace.commands.last().unwrap(), Twist::ZERO);

    // A pinned base (wheels stalled) still reports, after settle_timeout_s.
    exec.on_safety_event(SafetyEvent { hazard: Hazard::Cliff, active: false }, base.now);
    exec.on_safety_event(SafetyEvent { hazard: Hazard::Bumper, active: false }, base.now);
    let mut pressed_at = None;
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, |i, b, e| {
        (i == 20).then(|| {
            b.wheels_free = false;
            pressed_at = Some(b.now);
            e.on_safety_event(press, b.now)
        })
    });
    assert_eq!(
        trace.completion.outcome,
        Outcome::Failed { reason: FailureReason::Hazard { hazard: Hazard::Bumper } }
    );
    let waited_s = base.now.secs_since(pressed_at.unwrap());
    assert!((cfg.settle_timeout_s..cfg.settle_timeout_s + 3.0 * DT_S).contains(&waited_s), "{waited_s}");
}

#[test]
fn stalled_wheels_time_out() {
    let cfg = BridgeConfig { action_timeout_s: 3.0, ..BridgeConfig::default() };
    let mut exec = ActionExecutor::new(cfg).unwrap();
    let mut base = Base::new(Pose2::default());
    base.wheels_free = false;
    let trace = execute(&mut exec, &mut base, DiscreteAction::TurnLeft, 2000, no_hook);
    match trace.completion.outcome {
        Outcome::Failed { reason: FailureReason::Timeout { elapsed_s } } => {
            assert!(elapsed_s > 3.0 && elapsed_s < 3.0 + 2.0 * DT_S)
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(trace.completion.turn_rad, 0.0);
}

#[test]
fn no_odometry_at_start_fails_after_the_odometry_timeout() {
    let cfg = BridgeConfig::default();
    let mut exec = ActionExecutor::new(cfg.clone()).unwrap();
    let t0 = Stamp::from_secs_f64(5.0);
    let out = exec.start_action(DiscreteAction::MoveForward, t0).unwrap();
    assert!(out.completion.is_none() && out.twist == Twist::ZERO);
    let mut t = t0;
    let done = loop {
        t = t.plus_secs(DT_S);
        let o = exec.tick(t);
        assert_eq!(o.twist, Twist::ZERO, "never moves blind");
        if let Some(c) = o.completion {
            break c;
        }
    };
    assert_eq!(done.outcome, Outcome::Failed { reason: FailureReason::NoOdometry });
    assert!(t.secs_since(t0) > cfg.odom_timeout_s);
}

#[test]
fn shutdown_stops_and_refuses_new_actions() {
    let mut exec = ActionExecutor::new(BridgeConfig::default()).unwrap();
    let mut base = Base::new(Pose2::default());
    let trace = execute(&mut exec, &mut base, DiscreteAction::MoveForward, 2000, |i, b, e| {
        (i == 10).then(|| e.shutdown(b.now))
    });
    assert_eq!(trace.completion.outcome, Outcome::Failed { reason: FailureReason::Shutdown });
    assert_eq!(exec.start_action(DiscreteAction::TurnLeft, base.now), Err(BridgeError::ShutDown));
    assert_eq!(exec.tick(base.now).twist, Twist::ZERO);
}

#[test]
fn busy_stop_cancel_and_bad_motions() {
    let mut exec = ActionExecutor::new(BridgeConfig::default()).unwrap();
    let base = Base::new(Pose2::default());
    exec.on_odometry(base.odom());
    let stop = exec.start_action(DiscreteAction::Stop, base.now).unwrap();
    let c = stop.completion.unwrap();
    assert_eq!((c.outcome, c.forward_m, c.turn_rad), (Outcome::Succeeded, 0.0, 0.0));
    assert!(stop.publish && stop.twist == Twist::ZERO);
    exec.start_action(DiscreteAction::MoveForward, base.now).unwrap();
    assert_eq!(exec.start_action(DiscreteAction::TurnLeft, base.now), Err(BridgeError::Busy));
    let cancelled = exec.cancel(base.now);
    assert_eq!(cancelled.completion.unwrap().outcome, Outcome::Failed { reason: FailureReason::Cancelled });
    assert!(matches!(
        exec.start_motion(Motion::Forward { distance_m: f64::NAN }, base.now),
        Err(BridgeError::InvalidMotion(_))
    ));
    // An arbitrary motion: back up 10 cm.
    let mut base = Base::new(Pose2::default());
    exec.on_odometry(base.odom());
    let mut out = exec.start_motion(Motion::Forward { distance_m: -0.1 }, base.now).unwrap();
    while out.completion.is_none() {
        base.step(out.twist);
        exec.on_odometry(base.odom());
        out = exec.tick(base.now);
    }
    settle(&mut base);
    assert!((base.pose.x_m + 0.1).abs() < 0.02, "{}", base.pose.x_m);
}

#[derive(Debug, Clone)]
enum Op {
    Start(u8),
    Odom { dx: f64, dyaw: f64, age_s: f64 },
    Tick { dt_s: f64 },
    Hazard { which: u8, active: bool },
    Cancel,
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (0u8..4).prop_map(Op::Start),
        (-0.3..0.3f64, -0.5..0.5f64, 0.0..1.0f64).prop_map(|(dx, dyaw, age_s)| Op::Odom { dx, dyaw, age_s }),
        (0.0..0.3f64).prop_map(|dt_s| Op::Tick { dt_s }),
        (0u8..3, any::<bool>()).prop_map(|(which, active)| Op::Hazard { which, active }),
        Just(Op::Cancel),
    ]
}

proptest! {
    /// Whatever arrives in whatever order, no command exceeds the speed limits, and a command only
    /// changes faster than the acceleration ramp allows when it drops to a standstill.
    #[test]
    fn commands_respect_speed_and_ramp_limits(
        ops in prop::collection::vec(op(), 1..300),
        max_v in 0.05..0.7f64, max_w in 0.2..3.0f64,
    ) {
        let cfg = BridgeConfig { max_linear_mps: max_v, max_angular_rps: max_w, ..BridgeConfig::default() };
        let mut exec = ActionExecutor::new(cfg.clone()).unwrap();
        let mut now = Stamp::from_secs_f64(1.0);
        let mut pose = Pose2::default();
        let mut last = Twist::ZERO;
        let mut last_time = now;
        for op in ops {
            let out = match op {
                Op::Start(i) => {
                    let action = DiscreteAction::from_index(i64::from(i)).unwrap();
                    match exec.start_action(action, now) {
                        Ok(o) => o,
                        Err(e) => { prop_assert_eq!(e, BridgeError::Busy); continue; }
                    }
                }
                Op::Odom { dx, dyaw, age_s } => {
                    pose = Pose2::new(pose.x_m + dx, pose.y_m, pose.yaw_rad + dyaw);
                    exec.on_odometry(OdomSample { pose, stamp: now.plus_secs(-age_s) });
                    continue;
                }
                Op::Tick { dt_s } => { now = now.plus_secs(dt_s); exec.tick(now) }
                Op::Hazard { which, active } => {
                    let hazard = [Hazard::Bumper, Hazard::Cliff, Hazard::WheelDrop][usize::from(which)];
                    exec.on_safety_event(SafetyEvent { hazard, active }, now)
                }
                Op::Cancel => exec.cancel(now),
            };
            let t = out.twist;
            prop_assert!(t.linear_mps.is_finite() && t.angular_rps.is_finite());
            prop_assert!(t.linear_mps.abs() <= max_v + 1e-12, "{t:?}");
            prop_assert!(t.angular_rps.abs() <= max_w + 1e-12, "{t:?}");
            if out.publish && t != Twist::ZERO {
                let dt = now.secs_since(last_time).clamp(0.0, cfg.max_tick_s);
                prop_assert!((t.linear_mps - last.linear_mps).abs() <= cfg.linear_accel_mps2 * dt + 1e-9);
                prop_assert!((t.angular_rps - last.angular_rps).abs() <= cfg.angular_accel_rps2 * dt + 1e-9);
            }
            if out.publish {
                last = t;
                last_time = now;
            }
        }
    }
}
