//! The simulator's typed configuration: camera, depth noise, actuation noise, odometry drift and the
//! robot's footprint. Every section has its defaults written once in its `Default` impl, and unknown
//! fields are errors.

use serde::{Deserialize, Serialize};
use vln_core::{CameraMount, Intrinsics};

use crate::SimError;

/// Longest camera delay (latency plus colour offset) the simulator keeps poses for, seconds.
pub const MAX_CAMERA_DELAY_S: f64 = 1.0;

/// Everything the simulated LoCoBot can be tuned with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of every random draw (actuation, odometry and sensor noise use separate streams).
    pub seed: u64,
    /// The RealSense camera.
    pub camera: CameraConfig,
    /// Depth noise and dropouts.
    pub depth_noise: DepthNoiseConfig,
    /// The base's discrete actions and how well it executes them.
    pub actuation: ActuationConfig,
    /// Wheel odometry drift.
    pub odometry: OdometryConfig,
    /// Radius of the base's collision disk, metres (Kobuki: 0.177 m).
    pub robot_radius_m: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            camera: CameraConfig::default(),
            depth_noise: DepthNoiseConfig::default(),
            actuation: ActuationConfig::default(),
            odometry: OdometryConfig::default(),
            robot_radius_m: 0.18,
        }
    }
}

/// The D435 colour stream with depth aligned to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Pinhole intrinsics of the colour stream.
    pub intrinsics: Intrinsics,
    /// Where the camera sits on the base.
    pub mount: CameraMount,
    /// Closer than this the D435 returns nothing (depth 0), metres.
    pub min_range_m: f64,
    /// Farther than this the depth is reported as 0 (no return), metres.
    pub max_range_m: f64,
    /// How long before the stamp the frame was really taken: an image stamped `t` shows the scene
    /// at `t - image_latency_s` while the odometry stamped `t` is current (LoCoBot: ~0.06 s of
    /// exposure, USB transfer and driver queueing). Honoured by
    /// [`crate::Simulator::render_robot_view_delayed`]; 0 (default) renders the current view.
    pub image_latency_s: f64,
    /// How much earlier than the depth the colour image was taken, seconds (the D435's colour and
    /// depth sensors are not synchronised: up to half a frame, ~0.017 s at 30 Hz). 0 by default.
    pub colour_depth_offset_s: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::D435_640X480,
            mount: CameraMount::default(),
            min_range_m: 0.2,
            max_range_m: 10.0,
            image_latency_s: 0.0,
            colour_depth_offset_s: 0.0,
        }
    }
}

/// Which depth error model the renderer applies (docs/vln_sim.md has the formulas).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DepthNoiseModel {
    /// Independent Gaussian error per pixel, `sigma_at_1m_m * z^2` (the original model).
    #[default]
    Gaussian,
    /// Intel's RMS error formula for the D435, `z^2 * subpixel / (f_px * baseline)`, spatially
    /// correlated (a coarse noise field, bilinearly interpolated) plus a small per-pixel part.
    D435,
}

/// D435-like depth errors. The stereo error grows with the square of the distance:
/// `sigma(z) = sigma_at_1m_m * z^2` (`gaussian`) or Intel's formula (`d435`); pixels next to a
/// depth jump are lost or fly between the two sides, a few are lost anywhere, and dark surfaces
/// (little texture for the stereo matcher) lose pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthNoiseConfig {
    /// The error model; `gaussian` (default) is the original per-pixel model.
    pub model: DepthNoiseModel,
    /// Standard deviation of the depth error at 1 m, metres (D435: subpixel 0.08 / (f 380 px *
    /// baseline 0.05 m) ~ 4 mm).
    pub sigma_at_1m_m: f64,
    /// A neighbour farther by more than this fraction of the depth marks a depth edge.
    pub edge_jump_fraction: f64,
    /// Probability that a pixel at a depth edge has no return.
    pub edge_dropout_prob: f64,
    /// Probability that any other pixel has no return.
    pub random_dropout_prob: f64,
    /// `d435`: subpixel accuracy of the stereo matcher, pixels (Intel's typical 0.08).
    pub d435_subpixel: f64,
    /// `d435`: stereo baseline, metres (D435: 50 mm).
    pub d435_baseline_m: f64,
    /// `d435`: horizontal field of view of the depth stream, degrees (D435: 87).
    pub d435_hfov_deg: f64,
    /// `d435`: width of the depth stream, pixels (with the HFOV it gives the disparity focal length).
    pub d435_width_px: u32,
    /// `d435`: spacing of the correlated noise field's cells, pixels of the rendered image.
    pub correlation_px: u32,
    /// `d435`: share of the error variance that is independent per pixel (the rest is correlated).
    pub independent_fraction: f64,
    /// Probability that a pixel at a depth edge takes a depth between the two sides ("flying
    /// pixel", from the matcher's window straddling the edge) instead of its own. Checked before
    /// `edge_dropout_prob`; the two must sum to at most 1. 0 by default.
    pub flying_pixel_prob: f64,
    /// Colour luminance (Rec. 601, 0..255) below which a surface counts as dark.
    pub dark_dropout_luminance: f64,
    /// Probability that a pixel on a dark surface has no return (too little light and texture for
    /// stereo matching). 0 by default.
    pub dark_dropout_prob: f64,
}

