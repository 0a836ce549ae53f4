//! The matcher on the simulator's lab with the D435's depth noise: the map is made by the mapper
//! from a turn on the spot at the true poses, then the robot stands elsewhere with a drifted
//! odometry prior; the scan of its rendered depth must bring the pose back. The depth is the
//! simulator's (noise growing with z^2, dropouts), projected through the tilted camera.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use vln_core::{Cell, GridWindow, Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, MapperConfig, VlMap};
use vln_scanmatch::{scan_from_depth, LikelihoodField, ScanMatchConfig, ScanMatcher};
use vln_sim::{world_from_camera, SimConfig, Simulator, World};

fn lab() -> World {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml");
    World::from_path(&root).unwrap()
}

fn depth_m(frame: &vln_sim::Frame) -> Vec<f32> {
    frame.depth_mm.as_raw().iter().map(|&mm| f32::from(mm) * 1e-3).collect()
}

/// The mapper's obstacle points per cell over the cells it has.
fn hits(map: &VlMap) -> GridWindow<Option<u32>> {
    let records = map.records();
    let (c0, c1) =
        records.iter().fold((i32::MAX, i32::MIN), |(a, b), r| (a.min(r.cell.col), b.max(r.cell.col)));
    let (r0, r1) =
        records.iter().fold((i32::MAX, i32::MIN), |(a, b), r| (a.min(r.cell.row), b.max(r.cell.row)));
    let origin = Cell { col: c0, row: r0 };
    let mut window =
        GridWindow::filled(map.frame(), origin, (c1 - c0 + 1) as u32, (r1 - r0 + 1) as u32, None);
    for r in records {
        *window.get_mut(r.cell).unwrap() = Some(r.obstacle_points);
    }
    window
}

#[test]
fn drifted_priors_in_the_lab_are_brought_back_within_3_cm_and_1_deg() {
    let config = SimConfig::default();
    let mount = config.camera.mount;
    let start = Pose2::new(4.0, 3.0, 0.0);
    let mut sim = Simulator::new(lab(), config, start, Stamp::from_secs_f64(100.0)).unwrap();
    // The map's hits from the same unfiltered depth the scans below are cut from (the corrector
    // cuts its scans from raw depth too; docs/vln_mapper.md, Pose correction, says what the
    // mapper's depth filter does to it).
    let mut map = VlMap::new(MapperConfig {
        depth_filter_radius_px: 0,
        drop_depth_edges: false,
        ..MapperConfig::default()
    })
    .unwrap();
    // The map: a full turn at the start in 15 deg steps, integrated at the true poses (the world
    // frame is the map's frame here).
    for k in 0..24 {
        let pose = Pose2::new(start.x_m, start.y_m, f64::from(k) * 15f64.to_radians());
        let frame = sim.render(&world_from_camera(pose, &mount));
        let depth = depth_m(&frame);
        let depth_frame =
            DepthFrame::with_mount(frame.stamp, DepthImage::F32M(&depth), frame.intrinsics, &mount, pose);
        map.integrate_depth(&depth_frame).unwrap();
    }
    let field = LikelihoodField::from_hits(&hits(&map), 0.05);
    // Headings 4-15 deg off: wheel-only odometry, no gyro to trust.
    let config = ScanMatchConfig { rotation_weight: 0.0, ..ScanMatchConfig::default() };
    let matcher = ScanMatcher::new(config.clone()).unwrap();

    let mut worst = (0.0f64, 0.0f64);
    let mut matched = 0;
    // Places a few decimetres from the start, each with a different drift of the prior.
    let places = [
        (Pose2::new(4.3, 3.0, 0.2), (0.07, -0.05, 6.0)),
        (Pose2::new(4.0, 3.3, 1.7), (-0.06, 0.08, -9.0)),
        (Pose2::new(3.7, 2.8, 3.0), (0.05, 0.05, 12.0)),
        (Pose2::new(4.2, 2.7, -1.4), (-0.08, -0.03, -4.0)),
        (Pose2::new(4.5, 3.2, 0.8), (0.0, 0.09, 15.0)),
        (Pose2::new(4.3, 3.0, 0.2), (0.0, 0.0, 0.0)),
        (Pose2::new(4.0, 3.3, 1.7), (0.0, 0.0, 0.0)),
        (Pose2::new(3.7, 2.8, 3.0), (0.0, 0.0, 0.0)),
        (Pose2::new(4.2, 2.7, -1.4), (0.0, 0.0, 0.0)),
        (Pose2::new(4.5, 3.2, 0.8), (0.0, 0.0, 0.0)),
    ];
    for (truth, (dx, dy, dyaw_deg)) in places {
        let frame = sim.render(&world_from_camera(truth, &mount));
        let depth = depth_m(&frame);
        let base_from_camera = mount.base_from_camera();
        let scan = scan_from_depth(
            depth.len(),
            |i| f64::from(depth[i]),
            &frame.intrinsics,
            &base_from_camera,
            &config,
        )
        .unwrap();
        let prior = Pose2::new(truth.x_m + dx, truth.y_m + dy, truth.yaw_rad + f64::to_radians(dyaw_deg));
        match matcher.match_scan(&field, &scan, prior) {
            Ok(m) => {
                let error_m = m.map_from_base.distance_to(truth);
                let error_deg =
                    vln_core::wrap_angle(m.map_from_base.yaw_rad - truth.yaw_rad).to_degrees().abs();
                println!(
                    "truth {truth:?}: prior {:.3} m / {dyaw_deg} deg off, match {error_m:.3} m / {error_deg:.2} deg, \
                     {} points, score {:.2} (prior {:.2}), information ratio {:.2}",
                    prior.distance_to(truth),
                    scan.points_in_base.len(),
                    m.score,
                    m.prior_score,
                    m.information_ratio
                );
                worst = (worst.0.max(error_m), worst.1.max(error_deg));
                matched += 1;
            }
            Err(r) => {
                println!("truth {truth:?}: refused: {r} ({} points)", scan.points_in_base.len());
                if dx == 0.0 && dy == 0.0 && dyaw_deg == 0.0 {
                    assert!(matches!(r, vln_scanmatch::Rejection::NoGain { .. }), "exact prior refused: {r}");
                }
            }
        }
    }
    println!("matched {matched} of {}, worst {:.3} m / {:.2} deg", places.len(), worst.0, worst.1);
    // The five drifted priors are corrected; the five exact ones are kept (no gain to be had).
    assert!(matched >= 4, "only {matched} of {} places matched", places.len());
    assert!(worst.0 < 0.03 && worst.1 < 1.0, "worst {worst:?}");
}
