//! `vln instruct TEXT`: gives a running vln-ros graph (sim.launch, locobot.launch) an instruction
//! on `/vln/instruction`, prints the plan and every change of `/vln/status` as it happens, and
//! exits when the episode ends: 0 succeeded, 1 failed, 2 the parser refused the instruction,
//! 3 timed out, 4 the robot took `--max-steps` moving actions. With `--out DIR` it also writes what the episode left: the final occupancy and
//! semantic maps (PNG), the trajectory drawn over the occupancy map (PNG) and `summary.json`; each
//! PNG has a 1 m scale bar and a legend in a panel on its right (`vln_eval::draw`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use vln_eval::draw::{occupancy_legend, semantic_legend, with_panel, LegendEntry, Swatch};
use vln_msgs::{kobuki_msgs, nav_msgs, sensor_msgs, std_msgs, vln_msgs as vm};

/// Arguments of `vln instruct`.
#[derive(Debug, Args)]
pub struct InstructArgs {
    /// The instruction, e.g. "Go to the left side of the green chair."
    pub text: String,
    /// Give up after this many seconds of wall-clock time.
    #[arg(long, default_value_t = 900.0, value_parser = crate::seconds, allow_negative_numbers = true)]
    pub timeout_s: f64,
    /// How long to wait for the ROS master and for the parser to subscribe to the instruction topic.
    #[arg(long, default_value_t = 60.0, value_parser = crate::seconds, allow_negative_numbers = true)]
    pub wait_s: f64,
    /// Write maps, trajectory and a JSON summary here when the episode ends.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop following after this many moving actions (forward, turns) and exit 4, as an
    /// evaluation's step limit; the robot itself is not stopped.
    #[arg(long)]
    pub max_steps: Option<u32>,
}

/// What arrives from the graph while the episode runs.
enum Event {
    Status(vm::EpisodeStatus),
    Plan(vm::Plan),
    ParserStatus(String),
    Odometry(nav_msgs::Odometry),
    GroundTruth(nav_msgs::Odometry),
    Occupancy(nav_msgs::OccupancyGrid),
    Semantic(sensor_msgs::Image),
    ActionDone(vm::DiscreteAction),
    Bumper(kobuki_msgs::BumperEvent),
}

/// The episode as seen from outside, written to `summary.json` (and read back by `vln eval --ros`).
#[derive(Debug, Default, Serialize, Deserialize)]
pub struct Summary {
    /// The instruction given.
    pub instruction: String,
    /// succeeded, failed, refused, timeout or step_limit.
    pub outcome: String,
    /// Why it failed (the localizer's or parser's reason).
    pub reason: String,
    /// Moving actions (forward, turns) the bridge completed for this instruction.
    pub steps: u32,
    /// The plan, one macro-action per entry, e.g. `move_to(box)`.
    pub plan: Vec<String>,
    /// Bumper presses during the episode.
    pub collisions: u32,
    /// From sending the instruction to the end, wall-clock seconds.
    pub wall_time_s: f64,
    /// Odometry poses `[x_m, y_m, yaw_rad]`, one every 2 cm or 5 degrees of motion.
    pub trajectory_in_odom: Vec<[f64; 3]>,
    /// Ground-truth poses in the world frame when a simulator publishes them (the last one is
    /// the pose at the end, whatever it moved).
    pub trajectory_in_world: Vec<[f64; 3]>,
    /// Where the ground truth put the robot when each step of the plan finished: (step index,
    /// `[x_m, y_m, yaw_rad]`), from `/vln/status` moving on to the next step (or succeeding).
    #[serde(default)]
    pub step_arrivals_in_world: Vec<(usize, [f64; 3])>,
}

