//! The mapper node refuses `pose_correction.enabled: true` at start-up, naming the parameter:
//! it does not publish `map -> odom` yet, and a corrected map handed to the localizer and the
//! controller as if it were in `odom` would put goals in the wrong place.
#![allow(clippy::unwrap_used)]

use std::time::Duration;

use vln_testkit::{workspace_binary, RosMaster};

#[test]
fn the_node_refuses_pose_correction_until_it_publishes_map_to_odom() {
    let master = RosMaster::start().unwrap();
    let set = master
        .run_tool(
            "/usr/bin/rosparam",
            &["set", "/vln_mapper/pose_correction", "{enabled: true}"],
            Duration::from_secs(30),
        )
        .unwrap();
    assert!(set.status.success(), "{}", String::from_utf8_lossy(&set.stderr));
    let mut node = master.spawn(workspace_binary("vln_mapper").unwrap(), &[]).unwrap();
    let out = node.wait_output(Duration::from_secs(60)).unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(!out.status.success(), "the node ran: {text}");
    assert!(text.contains("pose_correction.enabled") && text.contains("map -> odom"), "{text}");
}
