//! The `vln_sim` node: the simulated LoCoBot on ROS. [`SimLoop`] advances the pure
//! [`vln_sim::Simulator`] in simulated time (velocity commands integrated with collisions,
//! odometry at `odom_rate_hz`, D435 frames at `camera_rate_hz`, an optional script of discrete
//! actions executed by the driver bridge's [`ActionExecutor`] through the same velocity path), and
//! [`run`] publishes what each step produced, paced against the wall clock by `real_time_factor`,
//! with `/clock` carrying the simulated time. Everything random comes from `sim.seed`, and nothing
//! in a scripted run depends on the wall clock, so the same seed gives the same messages.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rosrust::api::Ros;
use serde::{Deserialize, Serialize};
use tracing::{debug, info, warn};
use vln_bridge::{ActionExecutor, BridgeConfig, Completion, Hazard, OdomSample, SafetyEvent, Twist};
use vln_core::{DiscreteAction, Pose2, Stamp};
use vln_msgs::{geometry_msgs, kobuki_msgs, nav_msgs, sensor_msgs, std_msgs, tf2_msgs};
use vln_ros::convert::{camera_info_from_intrinsics, quaternion_from_yaw, time_from_stamp};
use vln_ros::images::{encode_depth_mm, encode_mono16, encode_rgb8, header};
use vln_sim::{Frame, Obstacle, SimConfig, Simulator, World};

use crate::sensor_faults::SensorFaults;

/// Most odometry steps published back to back when catching up after a slow render.
const MAX_CATCH_UP_STEPS: f64 = 5.0;

/// The world frame of world files (ground truth only).
pub const WORLD_FRAME: &str = "world";
/// The odometry frame (kobuki's name).
pub const ODOM_FRAME: &str = "odom";
/// The base frame (kobuki's name).
pub const BASE_FRAME: &str = "base_footprint";
/// The camera body frame (realsense2_camera's name): x forward, z up.
pub const CAMERA_LINK_FRAME: &str = "camera_link";
/// The colour optical frame (realsense2_camera's name): z along the optical axis, x right, y down.
pub const OPTICAL_FRAME: &str = "camera_color_optical_frame";

/// Colour images (rgb8).
pub const COLOR_TOPIC: &str = "/camera/color/image_raw";
/// Depth aligned to colour (16UC1, millimetres).
pub const DEPTH_TOPIC: &str = "/camera/aligned_depth_to_color/image_raw";
/// Colour camera intrinsics.
pub const CAMERA_INFO_TOPIC: &str = "/camera/color/camera_info";
/// Wheel odometry (with drift).
pub const ODOM_TOPIC: &str = "/odom";
/// Ground-truth pose of the base in the world frame.
pub const GROUND_TRUTH_TOPIC: &str = "/vln/sim/ground_truth";
/// Label id per pixel (mono16).
pub const LABEL_IMAGE_TOPIC: &str = "/vln/sim/label_image";
/// JSON array of label names indexed by id (latched).
pub const LABEL_NAMES_TOPIC: &str = "/vln/sim/label_names";
/// Velocity commands in.
pub const VELOCITY_TOPIC: &str = "/mobile_base/commands/velocity";
/// Contact events out.
pub const BUMPER_TOPIC: &str = "/mobile_base/events/bumper";
/// Sensor faults to inject, JSON (`sensor_faults`).
pub const FAULT_TOPIC: &str = "/vln/sim/fault";

/// One frame's messages: colour, depth, camera info, labels.
type FrameMsgs = (sensor_msgs::Image, sensor_msgs::Image, sensor_msgs::CameraInfo, sensor_msgs::Image);

/// The robot's pose when the simulation starts, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartPose {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub yaw_deg: f64,
}

impl Default for StartPose {
    fn default() -> Self {
        // The centre of the lab, facing the chairs (see config/worlds/lab.yaml).
        Self { x_m: 4.0, y_m: 3.0, yaw_deg: 0.0 }
    }
}

/// What the node does when its script has run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScriptEnd {
    /// Shut the node down (a `required` node then ends the launch, e.g. a bag recording).
    Exit,
    /// Keep simulating and accept velocity commands.
    Idle,
}

/// A list of discrete actions the node executes by itself (for recordings).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScriptConfig {
    /// The actions, in order (`move_forward`, `turn_left`, `turn_right`, `stop`); empty: no script,
    /// the node follows `/mobile_base/commands/velocity`.
    pub actions: Vec<DiscreteAction>,
    /// Simulated time standing still before the first action and after each one, seconds.
    pub pause_s: f64,
    /// Simulated time kept running after the last action before the script ends, seconds.
    pub tail_s: f64,
    /// Wait (with time frozen) until every sensor topic has this many subscribers before starting.
    pub wait_for_subscribers: u32,
    /// Give up waiting for subscribers after this much wall time, seconds (0: wait for ever).
    pub wait_timeout_s: f64,
    /// What to do when the script has run.
    pub on_end: ScriptEnd,
    /// The executor that turns each action into velocity commands closed on odometry (the driver
    /// bridge's). Its `steps` must equal the simulator's `actuation` step sizes.
    pub executor: BridgeConfig,
}

