//! Closed-loop tests of the map controller against an ideal discrete-action executor: a test
//! double of the base that applies each action's nominal motion exactly. The occupancy grid is the
//! ground truth here, and every forward step is checked for contact by sampling the swept disc.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use proptest::prelude::*;
use vln_controller::{
    ControllerConfig, Decision, DiscreteAction, LocalController, MapController, Observation, Reason,
};
use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, Pose2};

const ROBOT_RADIUS_M: f64 = 0.18;

/// A free rectangle `[x0, x1] x [y0, y1]` (odometry metres) with a wall of obstacle cells around it.
fn walled_room(x0: f64, x1: f64, y0: f64, y1: f64) -> OccupancyGrid {
    let frame = MapFrame::new(0.05, 24.0, 24.0).unwrap();
    let lo = frame.cell_of([x0, y1]);
    let hi = frame.cell_of([x1, y0]);
    let origin = Cell { col: lo.col - 2, row: lo.row - 2 };
    let width = (hi.col - lo.col + 5) as u32;
    let height = (hi.row - lo.row + 5) as u32;
    let mut grid = OccupancyGrid::filled(frame, origin, width, height, Occupancy::Obstacle);
    for row in lo.row..=hi.row {
        for col in lo.col..=hi.col {
            *grid.get_mut(Cell { col, row }).unwrap() = Occupancy::Free;
        }
    }
    grid
}

/// Sets every cell whose centre lies in the rectangle.
fn fill(grid: &mut OccupancyGrid, lo: [f64; 2], hi: [f64; 2], value: Occupancy) {
    let frame = grid.frame;
    let cells: Vec<Cell> = grid.iter().map(|(c, _)| c).collect();
    for cell in cells {
        let [x, y] = frame.cell_centre_in_odom(cell);
        if x >= lo[0] && x <= hi[0] && y >= lo[1] && y <= hi[1] {
            *grid.get_mut(cell).unwrap() = value;
        }
    }
}

/// Smallest distance from `p` to any obstacle cell's square.
fn clearance(grid: &OccupancyGrid, p: [f64; 2]) -> f64 {
    let half = grid.frame.resolution_m / 2.0;
    grid.iter()
        .filter(|(_, o)| **o == Occupancy::Obstacle)
        .map(|(cell, _)| {
            let c = grid.frame.cell_centre_in_odom(cell);
            let dx = ((p[0] - c[0]).abs() - half).max(0.0);
            let dy = ((p[1] - c[1]).abs() - half).max(0.0);
            dx.hypot(dy)
        })
        .fold(f64::INFINITY, f64::min)
}

/// Smallest clearance of the robot's centre over a forward sweep of `distance_m`, sampled every 5 mm.
fn sweep_clearance(grid: &OccupancyGrid, pose: Pose2, distance_m: f64) -> f64 {
    let n = (distance_m / 0.005).ceil() as usize;
    (0..=n)
        .map(|i| {
            let s = distance_m * i as f64 / n as f64;
            clearance(grid, [pose.x_m + s * pose.yaw_rad.cos(), pose.y_m + s * pose.yaw_rad.sin()])
        })
        .fold(f64::INFINITY, f64::min)
}

/// The ideal executor: applies the nominal motion of the decision's action (a shortened final
/// step drives its own distance).
fn apply(pose: Pose2, decision: &Decision, config: &ControllerConfig) -> Pose2 {
    let (nominal_m, turn_rad) = decision.action.nominal_motion(&config.steps);
    let forward_m = decision.forward_m().unwrap_or(nominal_m);
    Pose2::new(
        pose.x_m + forward_m * pose.yaw_rad.cos(),
        pose.y_m + forward_m * pose.yaw_rad.sin(),
        pose.yaw_rad + turn_rad,
    )
}

struct Episode {
    final_pose: Pose2,
    last: Decision,
    steps: usize,
    min_clearance_m: f64,
}

