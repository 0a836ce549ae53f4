//! The optional realism models (gyro odometry, habitat-sim's LoCoBot actuation noise, the D435's
//! correlated depth error, camera latency) and the guard that the default configuration still
//! produces, bit for bit, what it produced before they existed.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use vln_core::{CameraMount, Pose2, Stamp};
use vln_sim::{
    world_from_camera, ActuationNoiseModel, DepthNoiseConfig, DepthNoiseModel, DiscreteAction,
    HabitatController, HeadingSource, SimConfig, Simulator, World,
};

fn profiles_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/profiles")
}

/// The `sim:` section of a profile, merged over the defaults.
fn profile(name: &str) -> SimConfig {
    let text = std::fs::read_to_string(profiles_dir().join(format!("{name}.yaml"))).unwrap();
    let doc: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let config: SimConfig = serde_yaml::from_value(doc["sim"].clone()).unwrap();
    config.validate().unwrap();
    config
}

/// An empty room, `size` metres square, with a bright wall and floor.
fn empty_room(size: f64) -> World {
    World::from_yaml_str(&format!(
        "name: empty\nsize: [{size}, {size}]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\nwall_colour: [225, 225, 220]\n"
    ))
    .unwrap()
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Pearson correlation of the pairs.
fn correlation(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len() as f64;
    let (ma, mb) = (pairs.iter().map(|p| p.0).sum::<f64>() / n, pairs.iter().map(|p| p.1).sum::<f64>() / n);
    let cov: f64 = pairs.iter().map(|(a, b)| (a - ma) * (b - mb)).sum();
    let va: f64 = pairs.iter().map(|(a, _)| (a - ma) * (a - ma)).sum();
    let vb: f64 = pairs.iter().map(|(_, b)| (b - mb) * (b - mb)).sum();
    cov / (va * vb).sqrt()
}

fn lab() -> World {
    World::from_path(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml")).unwrap()
}

/// FNV-1a, 64 bit: a stable hash (std's hasher may change between releases).
fn fnv(bytes: impl IntoIterator<Item = u8>) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn pose_bits(p: Pose2) -> [u64; 3] {
    [p.x_m.to_bits(), p.y_m.to_bits(), p.yaw_rad.to_bits()]
}

/// Runs a fixed script with `config` and hashes everything it produces: true and odometry poses
/// after every motion, and the depth, colour and label images of two frames.
fn fingerprint(config: SimConfig) -> Vec<u64> {
    let mut sim =
        Simulator::new(lab(), config, Pose2::new(4.0, 3.0, 0.0), Stamp::from_secs_f64(100.0)).unwrap();
    let mut poses = Vec::new();
    let actions = [
        DiscreteAction::MoveForward,
        DiscreteAction::TurnLeft,
        DiscreteAction::MoveForward,
        DiscreteAction::TurnRight,
        DiscreteAction::TurnRight,
        DiscreteAction::MoveForward,
    ];
    for a in actions {
        let out = sim.step(a);
        poses.extend(pose_bits(out.true_pose));
        poses.extend(pose_bits(out.odom_pose));
    }
    for _ in 0..5 {
        let out = sim.apply_twist(0.2, 0.3, 0.1).unwrap();
        poses.extend(pose_bits(out.true_pose));
        poses.extend(pose_bits(out.odom_pose));
    }
    sim.advance(1.0).unwrap();
    poses.extend(pose_bits(sim.odometry().odom_from_base));
    let mut out = vec![fnv(poses.iter().flat_map(|b| b.to_le_bytes())), sim.now().nanos as u64];
    for _ in 0..2 {
        let frame = sim.render_robot_view();
        out.push(fnv(frame.depth_mm.as_raw().iter().flat_map(|d| d.to_le_bytes())));
        out.push(fnv(frame.rgb.as_raw().iter().copied()));
        out.push(fnv(frame.labels.as_raw().iter().flat_map(|d| d.to_le_bytes())));
    }
    out
}

#[test]
fn default_config_is_bit_identical_to_before_the_realism_models() {
    // Recorded on main at 181bb05, before the optional models existed: the defaults (the `ideal`
    // profile) must keep giving exactly these poses and images for a seed.
    let expected_seed0: [u64; 8] = [
        15624497006071275370,
        106240011699,
        17093518415266124166,
        16236147360475949242,
        17758350422520272977,
        13054541422701545196,
        16236147360475949242,
        17758350422520272977,
    ];
    let expected_seed11: [u64; 8] = [
        16886011664956826327,
        106191132161,
        4079027700253869305,
        14266188612624905740,
        5621535294159165590,
        7199478702209140069,
        14266188612624905740,
        5621535294159165590,
    ];
    assert_eq!(fingerprint(SimConfig::default()), expected_seed0);
    assert_eq!(fingerprint(SimConfig { seed: 11, ..SimConfig::default() }), expected_seed11);
}

/// Depth errors (metres, `None` = no return) of frames looking level at a flat wall `dist_m` away,
/// over the rows above the horizon (all wall), `frames` frames.
fn wall_errors(noise: DepthNoiseConfig, dist_m: f64, frames: usize) -> Vec<Vec<Option<f64>>> {
    let mut config = SimConfig { depth_noise: noise, seed: 5, ..SimConfig::default() };
    config.camera.mount = CameraMount { height_m: 0.53, forward_m: 0.0, tilt_deg: 0.0 };
    let mut sim = Simulator::new(
        empty_room(10.0),
        config.clone(),
        Pose2::new(10.0 - dist_m, 5.0, 0.0),
        Stamp::default(),
    )
    .unwrap();
    let camera = world_from_camera(sim.true_pose(), &config.camera.mount);
    let mut rows = Vec::new();
    for _ in 0..frames {
        let frame = sim.render(&camera);
        for v in 0..200 {
            rows.push(
                (0..640)
                    .map(|u| {
                        let mm = frame.depth_mm.get_pixel(u, v)[0];
                        (mm > 0).then(|| f64::from(mm) / 1000.0 - dist_m)
                    })
                    .collect(),
            );
        }
    }
    rows
}

fn d435() -> DepthNoiseConfig {
    DepthNoiseConfig { model: DepthNoiseModel::D435, ..DepthNoiseConfig::none() }
}

#[test]
fn d435_error_follows_intels_formula_at_1_2_3_m() {
    let noise = d435();
    // f = 320 / tan(43.5 deg) = 337.2 px: 0.08 / (337.2 * 0.05) = 4.74 mm at 1 m.
    assert!((noise.d435_error_at_1m_m() - 0.004745).abs() < 2e-6, "{}", noise.d435_error_at_1m_m());
    for dist_m in [1.0, 2.0, 3.0] {
        let errors: Vec<f64> = wall_errors(noise, dist_m, 3).into_iter().flatten().flatten().collect();
        let (mean, std) = mean_std(&errors);
        let expected = noise.d435_error_at_1m_m() * dist_m * dist_m;
        println!(
            "d435 at {dist_m} m: std {:.2} mm (formula {:.2} mm), mean {:.2} mm",
            std * 1e3,
            expected * 1e3,
            mean * 1e3
        );
        assert!((std / expected - 1.0).abs() < 0.2, "at {dist_m} m: std {std} vs {expected}");
        assert!(mean.abs() < 0.2 * expected, "at {dist_m} m: mean {mean}");
    }
}

/// Correlation of the depth errors of pixels `dx` apart in a row.
fn row_correlation(rows: &[Vec<Option<f64>>], dx: usize) -> f64 {
    let pairs: Vec<(f64, f64)> = rows
        .iter()
        .flat_map(|row| (0..row.len() - dx).filter_map(move |u| Some((row[u]?, row[u + dx]?))))
        .collect();
    correlation(&pairs)
}

#[test]
fn d435_errors_are_spatially_correlated_and_gaussian_ones_are_not() {
    let rows = wall_errors(d435(), 2.0, 1);
    let c: Vec<f64> = [1, 4, 8, 16].iter().map(|&dx| row_correlation(&rows, dx)).collect();
    println!("d435 correlation at 1, 4, 8, 16 px: {c:?}");
    assert!(c[0] > 0.5, "{c:?}");
    assert!(c[0] > c[1] && c[1] > c[2] && c[2] >= c[3] - 0.05, "{c:?}");
    assert!(c[3].abs() < 0.15, "{c:?}");
    let gaussian = DepthNoiseConfig { sigma_at_1m_m: 0.004, ..DepthNoiseConfig::none() };
    let c1 = row_correlation(&wall_errors(gaussian, 2.0, 1), 1);
    assert!(c1.abs() < 0.1, "per-pixel model correlated: {c1}");
}

#[test]
fn flying_pixels_appear_only_at_depth_edges() {
    let noise = DepthNoiseConfig { flying_pixel_prob: 0.5, ..d435() };
    let mut sim = Simulator::new(
        lab(),
        SimConfig { depth_noise: noise, ..SimConfig::default() },
        Pose2::new(4.0, 3.0, 0.0),
        Stamp::default(),
    )
    .unwrap();
    let frame = sim.render_robot_view();
    let clean = sim.render_clean(&sim.world_from_camera());
    let (w, h) = (640i64, 480i64);
    let at = |img: &vln_sim::Gray16Image, u: i64, v: i64| f64::from(img.get_pixel(u as u32, v as u32)[0]);
    let (mut at_edges, mut elsewhere) = (0, 0);
    for v in 0..h {
        for u in 0..w {
            let (z, noisy) = (at(&clean.depth_mm, u, v), at(&frame.depth_mm, u, v));
            if z == 0.0 || noisy == 0.0 {
                continue;
            }
            let sigma_mm = noise.error_std_m(z / 1000.0) * 1000.0;
            if (noisy - z).abs() <= 6.0 * sigma_mm + 3.0 {
                continue;
            }
            // The renderer's edge test on exact depths, loosened for the millimetre rounding.
            let edge = [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|(du, dv)| {
                let (un, vn) = (u + du, v + dv);
                (0..w).contains(&un) && (0..h).contains(&vn) && {
                    let zn = at(&clean.depth_mm, un, vn);
                    zn == 0.0 || (zn - z).abs() > 0.05 * z - 2.0
                }
            });
            if edge {
                at_edges += 1;
            } else {
                elsewhere += 1;
            }
        }
    }
    println!("flying pixels: {at_edges} at edges, {elsewhere} elsewhere");
    assert!(at_edges > 100, "{at_edges}");
    assert_eq!(elsewhere, 0);
}

#[test]
fn dark_surfaces_lose_pixels_and_bright_ones_do_not() {
    let world = World::from_yaml_str(
        "name: dark\nsize: [6.0, 4.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\nwall_colour: [225, 225, 220]
objects:
  - {label: black box, shape: box, centre: [2.0, 1.4], size: [0.6, 0.6, 0.8], yaw_deg: 0, colour: [10, 10, 10]}
  - {label: white box, shape: box, centre: [2.0, 2.6], size: [0.6, 0.6, 0.8], yaw_deg: 0, colour: [230, 230, 230]}
",
    )
    .unwrap();
    let noise = DepthNoiseConfig { dark_dropout_prob: 0.5, dark_dropout_luminance: 40.0, ..d435() };
    let mut sim = Simulator::new(
        world,
        SimConfig { depth_noise: noise, ..SimConfig::default() },
        Pose2::new(0.6, 2.0, 0.0),
        Stamp::default(),
    )
    .unwrap();
    let frame = sim.render_robot_view();
    // Per label id: (pixels, pixels without a return). 1 floor, 2 wall, 3 black box, 4 white box.
    let mut counts = [(0usize, 0usize); 5];
    for (label, depth) in frame.labels.pixels().zip(frame.depth_mm.pixels()) {
        if let Some(c) = counts.get_mut(usize::from(label[0])) {
            c.0 += 1;
            c.1 += usize::from(depth[0] == 0);
        }
    }
    println!("(pixels, lost) by label: {counts:?}");
    let lost = |id: usize| counts[id].1 as f64 / counts[id].0 as f64;
    assert!(counts[3].0 > 2000 && counts[4].0 > 2000, "{counts:?}");
    assert!((lost(3) - 0.5).abs() < 0.05, "black box lost {}", lost(3));
    assert_eq!(counts[4].1, 0, "white box lost pixels");
    assert_eq!(counts[1].1 + counts[2].1, 0, "floor or wall lost pixels");
}

fn gyro_config(seed: u64) -> SimConfig {
    let mut config = SimConfig { seed, ..SimConfig::default() };
    config.odometry.heading_source = HeadingSource::Gyro;
    config.odometry.gyro_drift_deg_per_min = 2.0;
    config.odometry.gyro_noise_std_deg = 0.1;
    config
}

#[test]
fn gyro_heading_drifts_at_the_configured_rate_at_rest() {
    let mut signs = Vec::new();
    for seed in 0..8 {
        let mut sim =
            Simulator::new(lab(), gyro_config(seed), Pose2::new(4.0, 3.0, 0.0), Stamp::default()).unwrap();
        for _ in 0..3000 {
            sim.advance(0.02).unwrap();
        }
        let odom = sim.odometry().odom_from_base;
        let drift_deg = odom.yaw_rad.to_degrees();
        assert!((drift_deg.abs() - 2.0).abs() < 0.4, "seed {seed}: {drift_deg} deg after 60 s");
        assert!(odom.x_m == 0.0 && odom.y_m == 0.0);
        signs.push(drift_deg > 0.0);
    }
    assert!(signs.contains(&true) && signs.contains(&false), "the bias sign is drawn per episode: {signs:?}");
    // The wheels do not drift at rest.
    let mut sim =
        Simulator::new(lab(), SimConfig::default(), Pose2::new(4.0, 3.0, 0.0), Stamp::default()).unwrap();
    sim.advance(60.0).unwrap();
    assert_eq!(sim.odometry().odom_from_base.yaw_rad, 0.0);
}

#[test]
fn gyro_heading_follows_turns() {
    let mut config = gyro_config(1);
    config.actuation.turn_noise_std_deg = 0.0;
    let mut sim = Simulator::new(lab(), config, Pose2::new(4.0, 3.0, 0.0), Stamp::default()).unwrap();
    for _ in 0..6 {
        sim.step(DiscreteAction::TurnLeft);
    }
    // 90 deg in 2 s: the drift adds ~0.07 deg, the sample noise ~0.1 deg.
    let yaw_deg = sim.odometry().odom_from_base.yaw_rad.to_degrees();
    assert!((yaw_deg - 90.0).abs() < 0.5, "{yaw_deg}");
}

fn habitat_config(controller: HabitatController, multiplier: f64) -> SimConfig {
    let mut config = SimConfig::default();
    config.actuation.noise_model = ActuationNoiseModel::HabitatLocobot;
    config.actuation.habitat_controller = controller;
    config.actuation.habitat_noise_multiplier = multiplier;
    config
}

/// (forward, left, yaw) of `n` single `action`s, each from the centre of an empty room.
fn habitat_samples(config: SimConfig, action: DiscreteAction, n: usize) -> [Vec<f64>; 3] {
    let start = Pose2::new(5.0, 5.0, 0.0);
    let mut sim = Simulator::new(empty_room(10.0), config, start, Stamp::default()).unwrap();
    let mut out = [Vec::new(), Vec::new(), Vec::new()];
    for _ in 0..n {
        sim.reset(start).unwrap();
        let p = sim.step(action).true_pose;
        out[0].push(p.x_m - start.x_m);
        out[1].push(p.y_m - start.y_m);
        out[2].push(p.yaw_rad);
    }
    out
}

/// A shortened forward step meets habitat's error of the fraction of a step it is: 0.1 m of a
/// 0.25 m step has 0.4 x its mean error and 0.4 x its variance (errors of independent steps add).
#[test]
fn habitat_shortened_steps_meet_the_error_of_their_fraction() {
    let start = Pose2::new(5.0, 5.0, 0.0);
    let mut sim = Simulator::new(
        empty_room(10.0),
        habitat_config(HabitatController::Proportional, 1.0),
        start,
        Stamp::default(),
    )
    .unwrap();
    let mut fwd = Vec::new();
    for _ in 0..2000 {
        sim.reset(start).unwrap();
        fwd.push(sim.step_with(DiscreteAction::MoveForward, Some(0.1)).true_pose.x_m - start.x_m);
    }
    let (m, s) = mean_std(&fwd);
    // The commanded part is floored at -0.95 x 0.1 m, 1.8 standard deviations down: that lifts
    // the mean by about 0.004 m and narrows the spread by a few percent.
    let (mean, std) = (0.1 + 0.4 * 0.017, (0.4f64 * 0.007).sqrt());
    assert!((m - mean).abs() < 0.008, "mean {m} vs {mean}");
    assert!((0.85..1.0).contains(&(s / std)), "std {s} vs {std}");
    // A whole step's spread is wider by about 1 / sqrt(0.4).
    assert!(s < 0.75 * 0.007f64.sqrt(), "{s}");
}

/// Standard deviation of a normal truncated at +-3 sigma, relative to the untruncated one.
const TRUNC3_STD: f64 = 0.98658;

#[test]
fn habitat_forward_steps_match_the_pyrobot_means_and_stds() {
    // habitat-sim pyrobot_noisy_controls.py, LoCoBot, Proportional, linear_motion: means
    // [0.017, 0.042] m (forward, right) and 0.031 rad, variances [0.007, 0.023] m^2 and 0.026 rad^2.
    let [fwd, left, yaw] = habitat_samples(
        habitat_config(HabitatController::Proportional, 1.0),
        DiscreteAction::MoveForward,
        2000,
    );
    let n = 2000f64.sqrt();
    for (name, xs, mean, var) in
        [("forward", &fwd, 0.25 + 0.017, 0.007), ("left", &left, -0.042, 0.023), ("yaw", &yaw, 0.031, 0.026)]
    {
        let (m, s) = mean_std(xs);
        let std = f64::sqrt(var) * TRUNC3_STD;
        println!("habitat proportional forward step, {name}: mean {m:.4} (want {mean}), std {s:.4} (want {std:.4})");
        assert!((m - mean).abs() < 4.0 * std / n, "{name}: mean {m} vs {mean}");
        assert!((s / std - 1.0).abs() < 0.07, "{name}: std {s} vs {std}");
    }
}

#[test]
fn habitat_turns_overshoot_and_the_multiplier_scales_the_noise() {
    // ILQR rotational_motion: rotation mean 0.023 rad, variance 0.012 rad^2, truncated below at
    // -0.95 x 15 deg (-2.6 sigma: a mean shift of 1 mrad, inside the tolerance).
    let config = habitat_config(HabitatController::Ilqr, 1.0);
    let [_, _, yaw] = habitat_samples(config, DiscreteAction::TurnRight, 2000);
    let (m, s) = mean_std(&yaw);
    let (mean, std) = (-(15f64.to_radians() + 0.023), 0.012f64.sqrt() * TRUNC3_STD);
    println!("habitat ilqr right turn: mean {m:.4} (want {mean:.4}), std {s:.4} (want {std:.4})");
    assert!((m - mean).abs() < 4.0 * std / 2000f64.sqrt() + 0.002, "{m} vs {mean}");
    assert!((s / std - 1.0).abs() < 0.08, "{s} vs {std}");
    // habitat's noise_multiplier 0: exact steps.
    let [fwd, left, yaw] =
        habitat_samples(habitat_config(HabitatController::Movebase, 0.0), DiscreteAction::MoveForward, 5);
    assert!(fwd.iter().all(|f| (f - 0.25).abs() < 1e-12) && left.iter().chain(&yaw).all(|v| v.abs() < 1e-12));
}

/// Drives `action` through the velocity path as a driver would: constant speed for exactly one
/// step's worth of motion in 20 ms ticks, then still for 4 s (the segment ends and the base
/// rolls off its error).
fn twist_step(sim: &mut Simulator, action: DiscreteAction) {
    let a = sim.config().actuation;
    let (linear_mps, angular_radps, duration_s) = match action {
        DiscreteAction::MoveForward => (0.2, 0.0, a.forward_step_m / 0.2),
        DiscreteAction::TurnLeft => (0.0, 0.5, a.turn_step_deg.to_radians() / 0.5),
        DiscreteAction::TurnRight => (0.0, -0.5, a.turn_step_deg.to_radians() / 0.5),
        DiscreteAction::Stop => (0.0, 0.0, 0.0),
    };
    let ticks = (duration_s / 0.02).round() as usize;
    let dt_s = duration_s / ticks.max(1) as f64;
    for _ in 0..ticks {
        sim.apply_twist(linear_mps, angular_radps, dt_s).unwrap();
    }
    for _ in 0..200 {
        let before = sim.true_pose();
        sim.apply_twist(0.0, 0.0, 0.02).unwrap();
        // The base rolls its error off at the step speeds; it never jumps.
        let after = sim.true_pose();
        assert!(after.distance_to(before) <= a.linear_speed_mps * 0.02 + 1e-9);
        assert!(
            vln_core::wrap_angle(after.yaw_rad - before.yaw_rad).abs()
                <= a.angular_speed_dps.to_radians() * 0.02 + 1e-9
        );
    }
}

#[test]
fn twist_segments_meet_the_discrete_steps_errors() {
    // The same seed and the same actions, once as discrete steps (vln eval in process) and once as
    // velocity commands from rest to rest (the ROS simulator under the bridge): the base ends at the
    // same true pose, because each segment draws its step's error from the same stream.
    let actions = [
        DiscreteAction::MoveForward,
        DiscreteAction::TurnLeft,
        DiscreteAction::MoveForward,
        DiscreteAction::MoveForward,
        DiscreteAction::TurnRight,
        DiscreteAction::TurnRight,
        DiscreteAction::MoveForward,
    ];
    let start = Pose2::new(10.0, 10.0, 0.3);
    for seed in 0..5 {
        let config = SimConfig { seed, ..profile("paper_locobot") };
        let mut discrete = Simulator::new(empty_room(20.0), config.clone(), start, Stamp::default()).unwrap();
        let mut twist = Simulator::new(empty_room(20.0), config.clone(), start, Stamp::default()).unwrap();
        for &action in &actions {
            discrete.step(action);
            twist_step(&mut twist, action);
            let (d, t) = (discrete.true_pose(), twist.true_pose());
            assert!(
                d.distance_to(t) < 1e-3 && vln_core::wrap_angle(d.yaw_rad - t.yaw_rad).abs() < 1e-3,
                "seed {seed}, after {action:?}: discrete {d:?}, twist {t:?}"
            );
        }
        // And the error is really there: the base is not where exact steps would put it.
        let exact = {
            let mut c = config;
            c.actuation.habitat_noise_multiplier = 0.0;
            let mut sim = Simulator::new(empty_room(20.0), c, start, Stamp::default()).unwrap();
            actions.iter().for_each(|&a| twist_step(&mut sim, a));
            sim.true_pose()
        };
        assert!(twist.true_pose().distance_to(exact) > 0.01, "seed {seed}: no actuation error");
    }
    // The gaussian model keeps the velocity path exact (the defaults' behaviour).
    let mut sim = Simulator::new(empty_room(20.0), SimConfig::default(), start, Stamp::default()).unwrap();
    twist_step(&mut sim, DiscreteAction::MoveForward);
    assert!((sim.true_pose().distance_to(start) - 0.25).abs() < 1e-9);
}

#[test]
fn a_long_twist_segment_carries_the_error_of_the_steps_it_is_worth() {
    // One 1 m segment is worth four 0.25 m steps: mean and variance of the forward error scale by 4
    // (Proportional: mean 4 x 0.017 m, std sqrt(4 x 0.007) = 0.167 m; the +-3 sigma truncation
    // narrows it by 1.3%).
    let config = habitat_config(HabitatController::Proportional, 1.0);
    let start = Pose2::new(10.0, 10.0, 0.0);
    let mut sim = Simulator::new(empty_room(20.0), config, start, Stamp::default()).unwrap();
    let mut forward = Vec::new();
    for _ in 0..1000 {
        sim.reset(start).unwrap();
        for _ in 0..50 {
            sim.apply_twist(0.2, 0.0, 0.1).unwrap();
        }
        for _ in 0..40 {
            sim.apply_twist(0.0, 0.0, 0.1).unwrap();
        }
        forward.push(sim.true_pose().x_m - start.x_m);
    }
    let (m, s) = mean_std(&forward);
    let (mean, std) = (1.0 + 4.0 * 0.017, (4.0f64 * 0.007).sqrt() * TRUNC3_STD);
    println!("1 m segment, forward: mean {m:.4} (want {mean:.4}), std {s:.4} (want {std:.4})");
    assert!((m - mean).abs() < 4.0 * std / 1000f64.sqrt(), "{m} vs {mean}");
    assert!((s / std - 1.0).abs() < 0.08, "{s} vs {std}");
}

/// The odometry's reported distance over the true distance of a 2 m drive (8 forward steps),
/// averaged over a few seeds.
fn odometry_ratio(config: SimConfig) -> f64 {
    let ratios: Vec<f64> = (0..5)
        .map(|seed| {
            let start = Pose2::new(5.0, 10.0, 0.0);
            let mut sim =
                Simulator::new(empty_room(20.0), SimConfig { seed, ..config }, start, Stamp::default())
                    .unwrap();
            for _ in 0..8 {
                sim.step(DiscreteAction::MoveForward);
            }
            let truth = sim.true_pose().distance_to(start);
            let odom = sim.odometry().odom_from_base;
            odom.x_m.hypot(odom.y_m) / truth
        })
        .collect();
    mean_std(&ratios).0
}

#[test]
fn slippery_odometry_over_reports_a_2_m_drive_by_its_scale() {
    let slippery = profile("slippery");
    assert_eq!(slippery.odometry.translation_scale, 1.25);
    let ratio = odometry_ratio(slippery);
    println!("slippery: odometry / true distance over 2 m = {ratio:.3}");
    assert!((ratio - 1.25).abs() < 0.08, "{ratio}");
    let paper = odometry_ratio(profile("paper_locobot"));
    println!("paper_locobot: odometry / true distance over 2 m = {paper:.3}");
    assert!((paper - 1.03).abs() < 0.04, "{paper}");
}

#[test]
fn delayed_views_show_the_pose_of_their_capture_time() {
    let mut config = SimConfig::default();
    config.camera.image_latency_s = 0.06;
    config.camera.colour_depth_offset_s = 0.017;
    let start = Pose2::new(5.0, 5.0, 0.0);
    let mut sim = Simulator::new(empty_room(10.0), config.clone(), start, Stamp::default()).unwrap();
    for _ in 0..50 {
        sim.apply_twist(0.2, 0.0, 0.02).unwrap();
    }
    let now = sim.now();
    let x_now = sim.true_pose().x_m;
    let depth_pose = sim.world_from_base_at(now.plus_secs(-0.06));
    let colour_pose = sim.world_from_base_at(now.plus_secs(-0.077));
    assert!((depth_pose.x_m - (x_now - 0.012)).abs() < 1e-9, "{depth_pose:?}");
    assert!((colour_pose.x_m - (x_now - 0.0154)).abs() < 1e-9, "{colour_pose:?}");
    let frame = sim.render_robot_view_delayed();
    assert_eq!(frame.stamp, now);
    let camera_depth = world_from_camera(depth_pose, &config.camera.mount);
    assert!((frame.world_from_camera.translation.vector - camera_depth.translation.vector).norm() < 1e-9);
    let colour = sim.render_clean(&world_from_camera(colour_pose, &config.camera.mount));
    assert_eq!(frame.rgb, colour.rgb);
    assert_ne!(frame.rgb, sim.render_clean(&camera_depth).rgb, "the colour is 3.4 mm behind the depth");
    // At rest long enough, the delayed view is the current one; older times than the history
    // keeps give its oldest pose, here the pose at rest too.
    sim.advance(0.5).unwrap();
    assert_eq!(sim.world_from_base_at(sim.now().plus_secs(-0.077)), sim.true_pose());
    assert_eq!(sim.world_from_base_at(Stamp::default().plus_secs(-1.0)), sim.true_pose());
    // A reset forgets the poses before it.
    sim.reset(start).unwrap();
    assert_eq!(sim.world_from_base_at(sim.now().plus_secs(-0.06)), start);
}

#[test]
fn the_delayed_view_without_delays_is_the_current_view() {
    let run = |delayed: bool| {
        let mut sim =
            Simulator::new(lab(), SimConfig::default(), Pose2::new(4.0, 3.0, 0.0), Stamp::default()).unwrap();
        sim.apply_twist(0.2, 0.3, 0.5).unwrap();
        let frame = if delayed { sim.render_robot_view_delayed() } else { sim.render_robot_view() };
        (frame.depth_mm, frame.rgb)
    };
    assert_eq!(run(true), run(false));
}

#[test]
fn every_profile_parses_as_a_sim_config_and_validates() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(profiles_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("yaml") {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap().to_owned();
        let doc: serde_yaml::Value = serde_yaml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let map = doc.as_mapping().unwrap();
        for key in map.keys() {
            let key = key.as_str().unwrap();
            assert!(
                ["description", "sim", "semantics", "text_encoder"].contains(&key),
                "{name}: unexpected top-level key {key}"
            );
        }
        assert!(!doc["description"].as_str().unwrap().is_empty(), "{name}: no description");
        profile(&name);
        names.push(name);
    }
    names.sort();
    assert_eq!(names, ["ideal", "paper_locobot", "slippery"]);
    assert_eq!(profile("ideal"), SimConfig::default());
    let (paper, slippery) = (profile("paper_locobot"), profile("slippery"));
    assert_eq!(paper.odometry.heading_source, HeadingSource::Gyro);
    assert_eq!(paper.actuation.noise_model, ActuationNoiseModel::HabitatLocobot);
    assert_eq!(paper.depth_noise.model, DepthNoiseModel::D435);
    assert_eq!(paper.camera.image_latency_s, 0.06);
    // slippery is paper_locobot but for the odometry.
    assert_eq!(
        (slippery.actuation, slippery.depth_noise, slippery.camera),
        (paper.actuation, paper.depth_noise, paper.camera)
    );
    assert!(slippery.odometry.gyro_noise_std_deg > paper.odometry.gyro_noise_std_deg);
    // A mistyped key is an error.
    let bad: Result<SimConfig, _> = serde_yaml::from_str("odometry: {heading_sorce: gyro}");
    assert!(bad.is_err());
}
