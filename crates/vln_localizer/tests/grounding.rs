//! Grounding every macro-action on hand-built maps: relations, sign conventions of phi from both
//! sides, obstacles, the choice between two instances, absent labels and small clusters.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::f64::consts::{FRAC_PI_2, PI};

use common::{blob, label_grid, occupancy, occupancy_at, Recorder};
use proptest::prelude::*;
use vln_core::{Occupancy, Pose2};
use vln_localizer::{ChoiceReason, Grounding, LandmarkFix, Localizer, LocalizerConfig, Snap, SpatialGoal};
use vln_parser::MacroAction;

fn localizer() -> Localizer {
    Localizer::new(LocalizerConfig::default()).unwrap()
}

fn ground(
    action: &MacroAction,
    pose: Pose2,
    query: &mut Recorder,
    with_occupancy: bool,
) -> (SpatialGoal, Vec<LandmarkFix>) {
    let occ = occupancy(&[blob(0, [3.0, 0.0], 0.25)]);
    let occ = with_occupancy.then_some(&occ);
    match localizer().ground(action, pose, occ, &[], query).unwrap() {
        Grounding::Goal { goal, landmarks } => (goal, landmarks),
        other => panic!("expected a goal, got {other:?}"),
    }
}

fn chair(landmark: &str) -> String {
    landmark.to_owned()
}

/// A 0.5 m chair at (3, 0) seen from the origin facing +x, and from (6, 0) facing -x.
fn chair_map() -> Recorder {
    Recorder::new(label_grid(&[blob(0, [3.0, 0.0], 0.25)]))
}

const FROM_WEST: Pose2 = Pose2 { x_m: 0.0, y_m: 0.0, yaw_rad: 0.0 };
const FROM_EAST: Pose2 = Pose2 { x_m: 6.0, y_m: 0.0, yaw_rad: PI };

#[test]
fn move_to_stops_short_on_the_robots_side() {
    let mut q = chair_map();
    let (goal, fixes) =
        ground(&MacroAction::MoveTo { landmark: chair("chair"), near: None }, FROM_WEST, &mut q, true);
    // Chair edge at 2.75 m, stand-off 0.35 m.
    assert!((goal.target_in_odom[0] - 2.4).abs() < 0.06, "{goal:?}");
    assert!(goal.target_in_odom[1].abs() < 0.06);
    assert_eq!(goal.heading_rad, None);
    let polar = goal.polar_from(FROM_WEST);
    assert!((polar.rho_m - 2.4).abs() < 0.06 && polar.phi_rad.abs() < 0.03, "{polar:?}");
    // The chosen cluster is the chair, centred within a cell of its truth.
    let c = fixes[0].chosen_cluster().unwrap();
    assert!((c.centre_in_odom[0] - 3.0).abs() < 0.05 && c.centre_in_odom[1].abs() < 0.05);
    assert_eq!(q.asked[0][0], "chair");
    assert_eq!(q.asked[0].last().map(String::as_str), Some("other"));

    // From the other side the goal is on the other side.
    let (goal, _) =
        ground(&MacroAction::MoveTo { landmark: chair("chair"), near: None }, FROM_EAST, &mut q, true);
    assert!((goal.target_in_odom[0] - 3.6).abs() < 0.06, "{goal:?}");
}