fn run(
    grid: &OccupancyGrid,
    start: Pose2,
    goal: [f64; 2],
    config: ControllerConfig,
    limit: usize,
) -> Episode {
    let mut controller = MapController::new(config.clone()).unwrap();
    let mut pose = start;
    let mut min_clearance_m = clearance(grid, [pose.x_m, pose.y_m]);
    for steps in 0..limit {
        let obs = Observation { pose, goal_in_odom: goal, occupancy: Some(grid), depth: None };
        let decision = LocalController::decide(&mut controller, &obs).unwrap();
        if std::env::var_os("CLOSED_LOOP_TRACE").is_some() {
            println!("{steps:3} {pose:?} -> {} ({})", decision.action, decision.reason);
        }
        if decision.action == DiscreteAction::Stop {
            return Episode { final_pose: pose, last: decision, steps, min_clearance_m };
        }
        if decision.action == DiscreteAction::MoveForward {
            min_clearance_m = min_clearance_m.min(sweep_clearance(grid, pose, config.steps.forward_m));
        }
        pose = apply(pose, &decision, &config);
    }
    panic!("no stop within {limit} steps, at {pose:?}");
}

fn assert_reached(ep: &Episode, goal: [f64; 2]) {
    let d = (ep.final_pose.x_m - goal[0]).hypot(ep.final_pose.y_m - goal[1]);
    assert!(matches!(ep.last.reason, Reason::GoalReached { .. }), "{:?}", ep.last);
    assert!(d <= 0.25, "stopped {d:.3} m from the goal");
    assert!(ep.min_clearance_m >= ROBOT_RADIUS_M, "collision: clearance {:.3} m", ep.min_clearance_m);
}

/// Inside the goal radius a goal ahead is reached with a shortened step (`final_step_radius_m`):
/// "Move forward 1.1 m" ends on its point, not 0.1 m short; the paper's fixed steps
/// (`final_step_radius_m: 0`) stop 0.1 m short. A goal off the heading line, one already within
/// the final radius, one behind an obstacle, and a shortened step that lands short twice each
/// stop as before.
#[test]
fn a_shortened_final_step_lands_on_a_goal_ahead() {
    let grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    let start = Pose2::new(0.0, 0.0, 0.0);
    let ep = run(&grid, start, [1.1, 0.0], ControllerConfig::default(), 100);
    assert_reached(&ep, [1.1, 0.0]);
    assert!((ep.final_pose.x_m - 1.1).abs() < 1e-9, "ended at {:?}", ep.final_pose);
    assert_eq!(ep.steps, 5, "four steps and a 0.1 m one");
    let paper = ControllerConfig { final_step_radius_m: 0.0, ..ControllerConfig::default() };
    let ep = run(&grid, start, [1.1, 0.0], paper, 100);
    assert!((ep.final_pose.x_m - 1.0).abs() < 1e-9 && ep.steps == 4, "{:?} {}", ep.final_pose, ep.steps);

    let decide = |pose: Pose2, goal: [f64; 2], grid: &OccupancyGrid, c: &mut MapController| {
        let obs = Observation { pose, goal_in_odom: goal, occupancy: Some(grid), depth: None };
        LocalController::decide(c, &obs).unwrap()
    };
    let mut c = MapController::new(ControllerConfig::default()).unwrap();
    let d = decide(start, [0.15, 0.02], &grid, &mut c);
    assert_eq!(d.action, DiscreteAction::MoveForward);
    let forward_m = d.forward_m().unwrap();
    assert!((forward_m - 0.15).abs() < 1e-9, "{d:?}");
    assert!(d.reason.to_string().contains("final step of 0.15 m"), "{}", d.reason);
    // 0.1 m off the line, 0.19 m away: a step along the heading ends 0.1 m from it.
    let mut off = MapController::new(ControllerConfig::default()).unwrap();
    let d = decide(start, [0.16, 0.1], &grid, &mut off);
    assert!((d.forward_m().unwrap() - 0.16).abs() < 1e-9, "{d:?}");
    // The step landed short (noise): one more, then it stops wherever it is.
    assert!(decide(start, [0.15, 0.02], &grid, &mut c).forward_m().is_some());
    let d = decide(start, [0.15, 0.02], &grid, &mut c);
    assert!(d.action == DiscreteAction::Stop && matches!(d.reason, Reason::GoalReached { .. }), "{d:?}");
    // A new goal has its own two.
    c.reset();
    assert!(decide(start, [0.15, 0.02], &grid, &mut c).forward_m().is_some());
    // The step's noise put the robot 0.3 m off to the side, outside the goal radius: it stops
    // there rather than planning for the goal again.
    let d = decide(Pose2::new(0.1, -0.3, 0.0), [0.15, 0.02], &grid, &mut c);
    assert!(d.action == DiscreteAction::Stop && matches!(d.reason, Reason::GoalReached { .. }), "{d:?}");
    // A target re-grounded farther than the final radius away is approached afresh.
    let d = decide(start, [1.0, 0.0], &grid, &mut c);
    assert_eq!(d.action, DiscreteAction::MoveForward);
    assert!(d.forward_m().is_none(), "a full step along the path: {d:?}");
    // Off the heading line (the step would bring a goal 0.156 m away only to 0.12 m), within the
    // final radius, or behind the robot: stop.
    for goal in [[0.1, 0.12], [0.04, 0.0], [-0.15, 0.0]] {
        let mut c = MapController::new(ControllerConfig::default()).unwrap();
        let d = decide(start, goal, &grid, &mut c);
        assert!(d.action == DiscreteAction::Stop && d.forward_m().is_none(), "{goal:?}: {d:?}");
    }
    // An obstacle in the sweep: stop.
    let mut blocked = grid.clone();
    fill(&mut blocked, [0.3, -0.3], [0.5, 0.3], Occupancy::Obstacle);
    let mut c = MapController::new(ControllerConfig::default()).unwrap();
    let d = decide(start, [0.15, 0.0], &blocked, &mut c);
    assert_eq!(d.action, DiscreteAction::Stop, "{d:?}");
}

