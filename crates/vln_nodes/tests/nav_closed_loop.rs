//! Closed loop on a private roscore with simulated time: the `vln_sim` node (Twist in, odometry,
//! ground truth and bumper out), the `vln_bridge` node and the `vln_controller` node (map
//! planner), simulated time running at [`RTF`] times wall time ([`BRIDGE_RTF`] for the bridge
//! accuracy). The occupancy grid the controller
//! plans on is either the lab world's ground truth rasterised in the odometry frame by this test
//! (republished with fresh stamps so the controller's "newer frame" rule is exercised) or, in
//! `planner_reaches_goals_on_the_mapper_nodes_occupancy`, the real `vln_mapper` node's (geometry
//! only, encoder `none`) built from the simulated depth camera. Each test writes its numbers to
//! `$CARGO_TARGET_TMPDIR/*.json`.
//!
//! Checked: the bridge alone executes 0.25 m and 15 deg within 2 cm / 1 deg of ground truth and
//! never exceeds its velocity limits; the planner reaches goals 2 m ahead, 1.5 m to the left
//! behind a box and about 3 m across the lab within 0.25 m with no bumper contact and, by ground
//! truth, no overlap of the robot's disk with any obstacle; and the faults — odometry stopping
//! mid-action, a bumper press (after a re-plan round the marked contact), a goal inside an
//! obstacle, an unreachable goal — each end in a stop whose reason says what happened.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Write;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, Pose2};
use vln_msgs::{geometry_msgs, kobuki_msgs, nav_msgs, vln_msgs as vm};
use vln_ros::convert::pose_from_odometry;
use vln_sim::collision::CollisionWorld;
use vln_testkit::{repo_root, NodeProcess, RosMaster};

const SIM: &str = env!("CARGO_BIN_EXE_vln_sim");
const BRIDGE: &str = env!("CARGO_BIN_EXE_vln_bridge");
const CONTROLLER: &str = env!("CARGO_BIN_EXE_vln_controller");
const MAPPER: &str = env!("CARGO_BIN_EXE_vln_mapper");
const LONG: Duration = Duration::from_secs(60);
/// Simulated seconds per wall second: keeps each run short.
const RTF: f64 = 3.0;
/// The bridge accuracy runs in real time, as on the robot. Its control loop follows simulated
/// time, but each velocity command reaches the simulator some wall milliseconds late: at 3x on
/// a loaded machine that is most of a 20 ms control step, and stops overshoot.
const BRIDGE_RTF: f64 = 1.0;

fn load_params(master: &RosMaster, ns: &str, yaml: &str) {
    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(yaml.as_bytes()).unwrap();
    let path = file.path().to_str().unwrap().to_owned();
    let out = master.run_tool("/usr/bin/rosparam", &["load", &path, ns], LONG).unwrap();
    assert!(out.status.success(), "rosparam load: {}", String::from_utf8_lossy(&out.stderr));
}

fn sim_params(start: Pose2, camera_rate_hz: f64, rtf: f64) -> String {
    let world = repo_root().join("config/worlds/lab.yaml");
    format!(
        "world: {}\nstart: {{x_m: {}, y_m: {}, yaw_deg: {}}}\nreal_time_factor: {rtf}\ncamera_rate_hz: {camera_rate_hz}\nodom_rate_hz: 50.0\npublish_labels: false\n\
         sim:\n  seed: 5\n",
        world.display(),
        start.x_m,
        start.y_m,
        start.yaw_rad.to_degrees()
    )
}

/// Everything the test node heard.
#[derive(Default)]
struct Heard {
    truth: Vec<Pose2>,
    twists: Vec<(f64, f64)>,
    bumper_presses: usize,
    actions: Vec<vm::DiscreteAction>,
    dones: Vec<vm::DiscreteAction>,
}

/// Fields drop in order: the test node's subscriptions, the nodes, then the master.
struct Rig {
    _subs: Vec<rosrust::Subscriber>,
    ros: Arc<rosrust::api::Ros>,
    heard: Arc<Mutex<Heard>>,
    start: Pose2,
    _nodes: Vec<NodeProcess>,
    _sim: NodeProcess,
    _master: RosMaster,
    controller_log: std::path::PathBuf,
}

