//! The plan executor driven by a simulated robot: sequencing, fixed pure motions, re-grounded
//! landmark goals, stop handling, search then success or failure, timeouts and bad input.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use common::{blob, label_grid, occupancy, Recorder};
use vln_core::{wrap_angle, Occupancy, OccupancyGrid, Pose2, Stamp};
use vln_localizer::{
    ChoiceReason, Completion, ControllerReport, ExecutionState, ExecutorInput, GoalCommand, GroundingMode,
    LocalizerConfig, LocalizerError, PlanExecutor, Update,
};
use vln_parser::MacroAction;

/// A LoCoBot-like robot with the controller's discrete actions: 15 deg turns, 0.25 m steps, stop
/// within 0.2 m (position goals) or 7.5 deg (heading goals).
struct Sim {
    pose: Pose2,
    stopped: bool,
    now: Stamp,
}

impl Sim {
    fn new(pose: Pose2) -> Self {
        Self { pose, stopped: false, now: Stamp::from_secs_f64(100.0) }
    }

    fn act(&mut self, goal: &GoalCommand) {
        let turn = 15f64.to_radians();
        let phi = goal.polar.phi_rad;
        self.stopped = false;
        if goal.heading_rad.is_some() {
            if phi.abs() > turn / 2.0 {
                self.pose = Pose2::new(self.pose.x_m, self.pose.y_m, self.pose.yaw_rad + turn * phi.signum());
            } else {
                self.stopped = true;
            }
        } else if goal.polar.rho_m < 0.2 {
            self.stopped = true;
        } else if phi.abs() > 10f64.to_radians() {
            self.pose = Pose2::new(self.pose.x_m, self.pose.y_m, self.pose.yaw_rad + turn * phi.signum());
        } else {
            self.pose = self.pose.compose(Pose2::new(goal.polar.rho_m.min(0.25), 0.0, 0.0));
        }
        self.now = self.now.plus_secs(1.0);
    }

    fn input<'a>(&self, occupancy: Option<&'a OccupancyGrid>) -> ExecutorInput<'a> {
        ExecutorInput {
            now: self.now,
            pose: self.pose,
            controller: self.stopped.then_some(ControllerReport::Reached),
            occupancy,
        }
    }
}

/// Runs until the plan is done or failed (or `limit` updates), returning every update.
fn run(
    exec: &mut PlanExecutor,
    sim: &mut Sim,
    q: &mut Recorder,
    occ: Option<&OccupancyGrid>,
    limit: usize,
) -> Vec<Update> {
    let mut updates = Vec::new();
    for _ in 0..limit {
        let u = exec.update(&sim.input(occ), q).unwrap();
        if let Some(g) = &u.goal {
            sim.act(g);
        }
        let state = u.status.state;
        updates.push(u);
        if matches!(state, ExecutionState::Succeeded | ExecutionState::Failed) {
            break;
        }
    }
    updates
}

fn executor() -> PlanExecutor {
    PlanExecutor::new(LocalizerConfig::default()).unwrap()
}

