//! Rosbag evaluation as a user runs it on a recording: `vln map --bag` on the lab fixture bag
//! (ground-truth semantics, true pose, so the map frame is the world frame) builds the map and
//! `--where-is` reports each landmark where the world file puts it; an absent label gives an empty
//! answer, not a wrong position.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::process::Command;

use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

#[test]
fn vln_map_finds_the_landmarks_of_a_recorded_bag() {
    let repo = repo_root();
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("mapper.yaml");
    let text_model = repo.join("models/generated/text_encoder.onnx");
    std::fs::write(&config, format!("text_encoder:\n  model_path: {}\n", text_model.display())).unwrap();
    let out_dir = dir.path().join("out");
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo.join("tests/data/bags/lab_spin.bag"))
        .arg("--out")
        .arg(&out_dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "ground_truth", "--pose-topic", "/vln/sim/ground_truth"])
        .args([
            "--where-is",
            "green chair",
            "--where-is",
            "box",
            "--where-is",
            "counter",
            "--where-is",
            "piano",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "vln map failed: {}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["frames_used"].as_u64().unwrap() > 30, "{summary}");
    // config/worlds/lab.yaml: green chair at (5.3, 3.7), box at (5.6, 1.9), counter at (7.6, 3.0)
    // (0.6 m deep: the camera sees its front face at x = 7.3, so its cluster centre sits in front
    // of its middle).
    for (label, x, y, tolerance_m) in
        [("green chair", 5.3, 3.7, 0.3), ("box", 5.6, 1.9, 0.3), ("counter", 7.6, 3.0, 0.45)]
    {
        let nearest = &summary["landmarks"][label][0]["centre_in_odom_m"];
        let (fx, fy) = (nearest[0].as_f64().unwrap(), nearest[1].as_f64().unwrap());
        let error_m = (fx - x).hypot(fy - y);
        assert!(error_m < tolerance_m, "{label} found at ({fx:.2}, {fy:.2}), {error_m:.2} m from its centre");
    }
    assert_eq!(summary["landmarks"]["piano"].as_array().unwrap().len(), 0, "{}", summary["landmarks"]);
    assert!(out_dir.join("map.vlmap").is_file() && out_dir.join("occupancy.png").is_file());
}
