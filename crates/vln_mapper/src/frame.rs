//! Borrowed views of the inputs: a depth frame with its camera and pose, and an encoder's feature
//! image. Views, so the node can hand over decoded message buffers without copying.

use nalgebra::Isometry3;
use vln_core::{CameraMount, FeatureGrid, Intrinsics, Pose2, Stamp};

use crate::MapError;

/// Row-major depth values of one image.
#[derive(Debug, Clone, Copy)]
pub enum DepthImage<'a> {
    /// 16-bit depth (16UC1), scaled by `MapperConfig::depth_u16_scale_m` (millimetres by default).
    U16(&'a [u16]),
    /// Depth in metres (32FC1).
    F32M(&'a [f32]),
}

impl DepthImage<'_> {
    /// Number of values in the buffer.
    pub fn len(&self) -> usize {
        match self {
            DepthImage::U16(d) => d.len(),
            DepthImage::F32M(d) => d.len(),
        }
    }

    /// Whether the buffer is empty.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One depth frame (aligned to the colour stream) with everything needed to project it.
#[derive(Debug, Clone, Copy)]
pub struct DepthFrame<'a> {
    /// When the frame was taken (for logs; the pose must already match it, see `PoseBuffer`).
    pub stamp: Stamp,
    /// The depth values, `intrinsics.width * intrinsics.height` of them.
    pub depth: DepthImage<'a>,
    /// The camera model of the depth image.
    pub intrinsics: Intrinsics,
    /// The camera optical frame in the base frame (from /tf_static or the config's mount).
    pub base_from_camera: Isometry3<f64>,
    /// The base's pose in the odometry frame at `stamp`.
    pub odom_from_base: Pose2,
}

impl<'a> DepthFrame<'a> {
    /// A frame whose extrinsics come from a `CameraMount` (the config's, when /tf_static has none).
    pub fn with_mount(
        stamp: Stamp,
        depth: DepthImage<'a>,
        intrinsics: Intrinsics,
        mount: &CameraMount,
        odom_from_base: Pose2,
    ) -> Self {
        Self { stamp, depth, intrinsics, base_from_camera: mount.base_from_camera(), odom_from_base }
    }

    /// Checks sizes, intrinsics and pose; every projection call starts with this.
    pub fn validate(&self) -> Result<(), MapError> {
        self.intrinsics.validate()?;
        let expected = self.intrinsics.width as usize * self.intrinsics.height as usize;
        if self.depth.len() != expected {
            return Err(MapError::DepthSizeMismatch(format!(
                "buffer holds {} values, intrinsics say {}x{} = {expected}",
                self.depth.len(),
                self.intrinsics.width,
                self.intrinsics.height
            )));
        }
        let p = self.odom_from_base;
        let t = self.base_from_camera.translation.vector;
        let q = self.base_from_camera.rotation.coords;
        if !(p.x_m.is_finite()
            && p.y_m.is_finite()
            && p.yaw_rad.is_finite()
            && t.iter().chain(q.iter()).all(|v| v.is_finite()))
        {
            return Err(MapError::InvalidPose { x_m: p.x_m, y_m: p.y_m, yaw_rad: p.yaw_rad });
        }
        Ok(())
    }
}

/// Checks that a colour image and its aligned depth image have the same size.
pub fn check_color_matches_depth(
    color_width: u32,
    color_height: u32,
    depth_width: u32,
    depth_height: u32,
) -> Result<(), MapError> {
    if color_width != depth_width || color_height != depth_height {
        return Err(MapError::ImageDepthSizeMismatch {
            color_width,
            color_height,
            depth_width,
            depth_height,
        });
    }
    Ok(())
}

/// An encoder output: `channels` x `height` x `width` f32 values (CHW, as the ONNX model gives
/// them), L2-normalised per pixel, and where it lies over the depth image.
#[derive(Debug, Clone, Copy)]
pub struct FeatureImage<'a> {
    /// Channels C.
    pub channels: usize,
    /// Rows h.
    pub height: usize,
    /// Columns w.
    pub width: usize,
    /// `channels * height * width` values, channel-major.
    pub data: &'a [f32],
    /// Where the features lie over the frame (the encoder's resize, padding or windows); `None`:
    /// stretched over the whole frame, which must then have the feature image's aspect (to 5 %).
    pub grid: Option<FeatureGrid>,
}

impl FeatureImage<'_> {
    /// Checks the buffer against the shape and the map's channel count.
    pub fn validate(&self, feature_dim: usize) -> Result<(), MapError> {
        if self.channels != feature_dim {
            return Err(MapError::FeatureMismatch(format!(
                "{} channels, the map holds {feature_dim}",
                self.channels
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(MapError::FeatureMismatch(format!("empty {}x{} image", self.width, self.height)));
        }
        if let Some(grid) = &self.grid {
            grid.validate().map_err(|e| MapError::FeatureMismatch(e.to_string()))?;
        }
        let expected = self.channels.checked_mul(self.height).and_then(|v| v.checked_mul(self.width));
        if expected != Some(self.data.len()) {
            return Err(MapError::FeatureMismatch(format!(
                "buffer holds {} values, shape {}x{}x{}",
                self.data.len(),
                self.channels,
                self.height,
                self.width
            )));
        }
        Ok(())
    }
}
