//! The pinhole camera model (RealSense D435 colour stream, depth aligned to it) and the camera's
//! mount on the LoCoBot. Camera points use the ROS optical frame: x right, y down, z forward.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::CoreError;

/// Pinhole intrinsics of an image of `width` x `height` pixels (pixel (u, v) = column, row).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point, u, pixels.
    pub cx: f64,
    /// Principal point, v, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// A D435 colour stream at 640x480 (factory calibrations are within a few pixels of this).
    pub const D435_640X480: Intrinsics =
        Intrinsics { width: 640, height: 480, fx: 615.0, fy: 615.0, cx: 320.0, cy: 240.0 };

    /// Checks that the intrinsics describe a real camera.
    pub fn validate(&self) -> Result<(), CoreError> {
        let finite = [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite());
        if self.width == 0 || self.height == 0 {
            return Err(CoreError::InvalidIntrinsics(format!("image size {}x{}", self.width, self.height)));
        }
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(CoreError::InvalidIntrinsics(format!("focal lengths fx={} fy={}", self.fx, self.fy)));
        }
        Ok(())
    }

    /// The intrinsics of the same camera with the image resized to `width` x `height`.
    pub fn scaled_to(&self, width: u32, height: u32) -> Intrinsics {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        // Pixel centres: a resize maps the edge of pixel 0 to the edge of pixel 0.
        Intrinsics {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    /// Back-projects pixel (u, v) at depth `z_m` along the optical axis to a point in the camera frame.
    pub fn back_project(&self, u: f64, v: f64, z_m: f64) -> [f64; 3] {
        [(u - self.cx) * z_m / self.fx, (v - self.cy) * z_m / self.fy, z_m]
    }

    /// The ray direction (not normalised, z = 1) through pixel (u, v).
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        self.back_project(u, v, 1.0)
    }

    /// Projects a camera-frame point to pixel (u, v); `None` when it is behind the camera.
    pub fn project(&self, point_in_camera: [f64; 3]) -> Option<[f64; 2]> {
        let [x, y, z] = point_in_camera;
        if z <= 1e-9 {
            return None;
        }
        Some([self.fx * x / z + self.cx, self.fy * y / z + self.cy])
    }
}

/// Where the camera sits on the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    /// Height of the optical centre above the floor, metres.
    pub height_m: f64,
    /// Forward offset of the optical centre from the base centre, metres.
    pub forward_m: f64,
    /// Tilt of the optical axis, degrees; negative looks down (the paper's -15.7 deg).
    pub tilt_deg: f64,
}

impl Default for CameraMount {
    /// The LoCoBot WX250's D435 as on the paper's robot.
    fn default() -> Self {
        Self { height_m: 0.53, forward_m: 0.0, tilt_deg: -15.7 }
    }
}

impl CameraMount {
    /// `base_from_camera_optical`: the pose of the optical frame (x right, y down, z forward) in the
    /// base frame (x forward, y left, z up, origin on the floor under the base centre).
    pub fn base_from_camera(&self) -> Isometry3<f64> {
        // Optical axes in the base frame when level: z_opt = +x, x_opt = -y, y_opt = -z.
        let level = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        // A negative tilt looks down: a positive rotation about the base's +y axis.
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), -self.tilt_deg.to_radians());
        let rotation = UnitQuaternion::from_rotation_matrix(&(tilt * level));
        Isometry3::from_parts(Translation3::new(self.forward_m, 0.0, self.height_m), rotation)
    }

    /// A camera-frame point expressed in the base frame.
    pub fn point_in_base(&self, point_in_camera: [f64; 3]) -> [f64; 3] {
        let p = self.base_from_camera() * Point3::from(point_in_camera);
        [p.x, p.y, p.z]
    }
}

/// Where a feature image lies over the camera frame it was computed from: the feature-image
/// coordinate of frame coordinate `x` is `offset_x + x * scale_x` (and the same along y), in
/// continuous pixel coordinates where pixel `i` spans `[i, i + 1)`. An encoder that resizes,
/// pads or tiles the frame says here exactly where each frame pixel went, so a feature is fused
/// with the depth pixels it came from (a plain resize is [`FeatureGrid::stretch`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureGrid {
    /// Feature pixels per frame pixel along x.
    pub scale_x: f64,
    /// Feature pixels per frame pixel along y.
    pub scale_y: f64,
    /// Feature x of the frame's left edge.
    pub offset_x: f64,
    /// Feature y of the frame's top edge.
    pub offset_y: f64,
}

impl FeatureGrid {
    /// A feature image of `feature_w` x `feature_h` covering exactly a `frame_w` x `frame_h` frame.
    pub fn stretch(frame_w: usize, frame_h: usize, feature_w: usize, feature_h: usize) -> Self {
        Self {
            scale_x: feature_w as f64 / frame_w.max(1) as f64,
            scale_y: feature_h as f64 / frame_h.max(1) as f64,
            offset_x: 0.0,
            offset_y: 0.0,
        }
    }

    /// Checks the grid can place pixels (positive finite scales, finite offsets).
    pub fn validate(&self) -> Result<(), CoreError> {
        let scales = [self.scale_x, self.scale_y];
        let offsets = [self.offset_x, self.offset_y];
        if scales.iter().any(|s| !s.is_finite() || *s <= 0.0) || offsets.iter().any(|o| !o.is_finite()) {
            return Err(CoreError::InvalidFeatureGrid(format!("{self:?}")));
        }
        Ok(())
    }

