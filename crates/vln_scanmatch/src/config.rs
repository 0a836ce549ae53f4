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
    /// Mean likelihood (0..1) of the scan's points at the match below which it is refused.
    pub min_score: f64,
    /// Gauss-Newton iterations after the correlative search.
    pub refine_iterations: usize,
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
            linear_window_m: 0.10,
            angular_window_deg: 20.0,
            sigma_m: 0.05,
            min_points: 40,
            min_score: 0.45,
            refine_iterations: 10,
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
        if !(0.0..=1.0).contains(&self.min_score) || !(0.0..=1.0).contains(&self.min_information_ratio) {
            return Err(ScanMatchError::Config("min_score and min_information_ratio are in 0..1".into()));
        }
        Ok(())
    }
}
