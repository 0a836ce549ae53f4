//! The simulated LoCoBot: owns the world, the base's true pose, the drifting odometry estimate, the
//! simulated time and the seeded random streams; executes discrete actions and velocity commands
//! with collisions, and renders what the D435 sees.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use vln_core::{wrap_angle, DiscreteAction, Pose2, Stamp};

use crate::collision::{CollisionWorld, Obstacle};
use crate::config::{ActuationNoiseModel, HeadingSource, SimConfig, MAX_CAMERA_DELAY_S};
use crate::habitat_noise::{self, sample_truncated};
use crate::render::{Frame, Renderer};
use crate::world::World;
use crate::SimError;

/// Longest rotation a twist is integrated in per piece, radians.
const TWIST_SUBSTEP_RAD: f64 = 0.035;
/// Poses are kept this much longer than the configured camera delay, seconds.
const HISTORY_MARGIN_S: f64 = 0.05;

/// What a motion (an action or a twist) did.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionOutcome {
    /// Simulated time when the motion ended.
    pub stamp: Stamp,
    /// How long the motion took, seconds.
    pub duration_s: f64,
    /// Distance the base really travelled, metres.
    pub travelled_m: f64,
    /// Angle the base really turned, radians (positive counter-clockwise).
    pub turned_rad: f64,
    /// What the base bumped into, if it did (it stops at contact).
    pub collision: Option<Obstacle>,
    /// Which of the Kobuki's bumpers that contact pressed ([`Bumper::of_bearing`] of where the
    /// obstacle touches the base); `None` without a collision.
    pub bumper: Option<Bumper>,
    /// True pose of the base in the world afterwards.
    pub true_pose: Pose2,
    /// The odometry estimate afterwards (odom frame = world pose at start).
    pub odom_pose: Pose2,
}

/// The odometry estimate as the base would publish it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Time of the estimate.
    pub stamp: Stamp,
    /// Pose of the base in the odom frame (the base's start pose is the odom origin).
    pub odom_from_base: Pose2,
    /// Measured forward speed during the last motion, m/s (0 when idle).
    pub linear_mps: f64,
    /// Measured turn rate during the last motion, rad/s (0 when idle).
    pub angular_radps: f64,
}

/// The Kobuki's three bumper segments (kobuki_msgs/BumperEvent's LEFT, CENTER, RIGHT).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bumper {
    /// Front left.
    Left,
    /// Straight ahead.
    Centre,
    /// Front right.
    Right,
}

impl Bumper {
    /// Half the angle the centre segment covers either side of straight ahead: the three split
    /// the front half of the base in about equal thirds.
    pub const CENTRE_HALF_ANGLE_RAD: f64 = std::f64::consts::PI / 6.0;

    /// The segment a contact at `bearing_rad` from straight ahead (positive left) presses.
    pub fn of_bearing(bearing_rad: f64) -> Self {
        if bearing_rad > Self::CENTRE_HALF_ANGLE_RAD {
            Bumper::Left
        } else if bearing_rad < -Self::CENTRE_HALF_ANGLE_RAD {
            Bumper::Right
        } else {
            Bumper::Centre
        }
    }

    /// kobuki_msgs/BumperEvent's `bumper` value (0 left, 1 centre, 2 right).
    pub fn kobuki(self) -> u8 {
        match self {
            Bumper::Left => 0,
            Bumper::Centre => 1,
            Bumper::Right => 2,
        }
    }
}

/// The simulated LoCoBot.
#[derive(Debug, Clone)]
pub struct Simulator {
    world: World,
    config: SimConfig,
    renderer: Renderer,
    collision: CollisionWorld,
    actuation_rng: ChaCha8Rng,
    odometry_rng: ChaCha8Rng,
    sensor_rng: ChaCha8Rng,
    now: Stamp,
    world_from_base: Pose2,
    world_from_odom: Pose2,
    odom_from_base: Pose2,
    odom_velocity: (f64, f64),
    /// `gyro` heading: the bias of this episode, rad/s (0 with `wheels`).
    gyro_bias_radps: f64,
    /// `gyro` heading: the white noise of the current sample, radians (0 with `wheels`).
    gyro_noise_rad: f64,
    /// True poses by simulated time (oldest first), for frames taken before their stamp.
    world_from_base_history: VecDeque<(Stamp, Pose2)>,
    /// `habitat_locobot`: the velocity-command motion under way since the base last stood still.
    segment: Option<TwistSegment>,
    /// `habitat_locobot`: the error of ended segments the base has still to roll off.
    settle: Option<Settle>,
}