#[test]
fn a_multi_step_plan_runs_in_order_to_success() {
    let blobs = [blob(0, [1.0, 3.0], 0.25), blob(0, [-2.0, 2.4], 0.25)];
    // One answer serves both landmark steps: the chair query's label 0 is the chair; for the box
    // query the test swaps in a map where label 0 is the box.
    let chair_map = label_grid(&blobs[..1]);
    let box_map = label_grid(&blobs[1..]);
    let occ = occupancy(&blobs);
    let plan = vec![
        MacroAction::MoveForward { dist: 1.0 },
        MacroAction::TurnLeft { angle: 90.0 },
        MacroAction::MoveForward { dist: 0.5 },
        MacroAction::MoveTo { landmark: "chair".into(), near: None },
        MacroAction::Face { landmark: "box".into(), near: None },
    ];
    let mut exec = executor();
    exec.start(plan).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(chair_map);
    let mut completed = Vec::new();
    let mut updates = Vec::new();
    for _ in 0..200 {
        let u = exec.update(&sim.input(Some(&occ)), &mut q).unwrap();
        if let Some(c) = u.completed {
            completed.push(c);
        }
        if u.status.action_index == 4 {
            q.answer = box_map.clone();
        }
        if let Some(g) = &u.goal {
            sim.act(g);
        }
        let done = u.status.state == ExecutionState::Succeeded;
        assert_ne!(u.status.state, ExecutionState::Failed, "{:?}", u.status);
        updates.push(u);
        if done {
            break;
        }
    }
    let last = updates.last().unwrap();
    assert_eq!(last.status.state, ExecutionState::Succeeded, "{:?}", last.status);
    assert_eq!(completed.iter().map(|c| c.0).collect::<Vec<_>>(), [0, 1, 2, 3, 4]);
    assert_eq!(completed[1].1, Completion::HeadingReached);
    assert_eq!(completed[4].1, Completion::HeadingReached);
    // Ended next to the chair, facing the box (to the west).
    assert!((sim.pose.x_m - 1.0).abs() < 0.3 && (sim.pose.y_m - 2.4).abs() < 0.3, "{:?}", sim.pose);
    assert!(wrap_angle(sim.pose.yaw_rad - PI).abs() < 15f64.to_radians(), "{:?}", sim.pose);
    // Step 0's target never moved while the robot did; its polar goal did.
    let step0: Vec<&GoalCommand> =
        updates.iter().filter_map(|u| u.goal.as_ref()).filter(|g| g.action_index == 0).collect();
    assert!(step0.len() >= 3);
    assert!(step0.iter().all(|g| g.target_in_odom == [1.0, 0.0]));
    assert!(step0.first().unwrap().polar.rho_m > step0.last().unwrap().polar.rho_m + 0.4);
    // The turn was a heading goal to +90 deg, rotate in place.
    let turn = updates.iter().filter_map(|u| u.goal.as_ref()).find(|g| g.action_index == 1).unwrap();
    assert!((turn.heading_rad.unwrap() - FRAC_PI_2).abs() < 1e-9);
    assert!(turn.polar.phi_rad > 0.0);
    // Landmark steps carried their clusters for the markers.
    let lm = updates.iter().find(|u| u.goal.as_ref().is_some_and(|g| g.action_index == 3)).unwrap();
    assert_eq!(lm.landmarks.len(), 1);
    assert_eq!(lm.landmarks[0].landmark, "chair");
}

#[test]
fn a_stop_sent_before_the_steps_goal_does_not_finish_it() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveForward { dist: 2.0 }]).unwrap();
    let mut q = Recorder::new(label_grid(&[]));
    let input = ExecutorInput {
        now: Stamp::default(),
        pose: Pose2::default(),
        controller: Some(ControllerReport::Reached),
        occupancy: None,
    };
    let u = exec.update(&input, &mut q).unwrap();
    assert_eq!(u.completed, None);
    assert_eq!(u.status.state, ExecutionState::Running);
    // Once the goal was sent, a stop report finishes the step even short of the target.
    let u = exec.update(&input, &mut q).unwrap();
    assert_eq!(u.completed, Some((0, Completion::ControllerStopped)));
    assert_eq!(u.status.state, ExecutionState::Succeeded);
}

#[test]
fn a_stop_that_gave_up_fails_the_plan_with_its_reason() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveForward { dist: 2.0 }, MacroAction::TurnLeft { angle: 90.0 }]).unwrap();
    let mut q = Recorder::new(label_grid(&[]));
    let mut input =
        ExecutorInput { now: Stamp::default(), pose: Pose2::default(), controller: None, occupancy: None };
    assert_eq!(exec.update(&input, &mut q).unwrap().status.state, ExecutionState::Running);
    input.controller = Some(ControllerReport::Failed("goal is unreachable on the current map"));
    let u = exec.update(&input, &mut q).unwrap();
    assert_eq!(u.status.state, ExecutionState::Failed);
    assert_eq!(u.completed, None);
    assert!(u.status.reason.contains("step 1 (move_forward)"), "{}", u.status.reason);
    assert!(u.status.reason.contains("unreachable"), "{}", u.status.reason);
}