impl Rig {
    /// Starts the simulator at `start` (world frame) and the bridge (and the controller when
    /// `controller` holds its parameters).
    fn new(start: Pose2, bridge_yaml: &str, controller: Option<&str>) -> Self {
        Self::with_mapper(start, bridge_yaml, controller, false, RTF)
    }

    /// As [`Rig::new`], and with `mapper` the real vln_mapper node (geometry only, encoder
    /// `none`) builds the occupancy grid from the simulated camera.
    fn with_mapper(
        start: Pose2,
        bridge_yaml: &str,
        controller: Option<&str>,
        mapper: bool,
        rtf: f64,
    ) -> Self {
        let master = RosMaster::start().unwrap();
        let out = master.run_tool("/usr/bin/rosparam", &["set", "/use_sim_time", "true"], LONG).unwrap();
        assert!(out.status.success());
        // The mapper needs frames often enough to see what it drives into.
        load_params(&master, "/vln_sim", &sim_params(start, if mapper { 4.0 } else { 2.0 }, rtf));
        load_params(&master, "/vln_bridge", bridge_yaml);
        // Each node logs to out/ci/nav_closed_loop/<master port>_<node>.log (a pipe nobody reads
        // would stall a chatty node), the controller with its per-step decisions.
        let logs = repo_root().join("out/ci/nav_closed_loop");
        std::fs::create_dir_all(&logs).unwrap();
        let spawn = |bin: &str, env: &[(&str, &str)]| {
            let name = Path::new(bin).file_name().unwrap().to_string_lossy().into_owned();
            let log = logs.join(format!("{}_{name}.log", master.port()));
            master.spawn_logged_with_env(bin, &[], &log, env).unwrap()
        };
        let sim = spawn(SIM, &[]);
        let mut nodes = vec![spawn(BRIDGE, &[])];
        if mapper {
            load_params(&master, "/vln_mapper", MAPPER_YAML);
            nodes.push(spawn(MAPPER, &[]));
        }
        if let Some(yaml) = controller {
            load_params(&master, "/vln_controller", yaml);
            nodes.push(spawn(CONTROLLER, &[("RUST_LOG", "info,vln_controller=trace")]));
        }
        let ros = Arc::new(rosrust::api::Ros::new("nav_test").unwrap());
        let heard = Arc::new(Mutex::new(Heard::default()));
        let (h1, h2, h3, h4, h5) =
            (heard.clone(), heard.clone(), heard.clone(), heard.clone(), heard.clone());
        let subs = vec![
            ros.subscribe("/vln/sim/ground_truth", 1000, move |m: nav_msgs::Odometry| {
                if let Ok((_, p)) = pose_from_odometry(&m) {
                    h1.lock().unwrap().truth.push(p);
                }
            })
            .unwrap(),
            ros.subscribe("/mobile_base/commands/velocity", 1000, move |m: geometry_msgs::Twist| {
                h2.lock().unwrap().twists.push((m.linear.x, m.angular.z))
            })
            .unwrap(),
            ros.subscribe("/mobile_base/events/bumper", 100, move |m: kobuki_msgs::BumperEvent| {
                if m.state == kobuki_msgs::BumperEvent::PRESSED {
                    h3.lock().unwrap().bumper_presses += 1;
                }
            })
            .unwrap(),
            ros.subscribe("/vln/action", 100, move |m: vm::DiscreteAction| {
                h4.lock().unwrap().actions.push(m)
            })
            .unwrap(),
            ros.subscribe("/vln/action_done", 100, move |m: vm::DiscreteAction| {
                h5.lock().unwrap().dones.push(m)
            })
            .unwrap(),
        ];
        let controller_log = logs.join(format!("{}_vln_controller.log", master.port()));
        let rig = Self {
            _master: master,
            ros,
            heard,
            start,
            _sim: sim,
            _nodes: nodes,
            _subs: subs,
            controller_log,
        };
        let ready =
            vln_testkit::wait_for(LONG, || (!rig.heard.lock().unwrap().truth.is_empty()).then_some(()));
        assert!(ready.is_some(), "no ground truth from the simulator");
        rig
    }