/// What remains of the actuation error the base realises after a segment: it moves off at the
/// step speeds (`actuation.linear_speed_mps`, `angular_speed_dps`) whatever is commanded.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Settle {
    /// Heading of the frame the translation is in (the segment's start).
    frame_yaw_rad: f64,
    forward_m: f64,
    left_m: f64,
    rotation_rad: f64,
}

/// A motion driven by velocity commands from rest to rest: what was commanded, so that its
/// actuation error can be drawn when it ends.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TwistSegment {
    /// Whether the base drove forward or backward at some point (else it only turned).
    linear: bool,
    /// Commanded distance, metres (the integral of |linear speed|).
    commanded_m: f64,
    /// Commanded rotation, radians (the integral of |turn rate|).
    commanded_rad: f64,
    /// Sign of the last commanded turn rate (+1 counter-clockwise).
    turn_sign: f64,
    /// Heading when the segment began: habitat's translation error lies in the base frame before
    /// the motion's rotation.
    start_yaw_rad: f64,
}

/// One draw of habitat's LoCoBot error for a motion: translation in the base frame and rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
struct HabitatError {
    forward_m: f64,
    /// Positive to the LEFT (ROS's base y); habitat draws it to the right.
    left_m: f64,
    /// Counter-clockwise, radians (for a turn: added in the turn's direction).
    rotation_rad: f64,
}

impl Simulator {
    /// A robot at `world_from_base` in `world` at time `start`; errors when the configuration is
    /// invalid or the start pose overlaps an obstacle.
    pub fn new(
        world: World,
        config: SimConfig,
        world_from_base: Pose2,
        start: Stamp,
    ) -> Result<Self, SimError> {
        config.validate()?;
        let renderer = Renderer::new(&world, config.camera);
        let collision = CollisionWorld::new(&world, config.robot_radius_m);
        let stream = |k: u64| {
            let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
            rng.set_stream(k);
            rng
        };
        let mut sim = Self {
            actuation_rng: stream(0),
            odometry_rng: stream(1),
            sensor_rng: stream(2),
            world,
            config,
            renderer,
            collision,
            now: start,
            world_from_base,
            world_from_odom: world_from_base,
            odom_from_base: Pose2::default(),
            odom_velocity: (0.0, 0.0),
            gyro_bias_radps: 0.0,
            gyro_noise_rad: 0.0,
            world_from_base_history: VecDeque::new(),
            segment: None,
            settle: None,
        };
        sim.reset(world_from_base)?;
        Ok(sim)
    }

    /// Puts the robot at `world_from_base` and restarts the odometry there (time goes on).
    pub fn reset(&mut self, world_from_base: Pose2) -> Result<(), SimError> {
        let pose_finite =
            [world_from_base.x_m, world_from_base.y_m, world_from_base.yaw_rad].iter().all(|v| v.is_finite());
        if !pose_finite {
            return Err(SimError::InvalidInput(format!("pose {world_from_base:?} is not finite")));
        }
        let clearance = self.collision.clearance_m([world_from_base.x_m, world_from_base.y_m]);
        if clearance < 0.0 {
            return Err(SimError::PoseInCollision {
                x_m: world_from_base.x_m,
                y_m: world_from_base.y_m,
                overlap_m: -clearance,
            });
        }
        self.world_from_base = world_from_base;
        self.world_from_odom = world_from_base;
        self.odom_from_base = Pose2::default();
        self.odom_velocity = (0.0, 0.0);
        self.segment = None;
        self.settle = None;
        let o = self.config.odometry;
        if o.heading_source == HeadingSource::Gyro {
            // A constant bias per episode (the gyro is re-zeroed with the odometry): its size is the
            // configured rate, its sign random. Drawn only for `gyro`, so `wheels` streams are unchanged.
            let sign = if self.odometry_rng.gen::<bool>() { 1.0 } else { -1.0 };
            self.gyro_bias_radps = sign * o.gyro_drift_deg_per_min.to_radians() / 60.0;
            self.gyro_noise_rad = 0.0;
        }
        // A teleport: views from before it must not be rendered after it.
        self.world_from_base_history.clear();
        self.record_pose();
        Ok(())
    }

