//! The `vln_mapper` node on a private roscore, fed by the simulated LoCoBot (vln_sim core) driving
//! through the lab, published from this test with rosrust and recorded with Debian's rosbag:
//! - the occupancy map's obstacle cells match the world's walls and furniture (IoU over the seen
//!   area, ground-truth pose), each object's label covers its footprint (per-object accuracy);
//! - every bad input (wrong encodings, a colour image not of the camera's size, missing CameraInfo, NaN and
//!   zero depth, an odometry gap, a dropped image) is logged once with its reason and skipped, and
//!   the node keeps running with a correct map;
//! - the map saved by ~save and the one saved at shutdown load back identical;
//! - `vln map --bag` on the recorded bag builds the same occupancy, and with drifting odometry
//!   the figures degrade gracefully.
//!
//! One master per test binary (rosrust reads ROS_MASTER_URI once), so this file has one test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use vln_core::{Cell, Occupancy, Pose2, Stamp};
use vln_mapper::VlMap;
use vln_models::{OnnxTextEncoder, TextEncoder, TextEncoderConfig};
use vln_msgs::{geometry_msgs, nav_msgs, sensor_msgs, std_msgs, std_srvs, tf2_msgs, vln_msgs as vm};
use vln_ros::convert::{camera_info_from_intrinsics, quaternion_from_yaw};
use vln_ros::images;
use vln_sim::{DiscreteAction, Shape, SimConfig, Simulator, World};
use vln_testkit::{repo_root, RosMaster};

const NODE: &str = env!("CARGO_BIN_EXE_vln_mapper");
const LONG: Duration = Duration::from_secs(60);
const RES: f64 = 0.05;
const FLOOR_MARGIN: f64 = 0.05;
const ROBOT_HEIGHT: f64 = 0.65;

fn text_model() -> std::path::PathBuf {
    repo_root().join("models/generated/text_encoder_c512.onnx")
}

/// Distance from a point to an object's footprint (negative inside).
fn footprint_distance(centre: [f64; 2], shape: &Shape, x: f64, y: f64) -> f64 {
    let (px, py) = (x - centre[0], y - centre[1]);
    match shape {
        Shape::Box { size_m, yaw_rad } => {
            let (c, s) = (yaw_rad.cos(), yaw_rad.sin());
            let lx = (c * px + s * py).abs() - size_m[0] / 2.0;
            let ly = (-s * px + c * py).abs() - size_m[1] / 2.0;
            if lx > 0.0 || ly > 0.0 {
                lx.max(0.0).hypot(ly.max(0.0))
            } else {
                lx.max(ly)
            }
        }
        Shape::Cylinder { radius_m, .. } => px.hypot(py) - radius_m,
    }
}

/// Whether the world has an obstacle for the robot (between the floor margin and the robot's
/// height) overlapping the cell at (x, y): within half a cell of a wall or object footprint.
fn ground_truth_obstacle(world: &World, x: f64, y: f64) -> bool {
    let half = RES / 2.0;
    let border = x.min(y).min(world.size_m[0] - x).min(world.size_m[1] - y);
    if border <= half {
        return true;
    }
    for w in &world.walls {
        let (centre, size, yaw) = w.as_box(world.wall_height_m);
        let shape = Shape::Box { size_m: size, yaw_rad: yaw };
        if footprint_distance(centre, &shape, x, y) <= half {
            return true;
        }
    }
    world.objects.iter().any(|o| {
        o.elevation_m < ROBOT_HEIGHT
            && o.top_m() > FLOOR_MARGIN
            && footprint_distance(o.centre_m, &o.shape, x, y) <= half
    })
}

/// IoU of obstacle cells against the ground truth over the cells the map has seen, plus counts.
fn obstacle_iou(map: &VlMap, world: &World, world_from_odom: Pose2) -> (f64, usize, usize) {
    let grid = map.occupancy_grid();
    let (mut inter, mut union, mut seen) = (0usize, 0usize, 0usize);
    let (mut fp, mut fn_free, mut fp_outside) = (0usize, 0usize, 0usize);
    for (cell, occ) in grid.iter() {
        if *occ == Occupancy::Unknown {
            continue;
        }
        seen += 1;
        let p = world_from_odom.point_from_base(map.frame().cell_centre_in_odom(cell));
        let gt = ground_truth_obstacle(world, p[0], p[1]);
        let pred = *occ == Occupancy::Obstacle;
        inter += usize::from(gt && pred);
        union += usize::from(gt || pred);
        fp += usize::from(pred && !gt);
        fn_free += usize::from(gt && !pred);
        let outside = p[0] < 0.0 || p[1] < 0.0 || p[0] > world.size_m[0] || p[1] > world.size_m[1];
        fp_outside += usize::from(outside);
    }
    println!("IOU inter={inter} union={union} false_obstacles={fp} missed_obstacles={fn_free} seen_outside_room={fp_outside}");
    (inter as f64 / union.max(1) as f64, seen, union)
}

