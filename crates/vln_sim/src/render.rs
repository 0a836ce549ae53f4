//! The D435 renderer: analytic ray casting of the world (floor, border and interior walls, boxes
//! with yaw, upright cylinders) from a camera pose in the world, giving RGB with simple shading,
//! depth aligned to colour in millimetres with D435-like noise and dropouts, and a per-pixel label
//! id image (see [`crate::world::LABEL_NONE`] and friends).
//!
//! Rays are cast through pixel centres at integer (u, v), the convention of
//! [`vln_core::Intrinsics::back_project`]. The ray through a pixel is scaled so that its optical-z
//! component is 1, so the ray parameter of a hit is the depth image value directly.

use image::{ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use vln_core::{Intrinsics, Stamp};

use crate::config::{CameraConfig, DepthNoiseConfig, DepthNoiseModel};
use crate::world::{Shape, World, FIRST_OBJECT_ID, LABEL_FLOOR, LABEL_NONE, LABEL_WALL};

/// A 16-bit single-channel image (depth in millimetres or label ids).
pub type Gray16Image = ImageBuffer<Luma<u16>, Vec<u16>>;

/// Hits closer than this along the ray are ignored (the camera is never inside a surface), metres.
const NEAR_EPS: f64 = 1e-4;
/// Fraction of the light that reaches every surface regardless of its orientation.
const AMBIENT: f64 = 0.45;
/// Side of the floor tiles whose alternating brightness keeps the floor from being flat, metres.
const FLOOR_TILE_M: f64 = 0.5;

/// One rendered camera frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Time the frame was taken (injected by the caller).
    pub stamp: Stamp,
    /// Pose of the camera's optical frame in the world.
    pub world_from_camera: Isometry3<f64>,
    /// Intrinsics of all three images.
    pub intrinsics: Intrinsics,
    /// Colour image, rgb8.
    pub rgb: RgbImage,
    /// Depth along the optical axis in millimetres, aligned to `rgb`; 0 = no return.
    pub depth_mm: Gray16Image,
    /// Label id per pixel (0 none, 1 floor, 2 wall, 3.. objects in world-file order).
    pub labels: Gray16Image,
}

#[derive(Debug, Clone, Copy)]
enum PrimShape {
    Box { hx: f64, hy: f64, cos: f64, sin: f64 },
    Cylinder { radius: f64 },
}

/// A surface the renderer casts rays against.
#[derive(Debug, Clone, Copy)]
struct Prim {
    centre: [f64; 2],
    z0: f64,
    z1: f64,
    shape: PrimShape,
    colour: [u8; 3],
    label: u16,
}

/// A ray hit: distance along the ray (= optical depth) and the world-frame surface normal.
#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    normal: [f64; 3],
}

impl Prim {
    fn aabb_corners(&self) -> [[f64; 3]; 8] {
        let (ex, ey) = match self.shape {
            PrimShape::Box { hx, hy, cos, sin } => {
                (hx * cos.abs() + hy * sin.abs(), hx * sin.abs() + hy * cos.abs())
            }
            PrimShape::Cylinder { radius } => (radius, radius),
        };
        let [cx, cy] = self.centre;
        let mut out = [[0.0; 3]; 8];
        for (i, corner) in out.iter_mut().enumerate() {
            let sx = if i & 1 == 0 { -ex } else { ex };
            let sy = if i & 2 == 0 { -ey } else { ey };
            let z = if i & 4 == 0 { self.z0 } else { self.z1 };
            *corner = [cx + sx, cy + sy, z];
        }
        out
    }

