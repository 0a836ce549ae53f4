//! End to end on a real roscore: `roslaunch vln sim.launch` starts the simulated LoCoBot in the
//! lab and the five nodes (parser, mapper with ground-truth semantics, localizer, controller with
//! the map planner, bridge driving the simulator through Twist), `vln instruct` gives a short
//! landmark instruction, and the robot must report success and stop, by the simulator's ground
//! truth, next to the landmark.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::time::Duration;

use vln_testkit::{repo_root, workspace_binary, RosMaster};

#[test]
fn the_robot_goes_to_the_box_through_all_five_nodes() {
    let master = RosMaster::start().unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    // The graph logs to the screen: into a file (a pipe nobody reads would stall the nodes).
    let log = repo_root().join("out/ci/e2e_roslaunch.log");
    std::fs::create_dir_all(log.parent().unwrap()).unwrap();
    // The box is 55 deg to the left, out of the camera's view: the robot must look around once.
    let args =
        ["vln", "sim.launch", "world:=lab", "seed:=3", "start_x:=4.0", "start_y:=3.0", "start_yaw_deg:=-90"];
    let mut launch = master.spawn_logged("/usr/bin/roslaunch", &args, &log).unwrap();
    let vln = workspace_binary("vln").unwrap();
    let run = master
        .run_tool(
            vln.to_str().unwrap(),
            &["instruct", "--timeout-s", "600", "--out", out_dir.path().to_str().unwrap(), "Go to the box."],
            Duration::from_secs(700),
        )
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    assert!(launch.is_running(), "roslaunch ended early:\n{}", digest(&log));
    if run.status.code() != Some(0) {
        // Stop the graph first so the nodes' closing lines (the mapper's frame counts) are in the log.
        let _ = launch.interrupt(Duration::from_secs(20));
        panic!(
            "vln instruct exited {:?}:\n{stdout}\n{}\nthe nodes' log ({}):\n{}",
            run.status.code(),
            String::from_utf8_lossy(&run.stderr),
            log.display(),
            digest(&log)
        );
    }
    assert!(stdout.contains("plan (rules): move_to(box)"), "{stdout}");
    assert!(stdout.contains("succeeded"), "{stdout}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.path().join("summary.json")).unwrap()).unwrap();
    let trajectory = summary["trajectory_in_world"].as_array().expect("ground-truth trajectory");
    assert!(trajectory.len() > 5, "the robot hardly moved: {trajectory:?}");
    let last = trajectory.last().unwrap();
    let (x, y) = (last[0].as_f64().unwrap(), last[1].as_f64().unwrap());
    // The box (config/worlds/lab.yaml) is centred at (5.6, 1.9), 0.5 m x 0.4 m: the robot stands
    // beside it, not in it and not far from it.
    let from_box_m = (x - 5.6).hypot(y - 1.9);
    assert!(
        from_box_m < 1.0 && from_box_m > 0.3,
        "stopped at ({x:.2}, {y:.2}), {from_box_m:.2} m from the box centre"
    );
    for file in ["map.png", "trajectory.png", "summary.json"] {
        assert!(out_dir.path().join(file).is_file(), "{file} not written");
    }
    let _ = launch.interrupt(Duration::from_secs(20));
}

#[test]
fn with_encoder_onnx_the_robot_goes_to_the_green_chair_on_the_onnx_path() {
    // sim.launch encoder:=onnx out of the box: the generated palette encoder (the exported LSeg's
    // fixed 480 x 480 input, C = 512) on the rendered colour images, in the mapper's encoder thread,
    // with the 512-d generated text encoder in the mapper and the localizer.
    let master = RosMaster::start().unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    let log = repo_root().join("out/ci/e2e_onnx_roslaunch.log");
    std::fs::create_dir_all(log.parent().unwrap()).unwrap();
    let args = ["vln", "sim.launch", "world:=lab", "seed:=4", "encoder:=onnx"];
    let mut launch = master.spawn_logged("/usr/bin/roslaunch", &args, &log).unwrap();
    let vln = workspace_binary("vln").unwrap();
    let run = master
        .run_tool(
            vln.to_str().unwrap(),
            &[
                "instruct",
                "--timeout-s",
                "600",
                "--out",
                out_dir.path().to_str().unwrap(),
                "Go to the green chair.",
            ],
            Duration::from_secs(700),
        )
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let _ = launch.interrupt(Duration::from_secs(20));
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(
        run.status.code() == Some(0) && stdout.contains("succeeded"),
        "vln instruct exited {:?}:\n{stdout}\n{}\nthe nodes' log ({}):\n{}",
        run.status.code(),
        String::from_utf8_lossy(&run.stderr),
        log.display(),
        digest(&log)
    );
    assert!(
        text.contains("visual encoder loaded") && text.contains("visual_encoder_palette480.onnx"),
        "{}",
        digest(&log)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.path().join("summary.json")).unwrap()).unwrap();
    let last =
        summary["trajectory_in_world"].as_array().expect("ground-truth trajectory").last().cloned().unwrap();
    let (x, y) = (last[0].as_f64().unwrap(), last[1].as_f64().unwrap());
    // The green chair (config/worlds/lab.yaml) stands at (5.3, 3.7), 0.5 m square.
    let from_chair_m = (x - 5.3).hypot(y - 3.7);
    assert!(
        from_chair_m < 1.0 && from_chair_m > 0.3,
        "stopped at ({x:.2}, {y:.2}), {from_chair_m:.2} m from the chair"
    );
}

/// The lines of the graph's log that explain a failure: warnings, errors and the nodes'
/// readiness and closing lines (a CI run keeps nothing else).
fn digest(log: &std::path::Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_else(|e| format!("(log unreadable: {e})"));
    let keep = ["WARN", "ERROR", "ready", "stopping", "found", "plan ", "process has died", "rate"];
    text.lines().filter(|l| keep.iter().any(|k| l.contains(k))).collect::<Vec<_>>().join("\n")
}