    /// The world.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulated time now.
    pub fn now(&self) -> Stamp {
        self.now
    }

    /// The ground-truth pose of the base in the world.
    pub fn true_pose(&self) -> Pose2 {
        self.world_from_base
    }

    /// Where the odom frame sits in the world (the pose at the last reset).
    pub fn world_from_odom(&self) -> Pose2 {
        self.world_from_odom
    }

    /// The current odometry estimate.
    pub fn odometry(&self) -> Odometry {
        Odometry {
            stamp: self.now,
            odom_from_base: self.reported_odom_from_base(),
            linear_mps: self.odom_velocity.0,
            angular_radps: self.odom_velocity.1,
        }
    }

    /// Where the nearest obstacle touches the base, as a bearing from straight ahead, radians
    /// (positive to the left): against the clearance field's gradient at the base's centre.
    fn contact_bearing_rad(&self) -> f64 {
        const H_M: f64 = 0.005;
        let p = self.world_from_base;
        let c = |dx: f64, dy: f64| self.collision.clearance_m([p.x_m + dx, p.y_m + dy]);
        let gx = c(H_M, 0.0) - c(-H_M, 0.0);
        let gy = c(0.0, H_M) - c(0.0, -H_M);
        if gx == 0.0 && gy == 0.0 {
            return 0.0;
        }
        wrap_angle(f64::atan2(-gy, -gx) - p.yaw_rad)
    }

    /// Distance from the base's edge to the nearest obstacle at a world position, metres.
    pub fn clearance_m(&self, x_m: f64, y_m: f64) -> f64 {
        self.collision.clearance_m([x_m, y_m])
    }

    /// Lets simulated time pass with the base standing still.
    pub fn advance(&mut self, dt_s: f64) -> Result<(), SimError> {
        check_dt(dt_s)?;
        self.record_pose();
        if self.config.odometry.heading_source == HeadingSource::Gyro {
            // The gyro's heading drifts at rest too.
            self.integrate_odometry(self.world_from_base, dt_s);
        }
        self.now = self.now.plus_secs(dt_s);
        self.odom_velocity = (0.0, 0.0);
        self.record_pose();
        Ok(())
    }

    /// Executes one discrete action with the configured step sizes and actuation noise; time
    /// advances by the time the base needs at the configured speeds.
    pub fn step(&mut self, action: DiscreteAction) -> MotionOutcome {
        self.step_with(action, None)
    }

    /// Executes one discrete action; a `move_forward` drives `forward_m` instead of the configured
    /// step when given (a shortened last step: the bridge drives any distance asked). Its noise is
    /// that of the fraction of a step it is (habitat's per-step errors add over steps: mean and
    /// variance scale by the fraction; the Gaussian model's variance does).
    pub fn step_with(&mut self, action: DiscreteAction, forward_m: Option<f64>) -> MotionOutcome {
        let a = self.config.actuation;
        let start = self.world_from_base;
        self.record_pose();
        let habitat = a.noise_model == ActuationNoiseModel::HabitatLocobot;
        // A finite, non-negative distance of at most one step (the callers' contract).
        let forward_m =
            forward_m.filter(|d| d.is_finite()).map_or(a.forward_step_m, |d| d.clamp(0.0, a.forward_step_m));
        let fraction = forward_m / a.forward_step_m;
        let (travelled_m, turned_rad, collision, duration_s) = match action {
            DiscreteAction::Stop => (0.0, 0.0, None, 0.0),
            DiscreteAction::MoveForward | DiscreteAction::TurnLeft | DiscreteAction::TurnRight if habitat => {
                self.habitat_step(action, forward_m, fraction)
            }
            DiscreteAction::MoveForward => {
                let noise: f64 = StandardNormal.sample(&mut self.actuation_rng);
                let yaw_noise: f64 = StandardNormal.sample(&mut self.actuation_rng);
                let asked = forward_m * a.forward_scale + noise * a.forward_noise_std_m * fraction.sqrt();
                let (travelled, collision) = self.translate(asked.max(0.0));
                let dyaw = yaw_noise * a.forward_yaw_noise_std_deg.to_radians() * fraction.sqrt();
                self.world_from_base = Pose2::new(
                    self.world_from_base.x_m,
                    self.world_from_base.y_m,
                    self.world_from_base.yaw_rad + dyaw,
                );
                (travelled, dyaw, collision, travelled / a.linear_speed_mps)
            }
            DiscreteAction::TurnLeft | DiscreteAction::TurnRight => {
                let sign = if action == DiscreteAction::TurnLeft { 1.0 } else { -1.0 };
                let noise: f64 = StandardNormal.sample(&mut self.actuation_rng);
                let angle = sign * a.turn_step_deg.to_radians() * a.turn_scale
                    + noise * a.turn_noise_std_deg.to_radians();
                self.world_from_base = Pose2::new(start.x_m, start.y_m, start.yaw_rad + angle);
                (0.0, angle, None, angle.abs() / a.angular_speed_dps.to_radians())
            }
        };
        self.integrate_odometry(start, duration_s);
        self.now = self.now.plus_secs(duration_s);
        // A discrete action ends with the base at rest.
        self.odom_velocity = (0.0, 0.0);
        self.record_pose();
        if let Some(obstacle) = &collision {
            tracing::debug!(action = ?action, travelled_m, ?obstacle, "collision");
        }
        tracing::trace!(action = ?action, x_m = self.world_from_base.x_m, y_m = self.world_from_base.y_m,
            yaw_rad = self.world_from_base.yaw_rad, "step");
        self.outcome(duration_s, travelled_m, turned_rad, collision)
    }

