//! One pose correction on one core (scalar code: the matcher has no SIMD path, so the portable
//! figure is the only one): the lab mapped by a turn on the spot from the simulator's noisy
//! D435 depth, then a frame 0.3 m on with a prior 7 cm / 6 deg off; one call to
//! `PoseCorrector::map_from_base` = the scan from 640 x 480 depth, the likelihood field of the
//! map's hits within 4 m, the correlative search over the widest windows (0.2 m, 20 deg) and the
//! refinement. Also each part alone.

// criterion_group! generates an undocumented function; a bench may stop on a failed setup.
#![allow(missing_docs, clippy::expect_used, clippy::unwrap_used)]

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use vln_core::{Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, MapperConfig, PoseCorrectionConfig, PoseCorrector, VlMap};
use vln_scanmatch::{scan_from_depth, ScanMatchConfig, ScanMatcher};
use vln_sim::{world_from_camera, SimConfig, Simulator, World};

fn bench(c: &mut Criterion) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::from_path(&root.join("config/worlds/lab.yaml")).unwrap();
    let config = SimConfig::default();
    let mount = config.camera.mount;
    let start = Pose2::new(4.0, 3.0, 0.0);
    let mut sim = Simulator::new(world, config, start, Stamp::from_secs_f64(100.0)).unwrap();
    let mut map = VlMap::new(MapperConfig::default()).unwrap();
    for k in 0..24 {
        let pose = Pose2::new(start.x_m, start.y_m, f64::from(k) * 15f64.to_radians());
        let frame = sim.render(&world_from_camera(pose, &mount));
        let depth = DepthFrame::with_mount(
            frame.stamp,
            DepthImage::U16(frame.depth_mm.as_raw()),
            frame.intrinsics,
            &mount,
            pose,
        );
        map.integrate_depth(&depth).unwrap();
    }
    let truth = Pose2::new(4.3, 3.0, 0.2);
    let frame = sim.render(&world_from_camera(truth, &mount));
    let prior = Pose2::new(truth.x_m + 0.07, truth.y_m - 0.05, truth.yaw_rad + 6f64.to_radians());
    let depth = DepthFrame::with_mount(
        frame.stamp,
        DepthImage::U16(frame.depth_mm.as_raw()),
        frame.intrinsics,
        &mount,
        prior,
    );
    // Widest windows, no heading pull: the search's worst case.
    let matcher_config = ScanMatchConfig { rotation_weight: 0.0, ..ScanMatchConfig::default() };
    let corrector = PoseCorrector::new(&PoseCorrectionConfig {
        enabled: true,
        min_window_m: matcher_config.linear_window_m,
        min_window_deg: matcher_config.angular_window_deg,
        matcher: matcher_config.clone(),
        ..PoseCorrectionConfig::default()
    })
    .unwrap();
    let corrected = corrector.clone().map_from_base(&map, &depth);
    println!(
        "bench frame: prior {:.3} m off, corrected {:.3} m off",
        prior.distance_to(truth),
        corrected.distance_to(truth)
    );

    let mut group = c.benchmark_group("pose_correction");
    group.bench_function("one correction (scan, field, search, refinement)", |b| {
        b.iter_batched(
            || corrector.clone(),
            |mut k| black_box(k.map_from_base(&map, &depth)),
            BatchSize::SmallInput,
        )
    });
    let raw = frame.depth_mm.as_raw();
    let base_from_camera = mount.base_from_camera();
    group.bench_function("scan from 640x480 depth", |b| {
        b.iter(|| {
            scan_from_depth(
                raw.len(),
                |i| f64::from(raw[i]) * 1e-3,
                &frame.intrinsics,
                &base_from_camera,
                &matcher_config,
            )
            .unwrap()
        })
    });
    let scan = scan_from_depth(
        raw.len(),
        |i| f64::from(raw[i]) * 1e-3,
        &frame.intrinsics,
        &base_from_camera,
        &matcher_config,
    )
    .unwrap();
    let field = vln_mapper::PoseCorrector::field_around(&map, prior, 4.0, matcher_config.sigma_m);
    group.bench_function("likelihood field of 8 m x 8 m of hits", |b| {
        b.iter(|| {
            vln_mapper::PoseCorrector::field_around(&map, black_box(prior), 4.0, matcher_config.sigma_m)
        })
    });
    let matcher = ScanMatcher::new(matcher_config).unwrap();
    println!("scan of {} points", scan.points_in_base.len());
    group.bench_function("search and refinement", |b| {
        b.iter(|| matcher.match_scan(&field, &scan, black_box(prior)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
