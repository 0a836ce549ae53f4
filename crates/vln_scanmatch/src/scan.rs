use std::collections::HashSet;

use nalgebra::Isometry3;
use vln_core::Intrinsics;

use crate::{ScanMatchConfig, ScanMatchError};

/// A planar scan: obstacle points in the base frame (x forward, y left), metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scan {
    /// The points, `point_in_base`.
    pub points_in_base: Vec<[f64; 2]>,
}

impl Scan {
    /// The distance of the farthest point from the base, metres (sets the angle step).
    pub fn max_range_m(&self) -> f64 {
        self.points_in_base.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max)
    }
}

/// The scan of a depth image of `len` pixels, row-major, whose pixel `i` is `depth_m(i)` metres
/// along the optical axis (0 or NaN = no return), seen by a camera of `intrinsics` whose optical
/// frame is `base_from_camera`: every `pixel_stride`-th pixel back-projected into the base frame,
/// kept inside the height band and the range, one point per voxel.
pub fn scan_from_depth(
    len: usize,
    depth_m: impl Fn(usize) -> f64,
    intrinsics: &Intrinsics,
    base_from_camera: &Isometry3<f64>,
    config: &ScanMatchConfig,
) -> Result<Scan, ScanMatchError> {
    let (w, h) = (intrinsics.width as usize, intrinsics.height as usize);
    if len != w * h {
        return Err(ScanMatchError::Depth(format!("{len} depth values for a {w}x{h} image")));
    }
    intrinsics.validate().map_err(|e| ScanMatchError::Depth(e.to_string()))?;
    let stride = config.pixel_stride as usize;
    let mut seen = HashSet::new();
    let mut points_in_base = Vec::new();
    for v in (stride / 2..h).step_by(stride) {
        for u in (stride / 2..w).step_by(stride) {
            let z = depth_m(v * w + u);
            if !(z.is_finite() && z > 0.0) {
                continue;
            }
            // Pixel centres at integer coordinates, as the mapper and ROS camera models take them.
            let c = intrinsics.back_project(u as f64, v as f64, z);
            let p = base_from_camera * nalgebra::Point3::new(c[0], c[1], c[2]);
            if p.z < config.min_height_m || p.z > config.max_height_m || p.x.hypot(p.y) > config.max_range_m {
                continue;
            }
            let voxel = ((p.x / config.voxel_m).floor() as i64, (p.y / config.voxel_m).floor() as i64);
            if seen.insert(voxel) {
                points_in_base.push([p.x, p.y]);
            }
        }
    }
    Ok(Scan { points_in_base })
}