impl Default for ScriptConfig {
    fn default() -> Self {
        Self {
            actions: Vec::new(),
            pause_s: 0.5,
            tail_s: 1.0,
            wait_for_subscribers: 0,
            wait_timeout_s: 30.0,
            on_end: ScriptEnd::Exit,
            executor: BridgeConfig::default(),
        }
    }
}

/// The `vln_sim` node's configuration (`config/vln_sim.yaml`, loaded into `~`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimNodeConfig {
    /// World file (config/worlds/*.yaml); a relative path is taken from the working directory.
    pub world: String,
    /// Start pose in the world frame.
    pub start: StartPose,
    /// Simulated time at start, seconds (ROS time 0 means "unset", so start later).
    pub start_time_s: f64,
    /// Simulated seconds per wall second; above 1 runs faster than real time, as far as rendering
    /// allows.
    pub real_time_factor: f64,
    /// Camera frames per simulated second (colour, depth, camera info and labels together).
    pub camera_rate_hz: f64,
    /// Odometry, /tf, ground truth and /clock messages per simulated second; velocity commands are
    /// integrated in steps of this length.
    pub odom_rate_hz: f64,
    /// A velocity command older than this (simulated seconds) counts as zero, as on the Kobuki.
    pub cmd_timeout_s: f64,
    /// Publish the ground-truth label image and label names.
    pub publish_labels: bool,
    /// The simulated robot (seed, camera, depth noise, actuation, odometry drift, footprint).
    pub sim: SimConfig,
    /// The optional script of discrete actions.
    pub script: ScriptConfig,
}

impl Default for SimNodeConfig {
    fn default() -> Self {
        Self {
            world: "config/worlds/lab.yaml".into(),
            start: StartPose::default(),
            start_time_s: 100.0,
            real_time_factor: 1.0,
            camera_rate_hz: 10.0,
            odom_rate_hz: 50.0,
            cmd_timeout_s: 0.6,
            publish_labels: true,
            sim: SimConfig::default(),
            script: ScriptConfig::default(),
        }
    }
}

impl SimNodeConfig {
    /// Checks the node's own fields (the simulator and the executor check theirs).
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("real_time_factor", self.real_time_factor),
            ("camera_rate_hz", self.camera_rate_hz),
            ("odom_rate_hz", self.odom_rate_hz),
            ("start_time_s", self.start_time_s),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                bail!("{field} = {v}: must be positive");
            }
        }
        let non_negative = [
            ("cmd_timeout_s", self.cmd_timeout_s),
            ("script.pause_s", self.script.pause_s),
            ("script.tail_s", self.script.tail_s),
            ("script.wait_timeout_s", self.script.wait_timeout_s),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{field} = {v}: must be zero or positive");
            }
        }
        let s = [self.start.x_m, self.start.y_m, self.start.yaw_deg];
        if !s.iter().all(|v| v.is_finite()) {
            bail!("start = {:?}: must be finite", self.start);
        }
        let steps = self.script.executor.steps;
        let a = &self.sim.actuation;
        if (steps.forward_m - a.forward_step_m).abs() > 1e-9
            || (steps.turn_deg - a.turn_step_deg).abs() > 1e-9
        {
            bail!(
                "script.executor.steps ({} m, {} deg) differ from sim.actuation ({} m, {} deg): one robot has one step size",
                steps.forward_m,
                steps.turn_deg,
                a.forward_step_m,
                a.turn_step_deg
            );
        }
        Ok(())
    }

    /// The world file's path.
    pub fn world_path(&self) -> PathBuf {
        PathBuf::from(&self.world)
    }

    /// The start pose as a planar pose.
    pub fn start_pose(&self) -> Pose2 {
        Pose2::new(self.start.x_m, self.start.y_m, self.start.yaw_deg.to_radians())
    }
}

/// A change of the bumper.
#[derive(Debug, Clone, PartialEq)]
pub enum Contact {
    /// The base touched something (and stopped), on this bumper segment.
    Pressed(Obstacle, vln_sim::Bumper),
    /// The base is free again (the Kobuki reports the release on the segment that was pressed).
    Released(vln_sim::Bumper),
}

/// What one step of simulated time produced: everything the node publishes at `stamp`.
#[derive(Debug, Clone)]
pub struct StepOutput {
    /// Simulated time at the end of the step.
    pub stamp: Stamp,
    /// The odometry estimate at `stamp`.
    pub odometry: vln_sim::Odometry,
    /// The true pose of the base in the world at `stamp`.
    pub world_from_base: Pose2,
    /// The velocity command the step integrated.
    pub twist: Twist,
    /// A bumper change at the end of this step.
    pub contact: Option<Contact>,
    /// A camera frame taken at `stamp`, when one was due.
    pub frame: Option<Frame>,
    /// Script actions that finished in this step.
    pub completions: Vec<Completion>,
    /// True on the one step at which the script (with its tail) has ended.
    pub script_finished: bool,
}

#[derive(Debug)]
struct Script {
    executor: ActionExecutor,
    pending: VecDeque<DiscreteAction>,
    resume_at: Stamp,
    ends_at: Option<Stamp>,
}

