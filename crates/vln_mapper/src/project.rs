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
use vln_core::{Cell, FeatureGrid};

use crate::frame::{DepthFrame, DepthImage, FeatureImage};
use crate::fuse_kernel::{sum_pairs, CellSums, Pair};
use crate::map::VlMap;
use crate::simd::SimdLevel;
use crate::MapError;

/// Most cells one frame's window may span (a 3.5 m frame spans ~30,000).
const MAX_WINDOW_CELLS: u64 = 1 << 24;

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
    pairs: Vec<Pair>,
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

impl PixelLoop<'_> {
    /// Pixel `idx`'s depth in metres (NaN when invalid).
    #[inline(always)]
    fn depth_m(&self, idx: usize) -> f64 {
        match self.depth {
            _ if self.filtered => f64::from(self.smoothed[idx]),
            DepthImage::U16(d) => {
                let raw = d[idx];
                if raw == 0 {
                    f64::NAN
                } else {
                    f64::from(raw) * self.scale
                }
            }
            DepthImage::F32M(d) => f64::from(d[idx]),
        }
    }

    /// One pixel of depth `z` on the ray `dir` into `rec`: its class, and for kept points the
    /// cell and height; counts into `stats`, kept cells into `bbox` (lo_c, lo_r, hi_c, hi_r).
    #[inline(always)]
    fn pixel(
        &self,
        z: f64,
        dir: Vector3<f64>,
        rec: &mut PointRec,
        stats: &mut GeometryStats,
        bbox: &mut [i32; 4],
    ) {
        let (min_d, max_d) = self.range_m;
        let (floor_m, robot_m, ceil_m) = self.heights_m;
        let (ox, oy) = self.map_origin;
        let t = self.t;
        if !(z.is_finite() && z > 0.0) {
            rec.class = INVALID;
            stats.invalid_pixels += 1;
            return;
        }
        if z < min_d || z > max_d {
            rec.class = OUT_OF_RANGE;
            stats.out_of_range += 1;
            return;
        }
        let pz = t.z + z * dir.z;
        if pz > ceil_m {
            rec.class = ABOVE_CEILING;
            stats.above_ceiling += 1;
            return;
        }
        let px = t.x + z * dir.x;
        let py = t.y + z * dir.y;
        let col = floor_i32((ox + px) * self.inv_res);
        let row = floor_i32((oy - py) * self.inv_res);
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
        bbox[0] = bbox[0].min(col);
        bbox[1] = bbox[1].min(row);
        bbox[2] = bbox[2].max(col);
        bbox[3] = bbox[3].max(row);
    }

    /// The whole frame on the `level` path: 8 pixels at a time on AVX-512, 4 on AVX2, else one at
    /// a time; the same results on each.
    fn run(self, level: SimdLevel) -> (GeometryStats, Option<(Cell, Cell)>) {
        #[cfg(target_arch = "x86_64")]
        match level {
            SimdLevel::Avx512 => {
                if let Some(simd) = pulp::x86::V4::try_new() {
                    return simd.vectorize(PixelLoopV4 { simd, pixels: self });
                }
            }
            SimdLevel::Avx2 => {
                if let Some(simd) = pulp::x86::V3::try_new() {
                    return simd.vectorize(PixelLoopV3 { simd, pixels: self });
                }
            }
            SimdLevel::Portable => {}
        }
        let _ = level;
        self.run_scalar()
    }

    /// The whole frame, one pixel at a time.
    #[inline(always)]
    fn run_scalar(mut self) -> (GeometryStats, Option<(Cell, Cell)>) {
        let (w, h) = (self.w, self.h);
        let mut stats = GeometryStats { pixels: w * h, ..GeometryStats::default() };
        let mut bbox = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
        let points = std::mem::take(&mut self.points);
        for v in 0..h {
            let row_dir = self.a + self.c * v as f64;
            for u in 0..w {
                let idx = v * w + u;
                let z = self.depth_m(idx);
                let dir = row_dir + self.b * u as f64;
                self.pixel(z, dir, &mut points[idx], &mut stats, &mut bbox);
            }
        }
        (stats, bbox_cells(bbox))
    }
}

/// `floor_i32` on 8 lanes, as f64: floor, NaN to 0, saturate to [`lo`, `hi`] (i32's range).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn floor8(
    simd: pulp::x86::V4,
    lo: std::arch::x86_64::__m512d,
    hi: std::arch::x86_64::__m512d,
    x: std::arch::x86_64::__m512d,
) -> std::arch::x86_64::__m512d {
    use std::arch::x86_64::_CMP_ORD_Q;
    let f = simd.avx512f;
    let fl = f._mm512_roundscale_pd::<0x09>(x);
    let fl = f._mm512_maskz_mov_pd(f._mm512_cmp_pd_mask::<_CMP_ORD_Q>(x, x), fl);
    f._mm512_min_pd(f._mm512_max_pd(fl, lo), hi)
}