    fn intersect(&self, o: &[f64; 3], d: &[f64; 3]) -> Option<Hit> {
        let px = o[0] - self.centre[0];
        let py = o[1] - self.centre[1];
        match self.shape {
            PrimShape::Box { hx, hy, cos, sin } => {
                // Slab test in the box's own frame.
                let lo = [cos * px + sin * py, -sin * px + cos * py, o[2]];
                let ld = [cos * d[0] + sin * d[1], -sin * d[0] + cos * d[1], d[2]];
                let lo_b = [-hx, -hy, self.z0];
                let hi_b = [hx, hy, self.z1];
                let mut t_near = f64::NEG_INFINITY;
                let mut t_far = f64::INFINITY;
                let mut axis = 0;
                for k in 0..3 {
                    if ld[k].abs() < 1e-12 {
                        if lo[k] < lo_b[k] || lo[k] > hi_b[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / ld[k];
                    let (mut t0, mut t1) = ((lo_b[k] - lo[k]) * inv, (hi_b[k] - lo[k]) * inv);
                    if t0 > t1 {
                        std::mem::swap(&mut t0, &mut t1);
                    }
                    if t0 > t_near {
                        t_near = t0;
                        axis = k;
                    }
                    t_far = t_far.min(t1);
                    if t_near > t_far {
                        return None;
                    }
                }
                if t_near < NEAR_EPS {
                    return None;
                }
                let s = -ld[axis].signum();
                let normal = match axis {
                    0 => [s * cos, s * sin, 0.0],
                    1 => [-s * sin, s * cos, 0.0],
                    _ => [0.0, 0.0, s],
                };
                Some(Hit { t: t_near, normal })
            }
            PrimShape::Cylinder { radius } => {
                let mut best: Option<Hit> = None;
                let a = d[0] * d[0] + d[1] * d[1];
                if a > 1e-12 {
                    let b = px * d[0] + py * d[1];
                    let c = px * px + py * py - radius * radius;
                    let disc = b * b - a * c;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = o[2] + t * d[2];
                        if t > NEAR_EPS && z >= self.z0 && z <= self.z1 {
                            let nx = (px + t * d[0]) / radius;
                            let ny = (py + t * d[1]) / radius;
                            best = Some(Hit { t, normal: [nx, ny, 0.0] });
                        }
                    }
                }
                if best.is_none() && d[2].abs() > 1e-12 {
                    let (z, nz) = if d[2] < 0.0 { (self.z1, 1.0) } else { (self.z0, -1.0) };
                    let t = (z - o[2]) / d[2];
                    let x = px + t * d[0];
                    let y = py + t * d[1];
                    if t > NEAR_EPS && x * x + y * y <= radius * radius {
                        best = Some(Hit { t, normal: [0.0, 0.0, nz] });
                    }
                }
                best
            }
        }
    }
}

/// Casts rays against one world; build once per world, render many frames.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraConfig,
    size_m: [f64; 2],
    wall_height_m: f64,
    floor_colour: [u8; 3],
    wall_colour: [u8; 3],
    prims: Vec<Prim>,
    light_in_world: [f64; 3],
}

impl Renderer {
    /// Prepares the world's surfaces for ray casting with this camera.
    pub fn new(world: &World, camera: CameraConfig) -> Self {
        let mut prims = Vec::with_capacity(world.walls.len() + world.objects.len());
        for wall in &world.walls {
            let (centre, size, yaw) = wall.as_box(world.wall_height_m);
            prims.push(Prim {
                centre,
                z0: 0.0,
                z1: size[2],
                shape: PrimShape::Box {
                    hx: size[0] / 2.0,
                    hy: size[1] / 2.0,
                    cos: yaw.cos(),
                    sin: yaw.sin(),
                },
                colour: wall.colour,
                label: LABEL_WALL,
            });
        }
        for (i, object) in world.objects.iter().enumerate() {
            let shape = match object.shape {
                Shape::Box { size_m, yaw_rad } => PrimShape::Box {
                    hx: size_m[0] / 2.0,
                    hy: size_m[1] / 2.0,
                    cos: yaw_rad.cos(),
                    sin: yaw_rad.sin(),
                },
                Shape::Cylinder { radius_m, .. } => PrimShape::Cylinder { radius: radius_m },
            };
            prims.push(Prim {
                centre: object.centre_m,
                z0: object.elevation_m,
                z1: object.top_m(),
                shape,
                colour: object.colour,
                label: World::object_id(i),
            });
        }
        debug_assert!(prims.iter().all(|p| p.label == LABEL_WALL || p.label >= FIRST_OBJECT_ID));
        Self {
            camera,
            size_m: world.size_m,
            wall_height_m: world.wall_height_m,
            floor_colour: world.floor_colour,
            wall_colour: world.wall_colour,
            prims,
            light_in_world: [world.size_m[0] / 2.0, world.size_m[1] / 2.0, world.wall_height_m - 0.05],
        }
    }