#[test]
fn reaches_a_goal_two_metres_ahead() {
    let grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), [2.0, 0.0], ControllerConfig::default(), 100);
    assert_reached(&ep, [2.0, 0.0]);
    assert_eq!(ep.steps, 8, "after 7 steps 0.25 m remain, more than the 0.2 m goal radius");
}

#[test]
fn reaches_a_goal_to_the_left_behind_a_box() {
    let mut grid = walled_room(-2.0, 2.0, -1.5, 3.0);
    // A 0.8 m x 0.4 m box between the robot and the goal 1.5 m to its left.
    fill(&mut grid, [-0.4, 0.55], [0.4, 0.95], Occupancy::Obstacle);
    let goal = [0.0, 1.5];
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), goal, ControllerConfig::default(), 200);
    assert_reached(&ep, goal);
}

#[test]
fn crosses_a_furnished_room_three_metres() {
    // An 8 m x 6 m room (the lab's size) with a table, two chairs and a cabinet.
    let mut grid = walled_room(-1.0, 7.0, -3.0, 3.0);
    fill(&mut grid, [0.8, -0.6], [1.6, 0.4], Occupancy::Obstacle); // table right in the way
    fill(&mut grid, [1.9, 0.9], [2.3, 1.3], Occupancy::Obstacle); // chair
    fill(&mut grid, [1.9, -1.4], [2.3, -1.0], Occupancy::Obstacle); // chair
    fill(&mut grid, [3.6, -0.3], [3.9, 1.5], Occupancy::Obstacle); // cabinet beyond the goal
    let goal: [f64; 2] = [2.9, 0.8]; // 3.0 m from the start
    assert!(goal[0].hypot(goal[1]) > 2.99);
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.3), goal, ControllerConfig::default(), 300);
    assert_reached(&ep, goal);
}

#[test]
fn passes_through_a_doorway() {
    let mut grid = walled_room(-1.0, 5.0, -2.5, 2.5);
    // A wall across the room at x = 2 with a 0.8 m door centred at y = 1.5.
    fill(&mut grid, [1.95, -2.6], [2.1, 1.1], Occupancy::Obstacle);
    fill(&mut grid, [1.95, 1.9], [2.1, 2.6], Occupancy::Obstacle);
    let goal = [3.5, -1.0];
    let ep = run(&grid, Pose2::new(0.0, -1.0, 0.0), goal, ControllerConfig::default(), 300);
    assert_reached(&ep, goal);
    // The only way through is the door, so the path went up to y ~ 1.5 and back.
    assert!(ep.steps > 20, "{} steps", ep.steps);
}

