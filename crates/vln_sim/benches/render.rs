//! Speed of the simulated LoCoBot: one 640x480 D435 frame of the lab (RGB, depth with noise,
//! labels) on one core, and discrete sim steps per second (kinematics + odometry, no rendering).

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use vln_core::{Pose2, Stamp};
use vln_sim::{DiscreteAction, SimConfig, Simulator, World};

fn lab() -> World {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml");
    match World::from_path(&path) {
        Ok(world) => world,
        Err(e) => panic!("{e}"),
    }
}

fn simulator() -> Simulator {
    simulator_with(SimConfig::default())
}

fn simulator_with(config: SimConfig) -> Simulator {
    match Simulator::new(lab(), config, Pose2::new(4.0, 3.0, 0.0), Stamp::default()) {
        Ok(sim) => sim,
        Err(e) => panic!("{e}"),
    }
}

/// The `sim:` section of config/profiles/paper_locobot.yaml.
fn paper_locobot() -> SimConfig {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../config/profiles/paper_locobot.yaml");
    let parsed = std::fs::read_to_string(&path)
        .map_err(|e| e.to_string())
        .and_then(|text| serde_yaml::from_str::<serde_yaml::Value>(&text).map_err(|e| e.to_string()))
        .and_then(|doc| serde_yaml::from_value::<SimConfig>(doc["sim"].clone()).map_err(|e| e.to_string()));
    match parsed {
        Ok(config) => config,
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

fn bench_render(c: &mut Criterion) {
    let mut sim = simulator();
    c.bench_function("render lab 640x480 (noisy depth)", |b| b.iter(|| black_box(sim.render_robot_view())));
    let mut sim = simulator_with(paper_locobot());
    c.bench_function("render lab 640x480 (paper_locobot: d435 depth)", |b| {
        b.iter(|| black_box(sim.render_robot_view()))
    });
    let sim = simulator();
    let camera = sim.world_from_camera();
    c.bench_function("render lab 640x480 (clean)", |b| b.iter(|| black_box(sim.render_clean(&camera))));
}

fn bench_steps(c: &mut Criterion) {
    let mut sim = simulator();
    let actions = [
        DiscreteAction::MoveForward,
        DiscreteAction::TurnLeft,
        DiscreteAction::MoveForward,
        DiscreteAction::TurnRight,
        DiscreteAction::TurnRight,
    ];
    let mut i = 0;
    c.bench_function("sim step (discrete action)", |b| {
        b.iter(|| {
            i = (i + 1) % actions.len();
            black_box(sim.step(actions[i]))
        })
    });
    let mut sim = simulator();
    c.bench_function("sim apply_twist 0.1 s", |b| b.iter(|| black_box(sim.apply_twist(0.2, 0.3, 0.1))));
}

criterion_group!(benches, bench_render, bench_steps);
criterion_main!(benches);