    /// The camera this renderer was built for.
    pub fn camera(&self) -> &CameraConfig {
        &self.camera
    }

    /// Renders the view from `world_from_camera` (optical frame: x right, y down, z forward) with
    /// the depth noise of `noise`, drawing random numbers from `rng`.
    pub fn render<R: Rng>(
        &self,
        world_from_camera: &Isometry3<f64>,
        stamp: Stamp,
        noise: &DepthNoiseConfig,
        rng: &mut R,
    ) -> Frame {
        let k = self.camera.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let n = w * h;
        let rot = world_from_camera.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let o = world_from_camera.translation.vector;
        let origin = [o.x, o.y, o.z];
        // World ray of pixel (u, v) = a * u + b * v + c (optical z = 1).
        let a = [m[(0, 0)] / k.fx, m[(1, 0)] / k.fx, m[(2, 0)] / k.fx];
        let b = [m[(0, 1)] / k.fy, m[(1, 1)] / k.fy, m[(2, 1)] / k.fy];
        let c = [
            m[(0, 2)] - a[0] * k.cx - b[0] * k.cy,
            m[(1, 2)] - a[1] * k.cx - b[1] * k.cy,
            m[(2, 2)] - a[2] * k.cx - b[2] * k.cy,
        ];
        let ray = |u: usize, v: usize| {
            let (uf, vf) = (u as f64, v as f64);
            [a[0] * uf + b[0] * vf + c[0], a[1] * uf + b[1] * vf + c[1], a[2] * uf + b[2] * vf + c[2]]
        };

        // Surface index per pixel: 0 none, 1 floor, 2 border wall, 3 + i = prims[i].
        let mut depth = vec![f64::INFINITY; n];
        let mut surface = vec![0u16; n];
        let mut normal = vec![[0.0f32; 3]; n];

        for v in 0..h {
            for u in 0..w {
                let d = ray(u, v);
                if let Some((t, s, nrm)) = self.room_exit(&origin, &d) {
                    let i = v * w + u;
                    depth[i] = t;
                    surface[i] = s;
                    normal[i] = [nrm[0] as f32, nrm[1] as f32, nrm[2] as f32];
                }
            }
        }

        let camera_from_world = world_from_camera.inverse();
        for (pi, prim) in self.prims.iter().enumerate() {
            let Some((u0, u1, v0, v1)) = screen_rect(&camera_from_world, &k, &prim.aabb_corners()) else {
                continue;
            };
            let tag = u16::try_from(pi + 3).unwrap_or(u16::MAX);
            for v in v0..v1 {
                for u in u0..u1 {
                    let d = ray(u, v);
                    let i = v * w + u;
                    if let Some(hit) = prim.intersect(&origin, &d) {
                        if hit.t < depth[i] {
                            depth[i] = hit.t;
                            surface[i] = tag;
                            normal[i] = [hit.normal[0] as f32, hit.normal[1] as f32, hit.normal[2] as f32];
                        }
                    }
                }
            }
        }

        let mut rgb = vec![0u8; n * 3];
        let mut labels = vec![LABEL_NONE; n];
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let (label, base) = match surface[i] {
                    0 => (LABEL_NONE, [0, 0, 0]),
                    1 => (LABEL_FLOOR, self.floor_colour),
                    2 => (LABEL_WALL, self.wall_colour),
                    s => {
                        let p = &self.prims[usize::from(s - 3)];
                        (p.label, p.colour)
                    }
                };
                labels[i] = label;
                if label == LABEL_NONE {
                    continue;
                }
                let d = ray(u, v);
                let t = depth[i];
                let p = [origin[0] + t * d[0], origin[1] + t * d[1], origin[2] + t * d[2]];
                let mut gain = self.light(&p, &normal[i]);
                if label == LABEL_FLOOR {
                    // Integer casts, not floor(): without SSE4.1 floor and round are libm calls.
                    let tile = (p[0].max(0.0) / FLOOR_TILE_M) as i64 + (p[1].max(0.0) / FLOOR_TILE_M) as i64;
                    if tile & 1 == 1 {
                        gain *= 0.92;
                    }
                }
                for (out, ch) in rgb[3 * i..3 * i + 3].iter_mut().zip(base) {
                    // gain >= 0 and `as` saturates, so adding 0.5 rounds.
                    *out = (f64::from(ch) * gain + 0.5) as u8;
                }
            }
        }

        let depth_mm = self.depth_image(&depth, &rgb, w, h, noise, rng);
        // The buffers have exactly width x height pixels, so from_raw cannot fail.
        let rgb =
            RgbImage::from_raw(k.width, k.height, rgb).unwrap_or_else(|| RgbImage::new(k.width, k.height));
        let labels = Gray16Image::from_raw(k.width, k.height, labels)
            .unwrap_or_else(|| Gray16Image::new(k.width, k.height));
        tracing::trace!(stamp_ns = stamp.nanos, prims = self.prims.len(), "rendered frame");
        Frame { stamp, world_from_camera: *world_from_camera, intrinsics: k, rgb, depth_mm, labels }
    }

    /// Where a ray leaves the room's interior: the floor, a border wall, or over the walls (None).
    fn room_exit(&self, o: &[f64; 3], d: &[f64; 3]) -> Option<(f64, u16, [f64; 3])> {
        let hi = [self.size_m[0], self.size_m[1], self.wall_height_m];
        let mut best = (f64::INFINITY, 0usize, 0.0);
        for k in 0..3 {
            if d[k].abs() < 1e-12 {
                continue;
            }
            let (bound, nsign) = if d[k] > 0.0 { (hi[k], -1.0) } else { (0.0, 1.0) };
            let t = (bound - o[k]) / d[k];
            if t < best.0 {
                best = (t, k, nsign);
            }
        }
        let (t, axis, s) = best;
        if !t.is_finite() || t < NEAR_EPS {
            return None;
        }
        match axis {
            0 => Some((t, 2, [s, 0.0, 0.0])),
            1 => Some((t, 2, [0.0, s, 0.0])),
            _ if s > 0.0 => Some((t, 1, [0.0, 0.0, 1.0])),
            _ => None, // over the walls: no ceiling, no return
        }
    }

    /// Brightness factor of a surface point: ambient plus a point light under the ceiling's centre.
    fn light(&self, p: &[f64; 3], n: &[f32; 3]) -> f64 {
        let l = [self.light_in_world[0] - p[0], self.light_in_world[1] - p[1], self.light_in_world[2] - p[2]];
        let dist2 = l[0] * l[0] + l[1] * l[1] + l[2] * l[2];
        let dist = dist2.sqrt().max(1e-6);
        let lambert = (f64::from(n[0]) * l[0] + f64::from(n[1]) * l[1] + f64::from(n[2]) * l[2]) / dist;
        let falloff = 1.0 / (1.0 + 0.04 * dist2);
        AMBIENT + (1.0 - AMBIENT) * 1.4 * lambert.max(0.0) * falloff
    }

    /// The depth image in millimetres from the rendered depth (metres, infinite = no surface) with
    /// `noise`; `rgb` is the rendered colour (for dropouts on dark surfaces).
    fn depth_image<R: Rng>(
        &self,
        depth: &[f64],
        rgb: &[u8],
        w: usize,
        h: usize,
        noise: &DepthNoiseConfig,
        rng: &mut R,
    ) -> Gray16Image {
        let (min_r, max_r) = (self.camera.min_range_m, self.camera.max_range_m);
        let mut out = vec![0u16; w * h];
        // d435: the correlated part of the error, one unit-variance value per pixel row at a time.
        let mut field = match noise.model {
            DepthNoiseModel::D435 => Some(NoiseField::new(w, h, noise.correlation_px as usize, rng)),
            DepthNoiseModel::Gaussian => None,
        };
        let mut field_row = vec![0.0f32; if field.is_some() { w } else { 0 }];
        let d435_at_1m = noise.d435_error_at_1m_m();
        let (correlated_gain, independent_gain) =
            ((1.0 - noise.independent_fraction).sqrt(), noise.independent_fraction.sqrt());
        let edge_prob = noise.flying_pixel_prob + noise.edge_dropout_prob;
        for v in 0..h {
            if let Some(f) = field.as_mut() {
                f.row(v, &mut field_row);
            }
            for u in 0..w {
                let i = v * w + u;
                let mut z = depth[i];
                if !(z.is_finite() && z >= min_r && z <= max_r) {
                    continue;
                }
                if edge_prob > 0.0 {
                    let jump = noise.edge_jump_fraction * z;
                    let neighbours = [
                        (u > 0).then(|| depth[i - 1]),
                        (u + 1 < w).then(|| depth[i + 1]),
                        (v > 0).then(|| depth[i - w]),
                        (v + 1 < h).then(|| depth[i + w]),
                    ];
                    let at_edge =
                        neighbours.iter().flatten().any(|&zn| !zn.is_finite() || (zn - z).abs() > jump);
                    if at_edge {
                        // One draw decides: flying pixel, dropout, or a normal return.
                        let r = rng.gen::<f64>();
                        if r < noise.flying_pixel_prob {
                            // The matcher's window straddles the edge: a depth between the two sides.
                            let other = neighbours
                                .iter()
                                .flatten()
                                .filter(|zn| zn.is_finite() && (*zn - z).abs() > jump)
                                .fold(
                                    z,
                                    |best, &zn| if (zn - z).abs() > (best - z).abs() { zn } else { best },
                                );
                            if other == z {
                                continue; // only "no surface" beside it: nothing to fly towards
                            }
                            z += rng.gen::<f64>() * (other - z);
                        } else if r < edge_prob {
                            continue;
                        }
                    }
                }
                if noise.random_dropout_prob > 0.0 && rng.gen::<f64>() < noise.random_dropout_prob {
                    continue;
                }
                if noise.dark_dropout_prob > 0.0 {
                    let c = &rgb[3 * i..3 * i + 3];
                    let luminance =
                        0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2]);
                    if luminance < noise.dark_dropout_luminance && rng.gen::<f64>() < noise.dark_dropout_prob
                    {
                        continue;
                    }
                }
                let noisy = match noise.model {
                    DepthNoiseModel::Gaussian if noise.sigma_at_1m_m > 0.0 => {
                        let g: f64 = StandardNormal.sample(rng);
                        z + g * noise.sigma_at_1m_m * z * z
                    }
                    DepthNoiseModel::Gaussian => z,
                    DepthNoiseModel::D435 => {
                        let mut e = correlated_gain * f64::from(field_row.get(u).copied().unwrap_or(0.0));
                        if independent_gain > 0.0 {
                            let g: f64 = StandardNormal.sample(rng);
                            e += independent_gain * g;
                        }
                        z + e * d435_at_1m * z * z
                    }
                };
                out[i] = (noisy * 1000.0 + 0.5).clamp(1.0, f64::from(u16::MAX)) as u16;
            }
        }
        Gray16Image::from_raw(w as u32, h as u32, out).unwrap_or_else(|| Gray16Image::new(w as u32, h as u32))
    }
}

