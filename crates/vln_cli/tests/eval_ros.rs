//! `vln eval --ros` against the in-process run on the same short task: the real nodes under
//! roslaunch (on a private roscore) and the lockstep cores must give the same outcome, the same
//! number of steps and nearly the same final position.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use vln_testkit::RosMaster;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn text_model() -> String {
    let dir = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("models/generated"));
    dir.join("text_encoder.onnx").display().to_string()
}

fn result_line(stdout: &[u8]) -> serde_json::Value {
    let text = String::from_utf8_lossy(stdout);
    let lines: Vec<serde_json::Value> =
        text.lines().filter(|l| l.starts_with('{')).map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 1, "{text}");
    lines.into_iter().next().unwrap()
}

#[test]
fn the_real_nodes_and_the_in_process_cores_agree_on_a_short_task() {
    let tasks = repo().join("tests/tasks/smoke.yaml");
    let tasks = tasks.to_str().unwrap();
    let model = text_model();
    let common = ["eval", "--tasks", tasks, "--only", "forward", "--text-model", &model];
    let in_process = Command::new(VLN).args(common).output().unwrap();
    assert_eq!(in_process.status.code(), Some(0), "{}", String::from_utf8_lossy(&in_process.stderr));
    let local = result_line(&in_process.stdout);

    let master = RosMaster::start().unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut args = common.to_vec();
    args.extend(["--ros", "--out", out.path().to_str().unwrap()]);
    let over_ros = master.run_tool(VLN, &args, Duration::from_secs(300)).unwrap();
    let task_dir = out.path().join("smoke-forward-1");
    let log = std::fs::read_to_string(task_dir.join("roslaunch.log")).unwrap_or_default();
    assert_eq!(
        over_ros.status.code(),
        Some(0),
        "{}\n{}\nroslaunch log:\n{log}",
        String::from_utf8_lossy(&over_ros.stdout),
        String::from_utf8_lossy(&over_ros.stderr)
    );
    let ros = result_line(&over_ros.stdout);

    for r in [&local, &ros] {
        assert_eq!(r["outcome"], "succeeded", "{r}");
        assert_eq!(r["success"], true, "{r}");
    }
    assert_eq!(ros["steps"], local["steps"], "in process {local}\nover ROS {ros}");
    let (a, b) = (&local["final_pose"], &ros["final_pose"]);
    let apart_m = (a[0].as_f64().unwrap() - b[0].as_f64().unwrap())
        .hypot(a[1].as_f64().unwrap() - b[1].as_f64().unwrap());
    assert!(apart_m < 0.15, "final positions {apart_m:.3} m apart: in process {local}\nover ROS {ros}");
    // The graph's own outputs are kept per task, beside the eval's images.
    for file in ["summary.json", "map.png", "vln_sim.yaml", "roslaunch.log"] {
        assert!(task_dir.join(file).is_file(), "{file} missing");
    }
    assert!(out.path().join("smoke-forward-1_trajectory.png").is_file());
}
