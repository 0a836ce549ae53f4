//! Pose correction on a route through the simulator's lab under the `slippery` profile (wheel
//! odometry over-reporting distance by 25%, a noisier heading, the D435's depth noise): the same
//! frames mapped at their odometry poses and at the corrected ones; the corrected trajectory must
//! stay near the true one where odometry does not.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use vln_core::{DiscreteAction, Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, MapperConfig, PoseCorrectionConfig, PoseCorrector, VlMap};
use vln_sim::{SimConfig, Simulator, World};

fn repo(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(path)
}

fn profile(name: &str, seed: u64) -> SimConfig {
    let text = std::fs::read_to_string(repo(&format!("config/profiles/{name}.yaml"))).unwrap();
    let profile: serde_yaml::Value = serde_yaml::from_str(&text).unwrap();
    let mut config = SimConfig::from_yaml_str(&serde_yaml::to_string(&profile["sim"]).unwrap()).unwrap();
    config.seed = seed;
    config
}

struct Run {
    /// Per frame: (estimate in the map's frame, truth in the odometry frame's origin).
    poses: Vec<(Pose2, Pose2)>,
}

impl Run {
    fn rmse_m(&self) -> f64 {
        let sum: f64 = self.poses.iter().map(|(e, t)| e.distance_to(*t).powi(2)).sum();
        (sum / self.poses.len() as f64).sqrt()
    }
    fn max_m(&self) -> f64 {
        self.poses.iter().map(|(e, t)| e.distance_to(*t)).fold(0.0, f64::max)
    }
    fn final_m(&self) -> f64 {
        let (e, t) = self.poses.last().unwrap();
        e.distance_to(*t)
    }
}

/// The route, mapped twice from the same frames: at odometry, and corrected.
fn drive(profile_name: &str, actions: &[DiscreteAction], seed: u64) -> (Run, Run, PoseCorrector) {
    let world = World::from_path(&repo("config/worlds/lab.yaml")).unwrap();
    let config = profile(profile_name, seed);
    let mount = config.camera.mount;
    let mut sim =
        Simulator::new(world, config, Pose2::new(3.0, 2.6, 0.0), Stamp::from_secs_f64(100.0)).unwrap();
    let odom_from_world = sim.world_from_odom().inverse();
    let mut plain = VlMap::new(MapperConfig::default()).unwrap();
    let mut corrected = VlMap::new(MapperConfig::default()).unwrap();
    let mut corrector =
        PoseCorrector::new(&PoseCorrectionConfig { enabled: true, ..Default::default() }).unwrap();
    let (mut a, mut b) = (Run { poses: Vec::new() }, Run { poses: Vec::new() });
    let mut step = |sim: &mut Simulator, action: Option<DiscreteAction>| {
        if let Some(action) = action {
            sim.step(action);
        }
        let frame = sim.render_robot_view();
        let odom = sim.odometry().odom_from_base;
        let truth = odom_from_world.compose(sim.true_pose());
        let depth = DepthFrame::with_mount(
            frame.stamp,
            DepthImage::U16(frame.depth_mm.as_raw()),
            frame.intrinsics,
            &mount,
            odom,
        );
        plain.integrate_depth(&depth).unwrap();
        a.poses.push((odom, truth));
        let map_from_base = corrector.map_from_base(&corrected, &depth);
        let at_corrected = DepthFrame { odom_from_base: map_from_base, ..depth };
        corrected.integrate_depth(&at_corrected).unwrap();
        b.poses.push((map_from_base, truth));
        if std::env::var_os("VLN_TRACE_ROUTE").is_some() {
            println!(
                "{:3} odom err {:.3} m {:+.1} deg | corrected err {:.3} m {:+.1} deg | {:?}",
                b.poses.len(),
                odom.distance_to(truth),
                vln_core::wrap_angle(odom.yaw_rad - truth.yaw_rad).to_degrees(),
                map_from_base.distance_to(truth),
                vln_core::wrap_angle(map_from_base.yaw_rad - truth.yaw_rad).to_degrees(),
                corrector.stats().refused,
            );
            if let Some(m) = corrector.stats().last {
                println!(
                    "      last match: score {:.2} prior {:.2} ratio {:.2}",
                    m.score, m.prior_score, m.information_ratio
                );
            }
        }
    };
    step(&mut sim, None);
    for &action in actions {
        step(&mut sim, Some(action));
    }
    (a, b, corrector)
}