/// The (lo, hi) cells of a bbox accumulator, `None` when nothing was kept.
fn bbox_cells(b: [i32; 4]) -> Option<(Cell, Cell)> {
    (b[0] <= b[2]).then_some((Cell { col: b[0], row: b[1] }, Cell { col: b[2], row: b[3] }))
}

/// The classes of a SIMD pixel loop's lanes as bit masks (bit i: lane i).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct LaneClasses {
    valid: u8,
    in_range: u8,
    above: u8,
    floor: u8,
    obst: u8,
}

/// The per-class counts of a SIMD pixel loop, and the lanes' cell bounds once cast.
#[cfg(target_arch = "x86_64")]
#[derive(Default)]
struct LaneTally {
    invalid: u32,
    range: u32,
    above: u32,
    floor: u32,
    obst: u32,
    high: u32,
}

#[cfg(target_arch = "x86_64")]
impl LaneTally {
    /// Counts the `N` lanes of `m`.
    #[inline(always)]
    fn add<const N: usize>(&mut self, m: LaneClasses) {
        let lanes = ((1u16 << N) - 1) as u8;
        let keep = m.in_range & !m.above;
        self.invalid += (!m.valid & lanes).count_ones();
        self.range += (m.valid & !m.in_range).count_ones();
        self.above += m.above.count_ones();
        self.floor += m.floor.count_ones();
        self.obst += m.obst.count_ones();
        self.high += (keep & !m.floor & !m.obst).count_ones();
    }

    /// Adds the counts to `stats` and the lanes' bounds (integers in i32's range, or the initial
    /// extremes: exact casts) to `bbox`; returns the frame's bounds.
    #[inline(always)]
    fn finish<const N: usize>(
        self,
        mut stats: GeometryStats,
        mut bbox: [i32; 4],
        [lo_c, lo_r, hi_c, hi_r]: [[f64; N]; 4],
    ) -> (GeometryStats, Option<(Cell, Cell)>) {
        for (((&lc, &lr), &hc), &hr) in lo_c.iter().zip(&lo_r).zip(&hi_c).zip(&hi_r) {
            bbox[0] = bbox[0].min(lc as i32);
            bbox[1] = bbox[1].min(lr as i32);
            bbox[2] = bbox[2].max(hc as i32);
            bbox[3] = bbox[3].max(hr as i32);
        }
        stats.invalid_pixels += self.invalid as usize;
        stats.out_of_range += self.range as usize;
        stats.above_ceiling += self.above as usize;
        stats.floor_points += self.floor as usize;
        stats.obstacle_points += self.obst as usize;
        stats.high_points += self.high as usize;
        (stats, bbox_cells(bbox))
    }
}

/// The `N` lanes' point records: class by the scalar loop's precedence, cell and height.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn write_lanes<const N: usize>(
    points: &mut [PointRec],
    m: LaneClasses,
    cols: [i32; N],
    rows: [i32; N],
    zf: [f32; N],
) {
    for (i, rec) in points.iter_mut().enumerate().take(N) {
        let bit = 1u8 << i;
        let class = if m.valid & bit == 0 {
            INVALID
        } else if m.in_range & bit == 0 {
            OUT_OF_RANGE
        } else if m.above & bit != 0 {
            ABOVE_CEILING
        } else if m.floor & bit != 0 {
            FLOOR
        } else if m.obst & bit != 0 {
            OBSTACLE
        } else {
            HIGH
        };
        *rec = PointRec { col: cols[i], row: rows[i], z_m: zf[i], class };
    }
}