/// A spatially correlated, unit-variance noise field over the image: independent standard normal
/// values at the corners of cells `cell_px` pixels wide, bilinearly interpolated and divided by
/// the interpolation weights' norm (plain bilinear interpolation of independent values would have
/// a variance dipping to 1/4 between the corners). Neighbouring pixels' values are strongly
/// correlated; the correlation falls to 0 at one cell's distance.
struct NoiseField {
    cols: usize,
    cell_px: usize,
    values: Vec<f32>,
    /// Per image column: the cell column to its left, its weight on the right one, 1 / norm.
    col_weights: Vec<(usize, f32, f32)>,
}

impl NoiseField {
    fn new<R: Rng>(w: usize, h: usize, cell_px: usize, rng: &mut R) -> Self {
        let cell_px = cell_px.max(1);
        let cols = w / cell_px + 2;
        let rows = h / cell_px + 2;
        let values = (0..cols * rows)
            .map(|_| {
                let g: f64 = StandardNormal.sample(rng);
                g as f32
            })
            .collect();
        let col_weights = (0..w).map(|u| Self::weights(u, cell_px)).collect();
        Self { cols, cell_px, values, col_weights }
    }

    /// Cell index, weight of the next cell and 1 / sqrt(sum of squared weights) at pixel `p`.
    fn weights(p: usize, cell_px: usize) -> (usize, f32, f32) {
        let k = p / cell_px;
        let t = (p % cell_px) as f32 / cell_px as f32;
        (k, t, 1.0 / ((1.0 - t) * (1.0 - t) + t * t).sqrt())
    }

