//! The `vln_localizer` node on a private roscore. The map service is a rosrust service in this
//! test whose answers come from a real `vln_mapper::VlMap` (features set to the test text
//! encoder's embeddings of "chair" on a chair-sized blob, "floor" around it), queried with the
//! node's own text embeddings. Checked: a plan in gives a grounded goal near the chair and a
//! running status out; "where is chair?" answers with the chair; a plan whose map service is gone
//! ends in a failed status that names the service, and the node keeps running.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use vln_core::Pose2;
use vln_mapper::{MapperConfig, VlMap};
use vln_models::{OnnxTextEncoder, TextEncoder, TextEncoderConfig};
use vln_msgs::{nav_msgs, vln_msgs as vm};
use vln_testkit::{repo_root, RosMaster};

const NODE: &str = env!("CARGO_BIN_EXE_vln_localizer");
const LONG: Duration = Duration::from_secs(30);
const CHAIR_AT: [f64; 2] = [2.0, 0.5];

fn text_model() -> std::path::PathBuf {
    repo_root().join("models/generated/text_encoder.onnx")
}

/// A map whose cells on a 0.5 m square at `CHAIR_AT` hold the embedding of "chair", the floor
/// of a 4 m x 3 m area around the robot the embedding of "floor".
fn chair_map() -> VlMap {
    let mut encoder =
        OnnxTextEncoder::load(&TextEncoderConfig { model_path: text_model(), ..Default::default() }).unwrap();
    let e = encoder.encode(&["chair", "floor"]).unwrap();
    let mut map = VlMap::new(MapperConfig { feature_dim: e.dim, ..MapperConfig::default() }).unwrap();
    let frame = map.frame();
    let (chair, floor) = (e.row(0).unwrap().to_vec(), e.row(1).unwrap().to_vec());
    for ix in -10..80 {
        for iy in -30..30 {
            let p = [f64::from(ix) * 0.05, f64::from(iy) * 0.05];
            let on_chair = (p[0] - CHAIR_AT[0]).abs() < 0.25 && (p[1] - CHAIR_AT[1]).abs() < 0.25;
            map.set_feature(frame.cell_of(p), if on_chair { &chair } else { &floor }, 3).unwrap();
        }
    }
    map
}

fn answer(map: &VlMap, req: &vm::QueryMapReq) -> vm::QueryMapRes {
    let mut res = vm::QueryMapRes { feature_dim: map.feature_dim() as u32, ..Default::default() };
    match map.query(&req.text_embeddings, req.num_labels as usize) {
        Ok(grid) => {
            res.success = true;
            res.resolution_m = grid.frame.resolution_m;
            res.frame_width_cells = grid.frame.width_cells;
            res.frame_height_cells = grid.frame.height_cells;
            res.origin_col = grid.origin.col;
            res.origin_row = grid.origin.row;
            res.width = grid.width;
            res.height = grid.height;
            for v in &grid.data {
                res.best_label.push(v.map_or(-1, |s| s.label as i16));
                res.score.push(v.map_or(0.0, |s| s.score));
            }
        }
        Err(e) => res.message = e.to_string(),
    }
    res
}

fn load_params(master: &RosMaster, yaml: &str) {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(yaml.as_bytes()).unwrap();
    // No plan record: the node runs in the crate's folder here, not in a ROS_HOME.
    file.write_all(b"\nstate_path: ''\n").unwrap();
    let path = file.path().to_str().unwrap().to_owned();
    let out = master.run_tool("/usr/bin/rosparam", &["load", &path, "/vln_localizer"], LONG).unwrap();
    assert!(out.status.success(), "rosparam load: {}", String::from_utf8_lossy(&out.stderr));
}

fn odom_msg(pose: Pose2) -> nav_msgs::Odometry {
    let mut m = nav_msgs::Odometry::default();
    m.header.frame_id = "odom".into();
    m.pose.pose.position.x = pose.x_m;
    m.pose.pose.position.y = pose.y_m;
    m.pose.pose.orientation = vln_ros::convert::quaternion_from_yaw(pose.yaw_rad);
    m
}

