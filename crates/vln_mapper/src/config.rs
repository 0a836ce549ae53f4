//! The one typed configuration of the mapper core (the node reads it from `config/vln_mapper.yaml`).

use serde::{Deserialize, Serialize};
use vln_core::{CameraMount, MapFrame};

use crate::MapError;

/// Every parameter of the map, its projection and its pose matching.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperConfig {
    /// Cell edge, metres.
    pub resolution_m: f64,
    /// Edge of the square initial extent that fixes where cell (0, 0) is; the map grows past it.
    pub initial_size_m: f64,
    /// Channels C of the feature images (512 for LSeg).
    pub feature_dim: usize,
    /// Depth values below this (metres, along the optical axis) are dropped.
    pub min_depth_m: f64,
    /// Depth values beyond this are dropped (D435 depth is poor far away).
    pub max_depth_m: f64,
    /// Metres per unit of a 16-bit depth image (0.001: millimetres).
    pub depth_u16_scale_m: f64,
    /// Half-width, pixels, of the edge-preserving depth smoothing applied before projection (a
    /// separable mean over same-surface neighbours, like the RealSense spatial filter): D435 depth
    /// noise grows with the square of the range and, unsmoothed, scatters wall points two cells
    /// in front of the wall (obstacle IoU 0.58 unsmoothed, 0.85 at 4). 0 turns it off.
    pub depth_filter_radius_px: u32,
    /// Neighbours whose depth differs from the pixel's by more than this fraction of it are on
    /// another surface and are left out of the smoothing (keeps depth edges sharp).
    pub depth_filter_jump_fraction: f64,
    /// Drop every depth pixel at a depth edge (a 4-neighbour nearer or farther by more than
    /// `depth_filter_jump_fraction` of its depth) before projection: stereo "flying pixels" there
    /// take depths between the two surfaces and draw lines of false obstacles behind objects.
    pub drop_depth_edges: bool,
    /// Points at most this high above the floor are floor (and make their cell free).
    pub floor_margin_m: f64,
    /// Points above the floor margin and at most this high are obstacles for the robot.
    pub robot_height_m: f64,
    /// Points above this height are dropped entirely (ceiling, lamps).
    pub ceiling_m: f64,
    /// Obstacle points a cell needs before it counts as an obstacle (filters depth speckle).
    pub min_obstacle_points: u32,
    /// A frame with a larger fraction of zero / NaN / negative depth pixels is rejected.
    pub max_invalid_depth_fraction: f64,
    /// The camera on the robot, used when no extrinsics come from /tf_static.
    pub camera_mount: CameraMount,
    /// Matching frames to odometry.
    pub pose_buffer: PoseBufferConfig,
    /// Label columns whose per-cell scores the map keeps between queries (4 bytes per feature
    /// cell each), so that a query re-scores only the cells whose features changed since the last
    /// query with the same label, and a new label only costs its own column. A query with more
    /// labels than this is answered without the cache. 0 turns the cache off.
    pub query_cache_labels: usize,
    /// A cell's mean feature weighs its newest frame at least `1 / (N + 1)`: past N frames' worth
    /// of samples the plain running mean becomes an exponential one. The features are stored in
    /// f16, so a plain mean's update after a few thousand frames falls below half an ulp and the
    /// cell stops changing; with N = 500 a change of 0.008 in a component (a fifth of a C = 512
    /// unit vector's typical component) still registers, and 500 frames are 50 s of staring at
    /// 10 Hz, far more than the per-frame noise needs to average out.
    pub feature_memory_frames: u32,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            resolution_m: 0.05,
            initial_size_m: 20.0,
            feature_dim: 512,
            min_depth_m: 0.1,
            max_depth_m: 3.5,
            depth_u16_scale_m: 0.001,
            depth_filter_radius_px: 4,
            depth_filter_jump_fraction: 0.05,
            drop_depth_edges: true,
            floor_margin_m: 0.05,
            robot_height_m: 0.65,
            ceiling_m: 2.0,
            min_obstacle_points: 3,
            max_invalid_depth_fraction: 0.95,
            camera_mount: CameraMount::default(),
            pose_buffer: PoseBufferConfig::default(),
            query_cache_labels: 64,
            feature_memory_frames: 500,
        }
    }
}

