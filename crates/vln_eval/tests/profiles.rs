//! The shipped profiles: each loads (unknown keys are errors), `ideal` is the simulator's
//! defaults with exact semantics, the realistic ones use the LSeg-like stand-in, and a task
//! file's `sim:` is laid over the profile's.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::repo;
use vln_eval::{Profile, TaskFile, DEFAULT_PROFILE};
use vln_models::SemanticsConfig;
use vln_sim::SimConfig;

fn load(name: &str) -> Profile {
    Profile::load(name, &[&repo().join("tests/tasks")]).unwrap()
}

#[test]
fn the_shipped_profiles_load_and_say_what_they_are() {
    for name in ["ideal", "paper_locobot", "slippery", DEFAULT_PROFILE] {
        let p = load(name);
        assert_eq!(p.name, name);
        assert!(p.file.description.len() > 20, "{name}: {}", p.file.description);
    }
    let ideal = load("ideal");
    let tasks = TaskFile::from_yaml_str(
        "tasks:\n  - {id: a-1, instruction: go, start: [1, 1, 0], goal: [2, 1]}\n",
        None,
    )
    .unwrap();
    assert_eq!(tasks.sim_config(Some(&ideal)).unwrap(), SimConfig::default(), "ideal is today's simulator");
    assert!(matches!(ideal.file.semantics, SemanticsConfig::GroundTruth(_)));
    for name in ["paper_locobot", "slippery"] {
        let p = load(name);
        assert!(matches!(p.file.semantics, SemanticsConfig::LsegLike(_)), "{name}");
        assert_ne!(tasks.sim_config(Some(&p)).unwrap(), SimConfig::default(), "{name}");
    }
    let paper = tasks.sim_config(Some(&load("paper_locobot"))).unwrap();
    let slippery = tasks.sim_config(Some(&load("slippery"))).unwrap();
    assert!(slippery.odometry.translation_scale >= 1.2 && slippery.odometry.translation_scale <= 1.33);
    assert!(paper.odometry.translation_scale < slippery.odometry.translation_scale);
}

#[test]
fn a_task_files_sim_is_laid_over_the_profile_and_bad_profiles_are_refused() {
    let p = load("paper_locobot");
    let text = "sim: {odometry: {translation_scale: 1.5}}\ntasks:\n  - {id: a-1, instruction: go, start: [1, 1, 0], goal: [2, 1]}\n";
    let tasks = TaskFile::from_yaml_str(text, None).unwrap();
    let sim = tasks.sim_config(Some(&p)).unwrap();
    let under = TaskFile::from_yaml_str(&text[text.find("tasks").unwrap()..], None)
        .unwrap()
        .sim_config(Some(&p))
        .unwrap();
    assert_eq!(sim.odometry.translation_scale, 1.5, "the task file wins");
    assert_eq!(sim.depth_noise, under.depth_noise, "the rest is the profile's");
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, "description: a bad one\nsim: {odometry: {translation_scal: 1.1}}\n").unwrap();
    let e = Profile::load(bad.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(e.contains("translation_scal") && e.contains("bad.yaml"), "{e}");
    std::fs::write(&bad, "description: x\nsemantic: {kind: ground_truth}\n").unwrap();
    let e = Profile::load(bad.to_str().unwrap(), &[]).unwrap_err().to_string();
    assert!(e.contains("semantic"), "{e}");
    let e = Profile::load("no_such_profile", &[]).unwrap_err().to_string();
    assert!(e.contains("no_such_profile"), "{e}");
}