fn plan_msg(actions: &[vm::MacroAction], instruction: &str) -> vm::Plan {
    vm::Plan {
        instruction: instruction.into(),
        backend: "rules".into(),
        actions: actions.to_vec(),
        ..Default::default()
    }
}

struct Rig {
    ros: rosrust::api::Ros,
    plan: rosrust::Publisher<vm::Plan>,
    odom: rosrust::Publisher<nav_msgs::Odometry>,
    goals: Arc<Mutex<Vec<vm::PointGoal>>>,
    statuses: Arc<Mutex<Vec<vm::EpisodeStatus>>>,
    _subs: Vec<rosrust::Subscriber>,
}

impl Rig {
    fn new() -> Self {
        let ros = rosrust::api::Ros::new("localizer_test").unwrap();
        let goals = Arc::new(Mutex::new(Vec::new()));
        let statuses = Arc::new(Mutex::new(Vec::new()));
        let g = Arc::clone(&goals);
        let s = Arc::clone(&statuses);
        let subs = vec![
            ros.subscribe("/vln/goal", 50, move |m: vm::PointGoal| g.lock().unwrap().push(m)).unwrap(),
            ros.subscribe("/vln/status", 50, move |m: vm::EpisodeStatus| s.lock().unwrap().push(m)).unwrap(),
        ];
        let plan = ros.publish("/vln/plan", 2).unwrap();
        let odom = ros.publish("/odom", 10).unwrap();
        Self { ros, plan, odom, goals, statuses, _subs: subs }
    }

    fn wait_connected(&self) {
        let ok = vln_testkit::wait_for(LONG, || {
            (self.plan.subscriber_count() > 0 && self.odom.subscriber_count() > 0).then_some(())
        });
        assert!(ok.is_some(), "the localizer never subscribed");
    }

    fn status_where(&self, what: &str, pred: impl Fn(&vm::EpisodeStatus) -> bool) -> vm::EpisodeStatus {
        let found = vln_testkit::wait_for(LONG, || {
            let _ = self.odom.send(odom_msg(Pose2::default()));
            self.statuses.lock().unwrap().iter().rev().find(|s| pred(s)).cloned()
        });
        found.unwrap_or_else(|| panic!("no status {what}; got {:#?}", self.statuses.lock().unwrap()))
    }
}

