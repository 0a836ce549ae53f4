//! Projection of depth frames into the map: geometry and occupancy at frame rate
//! (`VlMap::integrate_depth`), and feature fusion whenever the encoder has finished a frame
//! (`VlMap::fuse_features`, with the depth and pose of the frame the encoder saw).
//!
//! Both work in three steps so that a failing frame changes nothing: project every pixel into
//! per-frame scratch (validating as they go), accumulate into a dense window around the frame's
//! points, then merge the touched window cells into the sparse map.

use nalgebra::{Rotation3, Vector3};
use serde::Serialize;
use tracing::trace;
use vln_core::Cell;

use crate::frame::{DepthFrame, DepthImage, FeatureImage};
use crate::map::VlMap;
use crate::MapError;

/// Most cells one frame's window may span (a 3.5 m frame spans ~30,000).
const MAX_WINDOW_CELLS: u64 = 1 << 24;
/// Channels summed per pass over the pairs: 8 f32 (two SSE registers; 16 and 32 measured slower).
const CB: usize = 8;

/// What became of a depth frame's pixels in the geometry update.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct GeometryStats {
    /// Pixels in the frame.
    pub pixels: usize,
    /// Pixels with zero, NaN, infinite or negative depth.
    pub invalid_pixels: usize,
    /// Pixels nearer than `min_depth_m` or farther than `max_depth_m`.
    pub out_of_range: usize,
    /// Points above the ceiling, dropped.
    pub above_ceiling: usize,
    /// Floor points.
    pub floor_points: usize,
    /// Obstacle points (floor margin .. robot height).
    pub obstacle_points: usize,
    /// Points above the robot but below the ceiling (heights recorded, no occupancy).
    pub high_points: usize,
    /// Cells of the map this frame touched (points or rays).
    pub cells_touched: usize,
    /// Cells observed for the first time.
    pub new_cells: usize,
}

/// What a feature fusion did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FeatureStats {
    /// Depth pixels whose encoder feature was averaged into a cell.
    pub samples: usize,
    /// Cells whose feature changed.
    pub cells_updated: usize,
    /// Cells that got their first feature.
    pub new_feature_cells: usize,
}

const INVALID: u8 = 0;
const OUT_OF_RANGE: u8 = 1;
const ABOVE_CEILING: u8 = 2;
const FLOOR: u8 = 3;
const OBSTACLE: u8 = 4;
const HIGH: u8 = 5;

/// One projected pixel.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct PointRec {
    col: i32,
    row: i32,
    z_m: f32,
    class: u8,
}

/// Per-frame working memory, kept in the map so frames do not allocate.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    points: Vec<PointRec>,
    depth_m: Vec<f32>,
    depth_tmp: Vec<f32>,
    floor: Vec<u32>,
    obstacle: Vec<u32>,
    min_z: Vec<f32>,
    max_z: Vec<f32>,
    flags: Vec<u8>,
    touched_of: Vec<u32>,
    touched_cells: Vec<Cell>,
    touched_counts: Vec<u32>,
    pairs: Vec<(u32, u32, u32)>,
    acc: Vec<f32>,
    cell_sum: Vec<f32>,
    mean: Vec<f32>,
    group: Vec<(u32, u32)>,
}

/// A dense rectangle of cells around a frame's points.
#[derive(Debug, Clone, Copy)]
struct Window {
    lo: Cell,
    width: usize,
    height: usize,
}

impl Window {
    fn index(&self, col: i32, row: i32) -> usize {
        (row - self.lo.row) as usize * self.width + (col - self.lo.col) as usize
    }
    fn cell(&self, i: usize) -> Cell {
        Cell { col: self.lo.col + (i % self.width) as i32, row: self.lo.row + (i / self.width) as i32 }
    }
    fn len(&self) -> usize {
        self.width * self.height
    }
}

/// Result of projecting a frame: where the camera is and the bounding box of the kept points.
struct Projection {
    camera_cell: Cell,
    bbox: Option<(Cell, Cell)>,
    stats: GeometryStats,
}

