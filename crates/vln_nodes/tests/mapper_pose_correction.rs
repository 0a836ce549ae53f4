//! The mapper node with `pose_correction.enabled: true` publishes REP-105's `map -> odom` on `/tf`
//! (identity before its first correction) and stops cleanly; with it off, nothing is published
//! there. The closed loop under wheel slip: crates/vln_cli/tests/eval_ros.rs.
#![allow(clippy::unwrap_used)]

use std::time::Duration;

use vln_testkit::{workspace_binary, RosMaster};

fn echo_tf(master: &RosMaster) -> String {
    let out =
        master.run_tool("/usr/bin/rostopic", &["echo", "-n", "1", "/tf"], Duration::from_secs(20)).unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn mapper_with(master: &RosMaster, enabled: bool) -> vln_testkit::NodeProcess {
    let params = format!("{{encoder: none, save_path: '', pose_correction: {{enabled: {enabled}}}}}");
    let set = master
        .run_tool("/usr/bin/rosparam", &["set", "/vln_mapper", &params], Duration::from_secs(30))
        .unwrap();
    assert!(set.status.success(), "{}", String::from_utf8_lossy(&set.stderr));
    master.spawn(workspace_binary("vln_mapper").unwrap(), &[]).unwrap()
}

#[test]
fn the_node_publishes_map_to_odom_only_with_pose_correction() {
    let master = RosMaster::start().unwrap();
    let mut node = mapper_with(&master, true);
    let tf = echo_tf(&master);
    assert!(tf.contains("frame_id: \"map\"") && tf.contains("child_frame_id: \"odom\""), "{tf}");
    assert!(tf.contains("w: 1.0"), "identity before any correction: {tf}");
    let out = node.interrupt(Duration::from_secs(20)).unwrap();
    let log = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(log.contains("publishing map -> odom"), "{log}");

    // Without correction: once the node serves its query (advertised after every publisher),
    // nobody publishes /tf.
    let mut off = mapper_with(&master, false);
    let served = vln_testkit::wait_for(Duration::from_secs(30), || {
        let out = master.run_tool("/usr/bin/rosservice", &["list"], Duration::from_secs(10)).ok()?;
        String::from_utf8_lossy(&out.stdout).contains("/vln/vlmap/query").then_some(())
    });
    assert!(served.is_some(), "the mapper did not come up");
    let topics = master.run_tool("/usr/bin/rostopic", &["list"], Duration::from_secs(10)).unwrap();
    let topics = String::from_utf8_lossy(&topics.stdout).into_owned();
    assert!(topics.contains("/vln/vlmap/occupancy") && !topics.lines().any(|l| l == "/tf"), "{topics}");
    assert!(off.is_running(), "the node runs without correction");
    off.interrupt(Duration::from_secs(20)).unwrap();
}