#[test]
fn goal_inside_a_box_ends_at_the_nearest_free_cell() {
    let mut grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    fill(&mut grid, [1.6, -0.3], [2.2, 0.3], Occupancy::Obstacle);
    let goal = [1.9, 0.0];
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), goal, ControllerConfig::default(), 100);
    assert!(matches!(ep.last.reason, Reason::NearestFreeReached { .. }), "{:?}", ep.last);
    let d = (ep.final_pose.x_m - goal[0]).hypot(ep.final_pose.y_m - goal[1]);
    assert!(d < 0.9, "{d}");
    assert!(ep.min_clearance_m >= ROBOT_RADIUS_M);
    // With a small snap radius the same goal is reported as blocked, at once.
    let mut cfg = ControllerConfig::default();
    cfg.planner.goal_snap_radius_m = 0.1;
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), goal, cfg, 100);
    assert_eq!(ep.last.reason, Reason::GoalInObstacle);
    assert_eq!(ep.steps, 0);
}

#[test]
fn unreachable_goal_stops_with_a_reason() {
    let mut grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    fill(&mut grid, [1.5, -2.1], [1.6, 2.1], Occupancy::Obstacle); // a wall with no door
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), [3.0, 0.0], ControllerConfig::default(), 100);
    assert_eq!(ep.last.reason, Reason::Unreachable);
    assert!(!ep.last.reason.is_success());
}

#[test]
fn step_limit_stops_with_a_reason_and_reset_restarts_the_count() {
    let grid = walled_room(-1.0, 6.0, -2.0, 2.0);
    let cfg = ControllerConfig { max_steps: 5, ..ControllerConfig::default() };
    let ep = run(&grid, Pose2::new(0.0, 0.0, 0.0), [4.0, 0.0], cfg.clone(), 100);
    assert_eq!(ep.last.reason, Reason::StepLimit { steps: 5 });
    assert_eq!(ep.steps, 5);
    assert!((ep.final_pose.x_m - 1.25).abs() < 1e-9);
    let mut c = MapController::new(cfg).unwrap();
    let pose = Pose2::new(0.0, 0.0, 0.0);
    for _ in 0..5 {
        assert_eq!(c.decide(pose, [4.0, 0.0], &grid).unwrap().action, DiscreteAction::MoveForward);
    }
    assert_eq!(c.decide(pose, [4.0, 0.0], &grid).unwrap().action, DiscreteAction::Stop);
    LocalController::reset(&mut c);
    assert_eq!(c.decide(pose, [4.0, 0.0], &grid).unwrap().action, DiscreteAction::MoveForward);
}

#[test]
fn facing_a_wall_it_turns_instead_of_driving_into_it() {
    let mut grid = walled_room(-2.0, 2.0, -2.0, 2.0);
    // A wall 0.3 m ahead; the goal is just behind it but reachable round its end.
    fill(&mut grid, [0.3, -0.8], [0.4, 0.8], Occupancy::Obstacle);
    let mut c = MapController::new(ControllerConfig::default()).unwrap();
    let d = c.decide(Pose2::new(0.0, 0.0, 0.0), [0.9, 0.0], &grid).unwrap();
    assert_ne!(d.action, DiscreteAction::MoveForward, "{d:?}");
    assert!(c.last_path().is_some_and(|p| p.length_m > 1.5));
}