impl Default for DepthNoiseConfig {
    fn default() -> Self {
        Self {
            sigma_at_1m_m: 0.004,
            edge_jump_fraction: 0.05,
            edge_dropout_prob: 0.7,
            random_dropout_prob: 0.002,
            ..Self::none()
        }
    }
}

impl DepthNoiseConfig {
    /// No noise and no dropouts: the exact rendered geometry (quantised to millimetres).
    pub fn none() -> Self {
        Self {
            model: DepthNoiseModel::Gaussian,
            sigma_at_1m_m: 0.0,
            edge_jump_fraction: 0.05,
            edge_dropout_prob: 0.0,
            random_dropout_prob: 0.0,
            d435_subpixel: 0.08,
            d435_baseline_m: 0.050,
            d435_hfov_deg: 87.0,
            d435_width_px: 640,
            correlation_px: 8,
            independent_fraction: 0.1,
            flying_pixel_prob: 0.0,
            dark_dropout_luminance: 25.0,
            dark_dropout_prob: 0.0,
        }
    }

    /// `d435`: the RMS depth error at 1 m, metres: `subpixel / (f_px * baseline)` with
    /// `f_px = (width / 2) / tan(hfov / 2)` (Intel, "Tuning depth cameras for best performance").
    pub fn d435_error_at_1m_m(&self) -> f64 {
        let f_px = f64::from(self.d435_width_px) / 2.0 / (self.d435_hfov_deg.to_radians() / 2.0).tan();
        self.d435_subpixel / (f_px * self.d435_baseline_m)
    }

    /// The RMS depth error at depth `z_m` of the configured model, metres.
    pub fn error_std_m(&self, z_m: f64) -> f64 {
        match self.model {
            DepthNoiseModel::Gaussian => self.sigma_at_1m_m * z_m * z_m,
            DepthNoiseModel::D435 => self.d435_error_at_1m_m() * z_m * z_m,
        }
    }
}

/// Which actuation noise a discrete step gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActuationNoiseModel {
    /// Zero-mean Gaussian errors with the `*_noise_std_*` fields (the original model).
    #[default]
    Gaussian,
    /// habitat-sim's PyRobot-measured LoCoBot noise (`pyrobot_noisy_controls.py`): truncated
    /// Gaussians, with means, for the forward, lateral and rotation error of every step.
    HabitatLocobot,
}

/// The PyRobot base controller whose measured noise `habitat_locobot` uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HabitatController {
    /// Iterative LQR trajectory tracking (habitat-sim's default).
    #[default]
    Ilqr,
    /// Proportional control on the pose error.
    Proportional,
    /// ROS move_base.
    Movebase,
}