#[test]
fn under_wheel_slip_the_corrected_trajectory_stays_on_the_true_one() {
    use DiscreteAction::{MoveForward, TurnLeft};
    // lab_two_spins.bag's route: a full turn, 1 m east, a full turn; then 1 m back west.
    let mut route = vec![TurnLeft; 24];
    route.extend([MoveForward; 4]);
    route.extend([TurnLeft; 24]);
    route.extend([TurnLeft; 12]);
    route.extend([MoveForward; 4]);
    // Seeds the constants were not chosen on (11-14 were looked at while building it).
    let mut ratios = Vec::new();
    for seed in [21, 22, 23, 24] {
        let (odometry, corrected, corrector) = drive("slippery", &route, seed);
        let stats = corrector.stats();
        println!(
            "seed {seed}: odometry ATE {:.3} m, worst {:.3} m, final {:.3} m; corrected ATE {:.3} m, worst {:.3} m, \
             final {:.3} m; {} of {} matches accepted, refused {:?}",
            odometry.rmse_m(),
            odometry.max_m(),
            odometry.final_m(),
            corrected.rmse_m(),
            corrected.max_m(),
            corrected.final_m(),
            stats.accepted,
            stats.attempts,
            stats.refused
        );
        // The profile's slip is large enough to show: 25% of the 1 m legs and more.
        assert!(odometry.max_m() > 0.2, "seed {seed}: odometry worst error {:.3} m", odometry.max_m());
        assert!(stats.accepted >= 5, "seed {seed}: {stats:?}");
        // Measured: worst 0.31-0.51 m at odometry, 0.11-0.14 m corrected; ATE ratio 0.15-0.39.
        assert!(corrected.max_m() < 0.2, "seed {seed}: corrected worst error {:.3} m", corrected.max_m());
        assert!(
            corrected.rmse_m() < 0.8 * odometry.rmse_m(),
            "seed {seed}: ATE {:.3} vs {:.3}",
            corrected.rmse_m(),
            odometry.rmse_m()
        );
        ratios.push(corrected.rmse_m() / odometry.rmse_m());
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    println!("corrected ATE / odometry ATE: {ratios:.2?}, mean {mean:.2}");
    assert!(mean < 0.4, "mean ATE ratio {mean:.2}");
}

#[test]
fn without_slip_the_correction_keeps_the_trajectory_error() {
    use DiscreteAction::{MoveForward, TurnLeft};
    let mut route = vec![TurnLeft; 24];
    route.extend([MoveForward; 4]);
    route.extend([TurnLeft; 36]);
    route.extend([MoveForward; 4]);
    for seed in [21, 22] {
        let (odometry, corrected, corrector) = drive("paper_locobot", &route, seed);
        println!(
            "paper_locobot seed {seed}: odometry ATE {:.3} m, worst {:.3} m; corrected ATE {:.3} m, worst {:.3} m; {:?}",
            odometry.rmse_m(),
            odometry.max_m(),
            corrected.rmse_m(),
            corrected.max_m(),
            corrector.stats()
        );
        // Measured (seeds 21, 22): ATE 0.044 -> 0.045 m and 0.022 -> 0.022 m; the worst error can
        // grow (0.067 -> 0.111 m on seed 21: a correction taken on a map whose first turn was
        // mapped at odometry's small heading errors), which is why correction is off by default.
        assert!(corrected.rmse_m() < odometry.rmse_m() + 0.01, "seed {seed}");
    }
}