/// The simulation loop without ROS: steps the simulator in simulated time, picks the velocity
/// command (the script's executor or the latest received command) and says what to publish.
#[derive(Debug)]
pub struct SimLoop {
    sim: Simulator,
    config: SimNodeConfig,
    start: Stamp,
    odom_ticks: u64,
    frame_ticks: u64,
    command: Option<(Twist, Stamp)>,
    pressed: Option<vln_sim::Bumper>,
    script: Option<Script>,
    pause_s: f64,
    tail_s: f64,
}

impl SimLoop {
    /// A loop over `world` with a validated config.
    pub fn new(world: World, config: SimNodeConfig) -> Result<Self> {
        config.validate()?;
        let start = Stamp::from_secs_f64(config.start_time_s);
        let sim = Simulator::new(world, config.sim.clone(), config.start_pose(), start)
            .context("starting the simulator")?;
        let script = if config.script.actions.is_empty() {
            None
        } else {
            let executor = ActionExecutor::new(config.script.executor.clone())
                .map_err(|e| anyhow::anyhow!("script.executor: {e}"))?;
            Some(Script {
                executor,
                pending: config.script.actions.iter().copied().collect(),
                resume_at: start.plus_secs(config.script.pause_s),
                ends_at: None,
            })
        };
        let (pause_s, tail_s) = (config.script.pause_s, config.script.tail_s);
        Ok(Self {
            sim,
            config,
            start,
            odom_ticks: 0,
            frame_ticks: 0,
            command: None,
            pressed: None,
            script,
            pause_s,
            tail_s,
        })
    }

    /// The simulator (world, poses, time).
    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Simulated time now.
    pub fn now(&self) -> Stamp {
        self.sim.now()
    }

    /// Whether a script is still running.
    pub fn script_running(&self) -> bool {
        self.script.is_some()
    }

    /// A velocity command received now (it holds until `cmd_timeout_s` passes or another comes).
    /// While a script runs, received commands are ignored (the result says so).
    pub fn set_command(&mut self, twist: Twist) -> Result<()> {
        if !(twist.linear_mps.is_finite() && twist.angular_rps.is_finite()) {
            bail!("velocity command ({}, {}) is not finite", twist.linear_mps, twist.angular_rps);
        }
        if self.script.is_some() {
            bail!("a script is running: velocity commands are ignored until it ends");
        }
        self.command = Some((twist, self.sim.now()));
        Ok(())
    }

    fn time_of(&self, ticks: u64, rate_hz: f64) -> Stamp {
        // From the start each time, so the rates do not drift with rounding.
        self.start.plus_secs(ticks as f64 / rate_hz)
    }

    /// Advances simulated time to the next odometry or camera instant and says what to publish.
    pub fn step(&mut self) -> Result<StepOutput> {
        let now = self.sim.now();
        let next_odom = self.time_of(self.odom_ticks + 1, self.config.odom_rate_hz);
        let next_frame = self.time_of(self.frame_ticks + 1, self.config.camera_rate_hz);
        let target = next_odom.min(next_frame);
        let dt_s = target.secs_since(now).max(0.0);
        let mut completions = Vec::new();
        let mut script_finished = false;

        let twist = match &mut self.script {
            Some(script) => {
                let odom = self.sim.odometry();
                script.executor.on_odometry(OdomSample { pose: odom.odom_from_base, stamp: now });
                if !script.executor.is_busy() && now >= script.resume_at {
                    if let Some(action) = script.pending.pop_front() {
                        debug!(%action, "script action");
                        let out = script
                            .executor
                            .start_action(action, now)
                            .map_err(|e| anyhow::anyhow!("starting {action}: {e}"))?;
                        completions.extend(out.completion);
                    }
                }
                let out = script.executor.tick(now);
                completions.extend(out.completion);
                out.twist
            }
            None => match self.command {
                Some((twist, received)) if now.secs_since(received) <= self.config.cmd_timeout_s => twist,
                _ => Twist::ZERO,
            },
        };

        let outcome = self.sim.apply_twist(twist.linear_mps, twist.angular_rps, dt_s)?;
        let stamp = self.sim.now();
        let contact = match (outcome.collision, self.pressed) {
            (Some(obstacle), None) => {
                let bumper = outcome.bumper.unwrap_or(vln_sim::Bumper::Centre);
                self.pressed = Some(bumper);
                Some(Contact::Pressed(obstacle, bumper))
            }
            (None, Some(bumper)) => {
                self.pressed = None;
                Some(Contact::Released(bumper))
            }
            _ => None,
        };
        if let (Some(change), Some(script)) = (&contact, &mut self.script) {
            let event =
                SafetyEvent { hazard: Hazard::Bumper, active: matches!(change, Contact::Pressed(..)) };
            completions.extend(script.executor.on_safety_event(event, stamp).completion);
        }

        if let Some(script) = &mut self.script {
            for c in &completions {
                info!(action = ?c.action, outcome = ?c.outcome, forward_m = c.forward_m,
                    turn_deg = c.turn_rad.to_degrees(), "script action done");
                script.resume_at = stamp.plus_secs(self.pause_s);
            }
            let idle = !script.executor.is_busy() && script.pending.is_empty();
            if idle && script.ends_at.is_none() && stamp >= script.resume_at {
                script.ends_at = Some(stamp.plus_secs(self.tail_s));
            }
            if script.ends_at.is_some_and(|end| stamp >= end) {
                info!("script finished");
                script_finished = true;
                self.script = None;
            }
        }

        if stamp >= next_odom {
            self.odom_ticks += 1;
        }
        let frame = if stamp >= next_frame {
            self.frame_ticks += 1;
            // The base may be driving: the camera's latency and colour-depth offset (sim.camera) show.
            Some(self.sim.render_robot_view_delayed())
        } else {
            None
        };
        Ok(StepOutput {
            stamp,
            odometry: self.sim.odometry(),
            world_from_base: self.sim.true_pose(),
            twist,
            contact,
            frame,
            completions,
            script_finished,
        })
    }
}

