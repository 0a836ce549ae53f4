//! The bridge's typed configuration; every default is written once, in the `Default` impl.

use serde::{Deserialize, Serialize};
use vln_controller::ActionSteps;

use crate::BridgeError;

/// Speeds, ramps, tolerances and watchdogs of the action executor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Step sizes of the discrete actions (shared with the controller and the simulator).
    pub steps: ActionSteps,
    /// Largest forward/backward speed ever commanded, m/s.
    pub max_linear_mps: f64,
    /// Largest turn rate ever commanded, rad/s.
    pub max_angular_rps: f64,
    /// Linear acceleration and deceleration of the speed ramp, m/s^2.
    pub linear_accel_mps2: f64,
    /// Angular acceleration and deceleration of the turn-rate ramp, rad/s^2.
    pub angular_accel_rps2: f64,
    /// Smallest non-zero forward speed, m/s (a slower command would not move the Kobuki).
    pub min_linear_mps: f64,
    /// Smallest non-zero turn rate, rad/s.
    pub min_angular_rps: f64,
    /// A forward step is done when the remaining distance is within this, metres.
    pub distance_tolerance_m: f64,
    /// A turn is done when the remaining angle is within this, degrees.
    pub angle_tolerance_deg: f64,
    /// Turn rate per radian of heading drift while driving forward, 1/s.
    pub heading_hold_gain: f64,
    /// An action that has not finished after this long fails, seconds.
    pub action_timeout_s: f64,
    /// An action fails when the newest odometry is older than this, seconds.
    pub odom_timeout_s: f64,
    /// Longest interval the speed ramp integrates over between two ticks, seconds (a late tick
    /// must not allow a jump in speed).
    pub max_tick_s: f64,
    /// After the target is reached and the base is commanded still, the motion is reported done
    /// once odometry has moved less than `still_distance_m` and `still_angle_deg` for this long,
    /// seconds: the base coasts and settles after a stop command, and the next decision must see
    /// where it came to rest. 0 reports at once.
    pub still_window_s: f64,
    /// Odometry moving less than this over `still_window_s` is at rest, metres.
    pub still_distance_m: f64,
    /// Odometry turning less than this over `still_window_s` is at rest, degrees.
    pub still_angle_deg: f64,
    /// A base still moving this long after its motion ended is reported done anyway (with a
    /// warning), seconds.
    pub settle_timeout_s: f64,
    /// After a bumper press stops a motion, the base backs off this far (odometry, straight back
    /// at the gentle end of the speed profile) before the failure is reported, metres, as
    /// kobuki_safety_controller does: a base left touching furniture fails every later motion,
    /// turns included (a real base rolls a little off its turn in place; habitat's LoCoBot model
    /// does too). The back-off ends early after `settle_timeout_s`, on stale odometry and on any
    /// other hazard. 0 reports at once and stands still.
    pub bumper_back_off_m: f64,
}

/// The longest back-off after a bumper press: the Kobuki has no bumper at the back, so a long
/// blind reverse would trade one contact for another.
const MAX_BACK_OFF_M: f64 = 0.3;

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            steps: ActionSteps::default(),
            max_linear_mps: 0.2,
            max_angular_rps: 1.0,
            linear_accel_mps2: 0.5,
            angular_accel_rps2: 2.0,
            min_linear_mps: 0.02,
            min_angular_rps: 0.1,
            distance_tolerance_m: 0.01,
            angle_tolerance_deg: 0.5,
            heading_hold_gain: 2.0,
            action_timeout_s: 10.0,
            odom_timeout_s: 0.5,
            max_tick_s: 0.1,
            still_window_s: 0.1,
            still_distance_m: 0.003,
            still_angle_deg: 0.5,
            settle_timeout_s: 3.0,
            bumper_back_off_m: 0.05,
        }
    }
}

impl BridgeConfig {
    /// Checks every field; the executor refuses a config that fails this.
    pub fn validate(&self) -> Result<(), BridgeError> {
        self.steps.validate().map_err(|e| BridgeError::InvalidConfig(e.to_string()))?;
        let positive = [
            ("max_linear_mps", self.max_linear_mps),
            ("max_angular_rps", self.max_angular_rps),
            ("linear_accel_mps2", self.linear_accel_mps2),
            ("angular_accel_rps2", self.angular_accel_rps2),
            ("distance_tolerance_m", self.distance_tolerance_m),
            ("angle_tolerance_deg", self.angle_tolerance_deg),
            ("action_timeout_s", self.action_timeout_s),
            ("odom_timeout_s", self.odom_timeout_s),
            ("max_tick_s", self.max_tick_s),
            ("still_distance_m", self.still_distance_m),
            ("still_angle_deg", self.still_angle_deg),
            ("settle_timeout_s", self.settle_timeout_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(BridgeError::InvalidConfig(format!(
                    "{name} must be positive and finite, got {value}"
                )));
            }
        }
        let bounded = [
            ("min_linear_mps", self.min_linear_mps, self.max_linear_mps),
            ("min_angular_rps", self.min_angular_rps, self.max_angular_rps),
        ];
        for (name, value, max) in bounded {
            if !(value.is_finite() && value >= 0.0 && value <= max) {
                return Err(BridgeError::InvalidConfig(format!("{name} must be in [0, {max}], got {value}")));
            }
        }
        if !(self.bumper_back_off_m.is_finite() && (0.0..=MAX_BACK_OFF_M).contains(&self.bumper_back_off_m)) {
            return Err(BridgeError::InvalidConfig(format!(
                "bumper_back_off_m must be in [0, {MAX_BACK_OFF_M}], got {}",
                self.bumper_back_off_m
            )));
        }
        if !(self.still_window_s.is_finite() && self.still_window_s >= 0.0) {
            return Err(BridgeError::InvalidConfig(format!(
                "still_window_s must be >= 0, got {}",
                self.still_window_s
            )));
        }
        if !(self.heading_hold_gain.is_finite() && self.heading_hold_gain >= 0.0) {
            return Err(BridgeError::InvalidConfig(format!(
                "heading_hold_gain must be >= 0, got {}",
                self.heading_hold_gain
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_yaml_is_strict() {
        BridgeConfig::default().validate().unwrap();
        let cfg: BridgeConfig =
            serde_yaml::from_str("max_linear_mps: 0.3\nsteps:\n  turn_deg: 10\n").unwrap();
        assert_eq!(cfg.max_linear_mps, 0.3);
        assert_eq!(cfg.steps.turn_deg, 10.0);
        assert_eq!(cfg.odom_timeout_s, BridgeConfig::default().odom_timeout_s);
        assert!(serde_yaml::from_str::<BridgeConfig>("max_speed: 1").is_err());
        let bad = BridgeConfig { min_linear_mps: 0.5, ..BridgeConfig::default() };
        assert!(matches!(bad.validate(), Err(BridgeError::InvalidConfig(_))));
        let bad = BridgeConfig { odom_timeout_s: 0.0, ..BridgeConfig::default() };
        assert!(bad.validate().is_err());
        let bad = BridgeConfig { max_angular_rps: f64::INFINITY, ..BridgeConfig::default() };
        assert!(bad.validate().is_err());
    }
}
