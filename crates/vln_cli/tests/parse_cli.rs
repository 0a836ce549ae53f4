//! `vln parse` as scripts use it (DESIGN.md): the plan as a JSON array on stdout and exit 0, or
//! exit 2 with the reason on stderr.

use std::process::Command;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

#[test]
fn vln_parse_prints_the_plan_as_json() {
    let out = Command::new(VLN)
        .args([
            "parse",
            "--backend",
            "rules",
            "Move forward 1.5 meters, then turn left and go to the red chair.",
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        plan,
        serde_json::json!([
            {"name": "move_forward", "dist": 1.5},
            {"name": "turn_left", "angle": 90.0},
            {"name": "move_to", "landmark": "red chair"}
        ])
    );
}

#[test]
fn vln_parse_exits_2_with_a_reason_when_it_cannot_parse() {
    let out = Command::new(VLN).args(["parse", "qwerty zxcv"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("qwerty"), "the error does not point at the clause: {stderr}");
}

#[test]
fn vln_parse_reads_the_shipped_config() {
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/vln_parser.yaml");
    let out = Command::new(VLN).args(["parse", "--config", config, "turn around"]).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(plan, serde_json::json!([{"name": "turn_left", "angle": 180.0}]));
}
