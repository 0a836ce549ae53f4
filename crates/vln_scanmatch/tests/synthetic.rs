//! The matcher on rooms drawn as segments: a scan cast from the true pose (the D435's 87 deg,
//! 3.5 m), a map rasterised from the same segments, priors off by drift: the match must bring the
//! pose back, and must refuse what it cannot know (a corridor's length, a jump, an empty view).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use proptest::prelude::*;
use vln_core::{MapFrame, Occupancy, OccupancyGrid, Pose2};
use vln_scanmatch::{LikelihoodField, MotionGate, Rejection, Scan, ScanMatchConfig, ScanMatcher};

type Segment = ([f64; 2], [f64; 2]);

/// A 5 m x 4 m room with a cabinet in one corner and a box standing free.
fn room() -> Vec<Segment> {
    let mut s = vec![
        ([0.0, 0.0], [5.0, 0.0]),
        ([5.0, 0.0], [5.0, 4.0]),
        ([5.0, 4.0], [0.0, 4.0]),
        ([0.0, 4.0], [0.0, 0.0]),
    ];
    s.extend(rect([3.9, 2.9], [5.0, 4.0])); // cabinet
    s.extend(rect([3.0, 0.8], [3.6, 1.3])); // box
    s
}

fn corridor() -> Vec<Segment> {
    vec![([-10.0, -0.6], [10.0, -0.6]), ([-10.0, 0.6], [10.0, 0.6])]
}

fn rect(lo: [f64; 2], hi: [f64; 2]) -> Vec<Segment> {
    vec![(lo, [hi[0], lo[1]]), ([hi[0], lo[1]], hi), (hi, [lo[0], hi[1]]), ([lo[0], hi[1]], lo)]
}

/// Obstacle cells of a 12 m square grid whose centre is within half a cell of a segment.
fn grid_of(segments: &[Segment]) -> OccupancyGrid {
    let frame = MapFrame::new(0.05, 24.0, 24.0).unwrap();
    let origin = frame.cell_of([-6.0, 6.0]);
    let mut grid = OccupancyGrid::filled(frame, origin, 240, 240, Occupancy::Free);
    for i in 0..grid.data.len() {
        let cell = grid.cell_at(i);
        let c = frame.cell_centre_in_odom(cell);
        if segments.iter().any(|s| distance_to_segment(c, s) <= 0.025 + 1e-9) {
            grid.data[i] = Occupancy::Obstacle;
        }
    }
    grid
}

fn distance_to_segment(p: [f64; 2], (a, b): &Segment) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// The first hit of each of 120 rays over 87 deg from `pose`, within 3.5 m, in the base frame.
fn cast(segments: &[Segment], pose: Pose2) -> Scan {
    let mut points_in_base = Vec::new();
    for i in 0..120 {
        let a = (-43.5 + 87.0 * i as f64 / 119.0_f64).to_radians();
        let (dx, dy) = ((pose.yaw_rad + a).cos(), (pose.yaw_rad + a).sin());
        let mut best = f64::INFINITY;
        for (p, q) in segments {
            // pose + t d = p + s (q - p)
            let (ex, ey) = (q[0] - p[0], q[1] - p[1]);
            let den = dx * ey - dy * ex;
            if den.abs() < 1e-12 {
                continue;
            }
            let (wx, wy) = (p[0] - pose.x_m, p[1] - pose.y_m);
            let t = (wx * ey - wy * ex) / den;
            let s = (wx * dy - wy * dx) / den;
            if t > 0.0 && (0.0..=1.0).contains(&s) {
                best = best.min(t);
            }
        }
        if best <= 3.5 {
            points_in_base.push([best * a.cos(), best * a.sin()]);
        }
    }
    Scan { points_in_base }
}

/// Priors here are off in heading by up to 15 deg, as wheel-only odometry: no pull towards it.
fn matcher() -> ScanMatcher {
    ScanMatcher::new(ScanMatchConfig { rotation_weight: 0.0, ..ScanMatchConfig::default() }).unwrap()
}

fn angle_deg(a: f64, b: f64) -> f64 {
    vln_core::wrap_angle(a - b).to_degrees().abs()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Drift inside the window is taken out to a centimetre and a fraction of a degree, from any
    /// place that looks towards the room's far corner (the cabinet, the box, two walls: a view
    /// with structure; a view of one wall is the degenerate case below).
    #[test]
    fn drift_inside_the_window_is_corrected(
        dx in -0.09f64..0.09, dy in -0.09f64..0.09, dyaw_deg in -15.0f64..15.0,
        x in 1.0f64..2.5, y in 1.0f64..2.5, look_deg in -30.0f64..30.0,
    ) {
        let segments = room();
        let field = LikelihoodField::from_occupancy(&grid_of(&segments), 0.05);
        let yaw = (3.2 - y).atan2(4.5 - x) + look_deg.to_radians();
        let truth = Pose2::new(x, y, yaw);
        let scan = cast(&segments, truth);
        let prior = Pose2::new(x + dx, y + dy, truth.yaw_rad + dyaw_deg.to_radians());
        let m = match matcher().match_scan(&field, &scan, prior) {
            Ok(m) => m,
            // Kept because no pose explains the scan better: then the prior must already be good.
            Err(Rejection::NoGain { .. }) => {
                prop_assert!(prior.distance_to(truth) < 0.03 && angle_deg(prior.yaw_rad, truth.yaw_rad) < 1.5);
                return Ok(());
            }
            Err(r) => panic!("refused: {r}"),
        };
        let error_m = m.map_from_base.distance_to(truth);
        prop_assert!(error_m < 0.015, "{error_m:.3} m off (prior {:.3} m)", prior.distance_to(truth));
        prop_assert!(angle_deg(m.map_from_base.yaw_rad, truth.yaw_rad) < 0.5);
        prop_assert!(m.score > m.prior_score || error_m < 0.01);
    }
}