    /// Integrates a velocity command (`linear_mps` forward, `angular_radps` counter-clockwise) over
    /// `dt_s` seconds: exact arcs are followed in short straight pieces, each checked for
    /// collisions. On contact the base stops moving forward for the rest of `dt_s` but keeps turning.
    ///
    /// With `habitat_locobot` noise, a motion from rest to rest (a segment) ends with the error
    /// habitat-sim gives one discrete step of its kind, scaled to the segment's length in steps: once
    /// commanded still, the base rolls off its commanded path by it at the step speeds (the
    /// odometry measures it, as it measures a discrete step's error). A driver that closes its
    /// steps on odometry and waits for the base to be at rest thus meets the same per-step errors
    /// as [`Simulator::step`], drawn from the same stream in the same order.
    pub fn apply_twist(
        &mut self,
        linear_mps: f64,
        angular_radps: f64,
        dt_s: f64,
    ) -> Result<MotionOutcome, SimError> {
        check_dt(dt_s)?;
        if !(linear_mps.is_finite() && angular_radps.is_finite()) {
            return Err(SimError::InvalidInput(format!(
                "twist ({linear_mps}, {angular_radps}) is not finite"
            )));
        }
        let start = self.world_from_base;
        self.record_pose();
        let pieces_lin = (linear_mps.abs() * dt_s / self.config.actuation.twist_substep_m).ceil();
        let pieces_ang = (angular_radps.abs() * dt_s / TWIST_SUBSTEP_RAD).ceil();
        let pieces = pieces_lin.max(pieces_ang).clamp(1.0, 1e6) as usize;
        let h = dt_s / pieces as f64;
        let mut travelled_m = 0.0;
        let mut collision = None;
        for _ in 0..pieces {
            let yaw0 = self.world_from_base.yaw_rad;
            if collision.is_none() && linear_mps != 0.0 {
                // Midpoint heading: a straight chord of the arc.
                self.world_from_base.yaw_rad = yaw0 + angular_radps * h / 2.0;
                let asked = linear_mps * h;
                let (moved, hit) = self.translate(asked);
                travelled_m += moved;
                collision = hit;
            }
            self.world_from_base.yaw_rad = wrap_angle(yaw0 + angular_radps * h);
        }
        if self.config.actuation.noise_model == ActuationNoiseModel::HabitatLocobot {
            self.track_segment(start.yaw_rad, linear_mps, angular_radps, dt_s);
            let (settled_m, hit) = self.roll_off_settle(dt_s);
            travelled_m += settled_m;
            collision = collision.or(hit);
        }
        self.integrate_odometry(start, dt_s);
        let measured = start.inverse().compose(self.world_from_base);
        self.odom_velocity = if dt_s > 0.0 {
            (measured.x_m.hypot(measured.y_m).copysign(linear_mps) / dt_s, angular_radps)
        } else {
            (0.0, 0.0)
        };
        self.now = self.now.plus_secs(dt_s);
        self.record_pose();
        let turned = angular_radps * dt_s;
        Ok(self.outcome(dt_s, travelled_m, turned, collision))
    }

