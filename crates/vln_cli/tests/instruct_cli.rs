//! `vln instruct` against a real roscore and the real `vln_parser` node: a refused instruction
//! ends with exit code 2 and the parser's reason; a valid one prints the plan, and with no
//! localizer running to report progress, the command times out with exit code 3 and still writes
//! its summary.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::time::Duration;

use vln_testkit::{workspace_binary, NodeProcess, RosMaster};

const VLN: &str = env!("CARGO_BIN_EXE_vln");
const LONG: Duration = Duration::from_secs(60);

fn start_parser(master: &RosMaster) -> NodeProcess {
    let parser = workspace_binary("vln_parser").unwrap();
    master.spawn(parser, &[]).unwrap()
}

#[test]
fn instruct_reports_a_refusal_and_a_timeout_with_their_exit_codes() {
    let master = RosMaster::start().unwrap();
    let _parser = start_parser(&master);

    let refused = master
        .run_tool(VLN, &["instruct", "--timeout-s", "30", "colourless green ideas sleep"], LONG)
        .unwrap();
    let stdout = String::from_utf8_lossy(&refused.stdout);
    assert_eq!(
        refused.status.code(),
        Some(2),
        "stdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert!(stdout.contains("refused"), "{stdout}");

    let out_dir = tempfile::tempdir().unwrap();
    let out_arg = out_dir.path().to_str().unwrap();
    let timed_out = master
        .run_tool(VLN, &["instruct", "--timeout-s", "3", "--out", out_arg, "Move forward 1 meter."], LONG)
        .unwrap();
    let stdout = String::from_utf8_lossy(&timed_out.stdout);
    assert_eq!(
        timed_out.status.code(),
        Some(3),
        "stdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&timed_out.stderr)
    );
    assert!(stdout.contains("plan (rules): move_forward(1 m)"), "{stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["outcome"], "timeout");
    assert_eq!(summary["plan"][0], "move_forward(1 m)");
}

#[test]
fn instruct_says_when_no_parser_is_running() {
    let master = RosMaster::start().unwrap();
    let out = master.run_tool(VLN, &["instruct", "--wait-s", "1", "Move forward 1 meter."], LONG).unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("is vln_parser running"), "{stderr}");
}

#[test]
fn bad_durations_are_usage_errors_not_panics() {
    // No master is needed: the arguments are refused before anything starts.
    for (flag, value) in
        [("--timeout-s", "-1"), ("--wait-s", "nan"), ("--timeout-s", "inf"), ("--wait-s", "soon")]
    {
        let out = std::process::Command::new(VLN)
            .args(["instruct", flag, value, "Move forward."])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(flag) && !stderr.contains("panicked"), "{flag} {value}: {stderr}");
    }
    let out = std::process::Command::new(VLN).args(["--version"]).output().unwrap();
    let version = String::from_utf8_lossy(&out.stdout);
    // Which commit and which cargo build: a user can tell what roslaunch starts.
    assert!(version.contains("commit ") && version.contains(" build)"), "{version}");
}