#[test]
fn in_open_floor_a_coarse_heading_drives_on_and_near_a_wall_the_fine_one_applies() {
    let grid = walled_room(-3.0, 3.0, -3.0, 3.0);
    let cfg = ControllerConfig::default();
    let (fine, open) = (cfg.planner.heading_tolerance_deg, cfg.planner.open_heading_tolerance_deg);
    assert!(open > fine + 10.0, "{fine} {open}");
    // The goal 2 m east along a row (a straight path); the robot heads 20 deg to the right of it,
    // between the two tolerances.
    let yaw = -((fine + open) / 2.0).to_radians();
    let decide = |cfg: &ControllerConfig, pose: Pose2, goal: [f64; 2]| {
        MapController::new(cfg.clone()).unwrap().decide(pose, goal, &grid).unwrap()
    };
    let d = decide(&cfg, Pose2::new(0.0, 0.0, yaw), [2.0, 0.0]);
    assert_eq!(d.action, DiscreteAction::MoveForward, "{d:?}");
    // One tolerance everywhere (the controller before open floor was told apart): it turns.
    let mut single = cfg.clone();
    single.planner.open_heading_tolerance_deg = fine;
    let d = decide(&single, Pose2::new(0.0, 0.0, yaw), [2.0, 0.0]);
    assert_eq!(d.action, DiscreteAction::TurnLeft, "{d:?}");
    // Beside the north wall (the inflated sweep touches it, the robot's own does not), the goal
    // along the wall and the heading 20 deg off it towards the wall: the fine tolerance, a turn.
    let inflated = cfg.planner.robot_radius_m + cfg.planner.inflation_margin_m;
    let wall_y = 2.0 + clearance(&grid, [0.0, 2.0]);
    let y = wall_y - (cfg.planner.robot_radius_m + inflated) / 2.0;
    assert!(clearance(&grid, [0.0, y]) > cfg.planner.robot_radius_m && clearance(&grid, [0.0, y]) < inflated);
    let d = decide(&cfg, Pose2::new(0.0, y, -yaw), [2.0, y]);
    assert_eq!(d.action, DiscreteAction::TurnRight, "{d:?}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let grid = walled_room(-1.0, 1.0, -1.0, 1.0);
    let mut c = MapController::new(ControllerConfig::default()).unwrap();
    assert!(c.decide(Pose2 { x_m: f64::NAN, y_m: 0.0, yaw_rad: 0.0 }, [1.0, 0.0], &grid).is_err());
    assert!(c.decide(Pose2::new(0.0, 0.0, 0.0), [f64::INFINITY, 0.0], &grid).is_err());
    assert!(c.decide(Pose2::new(0.0, 0.0, 0.0), [1e12, 0.0], &grid).is_err());
    let obs = Observation { pose: Pose2::default(), goal_in_odom: [1.0, 0.0], occupancy: None, depth: None };
    assert!(LocalController::decide(&mut c, &obs).is_err());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Whatever the clutter, a `move_forward` never sweeps the robot's disc into an obstacle cell.
    #[test]
    fn never_forward_into_an_obstacle(
        boxes in prop::collection::vec((-2.0..2.0f64, -2.0..2.0f64, 0.05..0.6f64, 0.05..0.6f64), 1..8),
        x in -1.5..1.5f64, y in -1.5..1.5f64, yaw in -3.2..3.2f64,
        gx in -2.0..2.0f64, gy in -2.0..2.0f64,
    ) {
        let mut grid = walled_room(-2.5, 2.5, -2.5, 2.5);
        for (bx, by, w, h) in boxes {
            fill(&mut grid, [bx, by], [bx + w, by + h], Occupancy::Obstacle);
        }
        let pose = Pose2::new(x, y, yaw);
        // Only start poses that are not already in contact.
        prop_assume!(clearance(&grid, [x, y]) >= ROBOT_RADIUS_M);
        let cfg = ControllerConfig::default();
        let mut c = MapController::new(cfg.clone()).unwrap();
        let d = c.decide(pose, [gx, gy], &grid).unwrap();
        if d.action == DiscreteAction::MoveForward {
            let clear = sweep_clearance(&grid, pose, cfg.forward_check_m());
            prop_assert!(clear >= ROBOT_RADIUS_M - 1e-9, "forward with clearance {clear}: {d:?}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// A goal inside a box ends, from any start round it and with a base that misses each motion
    /// by up to 6 cm / 6 deg, at the nearest free cell well within the step limit: the controller
    /// never circles round a target it cannot step onto.
    #[test]
    fn a_goal_inside_a_box_ends_under_actuation_error(
        x in -0.8..1.0f64, y in -1.5..1.5f64, yaw in -3.2..3.2f64,
        errors in prop::collection::vec((-0.06..0.06f64, -0.06..0.06f64, -6.0..6.0f64), 200),
    ) {
        let mut grid = walled_room(-1.0, 4.0, -2.0, 2.0);
        fill(&mut grid, [1.6, -0.3], [2.2, 0.3], Occupancy::Obstacle);
        let goal = [1.9, 0.0];
        let cfg = ControllerConfig::default();
        let mut controller = MapController::new(cfg.clone()).unwrap();
        let mut pose = Pose2::new(x, y, yaw);
        let mut last = None;
        for (step, (ex, ey, eyaw)) in errors.iter().enumerate() {
            let obs = Observation { pose, goal_in_odom: goal, occupancy: Some(&grid), depth: None };
            let decision = LocalController::decide(&mut controller, &obs).unwrap();
            if std::env::var_os("CLOSED_LOOP_TRACE").is_some() {
                println!("{step:3} {pose:?} -> {} ({})", decision.action, decision.reason);
            }
            if decision.action == DiscreteAction::Stop {
                last = Some((step, decision));
                break;
            }
            let nominal = apply(pose, &decision, &cfg);
            let moved = Pose2::new(nominal.x_m + ex, nominal.y_m + ey, nominal.yaw_rad + eyaw.to_radians());
            // The base stops at contact, as the simulator's does: without this, errors of one
            // sign carried a robot turning beside the wall 0.3 m into it, where "unreachable"
            // is the right answer (a case proptest found in CI).
            pose = if clearance(&grid, [moved.x_m, moved.y_m]) >= ROBOT_RADIUS_M {
                moved
            } else {
                Pose2::new(pose.x_m, pose.y_m, moved.yaw_rad)
            };
        }
        let (steps, decision) = last.unwrap_or_else(|| panic!("no stop within 200 steps, at {pose:?}"));
        prop_assert!(matches!(decision.reason, Reason::NearestFreeReached { .. }), "{decision:?}");
        prop_assert!(steps <= 60, "{steps} steps");
    }
}

#[test]
fn facing_a_box_round_its_goal_from_any_distance_the_controller_stops() {
    // The robot on the line to a goal inside a box, facing it, at every distance (1 cm apart):
    // where the last full step would sweep into the box it must stop, not turn back and forth.
    let mut grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    fill(&mut grid, [1.6, -0.3], [2.2, 0.3], Occupancy::Obstacle);
    let goal = [1.9, 0.0];
    for i in 0..60 {
        let x = 0.8 + 0.01 * f64::from(i);
        let ep = run(&grid, Pose2::new(x, 0.0, 0.0), goal, ControllerConfig::default(), 40);
        assert!(ep.last.action == DiscreteAction::Stop, "from x = {x:.2}: {:?}", ep.last);
        assert!(ep.min_clearance_m >= ROBOT_RADIUS_M, "from x = {x:.2}: contact");
    }
}

#[test]
fn round_a_box_with_its_goal_inside_every_start_stops() {
    let mut grid = walled_room(-1.0, 4.0, -2.0, 2.0);
    fill(&mut grid, [1.6, -0.3], [2.2, 0.3], Occupancy::Obstacle);
    let goal = [1.9, 0.0];
    let mut worst = 0;
    for r in [0.75, 0.9, 1.1] {
        for a in 0..36 {
            let bearing = f64::from(a) * 10f64.to_radians();
            let (x, y) = (goal[0] + r * bearing.cos(), goal[1] + r * bearing.sin());
            if clearance(&grid, [x, y]) < ROBOT_RADIUS_M + 0.02 {
                continue;
            }
            for h in 0..12 {
                let yaw = f64::from(h) * 30f64.to_radians();
                let mut controller = MapController::new(ControllerConfig::default()).unwrap();
                let mut pose = Pose2::new(x, y, yaw);
                let cfg = ControllerConfig::default();
                let mut stopped = None;
                for step in 0..60 {
                    let d = controller.decide(pose, goal, &grid).unwrap();
                    if d.action == DiscreteAction::Stop {
                        stopped = Some((step, d));
                        break;
                    }
                    pose = apply(pose, &d, &cfg);
                }
                let (steps, d) =
                    stopped.unwrap_or_else(|| panic!("no stop from ({x:.2}, {y:.2}, {yaw:.2}), at {pose:?}"));
                assert!(
                    matches!(d.reason, Reason::NearestFreeReached { .. }),
                    "from ({x:.2}, {y:.2}, {yaw:.2}): {d:?}"
                );
                worst = worst.max(steps);
            }
        }
    }
    // The worst start needs a long way round the box, but not the step limit.
    assert!(worst <= 40, "worst start took {worst} steps");
}
