//! SPL's shortest path in the world's true free space (`vln_eval::geodesic`) and SPL itself
//! (`vln_eval::spl`): a wall between two rooms with a 0.9 m doorway makes the path go round by the
//! doorway, by the length a hand computation gives; checkpoints send it through their regions; a
//! doorway narrower than the robot leaves the goal unreachable; a straight run that succeeds has
//! SPL near 1.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use vln_core::Pose2;
use vln_eval::geodesic::{FreeSpace, CELL_M};
use vln_eval::{GoalRegion, Task, TaskFile};
use vln_sim::World;

/// The simulator's robot radius (`SimConfig::default().robot_radius_m`).
const R: f64 = 0.18;

/// An 8 m x 5 m room cut at x = 4 by a wall 0.1 m thick from the south wall to y = 3.0 and from
/// y = 3.0 + `doorway` to the north wall.
fn two_rooms(doorway: f64) -> World {
    World::from_yaml_str(&format!(
        "name: two rooms\nsize: [8.0, 5.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\n\
         wall_colour: [225, 225, 220]\nwalls:\n\
         \x20 - {{from: [4.0, 0.0], to: [4.0, 3.0], thickness: 0.1}}\n\
         \x20 - {{from: [4.0, {top}], to: [4.0, 5.0], thickness: 0.1}}\n\
         objects: []\n",
        top = 3.0 + doorway
    ))
    .unwrap()
}

/// The shortest path for a disc of radius `R` from `s` = (2, 1) to the point (6, 1), round the
/// doorway's lower jamb (its corners at (3.95, 3) and (4.05, 3)): a tangent to the circle of radius
/// `R` round the west corner, an arc on it, 0.1 m along the jamb's top, an arc round the east corner
/// and a tangent down to the goal (the two halves mirror each other).
fn round_the_jamb() -> f64 {
    let (dx, dy): (f64, f64) = (3.95 - 2.0, 3.0 - 1.0);
    let d = dx.hypot(dy);
    let tangent = (d * d - R * R).sqrt();
    // the tangent's direction from the x axis: towards the corner, turned left so as to pass above it
    let heading = dy.atan2(dx) + (R / d).asin();
    2.0 * tangent + 2.0 * R * heading + 0.1
}

fn disc(centre: [f64; 2], radius_m: f64) -> GoalRegion {
    GoalRegion::Disc { centre, radius_m }
}

#[test]
fn the_shortest_path_goes_round_by_the_doorway() {
    let world = two_rooms(0.9);
    let started = std::time::Instant::now();
    let space = FreeSpace::new(&world, R, CELL_M);
    let goal = disc([6.0, 1.0], 0.3);
    let path = space.shortest_path([2.0, 1.0], &[&goal]).unwrap();
    eprintln!("8 m x 5 m at {CELL_M} m: {:?}, {path:?}", started.elapsed());
    eprintln!("{} m (grid {} m), by hand {} m", path.length_m, path.grid_length_m, round_the_jamb() - 0.3);
    // the straight line is 4 m to the goal (3.7 m to its disc); round the jamb ends 0.3 m short of
    // the goal, on the disc's edge
    let expected = round_the_jamb() - 0.3;
    assert!((expected - 5.686).abs() < 1e-3, "{expected}");
    // never shorter (that would cut a corner), and within 3 cm (grid alone: 28 cm long)
    assert!(
        (expected - 0.005..expected + 0.03).contains(&path.length_m),
        "{} m, by hand {expected} m",
        path.length_m
    );
    assert!(path.grid_length_m >= path.length_m);
    // through the doorway, over the jamb: every leg that crosses x = 4 crosses it there
    let crossings: Vec<f64> = path
        .waypoints
        .windows(2)
        .filter(|w| (w[0][0] - 4.0) * (w[1][0] - 4.0) <= 0.0 && w[0][0] != w[1][0])
        .map(|w| w[0][1] + (w[1][1] - w[0][1]) * (4.0 - w[0][0]) / (w[1][0] - w[0][0]))
        .collect();
    assert!(!crossings.is_empty(), "{:?}", path.waypoints);
    assert!(crossings.iter().all(|y| (3.0 + R - 0.01..3.9 - R + 0.01).contains(y)), "{crossings:?}");
    assert!(goal.contains(*path.waypoints.last().unwrap()));
}

#[test]
fn checkpoints_send_the_path_through_their_regions_in_order() {
    let world = two_rooms(0.9);
    let space = FreeSpace::new(&world, R, CELL_M);
    // back where it started, by way of a checkpoint in the other room
    let checkpoint = disc([6.0, 1.0], 0.3);
    let home = disc([2.0, 1.0], 0.3);
    let direct = space.shortest_path([2.0, 1.0], &[&home]).unwrap();
    assert!(direct.length_m < 1e-9, "it starts in the goal: {direct:?}");
    let path = space.shortest_path([2.0, 1.0], &[&checkpoint, &home]).unwrap();
    // to the checkpoint's edge, and back from there to 0.3 m of the start
    let expected = 2.0 * (round_the_jamb() - 0.3) - 0.3;
    eprintln!("{} m, by hand {expected} m", path.length_m);
    assert!(
        (expected - 0.005..expected + 0.08).contains(&path.length_m),
        "{} m, by hand {expected} m",
        path.length_m
    );
    assert!(path.waypoints.iter().any(|p| checkpoint.contains(*p)), "{:?}", path.waypoints);
    // the order matters: home first (already there), then the checkpoint
    let reversed = space.shortest_path([2.0, 1.0], &[&home, &checkpoint]).unwrap();
    assert!((reversed.length_m - (round_the_jamb() - 0.3)).abs() < 0.04, "{reversed:?}");
}

