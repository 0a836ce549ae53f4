//! The `vln_sim` node on a private roscore: a test node sends velocity commands and the odometry
//! and ground truth move as the kinematics says (distance = speed x simulated time of motion), a
//! wall stops the base and the bumper reports it; `rostopic hz` sees the configured camera rate; a
//! script of discrete actions runs through the bridge's executor and the node exits at its end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use vln_msgs::{geometry_msgs, kobuki_msgs, nav_msgs, sensor_msgs};
use vln_ros::convert::yaw_from_quaternion;
use vln_testkit::{repo_root, RosMaster};

const NODE: &str = env!("CARGO_BIN_EXE_vln_sim");
const LONG: Duration = Duration::from_secs(60);

fn load_params(master: &RosMaster, yaml: &str) {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(yaml.as_bytes()).unwrap();
    let path = file.path().to_str().unwrap().to_owned();
    let out = master.run_tool("/usr/bin/rosparam", &["load", &path, "/vln_sim"], LONG).unwrap();
    assert!(out.status.success(), "rosparam load: {}", String::from_utf8_lossy(&out.stderr));
}

/// Parameters of a noise-free lab run starting at (x, y, yaw).
fn noise_free_params(x: f64, y: f64, yaw_deg: f64, extra: &str) -> String {
    let world = repo_root().join("config/worlds/lab.yaml");
    format!(
        "world: {}\nstart: {{x_m: {x}, y_m: {y}, yaw_deg: {yaw_deg}}}\ncamera_rate_hz: 5.0\nodom_rate_hz: 50.0\n\
         sim:\n  seed: 3\n  depth_noise: {{sigma_at_1m_m: 0.0, edge_dropout_prob: 0.0, random_dropout_prob: 0.0}}\n  \
         actuation: {{forward_noise_std_m: 0.0, forward_yaw_noise_std_deg: 0.0, turn_noise_std_deg: 0.0}}\n  \
         odometry: {{translation_noise_frac: 0.0, rotation_noise_frac: 0.0, yaw_noise_rad_per_m: 0.0}}\n{extra}",
        world.display()
    )
}

/// Everything the test node heard.
#[derive(Default)]
struct Heard {
    odom: Vec<nav_msgs::Odometry>,
    truth: Vec<nav_msgs::Odometry>,
    bumper: Vec<(u8, u8)>,
    color: Vec<sensor_msgs::Image>,
}

fn listen(ros: &rosrust::api::Ros, heard: &Arc<Mutex<Heard>>) -> Vec<rosrust::Subscriber> {
    let (h1, h2, h3, h4) = (heard.clone(), heard.clone(), heard.clone(), heard.clone());
    vec![
        ros.subscribe("/odom", 1000, move |m: nav_msgs::Odometry| h1.lock().unwrap().odom.push(m)).unwrap(),
        ros.subscribe("/vln/sim/ground_truth", 1000, move |m: nav_msgs::Odometry| {
            h2.lock().unwrap().truth.push(m)
        })
        .unwrap(),
        ros.subscribe("/mobile_base/events/bumper", 100, move |m: kobuki_msgs::BumperEvent| {
            h3.lock().unwrap().bumper.push((m.bumper, m.state))
        })
        .unwrap(),
        ros.subscribe("/camera/color/image_raw", 100, move |m: sensor_msgs::Image| {
            h4.lock().unwrap().color.push(m)
        })
        .unwrap(),
    ]
}

fn twist(linear: f64, angular: f64) -> geometry_msgs::Twist {
    let mut t = geometry_msgs::Twist::default();
    t.linear.x = linear;
    t.angular.z = angular;
    t
}

