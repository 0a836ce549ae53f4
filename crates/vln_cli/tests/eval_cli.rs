//! `vln eval` as users run it: JSON per task on stdout, the summary table after, and the images
//! and summary.json in --out; a bad task file exits non-zero naming the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn text_model() -> PathBuf {
    std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("models/generated"))
        .join("text_encoder.onnx")
}

#[test]
fn vln_eval_runs_the_smoke_tasks() {
    let out = tempfile::tempdir().unwrap();
    let run = Command::new(VLN)
        .arg("eval")
        .arg("--tasks")
        .arg(repo().join("tests/tasks/smoke.yaml"))
        .arg("--out")
        .arg(out.path())
        .arg("--text-model")
        .arg(text_model())
        .args(["--profile", "ideal"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&run.stderr));
    let lines: Vec<serde_json::Value> =
        stdout.lines().filter(|l| l.starts_with('{')).map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    for line in &lines {
        assert_eq!(line["success"], true, "{line}");
        assert!(line["dist_to_goal_m"].as_f64().unwrap() < 1.0);
        assert!(line["steps"].as_u64().unwrap() > 0);
        let id = line["task"].as_str().unwrap();
        assert!(out.path().join(format!("{id}_map.png")).is_file());
        assert!(out.path().join(format!("{id}_trajectory.png")).is_file());
    }
    assert!(stdout.contains("SR@0.5") && stdout.contains("travel_m"), "no summary table: {stdout}");
    // SPL over the shortest path in the world's true free space, the path from the true poses
    for line in &lines {
        let (p, l) = (line["path_length_m"].as_f64().unwrap(), line["shortest_path_m"].as_f64().unwrap());
        let spl = line["spl"].as_f64().unwrap();
        assert!(p > 0.4 && l > 0.4 && (spl - l / p.max(l)).abs() < 1e-9, "{line}");
    }
    assert!(stdout.contains(" SPL ") && stdout.contains("path_m"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["summary"]["overall"]["success_rate"], 1.0);
    assert_eq!(summary["results"].as_array().unwrap().len(), 2);
    assert_eq!(summary["profile"], "ideal");
    // Each node's time per loop iteration, measured: one per iteration for the mapper and the
    // localizer, one per decision for the controller, and the steps were decided.
    let decision = &summary["decision_ms"];
    let steps: u64 = lines.iter().map(|l| l["steps"].as_u64().unwrap()).sum();
    for node in ["mapper", "localizer", "controller"] {
        let spread = &decision[node];
        let n = spread["n"].as_u64().unwrap();
        let (p50, p99) = (spread["p50_ms"].as_f64().unwrap(), spread["p99_ms"].as_f64().unwrap());
        assert!(n >= steps && p50 > 0.0 && p50 <= p99, "{node}: {spread}");
    }
    assert!(["portable", "avx2", "avx512"].contains(&decision["simd"].as_str().unwrap()), "{decision}");
    // pure motion: the distance asked and travelled, as the paper's Table I
    let forward = &lines[0];
    assert_eq!(forward["asked_m"], 1.0);
    assert!((forward["travelled_m"].as_f64().unwrap() - 1.0).abs() < 0.3, "{forward}");
}

#[test]
fn a_task_that_cannot_run_is_recorded_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let tasks = dir.path().join("tasks.yaml");
    // the first start is inside the table: the simulator refuses it; the second runs
    std::fs::write(
        &tasks,
        "world: lab\ntasks:\n  - {id: bad-1, instruction: Move forward 1 meter, start: [2.0, 4.6, 0], goal: [3.0, 4.6], max_steps: 20}\n  - {id: good-1, instruction: Move forward 1 meter, start: [2.0, 3.0, 0], goal: [3.0, 3.0], success_radius_m: 0.5, max_steps: 20}\n",
    )
    .unwrap();
    let world = repo().join("config/worlds/lab.yaml");
    let run = Command::new(VLN)
        .args(["eval", "--profile", "ideal", "--text-model"])
        .arg(text_model())
        .arg("--world")
        .arg(&world)
        .arg("--tasks")
        .arg(&tasks)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert_eq!(run.status.code(), Some(0), "stderr: {}", String::from_utf8_lossy(&run.stderr));
    let lines: Vec<serde_json::Value> =
        stdout.lines().filter(|l| l.starts_with('{')).map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert_eq!(lines[0]["outcome"], "error", "{}", lines[0]);
    assert!(lines[0]["reason"].as_str().unwrap().contains("bad-1"), "{}", lines[0]);
    assert_eq!(lines[0]["success"], false);
    // a failure: SPL 0 (it has a shortest path), no path travelled
    assert_eq!(
        (lines[0]["spl"].as_f64(), lines[0]["path_length_m"].as_f64()),
        (Some(0.0), None),
        "{}",
        lines[0]
    );
    assert_eq!(lines[1]["outcome"], "succeeded", "{}", lines[1]);
    assert!(stdout.contains("(1 errors)"), "{stdout}");
}

#[test]
fn vln_eval_refuses_a_bad_task_file() {
    let dir = tempfile::tempdir().unwrap();
    let tasks = dir.path().join("tasks.yaml");
    std::fs::write(
        &tasks,
        "world: lab\ntasks:\n  - {id: a, instruction: go, strat: [1, 1, 0], goal: [2, 2]}\n",
    )
    .unwrap();
    let run = Command::new(VLN).arg("eval").arg("--tasks").arg(&tasks).output().unwrap();
    assert_ne!(run.status.code(), Some(0));
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(stderr.contains("strat"), "{stderr}");
}
