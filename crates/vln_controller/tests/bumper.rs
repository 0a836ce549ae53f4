//! The contact layer closed-loop against the real simulator (`vln_sim`, with its actuation noise
//! and odometry drift): a box stands on the straight route but is missing from the planner's map,
//! as the far corner of a chair the camera never saw. The forward step into it ends in a
//! collision, the contact is reported, and the next plans go round it to the goal.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use vln_controller::{
    BumperSide, ControllerConfig, DiscreteAction, LocalController, MapController, Observation, Reason,
};
use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, Pose2, Stamp};
use vln_sim::{SimConfig, Simulator, World};

const WORLD: &str = "
name: bump test
size: [8.0, 5.0]
wall_height: 2.5
floor_colour: [170, 160, 150]
wall_colour: [225, 225, 220]
walls: []
objects:
  - {label: crate, shape: box, centre: [3.0, 2.55], size: [0.5, 0.6, 0.5], colour: [185, 145, 95]}
";

/// The robot starts at (1, 2.5) facing east: the odometry frame is that pose.
const START: [f64; 3] = [1.0, 2.5, 0.0];
/// The goal beyond the crate, world frame.
const GOAL_IN_WORLD: [f64; 2] = [5.0, 2.5];

/// What the camera "saw": free floor everywhere inside the room, nothing of the crate.
fn blind_map() -> OccupancyGrid {
    let frame = MapFrame::new(0.05, 24.0, 24.0).unwrap();
    let lo = frame.cell_of([-0.8, 2.3]);
    let hi = frame.cell_of([6.8, -2.3]);
    let (w, h) = ((hi.col - lo.col + 1) as u32, (hi.row - lo.row + 1) as u32);
    OccupancyGrid::filled(frame, Cell { col: lo.col, row: lo.row }, w, h, Occupancy::Free)
}

struct Outcome {
    last_reason: Option<Reason>,
    collisions: u32,
    final_in_world: Pose2,
}

fn run(config: ControllerConfig, limit: usize) -> Outcome {
    let world = World::from_yaml_str(WORLD).unwrap();
    let start = Pose2::new(START[0], START[1], START[2]);
    let mut sim =
        Simulator::new(world, SimConfig { seed: 7, ..SimConfig::default() }, start, Stamp::default())
            .unwrap();
    let grid = blind_map();
    let goal_in_odom = [GOAL_IN_WORLD[0] - START[0], GOAL_IN_WORLD[1] - START[1]];
    let mut controller = MapController::new(config.clone()).unwrap();
    let mut collisions = 0;
    let mut just_bumped = false;
    for _ in 0..limit {
        let pose = sim.odometry().odom_from_base;
        let obs = Observation { pose, goal_in_odom, occupancy: Some(&grid), depth: None };
        let decision = LocalController::decide(&mut controller, &obs).unwrap();
        if std::env::var_os("BUMPER_TRACE").is_some() {
            println!(
                "{:?} -> {} ({}) contacts {}",
                sim.true_pose(),
                decision.action,
                decision.reason,
                controller.contacts().len()
            );
        }
        if just_bumped {
            // Straight after a contact: no forward into it, and the new path keeps the footprint
            // off every contact cell once it has left the robot's current spot.
            assert_ne!(decision.action, DiscreteAction::MoveForward, "{decision:?}");
            let path = controller.last_path().expect("a path after the contact");
            let cells = controller.contacts().cells(&grid);
            assert!(!cells.is_empty());
            for p in &path.points_in_odom {
                if (p[0] - pose.x_m).hypot(p[1] - pose.y_m) < 0.3 {
                    continue;
                }
                for cell in &cells {
                    let c = grid.frame.cell_centre_in_odom(*cell);
                    let d = (c[0] - p[0]).hypot(c[1] - p[1]);
                    assert!(
                        d > config.planner.robot_radius_m,
                        "path point {p:?} {d:.3} m from contact {c:?}"
                    );
                }
            }
            just_bumped = false;
        }
        if decision.action == DiscreteAction::Stop {
            return Outcome {
                last_reason: Some(decision.reason),
                collisions,
                final_in_world: sim.true_pose(),
            };
        }
        let outcome = sim.step_with(decision.action, decision.forward_m());
        if outcome.collision.is_some() {
            collisions += 1;
            controller.on_contact(outcome.odom_pose, BumperSide::Centre).unwrap();
            just_bumped = config.planner.contact.enabled;
        }
    }
    Outcome { last_reason: None, collisions, final_in_world: sim.true_pose() }
}

#[test]
fn a_contact_with_an_unmapped_box_is_marked_and_the_robot_goes_round_it() {
    let out = run(ControllerConfig::default(), 200);
    let d = (out.final_in_world.x_m - GOAL_IN_WORLD[0]).hypot(out.final_in_world.y_m - GOAL_IN_WORLD[1]);
    assert!(matches!(out.last_reason, Some(Reason::GoalReached { .. })), "{:?}", out.last_reason);
    assert!(d < 0.3, "stopped {d:.3} m from the goal");
    assert!((1..=3).contains(&out.collisions), "{} collisions", out.collisions);
}

#[test]
fn without_the_contact_layer_the_robot_keeps_pushing_into_the_box() {
    let mut config = ControllerConfig::default();
    config.planner.contact.enabled = false;
    let out = run(config, 200);
    assert!(out.last_reason.is_none(), "{:?}", out.last_reason);
    assert!(out.collisions > 50, "{} collisions", out.collisions);
}
