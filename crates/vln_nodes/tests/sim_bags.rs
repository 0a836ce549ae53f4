//! The fixture bags of `tests/data/bags` (made by scripts/make_fixture_bags.sh through
//! launch/record.launch): Debian's `rosbag info` lists the topics and counts, `rosbag play` into a
//! rosrust subscriber delivers every message, the `rosbag` crate reads them back with the right
//! headers, stamps and frames, and recording the same script with the same seed twice gives the
//! same messages.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rosbag::{ChunkRecord, MessageRecord, RosBag};
use rosrust::RosMsg;
use vln_msgs::{nav_msgs, sensor_msgs, std_msgs, tf2_msgs};
use vln_testkit::{repo_root, RosMaster};

const LONG: Duration = Duration::from_secs(120);

fn bag_path(name: &str) -> PathBuf {
    repo_root().join("tests/data/bags").join(name)
}

/// Every message of a bag: (topic, record time ns, data), in file order.
fn read_bag(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bag = RosBag::new(path).unwrap();
    let mut topics = BTreeMap::new();
    let mut out = Vec::new();
    for record in bag.chunk_records() {
        if let ChunkRecord::Chunk(chunk) = record.unwrap() {
            assert_eq!(format!("{:?}", chunk.compression), "Lz4", "chunks must be lz4");
            for msg in chunk.messages() {
                match msg.unwrap() {
                    MessageRecord::Connection(c) => {
                        topics.insert(c.id, c.topic.to_owned());
                    }
                    MessageRecord::MessageData(m) => {
                        out.push((topics[&m.conn_id].clone(), m.time, m.data.to_vec()));
                    }
                }
            }
        }
    }
    out
}

fn decode<T: RosMsg>(data: &[u8]) -> T {
    T::decode(data).unwrap()
}

fn count(msgs: &[(String, u64, Vec<u8>)], topic: &str) -> usize {
    msgs.iter().filter(|m| m.0 == topic).count()
}

fn stamp_ns(h: &std_msgs::Header) -> u64 {
    u64::from(h.stamp.sec) * 1_000_000_000 + u64::from(h.stamp.nsec)
}

const CAMERA_TOPICS: [&str; 4] = [
    "/camera/color/image_raw",
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/color/camera_info",
    "/vln/sim/label_image",
];