/// The four discrete actions and the base's actuation errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuationConfig {
    /// Distance asked by one `move_forward`, metres.
    pub forward_step_m: f64,
    /// Angle asked by one `turn_left`/`turn_right`, degrees.
    pub turn_step_deg: f64,
    /// Fraction of the asked distance the base really travels (1.0, default: a faithful base). Not
    /// the paper's pure-motion shortfall (0.426 / 0.748 / 1.678 m travelled when asked for 0.5 / 1 /
    /// 2 m): that came from its DD-PPO policy stopping early, once the map's estimate of the
    /// remaining distance was within 1.4 cm, not from the base's actuation.
    pub forward_scale: f64,
    /// Standard deviation of the travelled distance per forward step, metres.
    pub forward_noise_std_m: f64,
    /// Standard deviation of the heading change during a forward step, degrees.
    pub forward_yaw_noise_std_deg: f64,
    /// Fraction of the asked angle the base really turns.
    pub turn_scale: f64,
    /// Standard deviation of the turned angle per turn step, degrees.
    pub turn_noise_std_deg: f64,
    /// Speed at which a forward step is driven (sets how long the step takes), m/s.
    pub linear_speed_mps: f64,
    /// Speed at which a turn is driven, deg/s.
    pub angular_speed_dps: f64,
    /// Longest straight piece a twist is integrated in, metres (collision checks are exact per piece).
    pub twist_substep_m: f64,
    /// The noise of a discrete step: `gaussian` (default, the `*_noise_std_*` fields) or
    /// `habitat_locobot` (habitat-sim's measured LoCoBot noise; the `*_noise_std_*` fields are then
    /// unused, `forward_scale` and `turn_scale` still apply). With `gaussian` the velocity path is
    /// exact; with `habitat_locobot` each velocity-command motion from rest to rest ends with the
    /// error of the discrete steps it is worth (see `Simulator::apply_twist`), so a driver closing
    /// its steps on odometry meets the same errors as the discrete path.
    pub noise_model: ActuationNoiseModel,
    /// `habitat_locobot`: which controller's measurements.
    pub habitat_controller: HabitatController,
    /// `habitat_locobot`: habitat-sim's `noise_multiplier`, scaling every sample (1.0: as measured).
    pub habitat_noise_multiplier: f64,
}

impl Default for ActuationConfig {
    fn default() -> Self {
        Self {
            forward_step_m: 0.25,
            turn_step_deg: 15.0,
            forward_scale: 1.0,
            forward_noise_std_m: 0.01,
            forward_yaw_noise_std_deg: 0.5,
            turn_scale: 1.0,
            turn_noise_std_deg: 1.0,
            linear_speed_mps: 0.2,
            angular_speed_dps: 45.0,
            twist_substep_m: 0.01,
            noise_model: ActuationNoiseModel::Gaussian,
            habitat_controller: HabitatController::Ilqr,
            habitat_noise_multiplier: 1.0,
        }
    }
}

/// Where the odometry's heading comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingSource {
    /// Integrated wheel rotations with the Thrun-style errors (`rotation_noise_frac`,
    /// `yaw_noise_rad_per_m`): the original model.
    #[default]
    Wheels,
    /// The Kobuki's gyro (its driver fuses it for yaw): the true heading change plus a bias that
    /// drifts at `gyro_drift_deg_per_min` (constant per episode, random sign) and white noise per
    /// sample; it drifts at rest too.
    Gyro,
}

/// How the odometry estimate drifts from the true pose: each motion increment is measured with an
/// error proportional to its size (the odometry model of Thrun et al.), so the error random-walks;
/// optionally the heading comes from a drifting gyro instead.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OdometryConfig {
    /// Odometry-reported distance over travelled distance (wheel radius calibration error).
    pub translation_scale: f64,
    /// Standard deviation of the translation error per metre travelled (fraction).
    pub translation_noise_frac: f64,
    /// Standard deviation of the rotation error per radian turned (fraction).
    pub rotation_noise_frac: f64,
    /// Standard deviation of the heading error per metre travelled, radians per metre.
    pub yaw_noise_rad_per_m: f64,
    /// `wheels` (default) or `gyro`; with `gyro`, `rotation_noise_frac` and `yaw_noise_rad_per_m`
    /// are unused.
    pub heading_source: HeadingSource,
    /// `gyro`: rate of the heading drift, degrees per minute (the sign is drawn per episode).
    pub gyro_drift_deg_per_min: f64,
    /// `gyro`: standard deviation of the white heading noise of each reported sample, degrees (it
    /// does not accumulate).
    pub gyro_noise_std_deg: f64,
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            translation_scale: 1.0,
            translation_noise_frac: 0.01,
            rotation_noise_frac: 0.01,
            yaw_noise_rad_per_m: 0.005,
            heading_source: HeadingSource::Wheels,
            gyro_drift_deg_per_min: 2.0,
            gyro_noise_std_deg: 0.1,
        }
    }
}

