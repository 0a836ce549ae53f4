//! Rosbag evaluation as a user runs it on a recording: `vln map --bag` on the lab fixture bags
//! (ground-truth semantics, true pose, so the map frame is the world frame) builds the map and
//! `--where-is` reports each landmark where the world file puts it; an absent label gives an empty
//! answer, not a wrong position. On the saved map, the localizer's own grounding picks, of the
//! two chairs, the one in front of the robot, and fails with NotFound on an absent label.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::path::Path;
use std::process::Command;

use vln_core::Pose2;
use vln_eval::InProcessQuery;
use vln_localizer::{ChoiceReason, Grounding, Localizer, LocalizerConfig};
use vln_mapper::VlMap;
use vln_models::{OnnxTextEncoder, TextEncoderConfig};
use vln_parser::MacroAction;
use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

/// True centres of config/worlds/lab.yaml.
const GREEN_CHAIR: [f64; 2] = [5.3, 3.7];
const RED_CHAIR: [f64; 2] = [6.5, 4.1];
const BOX: [f64; 2] = [5.6, 1.9];
const COUNTER: [f64; 2] = [7.6, 3.0];

fn text_model() -> std::path::PathBuf {
    repo_root().join("models/generated/text_encoder.onnx")
}

/// Runs `vln map` on a fixture bag with ground-truth semantics and the true pose; returns the
/// summary (stdout) after checking that it succeeded and wrote the map.
fn vln_map(bag: &str, out_dir: &Path, labels: &[&str]) -> serde_json::Value {
    let repo = repo_root();
    std::fs::create_dir_all(out_dir).unwrap();
    let config = out_dir.join("mapper.yaml");
    std::fs::write(&config, format!("text_encoder:\n  model_path: {}\n", text_model().display())).unwrap();
    let mut cmd = Command::new(VLN);
    cmd.args(["map", "--bag"])
        .arg(repo.join("tests/data/bags").join(bag))
        .arg("--out")
        .arg(out_dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "ground_truth", "--pose-topic", "/vln/sim/ground_truth"]);
    for label in labels {
        cmd.args(["--where-is", label]);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "vln map failed: {}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["frames_used"].as_u64().unwrap() > 15, "{summary}");
    assert!(out_dir.join("map.vlmap").is_file() && out_dir.join("occupancy.png").is_file());
    summary
}

/// The centres of every cluster found for `label`.
fn centres(summary: &serde_json::Value, label: &str) -> Vec<[f64; 2]> {
    summary["landmarks"][label]
        .as_array()
        .unwrap_or_else(|| panic!("no answer for {label}: {}", summary["landmarks"]))
        .iter()
        .map(|c| [c["centre_in_odom_m"][0].as_f64().unwrap(), c["centre_in_odom_m"][1].as_f64().unwrap()])
        .collect()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// The distance from `truth` to the nearest cluster centre of `label`.
fn error_m(summary: &serde_json::Value, label: &str, truth: [f64; 2]) -> f64 {
    let found = centres(summary, label);
    let best = found.iter().map(|c| dist(*c, truth)).fold(f64::INFINITY, f64::min);
    assert!(best.is_finite(), "{label} not found: {}", summary["landmarks"]);
    best
}

#[test]
fn vln_map_finds_the_landmarks_of_the_spin_bag() {
    // lab_spin turns on the spot at the lab centre (4, 3): it sees the green chair and the box
    // from two sides, but the red chair never (the green chair hides it) and the counter only by
    // its front face (x = 7.3), 0.3 m in front of its centre: no map can place that centre, so the
    // counter is checked on lab_corner.bag below.
    let dir = tempfile::tempdir().unwrap();
    let summary = vln_map("lab_spin.bag", &dir.path().join("out"), &["green chair", "box", "piano"]);
    for (label, truth) in [("green chair", GREEN_CHAIR), ("box", BOX)] {
        let e = error_m(&summary, label, truth);
        assert!(e < 0.3, "{label}: {e:.2} m from its centre: {}", summary["landmarks"][label]);
    }
    assert_eq!(summary["landmarks"]["piano"].as_array().unwrap().len(), 0, "{}", summary["landmarks"]);
}

#[test]
fn on_the_corner_bag_landmarks_are_within_0_3_m_and_the_chair_in_front_is_chosen() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("out");
    let summary = vln_map("lab_corner.bag", &out_dir, &["chair", "box", "counter", "piano"]);
    for (label, truth) in [("box", BOX), ("counter", COUNTER), ("chair", GREEN_CHAIR), ("chair", RED_CHAIR)] {
        let e = error_m(&summary, label, truth);
        assert!(e < 0.3, "{label} at {truth:?}: {e:.2} m from its centre: {}", summary["landmarks"][label]);
    }
    assert_eq!(centres(&summary, "chair").len(), 2, "two chairs: {}", summary["landmarks"]["chair"]);
    assert_eq!(summary["landmarks"]["piano"].as_array().unwrap().len(), 0, "{}", summary["landmarks"]);

    // The saved map, grounded by the localizer as the node does (labels competing with the
    // default list, DBSCAN, the choice, the goal).
    let map = VlMap::load(&out_dir.join("map.vlmap")).unwrap();
    let mut text =
        OnnxTextEncoder::load(&TextEncoderConfig { model_path: text_model(), ..Default::default() }).unwrap();
    let mut query = InProcessQuery { map: &map, text: &mut text };
    let localizer = Localizer::new(LocalizerConfig::default()).unwrap();
    let occupancy = map.occupancy_grid();
    let move_to_chair = MacroAction::MoveTo { landmark: "chair".into(), near: None };
    // Between the chairs, nearer to the one behind: the one in front (within the 45 deg cone)
    // must win over the nearest.
    let cases = [
        ("facing east", Pose2::new(5.8, 3.8, 0.0), RED_CHAIR, GREEN_CHAIR),
        ("facing west", Pose2::new(6.0, 4.0, std::f64::consts::PI), GREEN_CHAIR, RED_CHAIR),
    ];
    for (name, pose, in_front, behind) in cases {
        assert!(
            dist([pose.x_m, pose.y_m], behind) < dist([pose.x_m, pose.y_m], in_front),
            "{name}: the chair behind must be the nearer one for the test to mean anything"
        );
        let grounding = localizer.ground(&move_to_chair, pose, Some(&occupancy), &[], &mut query).unwrap();
        let Grounding::Goal { goal, landmarks } = grounding else {
            panic!("{name}: expected a goal, got {grounding:?}")
        };
        let fix = &landmarks[0];
        assert_eq!(fix.clusters.len(), 2, "{name}: {fix:?}");
        assert_eq!(fix.reason, ChoiceReason::InFront, "{name}");
        let chosen = fix.chosen_cluster().unwrap().centre_in_odom;
        assert!(
            dist(chosen, in_front) < 0.3,
            "{name}: chose {chosen:?}, the chair in front is at {in_front:?}"
        );
        // The waypoint is next to that chair, on the robot's side, in front of the robot.
        assert!(dist(goal.target_in_odom, in_front) < 1.0, "{name}: {goal:?}");
        assert!(goal.polar_from(pose).phi_rad.abs() < std::f64::consts::FRAC_PI_2, "{name}: {goal:?}");
    }
    // An absent label is a NotFound naming it, never a waypoint.
    let piano = MacroAction::MoveTo { landmark: "piano".into(), near: None };
    let grounding = localizer.ground(&piano, cases[0].1, Some(&occupancy), &[], &mut query).unwrap();
    assert_eq!(grounding, Grounding::NotFound { missing: vec!["piano".into()], why: vec![] });
}