#[test]
fn left_and_right_are_as_seen_from_the_robot_with_phi_positive_to_the_left() {
    let mut q = chair_map();
    let left = MacroAction::MoveToLeft { landmark: chair("chair"), near: None };
    let right = MacroAction::MoveToRight { landmark: chair("chair"), near: None };

    // Facing +x, the robot's left is +y.
    let (l, _) = ground(&left, FROM_WEST, &mut q, true);
    let (r, _) = ground(&right, FROM_WEST, &mut q, true);
    assert!((l.target_in_odom[0] - 3.0).abs() < 0.06 && l.target_in_odom[1] >= 0.25 + 0.5 - 0.06, "{l:?}");
    assert!((r.target_in_odom[0] - 3.0).abs() < 0.06 && r.target_in_odom[1] <= -(0.25 + 0.5) + 0.06, "{r:?}");
    assert!(l.polar_from(FROM_WEST).phi_rad > 0.1);
    assert!(r.polar_from(FROM_WEST).phi_rad < -0.1);

    // Facing -x from the other side, the robot's left is -y in odom; phi is still > 0 for left.
    let (l, _) = ground(&left, FROM_EAST, &mut q, true);
    let (r, _) = ground(&right, FROM_EAST, &mut q, true);
    assert!(l.target_in_odom[1] < -0.7, "{l:?}");
    assert!(r.target_in_odom[1] > 0.7, "{r:?}");
    assert!(l.polar_from(FROM_EAST).phi_rad > 0.1);
    assert!(r.polar_from(FROM_EAST).phi_rad < -0.1);
    // Clear of the extent: the goal cells are free.
    let occ = occupancy(&[blob(0, [3.0, 0.0], 0.25)]);
    assert_eq!(occupancy_at(&occ, l.target_in_odom), Occupancy::Free);
    assert_eq!(occupancy_at(&occ, r.target_in_odom), Occupancy::Free);
}

#[test]
fn side_clearance_follows_an_elongated_landmark() {
    // A counter 2 m long across the robot's view (y from -1 to 1): its side goals clear its end.
    let mut grid = label_grid(&[]);
    let f = grid.frame;
    for (i, v) in grid.data.iter_mut().enumerate() {
        let p = f.cell_centre_in_odom(vln_core::Cell { col: (i % 400) as i32, row: (i / 400) as i32 });
        if (p[0] - 3.0).abs() < 0.25 && p[1].abs() < 1.0 {
            *v = Some(vln_core::LabelScore { label: 0, score: 0.9 });
        }
    }
    let mut q = Recorder::new(grid);
    let (l, _) =
        ground(&MacroAction::MoveToLeft { landmark: "counter".into(), near: None }, FROM_WEST, &mut q, false);
    assert!(l.target_in_odom[1] >= 1.0 + 0.5 - 0.06, "{l:?}");
}

#[test]
fn front_is_between_robot_and_landmark_and_back_is_beyond_it() {
    let mut q = chair_map();
    let front = MacroAction::MoveToFront { landmark: chair("chair"), near: None };
    let back = MacroAction::MoveToBack { landmark: chair("chair"), near: None };
    let (f, _) = ground(&front, FROM_WEST, &mut q, true);
    let (b, _) = ground(&back, FROM_WEST, &mut q, true);
    assert!(f.target_in_odom[0] > 0.0 && f.target_in_odom[0] < 2.75, "{f:?}");
    assert!((f.target_in_odom[0] - (2.75 - 0.75)).abs() < 0.06);
    assert!(b.target_in_odom[0] > 3.25, "{b:?}");
    assert!(f.target_in_odom[1].abs() < 0.06 && b.target_in_odom[1].abs() < 0.06);
    // Seen from the east, front and back swap sides.
    let (f2, _) = ground(&front, FROM_EAST, &mut q, true);
    let (b2, _) = ground(&back, FROM_EAST, &mut q, true);
    assert!(f2.target_in_odom[0] > 3.25 && f2.target_in_odom[0] < 6.0, "{f2:?}");
    assert!(b2.target_in_odom[0] < 2.75, "{b2:?}");
    // Both are ahead of / behind the landmark along the line of sight: phi about 0 either way.
    assert!(f2.polar_from(FROM_EAST).phi_rad.abs() < 0.03);
    assert!(b2.polar_from(FROM_EAST).phi_rad.abs() < 0.03);
}