#[test]
fn landmark_goals_are_regrounded_as_the_map_improves() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
    let mut q = Recorder::new(label_grid(&[blob(0, [4.0, 0.0], 0.25)]));
    let input =
        ExecutorInput { now: Stamp::default(), pose: Pose2::default(), controller: None, occupancy: None };
    let first = exec.update(&input, &mut q).unwrap().goal.unwrap();
    // The mapper now sees the chair 0.4 m further and another chair to the side, outside the
    // front cone (not tracked: the choice rule does not prefer it).
    q.answer = label_grid(&[blob(0, [4.4, 0.0], 0.25), blob(0, [0.5, 2.0], 0.25)]);
    let second = exec.update(&input, &mut q).unwrap();
    let g = second.goal.unwrap();
    assert!((g.target_in_odom[0] - first.target_in_odom[0] - 0.4).abs() < 0.06, "{first:?} -> {g:?}");
    assert_eq!(second.landmarks[0].reason, vln_localizer::ChoiceReason::Tracked);
    assert_eq!(q.asked.len(), 2);
    // The chair drops out of the answer for a moment: keep going to where it was, no search.
    q.answer = label_grid(&[]);
    let third = exec.update(&input, &mut q).unwrap();
    assert_eq!(third.status.state, ExecutionState::Running);
    assert_eq!(third.goal.unwrap().target_in_odom, g.target_in_odom);
}

#[test]
fn an_absent_landmark_makes_the_robot_look_around_then_fail_with_a_reason() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "unicorn".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[blob(1, [3.0, 0.0], 0.25)]));
    let updates = run(&mut exec, &mut sim, &mut q, None, 500);
    let last = updates.last().unwrap();
    assert_eq!(last.status.state, ExecutionState::Failed);
    assert!(
        last.status.reason.contains("'unicorn'") && last.status.reason.contains("not found"),
        "{}",
        last.status.reason
    );
    let looks: Vec<&GoalCommand> = updates.iter().filter_map(|u| u.goal.as_ref()).collect();
    assert!(looks.iter().all(|g| g.searching && g.heading_rad.is_some()));
    assert!(updates[..updates.len() - 1].iter().all(|u| u.status.state == ExecutionState::Searching));
    // Twelve 30 deg looks: the robot turned a full circle to the left, in place.
    let turned: f64 =
        looks.windows(2).map(|w| wrap_angle(w[1].heading_rad.unwrap() - w[0].heading_rad.unwrap())).sum();
    assert!((turned - 11.0 * 30f64.to_radians()).abs() < 0.2, "{}", turned.to_degrees());
    assert!(sim.pose.x_m.abs() < 1e-9 && sim.pose.y_m.abs() < 1e-9);
}

#[test]
fn each_look_is_held_until_the_map_has_had_time_to_fuse_it() {
    let mut cfg = LocalizerConfig::default();
    cfg.executor.search_settle_s = 3.0;
    let tolerance_rad = cfg.executor.heading_tolerance_deg.to_radians();
    let mut exec = PlanExecutor::new(cfg).unwrap();
    exec.start(vec![MacroAction::MoveTo { landmark: "unicorn".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[]));
    // (time, pose yaw, heading asked) at every update.
    let mut trace = Vec::new();
    let mut last = None;
    for _ in 0..500 {
        let input = sim.input(None);
        let u = exec.update(&input, &mut q).unwrap();
        if let Some(g) = &u.goal {
            trace.push((input.now, input.pose.yaw_rad, g.heading_rad.unwrap()));
            sim.act(g);
        }
        if u.status.state == ExecutionState::Failed {
            last = Some(u);
            break;
        }
    }
    assert!(last.expect("the search ends").status.reason.contains("12 times"));
    // Each new heading is asked only once the previous one has been held for the settle time.
    let mut checked = 0;
    for w in trace.windows(2) {
        let (_, _, previous) = w[0];
        let (now, _, next) = w[1];
        if (next - previous).abs() > 1e-9 {
            let reached = trace
                .iter()
                .find(|(_, yaw, heading)| {
                    *heading == previous && wrap_angle(yaw - heading).abs() <= tolerance_rad
                })
                .map(|(t, _, _)| *t)
                .expect("the heading was reached before the next was asked");
            assert!(now.secs_since(reached) >= 3.0 - 1e-9, "held {} s", now.secs_since(reached));
            checked += 1;
        }
    }
    assert_eq!(checked, 11, "{trace:?}");
}

#[test]
fn a_landmark_found_while_looking_around_is_then_reached() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[]));
    let behind_left = label_grid(&[blob(0, [-1.0, 2.5], 0.25)]);
    let mut states = Vec::new();
    for _ in 0..200 {
        if sim.pose.yaw_rad > 80f64.to_radians() {
            q.answer = behind_left.clone(); // the camera now sees it
        }
        let u = exec.update(&sim.input(None), &mut q).unwrap();
        if let Some(g) = &u.goal {
            sim.act(g);
        }
        states.push(u.status.state);
        if matches!(u.status.state, ExecutionState::Succeeded | ExecutionState::Failed) {
            break;
        }
    }
    assert_eq!(states.first(), Some(&ExecutionState::Searching));
    assert!(states.contains(&ExecutionState::Running));
    assert_eq!(states.last(), Some(&ExecutionState::Succeeded), "{states:?}");
    assert!((sim.pose.x_m + 1.0).hypot(sim.pose.y_m - 2.5) < 0.25 + 0.35 + 0.3, "{:?}", sim.pose);
}

