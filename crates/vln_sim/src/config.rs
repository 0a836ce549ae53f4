//! The simulator's typed configuration: camera, depth noise, actuation noise, odometry drift and the
//! robot's footprint. Every section has its defaults written once in its `Default` impl, and unknown
//! fields are errors.

use serde::{Deserialize, Serialize};
use vln_core::{CameraMount, Intrinsics};

use crate::SimError;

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
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::D435_640X480,
            mount: CameraMount::default(),
            min_range_m: 0.2,
            max_range_m: 10.0,
        }
    }
}

/// D435-like depth errors. The stereo error grows with the square of the distance:
/// `sigma(z) = sigma_at_1m_m * z^2`; pixels next to a depth jump are lost with some probability
/// (stereo matching fails at occlusion boundaries) and a few are lost anywhere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthNoiseConfig {
    /// Standard deviation of the depth error at 1 m, metres (D435: subpixel 0.08 / (f 380 px *
    /// baseline 0.05 m) ~ 4 mm).
    pub sigma_at_1m_m: f64,
    /// A neighbour farther by more than this fraction of the depth marks a depth edge.
    pub edge_jump_fraction: f64,
    /// Probability that a pixel at a depth edge has no return.
    pub edge_dropout_prob: f64,
    /// Probability that any other pixel has no return.
    pub random_dropout_prob: f64,
}

impl Default for DepthNoiseConfig {
    fn default() -> Self {
        Self {
            sigma_at_1m_m: 0.004,
            edge_jump_fraction: 0.05,
            edge_dropout_prob: 0.7,
            random_dropout_prob: 0.002,
        }
    }
}

impl DepthNoiseConfig {
    /// No noise and no dropouts: the exact rendered geometry (quantised to millimetres).
    pub fn none() -> Self {
        Self {
            sigma_at_1m_m: 0.0,
            edge_jump_fraction: 0.05,
            edge_dropout_prob: 0.0,
            random_dropout_prob: 0.0,
        }
    }
}

/// The four discrete actions and the base's actuation errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ActuationConfig {
    /// Distance asked by one `move_forward`, metres.
    pub forward_step_m: f64,
    /// Angle asked by one `turn_left`/`turn_right`, degrees.
    pub turn_step_deg: f64,
    /// Fraction of the asked distance the base really travels. 1.0 (default) is a faithful base;
    /// 0.75 reproduces the paper's LoCoBot, which travelled 0.75 m when asked for 1.0 m.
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
        }
    }
}

/// How the odometry estimate drifts from the true pose: each motion increment is measured with an
/// error proportional to its size (the odometry model of Thrun et al.), so the error random-walks.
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
}

impl Default for OdometryConfig {
    fn default() -> Self {
        Self {
            translation_scale: 1.0,
            translation_noise_frac: 0.01,
            rotation_noise_frac: 0.01,
            yaw_noise_rad_per_m: 0.005,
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
        let n = &self.depth_noise;
        for (field, v) in [
            ("depth_noise.sigma_at_1m_m", n.sigma_at_1m_m),
            ("depth_noise.edge_jump_fraction", n.edge_jump_fraction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, v, "zero or positive");
            }
        }
        for (field, p) in [
            ("depth_noise.edge_dropout_prob", n.edge_dropout_prob),
            ("depth_noise.random_dropout_prob", n.random_dropout_prob),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(field, p, "a probability in 0..1");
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
}