    /// The field's values along image row `v`.
    fn row(&self, v: usize, out: &mut [f32]) {
        let (r, t, norm_y) = Self::weights(v, self.cell_px);
        let (top, bottom) = (&self.values[r * self.cols..], &self.values[(r + 1) * self.cols..]);
        for (o, &(c, s, norm_x)) in out.iter_mut().zip(&self.col_weights) {
            let left = top[c] * (1.0 - t) + bottom[c] * t;
            let right = top[c + 1] * (1.0 - t) + bottom[c + 1] * t;
            *o = (left * (1.0 - s) + right * s) * norm_x * norm_y;
        }
    }
}

/// The pixel rectangle [u0, u1) x [v0, v1) that holds the projection of the box with these
/// world corners (bit 0, 1, 2 of the index = upper x, y, z), or None when it is out of view. The
/// box is clipped against the plane z = NEAR_EPS of the camera, so boxes beside or behind the
/// camera only cover the pixels their front part can reach.
fn screen_rect(
    camera_from_world: &Isometry3<f64>,
    k: &Intrinsics,
    corners: &[[f64; 3]; 8],
) -> Option<(usize, usize, usize, usize)> {
    let (w, h) = (k.width as usize, k.height as usize);
    let in_camera: Vec<Vector3<f64>> =
        corners.iter().map(|c| (camera_from_world * Point3::from(*c)).coords).collect();
    let (mut umin, mut umax, mut vmin, mut vmax) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    let mut add = |p: &Vector3<f64>| {
        let u = k.fx * p.x / p.z + k.cx;
        let v = k.fy * p.y / p.z + k.cy;
        umin = umin.min(u);
        umax = umax.max(u);
        vmin = vmin.min(v);
        vmax = vmax.max(v);
    };
    let mut any = false;
    for (i, p) in in_camera.iter().enumerate() {
        if p.z >= NEAR_EPS {
            add(p);
            any = true;
        }
        // Edges of the box (corners differing in one bit) that cross the clipping plane.
        for bit in [1, 2, 4] {
            let j = i | bit;
            if j == i {
                continue;
            }
            let q = &in_camera[j];
            if (p.z - NEAR_EPS) * (q.z - NEAR_EPS) < 0.0 {
                let s = (NEAR_EPS - p.z) / (q.z - p.z);
                let mut x = p + (q - p) * s;
                x.z = NEAR_EPS;
                add(&x);
                any = true;
            }
        }
    }
    if !any {
        return None;
    }
    let clamp = |x: f64, n: usize| x.clamp(0.0, n as f64) as usize;
    let (u0, u1) = (clamp(umin.floor() - 1.0, w), clamp(umax.ceil() + 2.0, w));
    let (v0, v1) = (clamp(vmin.floor() - 1.0, h), clamp(vmax.ceil() + 2.0, h));
    (u0 < u1 && v0 < v1).then_some((u0, u1, v0, v1))
}