    /// The controller's last decisions (its log), for a failure message.
    fn decisions(&self) -> String {
        let text = std::fs::read_to_string(&self.controller_log).unwrap_or_default();
        let lines: Vec<&str> =
            text.lines().filter(|l| l.contains("decision") || l.contains("stopped")).collect();
        lines[lines.len().saturating_sub(40)..].join("\n")
    }

    fn truth(&self) -> Pose2 {
        *self.heard.lock().unwrap().truth.last().unwrap()
    }

    /// A world point in the odometry frame (odometry starts at the start pose).
    fn odom_of(&self, world: [f64; 2]) -> [f64; 2] {
        self.start.point_in_base(world)
    }

    fn wait_done(&self, step: u32) -> vm::DiscreteAction {
        let done = vln_testkit::wait_for(LONG, || {
            self.heard.lock().unwrap().dones.iter().find(|d| d.step == step).cloned()
        });
        done.unwrap_or_else(|| panic!("no action_done for step {step}"))
    }

    fn wait_stop(&self, timeout: Duration) -> vm::DiscreteAction {
        let stop = vln_testkit::wait_for(timeout, || {
            self.heard.lock().unwrap().actions.iter().find(|a| a.action == vm::DiscreteAction::STOP).cloned()
        });
        stop.unwrap_or_else(|| {
            let h = self.heard.lock().unwrap();
            panic!(
                "the controller never stopped; actions {:?}",
                h.actions.iter().map(|a| (a.action, a.reason.clone())).collect::<Vec<_>>()
            )
        })
    }
}

/// The lab's obstacles as the mapper would see them, in the odometry frame of a run that starts
/// at `start`: every cell whose centre is inside a wall, an object or outside the room.
fn ground_truth_grid(start: Pose2, fence_around: Option<[f64; 2]>) -> OccupancyGrid {
    let world = vln_sim::World::from_path(&repo_root().join("config/worlds/lab.yaml")).unwrap();
    let collide = CollisionWorld::new(&world, 0.0);
    let frame = MapFrame::new(0.05, 24.0, 24.0).unwrap();
    let corners = [[-0.5, -0.5], [8.5, -0.5], [-0.5, 6.5], [8.5, 6.5]].map(|c| start.point_in_base(c));
    let cells: Vec<Cell> = corners.iter().map(|c| frame.cell_of(*c)).collect();
    let lo = Cell {
        col: cells.iter().map(|c| c.col).min().unwrap(),
        row: cells.iter().map(|c| c.row).min().unwrap(),
    };
    let hi = Cell {
        col: cells.iter().map(|c| c.col).max().unwrap(),
        row: cells.iter().map(|c| c.row).max().unwrap(),
    };
    let (w, h) = ((hi.col - lo.col + 1) as u32, (hi.row - lo.row + 1) as u32);
    let mut grid = OccupancyGrid::filled(frame, lo, w, h, Occupancy::Free);
    for i in 0..grid.data.len() {
        let p_world = start.point_from_base(frame.cell_centre_in_odom(grid.cell_at(i)));
        let fenced = fence_around.is_some_and(|f| {
            let r = (p_world[0] - f[0]).hypot(p_world[1] - f[1]);
            (0.5..0.6).contains(&r)
        });
        if collide.clearance_m(p_world) < 0.0 || fenced {
            grid.data[i] = Occupancy::Obstacle;
        }
    }
    grid
}

