//! Debian's ROS tools see every vln_msgs type (through ROS_PACKAGE_PATH and the genpy bindings
//! that scripts/setup.sh makes): `rosmsg show`, `rossrv show`, and the Python classes that
//! `rostopic echo` and python3-rosbag load.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::process::Command;

use vln_testkit::{repo_root, ros_env};

fn names(dir: &str, ext: &str) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(repo_root().join("msg/vln_msgs").join(dir))
        .unwrap()
        .filter_map(|e| {
            let path = e.unwrap().path();
            (path.extension()?.to_str()? == ext)
                .then(|| path.file_stem().unwrap().to_string_lossy().into_owned())
        })
        .collect();
    names.sort();
    names
}

fn tool(program: &str, args: &[&str]) -> String {
    let log = tempfile::tempdir().unwrap();
    let out =
        Command::new(program).args(args).envs(ros_env("http://localhost:1/", log.path())).output().unwrap();
    assert!(out.status.success(), "{program} {args:?} failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn every_message_and_service_is_known_to_the_ros_tools() {
    let msgs = names("msg", "msg");
    let srvs = names("srv", "srv");
    assert!(msgs.len() >= 5 && srvs.len() >= 2, "{msgs:?} {srvs:?}");
    for name in &msgs {
        let shown = tool("/usr/bin/rosmsg", &["show", &format!("vln_msgs/{name}")]);
        assert!(!shown.trim().is_empty(), "rosmsg show vln_msgs/{name} printed nothing");
    }
    for name in &srvs {
        let shown = tool("/usr/bin/rossrv", &["show", &format!("vln_msgs/{name}")]);
        assert!(shown.contains("---"), "rossrv show vln_msgs/{name}: {shown}");
    }
    // The Python classes rostopic and rosbag use must match the Rust definitions' MD5 sums.
    let script = format!(
        "import vln_msgs.msg as m, vln_msgs.srv as s\n{}\n{}",
        msgs.iter().map(|n| format!("print('{n}', m.{n}._md5sum)")).collect::<Vec<_>>().join("\n"),
        srvs.iter().map(|n| format!("print('{n}', s.{n}._md5sum)")).collect::<Vec<_>>().join("\n"),
    );
    let printed = tool("/usr/bin/python3", &["-c", &script]);
    let md5 = |name: &str| {
        printed
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no md5 for {name} in {printed}"))
            .to_owned()
    };
    use rosrust::Message;
    use vln_msgs::vln_msgs as vm;
    assert_eq!(md5("PointGoal"), vm::PointGoal::md5sum());
    assert_eq!(md5("Plan"), vm::Plan::md5sum());
    assert_eq!(md5("DiscreteAction"), vm::DiscreteAction::md5sum());
    assert_eq!(md5("EpisodeStatus"), vm::EpisodeStatus::md5sum());
    assert_eq!(md5("MacroAction"), vm::MacroAction::md5sum());
    assert_eq!(md5("QueryMap"), vm::QueryMap::md5sum());
    assert_eq!(md5("ParseInstruction"), vm::ParseInstruction::md5sum());
    assert_eq!(md5("WhereIs"), vm::WhereIs::md5sum());
}

/// The vendored Kobuki events keep the upstream MD5 sums (the real kobuki driver's publishers
/// would refuse a subscriber of a different definition), in Rust and in the genpy bindings.
#[test]
fn vendored_kobuki_events_match_the_upstream_md5_sums() {
    use rosrust::Message;
    use vln_msgs::kobuki_msgs as km;
    const BUMPER: &str = "ffe360cd50f14f9251d9844083e72ac5";
    const CLIFF: &str = "c5b106efbb1427a94f517c5e05f06295";
    assert_eq!(km::BumperEvent::md5sum(), BUMPER);
    assert_eq!(km::CliffEvent::md5sum(), CLIFF);
    let printed = tool(
        "/usr/bin/python3",
        &["-c", "import kobuki_msgs.msg as k\nprint(k.BumperEvent._md5sum, k.CliffEvent._md5sum)"],
    );
    assert_eq!(printed.split_whitespace().collect::<Vec<_>>(), [BUMPER, CLIFF]);
    let shown = tool("/usr/bin/rosmsg", &["show", "kobuki_msgs/CliffEvent"]);
    assert!(shown.contains("uint16 bottom"), "{shown}");
}