/// The per-pixel part of [`VlMap::project`]: classify and bin every depth pixel.
struct PixelLoop<'a> {
    depth: DepthImage<'a>,
    filtered: bool,
    smoothed: &'a [f32],
    points: &'a mut [PointRec],
    w: usize,
    h: usize,
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    t: Vector3<f64>,
    scale: f64,
    range_m: (f64, f64),
    heights_m: (f64, f64, f64),
    map_origin: (f64, f64),
    inv_res: f64,
}

impl pulp::WithSimd for PixelLoop<'_> {
    type Output = (GeometryStats, Option<(Cell, Cell)>);

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Self::Output {
        let Self { depth, filtered, smoothed, points, w, h, a, b, c, t, scale, .. } = self;
        let (min_d, max_d) = self.range_m;
        let (floor_m, robot_m, ceil_m) = self.heights_m;
        let (ox, oy) = self.map_origin;
        let inv_res = self.inv_res;
        let mut stats = GeometryStats { pixels: w * h, ..GeometryStats::default() };
        let (mut lo_c, mut lo_r, mut hi_c, mut hi_r) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for v in 0..h {
            let vf = v as f64;
            let row_dir = a + c * vf;
            for u in 0..w {
                let idx = v * w + u;
                let z = match depth {
                    _ if filtered => f64::from(smoothed[idx]),
                    DepthImage::U16(d) => {
                        let raw = d[idx];
                        if raw == 0 {
                            f64::NAN
                        } else {
                            f64::from(raw) * scale
                        }
                    }
                    DepthImage::F32M(d) => f64::from(d[idx]),
                };
                let rec = &mut points[idx];
                if !(z.is_finite() && z > 0.0) {
                    rec.class = INVALID;
                    stats.invalid_pixels += 1;
                    continue;
                }
                if z < min_d || z > max_d {
                    rec.class = OUT_OF_RANGE;
                    stats.out_of_range += 1;
                    continue;
                }
                let dir = row_dir + b * u as f64;
                let pz = t.z + z * dir.z;
                if pz > ceil_m {
                    rec.class = ABOVE_CEILING;
                    stats.above_ceiling += 1;
                    continue;
                }
                let px = t.x + z * dir.x;
                let py = t.y + z * dir.y;
                let col = floor_i32((ox + px) * inv_res);
                let row = floor_i32((oy - py) * inv_res);
                rec.col = col;
                rec.row = row;
                rec.z_m = pz as f32;
                rec.class = if pz <= floor_m {
                    stats.floor_points += 1;
                    FLOOR
                } else if pz <= robot_m {
                    stats.obstacle_points += 1;
                    OBSTACLE
                } else {
                    stats.high_points += 1;
                    HIGH
                };
                lo_c = lo_c.min(col);
                lo_r = lo_r.min(row);
                hi_c = hi_c.max(col);
                hi_r = hi_r.max(row);
            }
        }
        let bbox = (lo_c <= hi_c).then_some((Cell { col: lo_c, row: lo_r }, Cell { col: hi_c, row: hi_r }));
        (stats, bbox)
    }
}