/// Runs the command; the exit code says how the episode ended.
pub fn run(args: &InstructArgs) -> Result<ExitCode> {
    let name = format!("vln_instruct_{}", std::process::id());
    let wait = Duration::from_secs_f64(args.wait_s);
    let started = Instant::now();
    // The master may still be starting (roslaunch in the background): retry until --wait-s.
    let ros = loop {
        match rosrust::api::Ros::new(&name) {
            Ok(ros) => break ros,
            Err(e) if started.elapsed() > wait => {
                bail!("cannot reach the ROS master after {wait:?} (is roscore or roslaunch running?): {e}")
            }
            Err(_) => std::thread::sleep(Duration::from_millis(500)),
        }
    };
    let (tx, rx) = mpsc::channel::<Event>();
    let subscriptions = subscribe_all(&ros, &tx)?;
    let publisher = ros
        .publish::<std_msgs::String>("/vln/instruction", 1)
        .map_err(|e| anyhow::anyhow!("cannot advertise /vln/instruction: {e}"))?;

    while publisher.subscriber_count() == 0 {
        if started.elapsed() > wait {
            bail!("nothing subscribes to /vln/instruction after {wait:?}: is vln_parser running (roslaunch vln sim.launch)?");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // Latched messages of an earlier episode arrive on connection: let them come, then forget them.
    std::thread::sleep(Duration::from_millis(500));
    let mut latest = Latest::default();
    for event in rx.try_iter() {
        latest.keep_maps(event);
    }

    // Stamps come from the graph's clock (sim time under sim.launch), which this process may not
    // follow (it may start before /use_sim_time is set): the plan for this instruction, received
    // after sending, gives the episode's start time in the graph's clock.
    let mut plan_stamp: Option<rosrust::Time> = None;
    publisher
        .send(std_msgs::String { data: args.text.clone() })
        .map_err(|e| anyhow::anyhow!("cannot publish the instruction: {e}"))?;
    println!("instruction: {}", args.text);

    let mut summary = Summary { instruction: args.text.clone(), ..Summary::default() };
    let deadline = Instant::now() + Duration::from_secs_f64(args.timeout_s);
    let mut last_line = String::new();
    let mut moving_steps = 0u32;
    let mut last_ground_truth: Option<[f64; 3]> = None;
    let code = loop {
        let Some(left) = deadline.checked_duration_since(Instant::now()) else {
            summary.outcome = "timeout".into();
            println!("timed out after {:.0} s", args.timeout_s);
            break ExitCode::from(3);
        };
        let event = match rx.recv_timeout(left.min(Duration::from_millis(500))) {
            Ok(event) => event,
            Err(mpsc::RecvTimeoutError::Timeout) => continue,
            Err(mpsc::RecvTimeoutError::Disconnected) => bail!("lost the ROS subscriptions"),
        };
        match event {
            Event::Plan(plan) if plan.instruction == args.text && plan_stamp.is_none() => {
                plan_stamp = Some(plan.header.stamp);
                summary.plan = plan.actions.iter().map(describe_action).collect();
                println!("plan ({}): {}", plan.backend, summary.plan.join(", "));
            }
            Event::ParserStatus(status) if status.starts_with("refused") => {
                summary.outcome = "refused".into();
                summary.reason = status.clone();
                println!("{status}");
                break ExitCode::from(2);
            }
            Event::Status(status)
                if status.instruction == args.text
                    && plan_stamp.is_some_and(|t| status.header.stamp >= t) =>
            {
                summary.steps = status.step;
                let index = status.action_index as usize;
                let finished = if status.state == vm::EpisodeStatus::SUCCEEDED { index + 1 } else { index };
                if let Some(pose) = last_ground_truth {
                    let recorded = summary.step_arrivals_in_world.last().map_or(0, |(i, _)| i + 1);
                    for step in recorded..finished {
                        summary.step_arrivals_in_world.push((step, pose));
                    }
                }
                let line = status_line(&status);
                if line != last_line {
                    println!("{line}");
                    last_line = line;
                }
                match status.state {
                    vm::EpisodeStatus::SUCCEEDED => {
                        summary.outcome = "succeeded".into();
                        break ExitCode::SUCCESS;
                    }
                    vm::EpisodeStatus::FAILED => {
                        summary.outcome = "failed".into();
                        summary.reason = status.reason.clone();
                        break ExitCode::from(1);
                    }
                    _ => {}
                }
            }
            Event::Odometry(odom) => push_if_moved(&mut summary.trajectory_in_odom, pose_of(&odom)),
            Event::GroundTruth(odom) => {
                let pose = pose_of(&odom);
                last_ground_truth = Some(pose);
                push_if_moved(&mut summary.trajectory_in_world, pose);
            }
            // Only what happens after this instruction's plan counts.
            Event::ActionDone(done) if plan_stamp.is_some_and(|t| done.header.stamp >= t) => {
                if done.action != vm::DiscreteAction::STOP {
                    moving_steps += 1;
                }
                if args.max_steps.is_some_and(|max| moving_steps >= max) {
                    summary.outcome = "step_limit".into();
                    summary.steps = moving_steps;
                    summary.reason = format!("{moving_steps} moving actions taken; last: {last_line}");
                    println!("step limit: {moving_steps} moving actions");
                    break ExitCode::from(4);
                }
            }
            Event::Bumper(event)
                if plan_stamp.is_some() && event.state == kobuki_msgs::BumperEvent::PRESSED =>
            {
                summary.collisions += 1;
            }
            other => latest.keep_maps(other),
        }
    };
    // The episode can end while the base still executes its last motion (a step is done within
    // a tolerance): follow it until it rests, so the trajectory and the steps are complete.
    let still_for = Duration::from_millis(800);
    let settle_deadline = Instant::now() + Duration::from_secs(10);
    let mut last_motion = Instant::now();
    while Instant::now() < settle_deadline && last_motion.elapsed() < still_for {
        let Ok(event) = rx.recv_timeout(Duration::from_millis(100)) else { continue };
        match event {
            Event::GroundTruth(odom) => {
                let pose = pose_of(&odom);
                if last_ground_truth.is_some_and(|last| moved(&last, &pose, 0.002, 0.2f64.to_radians())) {
                    last_motion = Instant::now();
                }
                last_ground_truth = Some(pose);
                push_if_moved(&mut summary.trajectory_in_world, pose);
            }
            Event::Odometry(odom) => push_if_moved(&mut summary.trajectory_in_odom, pose_of(&odom)),
            Event::ActionDone(done) if done.action != vm::DiscreteAction::STOP => {
                summary.steps += 1;
                last_motion = Instant::now();
            }
            other => latest.keep_maps(other),
        }
    }
    if let Some(pose) = last_ground_truth {
        if summary.trajectory_in_world.last() != Some(&pose) {
            summary.trajectory_in_world.push(pose);
        }
    }
    summary.wall_time_s = started.elapsed().as_secs_f64();
    drop(subscriptions);
    if let Some(dir) = &args.out {
        let names = semantic_label_names(&ros);
        write_outputs(dir, &summary, &latest, names.as_deref())
            .with_context(|| format!("writing the outputs to {}", dir.display()))?;
        println!("outputs written to {}", dir.display());
    }
    Ok(code)
}

fn subscribe_all(ros: &rosrust::api::Ros, tx: &mpsc::Sender<Event>) -> Result<Vec<rosrust::Subscriber>> {
    fn sub<T: rosrust::Message>(
        ros: &rosrust::api::Ros,
        topic: &str,
        tx: &mpsc::Sender<Event>,
        wrap: fn(T) -> Event,
    ) -> Result<rosrust::Subscriber> {
        let tx = tx.clone();
        ros.subscribe(topic, 10, move |msg: T| {
            let _ = tx.send(wrap(msg));
        })
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {topic}: {e}"))
    }
    Ok(vec![
        sub(ros, "/vln/status", tx, Event::Status)?,
        sub(ros, "/vln/plan", tx, Event::Plan)?,
        sub(ros, "/vln_parser/status", tx, |m: std_msgs::String| Event::ParserStatus(m.data))?,
        sub(ros, "/odom", tx, Event::Odometry)?,
        sub(ros, "/vln/sim/ground_truth", tx, Event::GroundTruth)?,
        sub(ros, "/vln/vlmap/occupancy", tx, Event::Occupancy)?,
        sub(ros, "/vln/vlmap/semantic", tx, Event::Semantic)?,
        sub(ros, "/vln/action_done", tx, Event::ActionDone)?,
        sub(ros, "/mobile_base/events/bumper", tx, Event::Bumper)?,
    ])
}

/// The latest map layers, for the outputs.
#[derive(Default)]
struct Latest {
    occupancy: Option<nav_msgs::OccupancyGrid>,
    semantic: Option<sensor_msgs::Image>,
}

impl Latest {
    fn keep_maps(&mut self, event: Event) {
        match event {
            Event::Occupancy(grid) => self.occupancy = Some(grid),
            Event::Semantic(image) => self.semantic = Some(image),
            _ => {}
        }
    }
}

/// Keeps a trajectory short: a pose is added once the robot moved 2 cm or turned 5 degrees.
fn push_if_moved(trajectory: &mut Vec<[f64; 3]>, pose: [f64; 3]) {
    if trajectory.last().is_none_or(|last| moved(last, &pose, 0.02, 5f64.to_radians())) {
        trajectory.push(pose);
    }
}

/// `pose` is more than `distance_m` or `angle_rad` away from `last`.
fn moved(last: &[f64; 3], pose: &[f64; 3], distance_m: f64, angle_rad: f64) -> bool {
    let turned = (pose[2] - last[2]).sin().atan2((pose[2] - last[2]).cos()).abs();
    (pose[0] - last[0]).hypot(pose[1] - last[1]) > distance_m || turned > angle_rad
}

fn pose_of(odom: &nav_msgs::Odometry) -> [f64; 3] {
    let p = &odom.pose.pose;
    let q = &p.orientation;
    let yaw_rad = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    [p.position.x, p.position.y, yaw_rad]
}

fn describe_action(action: &vm::MacroAction) -> String {
    match action.name.as_str() {
        "move_forward" => format!("move_forward({} m)", action.dist_m),
        "turn_left" | "turn_right" => format!("{}({} deg)", action.name, action.angle_deg),
        "move_in_between" => format!("move_in_between({}, {})", action.landmark, action.landmark2),
        name if !action.landmark.is_empty() => format!("{name}({})", action.landmark),
        name => name.to_string(),
    }
}

fn status_line(status: &vm::EpisodeStatus) -> String {
    let state = match status.state {
        vm::EpisodeStatus::IDLE => "idle",
        vm::EpisodeStatus::RUNNING => "running",
        vm::EpisodeStatus::SEARCHING => "searching",
        vm::EpisodeStatus::SUCCEEDED => "succeeded",
        vm::EpisodeStatus::FAILED => "FAILED",
        _ => "unknown state",
    };
    let mut line = format!(
        "[step {:>3}] action {}/{} {}: {state}",
        status.step,
        (status.action_index + 1).min(status.num_actions.max(1)),
        status.num_actions,
        status.action
    );
    if !status.reason.is_empty() {
        line.push_str(" - ");
        line.push_str(&status.reason);
    }
    line
}

/// The names of the mapper's semantic layer (label `i` has colour `label_colour(i)`): the mapper
/// node's `default_labels` parameter, or its default list when the parameter is not set (the node
/// then uses that list too); `None` when the parameter cannot be read as a list of names.
fn semantic_label_names(ros: &rosrust::api::Ros) -> Option<Vec<String>> {
    let param = ros.param("/vln_mapper/default_labels")?;
    match param.exists() {
        Ok(true) => match param.get::<Vec<String>>() {
            Ok(names) => Some(names),
            Err(e) => {
                tracing::warn!(error = %e, "/vln_mapper/default_labels is not a list of names: semantic.png without legend");
                None
            }
        },
        Ok(false) => Some(vln_nodes::mapper_node::MapperNodeConfig::default().default_labels),
        Err(e) => {
            tracing::warn!(error = %e, "cannot read /vln_mapper/default_labels: semantic.png without legend");
            None
        }
    }
}

/// Writes summary.json and the pictures, each with a 1 m scale bar and a legend (the semantic
/// picture's labels when `label_names` is known, else the scale only).
fn write_outputs(
    dir: &Path,
    summary: &Summary,
    latest: &Latest,
    label_names: Option<&[String]>,
) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(summary)?)?;
    // Every layer of the map shares the occupancy grid's resolution: one pixel per cell.
    let px_per_m = latest
        .occupancy
        .as_ref()
        .map(|grid| f64::from(grid.info.resolution))
        .filter(|r| *r > 0.0)
        .map(|r| 1.0 / r);
    if let Some(grid) = &latest.occupancy {
        let mut picture = occupancy_picture(grid);
        let legend = occupancy_legend();
        with_panel(&picture, px_per_m, &legend)?.save(dir.join("map.png"))?;
        draw_trajectory(&mut picture, grid, &summary.trajectory_in_odom);
        let mut legend = legend;
        legend.push(LegendEntry::new(Swatch::Line([220, 30, 30]), "trajectory (odometry)"));
        with_panel(&picture, px_per_m, &legend)?.save(dir.join("trajectory.png"))?;
    }
    if let Some(image) = &latest.semantic {
        if image.encoding == "rgb8" && image.step == image.width * 3 {
            let picture = image::RgbImage::from_raw(image.width, image.height, image.data.clone())
                .context("semantic image of the wrong size")?;
            let legend = label_names
                .map(|names| semantic_legend(picture.pixels().map(|p| p.0), names))
                .unwrap_or_default();
            with_panel(&picture, px_per_m, &legend)?.save(dir.join("semantic.png"))?;
        }
    }
    Ok(())
}