impl SimConfig {
    /// Checks every field for values the simulator cannot work with.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &str, value: f64, need: &str| {
            Err(SimError::InvalidConfig(format!("{field} = {value}: must be {need}")))
        };
        self.camera
            .intrinsics
            .validate()
            .map_err(|e| SimError::InvalidConfig(format!("camera.intrinsics: {e}")))?;
        let c = &self.camera;
        if !(c.min_range_m.is_finite() && c.min_range_m >= 0.0) {
            return bad("camera.min_range_m", c.min_range_m, "zero or positive");
        }
        if !(c.max_range_m.is_finite() && c.max_range_m > c.min_range_m && c.max_range_m <= 65.0) {
            return bad("camera.max_range_m", c.max_range_m, "above min_range_m and at most 65 m (u16 mm)");
        }
        if !(c.mount.height_m.is_finite() && c.mount.forward_m.is_finite() && c.mount.tilt_deg.is_finite()) {
            return Err(SimError::InvalidConfig("camera.mount: values must be finite".into()));
        }
        for (field, v) in [
            ("camera.image_latency_s", c.image_latency_s),
            ("camera.colour_depth_offset_s", c.colour_depth_offset_s),
        ] {
            // The pose history keeps a little over a second; more latency than that is a mistake.
            if !(v.is_finite() && (0.0..=MAX_CAMERA_DELAY_S).contains(&v)) {
                return bad(field, v, "between 0 and 1 s");
            }
        }
        if c.image_latency_s + c.colour_depth_offset_s > MAX_CAMERA_DELAY_S {
            return bad(
                "camera.image_latency_s + colour_depth_offset_s",
                c.image_latency_s + c.colour_depth_offset_s,
                "at most 1 s",
            );
        }
        let n = &self.depth_noise;
        for (field, v) in [
            ("depth_noise.sigma_at_1m_m", n.sigma_at_1m_m),
            ("depth_noise.edge_jump_fraction", n.edge_jump_fraction),
            ("depth_noise.dark_dropout_luminance", n.dark_dropout_luminance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "zero or positive");
            }
        }
        for (field, p) in [
            ("depth_noise.edge_dropout_prob", n.edge_dropout_prob),
            ("depth_noise.random_dropout_prob", n.random_dropout_prob),
            ("depth_noise.flying_pixel_prob", n.flying_pixel_prob),
            ("depth_noise.dark_dropout_prob", n.dark_dropout_prob),
            ("depth_noise.independent_fraction", n.independent_fraction),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(field, p, "a probability in 0..1");
            }
        }
        if n.flying_pixel_prob + n.edge_dropout_prob > 1.0 {
            return bad(
                "depth_noise.flying_pixel_prob + edge_dropout_prob",
                n.flying_pixel_prob + n.edge_dropout_prob,
                "at most 1 (one draw decides between them)",
            );
        }
        for (field, v) in [
            ("depth_noise.d435_subpixel", n.d435_subpixel),
            ("depth_noise.d435_baseline_m", n.d435_baseline_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "positive");
            }
        }
        if !(n.d435_hfov_deg.is_finite() && n.d435_hfov_deg > 0.0 && n.d435_hfov_deg < 180.0) {
            return bad("depth_noise.d435_hfov_deg", n.d435_hfov_deg, "between 0 and 180 degrees");
        }
        for (field, v) in
            [("depth_noise.d435_width_px", n.d435_width_px), ("depth_noise.correlation_px", n.correlation_px)]
        {
            if v == 0 {
                return bad(field, 0.0, "at least 1");
            }
        }
        let a = &self.actuation;
        for (field, v) in [
            ("actuation.forward_step_m", a.forward_step_m),
            ("actuation.turn_step_deg", a.turn_step_deg),
            ("actuation.forward_scale", a.forward_scale),
            ("actuation.turn_scale", a.turn_scale),
            ("actuation.linear_speed_mps", a.linear_speed_mps),
            ("actuation.angular_speed_dps", a.angular_speed_dps),
            ("actuation.twist_substep_m", a.twist_substep_m),
            ("odometry.translation_scale", self.odometry.translation_scale),
            ("robot_radius_m", self.robot_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, v, "positive");
            }
        }
        for (field, v) in [
            ("actuation.forward_noise_std_m", a.forward_noise_std_m),
            ("actuation.forward_yaw_noise_std_deg", a.forward_yaw_noise_std_deg),
            ("actuation.turn_noise_std_deg", a.turn_noise_std_deg),
            ("odometry.translation_noise_frac", self.odometry.translation_noise_frac),
            ("odometry.rotation_noise_frac", self.odometry.rotation_noise_frac),
            ("odometry.yaw_noise_rad_per_m", self.odometry.yaw_noise_rad_per_m),
            ("odometry.gyro_drift_deg_per_min", self.odometry.gyro_drift_deg_per_min),
            ("odometry.gyro_noise_std_deg", self.odometry.gyro_noise_std_deg),
            ("actuation.habitat_noise_multiplier", a.habitat_noise_multiplier),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "zero or positive");
            }
        }
        Ok(())
    }

    /// Parses a configuration from YAML (missing fields take their defaults) and validates it.
    pub fn from_yaml_str(text: &str) -> Result<Self, SimError> {
        let config: SimConfig =
            serde_yaml::from_str(text).map_err(|e| SimError::InvalidConfig(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// A configuration without any noise or drift: exact actions, exact odometry, clean depth.
    pub fn noise_free() -> Self {
        let mut c = Self { depth_noise: DepthNoiseConfig::none(), ..Self::default() };
        c.actuation.forward_noise_std_m = 0.0;
        c.actuation.forward_yaw_noise_std_deg = 0.0;
        c.actuation.turn_noise_std_deg = 0.0;
        c.odometry.translation_noise_frac = 0.0;
        c.odometry.rotation_noise_frac = 0.0;
        c.odometry.yaw_noise_rad_per_m = 0.0;
        c.odometry.gyro_drift_deg_per_min = 0.0;
        c.odometry.gyro_noise_std_deg = 0.0;
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_unknown_fields_fail() {
        assert!(SimConfig::default().validate().is_ok());
        assert!(SimConfig::noise_free().validate().is_ok());
        let c = SimConfig::from_yaml_str("seed: 7\nactuation: {forward_scale: 0.75}\n").unwrap();
        assert_eq!(c.seed, 7);
        assert_eq!(c.actuation.forward_scale, 0.75);
        assert_eq!(c.actuation.forward_step_m, 0.25);
        let err = SimConfig::from_yaml_str("actuation: {forward_scal: 0.75}\n").unwrap_err();
        assert!(err.to_string().contains("forward_scal"), "{err}");
        let err = SimConfig::from_yaml_str("robot_radius_m: -1\n").unwrap_err();
        assert!(err.to_string().contains("robot_radius_m"), "{err}");
    }

    #[test]
    fn realism_fields_parse_and_validate() {
        let c = SimConfig::from_yaml_str(
            "odometry: {heading_source: gyro}\nactuation: {noise_model: habitat_locobot, habitat_controller: movebase}\n\
             depth_noise: {model: d435}\ncamera: {image_latency_s: 0.06}\n",
        )
        .unwrap();
        assert_eq!(c.odometry.heading_source, HeadingSource::Gyro);
        assert_eq!(c.actuation.noise_model, ActuationNoiseModel::HabitatLocobot);
        assert_eq!(c.actuation.habitat_controller, HabitatController::Movebase);
        assert_eq!(c.depth_noise.model, DepthNoiseModel::D435);
        // ~5 / 19 / 43 mm at 1 / 2 / 3 m.
        for (z, mm) in [(1.0, 4.7), (2.0, 19.0), (3.0, 42.7)] {
            assert!((c.depth_noise.error_std_m(z) * 1000.0 - mm).abs() < 0.1, "{z}");
        }
        for (yaml, field) in [
            ("depth_noise: {model: d436}", "d436"),
            ("depth_noise: {flying_pixel_prob: 0.5}", "flying_pixel_prob + edge_dropout_prob"),
            ("depth_noise: {dark_dropout_prob: 1.5}", "dark_dropout_prob"),
            ("depth_noise: {correlation_px: 0}", "correlation_px"),
            ("depth_noise: {d435_hfov_deg: 180}", "d435_hfov_deg"),
            ("camera: {image_latency_s: 2.0}", "image_latency_s"),
            ("camera: {image_latency_s: 0.6, colour_depth_offset_s: 0.6}", "colour_depth_offset_s"),
            ("actuation: {habitat_noise_multiplier: -1}", "habitat_noise_multiplier"),
            ("odometry: {gyro_drift_deg_per_min: .nan}", "gyro_drift_deg_per_min"),
        ] {
            let err = SimConfig::from_yaml_str(yaml).unwrap_err();
            assert!(err.to_string().contains(field), "{yaml}: {err}");
        }
    }
}