#[test]
fn face_turns_towards_the_landmark_both_ways() {
    let mut q = Recorder::new(label_grid(&[blob(0, [0.0, 3.0], 0.25)]));
    let face = MacroAction::Face { landmark: "chair".into(), near: None };
    let (g, _) = ground(&face, FROM_WEST, &mut q, false);
    assert!((g.heading_rad.unwrap() - FRAC_PI_2).abs() < 0.02, "{g:?}");
    assert_eq!(g.target_in_odom, [0.0, 0.0]);
    let p = g.polar_from(FROM_WEST);
    assert!(p.rho_m < 1e-9 && (p.phi_rad - FRAC_PI_2).abs() < 0.02, "{p:?}");

    let mut q = Recorder::new(label_grid(&[blob(0, [0.0, -3.0], 0.25)]));
    let (g, _) = ground(&face, FROM_WEST, &mut q, false);
    assert!((g.heading_rad.unwrap() + FRAC_PI_2).abs() < 0.02);
    assert!((g.polar_from(FROM_WEST).phi_rad + FRAC_PI_2).abs() < 0.02);
}

#[test]
fn in_between_uses_the_two_closest_clusters() {
    // chair (label 0) at (3, 1) and far away at (-6, 6); box (label 1) at (3, -1) and at (8, 8).
    let grid = label_grid(&[
        blob(0, [3.0, 1.0], 0.25),
        blob(0, [-6.0, 6.0], 0.25),
        blob(1, [3.0, -1.0], 0.25),
        blob(1, [8.0, 8.0], 0.25),
    ]);
    let mut q = Recorder::new(grid);
    let action = MacroAction::MoveInBetween { landmark: "chair".into(), landmark2: "box".into() };
    let (g, fixes) = ground(&action, FROM_WEST, &mut q, false);
    assert!((g.target_in_odom[0] - 3.0).abs() < 0.06 && g.target_in_odom[1].abs() < 0.06, "{g:?}");
    assert_eq!(fixes.len(), 2);
    assert_eq!(fixes[0].clusters.len(), 2);
    assert_eq!(fixes[1].clusters.len(), 2);
    assert_eq!(&q.asked[0][..2], ["chair", "box"]);
}

#[test]
fn goals_inside_obstacles_move_to_the_nearest_free_cell() {
    // A table sits exactly between the chair and the box.
    let blobs = [blob(0, [3.0, 1.0], 0.25), blob(1, [3.0, -1.0], 0.25)];
    let mut q = Recorder::new(label_grid(&blobs));
    let occ = occupancy(&[blobs[0], blobs[1], blob(9, [3.0, 0.0], 0.4)]);
    let action = MacroAction::MoveInBetween { landmark: "chair".into(), landmark2: "box".into() };
    let Grounding::Goal { goal, .. } =
        localizer().ground(&action, FROM_WEST, Some(&occ), &[], &mut q).unwrap()
    else {
        panic!("no goal")
    };
    assert_ne!(goal.snap, Snap::Kept);
    assert_eq!(occupancy_at(&occ, goal.target_in_odom), Occupancy::Free);
    // The nearest free cell with clearance: just off the table's side, not somewhere far.
    let d = (goal.target_in_odom[0] - 3.0).hypot(goal.target_in_odom[1]);
    assert!(d > 0.4 && d < 0.75, "{goal:?} at {d}");

    // move_to_back against a wall right behind the chair: pulled out of the wall.
    let mut q = chair_map();
    let occ = occupancy(&[blob(0, [3.0, 0.0], 0.25), blob(9, [4.0, 0.0], 0.3)]);
    let back = MacroAction::MoveToBack { landmark: "chair".into(), near: None };
    let Grounding::Goal { goal, .. } = localizer().ground(&back, FROM_WEST, Some(&occ), &[], &mut q).unwrap()
    else {
        panic!("no goal")
    };
    assert_ne!(goal.snap, Snap::Kept);
    assert_eq!(occupancy_at(&occ, goal.target_in_odom), Occupancy::Free);
}