/// [`PixelLoop`] on AVX2: [`PixelLoopV4`] with 4 f64 lanes, comparisons as lane masks.
#[cfg(target_arch = "x86_64")]
struct PixelLoopV3<'a> {
    simd: pulp::x86::V3,
    pixels: PixelLoop<'a>,
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for PixelLoopV3<'_> {
    type Output = (GeometryStats, Option<(Cell, Cell)>);

    #[inline(always)]
    fn call(self) -> Self::Output {
        use std::arch::x86_64::{__m256d, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _CMP_ORD_Q};
        const N: usize = 4;
        let Self { simd, mut pixels } = self;
        let f = simd.avx;
        let (w, h) = (pixels.w, pixels.h);
        let (min_d, max_d) = pixels.range_m;
        let (floor_m, robot_m, ceil_m) = pixels.heights_m;
        let (ox, oy) = pixels.map_origin;
        let (b, t) = (pixels.b, pixels.t);
        let splat = |x: f64| -> __m256d { pulp::cast([x; N]) };
        let (v_min_d, v_max_d, v_floor, v_robot, v_ceil) =
            (splat(min_d), splat(max_d), splat(floor_m), splat(robot_m), splat(ceil_m));
        let (v_zero, v_inf) = (splat(0.0), splat(f64::INFINITY));
        let (v_ox, v_oy, v_inv) = (splat(ox), splat(oy), splat(pixels.inv_res));
        let (v_tx, v_ty, v_tz) = (splat(t.x), splat(t.y), splat(t.z));
        let (v_bx, v_by, v_bz) = (splat(b.x), splat(b.y), splat(b.z));
        let (v_lo, v_hi) = (splat(f64::from(i32::MIN)), splat(f64::from(i32::MAX)));
        // floor_i32 on 4 lanes, as f64: floor, NaN to 0, saturate to i32's range.
        let floor4 = |x: __m256d| -> __m256d {
            let fl = f._mm256_and_pd(f._mm256_round_pd::<0x09>(x), f._mm256_cmp_pd::<_CMP_ORD_Q>(x, x));
            f._mm256_min_pd(f._mm256_max_pd(fl, v_lo), v_hi)
        };
        let bits = |m: __m256d| f._mm256_movemask_pd(m) as u8;
        let mut stats = GeometryStats { pixels: w * h, ..GeometryStats::default() };
        let mut bbox = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
        let (mut lo_c, mut lo_r, mut hi_c, mut hi_r) = (v_hi, v_hi, v_lo, v_lo);
        let mut tally = LaneTally::default();
        let points = std::mem::take(&mut pixels.points);
        let lane: [f64; N] = std::array::from_fn(|i| i as f64);
        for v in 0..h {
            let row_dir = pixels.a + pixels.c * v as f64;
            let (v_rx, v_ry, v_rz) = (splat(row_dir.x), splat(row_dir.y), splat(row_dir.z));
            let mut u = 0;
            while u + N <= w {
                let idx = v * w + u;
                let mut zs = [0.0f64; N];
                for (i, z) in zs.iter_mut().enumerate() {
                    *z = pixels.depth_m(idx + i);
                }
                let z: __m256d = pulp::cast(zs);
                let mut us = lane;
                for x in &mut us {
                    *x += u as f64;
                }
                let uv: __m256d = pulp::cast(us);
                let dx = f._mm256_add_pd(v_rx, f._mm256_mul_pd(v_bx, uv));
                let dy = f._mm256_add_pd(v_ry, f._mm256_mul_pd(v_by, uv));
                let dz = f._mm256_add_pd(v_rz, f._mm256_mul_pd(v_bz, uv));
                let valid = bits(f._mm256_cmp_pd::<_CMP_GT_OQ>(z, v_zero))
                    & bits(f._mm256_cmp_pd::<_CMP_LT_OQ>(z, v_inf));
                let in_range = valid
                    & !bits(f._mm256_cmp_pd::<_CMP_LT_OQ>(z, v_min_d))
                    & !bits(f._mm256_cmp_pd::<_CMP_GT_OQ>(z, v_max_d));
                let pz = f._mm256_add_pd(v_tz, f._mm256_mul_pd(z, dz));
                let above = in_range & bits(f._mm256_cmp_pd::<_CMP_GT_OQ>(pz, v_ceil));
                let keep = in_range & !above;
                let px = f._mm256_add_pd(v_tx, f._mm256_mul_pd(z, dx));
                let py = f._mm256_add_pd(v_ty, f._mm256_mul_pd(z, dy));
                let colf = floor4(f._mm256_mul_pd(f._mm256_add_pd(v_ox, px), v_inv));
                let rowf = floor4(f._mm256_mul_pd(f._mm256_sub_pd(v_oy, py), v_inv));
                let floor = keep & bits(f._mm256_cmp_pd::<_CMP_LE_OQ>(pz, v_floor));
                let obst = keep & !floor & bits(f._mm256_cmp_pd::<_CMP_LE_OQ>(pz, v_robot));
                // The kept lanes as a vector mask (bit i of `keep` to lane i).
                let keep_lanes: __m256d =
                    pulp::cast(std::array::from_fn::<i64, N, _>(
                        |i| if keep & (1 << i) != 0 { -1 } else { 0 },
                    ));
                lo_c = f._mm256_blendv_pd(lo_c, f._mm256_min_pd(lo_c, colf), keep_lanes);
                lo_r = f._mm256_blendv_pd(lo_r, f._mm256_min_pd(lo_r, rowf), keep_lanes);
                hi_c = f._mm256_blendv_pd(hi_c, f._mm256_max_pd(hi_c, colf), keep_lanes);
                hi_r = f._mm256_blendv_pd(hi_r, f._mm256_max_pd(hi_r, rowf), keep_lanes);
                let classes = LaneClasses { valid, in_range, above, floor, obst };
                tally.add::<N>(classes);
                let cols: [i32; N] = pulp::cast(f._mm256_cvttpd_epi32(colf));
                let rows: [i32; N] = pulp::cast(f._mm256_cvttpd_epi32(rowf));
                let zf: [f32; N] = pulp::cast(f._mm256_cvtpd_ps(pz));
                write_lanes(&mut points[idx..idx + N], classes, cols, rows, zf);
                u += N;
            }
            for u in u..w {
                let idx = v * w + u;
                let z = pixels.depth_m(idx);
                let dir = row_dir + b * u as f64;
                pixels.pixel(z, dir, &mut points[idx], &mut stats, &mut bbox);
            }
        }
        tally.finish(stats, bbox, [lo_c, lo_r, hi_c, hi_r].map(pulp::cast::<_, [f64; N]>))
    }
}

