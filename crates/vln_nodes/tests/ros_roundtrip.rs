//! Proves the ROS plumbing end to end on a private, real roscore: rosrust publishes a vln_msgs
//! message and a sensor_msgs/Image that Debian's `rostopic echo` decodes, and a rosrust
//! subscriber receives what `rostopic pub` sends.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns panic on purpose

use std::sync::mpsc;
use std::time::Duration;

use vln_msgs::{sensor_msgs, vln_msgs as vm};
use vln_testkit::RosMaster;

fn echo_once(master: &RosMaster, topic: &str) -> vln_testkit::NodeProcess {
    master.spawn("/usr/bin/rostopic", &["echo", "-n", "1", topic]).unwrap()
}

#[test]
fn rosrust_and_the_rostopic_cli_understand_each_other() {
    let master = RosMaster::start().unwrap();
    let ros = rosrust::api::Ros::new("vln_roundtrip_test").unwrap();

    // rosrust -> rostopic echo, for a custom and a standard message.
    let goal_pub = ros.publish::<vm::PointGoal>("/vln/goal", 10).unwrap();
    let image_pub = ros.publish::<sensor_msgs::Image>("/camera/color/image_raw", 10).unwrap();
    let mut goal_echo = echo_once(&master, "/vln/goal");
    let mut image_echo = echo_once(&master, "/camera/color/image_raw");
    let goal = vm::PointGoal { rho_m: 1.25, phi_rad: -0.5, action_index: 3, ..Default::default() };
    let image = sensor_msgs::Image {
        height: 2,
        width: 3,
        encoding: "rgb8".into(),
        step: 9,
        data: (0..18).collect(),
        ..Default::default()
    };
    // Publish until both echoes have seen a message (they subscribe some time after starting).
    let mut outputs = Vec::new();
    for echo in [&mut goal_echo, &mut image_echo] {
        let out = loop {
            goal_pub.send(goal.clone()).unwrap();
            image_pub.send(image.clone()).unwrap();
            if !echo.is_running() {
                break echo.wait_output(Duration::from_secs(5)).unwrap();
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        assert!(out.status.success(), "rostopic echo failed: {}", String::from_utf8_lossy(&out.stderr));
        outputs.push(String::from_utf8_lossy(&out.stdout).into_owned());
    }
    assert!(outputs[0].contains("rho_m: 1.25"), "{}", outputs[0]);
    assert!(outputs[0].contains("phi_rad: -0.5"), "{}", outputs[0]);
    assert!(outputs[0].contains("action_index: 3"), "{}", outputs[0]);
    assert!(outputs[1].contains("encoding: \"rgb8\""), "{}", outputs[1]);
    assert!(outputs[1].contains("width: 3"), "{}", outputs[1]);

    // rostopic pub -> rosrust subscriber.
    let (tx, rx) = mpsc::channel();
    let _sub = ros
        .subscribe("/vln/action", 10, move |msg: vm::DiscreteAction| {
            let _ = tx.send(msg);
        })
        .unwrap();
    let _pub = master
        .spawn(
            "/usr/bin/rostopic",
            &[
                "pub",
                "-r",
                "5",
                "/vln/action",
                "vln_msgs/DiscreteAction",
                "{action: 2, step: 7, turn_rad: 0.26, reason: 'hello'}",
            ],
        )
        .unwrap();
    let msg = rx.recv_timeout(Duration::from_secs(30)).expect("no message from rostopic pub");
    assert_eq!(msg.action, vm::DiscreteAction::TURN_LEFT);
    assert_eq!(msg.step, 7);
    assert!((msg.turn_rad - 0.26).abs() < 1e-12);
    assert_eq!(msg.reason, "hello");
}