/// The camera's static transforms: `base_footprint -> camera_link` (the mount's position and tilt)
/// and `camera_link -> camera_color_optical_frame` (the optical axes), whose product is the
/// mount's `base_from_camera`.
pub fn camera_transforms(mount: &vln_core::CameraMount) -> (Isometry3<f64>, Isometry3<f64>) {
    let base_from_link = Isometry3::from_parts(
        Translation3::new(mount.forward_m, 0.0, mount.height_m),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -mount.tilt_deg.to_radians()),
    );
    let link_from_optical = base_from_link.inverse() * mount.base_from_camera();
    (base_from_link, link_from_optical)
}

fn transform_msg(
    parent: &str,
    child: &str,
    stamp: Stamp,
    iso: &Isometry3<f64>,
) -> geometry_msgs::TransformStamped {
    let t = iso.translation.vector;
    let q = iso.rotation.coords; // (i, j, k, w)
    geometry_msgs::TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.into(),
        transform: geometry_msgs::Transform {
            translation: geometry_msgs::Vector3 { x: t.x, y: t.y, z: t.z },
            rotation: geometry_msgs::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] },
        },
    }
}

fn planar_transform_msg(
    parent: &str,
    child: &str,
    stamp: Stamp,
    pose: Pose2,
) -> geometry_msgs::TransformStamped {
    geometry_msgs::TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.into(),
        transform: geometry_msgs::Transform {
            translation: geometry_msgs::Vector3 { x: pose.x_m, y: pose.y_m, z: 0.0 },
            rotation: quaternion_from_yaw(pose.yaw_rad),
        },
    }
}

/// An odometry message of a planar pose and velocity.
pub fn odometry_msg(
    frame: &str,
    stamp: Stamp,
    pose: Pose2,
    linear_mps: f64,
    angular_radps: f64,
) -> nav_msgs::Odometry {
    let mut msg = nav_msgs::Odometry {
        header: header(stamp, frame),
        child_frame_id: BASE_FRAME.into(),
        ..Default::default()
    };
    msg.pose.pose.position = geometry_msgs::Point { x: pose.x_m, y: pose.y_m, z: 0.0 };
    msg.pose.pose.orientation = quaternion_from_yaw(pose.yaw_rad);
    msg.twist.twist.linear.x = linear_mps;
    msg.twist.twist.angular.z = angular_radps;
    msg
}

/// The JSON array of label names indexed by label id (0 none, 1 floor, 2 wall, 3.. objects).
pub fn label_names_json(world: &World) -> String {
    let count = world.objects.len() + usize::from(vln_sim::FIRST_OBJECT_ID);
    let names: Vec<&str> =
        (0..count).map(|i| world.label_of(u16::try_from(i).unwrap_or(u16::MAX)).unwrap_or("")).collect();
    serde_json::to_string(&names).unwrap_or_else(|_| "[]".into())
}

/// The image messages of one frame: colour, depth, camera info, labels.
pub fn frame_msgs(frame: &Frame) -> Result<FrameMsgs> {
    let (w, h) = frame.rgb.dimensions();
    let hdr = || header(frame.stamp, OPTICAL_FRAME);
    let color = encode_rgb8(hdr(), w, h, frame.rgb.as_raw())?;
    let depth = encode_depth_mm(hdr(), w, h, frame.depth_mm.as_raw())?;
    let labels = encode_mono16(hdr(), w, h, frame.labels.as_raw())?;
    let info = camera_info_from_intrinsics(&frame.intrinsics, OPTICAL_FRAME, frame.stamp);
    Ok((color, depth, info, labels))
}

fn ros_err(e: rosrust::error::Error) -> anyhow::Error {
    anyhow::anyhow!("ROS: {e}")
}

struct Publishers {
    clock: rosrust::Publisher<rosrust::msg::rosgraph_msgs::Clock>,
    color: rosrust::Publisher<sensor_msgs::Image>,
    depth: rosrust::Publisher<sensor_msgs::Image>,
    info: rosrust::Publisher<sensor_msgs::CameraInfo>,
    labels: Option<rosrust::Publisher<sensor_msgs::Image>>,
    odom: rosrust::Publisher<nav_msgs::Odometry>,
    ground_truth: rosrust::Publisher<nav_msgs::Odometry>,
    tf: rosrust::Publisher<tf2_msgs::TFMessage>,
    bumper: rosrust::Publisher<kobuki_msgs::BumperEvent>,
}