/// The occupancy grid as a picture with +y up: free white, obstacle black, unknown grey.
fn occupancy_picture(grid: &nav_msgs::OccupancyGrid) -> image::RgbImage {
    let (width, height) = (grid.info.width, grid.info.height);
    image::RgbImage::from_fn(width, height, |x, y| {
        let row = height - 1 - y;
        let value = grid.data.get((row * width + x) as usize).copied().unwrap_or(-1);
        match value {
            v if v < 0 => image::Rgb([128, 128, 128]),
            v if v >= 50 => image::Rgb([0, 0, 0]),
            _ => image::Rgb([255, 255, 255]),
        }
    })
}

fn draw_trajectory(picture: &mut image::RgbImage, grid: &nav_msgs::OccupancyGrid, poses: &[[f64; 3]]) {
    let resolution = f64::from(grid.info.resolution);
    if resolution <= 0.0 {
        return;
    }
    let origin = &grid.info.origin.position;
    for pose in poses {
        let col = ((pose[0] - origin.x) / resolution).floor();
        let row = ((pose[1] - origin.y) / resolution).floor();
        if col < 0.0 || row < 0.0 || col >= f64::from(picture.width()) || row >= f64::from(picture.height()) {
            continue;
        }
        // Cell indices are within the picture, checked above.
        let (x, y) = (col as u32, picture.height() - 1 - row as u32);
        picture.put_pixel(x, y, image::Rgb([220, 30, 30]));
    }
}