    /// `starts[i]..starts[i + 1]` are the frame columns (`axis` 0) or rows (1), of `frame` in all,
    /// whose centre lies in feature column or row `i` (of `feature`); `starts` has `feature + 1`
    /// entries. Frame pixels whose centre falls outside the feature image are in no range.
    pub fn coverage(&self, axis: usize, frame: usize, feature: usize) -> Vec<usize> {
        let (scale, offset) =
            if axis == 0 { (self.scale_x, self.offset_x) } else { (self.scale_y, self.offset_y) };
        // The feature index of each frame pixel's centre is non-decreasing (scale > 0).
        let index = |s: usize| (offset + (s as f64 + 0.5) * scale).floor();
        let mut starts = vec![frame; feature + 1];
        let mut next = 0usize;
        for s in 0..frame {
            let d = index(s);
            if d < 0.0 {
                continue;
            }
            if d >= feature as f64 {
                break;
            }
            let d = d as usize;
            while next <= d {
                starts[next] = s;
                next += 1;
            }
        }
        // The first feature index past the last frame pixel placed: its range ends there.
        let end = (0..frame).rev().find(|&s| (0.0..feature as f64).contains(&index(s))).map_or(0, |s| s + 1);
        for item in starts.iter_mut().skip(next) {
            *item = end;
        }
        starts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optical_axis_points_forward_and_down() {
        let mount = CameraMount::default();
        let ahead = mount.point_in_base([0.0, 0.0, 1.0]);
        assert!(ahead[0] > 0.95 && ahead[0] < 0.97, "{ahead:?}");
        assert!((ahead[2] - (0.53 - 15.7f64.to_radians().sin())).abs() < 1e-9);
        // Image right is the robot's right (-y); image down is down.
        let right = mount.point_in_base([1.0, 0.0, 0.0]);
        assert!((right[1] + 1.0).abs() < 1e-9);
        let down = mount.point_in_base([0.0, 1.0, 0.0]);
        assert!(down[2] < 0.53 - 0.9);
    }

    #[test]
    fn project_inverts_back_project() {
        let k = Intrinsics::D435_640X480;
        let p = k.back_project(100.5, 400.25, 2.5);
        let uv = k.project(p).unwrap();
        assert!((uv[0] - 100.5).abs() < 1e-9 && (uv[1] - 400.25).abs() < 1e-9);
        assert!(k.project([0.0, 0.0, -1.0]).is_none());
    }

    #[test]
    fn scaling_keeps_the_principal_ray() {
        let k = Intrinsics::D435_640X480;
        let half = k.scaled_to(320, 240);
        // The same scene point lands at half the pixel coordinates (in pixel-edge terms).
        let p = [0.3, -0.2, 2.0];
        let a = k.project(p).unwrap();
        let b = half.project(p).unwrap();
        assert!(((a[0] + 0.5) / 2.0 - (b[0] + 0.5)).abs() < 1e-9);
        assert!(((a[1] + 0.5) / 2.0 - (b[1] + 0.5)).abs() < 1e-9);
    }

    #[test]
    fn validate_rejects_bad_intrinsics() {
        let mut k = Intrinsics::D435_640X480;
        k.fx = 0.0;
        assert!(k.validate().is_err());
        k = Intrinsics::D435_640X480;
        k.width = 0;
        assert!(k.validate().is_err());
        assert!(Intrinsics::D435_640X480.validate().is_ok());
    }

    /// The feature index of a frame pixel's centre, by the definition (no range bookkeeping).
    fn owner(grid: &FeatureGrid, axis: usize, s: usize, feature: usize) -> Option<usize> {
        let (scale, offset) =
            if axis == 0 { (grid.scale_x, grid.offset_x) } else { (grid.scale_y, grid.offset_y) };
        let d = (offset + (s as f64 + 0.5) * scale).floor();
        (d >= 0.0 && d < feature as f64).then_some(d as usize)
    }

    proptest::proptest! {
        #[test]
        fn feature_grid_coverage_puts_each_pixel_in_the_feature_its_centre_is_in(
            frame in 1usize..700, feature in 1usize..300, scale in 0.05f64..3.0, offset in -200.0f64..200.0,
        ) {
            let grid = FeatureGrid { scale_x: scale, scale_y: scale, offset_x: offset, offset_y: offset };
            for axis in [0, 1] {
                let starts = grid.coverage(axis, frame, feature);
                proptest::prop_assert_eq!(starts.len(), feature + 1);
                for s in 0..frame {
                    let by_range = (0..feature).find(|&i| (starts[i]..starts[i + 1]).contains(&s));
                    proptest::prop_assert_eq!(by_range, owner(&grid, axis, s, feature), "pixel {}", s);
                }
            }
        }
    }

    #[test]
    fn letterboxed_grid_leaves_the_padding_out() {
        // 640 x 480 letterboxed into 480 x 480 (60 rows of padding above), features at half size:
        // frame rows 0..480 land on feature rows 30..210, columns on all 240.
        let grid = FeatureGrid { scale_x: 0.375, scale_y: 0.375, offset_x: 0.0, offset_y: 30.0 };
        let rows = grid.coverage(1, 480, 240);
        assert!(rows[..=30].iter().all(|&r| r == 0));
        assert_eq!(rows[31], 3); // frame rows 0, 1, 2 have centres in feature row 30
        assert!(rows[210..].iter().all(|&r| r == 480));
        assert_eq!(grid.coverage(0, 640, 240)[1], 3);
        assert_eq!(FeatureGrid::stretch(640, 480, 160, 120).coverage(0, 640, 160)[1], 4);
        assert!(FeatureGrid { scale_x: 0.0, ..grid }.validate().is_err());
        assert!(FeatureGrid { offset_y: f64::NAN, ..grid }.validate().is_err());
        assert!(grid.validate().is_ok());
    }
}