    /// Renders the robot's current view (true pose, configured mount) with sensor noise.
    pub fn render_robot_view(&mut self) -> Frame {
        let pose = self.world_from_camera();
        self.render(&pose)
    }

    /// Renders the robot's view as the camera delivers it now: depth as seen from the true pose
    /// `camera.image_latency_s` ago, colour and labels from `colour_depth_offset_s` before that
    /// (rendered a second time only when the base moved in between). The frame is stamped now and
    /// its `world_from_camera` is the depth's. With both delays 0 (the default) this is
    /// [`Self::render_robot_view`].
    pub fn render_robot_view_delayed(&mut self) -> Frame {
        let c = self.config.camera;
        if c.image_latency_s == 0.0 && c.colour_depth_offset_s == 0.0 {
            return self.render_robot_view();
        }
        let world_from_base_depth = self.world_from_base_at(self.now.plus_secs(-c.image_latency_s));
        let world_from_base_colour =
            self.world_from_base_at(self.now.plus_secs(-(c.image_latency_s + c.colour_depth_offset_s)));
        let mut frame = self.render(&world_from_camera(world_from_base_depth, &c.mount));
        if world_from_base_colour != world_from_base_depth {
            let colour = self.render_clean(&world_from_camera(world_from_base_colour, &c.mount));
            frame.rgb = colour.rgb;
            frame.labels = colour.labels;
        }
        frame
    }

    /// The true pose at simulated time `t`, interpolated between the kept poses: the oldest kept
    /// one before them (at most about a second is kept), the current one from now on.
    pub fn world_from_base_at(&self, t: Stamp) -> Pose2 {
        let h = &self.world_from_base_history;
        let Some(&(t_last, _)) = h.back() else {
            return self.world_from_base;
        };
        if t >= t_last || t >= self.now {
            return self.world_from_base;
        }
        // The newest kept pose at or before t.
        let k = h.partition_point(|(ts, _)| *ts <= t);
        if k == 0 {
            return h[0].1;
        }
        let (t0, p0) = h[k - 1];
        let (t1, p1) = h[k];
        let span = t1.secs_since(t0);
        if span <= 0.0 {
            return p1;
        }
        let s = t.secs_since(t0) / span;
        Pose2::new(
            p0.x_m + s * (p1.x_m - p0.x_m),
            p0.y_m + s * (p1.y_m - p0.y_m),
            p0.yaw_rad + s * wrap_angle(p1.yaw_rad - p0.yaw_rad),
        )
    }

    /// Renders the view from any camera pose in the world with sensor noise, stamped now.
    pub fn render(&mut self, world_from_camera: &Isometry3<f64>) -> Frame {
        self.renderer.render(world_from_camera, self.now, &self.config.depth_noise, &mut self.sensor_rng)
    }

    /// Renders the view from any camera pose without noise or dropouts (ground truth).
    pub fn render_clean(&self, world_from_camera: &Isometry3<f64>) -> Frame {
        // The clean noise model draws no random numbers; a throwaway generator keeps the streams intact.
        let mut unused = ChaCha8Rng::seed_from_u64(0);
        self.renderer.render(
            world_from_camera,
            self.now,
            &crate::config::DepthNoiseConfig::none(),
            &mut unused,
        )
    }

    /// The true pose of the camera's optical frame in the world.
    pub fn world_from_camera(&self) -> Isometry3<f64> {
        world_from_camera(self.world_from_base, &self.config.camera.mount)
    }

