//! Kinematics of the simulated Kobuki: discrete actions, twist integration, collisions at contact,
//! odometry drift and seeded determinism.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::PathBuf;

use proptest::prelude::*;
use vln_core::{Pose2, Stamp};
use vln_sim::{Bumper, DiscreteAction, Obstacle, SimConfig, SimError, Simulator, World};

fn lab() -> World {
    World::from_path(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml")).unwrap()
}

/// A 6 m x 4 m room with a yawed box and a cylinder.
fn room() -> World {
    World::from_yaml_str(
        "name: room\nsize: [6.0, 4.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\nwall_colour: [225, 225, 220]
objects:
  - {label: box, shape: box, centre: [3.0, 3.0], size: [0.6, 0.4, 0.5], yaw_deg: 0, colour: [200, 150, 90]}
  - {label: bin, shape: cylinder, centre: [1.0, 1.0], radius: 0.2, height: 0.6, colour: [90, 90, 90]}
  - {label: crate, shape: box, centre: [4.5, 1.2], size: [0.5, 0.5, 0.5], yaw_deg: 45, colour: [120, 90, 60]}
",
    )
    .unwrap()
}

fn sim_at(world: World, config: SimConfig, pose: Pose2) -> Simulator {
    Simulator::new(world, config, pose, Stamp::from_secs_f64(100.0)).unwrap()
}

/// A shortened forward step (a controller's final step) drives the distance asked, at most one
/// configured step, in proportional time; no distance, or one that is not finite, is the step.
#[test]
fn a_forward_step_may_be_shortened() {
    let mut sim = sim_at(room(), SimConfig::noise_free(), Pose2::new(2.0, 2.0, 0.0));
    let out = sim.step_with(DiscreteAction::MoveForward, Some(0.1));
    assert!((out.true_pose.x_m - 2.1).abs() < 1e-12, "{:?}", out.true_pose);
    assert!((out.duration_s - 0.1 / 0.2).abs() < 1e-9);
    for (asked, moved) in [(None, 0.25), (Some(0.6), 0.25), (Some(f64::NAN), 0.25), (Some(-0.1), 0.0)] {
        let before = sim.true_pose().x_m;
        let out = sim.step_with(DiscreteAction::MoveForward, asked);
        assert!((out.true_pose.x_m - before - moved).abs() < 1e-12, "{asked:?}: {:?}", out.true_pose);
    }
    // A distance means nothing to a turn.
    let out = sim.step_with(DiscreteAction::TurnLeft, Some(0.1));
    assert!((out.true_pose.yaw_rad - 15f64.to_radians()).abs() < 1e-12);
}

#[test]
fn forward_and_turns_move_as_configured() {
    let mut sim = sim_at(room(), SimConfig::noise_free(), Pose2::new(2.0, 2.0, 0.0));
    let out = sim.step(DiscreteAction::MoveForward);
    assert!((out.true_pose.x_m - 2.25).abs() < 1e-12 && out.true_pose.y_m == 2.0, "{:?}", out.true_pose);
    assert!(out.collision.is_none());
    assert!((out.duration_s - 0.25 / 0.2).abs() < 1e-9);
    assert_eq!(sim.now(), Stamp::from_secs_f64(100.0 + 1.25));
    let out = sim.step(DiscreteAction::TurnLeft);
    assert!((out.true_pose.yaw_rad - 15f64.to_radians()).abs() < 1e-12);
    sim.step(DiscreteAction::TurnRight);
    sim.step(DiscreteAction::TurnRight);
    assert!((sim.true_pose().yaw_rad + 15f64.to_radians()).abs() < 1e-12);
    let before = sim.true_pose();
    let out = sim.step(DiscreteAction::Stop);
    assert_eq!(out.true_pose, before);
    assert_eq!(out.duration_s, 0.0);
    // Noise-free odometry equals the true motion since the start.
    let odom = sim.odometry().odom_from_base;
    let truth = Pose2::new(2.0, 2.0, 0.0).inverse().compose(sim.true_pose());
    assert!(odom.distance_to(truth) < 1e-9 && (odom.yaw_rad - truth.yaw_rad).abs() < 1e-9);
    assert_eq!(DiscreteAction::from_index(3).unwrap(), DiscreteAction::TurnRight);
    assert!(DiscreteAction::from_index(4).is_err());
}

#[test]
fn step_sizes_and_under_travel_are_configurable() {
    let mut config = SimConfig::noise_free();
    config.actuation.forward_step_m = 1.0;
    config.actuation.forward_scale = 0.75;
    config.actuation.turn_step_deg = 90.0;
    let mut sim = sim_at(room(), config, Pose2::new(1.0, 2.0, 0.0));
    let out = sim.step(DiscreteAction::MoveForward);
    assert!((out.travelled_m - 0.75).abs() < 1e-12);
    sim.step(DiscreteAction::TurnLeft);
    assert!((sim.true_pose().yaw_rad - FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn forward_into_a_wall_stops_at_contact_and_reports_it() {
    let config = SimConfig::noise_free();
    let radius = config.robot_radius_m;
    let mut sim = sim_at(room(), config, Pose2::new(5.4, 2.0, 0.0));
    let first = sim.step(DiscreteAction::MoveForward);
    assert!(first.collision.is_none());
    let second = sim.step(DiscreteAction::MoveForward);
    assert_eq!(second.collision, Some(Obstacle::BorderWall));
    let gap = 6.0 - radius - sim.true_pose().x_m;
    assert!(gap > 0.0 && gap < 2e-3, "stopped {gap} m short of contact");
    assert!(second.travelled_m < 0.25);
    // Pushing on: no motion, still reported.
    let third = sim.step(DiscreteAction::MoveForward);
    assert_eq!(third.collision, Some(Obstacle::BorderWall));
    assert!(third.travelled_m < 1e-9);
}

#[test]
fn a_contact_presses_the_bumper_segment_on_the_side_it_touches() {
    // Head-on into the east wall: the centre segment; driving along it at 45 deg towards it with
    // the wall to the left or right: that side's segment (the Kobuki's three split the front).
    for (yaw_deg, expected) in [(0.0, Bumper::Centre), (50.0, Bumper::Right), (-50.0, Bumper::Left)] {
        // Facing +x at +50 deg (north-east), the east wall is to the robot's right.
        let mut sim = sim_at(room(), SimConfig::noise_free(), Pose2::new(5.5, 2.0, f64::to_radians(yaw_deg)));
        let mut pressed = None;
        for _ in 0..8 {
            let out = sim.step(DiscreteAction::MoveForward);
            assert_eq!(out.bumper.is_some(), out.collision.is_some());
            if out.collision.is_some() {
                pressed = out.bumper;
                break;
            }
        }
        assert_eq!(pressed, Some(expected), "heading {yaw_deg} deg");
    }
    assert_eq!(Bumper::of_bearing(0.0).kobuki(), 1);
    assert_eq!(Bumper::of_bearing(1.0), Bumper::Left);
    assert_eq!(Bumper::of_bearing(-1.0), Bumper::Right);
}

#[test]
fn objects_stop_the_base_at_contact() {
    let config = SimConfig::noise_free();
    let r = config.robot_radius_m;
    // Box at (3, 3), 0.6 x 0.4: its south face is at y = 2.8. Drive north at it.
    let mut sim = sim_at(room(), config.clone(), Pose2::new(3.0, 1.5, FRAC_PI_2));
    let mut hit = None;
    for _ in 0..10 {
        if let Some(o) = sim.step(DiscreteAction::MoveForward).collision {
            hit = Some(o);
            break;
        }
    }
    assert_eq!(hit, Some(Obstacle::Object { index: 0, label: "box".into() }));
    let gap = 2.8 - r - sim.true_pose().y_m;
    assert!(gap > 0.0 && gap < 2e-3, "gap {gap}");

    // Cylinder of radius 0.2 at (1, 1): approach from the east.
    let mut sim = sim_at(room(), config.clone(), Pose2::new(2.0, 1.0, PI));
    let out = sim.apply_twist(0.3, 0.0, 5.0).unwrap();
    assert_eq!(out.collision, Some(Obstacle::Object { index: 1, label: "bin".into() }));
    let gap = (sim.true_pose().x_m - 1.0) - 0.2 - r;
    assert!(gap > 0.0 && gap < 2e-3, "gap {gap}");

    // Yawed crate (45 deg, 0.5 m square) at (4.5, 1.2): its corner points west at x = 4.5 - 0.354.
    let mut sim = sim_at(room(), config, Pose2::new(3.0, 1.2, 0.0));
    let out = sim.apply_twist(0.3, 0.0, 10.0).unwrap();
    assert!(matches!(out.collision, Some(Obstacle::Object { index: 2, .. })));
    let gap = (4.5 - 0.25 * 2f64.sqrt()) - r - sim.true_pose().x_m;
    assert!(gap > 0.0 && gap < 2e-3, "gap {gap}");
}

#[test]
fn twist_integrates_lines_turns_and_arcs() {
    let mut sim = sim_at(room(), SimConfig::noise_free(), Pose2::new(2.0, 2.0, 0.0));
    let out = sim.apply_twist(0.2, 0.0, 1.0).unwrap();
    assert!((out.true_pose.x_m - 2.2).abs() < 1e-9 && out.collision.is_none());
    assert!((sim.odometry().linear_mps - 0.2).abs() < 1e-9);
    sim.apply_twist(0.0, 0.5, 2.0).unwrap();
    assert!((sim.true_pose().yaw_rad - 1.0).abs() < 1e-9);
    // A quarter circle of radius 1 m (v / w) from heading 0 ends 1 m ahead and 1 m to the left.
    let mut sim = sim_at(room(), SimConfig::noise_free(), Pose2::new(2.0, 1.5, 0.0));
    for _ in 0..100 {
        sim.apply_twist(0.2, 0.2, FRAC_PI_2 / 0.2 / 100.0).unwrap();
    }
    let p = sim.true_pose();
    assert!((p.x_m - 3.0).abs() < 1e-3 && (p.y_m - 2.5).abs() < 1e-3, "{p:?}");
    assert!((p.yaw_rad - FRAC_PI_2).abs() < 1e-9);
    // Time advances by exactly the integrated time.
    assert!((sim.now().secs_since(Stamp::from_secs_f64(100.0)) - FRAC_PI_2 / 0.2).abs() < 1e-6);
    // Bad commands are refused and change nothing.
    let before = sim.true_pose();
    assert!(matches!(sim.apply_twist(f64::NAN, 0.0, 0.1), Err(SimError::InvalidInput(_))));
    assert!(sim.apply_twist(0.1, 0.0, -0.1).is_err());
    assert_eq!(sim.true_pose(), before);
}

#[test]
fn starting_in_an_obstacle_is_an_error() {
    let err = Simulator::new(room(), SimConfig::default(), Pose2::new(3.0, 2.9, 0.0), Stamp::default())
        .unwrap_err();
    assert!(matches!(err, SimError::PoseInCollision { .. }), "{err}");
    let err = Simulator::new(room(), SimConfig::default(), Pose2::new(0.1, 2.0, 0.0), Stamp::default())
        .unwrap_err();
    assert!(matches!(err, SimError::PoseInCollision { .. }), "{err}");
}

fn run(seed: u64, actions: &[DiscreteAction]) -> (Vec<Pose2>, Vec<Pose2>, Vec<u16>) {
    let config = SimConfig { seed, ..SimConfig::default() };
    let mut sim = sim_at(lab(), config, Pose2::new(4.0, 3.0, 0.0));
    let mut truth = Vec::new();
    let mut odom = Vec::new();
    for &a in actions {
        let out = sim.step(a);
        truth.push(out.true_pose);
        odom.push(out.odom_pose);
    }
    let frame = sim.render_robot_view();
    (truth, odom, frame.depth_mm.into_raw())
}

#[test]
fn same_seed_same_run_different_seed_different_run() {
    use DiscreteAction::*;
    let actions =
        [MoveForward, TurnLeft, MoveForward, MoveForward, TurnRight, TurnRight, MoveForward, TurnLeft];
    let a = run(7, &actions);
    let b = run(7, &actions);
    let c = run(8, &actions);
    assert_eq!(a, b);
    assert_ne!(a.0, c.0, "true poses should differ with the seed");
    assert_ne!(a.1, c.1, "odometry should differ with the seed");
    assert_ne!(a.2, c.2, "depth noise should differ with the seed");
}

#[test]
fn odometry_drifts_away_from_the_truth() {
    let mut sim = sim_at(lab(), SimConfig { seed: 3, ..SimConfig::default() }, Pose2::new(4.0, 3.0, 0.0));
    // Drive a square loop 20 times (all free space around the start).
    for _ in 0..20 {
        for _ in 0..4 {
            sim.step(DiscreteAction::MoveForward);
            for _ in 0..6 {
                sim.step(DiscreteAction::TurnLeft);
            }
        }
    }
    let truth = sim.world_from_odom().inverse().compose(sim.true_pose());
    let odom = sim.odometry().odom_from_base;
    let drift = odom.distance_to(truth);
    assert!(drift > 1e-3 && drift < 0.5, "drift {drift} m after 20 m");

    // A systematic scale error shows as a proportional over-report.
    let mut config = SimConfig::noise_free();
    config.odometry.translation_scale = 1.0 / 0.75;
    let mut sim = sim_at(room(), config, Pose2::new(1.0, 2.0, 0.0));
    for _ in 0..3 {
        sim.step(DiscreteAction::MoveForward);
    }
    assert!((sim.odometry().odom_from_base.x_m - 0.75 / 0.75).abs() < 1e-9);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn random_driving_never_enters_an_obstacle(
        moves in proptest::collection::vec((0u8..4, -0.4..0.5f64, -1.5..1.5f64), 1..60),
        seed in 0u64..1000,
    ) {
        let world = lab();
        let mut sim = sim_at(world, SimConfig { seed, ..SimConfig::default() }, Pose2::new(4.0, 3.0, 0.0));
        for (kind, v, w) in moves {
            if kind == 0 {
                sim.apply_twist(v, w, 0.7).unwrap();
            } else {
                sim.step(DiscreteAction::from_index(i64::from(kind)).unwrap());
            }
            let p = sim.true_pose();
            prop_assert!(sim.clearance_m(p.x_m, p.y_m) > 0.0, "inside an obstacle at {:?}", p);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]
    /// The swept disk stops exactly at contact: free where it stops, touching just beyond, as
    /// measured by the independent distance function `clearance_m`.
    #[test]
    fn sweep_stops_exactly_at_contact(x in 0.3..5.7f64, y in 0.3..3.7f64, heading in -PI..PI, dist in 0.0..6.0f64) {
        let world = room();
        let collision = vln_sim::collision::CollisionWorld::new(&world, 0.18);
        prop_assume!(collision.clearance_m([x, y]) > 0.0);
        let dir = [heading.cos(), heading.sin()];
        let (moved, hit) = collision.sweep([x, y], dir, dist);
        let at = |s: f64| collision.clearance_m([x + s * dir[0], y + s * dir[1]]);
        prop_assert!(moved <= dist + 1e-12);
        // Every point of the path is free.
        for k in 0..=20 {
            prop_assert!(at(moved * f64::from(k) / 20.0) > -1e-9, "path enters an obstacle");
        }
        if hit.is_some() {
            prop_assert!(at(moved + 2.0 * vln_sim::collision::CONTACT_GAP_M) < 1e-9, "stopped short of contact");
        } else {
            prop_assert!((moved - dist).abs() < 1e-12);
        }
    }
}