#[test]
fn of_two_chairs_the_one_in_front_is_chosen() {
    // One chair behind the robot at 1.5 m, one in front at 3.2 m, slightly left.
    let mut q = Recorder::new(label_grid(&[blob(0, [-1.5, 0.0], 0.25), blob(0, [3.0, 1.0], 0.25)]));
    let (goal, fixes) =
        ground(&MacroAction::MoveTo { landmark: "chair".into(), near: None }, FROM_WEST, &mut q, false);
    let chosen = fixes[0].chosen_cluster().unwrap();
    assert_eq!(fixes[0].clusters.len(), 2);
    assert_eq!(fixes[0].reason, ChoiceReason::InFront);
    assert!((chosen.centre_in_odom[0] - 3.0).abs() < 0.05, "{chosen:?}");
    assert!(goal.target_in_odom[0] > 2.0);
    // Turned around, the other one is in front.
    let turned = Pose2::new(0.0, 0.0, PI);
    let (_, fixes) =
        ground(&MacroAction::MoveTo { landmark: "chair".into(), near: None }, turned, &mut q, false);
    assert!((fixes[0].chosen_cluster().unwrap().centre_in_odom[0] + 1.5).abs() < 0.05);
    // Facing +y, neither is within +-45 deg: the nearest overall.
    let sideways = Pose2::new(0.0, 0.0, FRAC_PI_2 + 0.3);
    let (_, fixes) =
        ground(&MacroAction::MoveTo { landmark: "chair".into(), near: None }, sideways, &mut q, false);
    assert_eq!(fixes[0].reason, ChoiceReason::NearestOverall);
    assert!((fixes[0].chosen_cluster().unwrap().centre_in_odom[0] + 1.5).abs() < 0.05);
}

#[test]
fn the_chair_near_the_table_is_the_one_next_to_a_table_and_a_missing_table_is_not_found() {
    // Label 0 is the landmark (chair), label 1 its reference (table): one chair in front at
    // 3 m, the other behind the robot beside the only table.
    let chairs_and_table =
        label_grid(&[blob(0, [3.0, 0.5], 0.25), blob(0, [-2.0, 0.0], 0.25), blob(1, [-2.8, 0.0], 0.35)]);
    let mut q = Recorder::new(chairs_and_table);
    let near = MacroAction::MoveToLeft { landmark: "chair".into(), near: Some("table".into()) };
    let (goal, fixes) = ground(&near, FROM_WEST, &mut q, false);
    assert_eq!(q.asked[0][..2], ["chair".to_owned(), "table".to_owned()]);
    assert_eq!(fixes[0].reason, ChoiceReason::NearReference);
    let chosen = fixes[0].chosen_cluster().unwrap();
    assert!((chosen.centre_in_odom[0] + 2.0).abs() < 0.05, "{chosen:?}");
    // The reference is reported too (rviz shows it), and the goal is beside the chosen chair.
    assert_eq!(fixes[1].landmark, "table");
    assert!((fixes[1].chosen_cluster().unwrap().centre_in_odom[0] + 2.8).abs() < 0.06);
    assert!((goal.target_in_odom[0] + 2.0).abs() < 1.0 && goal.target_in_odom[0] < 0.0, "{goal:?}");
    // Without the qualifier, the chair in front.
    let (_, fixes) =
        ground(&MacroAction::MoveToLeft { landmark: "chair".into(), near: None }, FROM_WEST, &mut q, false);
    assert!((fixes[0].chosen_cluster().unwrap().centre_in_odom[0] - 3.0).abs() < 0.05);
    // No table on the map: not found, with the reference named, never the chair in front.
    let mut q = Recorder::new(label_grid(&[blob(0, [3.0, 0.5], 0.25), blob(0, [-2.0, 0.0], 0.25)]));
    match localizer().ground(&near, FROM_WEST, None, &[], &mut q).unwrap() {
        Grounding::NotFound { missing, .. } => assert_eq!(missing, vec!["table".to_owned()]),
        other => panic!("expected not found, got {other:?}"),
    }
}