impl VlMap {
    /// Projects every pixel of `frame` into `self.scratch.points`; no change to the map.
    fn project(&mut self, frame: &DepthFrame<'_>) -> Result<Projection, MapError> {
        frame.validate()?;
        let cfg = &self.config;
        let k = frame.intrinsics;
        let pose = frame.odom_from_base;
        // odom_from_camera = yaw rotation of the base, then the mount.
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), pose.yaw_rad);
        let rot = yaw * frame.base_from_camera.rotation.to_rotation_matrix();
        let t = yaw * frame.base_from_camera.translation.vector + Vector3::new(pose.x_m, pose.y_m, 0.0);
        // Point = t + z * (a + u b + v c): the pinhole ray, rotated once per frame, not per pixel.
        let a = rot * Vector3::new(-k.cx / k.fx, -k.cy / k.fy, 1.0);
        let b = rot * Vector3::new(1.0 / k.fx, 0.0, 0.0);
        let c = rot * Vector3::new(0.0, 1.0 / k.fy, 0.0);
        let res = self.frame.resolution_m;
        let inv_res = 1.0 / res;
        let [ox, oy] = self.frame.map_from_odom([0.0, 0.0]);
        let camera_cell = self.frame.cell_of([t.x, t.y]);
        let (w, h) = (k.width as usize, k.height as usize);
        let (min_d, max_d) = (cfg.min_depth_m, cfg.max_depth_m);
        let (floor_m, robot_m, ceil_m) = (cfg.floor_margin_m, cfg.robot_height_m, cfg.ceiling_m);
        let scale = cfg.depth_u16_scale_m;

        let radius = cfg.depth_filter_radius_px as usize;
        let filtered = radius > 0;
        if filtered {
            let s = &mut self.scratch;
            depth_in_metres(&frame.depth, scale, &mut s.depth_m);
            let jump = cfg.depth_filter_jump_fraction as f32;
            smooth_depth(&s.depth_m, w, h, radius, jump, true, &mut s.depth_tmp);
            smooth_depth(&s.depth_tmp, w, h, radius, jump, false, &mut s.depth_m);
        }
        let smoothed = &self.scratch.depth_m;
        let points = &mut self.scratch.points;
        // Every pixel's class is written below, and nothing reads the other fields of a point
        // whose class is below FLOOR: no need to clear 16 bytes x pixels each frame.
        if points.len() != w * h {
            points.clear();
            points.resize(w * h, PointRec::default());
        }
        // The per-pixel loop runs with the CPU's SIMD features (SSE4.1 floor, AVX), detected at
        // run time; the same arithmetic on every path.
        let (stats, bbox) = pulp::Arch::new().dispatch(PixelLoop {
            depth: frame.depth,
            filtered,
            smoothed,
            points,
            w,
            h,
            a,
            b,
            c,
            t,
            scale,
            range_m: (min_d, max_d),
            heights_m: (floor_m, robot_m, ceil_m),
            map_origin: (ox, oy),
            inv_res,
        });
        let total = stats.pixels;
        if stats.invalid_pixels as f64 > cfg.max_invalid_depth_fraction * total as f64 {
            return Err(MapError::InvalidDepth {
                invalid: stats.invalid_pixels,
                total,
                allowed: cfg.max_invalid_depth_fraction,
            });
        }
        Ok(Projection { camera_cell, bbox, stats })
    }

    /// Updates geometry and occupancy from one depth frame: floor points make their cells free,
    /// points between the floor margin and the robot's height are obstacle evidence, rays that
    /// reach the floor free the cells they pass over, points above the ceiling are dropped.
    /// On error the map is unchanged.
    pub fn integrate_depth(&mut self, frame: &DepthFrame<'_>) -> Result<GeometryStats, MapError> {
        let proj = self.project(frame)?;
        let mut stats = proj.stats;
        let Some((lo, hi)) = proj.bbox else {
            return Ok(stats);
        };
        let cam = proj.camera_cell;
        let lo = Cell { col: lo.col.min(cam.col), row: lo.row.min(cam.row) };
        let hi = Cell { col: hi.col.max(cam.col), row: hi.row.max(cam.row) };
        let win = window(lo, hi)?;

        let s = &mut self.scratch;
        let n = win.len();
        reset(&mut s.floor, n, 0);
        reset(&mut s.obstacle, n, 0);
        reset(&mut s.min_z, n, f32::INFINITY);
        reset(&mut s.max_z, n, f32::NEG_INFINITY);
        reset(&mut s.flags, n, 0);
        for p in &s.points {
            if p.class < FLOOR {
                continue;
            }
            let i = win.index(p.col, p.row);
            match p.class {
                FLOOR => s.floor[i] += 1,
                OBSTACLE => s.obstacle[i] += 1,
                _ => {}
            }
            s.min_z[i] = s.min_z[i].min(p.z_m);
            s.max_z[i] = s.max_z[i].max(p.z_m);
        }
        // Rays to the floor: trace once per distinct floor cell, from the camera's cell.
        let (c0, r0) = (cam.col - win.lo.col, cam.row - win.lo.row);
        for i in 0..n {
            if s.floor[i] == 0 {
                continue;
            }
            let end = win.cell(i);
            trace_line(c0, r0, end.col - win.lo.col, end.row - win.lo.row, |c, r| {
                s.flags[r as usize * win.width + c as usize] = 1;
            });
        }
        // Merge into the map.
        let before = self.records.len();
        for i in 0..n {
            let s = &self.scratch;
            let seen = s.min_z[i] <= s.max_z[i];
            if !seen && s.flags[i] == 0 {
                continue;
            }
            let (floor, obstacle, flag, min_z, max_z) =
                (s.floor[i], s.obstacle[i], s.flags[i], s.min_z[i], s.max_z[i]);
            let r = self.record_index_or_insert(win.cell(i)) as usize;
            let rec = &mut self.records[r];
            rec.floor_points = rec.floor_points.saturating_add(floor);
            rec.obstacle_points = rec.obstacle_points.saturating_add(obstacle);
            rec.free_passes = rec.free_passes.saturating_add(u32::from(flag));
            rec.min_z_m = rec.min_z_m.min(min_z);
            rec.max_z_m = rec.max_z_m.max(max_z);
            stats.cells_touched += 1;
        }
        stats.new_cells = self.records.len() - before;
        trace!(
            stamp_ns = frame.stamp.nanos,
            floor = stats.floor_points,
            obstacle = stats.obstacle_points,
            invalid = stats.invalid_pixels,
            cells = stats.cells_touched,
            new_cells = stats.new_cells,
            "depth integrated"
        );
        Ok(stats)
    }

    /// Fuses an encoder feature image into the cells its frame's depth pixels project to: each
    /// depth pixel takes the feature of the encoder pixel covering it, and each cell's running mean
    /// takes every such sample. `frame` is the depth frame (and pose) the encoder saw. Points that
    /// are invalid, out of range or above the ceiling carry no feature. On error the map is unchanged.
    pub fn fuse_features(
        &mut self,
        frame: &DepthFrame<'_>,
        features: &FeatureImage<'_>,
    ) -> Result<FeatureStats, MapError> {
        features.validate(self.arena.dim)?;
        let (dw, dh) = (frame.intrinsics.width as usize, frame.intrinsics.height as usize);
        let (fw, fh) = (features.width, features.height);
        // Same field of view: the aspect ratios must agree (to 5 %).
        let aspect_depth = dw as f64 / dh.max(1) as f64;
        let aspect_feat = fw as f64 / fh as f64;
        if (aspect_depth / aspect_feat - 1.0).abs() > 0.05 {
            return Err(MapError::FeatureMismatch(format!(
                "feature image {fw}x{fh} does not have the aspect of the depth image {dw}x{dh}"
            )));
        }
        let proj = self.project(frame)?;
        let Some((lo, hi)) = proj.bbox else {
            return Ok(FeatureStats::default());
        };
        let win = window(lo, hi)?;
        let dim = self.arena.dim;
        let s = &mut self.scratch;
        reset(&mut s.touched_of, win.len(), u32::MAX);
        s.touched_cells.clear();
        s.touched_counts.clear();
        s.pairs.clear();

        // Depth pixel u lies in encoder column floor((u + 0.5) w / W): the encoder pixel covering
        // the depth pixel's centre. Both maps are monotone, so each encoder pixel covers a range.
        let col_start = coverage_starts(dw, fw);
        let row_start = coverage_starts(dh, fh);
        let mut samples = 0usize;
        for ey in 0..fh {
            for ex in 0..fw {
                s.group.clear();
                for v in row_start[ey]..row_start[ey + 1] {
                    for u in col_start[ex]..col_start[ex + 1] {
                        let p = s.points[v * dw + u];
                        if p.class < FLOOR {
                            continue;
                        }
                        let wi = win.index(p.col, p.row);
                        let mut t = s.touched_of[wi];
                        if t == u32::MAX {
                            t = s.touched_cells.len() as u32;
                            s.touched_of[wi] = t;
                            s.touched_cells.push(Cell { col: p.col, row: p.row });
                            s.touched_counts.push(0);
                        }
                        match s.group.iter_mut().find(|g| g.0 == t) {
                            Some(g) => g.1 += 1,
                            None => s.group.push((t, 1)),
                        }
                    }
                }
                let e = (ey * fw + ex) as u32;
                for &(t, n) in &s.group {
                    s.pairs.push((e, t, n));
                    s.touched_counts[t as usize] += n;
                    samples += n as usize;
                }
            }
        }

        // Sum the samples per cell in f32, reading the CHW image once, in order: CB channel planes
        // at a time, walk the pairs (sorted by encoder pixel), gather each pair's CB values and
        // add them, times the pair's count, to its cell (the order of the old per-pair sums, so
        // the same f32 results). No branch on "same cell as the last pair": it mispredicts too
        // often to pay off. The accumulator is block-major (block, cell, CB lanes), so one block's
        // writes stay in a dense region instead of lines C x 4 bytes apart, which would all fall
        // into the same few L1 sets.
        let n_pixels = fw * fh;
        let touched = s.touched_cells.len();
        let blocks = dim.div_ceil(CB);
        reset(&mut s.acc, blocks * touched * CB, 0.0);
        let data = features.data;
        let pairs = &s.pairs;
        let full = dim / CB;
        for (b, acc) in s.acc.chunks_exact_mut(touched * CB).enumerate().take(full) {
            let ch0 = b * CB;
            let planes: [&[f32]; CB] =
                std::array::from_fn(|j| &data[(ch0 + j) * n_pixels..(ch0 + j + 1) * n_pixels]);
            for &(e, t, n) in pairs {
                let e = e as usize;
                let nf = n as f32;
                let col: [f32; CB] = std::array::from_fn(|j| planes[j][e]);
                let dst = &mut acc[t as usize * CB..t as usize * CB + CB];
                for (d, &x) in dst.iter_mut().zip(&col) {
                    *d += nf * x;
                }
            }
        }
        // The channels past the last full block (C not a multiple of CB) go to the last block's
        // first lanes, one plane at a time.
        if full < blocks {
            let acc = &mut s.acc[full * touched * CB..];
            for ch in full * CB..dim {
                let j = ch - full * CB;
                let plane = &data[ch * n_pixels..(ch + 1) * n_pixels];
                for &(e, t, n) in pairs {
                    acc[t as usize * CB + j] += n as f32 * plane[e as usize];
                }
            }
        }

        // Merge: one running-mean update per cell.
        let before = self.arena.len;
        let mut acc = std::mem::take(&mut self.scratch.acc);
        let mut mean = std::mem::take(&mut self.scratch.mean);
        let mut cell_sum = std::mem::take(&mut self.scratch.cell_sum);
        reset(&mut mean, dim, 0.0);
        reset(&mut cell_sum, blocks * CB, 0.0);
        let cells = std::mem::take(&mut self.scratch.touched_cells);
        let counts = std::mem::take(&mut self.scratch.touched_counts);
        for (t, (&cell, &n)) in cells.iter().zip(&counts).enumerate() {
            for (b, dst) in cell_sum.chunks_exact_mut(CB).enumerate() {
                let src = (b * touched + t) * CB;
                dst.copy_from_slice(&acc[src..src + CB]);
            }
            let r = self.record_index_or_insert(cell);
            self.add_feature_sum(r, &cell_sum[..dim], n, &mut mean);
        }
        let stats =
            FeatureStats { samples, cells_updated: cells.len(), new_feature_cells: self.arena.len - before };
        acc.clear();
        self.scratch.acc = acc;
        self.scratch.mean = mean;
        self.scratch.cell_sum = cell_sum;
        self.scratch.touched_cells = cells;
        self.scratch.touched_counts = counts;
        trace!(stamp_ns = frame.stamp.nanos, samples, cells = stats.cells_updated, "features fused");
        Ok(stats)
    }
}