impl Publishers {
    fn new(ros: &Ros, publish_labels: bool) -> Result<Self> {
        // Queues hold a few seconds of frames, so a recorder that falls behind briefly loses nothing.
        Ok(Self {
            clock: ros.publish("/clock", 100).map_err(ros_err)?,
            color: ros.publish(COLOR_TOPIC, 30).map_err(ros_err)?,
            depth: ros.publish(DEPTH_TOPIC, 30).map_err(ros_err)?,
            info: ros.publish(CAMERA_INFO_TOPIC, 30).map_err(ros_err)?,
            labels: if publish_labels {
                Some(ros.publish(LABEL_IMAGE_TOPIC, 30).map_err(ros_err)?)
            } else {
                None
            },
            odom: ros.publish(ODOM_TOPIC, 200).map_err(ros_err)?,
            ground_truth: ros.publish(GROUND_TRUTH_TOPIC, 200).map_err(ros_err)?,
            tf: ros.publish("/tf", 200).map_err(ros_err)?,
            bumper: ros.publish(BUMPER_TOPIC, 10).map_err(ros_err)?,
        })
    }

    /// The fewest subscribers over the sensor topics (what a recorder subscribes to).
    fn min_sensor_subscribers(&self) -> usize {
        let mut counts = vec![
            self.color.subscriber_count(),
            self.depth.subscriber_count(),
            self.info.subscriber_count(),
            self.odom.subscriber_count(),
            self.ground_truth.subscriber_count(),
            self.tf.subscriber_count(),
        ];
        counts.extend(self.labels.as_ref().map(|p| p.subscriber_count()));
        counts.into_iter().min().unwrap_or(0)
    }

    fn clock(&self, stamp: Stamp) -> Result<()> {
        self.clock.send(rosrust::msg::rosgraph_msgs::Clock { clock: time_from_stamp(stamp) }).map_err(ros_err)
    }

    fn publish(&self, out: &StepOutput, faults: &mut SensorFaults<FrameMsgs>) -> Result<()> {
        self.clock(out.stamp)?;
        let odom = &out.odometry;
        if !faults.odom_dropped(out.stamp) {
            self.odom
                .send(odometry_msg(
                    ODOM_FRAME,
                    out.stamp,
                    odom.odom_from_base,
                    odom.linear_mps,
                    odom.angular_radps,
                ))
                .map_err(ros_err)?;
            let tf = planar_transform_msg(ODOM_FRAME, BASE_FRAME, out.stamp, odom.odom_from_base);
            self.tf.send(tf2_msgs::TFMessage { transforms: vec![tf] }).map_err(ros_err)?;
        }
        self.ground_truth
            .send(odometry_msg(
                WORLD_FRAME,
                out.stamp,
                out.world_from_base,
                odom.linear_mps,
                odom.angular_radps,
            ))
            .map_err(ros_err)?;
        if let Some(contact) = &out.contact {
            let (state, bumper) = match contact {
                Contact::Pressed(obstacle, bumper) => {
                    info!(?obstacle, ?bumper, "bumper pressed");
                    (kobuki_msgs::BumperEvent::PRESSED, bumper.kobuki())
                }
                // The Kobuki reports a release on the segment that was pressed.
                Contact::Released(bumper) => (kobuki_msgs::BumperEvent::RELEASED, bumper.kobuki()),
            };
            let event = kobuki_msgs::BumperEvent { bumper, state };
            self.bumper.send(event).map_err(ros_err)?;
        }
        if let Some(frame) = &out.frame {
            faults.push_frame(out.stamp, frame_msgs(frame)?);
        }
        for (color, depth, info, labels) in faults.due_frames(out.stamp) {
            self.color.send(color).map_err(ros_err)?;
            self.depth.send(depth).map_err(ros_err)?;
            self.info.send(info).map_err(ros_err)?;
            if let Some(p) = &self.labels {
                p.send(labels).map_err(ros_err)?;
            }
        }
        Ok(())
    }
}

/// The latest velocity command received, taken by the loop.
#[derive(Default)]
struct Inbox {
    latest: Option<Twist>,
}