/// Per object: the fraction of its footprint cells holding a feature whose best label is the
/// object's own label, from a QueryMap answer over `labels`.
fn per_object_accuracy(
    res: &vm::QueryMapRes,
    world: &World,
    labels: &[String],
    world_from_odom: Pose2,
    frame: vln_core::MapFrame,
) -> BTreeMap<String, (f64, usize)> {
    let mut out = BTreeMap::new();
    for o in &world.objects {
        let Some(want) = labels.iter().position(|l| l == &o.label) else { continue };
        let (mut right, mut total) = (0usize, 0usize);
        for r in 0..res.height as i32 {
            for c in 0..res.width as i32 {
                let idx = (r * res.width as i32 + c) as usize;
                let best = res.best_label[idx];
                if best < 0 {
                    continue;
                }
                let cell = Cell { col: res.origin_col + c, row: res.origin_row + r };
                let p = world_from_odom.point_from_base(frame.cell_centre_in_odom(cell));
                if footprint_distance(o.centre_m, &o.shape, p[0], p[1]) <= 0.0 {
                    total += 1;
                    right += usize::from(best as usize == want);
                }
            }
        }
        if total > 0 {
            out.insert(o.label.clone(), (right as f64 / total as f64, total));
        }
    }
    out
}

struct Feeder {
    color: rosrust::Publisher<sensor_msgs::Image>,
    depth: rosrust::Publisher<sensor_msgs::Image>,
    labels: rosrust::Publisher<sensor_msgs::Image>,
    info: rosrust::Publisher<sensor_msgs::CameraInfo>,
    odom: rosrust::Publisher<nav_msgs::Odometry>,
    truth: rosrust::Publisher<nav_msgs::Odometry>,
}

fn odometry(stamp: Stamp, frame: &str, pose: Pose2) -> nav_msgs::Odometry {
    let p = geometry_msgs::Pose {
        position: geometry_msgs::Point { x: pose.x_m, y: pose.y_m, z: 0.0 },
        orientation: quaternion_from_yaw(pose.yaw_rad),
    };
    nav_msgs::Odometry {
        header: images::header(stamp, frame),
        child_frame_id: "base_footprint".into(),
        pose: geometry_msgs::PoseWithCovariance { pose: p, ..Default::default() },
        ..Default::default()
    }
}

const OPTICAL: &str = "camera_color_optical_frame";