    /// One step with habitat-sim's LoCoBot noise (see [`crate::habitat_noise`]): translation
    /// first, then rotation, as habitat-sim applies them; a forward step of `forward_m`, worth
    /// `fraction` of a configured step. Returns (travelled, turned, collision, duration).
    fn habitat_step(
        &mut self,
        action: DiscreteAction,
        forward_m: f64,
        fraction: f64,
    ) -> (f64, f64, Option<Obstacle>, f64) {
        let a = self.config.actuation;
        if action == DiscreteAction::MoveForward {
            let asked_m = forward_m * a.forward_scale;
            let err = self.habitat_error(true, asked_m, fraction);
            let (moved, collision) = self.translate_in_base(asked_m + err.forward_m, err.left_m);
            self.world_from_base.yaw_rad = wrap_angle(self.world_from_base.yaw_rad + err.rotation_rad);
            (moved, err.rotation_rad, collision, moved / a.linear_speed_mps)
        } else {
            let sign = if action == DiscreteAction::TurnLeft { 1.0 } else { -1.0 };
            let asked_rad = a.turn_step_deg.to_radians() * a.turn_scale;
            let err = self.habitat_error(false, asked_rad, 1.0);
            let (moved, collision) = self.translate_in_base(err.forward_m, err.left_m);
            let angle = sign * (asked_rad + err.rotation_rad);
            self.world_from_base.yaw_rad = wrap_angle(self.world_from_base.yaw_rad + angle);
            (moved, angle, collision, angle.abs() / a.angular_speed_dps.to_radians())
        }
    }

    /// Draws habitat's error for a forward motion (`linear`) or a turn of `asked` metres or
    /// radians worth `steps` discrete steps (the errors of `steps` independent steps add: mean and
    /// variance scale by it). The commanded component is truncated at -0.95 x `asked`.
    fn habitat_error(&mut self, linear: bool, asked: f64, steps: f64) -> HabitatError {
        let a = self.config.actuation;
        let noise = habitat_noise::locobot(a.habitat_controller);
        let k = a.habitat_noise_multiplier;
        let m = if linear { noise.linear_motion } else { noise.rotational_motion };
        let scaled = |g: habitat_noise::MeanVariance| habitat_noise::MeanVariance {
            mean: g.mean * steps,
            variance: g.variance * steps,
        };
        let floor = Some(-0.95 * asked);
        let rng = &mut self.actuation_rng;
        let forward_m = k * sample_truncated(scaled(m.linear[0]), floor.filter(|_| linear), rng);
        let right_m = k * sample_truncated(scaled(m.linear[1]), None, rng);
        let rotation_rad = k * sample_truncated(scaled(m.rotation), floor.filter(|_| !linear), rng);
        // habitat's second linear component points right; ROS's base y points left.
        HabitatError { forward_m, left_m: -right_m, rotation_rad }
    }

    /// Follows the velocity-command segment under way; when the base is commanded still after
    /// moving, draws the segment's error for the base to roll off. `start_yaw_rad`: the heading
    /// before this command.
    fn track_segment(&mut self, start_yaw_rad: f64, linear_mps: f64, angular_radps: f64, dt_s: f64) {
        if linear_mps != 0.0 || angular_radps != 0.0 {
            let seg = self.segment.get_or_insert(TwistSegment {
                start_yaw_rad,
                linear: false,
                commanded_m: 0.0,
                commanded_rad: 0.0,
                turn_sign: 1.0,
            });
            seg.linear |= linear_mps != 0.0;
            seg.commanded_m += linear_mps.abs() * dt_s;
            seg.commanded_rad += angular_radps.abs() * dt_s;
            if angular_radps != 0.0 {
                seg.turn_sign = angular_radps.signum();
            }
            return;
        }
        let Some(seg) = self.segment.take() else {
            return;
        };
        let a = self.config.actuation;
        let (asked, step) = if seg.linear {
            (seg.commanded_m, a.forward_step_m)
        } else {
            (seg.commanded_rad, a.turn_step_deg.to_radians())
        };
        if asked <= 0.0 || step <= 0.0 {
            return;
        }
        let err = self.habitat_error(seg.linear, asked, asked / step);
        let rotation_rad = if seg.linear { err.rotation_rad } else { seg.turn_sign * err.rotation_rad };
        tracing::trace!(
            linear = seg.linear,
            asked,
            forward_m = err.forward_m,
            left_m = err.left_m,
            rotation_rad,
            "segment ended"
        );
        // A settle still under way (the base was commanded again before it came to rest) is
        // finished in the new frame: the errors add.
        let pending = self.settle.take().map_or((0.0, 0.0, 0.0), |p| {
            let d = p.frame_yaw_rad - seg.start_yaw_rad;
            (
                p.forward_m * d.cos() - p.left_m * d.sin(),
                p.forward_m * d.sin() + p.left_m * d.cos(),
                p.rotation_rad,
            )
        });
        self.settle = Some(Settle {
            frame_yaw_rad: seg.start_yaw_rad,
            forward_m: err.forward_m + pending.0,
            left_m: err.left_m + pending.1,
            rotation_rad: rotation_rad + pending.2,
        });
    }

