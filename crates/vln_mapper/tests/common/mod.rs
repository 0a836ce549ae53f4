//! Synthetic scenes rendered with vln_core's camera model, for the mapper's tests.

#![allow(dead_code)]

use nalgebra::{Point3, Vector3};
use vln_core::{CameraMount, Intrinsics};

/// A flat floor (z = 0) and, optionally, an infinite vertical wall facing the robot at
/// `x = wall_x_m` in the base frame. Returns the optical depth (metres) of every pixel,
/// NaN where the ray hits nothing.
pub fn render_floor_and_wall(k: &Intrinsics, mount: &CameraMount, wall_x_m: Option<f64>) -> Vec<f32> {
    let base_from_camera = mount.base_from_camera();
    let origin = base_from_camera * Point3::origin();
    let mut depth = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            // Optical ray with z = 1: the distance along it is the optical depth.
            let ray = k.ray(f64::from(u), f64::from(v));
            let dir: Vector3<f64> = base_from_camera * Vector3::new(ray[0], ray[1], ray[2]);
            let mut best = f64::INFINITY;
            if dir.z < -1e-9 {
                best = best.min(-origin.z / dir.z);
            }
            if let Some(wx) = wall_x_m {
                if dir.x > 1e-9 {
                    best = best.min((wx - origin.x) / dir.x);
                }
            }
            depth.push(if best.is_finite() { best as f32 } else { f32::NAN });
        }
    }
    depth
}

/// The base-frame point a pixel of depth `z_m` lands on (the test's own reference projection).
pub fn point_in_base(k: &Intrinsics, mount: &CameraMount, u: f64, v: f64, z_m: f64) -> [f64; 3] {
    mount.point_in_base(k.back_project(u, v, z_m))
}

/// A seeded generator, so every run sees the same "random" features.
pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng;
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}