#[test]
fn an_absent_label_is_not_found_not_a_wrong_waypoint() {
    let mut q = Recorder::new(label_grid(&[blob(1, [3.0, 0.0], 0.25)]));
    let out = localizer().ground(
        &MacroAction::MoveTo { landmark: "unicorn".into(), near: None },
        FROM_WEST,
        None,
        &[],
        &mut q,
    );
    assert_eq!(out.unwrap(), Grounding::NotFound { missing: vec!["unicorn".into()], why: vec![] });
    // One of two missing is named.
    let action = MacroAction::MoveInBetween { landmark: "unicorn".into(), landmark2: "box".into() };
    let out = localizer().ground(&action, FROM_WEST, None, &[], &mut q).unwrap();
    assert_eq!(out, Grounding::NotFound { missing: vec!["unicorn".into()], why: vec![] });
}

#[test]
fn dbscan_drops_small_clusters_and_reports_centre_extent_and_size() {
    // A 0.5 m blob (10 x 10 cells; centred on a cell corner) and a 0.15 m speck (3 x 3 = 9 < 20).
    let grid = label_grid(&[blob(0, [2.025, 2.025], 0.25), blob(0, [-2.0, -2.0], 0.075)]);
    let cfg = LocalizerConfig::default();
    let clusters = vln_localizer::find_clusters(&grid, 0, &cfg.clustering).unwrap();
    assert_eq!(clusters.len(), 1, "{clusters:?}");
    let c = &clusters[0];
    assert_eq!(c.size_cells, 100);
    assert!((c.centre_in_odom[0] - 2.025).abs() < 1e-6 && (c.centre_in_odom[1] - 2.025).abs() < 1e-6);
    assert_eq!(c.bbox_max.col - c.bbox_min.col + 1, 10);
    assert_eq!(c.bbox_max.row - c.bbox_min.row + 1, 10);
    assert!((c.radius_m - 0.25 * 2f64.sqrt()).abs() < 0.05, "{}", c.radius_m);
    assert!((c.extent_along([1.0, 0.0]) - 0.25).abs() < 0.03);
    // With a lower threshold the speck is a cluster too.
    let mut small = cfg.clustering.clone();
    small.min_cluster_cells = 5;
    assert_eq!(vln_localizer::find_clusters(&grid, 0, &small).unwrap().len(), 2);
    // Cells below the score threshold do not count.
    let mut strict = cfg.clustering.clone();
    strict.min_score = 0.95;
    assert!(vln_localizer::find_clusters(&grid, 0, &strict).unwrap().is_empty());
}

#[test]
fn where_is_lists_every_cluster_nearest_first() {
    let mut q = Recorder::new(label_grid(&[
        blob(0, [5.0, 0.0], 0.25),
        blob(0, [1.0, 1.0], 0.25),
        blob(0, [-3.0, 0.0], 0.25),
    ]));
    let clusters = localizer().where_is("chair", FROM_WEST, &mut q).unwrap();
    assert_eq!(clusters.len(), 3);
    let d: Vec<f64> = clusters.iter().map(|c| c.distance_from(FROM_WEST)).collect();
    assert!(d.windows(2).all(|w| w[0] <= w[1]), "{d:?}");
    assert!((d[0] - 2f64.sqrt()).abs() < 0.05);
    assert!(localizer().where_is("  ", FROM_WEST, &mut q).is_err());
}

#[test]
fn a_malformed_answer_is_an_error_not_a_panic() {
    let mut grid = label_grid(&[]);
    grid.data.truncate(10);
    let mut q = Recorder::new(grid);
    let err = localizer().ground(
        &MacroAction::MoveTo { landmark: "chair".into(), near: None },
        FROM_WEST,
        None,
        &[],
        &mut q,
    );
    assert!(matches!(err, Err(vln_localizer::LocalizerError::MalformedGrid(_))), "{err:?}");
}