/// Checks one bag's content; returns the number of frames.
fn check_bag(path: &Path, camera_rate_hz: f64) -> usize {
    let msgs = read_bag(path);
    let frames = count(&msgs, CAMERA_TOPICS[0]);
    assert!(frames >= 10, "{}: only {frames} frames", path.display());
    for t in CAMERA_TOPICS {
        assert_eq!(count(&msgs, t), frames, "{t}");
    }
    assert_eq!(count(&msgs, "/tf_static"), 1);
    assert_eq!(count(&msgs, "/vln/sim/label_names"), 1);
    let mut color_stamps = Vec::new();
    let mut depth_stamps = Vec::new();
    let mut odom_stamps = Vec::new();
    for (topic, time, data) in &msgs {
        match topic.as_str() {
            "/camera/color/image_raw"
            | "/vln/sim/label_image"
            | "/camera/aligned_depth_to_color/image_raw" => {
                let img: sensor_msgs::Image = decode(data);
                assert_eq!(img.header.frame_id, "camera_color_optical_frame");
                assert_eq!((img.width, img.height), (640, 480));
                assert!(stamp_ns(&img.header) <= *time, "recorded before it was stamped");
                if topic == "/camera/color/image_raw" {
                    vln_ros::images::decode_rgb(&img).unwrap();
                    color_stamps.push(stamp_ns(&img.header));
                } else if topic.ends_with("depth_to_color/image_raw") {
                    let d = vln_ros::images::decode_depth(&img).unwrap();
                    assert!(matches!(d.values, vln_ros::images::DepthValues::Millimetres(_)));
                    depth_stamps.push(stamp_ns(&img.header));
                } else {
                    assert_eq!(img.encoding, "mono16");
                }
            }
            "/camera/color/camera_info" => {
                let info: sensor_msgs::CameraInfo = decode(data);
                assert_eq!(info.header.frame_id, "camera_color_optical_frame");
                vln_ros::convert::intrinsics_from_camera_info(&info).unwrap();
            }
            "/odom" => {
                let o: nav_msgs::Odometry = decode(data);
                assert_eq!(
                    (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
                    ("odom", "base_footprint")
                );
                vln_ros::convert::pose_from_odometry(&o).unwrap();
                odom_stamps.push(stamp_ns(&o.header));
            }
            "/vln/sim/ground_truth" => {
                let o: nav_msgs::Odometry = decode(data);
                assert_eq!(
                    (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
                    ("world", "base_footprint")
                );
            }
            "/tf" => {
                let tf: tf2_msgs::TFMessage = decode(data);
                assert_eq!(tf.transforms.len(), 1);
                assert_eq!(
                    (tf.transforms[0].header.frame_id.as_str(), tf.transforms[0].child_frame_id.as_str()),
                    ("odom", "base_footprint")
                );
            }
            "/tf_static" => {
                let tf: tf2_msgs::TFMessage = decode(data);
                let pairs: Vec<(&str, &str)> = tf
                    .transforms
                    .iter()
                    .map(|t| (t.header.frame_id.as_str(), t.child_frame_id.as_str()))
                    .collect();
                assert_eq!(
                    pairs,
                    [("base_footprint", "camera_link"), ("camera_link", "camera_color_optical_frame")]
                );
                let z = tf.transforms[0].transform.translation.z;
                assert!((z - 0.53).abs() < 1e-9, "camera height {z}");
            }
            "/vln/sim/label_names" => {
                let names: Vec<String> =
                    serde_json::from_str(&decode::<std_msgs::String>(data).data).unwrap();
                assert!(names.iter().any(|n| n == "green chair"), "{names:?}");
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!(color_stamps, depth_stamps, "colour and depth must share stamps");
    let period_ns = (1e9 / camera_rate_hz).round() as u64;
    assert!(color_stamps.windows(2).all(|w| w[1] - w[0] == period_ns), "frames not at {camera_rate_hz} Hz");
    assert!(odom_stamps.windows(2).all(|w| w[1] > w[0]), "odometry stamps must increase");
    for s in &color_stamps {
        assert!(odom_stamps.binary_search(s).is_ok(), "no odometry at the frame stamp {s}");
    }
    frames
}

#[test]
fn fixture_bags_hold_every_topic_with_headers_stamps_and_frames() {
    let spin = check_bag(&bag_path("lab_spin.bag"), 2.0);
    let two = check_bag(&bag_path("lab_two_spins.bag"), 1.0);
    assert!(spin >= 20 && two >= 20, "{spin} / {two} frames");
}

#[test]
fn rosbag_info_lists_the_topics_and_counts() {
    let master = RosMaster::start().unwrap();
    let path = bag_path("lab_spin.bag");
    let msgs = read_bag(&path);
    let out = master.run_tool("/usr/bin/rosbag", &["info", "--yaml", path.to_str().unwrap()], LONG).unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info: serde_yaml::Value = serde_yaml::from_slice(&out.stdout).unwrap();
    assert_eq!(info["version"].as_f64(), Some(2.0));
    assert_eq!(info["compression"].as_str(), Some("lz4"));
    assert_eq!(info["messages"].as_u64(), Some(msgs.len() as u64));
    let topics = info["topics"].as_sequence().unwrap();
    let listed: BTreeMap<String, u64> = topics
        .iter()
        .map(|t| (t["topic"].as_str().unwrap().to_owned(), t["messages"].as_u64().unwrap()))
        .collect();
    let mut counted = BTreeMap::new();
    for (topic, _, _) in &msgs {
        *counted.entry(topic.clone()).or_insert(0u64) += 1;
    }
    assert_eq!(listed, counted);
    for t in CAMERA_TOPICS.iter().chain(&[
        "/odom",
        "/tf",
        "/tf_static",
        "/vln/sim/ground_truth",
        "/vln/sim/label_names",
    ]) {
        assert!(listed.contains_key(*t), "rosbag info does not list {t}");
    }
}

#[test]
fn rosbag_play_delivers_every_message_to_a_rosrust_subscriber() {
    let master = RosMaster::start().unwrap();
    let path = bag_path("lab_spin.bag");
    let msgs = read_bag(&path);
    let ros = rosrust::api::Ros::new("bag_play_test").unwrap();
    let topics = [
        "/camera/color/image_raw",
        "/camera/aligned_depth_to_color/image_raw",
        "/odom",
        "/vln/sim/ground_truth",
    ];
    let counters: Vec<Arc<AtomicUsize>> = topics.iter().map(|_| Arc::new(AtomicUsize::new(0))).collect();
    let odom_stamps = Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut subs = Vec::new();
    for (i, topic) in topics.iter().enumerate() {
        let c = counters[i].clone();
        if topic.starts_with("/camera") {
            subs.push(ros.subscribe(topic, 1000, move |_: sensor_msgs::Image| {
                c.fetch_add(1, Ordering::SeqCst);
            }));
        } else {
            let stamps = odom_stamps.clone();
            let is_odom = *topic == "/odom";
            subs.push(ros.subscribe(topic, 5000, move |m: nav_msgs::Odometry| {
                if is_odom {
                    stamps.lock().unwrap().push(stamp_ns(&m.header));
                }
                c.fetch_add(1, Ordering::SeqCst);
            }));
        }
    }
    // -d: wait after each advertise so the subscriber is connected before the first message;
    // a deep outgoing queue so that nothing is dropped on the sending side.
    let mut play = master
        .spawn("/usr/bin/rosbag", &["play", "-q", "-d", "1", "--queue", "2000", path.to_str().unwrap()])
        .unwrap();
    let out = play.wait_output(LONG).unwrap();
    assert!(out.status.success(), "rosbag play: {}", String::from_utf8_lossy(&out.stderr));
    for (i, topic) in topics.iter().enumerate() {
        let expected = count(&msgs, topic);
        let got = vln_testkit::wait_for(Duration::from_secs(10), || {
            let n = counters[i].load(Ordering::SeqCst);
            (n >= expected).then_some(n)
        });
        let stamps = odom_stamps.lock().unwrap();
        let gaps: Vec<(u64, u64)> =
            stamps.windows(2).filter(|w| w[1] - w[0] > 25_000_000).map(|w| (w[0], w[1])).collect();
        assert_eq!(
            got,
            Some(expected),
            "{topic}: {} of {expected} delivered (odom heard from {:?} to {:?}, gaps {gaps:?})",
            counters[i].load(Ordering::SeqCst),
            stamps.first(),
            stamps.last()
        );
    }
    drop(subs);
}

#[test]
fn the_same_seed_records_the_same_messages() {
    // Two short recordings through record.launch, as the fixture script makes them.
    let dir = tempfile::tempdir().unwrap();
    let record = |name: &str, seed: u32| {
        let master = RosMaster::start().unwrap();
        let bag = dir.path().join(name);
        let args = [
            "vln",
            "record.launch",
            &format!("bag:={}", bag.display()),
            "actions:=[move_forward, turn_left, turn_left]",
            "camera_rate_hz:=2.0",
            &format!("seed:={seed}"),
            "real_time_factor:=2.0",
        ];
        let mut launch = master.spawn("/usr/bin/roslaunch", &args).unwrap();
        let out = launch.wait_output(LONG).unwrap();
        assert!(out.status.success(), "roslaunch: {}", String::from_utf8_lossy(&out.stderr));
        // Only the messages: record times depend on when /clock reached the recorder.
        let mut by_topic: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
        for (topic, _, data) in read_bag(&bag) {
            by_topic.entry(topic).or_default().push(data);
        }
        by_topic
    };
    let a = record("a.bag", 5);
    let b = record("b.bag", 5);
    let c = record("c.bag", 6);
    assert!(a["/camera/color/image_raw"].len() >= 3, "{} frames", a["/camera/color/image_raw"].len());
    assert_eq!(a, b, "same seed, different messages");
    assert_ne!(a["/camera/aligned_depth_to_color/image_raw"], c["/camera/aligned_depth_to_color/image_raw"]);
}