/// Runs the node until shutdown (or until the script ends, with `on_end: exit`).
pub fn run(ros: &Arc<Ros>, config: SimNodeConfig) -> Result<()> {
    let world_path = config.world_path();
    let world = World::from_path(&world_path)
        .with_context(|| format!("loading the world {}", world_path.display()))?;
    let label_names = label_names_json(&world);
    let mount = config.sim.camera.mount;
    let rtf = config.real_time_factor;
    let odom_rate_hz = config.odom_rate_hz;
    let script = config.script.clone();
    let publish_labels = config.publish_labels;
    let mut sim_loop = SimLoop::new(world, config)?;
    info!(world = %world_path.display(), script_actions = script.actions.len(), real_time_factor = rtf,
        "simulator ready");

    let pubs = Publishers::new(ros, publish_labels)?;
    let mut tf_static = ros.publish::<tf2_msgs::TFMessage>("/tf_static", 1).map_err(ros_err)?;
    tf_static.set_latching(true);
    let (base_from_link, link_from_optical) = camera_transforms(&mount);
    let t0 = sim_loop.now();
    tf_static
        .send(tf2_msgs::TFMessage {
            transforms: vec![
                transform_msg(BASE_FRAME, CAMERA_LINK_FRAME, t0, &base_from_link),
                transform_msg(CAMERA_LINK_FRAME, OPTICAL_FRAME, t0, &link_from_optical),
            ],
        })
        .map_err(ros_err)?;
    let names_pub = if publish_labels {
        let mut p = ros.publish::<std_msgs::String>(LABEL_NAMES_TOPIC, 1).map_err(ros_err)?;
        p.set_latching(true);
        p.send(std_msgs::String { data: label_names }).map_err(ros_err)?;
        Some(p)
    } else {
        None
    };

    // Fault requests are applied by the loop at the sim time they are taken.
    let fault_requests: Arc<Mutex<Vec<String>>> = Arc::default();
    let fault_inbox = Arc::clone(&fault_requests);
    let _fault_sub = ros
        .subscribe(FAULT_TOPIC, 10, move |msg: std_msgs::String| {
            if let Ok(mut q) = fault_inbox.lock() {
                q.push(msg.data);
            }
        })
        .map_err(ros_err)?;
    let mut faults = SensorFaults::default();

    let inbox = Arc::new(Mutex::new(Inbox::default()));
    let sub_inbox = Arc::clone(&inbox);
    let warned_bad = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let _sub = ros
        .subscribe(VELOCITY_TOPIC, 10, move |msg: geometry_msgs::Twist| {
            let twist = Twist { linear_mps: msg.linear.x, angular_rps: msg.angular.z };
            if !(twist.linear_mps.is_finite() && twist.angular_rps.is_finite()) {
                if !warned_bad.swap(true, std::sync::atomic::Ordering::Relaxed) {
                    warn!(?twist, "non-finite velocity command ignored (said once)");
                }
                return;
            }
            if let Ok(mut inbox) = sub_inbox.lock() {
                inbox.latest = Some(twist);
            }
        })
        .map_err(ros_err)?;

    pubs.clock(t0)?;
    if sim_loop.script_running() && script.wait_for_subscribers > 0 {
        wait_for_subscribers(ros, &pubs, &script, t0)?;
    }

    let wall_start = Instant::now();
    let mut anchor = wall_start;
    let mut anchor_sim = t0;
    let mut frames = 0u64;
    let mut render_s = 0.0;
    let mut warned_script = false;
    let mut last_report = Instant::now();
    while ros.is_ok() {
        let twist = inbox.lock().ok().and_then(|mut i| i.latest.take());
        if let Some(twist) = twist {
            if let Err(e) = sim_loop.set_command(twist) {
                if !warned_script {
                    warn!(error = %e, "velocity command ignored (said once)");
                    warned_script = true;
                }
            }
        }
        let render_start = Instant::now();
        let out = sim_loop.step()?;
        if out.frame.is_some() {
            frames += 1;
            render_s += render_start.elapsed().as_secs_f64();
        }
        // Pace: simulated time runs `rtf` times as fast as the wall clock, unless we are behind.
        let due = anchor + Duration::from_secs_f64((out.stamp.secs_since(anchor_sim) / rtf).max(0.0));
        let wall_now = Instant::now();
        if due > wall_now {
            std::thread::sleep(due - wall_now);
        } else if wall_now - due > Duration::from_secs_f64(MAX_CATCH_UP_STEPS / (odom_rate_hz * rtf)) {
            // Far behind (rendering is the limit): slow simulated time down rather than catch up
            // in a burst longer than a rosrust subscriber's 8-message connection buffer.
            anchor = wall_now;
            anchor_sim = out.stamp;
        }
        let requests = fault_requests.lock().map(|mut q| std::mem::take(&mut *q)).unwrap_or_default();
        for request in requests {
            match faults.request(&request, out.stamp) {
                Ok(what) => warn!(fault = %what, sim_s = out.stamp.as_secs_f64(), "injecting a sensor fault"),
                Err(e) => warn!(error = %e, "fault request refused"),
            }
        }
        pubs.publish(&out, &mut faults)?;
        if last_report.elapsed() > Duration::from_secs(10) {
            last_report = Instant::now();
            report(wall_start, t0, out.stamp, frames, render_s, rtf);
        }
        if out.script_finished && script.on_end == ScriptEnd::Exit {
            break;
        }
    }
    report(wall_start, t0, sim_loop.now(), frames, render_s, rtf);
    // Let the send queues drain to the subscribers (a recorder) before the process goes.
    std::thread::sleep(Duration::from_secs(2));
    drop(names_pub);
    Ok(())
}

fn report(wall_start: Instant, t0: Stamp, now: Stamp, frames: u64, render_s: f64, rtf: f64) {
    let wall = wall_start.elapsed().as_secs_f64();
    let sim = now.secs_since(t0);
    info!(
        sim_s = sim,
        wall_s = wall,
        achieved_rate = if wall > 0.0 { sim / wall } else { 0.0 },
        real_time_factor = rtf,
        frames,
        render_ms_per_frame = if frames > 0 { render_s * 1000.0 / frames as f64 } else { 0.0 },
        "simulation rate"
    );
}