/// Publishes `cmd` at 20 Hz (wall) until `until` says stop or `timeout` passes.
fn drive(
    publisher: &rosrust::Publisher<geometry_msgs::Twist>,
    cmd: geometry_msgs::Twist,
    timeout: Duration,
    mut until: impl FnMut() -> bool,
) {
    let start = Instant::now();
    while start.elapsed() < timeout && !until() {
        publisher.send(cmd.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn stamp_s(h: &vln_msgs::std_msgs::Header) -> f64 {
    f64::from(h.stamp.sec) + f64::from(h.stamp.nsec) * 1e-9
}

#[test]
fn twist_moves_the_base_as_the_kinematics_says_and_a_wall_stops_it() {
    let master = RosMaster::start().unwrap();
    // Facing west towards the cabinet (its east face at x = 0.55 m, y 2.0..3.2): contact when the
    // base's centre is one radius (0.18 m) from the face.
    load_params(&master, &noise_free_params(1.5, 3.0, 180.0, ""));
    let _node = master.spawn(NODE, &[]).unwrap();
    let ros = rosrust::api::Ros::new("sim_node_test").unwrap();
    let heard = Arc::new(Mutex::new(Heard::default()));
    let _subs = listen(&ros, &heard);
    let cmd = ros.publish::<geometry_msgs::Twist>("/mobile_base/commands/velocity", 10).unwrap();
    assert!(
        vln_testkit::wait_for(LONG, || (cmd.subscriber_count() > 0
            && !heard.lock().unwrap().odom.is_empty())
        .then_some(()))
        .is_some(),
        "vln_sim never connected"
    );

    // Drive west at 0.3 m/s until the bumper reports a contact (0.77 m: about 2.6 s).
    drive(&cmd, twist(0.3, 0.0), Duration::from_secs(20), || !heard.lock().unwrap().bumper.is_empty());
    // Keep pushing against the cabinet: the base must not move.
    drive(&cmd, twist(0.3, 0.0), Duration::from_millis(600), || false);
    let h = heard.lock().unwrap();
    assert_eq!(
        h.bumper.first(),
        Some(&(kobuki_msgs::BumperEvent::CENTER, kobuki_msgs::BumperEvent::PRESSED))
    );
    let last = h.truth.last().unwrap();
    let x = last.pose.pose.position.x;
    assert!((x - (0.55 + 0.18)).abs() < 0.005, "stopped at x = {x}, expected the cabinet face + radius");
    assert!((last.pose.pose.position.y - 3.0).abs() < 1e-6, "drifted sideways");
    // Distance = speed x simulated time of motion: each odometry step is 1/50 s long.
    let moving = h.odom.iter().filter(|o| (o.twist.twist.linear.x - 0.3).abs() < 1e-6).count();
    let travelled = 1.5 - x;
    let full_steps = travelled / (0.3 * 0.02);
    assert!(
        (moving as f64 - full_steps).abs() <= 1.0 + 1e-9,
        "{moving} odometry steps at 0.3 m/s for {travelled} m ({full_steps} steps expected)"
    );
    // Noise-free odometry is the ground truth seen from the start pose (facing west: odom x = 1.5 - x).
    let o = h.odom.last().unwrap();
    assert!(
        (o.pose.pose.position.x - travelled).abs() < 1e-6,
        "odom x {} vs {travelled}",
        o.pose.pose.position.x
    );
    assert_eq!((o.header.frame_id.as_str(), o.child_frame_id.as_str()), ("odom", "base_footprint"));
    assert_eq!((last.header.frame_id.as_str(), last.child_frame_id.as_str()), ("world", "base_footprint"));
    let in_contact = h.odom.iter().rev().take(10).all(|o| o.twist.twist.linear.x.abs() < 1e-9);
    assert!(in_contact, "odometry reports motion while pushing against the cabinet");
    let odom_before_turn = h.odom.len();
    drop(h);

    // Turn in place at 0.5 rad/s: the bumper is released and the heading changes by rate x time.
    drive(&cmd, twist(0.0, 0.5), Duration::from_millis(1500), || false);
    std::thread::sleep(Duration::from_millis(1000)); // the command times out (0.6 s) and the base stops
    let h = heard.lock().unwrap();
    assert_eq!(
        h.bumper.get(1),
        Some(&(kobuki_msgs::BumperEvent::CENTER, kobuki_msgs::BumperEvent::RELEASED))
    );
    let turning =
        h.odom[odom_before_turn..].iter().filter(|o| (o.twist.twist.angular.z - 0.5).abs() < 1e-9).count();
    let yaw0 = std::f64::consts::PI;
    let yaw1 = yaw_from_quaternion(&h.truth.last().unwrap().pose.pose.orientation);
    let turned = vln_core::wrap_angle(yaw1 - yaw0);
    assert!(turning > 10, "only {turning} turning steps");
    assert!((turned - 0.5 * 0.02 * turning as f64).abs() < 1e-6, "turned {turned} rad in {turning} steps");
    assert!(
        h.odom.last().unwrap().twist.twist.angular.z == 0.0,
        "the base kept turning after the command timed out"
    );
    // Stamps of /odom advance in 1/50 s steps of simulated time.
    let stamps: Vec<f64> = h.odom.iter().map(|o| stamp_s(&o.header)).collect();
    assert!(stamps.windows(2).all(|w| ((w[1] - w[0]) - 0.02).abs() < 1e-6), "odometry stamps are not 50 Hz");
}

#[test]
fn rostopic_hz_sees_the_configured_camera_rate_in_simulated_time() {
    let master = RosMaster::start().unwrap();
    // Twice as fast as real time: 4 Hz of simulated time is 8 Hz of wall time.
    load_params(&master, &noise_free_params(4.0, 3.0, 0.0, "camera_rate_hz: 4.0\nreal_time_factor: 2.0\n"));
    let out = master.run_tool("/usr/bin/rosparam", &["set", "/use_sim_time", "true"], LONG).unwrap();
    assert!(out.status.success());
    let _node = master.spawn(NODE, &[]).unwrap();
    // rostopic hz follows /clock when /use_sim_time is set.
    let mut hz = master.spawn("/usr/bin/rostopic", &["hz", "-w", "20", "/camera/color/image_raw"]).unwrap();
    std::thread::sleep(Duration::from_secs(12));
    let out = hz.interrupt(Duration::from_secs(10)).unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let rates: Vec<f64> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("average rate: "))
        .filter_map(|r| r.trim().parse().ok())
        .collect();
    let last = *rates.last().unwrap_or_else(|| panic!("no rate in: {text}"));
    assert!((last - 4.0).abs() < 0.2, "rostopic hz (simulated time): {last} Hz, configured 4 Hz\n{text}");
}

#[test]
fn a_script_runs_through_the_executor_and_the_node_exits() {
    let master = RosMaster::start().unwrap();
    let extra = "script:\n  actions: [move_forward, move_forward, turn_left, turn_left, stop]\n  pause_s: 0.2\n  tail_s: 0.5\n  on_end: exit\nreal_time_factor: 4.0\n";
    load_params(&master, &noise_free_params(4.0, 3.0, 0.0, extra));
    let ros = rosrust::api::Ros::new("sim_script_test").unwrap();
    let heard = Arc::new(Mutex::new(Heard::default()));
    let _subs = listen(&ros, &heard);
    let mut node = master.spawn(NODE, &[]).unwrap();
    let out = node.wait_output(LONG).unwrap();
    assert!(out.status.success(), "vln_sim failed: {}", String::from_utf8_lossy(&out.stderr));
    std::thread::sleep(Duration::from_millis(300));
    let h = heard.lock().unwrap();
    let last = h.truth.last().expect("no ground truth heard");
    let p = &last.pose.pose;
    // Two forward steps of 0.25 m (the executor's tolerance is 1 cm), then 30 deg to the left.
    assert!((p.position.x - 4.5).abs() < 0.02, "x = {}", p.position.x);
    assert!((p.position.y - 3.0).abs() < 0.02, "y = {}", p.position.y);
    let yaw = yaw_from_quaternion(&p.orientation).to_degrees();
    assert!((yaw - 30.0).abs() < 1.0, "yaw = {yaw} deg");
    assert!(!h.color.is_empty(), "no camera frames during the script");
}