/// `starts[i]..starts[i + 1]` are the source pixels (of `src` in all) whose centre lies in
/// destination pixel `i` (of `dst`); `starts` has `dst + 1` entries.
fn coverage_starts(src: usize, dst: usize) -> Vec<usize> {
    let mut starts = vec![src; dst + 1];
    let mut next = 0usize;
    for s in 0..src {
        let d = (((s as f64 + 0.5) * dst as f64 / src as f64).floor() as usize).min(dst - 1);
        while next <= d {
            starts[next] = s;
            next += 1;
        }
    }
    // Destination pixels no source centre falls in get an empty range.
    for item in starts.iter_mut().skip(next) {
        *item = src;
    }
    starts
}

/// The depth image in metres, invalid values (0, NaN, negative) as NaN.
fn depth_in_metres(depth: &DepthImage<'_>, scale: f64, out: &mut Vec<f32>) {
    out.clear();
    match depth {
        DepthImage::U16(d) => {
            out.extend(d.iter().map(|&raw| if raw == 0 { f32::NAN } else { (f64::from(raw) * scale) as f32 }))
        }
        DepthImage::F32M(d) => {
            out.extend(d.iter().map(|&z| if z.is_finite() && z > 0.0 { z } else { f32::NAN }))
        }
    }
}