    /// Rolls off up to `dt_s` worth of the pending settle at the step speeds. Returns the distance
    /// moved and what the base bumped into (contact ends the settle's translation).
    fn roll_off_settle(&mut self, dt_s: f64) -> (f64, Option<Obstacle>) {
        let Some(mut settle) = self.settle else {
            return (0.0, None);
        };
        let a = self.config.actuation;
        let dist_m = settle.forward_m.hypot(settle.left_m);
        let (mut moved, mut hit) = (0.0, None);
        if dist_m > 0.0 {
            let part = (a.linear_speed_mps * dt_s / dist_m).min(1.0);
            (moved, hit) =
                self.translate_in_frame(settle.frame_yaw_rad, settle.forward_m * part, settle.left_m * part);
            settle.forward_m *= 1.0 - part;
            settle.left_m *= 1.0 - part;
            if hit.is_some() || part >= 1.0 {
                settle.forward_m = 0.0;
                settle.left_m = 0.0;
            }
        }
        let turn = settle
            .rotation_rad
            .clamp(-a.angular_speed_dps.to_radians() * dt_s, a.angular_speed_dps.to_radians() * dt_s);
        self.world_from_base.yaw_rad = wrap_angle(self.world_from_base.yaw_rad + turn);
        settle.rotation_rad -= turn;
        let done = settle.forward_m == 0.0 && settle.left_m == 0.0 && settle.rotation_rad == 0.0;
        self.settle = (!done).then_some(settle);
        (moved, hit)
    }

    /// Moves in a straight line by (`forward_m`, `left_m`) in the base frame, stopping at contact.
    fn translate_in_base(&mut self, forward_m: f64, left_m: f64) -> (f64, Option<Obstacle>) {
        self.translate_in_frame(self.world_from_base.yaw_rad, forward_m, left_m)
    }

    /// Moves in a straight line by (`forward_m`, `left_m`) in a frame of heading `yaw_rad`, stopping
    /// at contact; the heading of the base does not change.
    fn translate_in_frame(&mut self, yaw_rad: f64, forward_m: f64, left_m: f64) -> (f64, Option<Obstacle>) {
        let dist = forward_m.hypot(left_m);
        if dist <= 0.0 {
            return (0.0, None);
        }
        let p = self.world_from_base;
        let heading = yaw_rad + left_m.atan2(forward_m);
        let dir = [heading.cos(), heading.sin()];
        let (moved, hit) = self.collision.sweep([p.x_m, p.y_m], dir, dist);
        self.world_from_base =
            Pose2 { x_m: p.x_m + dir[0] * moved, y_m: p.y_m + dir[1] * moved, yaw_rad: p.yaw_rad };
        (moved, hit)
    }

    /// Keeps the current true pose at the current time in the history, dropping what no delayed
    /// frame can need any more.
    fn record_pose(&mut self) {
        let h = &mut self.world_from_base_history;
        match h.back_mut() {
            Some(last) if last.0 == self.now => last.1 = self.world_from_base,
            _ => h.push_back((self.now, self.world_from_base)),
        }
        let c = &self.config.camera;
        let keep_s = (c.image_latency_s + c.colour_depth_offset_s).min(MAX_CAMERA_DELAY_S) + HISTORY_MARGIN_S;
        let oldest_needed = self.now.plus_secs(-keep_s);
        while h.len() >= 2 && h[1].0 <= oldest_needed {
            h.pop_front();
        }
    }

    /// The odometry as published: with the gyro, the heading carries the sample's white noise.
    fn reported_odom_from_base(&self) -> Pose2 {
        match self.config.odometry.heading_source {
            HeadingSource::Wheels => self.odom_from_base,
            HeadingSource::Gyro => Pose2::new(
                self.odom_from_base.x_m,
                self.odom_from_base.y_m,
                self.odom_from_base.yaw_rad + self.gyro_noise_rad,
            ),
        }
    }