#[test]
fn a_goal_the_robot_cannot_reach_has_no_shortest_path_and_no_spl() {
    // 0.3 m: narrower than the robot's 0.36 m
    let world = two_rooms(0.3);
    let space = FreeSpace::new(&world, R, CELL_M);
    assert!(space.shortest_path([2.0, 1.0], &[&disc([6.0, 1.0], 0.3)]).is_none());
    assert!(space.shortest_path([2.0, 1.0], &[&disc([2.0, 3.0], 0.3)]).is_some(), "its own room");
    let task = Task { region: Some(disc([6.0, 1.0], 0.3)), ..go_east() };
    let metrics = vln_eval::path_metrics(&world, R, &task, 1.0, false, &[Pose2::new(2.0, 1.0, 0.0)]);
    assert_eq!((metrics.shortest_path_m, metrics.spl), (None, None));
    assert_eq!(metrics.path_length_m, Some(0.0));
    // and a landmark that is not in the world: no SPL either
    let absent = Task { region: Some(GoalRegion::Absent { object: "piano".into() }), ..go_east() };
    let metrics = vln_eval::path_metrics(&two_rooms(0.9), R, &absent, 1.0, true, &[]);
    assert_eq!((metrics.shortest_path_m, metrics.spl), (None, None));
}

fn go_east() -> Task {
    Task {
        id: "east-1".into(),
        instruction: "Move forward 2 meters".into(),
        start: [1.0, 1.0, 0.0],
        goal: [3.0, 1.0],
        region: None,
        checkpoints: Vec::new(),
        success_radius_m: Some(0.15),
        distance_m: Some(2.0),
        max_steps: Some(40),
        seed: None,
        group: None,
    }
}

#[test]
fn spl_is_zero_for_a_failure_and_near_one_for_a_straight_success() {
    let world = two_rooms(0.9);
    let far = Task { start: [2.0, 1.0, 0.0], goal: [6.0, 1.0], success_radius_m: Some(0.3), ..go_east() };
    // along the shortest path itself (to the point goal: the task has no region): SPL 1 (up to
    // the straightening's last centimetres)
    let path =
        FreeSpace::new(&world, R, CELL_M).shortest_path([2.0, 1.0], &[&disc([6.0, 1.0], CELL_M)]).unwrap();
    let along: Vec<Pose2> = path.waypoints.iter().map(|p| Pose2::new(p[0], p[1], 0.0)).collect();
    let m = vln_eval::path_metrics(&world, R, &far, 0.3, true, &along);
    assert!(m.spl.unwrap() > 0.99, "{m:?}");
    // twice as far: one half
    let mut detour = along.clone();
    detour.extend(along.iter().rev().skip(1).chain(along.iter().skip(1)).copied());
    let m = vln_eval::path_metrics(&world, R, &far, 0.3, true, &detour);
    assert!((m.spl.unwrap() - 1.0 / 3.0).abs() < 0.01, "{m:?}");
    // the same path, failed
    let m = vln_eval::path_metrics(&world, R, &far, 0.3, false, &along);
    assert_eq!(m.spl, Some(0.0));
}

#[test]
fn a_straight_run_that_succeeds_has_spl_near_one_in_the_closed_loop() {
    let world = two_rooms(0.9);
    let tasks = TaskFile::from_yaml_str(
        "tasks:\n- {id: east-1, instruction: Move forward 2 meters, start: [1.0, 1.0, 0], goal: [3.0, 1.0], \
         distance_m: 2.0, success_radius_m: 0.15, max_steps: 40}\n",
        None,
    )
    .unwrap();
    // west of the wall, which the robot's disc could first touch at x = 3.77
    let mut runner = common::runner();
    let (result, record) = runner
        .run_task(
            &world,
            &tasks.sim_config(None).unwrap(),
            &tasks.tasks[0],
            3,
            40,
            tasks.success_radius_of(0),
        )
        .unwrap();
    assert!(result.success, "{result:?}");
    let l = result.shortest_path_m.unwrap();
    // to the point goal, not to the success disc's edge
    assert!((l - 2.0).abs() < CELL_M, "{l}");
    let p = result.path_length_m.unwrap();
    let travelled: f64 =
        record.trajectory_in_world.windows(2).map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m)).sum();
    assert!((p - travelled).abs() < 1e-9 && p > 1.8 && p < 2.3, "{p}");
    // the success radius lets it stop 0.15 m early: a run of exactly 2 m scores 1.85 / 2
    let spl = result.spl.unwrap();
    assert!(spl > 0.85 && (spl - l / p.max(l)).abs() < 1e-12, "{result:?}");
}