/// Publishes the grid with fresh stamps (sim time) every 200 ms of wall time until dropped.
struct MapFeed {
    stop: Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl MapFeed {
    fn start(ros: &Arc<rosrust::api::Ros>, grid: &OccupancyGrid) -> Self {
        let publisher = ros.publish::<nav_msgs::OccupancyGrid>("/vln/vlmap/occupancy", 2).unwrap();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (s, r) = (Arc::clone(&stop), Arc::clone(ros));
        let mut msg = vln_ros::occupancy::occupancy_to_msg(grid, "odom", vln_core::Stamp::default());
        let thread = std::thread::spawn(move || {
            while !s.load(std::sync::atomic::Ordering::SeqCst) {
                msg.header.stamp = r.now();
                let _ = publisher.send(msg.clone());
                std::thread::sleep(Duration::from_millis(200));
            }
        });
        Self { stop, thread: Some(thread) }
    }
}

impl Drop for MapFeed {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn point_goal(target_in_odom: [f64; 2], action_index: u32) -> vm::PointGoal {
    let mut g = vm::PointGoal { action_index, target_yaw_rad: f64::NAN, ..Default::default() };
    g.header.frame_id = "odom".into();
    g.target.x = target_in_odom[0];
    g.target.y = target_in_odom[1];
    g
}

const CONTROLLER_YAML: &str = "controller:\n  max_steps: 120\n";

/// The mapper node with geometry only (no encoder, one feature channel to keep it small), no map
/// file, publishing twice a second of simulated time.
const MAPPER_YAML: &str = "encoder: none\nmap:\n  feature_dim: 1\n  initial_size_m: 12.0\n\
    publish_rate_hz: 2.0\nsave_path: \"\"\nsave_on_shutdown: false\n";

/// Sends goals every 0.5 s of wall time (as the localizer does) until the controller stops.
fn drive_to(rig: &Rig, goal_world: [f64; 2], timeout: Duration) -> (vm::DiscreteAction, Duration) {
    let publisher = rig.ros.publish::<vm::PointGoal>("/vln/goal", 2).unwrap();
    let connected = vln_testkit::wait_for(LONG, || (publisher.subscriber_count() > 0).then_some(()));
    assert!(connected.is_some(), "the controller never subscribed to /vln/goal");
    let goal = point_goal(rig.odom_of(goal_world), 0);
    let started = Instant::now();
    let stop = vln_testkit::wait_for(timeout, || {
        let _ = publisher.send(goal.clone());
        std::thread::sleep(Duration::from_millis(500));
        rig.heard.lock().unwrap().actions.iter().find(|a| a.action == vm::DiscreteAction::STOP).cloned()
    });
    let stop = stop.unwrap_or_else(|| {
        let h = rig.heard.lock().unwrap();
        panic!(
            "no stop within {timeout:?}; actions {:?}",
            h.actions.iter().map(|a| (a.action, a.reason.clone())).collect::<Vec<_>>()
        )
    });
    (stop, started.elapsed())
}

fn results_file(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}.json"))
}

/// Writes the fault runs' stop reasons for the report.
fn record_stop(name: &str, stop: &vm::DiscreteAction) {
    let record = serde_json::json!({"success": stop.success, "reason": stop.reason, "step": stop.step});
    std::fs::write(results_file(&format!("fault_{name}")), record.to_string()).unwrap();
}

#[test]
fn bridge_executes_steps_on_the_simulator_within_2_cm_and_1_deg() {
    let rig = Rig::with_mapper(Pose2::new(3.0, 3.0, 0.0), "{}\n", None, false, BRIDGE_RTF);
    let publisher = rig.ros.publish::<vm::DiscreteAction>("/vln/action", 10).unwrap();
    let connected = vln_testkit::wait_for(LONG, || (publisher.subscriber_count() > 0).then_some(()));
    assert!(connected.is_some(), "the bridge never subscribed");
    let plan =
        [(1u8, 0.25, 0.0), (2, 0.0, 15.0), (1, 0.25, 0.0), (3, 0.0, -15.0), (3, 0.0, -15.0), (1, 0.25, 0.0)];
    let mut errors = Vec::new();
    for (i, (action, forward_m, turn_deg)) in plan.iter().enumerate() {
        let step = i as u32 + 1;
        std::thread::sleep(Duration::from_millis(300));
        let before = rig.truth();
        let msg = vm::DiscreteAction {
            action: *action,
            step,
            forward_m: *forward_m,
            turn_rad: f64::to_radians(*turn_deg),
            ..Default::default()
        };
        publisher.send(msg).unwrap();
        let done = rig.wait_done(step);
        assert!(done.success, "step {step}: {done:?}");
        std::thread::sleep(Duration::from_millis(300)); // let the base come to rest
        let after = rig.truth();
        let moved = before.point_in_base([after.x_m, after.y_m]);
        let turned_deg = vln_core::wrap_angle(after.yaw_rad - before.yaw_rad).to_degrees();
        let forward_err_m = moved[0] - forward_m;
        let lateral_m = moved[1];
        let turn_err_deg = turned_deg - turn_deg;
        assert!(forward_err_m.abs() <= 0.02, "step {step}: drove {:.4} m for {forward_m}", moved[0]);
        assert!(lateral_m.abs() <= 0.02, "step {step}: drifted {lateral_m:.4} m sideways");
        assert!(turn_err_deg.abs() <= 1.0, "step {step}: turned {turned_deg:.3} deg for {turn_deg}");
        errors.push(serde_json::json!({"step": step, "action": action, "forward_err_m": forward_err_m,
            "lateral_m": lateral_m, "turn_err_deg": turn_err_deg}));
    }
    let h = rig.heard.lock().unwrap();
    let max_v = h.twists.iter().map(|t| t.0.abs()).fold(0.0, f64::max);
    let max_w = h.twists.iter().map(|t| t.1.abs()).fold(0.0, f64::max);
    assert!(
        max_v <= 0.2 + 1e-9 && max_w <= 1.0 + 1e-9,
        "velocity limits exceeded: {max_v} m/s, {max_w} rad/s"
    );
    assert!(max_v > 0.1, "the bridge never drove at speed ({max_v} m/s)");
    assert_eq!(h.bumper_presses, 0);
    let summary = serde_json::json!({"steps": errors, "max_linear_mps": max_v, "max_angular_rps": max_w});
    std::fs::write(results_file("bridge_accuracy"), summary.to_string()).unwrap();
}

/// One planner run: start, goal (world frame); the controller must report the goal reached,
/// ground truth must be within 0.25 m of the goal and the bumper never pressed.
fn planner_run(name: &str, start: Pose2, goal_world: [f64; 2], mapper: bool) -> serde_json::Value {
    let rig = Rig::with_mapper(start, "{}\n", Some(CONTROLLER_YAML), mapper, RTF);
    // Without the mapper, the test feeds the world's ground truth.
    let _map = (!mapper).then(|| MapFeed::start(&rig.ros, &ground_truth_grid(start, None)));
    let (stop, elapsed) = drive_to(&rig, goal_world, Duration::from_secs(240));
    let truth = rig.truth();
    let miss_m = (truth.x_m - goal_world[0]).hypot(truth.y_m - goal_world[1]);
    let h = rig.heard.lock().unwrap();
    assert!(stop.success && stop.reason.contains("goal reached"), "{name}: {stop:?}");
    assert!(miss_m <= 0.25, "{name}: stopped {miss_m:.3} m from the goal at {truth:?}");
    assert_eq!(h.bumper_presses, 0, "{name}: the bumper was pressed");
    assert!(
        h.dones.iter().all(|d| d.success),
        "{name}: a motion failed: {:?}",
        h.dones.iter().find(|d| !d.success)
    );
    // No collision by ground truth too: the robot's disk (vln_sim's default radius) never
    // touched a wall or an object anywhere along the trajectory.
    let world = vln_sim::World::from_path(&repo_root().join("config/worlds/lab.yaml")).unwrap();
    let collide = CollisionWorld::new(&world, vln_sim::SimConfig::default().robot_radius_m);
    let min_clearance_m =
        h.truth.iter().map(|p| collide.clearance_m([p.x_m, p.y_m])).fold(f64::INFINITY, f64::min);
    assert!(min_clearance_m > 0.0, "{name}: the robot touched an obstacle ({min_clearance_m:.3} m)");
    let moves = h.actions.iter().filter(|a| a.action != vm::DiscreteAction::STOP).count();
    serde_json::json!({"run": name, "miss_m": miss_m, "actions": moves, "min_clearance_m": min_clearance_m,
        "wall_s": elapsed.as_secs_f64()})
}

#[test]
fn planner_reaches_goals_ahead_behind_a_box_and_across_the_lab() {
    let runs = [
        // 2 m straight ahead from the lab's centre.
        planner_run("ahead_2m", Pose2::new(4.0, 3.0, 0.0), [6.0, 3.0], false),
        // 1.5 m to the robot's left with the box (5.6, 1.9) in between.
        planner_run("left_behind_box", Pose2::new(5.6, 1.1, 0.0), [5.6, 2.6], false),
        // About 3 m across the lab, past the stool and the table.
        planner_run("across_3m", Pose2::new(1.3, 2.6, 0.0), [4.2, 3.4], false),
    ];
    std::fs::write(results_file("planner_runs"), serde_json::Value::Array(runs.to_vec()).to_string())
        .unwrap();
}

#[test]
fn planner_reaches_goals_on_the_mapper_nodes_occupancy() {
    // The same goals, on the occupancy grid the real vln_mapper node builds from the simulated
    // depth camera as the robot goes (unknown cells are allowed at a cost).
    let runs = [
        planner_run("ahead_2m_mapped", Pose2::new(4.0, 3.0, 0.0), [6.0, 3.0], true),
        planner_run("left_behind_box_mapped", Pose2::new(5.6, 1.1, 0.0), [5.6, 2.6], true),
        planner_run("across_3m_mapped", Pose2::new(1.3, 2.6, 0.0), [4.2, 3.4], true),
    ];
    std::fs::write(results_file("planner_runs_mapped"), serde_json::Value::Array(runs.to_vec()).to_string())
        .unwrap();
}

#[test]
fn a_goal_inside_an_obstacle_and_an_unreachable_goal_stop_with_a_reason() {
    let start = Pose2::new(4.0, 3.0, 0.0);
    {
        let rig = Rig::new(start, "{}\n", Some(CONTROLLER_YAML));
        let _map = MapFeed::start(&rig.ros, &ground_truth_grid(start, None));
        // The box's centre.
        let (stop, _) = drive_to(&rig, [5.6, 1.9], Duration::from_secs(180));
        record_stop("goal_in_obstacle", &stop);
        assert!(
            stop.reason.contains("inside an obstacle"),
            "{stop:?}, at {:?}; the controller's last decisions:\n{}",
            rig.truth(),
            rig.decisions()
        );
        assert_eq!(rig.heard.lock().unwrap().bumper_presses, 0);
    }
    {
        let rig = Rig::new(start, "{}\n", Some(CONTROLLER_YAML));
        // A goal 1 m behind the robot, fenced off on the map by a ring of obstacles.
        let _map = MapFeed::start(&rig.ros, &ground_truth_grid(start, Some([3.0, 3.0])));
        let (stop, _) = drive_to(&rig, [3.0, 3.0], Duration::from_secs(60));
        record_stop("unreachable", &stop);
        assert!(!stop.success && stop.reason.contains("unreachable"), "{stop:?}");
        let truth = rig.truth();
        assert!((truth.x_m - start.x_m).hypot(truth.y_m - start.y_m) < 0.05, "the robot moved: {truth:?}");
    }
}

#[test]
fn a_bumper_press_and_lost_odometry_stop_the_robot_with_a_reason() {
    let start = Pose2::new(4.0, 3.0, 0.0);
    {
        let rig = Rig::new(start, "{}\n", Some(CONTROLLER_YAML));
        let _map = MapFeed::start(&rig.ros, &ground_truth_grid(start, None));
        let bumper = rig.ros.publish::<kobuki_msgs::BumperEvent>("/mobile_base/events/bumper", 2).unwrap();
        let goals = rig.ros.publish::<vm::PointGoal>("/vln/goal", 2).unwrap();
        let connected = vln_testkit::wait_for(LONG, || {
            (goals.subscriber_count() > 0 && bumper.subscriber_count() > 0).then_some(())
        });
        assert!(connected.is_some());
        let goal = point_goal(rig.odom_of([6.0, 3.0]), 0);
        // Press the bumper while the robot drives forward.
        let moving = vln_testkit::wait_for(LONG, || {
            let _ = goals.send(goal.clone());
            std::thread::sleep(Duration::from_millis(100));
            rig.heard.lock().unwrap().twists.iter().any(|t| t.0 > 0.05).then_some(())
        });
        assert!(moving.is_some(), "the robot never drove forward");
        bumper
            .send(kobuki_msgs::BumperEvent {
                bumper: kobuki_msgs::BumperEvent::CENTER,
                state: kobuki_msgs::BumperEvent::PRESSED,
            })
            .unwrap();
        let stop = rig.wait_stop(LONG);
        record_stop("bumper", &stop);
        assert!(!stop.success && stop.reason.contains("Bumper"), "{stop:?}");
        assert!(stop.reason.contains("retries used"), "{stop:?}");
        let h = rig.heard.lock().unwrap();
        assert_eq!(h.twists.last().map(|t| (t.0, t.1)), Some((0.0, 0.0)), "the base was not stopped");
        // The press during the forward step is marked on the planner's contact layer: the
        // controller re-plans (it turns away) instead of stopping. This test never releases the
        // bumper, so the bridge refuses every later forward: each refusal is decided again until
        // the goal's retries are used, and then the controller stops with the bumper's reason.
        let bumped = h.dones.iter().find(|d| !d.success && d.action == vm::DiscreteAction::MOVE_FORWARD);
        let bumped = bumped.map(|d| d.step).expect("the forward step stopped by the bumper");
        let turned = h.actions.iter().any(|a| {
            a.step > bumped
                && (a.action == vm::DiscreteAction::TURN_LEFT || a.action == vm::DiscreteAction::TURN_RIGHT)
        });
        assert!(
            turned,
            "no re-plan after the contact: {:?}",
            h.actions.iter().map(|a| (a.step, a.action)).collect::<Vec<_>>()
        );
    }
    {
        // The bridge reads odometry through a relay that this test cuts mid-action.
        let bridge_yaml = "topics:\n  odom: /test/odom_relay\n";
        let rig = Rig::new(start, bridge_yaml, Some(CONTROLLER_YAML));
        let _map = MapFeed::start(&rig.ros, &ground_truth_grid(start, None));
        let relay = rig.ros.publish::<nav_msgs::Odometry>("/test/odom_relay", 50).unwrap();
        let cut = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let c = Arc::clone(&cut);
        let _relay_sub = rig
            .ros
            .subscribe("/odom", 100, move |m: nav_msgs::Odometry| {
                if !c.load(std::sync::atomic::Ordering::SeqCst) {
                    let _ = relay.send(m);
                }
            })
            .unwrap();
        let goals = rig.ros.publish::<vm::PointGoal>("/vln/goal", 2).unwrap();
        let goal = point_goal(rig.odom_of([6.0, 3.0]), 0);
        let moving = vln_testkit::wait_for(LONG, || {
            let _ = goals.send(goal.clone());
            std::thread::sleep(Duration::from_millis(100));
            rig.heard.lock().unwrap().twists.iter().any(|t| t.0 > 0.05).then_some(())
        });
        assert!(moving.is_some(), "the robot never drove forward");
        cut.store(true, std::sync::atomic::Ordering::SeqCst);
        // The controller still hears odometry, so it decides again after each motion the bridge
        // stops or refuses for lack of odometry, then stops once the goal's retries are used.
        let stop = rig.wait_stop(LONG);
        record_stop("odometry_stale", &stop);
        assert!(
            !stop.success && stop.reason.contains("odometry") && stop.reason.contains("retries used"),
            "{stop:?}"
        );
        let h = rig.heard.lock().unwrap();
        assert_eq!(h.twists.last().map(|t| (t.0, t.1)), Some((0.0, 0.0)), "the base was not stopped");
    }
}