#[test]
fn pure_motions_are_geometry_from_the_pose() {
    let mut q = chair_map();
    let pose = Pose2::new(1.0, 2.0, FRAC_PI_2);
    let (g, _) = ground(&MacroAction::MoveForward { dist: 0.5 }, pose, &mut q, false);
    assert!((g.target_in_odom[0] - 1.0).abs() < 1e-9 && (g.target_in_odom[1] - 2.5).abs() < 1e-9);
    let (g, _) = ground(&MacroAction::TurnLeft { angle: 90.0 }, pose, &mut q, false);
    assert!((g.heading_rad.unwrap() - PI).abs() < 1e-9);
    assert!((g.polar_from(pose).phi_rad - FRAC_PI_2).abs() < 1e-9);
    let (g, _) = ground(&MacroAction::TurnRight { angle: 90.0 }, pose, &mut q, false);
    assert!(g.heading_rad.unwrap().abs() < 1e-9);
    assert!((g.polar_from(pose).phi_rad + FRAC_PI_2).abs() < 1e-9);
    assert!(q.asked.is_empty(), "pure motions must not query the map");
    let err = localizer().ground(&MacroAction::MoveForward { dist: f64::NAN }, pose, None, &[], &mut q);
    assert!(err.is_err());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn landmark_goals_never_land_in_obstacles(
        cx in -6.0..6.0f64, cy in -6.0..6.0f64, half in 0.2..0.8f64,
        ox in -1.0..1.0f64, oy in -1.0..1.0f64, ohalf in 0.1..1.0f64,
        yaw in -3.1..3.1f64, which in 0usize..5,
    ) {
        prop_assume!(cx.hypot(cy) > 2.0);
        let lm = blob(0, [cx, cy], half);
        let mut q = Recorder::new(label_grid(&[lm]));
        let occ = occupancy(&[lm, blob(9, [cx + ox * 1.5, cy + oy * 1.5], ohalf)]);
        let name = "chair".to_string();
        let action = match which {
            0 => MacroAction::MoveTo { landmark: name, near: None },
            1 => MacroAction::MoveToLeft { landmark: name, near: None },
            2 => MacroAction::MoveToRight { landmark: name, near: None },
            3 => MacroAction::MoveToFront { landmark: name, near: None },
            _ => MacroAction::MoveToBack { landmark: name, near: None },
        };
        let pose = Pose2::new(0.0, 0.0, yaw);
        let out = localizer().ground(&action, pose, Some(&occ), &[], &mut q).unwrap();
        let Grounding::Goal { goal, .. } = out else { panic!("landmark on the map must be found") };
        prop_assert_eq!(occupancy_at(&occ, goal.target_in_odom), Occupancy::Free);
    }
}

#[test]
fn in_between_two_of_the_same_label_pairs_distinct_instances() {
    let mut q = Recorder::new(label_grid(&[
        blob(0, [3.0, 1.0], 0.25),
        blob(0, [3.0, -1.0], 0.25),
        blob(0, [9.0, 9.0], 0.25),
    ]));
    let action = MacroAction::MoveInBetween { landmark: "chair".into(), landmark2: "chair".into() };
    let (g, _) = ground(&action, FROM_WEST, &mut q, false);
    assert!((g.target_in_odom[0] - 3.0).abs() < 0.06 && g.target_in_odom[1].abs() < 0.06, "{g:?}");
    // Only one chair: "between the chairs" cannot be grounded.
    let mut q = Recorder::new(label_grid(&[blob(0, [3.0, 1.0], 0.25)]));
    let out = localizer().ground(&action, FROM_WEST, None, &[], &mut q).unwrap();
    assert_eq!(out, Grounding::NotFound { missing: vec!["chair".into()], why: vec![] });
}