/// [`PixelLoop`] on AVX-512: 8 pixels at a time in f64 lanes, the scalar arithmetic operation by
/// operation (no fused multiply-adds), so the same classes, cells and heights.
#[cfg(target_arch = "x86_64")]
struct PixelLoopV4<'a> {
    simd: pulp::x86::V4,
    pixels: PixelLoop<'a>,
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for PixelLoopV4<'_> {
    type Output = (GeometryStats, Option<(Cell, Cell)>);

    #[inline(always)]
    fn call(self) -> Self::Output {
        use std::arch::x86_64::{_CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ};
        const N: usize = 8;
        let Self { simd, mut pixels } = self;
        let f = simd.avx512f;
        let (w, h) = (pixels.w, pixels.h);
        let (min_d, max_d) = pixels.range_m;
        let (floor_m, robot_m, ceil_m) = pixels.heights_m;
        let (ox, oy) = pixels.map_origin;
        let (b, t) = (pixels.b, pixels.t);
        let splat = |x: f64| -> std::arch::x86_64::__m512d { pulp::cast([x; N]) };
        let (v_min_d, v_max_d, v_floor, v_robot, v_ceil) =
            (splat(min_d), splat(max_d), splat(floor_m), splat(robot_m), splat(ceil_m));
        let (v_zero, v_inf) = (splat(0.0), splat(f64::INFINITY));
        let (v_ox, v_oy, v_inv) = (splat(ox), splat(oy), splat(pixels.inv_res));
        let (v_tx, v_ty, v_tz) = (splat(t.x), splat(t.y), splat(t.z));
        let (v_bx, v_by, v_bz) = (splat(b.x), splat(b.y), splat(b.z));
        let (v_lo, v_hi) = (splat(f64::from(i32::MIN)), splat(f64::from(i32::MAX)));
        let mut stats = GeometryStats { pixels: w * h, ..GeometryStats::default() };
        let mut bbox = [i32::MAX, i32::MAX, i32::MIN, i32::MIN];
        let (mut lo_c, mut lo_r, mut hi_c, mut hi_r) = (v_hi, v_hi, v_lo, v_lo);
        let mut tally = LaneTally::default();
        let points = std::mem::take(&mut pixels.points);
        let lane: [f64; N] = std::array::from_fn(|i| i as f64);
        for v in 0..h {
            let row_dir = pixels.a + pixels.c * v as f64;
            let (v_rx, v_ry, v_rz) = (splat(row_dir.x), splat(row_dir.y), splat(row_dir.z));
            let mut u = 0;
            while u + N <= w {
                let idx = v * w + u;
                let mut zs = [0.0f64; N];
                for (i, z) in zs.iter_mut().enumerate() {
                    *z = pixels.depth_m(idx + i);
                }
                let z = pulp::cast(zs);
                let mut us = lane;
                for x in &mut us {
                    *x += u as f64;
                }
                let uv = pulp::cast(us);
                // dir = row_dir + b * u, then p = t + z * dir, per component as in `pixel`.
                let dx = f._mm512_add_pd(v_rx, f._mm512_mul_pd(v_bx, uv));
                let dy = f._mm512_add_pd(v_ry, f._mm512_mul_pd(v_by, uv));
                let dz = f._mm512_add_pd(v_rz, f._mm512_mul_pd(v_bz, uv));
                let valid = f._mm512_cmp_pd_mask::<_CMP_GT_OQ>(z, v_zero)
                    & f._mm512_cmp_pd_mask::<_CMP_LT_OQ>(z, v_inf);
                let in_range = valid
                    & !f._mm512_cmp_pd_mask::<_CMP_LT_OQ>(z, v_min_d)
                    & !f._mm512_cmp_pd_mask::<_CMP_GT_OQ>(z, v_max_d);
                let pz = f._mm512_add_pd(v_tz, f._mm512_mul_pd(z, dz));
                let above = in_range & f._mm512_cmp_pd_mask::<_CMP_GT_OQ>(pz, v_ceil);
                let keep = in_range & !above;
                let px = f._mm512_add_pd(v_tx, f._mm512_mul_pd(z, dx));
                let py = f._mm512_add_pd(v_ty, f._mm512_mul_pd(z, dy));
                let colf = floor8(simd, v_lo, v_hi, f._mm512_mul_pd(f._mm512_add_pd(v_ox, px), v_inv));
                let rowf = floor8(simd, v_lo, v_hi, f._mm512_mul_pd(f._mm512_sub_pd(v_oy, py), v_inv));
                let floor = keep & f._mm512_cmp_pd_mask::<_CMP_LE_OQ>(pz, v_floor);
                let obst = keep & !floor & f._mm512_cmp_pd_mask::<_CMP_LE_OQ>(pz, v_robot);
                lo_c = f._mm512_mask_min_pd(lo_c, keep, lo_c, colf);
                lo_r = f._mm512_mask_min_pd(lo_r, keep, lo_r, rowf);
                hi_c = f._mm512_mask_max_pd(hi_c, keep, hi_c, colf);
                hi_r = f._mm512_mask_max_pd(hi_r, keep, hi_r, rowf);
                let classes = LaneClasses { valid, in_range, above, floor, obst };
                tally.add::<N>(classes);
                let cols: [i32; N] = pulp::cast(f._mm512_cvttpd_epi32(colf));
                let rows: [i32; N] = pulp::cast(f._mm512_cvttpd_epi32(rowf));
                let zf: [f32; N] = pulp::cast(f._mm512_cvtpd_ps(pz));
                write_lanes(&mut points[idx..idx + N], classes, cols, rows, zf);
                u += N;
            }
            for u in u..w {
                let idx = v * w + u;
                let z = pixels.depth_m(idx);
                let dir = row_dir + b * u as f64;
                pixels.pixel(z, dir, &mut points[idx], &mut stats, &mut bbox);
            }
        }
        tally.finish(stats, bbox, [lo_c, lo_r, hi_c, hi_r].map(pulp::cast::<_, [f64; N]>))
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
        let filtered = radius > 0 || cfg.drop_depth_edges;
        if filtered {
            let s = &mut self.scratch;
            depth_in_metres(&frame.depth, scale, &mut s.depth_m);
            let jump = cfg.depth_filter_jump_fraction as f32;
            if cfg.drop_depth_edges {
                drop_depth_edges(&s.depth_m, w, h, jump, &mut s.depth_tmp);
                std::mem::swap(&mut s.depth_m, &mut s.depth_tmp);
            }
            if radius > 0 {
                smooth_depth(&s.depth_m, w, h, radius, jump, true, &mut s.depth_tmp);
                smooth_depth(&s.depth_tmp, w, h, radius, jump, false, &mut s.depth_m);
            }
        }
        let smoothed = &self.scratch.depth_m;
        let points = &mut self.scratch.points;
        // Every pixel's class is written below, and nothing reads the other fields of a point
        // whose class is below FLOOR: no need to clear 16 bytes x pixels each frame.
        if points.len() != w * h {
            points.clear();
            points.resize(w * h, PointRec::default());
        }
        let pixels = PixelLoop {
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
        };
        let (stats, bbox) = pixels.run(SimdLevel::active());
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
        self.check_growth(lo, hi)?;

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
        let grid = match features.grid {
            Some(grid) => grid,
            None => {
                // Stretched over the frame: the aspect ratios must agree (to 5 %).
                let aspect_depth = dw as f64 / dh.max(1) as f64;
                let aspect_feat = fw as f64 / fh as f64;
                if (aspect_depth / aspect_feat - 1.0).abs() > 0.05 {
                    return Err(MapError::FeatureMismatch(format!(
                        "feature image {fw}x{fh} does not have the aspect of the depth image {dw}x{dh} \
                         (and says nothing of where it lies over it)"
                    )));
                }
                FeatureGrid::stretch(dw, dh, fw, fh)
            }
        };
        let proj = self.project(frame)?;
        let Some((lo, hi)) = proj.bbox else {
            return Ok(FeatureStats::default());
        };
        let win = window(lo, hi)?;
        self.check_growth(lo, hi)?;
        let dim = self.arena.dim;
        let s = &mut self.scratch;
        reset(&mut s.touched_of, win.len(), u32::MAX);
        s.touched_cells.clear();
        s.touched_counts.clear();
        s.pairs.clear();

        // Depth pixel u takes the encoder pixel its centre falls in (the grid's placement). The
        // placement is monotone, so each encoder pixel covers a range; padding covers none.
        let col_start = grid.coverage(0, dw, fw);
        let row_start = grid.coverage(1, dh, fh);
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

        // Sum the samples per cell in f32, reading the CHW image once (AVX-512 when the CPU has
        // it; the same bits either way).
        let n_pixels = fw * fh;
        let touched = s.touched_cells.len();
        let lanes =
            sum_pairs(features.data, n_pixels, dim, &s.pairs, touched, &mut s.acc, SimdLevel::active());

        // Merge: one running-mean update per cell.
        let before = self.arena.len;
        let mut acc = std::mem::take(&mut self.scratch.acc);
        let mut mean = std::mem::take(&mut self.scratch.mean);
        let mut cell_sum = std::mem::take(&mut self.scratch.cell_sum);
        reset(&mut mean, dim, 0.0);
        reset(&mut cell_sum, dim, 0.0);
        let cells = std::mem::take(&mut self.scratch.touched_cells);
        let counts = std::mem::take(&mut self.scratch.touched_counts);
        let sums = CellSums { lanes, cells: touched, acc: &acc };
        for (t, (&cell, &n)) in cells.iter().zip(&counts).enumerate() {
            sums.copy_cell(t, &mut cell_sum);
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

/// `src` with every pixel at a depth edge made invalid: a pixel whose 4-neighbour is valid and
/// nearer or farther by more than `jump` times its depth. A stereo camera's pixels there are often
/// neither surface ("flying pixels": a depth between the two, from a matching window that
/// straddles the edge); projected, they stand on the ray between an object and what is behind it,
/// and over a few views they draw lines of false obstacles across free floor. Losing the one-pixel
/// rim of each silhouette costs nothing a map needs.
fn drop_depth_edges(src: &[f32], w: usize, h: usize, jump: f32, out: &mut Vec<f32>) {
    out.clear();
    out.extend_from_slice(src);
    // Bitwise `&` and `|`, no early exit, so that the row loop vectorises.
    let at_edge = |z: f32, zn: f32| zn.is_finite() & (zn > 0.0) & ((zn - z).abs() > jump * z);
    // A neighbour off the image is no edge: the same test against NaN.
    let off = vec![f32::NAN; w + 2];
    let mut padded = vec![f32::NAN; w + 2];
    for row in 0..h {
        let line = &src[row * w..(row + 1) * w];
        let above = if row > 0 { &src[(row - 1) * w..row * w] } else { &off[..w] };
        let below = if row + 1 < h { &src[(row + 1) * w..(row + 2) * w] } else { &off[..w] };
        // The row with a NaN either side: its left and right neighbours as two shifted slices.
        padded[1..=w].copy_from_slice(line);
        let (left, right) = (&padded[..w], &padded[2..]);
        let dst = &mut out[row * w..(row + 1) * w];
        for (col, d) in dst.iter_mut().enumerate() {
            let z = line[col];
            let edge = at_edge(z, left[col])
                | at_edge(z, right[col])
                | at_edge(z, above[col])
                | at_edge(z, below[col]);
            // An invalid pixel's own test is discarded.
            if edge & z.is_finite() & (z > 0.0) {
                *d = f32::NAN;
            }
        }
    }
}

/// One pass (along rows or columns) of the edge-preserving mean: each valid pixel becomes the
/// mean of the valid pixels within `radius` whose depth is within `jump` (a fraction) of its own.
/// The window is shrunk symmetrically at the image border so a sloped surface (the floor) keeps
/// its mean unbiased. Invalid pixels stay NaN.
///
/// Both passes walk the image row by row and sum each pixel's window in the same order (nearest
/// index first), so they vectorise over a row and give the same bits as a pixel-by-pixel loop.
fn smooth_depth(src: &[f32], w: usize, h: usize, radius: usize, jump: f32, rows: bool, out: &mut Vec<f32>) {
    reset(out, w * h, f32::NAN);
    let (mut sum, mut n) = (vec![0.0f32; w], vec![0u32; w]);
    for y in 0..h {
        let line = &src[y * w..(y + 1) * w];
        sum.fill(0.0);
        n.fill(0);
        if rows {
            // Border pixels, whose window shrinks: one at a time.
            for k in (0..w).filter(|&k| k < radius || k + radius >= w) {
                let r = radius.min(k).min(w - 1 - k);
                let z = line[k];
                for &zn in &line[k - r..=k + r] {
                    add_if_near(z, zn, jump, &mut sum[k], &mut n[k]);
                }
            }
            // Interior pixels: the window's o-th pixel for all of them at once.
            if w > 2 * radius {
                let (lo, hi) = (radius, w - radius);
                for o in 0..=2 * radius {
                    let shifted = &line[o..o + hi - lo];
                    for ((&z, &zn), (s, c)) in
                        line[lo..hi].iter().zip(shifted).zip(sum[lo..hi].iter_mut().zip(&mut n[lo..hi]))
                    {
                        add_if_near(z, zn, jump, s, c);
                    }
                }
            }
        } else {
            let r = radius.min(y).min(h - 1 - y);
            for j in y - r..=y + r {
                let other = &src[j * w..(j + 1) * w];
                for ((&z, &zn), (s, c)) in line.iter().zip(other).zip(sum.iter_mut().zip(n.iter_mut())) {
                    add_if_near(z, zn, jump, s, c);
                }
            }
        }
        for (k, o) in out[y * w..(y + 1) * w].iter_mut().enumerate() {
            // Invalid depth (0, negative or NaN) stays invalid.
            let z = line[k];
            if !(z.is_nan() || z <= 0.0) {
                *o = sum[k] / n[k] as f32;
            }
        }
    }
}

/// Adds neighbour depth `zn` to a pixel's window sum when it lies within `jump * z` of the pixel's
/// own depth `z` (NaN fails the comparison, so invalid neighbours are skipped). Adding 0.0 to a
/// sum of positive depths leaves it bit for bit as skipping would, which keeps this branch-free:
/// a bit mask, not a branch, picks `zn` or 0.0, and the count (at most 129) wraps instead of
/// checking overflow, so the loops vectorise in debug builds too.
#[inline(always)]
fn add_if_near(z: f32, zn: f32, jump: f32, sum: &mut f32, n: &mut u32) {
    let near = u32::from((zn - z).abs() <= jump * z);
    *sum += f32::from_bits(zn.to_bits() & 0u32.wrapping_sub(near));
    *n = n.wrapping_add(near);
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

    /// A row of a box at 2 m against a wall at 5 m with a flying pixel at 3.4 m between them:
    /// the flying pixel and both rims of the edge go, the surfaces and invalid pixels stay.
    #[test]
    fn pixels_at_depth_edges_are_dropped_and_surfaces_kept() {
        let nan = f32::NAN;
        let (w, h) = (8, 3);
        let line = [5.0, 5.0, 5.0, 3.4, 2.0, 2.0, 2.0, nan];
        let src: Vec<f32> = (0..h).flat_map(|_| line).collect();
        let mut out = Vec::new();
        drop_depth_edges(&src, w, h, 0.05, &mut out);
        for row in 0..h {
            let got = &out[row * w..(row + 1) * w];
            assert_eq!(got[..2], [5.0, 5.0]);
            assert!(got[2..5].iter().all(|z| z.is_nan()), "{got:?}");
            // The box pixel next to no return (6) is not at an edge: nothing says what is there.
            assert_eq!(got[5..7], [2.0, 2.0]);
            assert!(got[7].is_nan());
        }
        // A sloped floor (2% per pixel) is not an edge.
        let floor: Vec<f32> = (0..w * h).map(|i| 1.0 + 0.02 * (i / w) as f32).collect();
        drop_depth_edges(&floor, w, h, 0.05, &mut out);
        assert_eq!(out, floor);
    }

    /// The AVX-512 pixel loop (when this CPU has it) gives the scalar loop's classes, cells,
    /// heights, counts and bounds, on depth with every kind of invalid value, both encodings, the
    /// smoothed path, widths off the 8-pixel blocks, and cells on both sides of zero.
    #[test]
    fn simd_and_scalar_pixel_loops_agree() {
        let mut x = 987_654_321u32;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as f64 / f64::from(u32::MAX)
        };
        for (w, h, kind) in [(37usize, 10usize, 0u8), (64, 9, 1), (19, 12, 2), (16, 12, 0)] {
            let n = w * h;
            let f32_depth: Vec<f32> = (0..n)
                .map(|i| match i % 11 {
                    0 => 0.0,
                    1 => f32::NAN,
                    2 => -1.0,
                    3 => f32::INFINITY,
                    4 => 0.05,
                    5 => 9.0,
                    _ => (0.2 + 3.5 * next()) as f32,
                })
                .collect();
            let u16_depth: Vec<u16> =
                (0..n).map(|i| if i % 7 == 0 { 0 } else { (next() * 5000.0) as u16 }).collect();
            let depth = match kind {
                1 => DepthImage::U16(&u16_depth),
                _ => DepthImage::F32M(&f32_depth),
            };
            let smoothed: Vec<f32> = f32_depth.iter().map(|z| z * 1.01).collect();
            let a = Vector3::new(0.9, -0.6, -0.1);
            let b = Vector3::new(0.01, 0.02, -0.01);
            let c = Vector3::new(-0.013, 0.008, 0.06);
            let t = Vector3::new(-0.7, 0.45, 0.4);
            let run = |level: SimdLevel| {
                let mut points = vec![PointRec::default(); n];
                let out = PixelLoop {
                    depth,
                    filtered: kind == 2,
                    smoothed: &smoothed,
                    points: &mut points,
                    w,
                    h,
                    a,
                    b,
                    c,
                    t,
                    scale: 0.001,
                    range_m: (0.1, 3.5),
                    heights_m: (0.05, 0.65, 0.9),
                    map_origin: (0.03, -0.02),
                    inv_res: 20.0,
                }
                .run(level);
                (out, points)
            };
            let ((stats, bbox), scalar) = run(SimdLevel::Portable);
            for level in SimdLevel::available() {
                let ((simd_stats, simd_bbox), simd) = run(level);
                assert_eq!(simd_stats, stats, "{w}x{h} kind {kind} {level:?}");
                assert_eq!(simd_bbox, bbox);
                for (i, (p, q)) in scalar.iter().zip(&simd).enumerate() {
                    assert_eq!(p.class, q.class, "pixel {i} {level:?}");
                    if p.class >= FLOOR {
                        let got = (q.col, q.row, q.z_m.to_bits());
                        assert_eq!((p.col, p.row, p.z_m.to_bits()), got, "pixel {i} {level:?}");
                    }
                }
            }
            // The test covers every class and negative and positive cells.
            for class in [INVALID, OUT_OF_RANGE, ABOVE_CEILING, FLOOR, OBSTACLE, HIGH] {
                assert!(scalar.iter().any(|p| p.class == class), "class {class} in {w}x{h} kind {kind}");
            }
            let (lo, hi) = bbox.unwrap();
            assert!(lo.col < 0 && hi.col > 0 && lo.row < 0 && hi.row > 0, "{bbox:?}");
        }
    }

    #[test]
    fn stretched_coverage_partitions_the_source() {
        for (src, dst) in [(640, 320), (640, 160), (480, 120), (640, 520), (10, 10), (3, 7)] {
            let starts = FeatureGrid::stretch(src, 1, dst, 1).coverage(0, src, dst);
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
        assert_eq!(FeatureGrid::stretch(640, 480, 320, 240).coverage(0, 640, 320)[1], 2);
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

    // The pixel-by-pixel forms the row-wise passes replaced: the same answers, bit for bit.
    fn drop_depth_edges_reference(src: &[f32], w: usize, h: usize, jump: f32, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(src);
        let at_edge = |z: f32, zn: f32| zn.is_finite() && zn > 0.0 && (zn - z).abs() > jump * z;
        for row in 0..h {
            for col in 0..w {
                let i = row * w + col;
                let z = src[i];
                if !(z.is_finite() && z > 0.0) {
                    continue;
                }
                let edge = (col > 0 && at_edge(z, src[i - 1]))
                    || (col + 1 < w && at_edge(z, src[i + 1]))
                    || (row > 0 && at_edge(z, src[i - w]))
                    || (row + 1 < h && at_edge(z, src[i + w]));
                if edge {
                    out[i] = f32::NAN;
                }
            }
        }
    }

    fn smooth_depth_reference(
        src: &[f32],
        w: usize,
        h: usize,
        radius: usize,
        jump: f32,
        rows: bool,
        out: &mut Vec<f32>,
    ) {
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

    /// A depth image of flat patches, steps, noise and invalid pixels (0 and NaN).
    fn depth_image(w: usize, h: usize) -> impl Strategy<Value = Vec<f32>> {
        let pixel = prop_oneof![
            6 => 0.3f32..8.0,
            1 => Just(0.0f32),
            1 => Just(f32::NAN),
            2 => Just(2.0f32),
            2 => Just(2.05f32),
        ];
        proptest::collection::vec(pixel, w * h)
    }

    use proptest::prelude::*;

    proptest::proptest! {
        #[test]
        fn row_wise_filters_match_the_pixel_by_pixel_ones(
            image in (1usize..24, 1usize..18).prop_flat_map(|(w, h)| depth_image(w, h).prop_map(move |src| (w, h, src))),
            radius in 0usize..6,
            jump in 0.01f32..0.3,
        ) {
            let (w, h, src) = image;
            let same = |a: &[f32], b: &[f32]| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            let (mut fast, mut slow) = (Vec::new(), Vec::new());
            drop_depth_edges(&src, w, h, jump, &mut fast);
            drop_depth_edges_reference(&src, w, h, jump, &mut slow);
            proptest::prop_assert!(same(&fast, &slow), "edges {:?} vs {:?}", fast, slow);
            for rows in [true, false] {
                smooth_depth(&src, w, h, radius, jump, rows, &mut fast);
                smooth_depth_reference(&src, w, h, radius, jump, rows, &mut slow);
                proptest::prop_assert!(same(&fast, &slow), "rows {}: {:?} vs {:?}", rows, fast, slow);
            }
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
