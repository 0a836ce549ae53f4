//! The optional realism models (gyro odometry, habitat-sim's LoCoBot actuation noise, the D435's
//! correlated depth error, camera latency) and the guard that the default configuration still
//! produces, bit for bit, what it produced before they existed.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use vln_core::{Pose2, Stamp};
use vln_sim::{DiscreteAction, SimConfig, Simulator, World};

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