/// One pass (along rows or columns) of the edge-preserving mean: each valid pixel becomes the
/// mean of the valid pixels within `radius` whose depth is within `jump` (a fraction) of its own.
/// The window is shrunk symmetrically at the image border so a sloped surface (the floor) keeps
/// its mean unbiased. Invalid pixels stay NaN.
fn smooth_depth(src: &[f32], w: usize, h: usize, radius: usize, jump: f32, rows: bool, out: &mut Vec<f32>) {
    reset(out, w * h, f32::NAN);
    let (len, lines) = if rows { (w, h) } else { (h, w) };
    let (step, line_step) = if rows { (1, w) } else { (w, 1) };
    for line in 0..lines {
        let base = line * line_step;
        for k in 0..len {
            let i = base + k * step;
            let z = src[i];
            // Invalid depth (0, negative or NaN) stays invalid.
            if z.is_nan() || z <= 0.0 {
                continue;
            }
            let r = radius.min(k).min(len - 1 - k);
            let tol = jump * z;
            let (mut sum, mut n) = (0.0f32, 0u32);
            for j in k - r..=k + r {
                let zn = src[base + j * step];
                // NaN fails the comparison, so invalid neighbours are skipped too.
                if (zn - z).abs() <= tol {
                    sum += zn;
                    n += 1;
                }
            }
            out[i] = sum / n as f32;
        }
    }
}