#[test]
fn mapper_node_builds_the_lab_through_bad_input_and_vln_map_rebuilds_it() {
    let master = RosMaster::start().unwrap();
    std::env::set_var("ROS_MASTER_URI", master.uri());
    std::env::set_var("ROS_HOSTNAME", "localhost");
    let tmp = tempfile::tempdir().unwrap();
    let save_path = tmp.path().join("saved.vlmap");
    let params = format!(
        "encoder: ground_truth\ntext_encoder:\n  model_path: {}\nsave_path: {}\npublish_rate_hz: 2.0\n\
         topics:\n  odom: /vln/sim/ground_truth\nmap:\n  depth_filter_radius_px: 4\n",
        text_model().display(),
        save_path.display()
    );
    let params_file = tmp.path().join("params.yaml");
    std::fs::write(&params_file, &params).unwrap();
    let out = master
        .run_tool("/usr/bin/rosparam", &["load", params_file.to_str().unwrap(), "/vln_mapper"], LONG)
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut node = master.spawn(NODE, &[]).unwrap();
    let bag = tmp.path().join("run.bag");
    let mut recorder = master
        .spawn(
            "/usr/bin/rosbag",
            &[
                "record",
                "--lz4",
                "-O",
                bag.to_str().unwrap(),
                "/camera/color/image_raw",
                "/camera/aligned_depth_to_color/image_raw",
                "/camera/color/camera_info",
                "/odom",
                "/vln/sim/ground_truth",
                "/tf_static",
                "/vln/sim/label_image",
                "/vln/sim/label_names",
            ],
        )
        .unwrap();

    let ros = rosrust::api::Ros::new("mapper_test_feeder").unwrap();
    let world = World::from_path(&repo_root().join("config/worlds/lab.yaml")).unwrap();
    let start = Pose2::new(4.0, 3.0, 0.0);
    // Odometry that drifts a lot (to measure the degradation with `vln map`), true pose apart.
    let mut sim_config = SimConfig::default();
    sim_config.odometry.translation_scale = 1.03;
    sim_config.odometry.rotation_noise_frac = 0.05;
    sim_config.odometry.yaw_noise_rad_per_m = 0.05;
    let mount = sim_config.camera.mount;
    let mut sim = Simulator::new(world.clone(), sim_config, start, Stamp::from_secs_f64(1000.0)).unwrap();

    let mut tf_pub = ros.publish::<tf2_msgs::TFMessage>("/tf_static", 1).unwrap();
    tf_pub.set_latching(true);
    let mut names_pub = ros.publish::<std_msgs::String>("/vln/sim/label_names", 1).unwrap();
    names_pub.set_latching(true);
    let f = Feeder {
        color: ros.publish("/camera/color/image_raw", 50).unwrap(),
        depth: ros.publish("/camera/aligned_depth_to_color/image_raw", 50).unwrap(),
        labels: ros.publish("/vln/sim/label_image", 50).unwrap(),
        info: ros.publish("/camera/color/camera_info", 50).unwrap(),
        odom: ros.publish("/odom", 50).unwrap(),
        truth: ros.publish("/vln/sim/ground_truth", 50).unwrap(),
    };
    // Wait until the node and the recorder listen to the images.
    let ok = vln_testkit::wait_for(LONG, || {
        (f.color.subscriber_count() >= 2
            && f.depth.subscriber_count() >= 2
            && f.labels.subscriber_count() >= 2)
            .then_some(())
    });
    assert!(ok.is_some(), "the node and the recorder never subscribed");

    let iso = mount.base_from_camera();
    let q = iso.rotation.coords;
    let t = iso.translation.vector;
    let tf = geometry_msgs::TransformStamped {
        header: images::header(Stamp::from_secs_f64(1000.0), "base_footprint"),
        child_frame_id: OPTICAL.into(),
        transform: geometry_msgs::Transform {
            translation: geometry_msgs::Vector3 { x: t.x, y: t.y, z: t.z },
            rotation: geometry_msgs::Quaternion { x: q.x, y: q.y, z: q.z, w: q.w },
        },
    };
    tf_pub.send(tf2_msgs::TFMessage { transforms: vec![tf] }).unwrap();
    let mut names = vec![String::new(), "floor".to_string(), "wall".to_string()];
    names.extend(world.objects.iter().map(|o| o.label.clone()));
    names_pub.send(std_msgs::String { data: serde_json::to_string(&names).unwrap() }).unwrap();
    std::thread::sleep(Duration::from_millis(500));

    // The trajectory: a full turn at the centre, 1.5 m west and a full turn, 3 m east and a turn.
    let mut actions = vec![DiscreteAction::TurnLeft; 24];
    actions.extend([DiscreteAction::TurnLeft; 12]);
    actions.extend([DiscreteAction::MoveForward; 6]);
    actions.extend([DiscreteAction::TurnLeft; 24]);
    actions.extend([DiscreteAction::TurnLeft; 12]);
    actions.extend([DiscreteAction::MoveForward; 12]);
    actions.extend([DiscreteAction::TurnLeft; 24]);
    let world_from_odom = sim.world_from_odom();
    let mut frames_sent = 0;
    for (i, action) in std::iter::once(None).chain(actions.iter().map(Some)).enumerate() {
        if let Some(a) = action {
            sim.step(*a);
        }
        let frame = sim.render_robot_view();
        let stamp = frame.stamp;
        let k = frame.intrinsics;
        let (w, h) = (k.width, k.height);
        let hdr = images::header(stamp, OPTICAL);
        let true_pose = sim.true_pose();
        let odom = world_from_odom.compose(sim.odometry().odom_from_base);
        // Bad input 6: an odometry gap at frame 30 (neither topic has a pose near its stamp).
        if i != 30 {
            f.truth.send(odometry(stamp, "world", true_pose)).unwrap();
            f.odom.send(odometry(stamp, "odom", odom)).unwrap();
        }
        // Bad input 1: no CameraInfo for the first two frames.
        if i >= 2 {
            f.info.send(camera_info_from_intrinsics(&k, OPTICAL, stamp)).unwrap();
        }
        let rgb = images::encode_rgb8(hdr.clone(), w, h, frame.rgb.as_raw()).unwrap();
        let depth = images::encode_depth_mm(hdr.clone(), w, h, frame.depth_mm.as_raw()).unwrap();
        let labels = images::encode_mono16(hdr.clone(), w, h, frame.labels.as_raw()).unwrap();
        match i {
            // Bad input 2: a colour image in an encoding the mapper does not read.
            10 => f.color.send(sensor_msgs::Image { encoding: "yuv422".into(), ..rgb }).unwrap(),
            // Bad input 3: colour and depth of different sizes.
            14 => {
                let small = images::encode_rgb8(
                    hdr.clone(),
                    w / 2,
                    h / 2,
                    &frame.rgb.as_raw()[..(w * h * 3 / 4) as usize],
                )
                .unwrap();
                f.color.send(small).unwrap();
            }
            // Bad input 7: a dropped depth image (the colour image has no partner).
            22 => f.color.send(rgb).unwrap(),
            _ => f.color.send(rgb).unwrap(),
        }
        match i {
            // Bad input 4: NaN depth (32FC1).
            18 => {
                let nan: Vec<u8> =
                    std::iter::repeat_n(f32::NAN.to_le_bytes(), (w * h) as usize).flatten().collect();
                let msg =
                    sensor_msgs::Image { encoding: "32FC1".into(), step: w * 4, data: nan, ..depth.clone() };
                f.depth.send(msg).unwrap();
            }
            // Bad input 5: all-zero depth.
            20 => {
                let zero = sensor_msgs::Image { data: vec![0; depth.data.len()], ..depth.clone() };
                f.depth.send(zero).unwrap();
            }
            22 => {}
            _ => f.depth.send(depth).unwrap(),
        }
        // Bad input 8: a label image in the wrong encoding.
        if i == 26 {
            f.labels.send(sensor_msgs::Image { encoding: "rgb8".into(), ..labels }).unwrap();
        } else {
            f.labels.send(labels).unwrap();
        }
        frames_sent += 1;
        // About 12 frames a second: the node's queues keep up, the encoder runs on its own.
        std::thread::sleep(Duration::from_millis(80));
    }
    std::thread::sleep(Duration::from_secs(2));
    assert!(node.is_running(), "the node died on bad input");

    // Query: the world's labels (objects, floor, wall) through the node's service.
    let mut labels: Vec<String> = world.objects.iter().map(|o| o.label.clone()).collect();
    labels.extend(["floor", "wall", "other"].map(String::from));
    let mut text =
        OnnxTextEncoder::load(&TextEncoderConfig { model_path: text_model(), ..Default::default() }).unwrap();
    let refs: Vec<&str> = labels.iter().map(String::as_str).collect();
    let emb = text.encode(&refs).unwrap();
    let mut flat = Vec::new();
    for i in 0..emb.len() {
        flat.extend_from_slice(emb.row(i).unwrap());
    }
    let query = ros.client::<vm::QueryMap>("/vln/vlmap/query").unwrap();
    let answer = query
        .req(&vm::QueryMapReq {
            num_labels: labels.len() as u32,
            text_embeddings: flat.clone(),
            num_scored_labels: 2,
        })
        .unwrap()
        .unwrap();
    assert!(answer.success, "{}", answer.message);
    // The first two labels' scores for every cell of the window; the best label's is its score.
    let cells = (answer.width * answer.height) as usize;
    assert_eq!(answer.label_scores.len(), 2 * cells);
    for (i, (&best, &score)) in answer.best_label.iter().zip(&answer.score).enumerate() {
        if (0..2).contains(&best) {
            assert_eq!(answer.label_scores[best as usize * cells + i], score);
        }
    }
    let bad = query
        .req(&vm::QueryMapReq { num_labels: 3, text_embeddings: vec![0.0; 5], num_scored_labels: 0 })
        .unwrap()
        .unwrap();
    assert!(!bad.success && bad.message.contains("query mismatch"), "{}", bad.message);

    // Save through the service; then stop the node (it saves again at shutdown).
    let save = ros.client::<std_srvs::Trigger>("/vln_mapper/save").unwrap();
    let saved = save.req(&std_srvs::TriggerReq {}).unwrap().unwrap();
    assert!(saved.success, "{}", saved.message);
    let via_service = std::fs::read(&save_path).unwrap();
    let occupancy_topic: nav_msgs::OccupancyGrid = {
        let (tx, rx) = std::sync::mpsc::channel();
        let _sub = ros
            .subscribe("/vln/vlmap/occupancy", 1, move |m: nav_msgs::OccupancyGrid| {
                let _ = tx.send(m);
            })
            .unwrap();
        rx.recv_timeout(LONG).unwrap()
    };
    let output = node.interrupt(LONG).unwrap();
    let log = String::from_utf8_lossy(&output.stderr).into_owned();
    let at_shutdown = std::fs::read(&save_path).unwrap();
    assert_eq!(via_service, at_shutdown, "the map changed between ~save and shutdown");
    let map = VlMap::load(&save_path).unwrap();
    let mut again = Vec::new();
    map.write_to(&mut again).unwrap();
    assert_eq!(again, at_shutdown, "the saved map does not load back identical");
    let expected_topic =
        vln_nodes::mapper_node::occupancy_msg(&map.occupancy_grid(), "odom", Stamp::default());
    assert_eq!(occupancy_topic.data, expected_topic.data, "published occupancy differs from the saved map");
    assert_eq!(occupancy_topic.info.origin.position.x, expected_topic.info.origin.position.x);

    // Every bad input logged once with its reason.
    for reason in [
        "missing_camera_info",
        "bad_color_image",
        "camera_info_size_mismatch",
        "invalid_depth",
        "no_pose",
        "unmatched_color",
        "bad_label_image",
    ] {
        let lines = log
            .lines()
            .filter(|l| l.contains("input skipped") && l.contains(&format!("reason=\"{reason}\"")))
            .count();
        assert_eq!(lines, 1, "reason {reason} logged {lines} times:\n{log}");
    }

    // The map itself: obstacles against the world, labels against the objects.
    let identity = Pose2::default();
    let (iou, seen, _) = obstacle_iou(&map, &world, identity);
    let acc = per_object_accuracy(&answer, &world, &labels, identity, map.frame());
    let mean_acc = acc.values().map(|(a, _)| a).sum::<f64>() / acc.len().max(1) as f64;
    println!("NODE frames_sent={frames_sent} iou={iou:.3} seen_cells={seen} mean_object_accuracy={mean_acc:.3} per_object={acc:?}");
    for line in log.lines().filter(|l| l.contains("mapper stopping")) {
        println!("NODE {line}");
    }
    // The target (0.57 before depth smoothing: noise put false obstacles in front of walls).
    assert!(iou >= 0.8, "obstacle IoU {iou:.3} below 0.8");
    assert!(acc.len() >= 6, "only {} objects seen: {acc:?}", acc.len());
    assert!(mean_acc >= 0.8, "mean per-object accuracy {mean_acc:.3}: {acc:?}");

    // The recorded bag through `vln map`: the same occupancy with the ground-truth pose ...
    recorder.interrupt(LONG).unwrap();
    let vln = env!("CARGO_BIN_EXE_vln_mapper").replace("vln_mapper", "vln");
    assert!(Path::new(&vln).exists(), "build the vln binary first ({vln})");
    let run_map = |pose_topic: &str, out: &Path| {
        let o = master
            .run_tool(
                &vln,
                &[
                    "map",
                    "--bag",
                    bag.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                    "--config",
                    params_file.to_str().unwrap(),
                    "--pose-topic",
                    pose_topic,
                ],
                Duration::from_secs(300),
            )
            .unwrap();
        assert!(o.status.success(), "vln map: {}", String::from_utf8_lossy(&o.stderr));
        let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (summary, VlMap::load(&out.join("map.vlmap")).unwrap())
    };
    let (summary, offline) = run_map("/vln/sim/ground_truth", &tmp.path().join("gt"));
    println!("VLN_MAP gt {summary}");
    assert!(tmp.path().join("gt/occupancy.png").exists() && tmp.path().join("gt/semantic.png").exists());
    let (offline_iou, _, _) = obstacle_iou(&offline, &world, identity);
    assert_eq!(summary["cells_observed"].as_u64().unwrap() as usize, offline.observed_cells());
    let same = offline.occupancy_grid() == map.occupancy_grid();
    println!("VLN_MAP gt iou={offline_iou:.3} same_occupancy_as_node={same}");
    assert!((offline_iou - iou).abs() < 0.02, "vln map IoU {offline_iou:.3} vs node {iou:.3}");
    // ... and degraded, not broken, with the drifting odometry.
    let (drift_summary, drifted) = run_map("/odom", &tmp.path().join("drift"));
    let (drift_iou, _, _) = obstacle_iou(&drifted, &world, identity);
    println!("VLN_MAP drift iou={drift_iou:.3} summary={drift_summary}");
    assert!(drift_iou < offline_iou, "drift did not change the map?");
    // 0.24 measured: with smoothed depth obstacles are one cell thick, so the drift's
    // misregistration costs more IoU than it did on the noise-thickened map (0.3+ before).
    assert!(drift_iou > 0.2, "drift IoU {drift_iou:.3}");
}
