use serde::{Deserialize, Serialize};

use crate::ScanMatchError;

/// Settings of the scan and the match; every default is here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScanMatchConfig {
    /// Lowest point of the band kept as the scan, metres above the floor (above floor speckle).
    pub min_height_m: f64,
    /// Highest point of the band, metres (below the robot's height, as the obstacle layer).
    pub max_height_m: f64,
    /// Points farther than this from the base are dropped (D435 depth error grows with z^2).
    pub max_range_m: f64,
    /// One depth pixel in `pixel_stride` along each axis is back-projected.
    pub pixel_stride: u32,
    /// Scan points are thinned to one per square of this edge (near walls would outvote far ones).
    pub voxel_m: f64,
    /// Half-width of the translation search window around the prior, metres.
    pub linear_window_m: f64,
    /// Half-width of the rotation search window, degrees.
    pub angular_window_deg: f64,
    /// Width of the likelihood of a point around an obstacle cell, metres.
    pub sigma_m: f64,
    /// Scans with fewer points are refused.
    pub min_points: usize,
    /// Mean likelihood (0..1) of the scan's points on mapped cells at the match below which it is
    /// refused.
    pub min_score: f64,
    /// Fraction of the scan's points that must fall on cells the map has observed (the rest is
    /// new ground, no evidence either way).
    pub min_known_fraction: f64,
    /// A match must score this much above the prior (else the prior is kept): a correction that
    /// explains the scan no better than odometry is noise.
    pub min_score_gain: f64,
    /// Gauss-Newton iterations after the correlative search.
    pub refine_iterations: usize,
    /// Weight of the refinement's pull towards the correlative search's translation (the points'
    /// misfit has weight 1 over all points; Cartographer uses 10 with a finer interpolation: here
    /// 10 holds the pose on the search's 5 cm lattice).
    pub translation_weight: f64,
    /// Weight of its pull towards the odometry's heading (Cartographer's default; the profiles'
    /// Kobuki heading comes from its gyro): 0 when the heading is wheel odometry's alone.
    pub rotation_weight: f64,
    /// Smallest ratio of the weakest to the strongest translation information (eigenvalues of the
    /// Gauss-Newton normal matrix); below it the view constrains one direction only (0.02: the
    /// weak direction's uncertainty is 7x the strong one's).
    pub min_information_ratio: f64,
    /// A new match is due after the robot moved this far since the last one, metres (as
    /// slam_toolbox's and AMCL's update thresholds).
    pub gate_translation_m: f64,
    /// ... or turned this much, degrees.
    pub gate_rotation_deg: f64,
}

impl Default for ScanMatchConfig {
    fn default() -> Self {
        Self {
            min_height_m: 0.10,
            max_height_m: 0.60,
            max_range_m: 3.5,
            pixel_stride: 4,
            voxel_m: 0.05,
            linear_window_m: 0.20,
            angular_window_deg: 20.0,
            sigma_m: 0.05,
            min_points: 40,
            min_score: 0.30,
            min_known_fraction: 0.5,
            min_score_gain: 0.05,
            refine_iterations: 10,
            translation_weight: 1.0,
            rotation_weight: 40.0,
            min_information_ratio: 0.02,
            gate_translation_m: 0.10,
            gate_rotation_deg: 5.0,
        }
    }
}

impl ScanMatchConfig {
    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ScanMatchError> {
        let positive = [
            ("max_range_m", self.max_range_m),
            ("voxel_m", self.voxel_m),
            ("sigma_m", self.sigma_m),
            ("linear_window_m", self.linear_window_m),
            ("angular_window_deg", self.angular_window_deg),
            ("gate_translation_m", self.gate_translation_m),
            ("gate_rotation_deg", self.gate_rotation_deg),
        ];
        let weight_ok = |w: f64| w.is_finite() && w >= 0.0;
        if !(weight_ok(self.translation_weight) && weight_ok(self.rotation_weight)) {
            return Err(ScanMatchError::Config("translation_weight and rotation_weight must be >= 0".into()));
        }
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ScanMatchError::Config(format!("{name} must be > 0, not {value}")));
            }
        }
        if !(self.min_height_m.is_finite()
            && self.max_height_m.is_finite()
            && self.min_height_m < self.max_height_m)
        {
            return Err(ScanMatchError::Config(format!(
                "min_height_m {} must be below max_height_m {}",
                self.min_height_m, self.max_height_m
            )));
        }
        if self.pixel_stride == 0 {
            return Err(ScanMatchError::Config("pixel_stride must be at least 1".into()));
        }
        for (name, value) in [
            ("min_score", self.min_score),
            ("min_known_fraction", self.min_known_fraction),
            ("min_score_gain", self.min_score_gain),
            ("min_information_ratio", self.min_information_ratio),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(ScanMatchError::Config(format!("{name} must be in 0..1, not {value}")));
            }
        }
        Ok(())
    }
}