#[test]
fn a_landmark_found_as_a_look_ends_is_driven_to_not_taken_as_reached() {
    // The landmark comes into the answer in the very update that carries the controller's stop
    // for the look: that stop must not complete the landmark step.
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[]));
    let ahead_left = label_grid(&[blob(0, [1.0, 2.5], 0.25)]);
    let mut found_at_stop = false;
    let mut states = Vec::new();
    for _ in 0..200 {
        if sim.stopped && !found_at_stop {
            q.answer = ahead_left.clone();
            found_at_stop = true;
        }
        let u = exec.update(&sim.input(None), &mut q).unwrap();
        if let Some(g) = &u.goal {
            sim.act(g);
        }
        states.push(u.status.state);
        if matches!(u.status.state, ExecutionState::Succeeded | ExecutionState::Failed) {
            break;
        }
    }
    assert!(found_at_stop, "the look never ended: {states:?}");
    assert_eq!(states.last(), Some(&ExecutionState::Succeeded), "{states:?}");
    let d = (sim.pose.x_m - 1.0).hypot(sim.pose.y_m - 2.5);
    assert!(d < 0.25 + 0.35 + 0.3, "stopped {d:.2} m from the chair at {:?}", sim.pose);
}

#[test]
fn a_step_that_never_finishes_fails_by_updates_or_by_time() {
    let mut cfg = LocalizerConfig::default();
    cfg.executor.max_updates_per_step = 3;
    let mut exec = PlanExecutor::new(cfg).unwrap();
    exec.start(vec![MacroAction::MoveForward { dist: 2.0 }]).unwrap();
    let mut q = Recorder::new(label_grid(&[]));
    let input =
        ExecutorInput { now: Stamp::default(), pose: Pose2::default(), controller: None, occupancy: None };
    let states: Vec<_> = (0..4).map(|_| exec.update(&input, &mut q).unwrap().status).collect();
    assert!(states[..3].iter().all(|s| s.state == ExecutionState::Running));
    assert_eq!(states[3].state, ExecutionState::Failed);
    assert!(states[3].reason.contains("3 updates"), "{}", states[3].reason);

    let mut cfg = LocalizerConfig::default();
    cfg.executor.step_timeout_s = 5.0;
    let mut exec = PlanExecutor::new(cfg).unwrap();
    exec.start(vec![MacroAction::TurnLeft { angle: 90.0 }]).unwrap();
    let mut input = input;
    assert_eq!(exec.update(&input, &mut q).unwrap().status.state, ExecutionState::Running);
    input.now = input.now.plus_secs(6.0);
    let s = exec.update(&input, &mut q).unwrap().status;
    assert_eq!(s.state, ExecutionState::Failed);
    assert!(s.reason.contains("5 s"), "{}", s.reason);
}

#[test]
fn a_query_failure_changes_nothing_and_is_retried() {
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
    let mut q = Recorder::new(label_grid(&[blob(0, [3.0, 0.0], 0.25)]));
    q.fail = true;
    let input =
        ExecutorInput { now: Stamp::default(), pose: Pose2::default(), controller: None, occupancy: None };
    let err = exec.update(&input, &mut q).unwrap_err();
    assert!(matches!(err, LocalizerError::Query(_)));
    assert_eq!(exec.status().state, ExecutionState::Running);
    assert_eq!(exec.status().updates, 0);
    q.fail = false;
    let u = exec.update(&input, &mut q).unwrap();
    assert!(u.goal.is_some());
    assert_eq!(exec.status().updates, 1);
}