    /// Moves straight ahead along the current heading by `dist_m` (negative: backwards).
    fn translate(&mut self, dist_m: f64) -> (f64, Option<Obstacle>) {
        let p = self.world_from_base;
        let sign = dist_m.signum();
        let dir = [sign * p.yaw_rad.cos(), sign * p.yaw_rad.sin()];
        let (moved, hit) = self.collision.sweep([p.x_m, p.y_m], dir, dist_m.abs());
        self.world_from_base =
            Pose2 { x_m: p.x_m + dir[0] * moved, y_m: p.y_m + dir[1] * moved, yaw_rad: p.yaw_rad };
        (moved, hit)
    }

    /// Adds the measured version of the true motion since `start`, which took `dt_s`, to the
    /// odometry estimate.
    fn integrate_odometry(&mut self, start: Pose2, dt_s: f64) {
        let o = self.config.odometry;
        if o.heading_source == HeadingSource::Gyro {
            self.integrate_gyro_odometry(start, dt_s);
            return;
        }
        let delta = start.inverse().compose(self.world_from_base);
        let dist = delta.x_m.hypot(delta.y_m);
        let rot = delta.yaw_rad.abs();
        let mut gauss = || -> f64 { StandardNormal.sample(&mut self.odometry_rng) };
        // Errors random-walk: their variance grows linearly with the distance / angle moved.
        let trans_err = gauss() * o.translation_noise_frac * dist.sqrt();
        let yaw_err =
            gauss() * o.rotation_noise_frac * rot.sqrt() + gauss() * o.yaw_noise_rad_per_m * dist.sqrt();
        let measured_dist = dist * o.translation_scale + trans_err;
        let factor = if dist > 1e-12 { measured_dist / dist } else { 0.0 };
        let measured = Pose2::new(delta.x_m * factor, delta.y_m * factor, delta.yaw_rad + yaw_err);
        self.odom_from_base = self.odom_from_base.compose(measured);
    }

    /// `gyro` heading: the wheels measure the distance (scale error and per-metre noise), the gyro
    /// the heading: the true turn plus the episode's bias over `dt_s`; each sample adds white noise.
    fn integrate_gyro_odometry(&mut self, start: Pose2, dt_s: f64) {
        let o = self.config.odometry;
        let delta = start.inverse().compose(self.world_from_base);
        let dist = delta.x_m.hypot(delta.y_m);
        let g: f64 = StandardNormal.sample(&mut self.odometry_rng);
        let measured_dist = dist * o.translation_scale + g * o.translation_noise_frac * dist.sqrt();
        let factor = if dist > 1e-12 { measured_dist / dist } else { 0.0 };
        // The translation is laid along the odometry's heading at the start of the motion.
        let moved = self.odom_from_base.compose(Pose2::new(delta.x_m * factor, delta.y_m * factor, 0.0));
        let yaw = self.odom_from_base.yaw_rad + delta.yaw_rad + self.gyro_bias_radps * dt_s;
        self.odom_from_base = Pose2::new(moved.x_m, moved.y_m, yaw);
        let w: f64 = StandardNormal.sample(&mut self.odometry_rng);
        self.gyro_noise_rad = w * o.gyro_noise_std_deg.to_radians();
    }

    fn outcome(
        &self,
        duration_s: f64,
        travelled_m: f64,
        turned_rad: f64,
        collision: Option<Obstacle>,
    ) -> MotionOutcome {
        let bumper = collision.as_ref().map(|_| Bumper::of_bearing(self.contact_bearing_rad()));
        MotionOutcome {
            stamp: self.now,
            duration_s,
            travelled_m,
            turned_rad,
            collision,
            bumper,
            true_pose: self.world_from_base,
            odom_pose: self.reported_odom_from_base(),
        }
    }
}

/// The optical frame of a camera on `mount` of a base at `world_from_base`.
pub fn world_from_camera(world_from_base: Pose2, mount: &vln_core::CameraMount) -> Isometry3<f64> {
    let base = Isometry3::from_parts(
        Translation3::new(world_from_base.x_m, world_from_base.y_m, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, world_from_base.yaw_rad),
    );
    base * mount.base_from_camera()
}

fn check_dt(dt_s: f64) -> Result<(), SimError> {
    if dt_s.is_finite() && dt_s >= 0.0 {
        Ok(())
    } else {
        Err(SimError::InvalidInput(format!("time step {dt_s} s must be finite and not negative")))
    }
}