/// `x.floor() as i32` without the libm call (x86-64's baseline has no SSE4.1 rounding): truncate,
/// then step down when truncation went up; the same saturation and NaN -> 0 as the cast.
#[inline(always)]
fn floor_i32(x: f64) -> i32 {
    let t = x as i32;
    if f64::from(t) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

fn window(lo: Cell, hi: Cell) -> Result<Window, MapError> {
    let width = i64::from(hi.col) - i64::from(lo.col) + 1;
    let height = i64::from(hi.row) - i64::from(lo.row) + 1;
    let cells = (width as u64).saturating_mul(height as u64);
    if cells > MAX_WINDOW_CELLS {
        return Err(MapError::FrameTooLarge { cells, limit: MAX_WINDOW_CELLS });
    }
    Ok(Window { lo, width: width as usize, height: height as usize })
}

fn reset<T: Copy>(v: &mut Vec<T>, n: usize, value: T) {
    v.clear();
    v.resize(n, value);
}

/// Visits the cells of the digital straight line from (c0, r0) to (c1, r1), both included
/// (Bresenham's all-octant form).
fn trace_line(c0: i32, r0: i32, c1: i32, r1: i32, mut visit: impl FnMut(i32, i32)) {
    let dc = (c1 - c0).abs();
    let dr = -(r1 - r0).abs();
    let sc = if c0 < c1 { 1 } else { -1 };
    let sr = if r0 < r1 { 1 } else { -1 };
    let (mut c, mut r, mut err) = (c0, r0, dc + dr);
    loop {
        visit(c, r);
        if c == c1 && r == r1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dr {
            err += dr;
            c += sc;
        }
        if e2 <= dc {
            err += dc;
            r += sr;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_partitions_the_source() {
        for (src, dst) in [(640, 320), (640, 160), (480, 120), (640, 520), (10, 10), (3, 7)] {
            let starts = coverage_starts(src, dst);
            assert_eq!(starts.len(), dst + 1);
            assert_eq!(starts[dst], src);
            for i in 0..dst {
                assert!(starts[i] <= starts[i + 1]);
                for s in starts[i]..starts[i + 1] {
                    let d = ((s as f64 + 0.5) * dst as f64 / src as f64).floor() as usize;
                    assert_eq!(d.min(dst - 1), i, "src {s} of {src} -> dst {i} of {dst}");
                }
            }
        }
        assert_eq!(coverage_starts(640, 320)[1], 2);
    }

    #[test]
    fn floor_i32_is_floor_then_cast() {
        let values = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999,
            -2.999,
            1e-300,
            -1e-300,
            3e9,
            -3e9,
            2147483647.5,
            -2147483648.5,
            -2147483647.5,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for x in values {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
    }

    proptest::proptest! {
        #[test]
        fn floor_i32_matches_on_any_value(x in proptest::num::f64::ANY, y in -1e6f64..1e6) {
            proptest::prop_assert_eq!(floor_i32(x), x.floor() as i32);
            proptest::prop_assert_eq!(floor_i32(y), y.floor() as i32);
        }
    }

    fn smooth(src: &[f32], w: usize, h: usize, radius: usize) -> Vec<f32> {
        let (mut tmp, mut out) = (Vec::new(), Vec::new());
        smooth_depth(src, w, h, radius, 0.05, true, &mut tmp);
        smooth_depth(&tmp, w, h, radius, 0.05, false, &mut out);
        out
    }

    #[test]
    fn smoothing_keeps_ramps_and_edges_and_reduces_noise() {
        let (w, h) = (40, 30);
        // A sloped plane stays where it is, border pixels included (symmetric windows).
        let ramp: Vec<f32> =
            (0..w * h).map(|i| 2.0 + 0.001 * (i % w) as f32 + 0.002 * (i / w) as f32).collect();
        for (a, b) in smooth(&ramp, w, h, 4).iter().zip(&ramp) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
        // A step from 1 m to 3 m stays a step; invalid pixels stay invalid.
        let mut step: Vec<f32> = (0..w * h).map(|i| if i % w < 20 { 1.0 } else { 3.0 }).collect();
        step[5 * w + 5] = f32::NAN;
        let out = smooth(&step, w, h, 4);
        assert!(out[5 * w + 5].is_nan());
        for (i, (a, b)) in out.iter().zip(&step).enumerate() {
            if i != 5 * w + 5 {
                assert_eq!(a, b, "pixel {i}");
            }
        }
        // Independent noise on a flat wall: the spread falls by about the window's (2r + 1).
        let mut x = 12345u32;
        let mut noise = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x as f32 / u32::MAX as f32 - 0.5) * 0.04
        };
        let noisy: Vec<f32> = (0..w * h).map(|_| 3.0 + noise()).collect();
        let spread = |v: &[f32]| {
            let inner: Vec<f32> = (0..w * h)
                .filter(|i| (4..w - 4).contains(&(i % w)) && (4..h - 4).contains(&(i / w)))
                .map(|i| v[i])
                .collect();
            let m = inner.iter().sum::<f32>() / inner.len() as f32;
            (inner.iter().map(|z| (z - m) * (z - m)).sum::<f32>() / inner.len() as f32).sqrt()
        };
        let (before, after) = (spread(&noisy), spread(&smooth(&noisy, w, h, 4)));
        assert!(after < before / 6.0, "noise {before} -> {after}");
    }

    #[test]
    fn line_visits_both_ends_and_is_connected() {
        for (c1, r1) in [(5, 2), (-3, 7), (0, -4), (6, 6), (0, 0)] {
            let mut cells = Vec::new();
            trace_line(0, 0, c1, r1, |c, r| cells.push((c, r)));
            assert_eq!(cells.first(), Some(&(0, 0)));
            assert_eq!(cells.last(), Some(&(c1, r1)));
            assert_eq!(cells.len() as i32, (c1.abs()).max(r1.abs()) + 1);
            for w in cells.windows(2) {
                assert!((w[0].0 - w[1].0).abs() <= 1 && (w[0].1 - w[1].1).abs() <= 1);
            }
        }
    }
}