#[test]
fn bad_plans_are_rejected_and_the_running_one_is_kept() {
    let mut exec = executor();
    assert_eq!(exec.status().state, ExecutionState::Idle);
    assert_eq!(exec.start(Vec::new()), Err(LocalizerError::EmptyPlan));
    exec.start(vec![MacroAction::MoveForward { dist: 1.0 }]).unwrap();
    let err = exec.start(vec![
        MacroAction::TurnLeft { angle: 90.0 },
        MacroAction::MoveTo { landmark: " ".into(), near: None },
    ]);
    assert!(err.unwrap_err().to_string().contains("step 1 (move_to)"));
    let err = exec.start(vec![MacroAction::MoveForward { dist: f64::INFINITY }]);
    assert!(err.is_err());
    assert_eq!(exec.plan(), [MacroAction::MoveForward { dist: 1.0 }]);
    exec.cancel();
    let mut q = Recorder::new(label_grid(&[]));
    let input =
        ExecutorInput { now: Stamp::default(), pose: Pose2::default(), controller: None, occupancy: None };
    let u = exec.update(&input, &mut q).unwrap();
    assert_eq!(u.status.state, ExecutionState::Idle);
    assert!(u.goal.is_none());
}

/// Found by `vln eval`: with a tolerance above half the 0.25 m forward step, "move forward 1 m"
/// finished after three steps, 0.25 m short. A whole number of steps must finish on the spot.
#[test]
fn a_pure_motion_of_whole_steps_is_not_cut_one_step_short() {
    let mut exec = PlanExecutor::new(LocalizerConfig::default()).unwrap();
    exec.start(vec![MacroAction::MoveForward { dist: 1.0 }]).unwrap();
    let mut q = Recorder::new(label_grid(&[]));
    let mut pose = Pose2::new(0.0, 0.0, 0.0);
    let now = Stamp::from_secs_f64(1.0);
    let mut forward_steps = 0;
    for _ in 0..10 {
        let input = ExecutorInput { now, pose, controller: None, occupancy: None };
        let update = exec.update(&input, &mut q).unwrap();
        if update.status.state == ExecutionState::Succeeded {
            break;
        }
        pose = pose.compose(Pose2::new(0.25, 0.0, 0.0));
        forward_steps += 1;
    }
    assert_eq!(exec.status().state, ExecutionState::Succeeded);
    assert_eq!(forward_steps, 4, "stopped at x = {}", pose.x_m);
}

/// A wrong first choice is given up once the map shows a chair that the choice rule clearly
/// prefers (in front and nearer by more than `switch_margin_m`), not for one barely nearer; the
/// paper's grounding keeps the first.
#[test]
fn a_clearly_better_landmark_that_appears_later_takes_over_the_goal() {
    for (mode, nearer_by, switches) in [
        (GroundingMode::Evidence, 1.5, true),
        (GroundingMode::Evidence, 0.3, false),
        (GroundingMode::Paper, 1.5, false),
    ] {
        let config = LocalizerConfig { grounding: mode, ..LocalizerConfig::default() };
        let mut exec = PlanExecutor::new(config).unwrap();
        exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
        // At first only the far chair is on the map.
        let mut q = Recorder::new(label_grid(&[blob(0, [4.0, 0.0], 0.25)]));
        let input = ExecutorInput {
            now: Stamp::default(),
            pose: Pose2::default(),
            controller: None,
            occupancy: None,
        };
        let first = exec.update(&input, &mut q).unwrap();
        assert!(first.goal.unwrap().target_in_odom[0] > 3.0);
        // Then a nearer one in front.
        let near = [4.0 - nearer_by, 0.3];
        q.answer = label_grid(&[blob(0, [4.0, 0.0], 0.25), blob(0, near, 0.25)]);
        let second = exec.update(&input, &mut q).unwrap();
        let fix = &second.landmarks[0];
        let chosen = fix.chosen_cluster().unwrap().centre_in_odom;
        let on_near = (chosen[0] - near[0]).abs() < 0.1;
        assert_eq!(on_near, switches, "{mode:?}, nearer by {nearer_by}: chose {chosen:?}");
        let want = if switches { ChoiceReason::Regrounded } else { ChoiceReason::Tracked };
        assert_eq!(fix.reason, want, "{mode:?}, nearer by {nearer_by}");
        // Once switched it stays: the next update tracks the new choice.
        let third = exec.update(&input, &mut q).unwrap();
        assert_eq!(third.landmarks[0].reason, ChoiceReason::Tracked);
        assert_eq!(third.landmarks[0].chosen_cluster().unwrap().centre_in_odom, chosen);
    }
}