#[test]
fn localizer_grounds_a_plan_answers_where_is_and_reports_a_lost_map_service() {
    let master = RosMaster::start().unwrap();
    load_params(
        &master,
        &format!(
            "text_encoder:\n  model_path: {}\nupdate_rate_hz: 5.0\nquery_timeout_s: 2.0\nmax_query_failures: 3\n",
            text_model().display()
        ),
    );
    let rig = Rig::new();
    let map = Arc::new(chair_map());
    let served = Arc::new(Mutex::new(0u32));
    let (m, n) = (Arc::clone(&map), Arc::clone(&served));
    let service = rig
        .ros
        .service::<vm::QueryMap, _>("/vln/vlmap/query", move |req| {
            *n.lock().unwrap() += 1;
            Ok(answer(&m, &req))
        })
        .unwrap();
    let mut node = master.spawn(NODE, &[]).unwrap();
    rig.wait_connected();
    rig.odom.send(odom_msg(Pose2::default())).unwrap();

    let move_to_chair =
        vm::MacroAction { name: "move_to".into(), landmark: "chair".into(), ..Default::default() };
    rig.plan.send(plan_msg(std::slice::from_ref(&move_to_chair), "go to the chair")).unwrap();
    let running = rig.status_where("running", |s| s.state == vm::EpisodeStatus::RUNNING);
    assert_eq!((running.num_actions, running.action_index), (1, 0));
    assert!(running.action.contains("\"landmark\":\"chair\""), "{running:?}");
    let goal = vln_testkit::wait_for(LONG, || rig.goals.lock().unwrap().last().cloned()).expect("no goal");
    // move_to stops short of the chair on the robot's side: in front of it, within a metre.
    let d = (goal.target.x - CHAIR_AT[0]).hypot(goal.target.y - CHAIR_AT[1]);
    assert!(goal.target.x < CHAIR_AT[0] && d < 1.0, "goal {goal:?} is not beside the chair");
    assert!((goal.rho_m - goal.target.x.hypot(goal.target.y)).abs() < 1e-6, "rho from the start pose");
    assert!(
        goal.phi_rad > 0.0,
        "the chair is to the left (y > 0): phi must be positive, got {}",
        goal.phi_rad
    );
    assert_eq!(goal.header.frame_id, "odom");
    assert!(!goal.heading_only);

    // "Where is the chair?" while the plan runs.
    let out = master
        .run_tool("/usr/bin/rosservice", &["call", "/vln_localizer/where_is", "label: 'chair'"], LONG)
        .unwrap();
    let reply = String::from_utf8_lossy(&out.stdout);
    assert!(reply.contains("success: True"), "{reply} {}", String::from_utf8_lossy(&out.stderr));
    assert!(reply.contains("1 instance(s) of 'chair'"), "{reply}");
    assert!(reply.contains("x: 2.0") || reply.contains("x: 1.9") || reply.contains("x: 2.1"), "{reply}");
    let out = master
        .run_tool("/usr/bin/rosservice", &["call", "/vln_localizer/where_is", "label: 'counter'"], LONG)
        .unwrap();
    let reply = String::from_utf8_lossy(&out.stdout);
    assert!(reply.contains("'counter' is not on the map"), "{reply}");
    assert!(*served.lock().unwrap() >= 3, "the node did not ask the map service");

    // The map service goes away: a new plan fails with a status that names the service.
    drop(service);
    rig.plan.send(plan_msg(&[move_to_chair], "go to the chair again")).unwrap();
    let failed = rig.status_where("failed", |s| {
        s.state == vm::EpisodeStatus::FAILED && s.instruction == "go to the chair again"
    });
    assert!(failed.reason.contains("/vln/vlmap/query") && failed.reason.contains("3 times"), "{failed:?}");
    let out = master
        .run_tool("/usr/bin/rosservice", &["call", "/vln_localizer/where_is", "label: 'chair'"], LONG)
        .unwrap();
    let reply = String::from_utf8_lossy(&out.stdout);
    assert!(reply.contains("success: False") && reply.contains("not available"), "{reply}");
    assert!(node.is_running(), "the node died without its map service");

    // Pure motions need no map: a turn is grounded by geometry and its goal is heading-only.
    let turn = vm::MacroAction { name: "turn_left".into(), angle_deg: 90.0, ..Default::default() };
    rig.goals.lock().unwrap().clear();
    rig.plan.send(plan_msg(&[turn], "turn left")).unwrap();
    let goal = vln_testkit::wait_for(LONG, || {
        let _ = rig.odom.send(odom_msg(Pose2::default()));
        rig.goals.lock().unwrap().last().cloned()
    })
    .expect("no goal for the turn");
    assert!(
        goal.heading_only && (goal.target_yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6,
        "{goal:?}"
    );
    assert!(node.is_running());
}

#[test]
fn a_bad_plan_is_refused_with_a_reason() {
    let master = RosMaster::start().unwrap();
    load_params(&master, &format!("text_encoder:\n  model_path: {}\n", text_model().display()));
    let rig = Rig::new();
    let mut node = master.spawn(NODE, &[]).unwrap();
    rig.wait_connected();
    let fly = vm::MacroAction { name: "fly".into(), ..Default::default() };
    rig.plan.send(plan_msg(&[fly], "fly away")).unwrap();
    let refused = rig.status_where("refused", |s| s.state == vm::EpisodeStatus::FAILED);
    assert!(refused.reason.contains("plan refused"), "{refused:?}");
    assert!(node.is_running());
}
