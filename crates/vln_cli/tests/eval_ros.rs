//! `vln eval --ros` against the in-process run on the same short tasks: the real nodes under
//! roslaunch (on a private roscore) and the lockstep cores must give the same outcome and nearly
//! the same number of steps.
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
    dir.join("text_encoder_lexical.onnx").display().to_string()
}

fn result_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    let text = String::from_utf8_lossy(stdout);
    text.lines().filter(|l| l.starts_with('{')).map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// Five short tasks of different kinds (pure motion, a turn then motion, front of, go to, right
/// of) under the default profile `paper_locobot`, in process and on the real nodes: the same
/// outcome, and no more steps over ROS. The steps are not equal: in process habitat-sim's
/// LoCoBot actuation noise is drawn per discrete step, while the ROS simulator executes the
/// bridge's velocity commands exactly (only its odometry, depth and latency are noisy), so
/// over ROS the base needs fewer corrections.
#[test]
fn the_real_nodes_and_the_in_process_cores_agree_on_five_kinds_of_task() {
    let tasks = repo().join("tests/tasks/agreement.yaml");
    let tasks = tasks.to_str().unwrap();
    let model = text_model();
    let common = ["eval", "--tasks", tasks, "--profile", "paper_locobot", "--text-model", &model];
    let in_process = Command::new(VLN).args(common).output().unwrap();
    assert_eq!(in_process.status.code(), Some(0), "{}", String::from_utf8_lossy(&in_process.stderr));
    let local = result_lines(&in_process.stdout);
    assert_eq!(local.len(), 5, "{}", String::from_utf8_lossy(&in_process.stdout));

    let master = RosMaster::start().unwrap();
    let out = tempfile::tempdir().unwrap();
    let mut args = common.to_vec();
    args.extend(["--ros", "--out", out.path().to_str().unwrap()]);
    let over_ros = master.run_tool(VLN, &args, Duration::from_secs(900)).unwrap();
    let first_log =
        std::fs::read_to_string(out.path().join("agree-forward-1/roslaunch.log")).unwrap_or_default();
    assert_eq!(
        over_ros.status.code(),
        Some(0),
        "{}\n{}\nroslaunch log:\n{first_log}",
        String::from_utf8_lossy(&over_ros.stdout),
        String::from_utf8_lossy(&over_ros.stderr)
    );
    let ros = result_lines(&over_ros.stdout);
    assert_eq!(ros.len(), 5);
    let mut table = String::new();
    for (l, r) in local.iter().zip(&ros) {
        table.push_str(&format!(
            "{:<24} {:>10} {:>10} {:>4} {:>4} {:>6.3} {:>6.3}\n",
            l["task"].as_str().unwrap(),
            l["outcome"].as_str().unwrap(),
            r["outcome"].as_str().unwrap(),
            l["steps"],
            r["steps"],
            l["dist_to_goal_m"].as_f64().unwrap_or(f64::NAN),
            r["dist_to_goal_m"].as_f64().unwrap_or(f64::NAN),
        ));
    }
    println!("task / outcome in process, over ROS / steps / distance to goal\n{table}");
    for (l, r) in local.iter().zip(&ros) {
        assert_eq!(l["task"], r["task"]);
        assert_eq!(l["outcome"], r["outcome"], "{table}");
        let (a, b) = (l["steps"].as_f64().unwrap(), r["steps"].as_f64().unwrap());
        // Over ROS the base executes each step exactly, so it needs no more steps than in process
        // (where every step carries habitat's noise) and not far fewer (measured: 4-12 against 6-24).
        assert!(b <= a + 3.0 && b >= 0.4 * a, "steps {a} in process vs {b} over ROS\n{table}");
        let id = r["task"].as_str().unwrap();
        // The graph's own outputs are kept per task, beside the eval's images.
        for file in ["summary.json", "map.png", "profile.yaml", "roslaunch.log"] {
            assert!(out.path().join(id).join(file).is_file(), "{id}: {file} missing");
        }
        assert!(out.path().join(format!("{id}_trajectory.png")).is_file());
    }
    let (a, b) = (&local[0]["final_pose"], &ros[0]["final_pose"]);
    let apart_m = (a[0].as_f64().unwrap() - b[0].as_f64().unwrap())
        .hypot(a[1].as_f64().unwrap() - b[1].as_f64().unwrap());
    assert!(apart_m < 0.4, "forward 1 m: final positions {apart_m:.3} m apart\n{table}");
}
