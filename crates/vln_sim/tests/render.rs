//! The renderer against the world's geometry: depth of a wall at a known distance, noise growing
//! with distance squared, labels of the object in view, and back-projection landing on surfaces.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use nalgebra::{Isometry3, Point3};
use vln_core::{CameraMount, Intrinsics, Pose2, Stamp};
use vln_sim::{
    world_from_camera, Frame, Shape, SimConfig, Simulator, World, FIRST_OBJECT_ID, LABEL_FLOOR, LABEL_NONE,
    LABEL_WALL,
};

fn lab() -> World {
    World::from_path(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml")).unwrap()
}

fn empty_room() -> World {
    World::from_yaml_str(
        "name: empty\nsize: [6.0, 4.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\nwall_colour: [225, 225, 220]\n",
    )
    .unwrap()
}

fn level_camera(config: &mut SimConfig) {
    config.camera.mount = CameraMount { height_m: 0.53, forward_m: 0.0, tilt_deg: 0.0 };
}

/// Depth values (metres) of the valid pixels in a window around the image centre.
fn centre_depths_m(frame: &Frame, half: u32) -> Vec<f64> {
    let (cx, cy) = (frame.depth_mm.width() / 2, frame.depth_mm.height() / 2);
    let mut out = Vec::new();
    for v in cy - half..cy + half {
        for u in cx - half..cx + half {
            let d = frame.depth_mm.get_pixel(u, v)[0];
            if d > 0 {
                out.push(f64::from(d) / 1000.0);
            }
        }
    }
    out
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

#[test]
fn lab_renders_floor_walls_objects_with_shading() {
    let mut sim =
        Simulator::new(lab(), SimConfig::default(), Pose2::new(4.0, 3.0, 0.0), Stamp::from_secs_f64(5.0))
            .unwrap();
    let frame = sim.render_robot_view();
    assert_eq!((frame.rgb.width(), frame.rgb.height()), (640, 480));
    assert_eq!(frame.stamp, Stamp::from_secs_f64(5.0));
    let mut counts = std::collections::HashMap::new();
    for p in frame.labels.pixels() {
        *counts.entry(p[0]).or_insert(0usize) += 1;
    }
    assert!(counts.get(&LABEL_FLOOR).copied().unwrap_or(0) > 10_000, "{counts:?}");
    assert!(counts.get(&LABEL_WALL).copied().unwrap_or(0) > 5_000, "{counts:?}");
    let green = World::object_id(lab().find_object("green chair").unwrap().0);
    assert!(counts.get(&green).copied().unwrap_or(0) > 1_000, "green chair not in view: {counts:?}");
    // Shading: the floor is not one flat colour.
    let mut floor_colours = std::collections::HashSet::new();
    for (p, l) in frame.rgb.pixels().zip(frame.labels.pixels()) {
        if l[0] == LABEL_FLOOR {
            floor_colours.insert(p.0);
        }
    }
    assert!(floor_colours.len() > 20, "only {} floor colours", floor_colours.len());
    // Most pixels have a return.
    let valid = frame.depth_mm.pixels().filter(|p| p[0] > 0).count();
    assert!(valid > 640 * 480 * 9 / 10, "{valid} valid depth pixels");
}

#[test]
fn wall_at_known_distance_reads_that_distance_within_noise() {
    let mut config = SimConfig::default();
    level_camera(&mut config);
    // The camera 4.0 m from the east wall (x = 6), looking straight at it: every wall pixel of a
    // level camera has optical depth 4.0 m.
    let mut sim =
        Simulator::new(empty_room(), config.clone(), Pose2::new(2.0, 2.0, 0.0), Stamp::default()).unwrap();
    let noisy = sim.render_robot_view();
    let depths = centre_depths_m(&noisy, 50);
    assert!(depths.len() > 9_000, "{} valid", depths.len());
    let (mean, std) = mean_std(&depths);
    let sigma = config.depth_noise.sigma_at_1m_m * 16.0;
    assert!((mean - 4.0).abs() < 4.0 * sigma / (depths.len() as f64).sqrt() + 1e-3, "mean {mean}");
    assert!((std / sigma - 1.0).abs() < 0.1, "std {std} vs {sigma}");

    // Noise grows with the square of the distance: at 2 m it is a quarter.
    let mut near =
        Simulator::new(empty_room(), config.clone(), Pose2::new(4.0, 2.0, 0.0), Stamp::default()).unwrap();
    let (mean2, std2) = mean_std(&centre_depths_m(&near.render_robot_view(), 50));
    assert!((mean2 - 2.0).abs() < 2e-3, "{mean2}");
    assert!((std / std2 - 4.0).abs() < 0.5, "noise ratio {}", std / std2);

    // Without noise the value is exact to the millimetre.
    let clean = sim.render_clean(&sim.world_from_camera());
    for d in centre_depths_m(&clean, 50) {
        assert_eq!((d * 1000.0).round(), 4000.0);
    }
}

#[test]
fn beyond_range_and_edges_have_no_return() {
    let mut config = SimConfig::default();
    level_camera(&mut config);
    config.camera.max_range_m = 3.0;
    let mut sim = Simulator::new(empty_room(), config, Pose2::new(2.0, 2.0, 0.0), Stamp::default()).unwrap();
    let frame = sim.render_robot_view();
    assert!(centre_depths_m(&frame, 50).is_empty(), "wall at 4 m beyond a 3 m range must read 0");

    // Edges: in the lab, pixels next to a depth jump lose their return far more often than others.
    let mut sim =
        Simulator::new(lab(), SimConfig::default(), Pose2::new(4.0, 3.0, 0.0), Stamp::default()).unwrap();
    let noisy = sim.render_robot_view();
    let clean = sim.render_clean(&sim.world_from_camera());
    let (w, h) = (clean.depth_mm.width(), clean.depth_mm.height());
    let (mut edge, mut edge_lost, mut flat, mut flat_lost) = (0usize, 0usize, 0usize, 0usize);
    for v in 1..h - 1 {
        for u in 1..w - 1 {
            let z = f64::from(clean.depth_mm.get_pixel(u, v)[0]);
            if z == 0.0 {
                continue;
            }
            let jump = [(u - 1, v), (u + 1, v), (u, v - 1), (u, v + 1)]
                .iter()
                .any(|&(a, b)| (f64::from(clean.depth_mm.get_pixel(a, b)[0]) - z).abs() > 0.05 * z);
            let lost = noisy.depth_mm.get_pixel(u, v)[0] == 0;
            if jump {
                edge += 1;
                edge_lost += usize::from(lost);
            } else {
                flat += 1;
                flat_lost += usize::from(lost);
            }
        }
    }
    let edge_rate = edge_lost as f64 / edge as f64;
    let flat_rate = flat_lost as f64 / flat as f64;
    assert!(edge > 500, "{edge} edge pixels");
    assert!(edge_rate > 0.5 && flat_rate < 0.01, "edge {edge_rate} flat {flat_rate}");
}

/// Distance from point p to the segment a-b.
fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let t =
        (((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
    (p[0] - a[0] - t * ab[0]).hypot(p[1] - a[1] - t * ab[1])
}

/// Yaw of a base at `from` that looks at `target`.
fn yaw_towards(from: [f64; 2], target: [f64; 2]) -> f64 {
    (target[1] - from[1]).atan2(target[0] - from[0])
}

#[test]
fn label_image_matches_the_scene() {
    let world = lab();
    let sim =
        Simulator::new(world.clone(), SimConfig::noise_free(), Pose2::new(4.0, 3.0, 0.0), Stamp::default())
            .unwrap();
    // A level camera sees tall objects (whiteboard, door) from close by too.
    let mount = CameraMount { tilt_deg: 0.0, ..sim.config().camera.mount };
    let k = sim.config().camera.intrinsics;
    let mut checked = 0;
    for (i, object) in world.objects.iter().enumerate() {
        // Stand in front of the object with a clear line of sight (checked on the footprints,
        // not with the renderer): the first free direction, starting with the room's centre.
        let reach = |o: &vln_sim::Object| match o.shape {
            Shape::Box { size_m, .. } => size_m[0].hypot(size_m[1]) / 2.0,
            Shape::Cylinder { radius_m, .. } => radius_m,
        };
        let towards_centre = (3.0 - object.centre_m[1]).atan2(4.0 - object.centre_m[0]);
        let dist = 0.9 + reach(object);
        let base = (0..24)
            .map(|k| {
                towards_centre
                    + f64::from((k + 1) / 2) * if k % 2 == 0 { 1.0 } else { -1.0 } * 15f64.to_radians()
            })
            .map(|a| [object.centre_m[0] + dist * a.cos(), object.centre_m[1] + dist * a.sin()])
            .find(|b| {
                sim.clearance_m(b[0], b[1]) > 0.0
                    && world.objects.iter().enumerate().filter(|(j, _)| *j != i).all(|(_, other)| {
                        segment_distance(other.centre_m, *b, object.centre_m) > reach(other) + 0.05
                    })
            })
            .unwrap_or_else(|| panic!("no view of {}", object.label));
        let pose = Pose2::new(base[0], base[1], yaw_towards(base, object.centre_m));
        let camera = world_from_camera(pose, &mount);
        let frame = sim.render_clean(&camera);
        // Project the object's centre, at the height nearest the camera's, into the image.
        let z = mount.height_m.clamp(object.elevation_m + 0.05, object.top_m() - 0.05);
        let mid = Point3::new(object.centre_m[0], object.centre_m[1], z);
        let p = camera.inverse() * mid;
        let [u, v] = k.project([p.x, p.y, p.z]).unwrap();
        assert!(
            (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
            "{} projects to ({u}, {v})",
            object.label
        );
        let label = frame.labels.get_pixel(u.round() as u32, v.round() as u32)[0];
        assert_eq!(label, World::object_id(i), "{} at pixel ({u:.0}, {v:.0})", object.label);
        checked += 1;
    }
    assert_eq!(checked, world.objects.len(), "objects out of reach");

    // The green chair straight ahead of the robot fills the image centre.
    let (gi, green) = world.find_object("green chair").unwrap();
    let base = [green.centre_m[0] - 1.2, green.centre_m[1]];
    let camera =
        world_from_camera(Pose2::new(base[0], base[1], 0.0), &CameraMount { tilt_deg: 0.0, ..mount });
    let frame = sim.render_clean(&camera);
    assert_eq!(frame.labels.get_pixel(320, 240)[0], World::object_id(gi));
    assert_eq!(frame.labels.get_pixel(0, 479)[0], LABEL_FLOOR);
    assert_ne!(frame.labels.get_pixel(0, 0)[0], LABEL_NONE);
}

/// Distance from a world point to the surface that its label says it lies on, metres.
fn surface_distance_m(world: &World, label: u16, p: [f64; 3]) -> f64 {
    let box_sdf = |centre: [f64; 2], z0: f64, size: [f64; 3], yaw: f64| {
        let (s, c) = yaw.sin_cos();
        let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
        let q = [
            (c * dx + s * dy).abs() - size[0] / 2.0,
            (-s * dx + c * dy).abs() - size[1] / 2.0,
            (p[2] - (z0 + size[2] / 2.0)).abs() - size[2] / 2.0,
        ];
        let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
        outside + q[0].max(q[1]).max(q[2]).min(0.0)
    };
    match label {
        LABEL_FLOOR => p[2].abs(),
        LABEL_WALL => {
            let [sx, sy] = world.size_m;
            let mut d = p[0].abs().min(p[1].abs()).min((sx - p[0]).abs()).min((sy - p[1]).abs());
            for wall in &world.walls {
                let (centre, size, yaw) = wall.as_box(world.wall_height_m);
                d = d.min(box_sdf(centre, 0.0, size, yaw).abs());
            }
            d
        }
        id => {
            let o = &world.objects[usize::from(id - FIRST_OBJECT_ID)];
            match o.shape {
                Shape::Box { size_m, yaw_rad } => box_sdf(o.centre_m, o.elevation_m, size_m, yaw_rad).abs(),
                Shape::Cylinder { radius_m, height_m } => {
                    let r = (p[0] - o.centre_m[0]).hypot(p[1] - o.centre_m[1]) - radius_m;
                    let z = (p[2] - (o.elevation_m + height_m / 2.0)).abs() - height_m / 2.0;
                    (r.max(0.0).hypot(z.max(0.0)) + r.max(z).min(0.0)).abs()
                }
            }
        }
    }
}

/// Mean distance of back-projected depth pixels (every 4th) from their labelled surface.
fn mean_back_projection_error_m(
    world: &World,
    frame: &Frame,
    k: &Intrinsics,
    camera: &Isometry3<f64>,
) -> (f64, usize) {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in (0..frame.depth_mm.height()).step_by(4) {
        for u in (0..frame.depth_mm.width()).step_by(4) {
            let d = frame.depth_mm.get_pixel(u, v)[0];
            if d == 0 {
                continue;
            }
            let p = k.back_project(f64::from(u), f64::from(v), f64::from(d) / 1000.0);
            let q = camera * Point3::from(p);
            sum += surface_distance_m(world, frame.labels.get_pixel(u, v)[0], [q.x, q.y, q.z]);
            n += 1;
        }
    }
    (sum / n as f64, n)
}

#[test]
fn back_projection_lands_on_the_surfaces() {
    let world = lab();
    let sim =
        Simulator::new(world.clone(), SimConfig::noise_free(), Pose2::new(4.0, 3.0, 0.0), Stamp::default())
            .unwrap();
    let k = sim.config().camera.intrinsics;
    let mount = sim.config().camera.mount;
    let mut worst = 0.0f64;
    for pose in [
        Pose2::new(4.0, 3.0, 0.0),
        Pose2::new(2.5, 2.5, 2.0),
        Pose2::new(6.0, 2.5, -1.2),
        Pose2::new(3.0, 3.5, 3.0),
    ] {
        let camera = world_from_camera(pose, &mount);
        let frame = sim.render_clean(&camera);
        let (err, n) = mean_back_projection_error_m(&world, &frame, &k, &camera);
        assert!(n > 10_000, "{n} points");
        assert!(err < 0.02, "mean error {err} m at {pose:?}");
        worst = worst.max(err);
        // The check can fail: wrong intrinsics put the points off the surfaces.
        let wrong = Intrinsics { fx: k.fx * 1.1, fy: k.fy * 1.1, ..k };
        let (bad, _) = mean_back_projection_error_m(&world, &frame, &wrong, &camera);
        assert!(bad > 0.02, "wrong intrinsics gave only {bad} m");
    }
    println!("back-projection mean error (worst of 4 views): {:.3} mm", worst * 1000.0);
}