fn wait_for_subscribers(ros: &Ros, pubs: &Publishers, script: &ScriptConfig, t0: Stamp) -> Result<()> {
    let needed = script.wait_for_subscribers as usize;
    info!(needed, "waiting for subscribers on the sensor topics");
    let started = Instant::now();
    while ros.is_ok() && pubs.min_sensor_subscribers() < needed {
        if script.wait_timeout_s > 0.0 && started.elapsed().as_secs_f64() > script.wait_timeout_s {
            bail!(
                "only {} of {needed} subscribers after {} s",
                pubs.min_sensor_subscribers(),
                script.wait_timeout_s
            );
        }
        pubs.clock(t0)?;
        std::thread::sleep(Duration::from_millis(100));
    }
    // Connections are counted once their TCP link is up; give the subscribers' threads a moment.
    std::thread::sleep(Duration::from_millis(500));
    info!("subscribers connected: starting");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lab() -> World {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/lab.yaml");
        World::from_path(&path).unwrap()
    }

    fn noise_free(start: StartPose) -> SimNodeConfig {
        SimNodeConfig { start, sim: SimConfig::noise_free(), camera_rate_hz: 2.0, ..SimNodeConfig::default() }
    }

    #[test]
    fn steps_land_on_the_odometry_and_camera_instants() {
        let mut config = noise_free(StartPose::default());
        config.odom_rate_hz = 10.0;
        config.camera_rate_hz = 4.0; // not a divisor of 10: frames fall between odometry steps
        let mut sim = SimLoop::new(lab(), config).unwrap();
        let t0 = sim.now();
        let mut odom_stamps = Vec::new();
        let mut frame_stamps = Vec::new();
        while sim.now().secs_since(t0) < 1.0 - 1e-9 {
            let out = sim.step().unwrap();
            odom_stamps.push(out.stamp.secs_since(t0));
            if let Some(f) = &out.frame {
                assert_eq!(f.stamp, out.stamp);
                frame_stamps.push(out.stamp.secs_since(t0));
            }
        }
        let expect_frames = [0.25, 0.5, 0.75, 1.0];
        assert_eq!(frame_stamps.len(), 4);
        assert!(
            frame_stamps.iter().zip(expect_frames).all(|(a, b)| (a - b).abs() < 1e-9),
            "{frame_stamps:?}"
        );
        // Every tenth of a second and every frame instant, nothing else.
        let mut expected: Vec<f64> = (1..=10).map(|i| f64::from(i) / 10.0).chain([0.25, 0.75]).collect();
        expected.sort_by(f64::total_cmp);
        assert_eq!(odom_stamps.len(), expected.len(), "{odom_stamps:?}");
        assert!(odom_stamps.iter().zip(&expected).all(|(a, b)| (a - b).abs() < 1e-9), "{odom_stamps:?}");
    }

    #[test]
    fn a_command_drives_until_it_times_out() {
        let mut config = noise_free(StartPose::default());
        config.camera_rate_hz = 0.1; // no frame in this test
        config.cmd_timeout_s = 0.5;
        let mut sim = SimLoop::new(lab(), config).unwrap();
        sim.set_command(Twist { linear_mps: 0.2, angular_rps: 0.0 }).unwrap();
        for _ in 0..50 {
            sim.step().unwrap();
        }
        // 0.5 s of motion (the steps starting at 0.0 .. 0.5 s inclusive: 26 steps of 20 ms) then still.
        let x = sim.simulator().true_pose().x_m - 4.0;
        assert!((x - 0.2 * 0.02 * 26.0).abs() < 1e-9, "moved {x} m");
        assert!(sim.set_command(Twist { linear_mps: f64::NAN, angular_rps: 0.0 }).is_err());
    }

    #[test]
    fn contact_is_pressed_once_and_released_when_free() {
        // Facing the cabinet's east face (x = 0.55 m) from x = 1.0 m.
        let mut config = noise_free(StartPose { x_m: 1.0, y_m: 3.0, yaw_deg: 180.0 });
        config.camera_rate_hz = 0.1;
        let mut sim = SimLoop::new(lab(), config).unwrap();
        let mut changes = Vec::new();
        for _ in 0..100 {
            sim.set_command(Twist { linear_mps: 0.3, angular_rps: 0.0 }).unwrap();
            changes.extend(sim.step().unwrap().contact);
        }
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert!(matches!(changes[0], Contact::Pressed(_, vln_sim::Bumper::Centre)), "{changes:?}");
        assert!((sim.simulator().true_pose().x_m - 0.73).abs() < 0.005);
        sim.set_command(Twist { linear_mps: 0.0, angular_rps: 1.0 }).unwrap();
        let out = sim.step().unwrap();
        assert_eq!(out.contact, Some(Contact::Released(vln_sim::Bumper::Centre)));
    }

    #[test]
    fn a_script_turns_a_full_circle_and_ends() {
        let mut config = noise_free(StartPose::default());
        config.camera_rate_hz = 0.1;
        config.script.actions = vec![DiscreteAction::TurnLeft; 24];
        config.script.actions.push(DiscreteAction::MoveForward);
        config.script.pause_s = 0.0;
        config.script.tail_s = 0.2;
        let mut sim = SimLoop::new(lab(), config).unwrap();
        assert!(sim.set_command(Twist::ZERO).is_err(), "commands must be refused during a script");
        let mut done = Vec::new();
        let mut finished_at = None;
        for i in 0..20_000 {
            let out = sim.step().unwrap();
            done.extend(out.completions);
            if out.script_finished {
                finished_at = Some(i);
                break;
            }
        }
        assert!(finished_at.is_some(), "the script never ended");
        assert_eq!(done.len(), 25);
        // Each turn ends within the executor's 0.5 deg tolerance of 15 deg (measured on odometry,
        // which is exact here), so 24 of them make a full circle within 12 deg.
        for c in &done[..24] {
            assert!((c.turn_rad.to_degrees() - 15.0).abs() <= 0.5 + 1e-6, "{c:?}");
        }
        let p = sim.simulator().true_pose();
        let turned: f64 = done[..24].iter().map(|c| c.turn_rad).sum();
        assert!((turned.to_degrees() - 360.0).abs() <= 12.0);
        assert!((vln_core::wrap_angle(p.yaw_rad - turned)).abs() < 0.01);
        // Then 0.25 m ahead along the new heading.
        let ahead = (p.x_m - 4.0) * p.yaw_rad.cos() + (p.y_m - 3.0) * p.yaw_rad.sin();
        assert!((ahead - 0.25).abs() <= 0.01 + 1e-6, "moved {ahead} m");
        assert!(!sim.script_running());
        sim.set_command(Twist::ZERO).unwrap();
    }

    #[test]
    fn the_same_seed_gives_the_same_run() {
        let run = |seed: u64| {
            let mut config = SimNodeConfig { camera_rate_hz: 5.0, ..SimNodeConfig::default() };
            config.sim.seed = seed;
            config.script.actions = vec![DiscreteAction::MoveForward, DiscreteAction::TurnRight];
            config.script.pause_s = 0.1;
            let mut sim = SimLoop::new(lab(), config).unwrap();
            let mut poses = Vec::new();
            let mut depth_sum = 0u64;
            loop {
                let out = sim.step().unwrap();
                poses.push((out.stamp, out.odometry.odom_from_base, out.world_from_base));
                if let Some(f) = out.frame {
                    depth_sum += f.depth_mm.as_raw().iter().map(|&d| u64::from(d)).sum::<u64>();
                }
                if out.script_finished {
                    break;
                }
            }
            (poses, depth_sum)
        };
        let a = run(7);
        assert_eq!(a, run(7));
        let b = run(8);
        assert_ne!(a.0.last().map(|p| p.1), b.0.last().map(|p| p.1), "another seed, another odometry drift");
        assert_ne!(a.1, b.1, "another seed, other depth noise");
    }

    #[test]
    fn config_checks_name_the_field() {
        let mut c = SimNodeConfig { camera_rate_hz: 0.0, ..SimNodeConfig::default() };
        assert!(c.validate().unwrap_err().to_string().contains("camera_rate_hz"));
        c.camera_rate_hz = 5.0;
        c.script.executor.steps.turn_deg = 10.0;
        assert!(c.validate().unwrap_err().to_string().contains("script.executor.steps"));
        let yaml = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/vln_sim.yaml"),
        )
        .unwrap();
        let shipped: SimNodeConfig = through_json(&yaml);
        shipped.validate().unwrap();
    }

    /// The shipped YAML through JSON, as `load_config` reads the parameter server.
    fn through_json(yaml: &str) -> SimNodeConfig {
        let value: serde_json::Value = serde_yaml::from_str(yaml).unwrap();
        serde_json::from_value(value).unwrap()
    }

    #[test]
    fn camera_transforms_compose_to_the_mount() {
        let mount = vln_core::CameraMount::default();
        let (a, b) = camera_transforms(&mount);
        let product = a * b;
        let expected = mount.base_from_camera();
        assert!((product.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(product.rotation.angle_to(&expected.rotation) < 1e-12);
        // camera_link keeps x forward and only pitches down: its x axis points below the horizon.
        let x_axis = a.rotation * Vector3::x();
        assert!(x_axis.z < 0.0 && x_axis.y.abs() < 1e-12);
    }

    #[test]
    fn frames_become_messages_with_one_stamp_and_frame() {
        let mut config = noise_free(StartPose::default());
        config.camera_rate_hz = 50.0;
        let world = lab();
        let names: Vec<String> = serde_json::from_str(&label_names_json(&world)).unwrap();
        assert_eq!(&names[..3], ["none", "floor", "wall"]);
        assert_eq!(names[3], world.objects[0].label);
        let mut sim = SimLoop::new(world, config).unwrap();
        let frame = sim.step().unwrap().frame.unwrap();
        let (color, depth, info, labels) = frame_msgs(&frame).unwrap();
        for h in [&color.header, &depth.header, &info.header, &labels.header] {
            assert_eq!(h.frame_id, OPTICAL_FRAME);
            assert_eq!(h.stamp, time_from_stamp(frame.stamp));
        }
        assert_eq!(
            (color.encoding.as_str(), depth.encoding.as_str(), labels.encoding.as_str()),
            ("rgb8", "16UC1", "mono16")
        );
        let back = vln_ros::images::decode_depth(&depth).unwrap();
        assert_eq!(back.values, vln_ros::images::DepthValues::Millimetres(frame.depth_mm.as_raw().clone()));
    }
}