/// Room A (|x|, |y| < 2 m) observed and walled, with a 1 m doorway east at x = 2 m; beyond it
/// nothing observed until `beyond` is true, then room B (2..6 m) free with a chair at (5, 1.2).
fn two_rooms(beyond: bool) -> OccupancyGrid {
    let mut grid = occupancy(&[]);
    for i in 0..grid.data.len() {
        let [x, y] = grid.frame.cell_centre_in_odom(grid.cell_at(i));
        let in_a = x.abs() < 2.0 && y.abs() < 2.0;
        let wall_a = (x.abs() < 2.15 && y.abs() < 2.15) && !in_a;
        let door = (2.0..2.15).contains(&x) && y.abs() < 0.5;
        let in_b = beyond && (2.0..6.0).contains(&x) && y.abs() < 2.0;
        let chair = beyond && (x - 5.0).abs() < 0.25 && (y - 1.2).abs() < 0.25;
        grid.data[i] = if chair || (wall_a && !door && !in_b) {
            Occupancy::Obstacle
        } else if in_a || door || in_b {
            Occupancy::Free
        } else {
            Occupancy::Unknown
        };
    }
    grid
}

fn explore_run(cfg: LocalizerConfig) -> (Vec<Update>, Sim) {
    let mut exec = PlanExecutor::new(cfg).unwrap();
    exec.start(vec![MacroAction::MoveTo { landmark: "chair".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[]));
    let (closed, open) = (two_rooms(false), two_rooms(true));
    let mut updates = Vec::new();
    for _ in 0..600 {
        // The camera sees room B once the robot stands in the doorway.
        let seen = sim.pose.x_m > 1.6;
        if seen {
            q.answer = label_grid(&[blob(0, [5.0, 1.2], 0.25)]);
        }
        let occ = if seen { &open } else { &closed };
        let u = exec.update(&sim.input(Some(occ)), &mut q).unwrap();
        if let Some(g) = &u.goal {
            sim.act(g);
        }
        let done = matches!(u.status.state, ExecutionState::Succeeded | ExecutionState::Failed);
        updates.push(u);
        if done {
            break;
        }
    }
    (updates, sim)
}

#[test]
fn a_landmark_in_another_room_is_found_by_exploring_through_the_doorway() {
    let (updates, sim) = explore_run(LocalizerConfig::default());
    let last = updates.last().unwrap();
    assert_eq!(last.status.state, ExecutionState::Succeeded, "{}", last.status.reason);
    assert!((sim.pose.x_m - 5.0).hypot(sim.pose.y_m - 1.2) < 0.25 + 0.35 + 0.3, "{:?}", sim.pose);
    // It looked around first, then drove to the doorway's frontier, saying so.
    let exploring: Vec<&Update> =
        updates.iter().filter(|u| u.goal.as_ref().is_some_and(|g| g.exploring)).collect();
    assert!(!exploring.is_empty());
    let first = exploring[0];
    assert!(first.status.reason.contains("exploring"), "{}", first.status.reason);
    assert_eq!(first.status.state, ExecutionState::Searching);
    let target = first.goal.as_ref().unwrap().target_in_odom;
    assert!((target[0] - 2.0).abs() < 0.2 && target[1].abs() < 0.5, "{target:?}");
    assert!(!first.frontiers.is_empty());
    let first_explore = updates.iter().position(|u| u.goal.as_ref().is_some_and(|g| g.exploring)).unwrap();
    assert!(updates[..first_explore].iter().any(|u| u.goal.as_ref().is_some_and(|g| g.searching)));
    // Each change of goal is a new phase, so the node can drop a stop meant for an older goal.
    let phases: Vec<u32> = updates.iter().filter_map(|u| u.goal.as_ref().map(|g| g.phase)).collect();
    assert!(phases.windows(2).all(|w| w[1] >= w[0]) && phases.last() > phases.first(), "{phases:?}");
}

#[test]
fn with_exploration_off_the_robot_only_looks_around_as_the_paper_does() {
    let mut cfg = LocalizerConfig::default();
    cfg.explore.enabled = false;
    let (updates, sim) = explore_run(cfg);
    let last = updates.last().unwrap();
    assert_eq!(last.status.state, ExecutionState::Failed);
    assert!(last.status.reason.contains("not found") && !last.status.reason.contains("exploring"));
    assert!(updates.iter().all(|u| u.goal.as_ref().is_none_or(|g| !g.exploring)));
    assert!(sim.pose.x_m.abs() < 1e-9 && sim.pose.y_m.abs() < 1e-9);
}

#[test]
fn exploring_gives_up_with_the_reason_when_no_frontier_is_left_or_the_budget_is_spent() {
    // A closed room: nothing to explore once the look-around is done.
    let mut exec = executor();
    exec.start(vec![MacroAction::MoveTo { landmark: "unicorn".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let mut q = Recorder::new(label_grid(&[]));
    let mut closed = two_rooms(false);
    for i in 0..closed.data.len() {
        let [x, y] = closed.frame.cell_centre_in_odom(closed.cell_at(i));
        if closed.data[i] == Occupancy::Unknown || ((2.0..2.15).contains(&x) && y.abs() < 0.5) {
            closed.data[i] = Occupancy::Obstacle;
        }
    }
    let updates = run(&mut exec, &mut sim, &mut q, Some(&closed), 600);
    let reason = &updates.last().unwrap().status.reason;
    assert!(reason.contains("no reachable frontier is left") && reason.contains("'unicorn'"), "{reason}");
    // Budget: at most one frontier.
    let mut cfg = LocalizerConfig::default();
    cfg.explore.max_frontiers = 1;
    let mut exec = PlanExecutor::new(cfg).unwrap();
    exec.start(vec![MacroAction::MoveTo { landmark: "unicorn".into(), near: None }]).unwrap();
    let mut sim = Sim::new(Pose2::default());
    let open = two_rooms(true);
    let updates = run(&mut exec, &mut sim, &mut q, Some(&open), 900);
    let reason = &updates.last().unwrap().status.reason;
    assert!(reason.contains("budget of 1 frontiers"), "{reason}");
    assert!(updates.iter().filter(|u| u.goal.as_ref().is_some_and(|g| g.exploring)).count() > 0);
}

#[test]
fn on_arrival_the_robot_looks_only_toward_the_unknown_unless_told_to_look_all_round() {
    // One frontier's visit (the budget), then the looks there, counted in updates that turn.
    let looks_after_arrival = |toward_unknown: bool| {
        let mut cfg = LocalizerConfig::default();
        cfg.explore.max_frontiers = 1;
        cfg.explore.look_toward_unknown = toward_unknown;
        let mut exec = PlanExecutor::new(cfg).unwrap();
        exec.start(vec![MacroAction::MoveTo { landmark: "unicorn".into(), near: None }]).unwrap();
        let mut sim = Sim::new(Pose2::default());
        let mut q = Recorder::new(label_grid(&[]));
        let open = two_rooms(true);
        let updates = run(&mut exec, &mut sim, &mut q, Some(&open), 900);
        let reason = &updates.last().unwrap().status.reason;
        assert!(reason.contains("budget of 1 frontiers"), "{reason}");
        let first_explore =
            updates.iter().position(|u| u.goal.as_ref().is_some_and(|g| g.exploring)).unwrap();
        let headings: Vec<f64> = updates[first_explore..]
            .iter()
            .filter_map(|u| u.goal.as_ref().filter(|g| g.searching).and_then(|g| g.heading_rad))
            .collect();
        let mut distinct: Vec<f64> = Vec::new();
        for h in headings {
            if distinct.last().is_none_or(|&d| (d - h).abs() > 1e-6) {
                distinct.push(h);
            }
        }
        distinct.len()
    };
    let all_round = looks_after_arrival(false);
    let toward = looks_after_arrival(true);
    assert_eq!(all_round, 12, "a full look-around of looks_on_arrival");
    assert!(toward > 0 && toward < all_round, "toward the unknown {toward}, all round {all_round}");
}