#[test]
fn a_corridor_seen_along_its_length_is_degenerate() {
    let segments = corridor();
    let field = LikelihoodField::from_occupancy(&grid_of(&segments), 0.05);
    let truth = Pose2::new(0.0, 0.0, 0.0);
    let scan = cast(&segments, truth);
    assert!(scan.points_in_base.len() > 40, "{}", scan.points_in_base.len());
    let prior = Pose2::new(0.06, 0.03, 0.05);
    match matcher().match_scan(&field, &scan, prior) {
        Err(Rejection::Degenerate { ratio, .. }) => assert!(ratio < 0.05),
        other => panic!("expected a degenerate view, got {other:?}"),
    }
}

#[test]
fn a_jump_beyond_the_window_is_not_taken_for_drift() {
    let segments = room();
    let field = LikelihoodField::from_occupancy(&grid_of(&segments), 0.05);
    let truth = Pose2::new(1.5, 1.5, 0.3);
    let scan = cast(&segments, truth);
    let prior = Pose2::new(1.5 + 0.35, 1.5 - 0.25, 0.3);
    let m = matcher().match_scan(&field, &scan, prior);
    // Either refused, or (never) a pose claimed as good that is far from the truth.
    if let Ok(m) = m {
        panic!(
            "a 0.43 m jump matched at {:?} ({:.2} m from the truth)",
            m,
            m.map_from_base.distance_to(truth)
        );
    }
}

#[test]
fn a_view_of_nothing_is_refused() {
    let field = LikelihoodField::from_occupancy(&grid_of(&room()), 0.05);
    let few = Scan { points_in_base: vec![[1.0, 0.0]; 5] };
    assert!(matches!(
        matcher().match_scan(&field, &few, Pose2::default()),
        Err(Rejection::TooFewPoints { points: 5, .. })
    ));
    // Points where the map has nothing: a low score, not a made-up pose.
    let lost = Scan { points_in_base: (0..60).map(|i| [1.0 + 0.01 * f64::from(i), 0.0]).collect() };
    assert!(matches!(
        matcher().match_scan(&field, &lost, Pose2::new(-4.0, -4.0, 0.0)),
        Err(Rejection::LowScore { .. })
    ));
}

#[test]
fn the_gate_lets_a_match_through_after_a_step_or_a_turn() {
    let mut gate = MotionGate::new(&ScanMatchConfig::default());
    assert!(gate.due(Pose2::new(0.0, 0.0, 0.0)));
    assert!(!gate.due(Pose2::new(0.05, 0.0, 0.0)));
    assert!(gate.due(Pose2::new(0.11, 0.0, 0.0)));
    assert!(!gate.due(Pose2::new(0.11, 0.0, 4f64.to_radians())));
    assert!(gate.due(Pose2::new(0.11, 0.0, 6f64.to_radians())));
}

#[test]
fn bad_settings_are_refused_by_name() {
    let config = ScanMatchConfig { sigma_m: 0.0, ..ScanMatchConfig::default() };
    let e = ScanMatcher::new(config).unwrap_err();
    assert!(e.to_string().contains("sigma_m"), "{e}");
    let config = ScanMatchConfig { min_height_m: 0.7, ..ScanMatchConfig::default() };
    assert!(ScanMatcher::new(config).unwrap_err().to_string().contains("max_height_m"));
}

#[test]
fn unknown_cells_are_no_evidence() {
    // A window observed only on its left half: a wall at x = 0 there, nothing known to the right.
    let frame = MapFrame::new(0.05, 4.0, 4.0).unwrap();
    let origin = frame.cell_of([-1.0, 1.0]);
    let mut hits = vln_core::GridWindow::filled(frame, origin, 40, 40, None);
    for i in 0..hits.data.len() {
        let c = frame.cell_centre_in_odom(hits.cell_at(i));
        if c[0] < 0.5 {
            hits.data[i] = Some(if c[0].abs() < 0.03 { 20 } else { 0 });
        }
    }
    let field = LikelihoodField::from_hits(&hits, 0.05);
    let (on_wall, _) = field.value_and_gradient([0.0, 0.0]).unwrap();
    assert!(on_wall > 0.9, "{on_wall}");
    let (beside, gradient) = field.value_and_gradient([0.05, 0.0]).unwrap();
    assert!(beside < on_wall && gradient[0] < 0.0, "{beside} {gradient:?}");
    assert!(field.value_and_gradient([0.8, 0.0]).is_none());
    assert_eq!(field.nearest([0.8, 0.0]), None);
    assert_eq!(field.nearest([0.3, 0.0]), Some(0.0));
    // A scan entirely on the unknown side is refused as unmapped, not scored as a bad fit.
    let scan = Scan { points_in_base: (0..60).map(|i| [0.8, -0.3 + 0.01 * f64::from(i)]).collect() };
    assert!(matches!(matcher().match_scan(&field, &scan, Pose2::default()), Err(Rejection::Unmapped { .. })));
}