/// How frames are matched to odometry by stamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseBufferConfig {
    /// A frame may use an odometry message at most this far from its stamp, seconds; between two
    /// messages that both lie within it the pose is interpolated.
    pub tolerance_s: f64,
    /// Messages older than this behind the newest one are forgotten, seconds.
    pub history_s: f64,
}

impl Default for PoseBufferConfig {
    fn default() -> Self {
        Self { tolerance_s: 0.1, history_s: 30.0 }
    }
}

impl MapperConfig {
    /// Checks every value; the map refuses a config that fails.
    pub fn validate(&self) -> Result<(), MapError> {
        let bad = |what: &str| Err(MapError::InvalidConfig(what.to_string()));
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.resolution_m) {
            return bad("resolution_m must be positive");
        }
        if !pos(self.initial_size_m) {
            return bad("initial_size_m must be positive");
        }
        if self.feature_dim == 0 || self.feature_dim > 65_536 {
            return bad("feature_dim must be in 1..=65536");
        }
        if !(self.min_depth_m.is_finite()
            && self.min_depth_m >= 0.0
            && self.max_depth_m > self.min_depth_m
            && self.max_depth_m.is_finite())
        {
            return bad("need 0 <= min_depth_m < max_depth_m (finite)");
        }
        if !pos(self.depth_u16_scale_m) {
            return bad("depth_u16_scale_m must be positive");
        }
        if self.depth_filter_radius_px > 64 {
            return bad("depth_filter_radius_px must be at most 64");
        }
        if !(self.depth_filter_jump_fraction.is_finite() && self.depth_filter_jump_fraction >= 0.0) {
            return bad("depth_filter_jump_fraction must be finite and >= 0");
        }
        if !(self.floor_margin_m.is_finite()
            && self.floor_margin_m < self.robot_height_m
            && self.robot_height_m <= self.ceiling_m
            && self.ceiling_m.is_finite())
        {
            return bad("need floor_margin_m < robot_height_m <= ceiling_m (finite)");
        }
        if self.min_obstacle_points == 0 {
            return bad("min_obstacle_points must be at least 1");
        }
        if !(0.0..=1.0).contains(&self.max_invalid_depth_fraction) {
            return bad("max_invalid_depth_fraction must be in [0, 1]");
        }
        let m = &self.camera_mount;
        if !(m.height_m.is_finite() && m.forward_m.is_finite() && m.tilt_deg.is_finite()) {
            return bad("camera_mount values must be finite");
        }
        if self.query_cache_labels > usize::from(u16::MAX) {
            return bad("query_cache_labels must be at most 65535");
        }
        if self.feature_memory_frames == 0 {
            return bad("feature_memory_frames must be at least 1");
        }
        if !(pos(self.pose_buffer.tolerance_s) && pos(self.pose_buffer.history_s)) {
            return bad("pose_buffer tolerance_s and history_s must be positive");
        }
        Ok(())
    }

    /// The map frame these settings describe.
    pub fn map_frame(&self) -> Result<MapFrame, MapError> {
        MapFrame::new(self.resolution_m, self.initial_size_m, self.initial_size_m)
            .map_err(|e| MapError::InvalidConfig(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_unknown_fields_are_rejected() {
        MapperConfig::default().validate().unwrap();
        let partial: MapperConfig = serde_json::from_str(r#"{"max_depth_m": 3.0}"#).unwrap();
        assert_eq!(partial.max_depth_m, 3.0);
        assert_eq!(partial.resolution_m, 0.05);
        assert!(serde_json::from_str::<MapperConfig>(r#"{"max_depth": 3.0}"#).is_err());
        let bad = MapperConfig { ceiling_m: 0.3, ..MapperConfig::default() };
        assert!(matches!(bad.validate(), Err(MapError::InvalidConfig(_))));
    }
}
