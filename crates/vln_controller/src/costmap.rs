//! The planning grid: the mapper's occupancy window, widened to hold the robot and the goal, with
//! obstacles inflated by the robot's radius; and the swept-footprint test that guards every
//! forward step.

use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, Pose2};

use crate::{ControllerError, PlannerConfig};

/// What the planner makes of one cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CellClass {
    /// Observed free floor, away from obstacles.
    Free,
    /// Never observed, away from known obstacles.
    Unknown,
    /// Within the inflation radius of an obstacle: the robot's centre must not go there.
    Inflated,
    /// An observed obstacle.
    Obstacle,
}

/// The grid the planner searches: a dense rectangle of classified cells.
#[derive(Debug, Clone)]
pub struct Costmap {
    frame: MapFrame,
    origin: Cell,
    width: usize,
    height: usize,
    classes: Vec<CellClass>,
    /// Chamfer distance (cells x100) to the nearest obstacle, capped at `clearance_cap`.
    clearance: Vec<u32>,
    clearance_cap: u32,
}

impl Costmap {
    /// Classifies `occupancy` over its window widened by `border_m` around it and around the
    /// `extra_points_in_odom` (robot and goal), inflating obstacles by radius + margin.
    pub fn build(
        occupancy: &OccupancyGrid,
        extra_points_in_odom: &[[f64; 2]],
        config: &PlannerConfig,
    ) -> Result<Self, ControllerError> {
        let frame = occupancy.frame;
        if !(frame.resolution_m.is_finite() && frame.resolution_m > 0.0) {
            return Err(ControllerError::InvalidInput(format!(
                "occupancy resolution {} m is not positive",
                frame.resolution_m
            )));
        }
        if occupancy.data.len() != occupancy.width as usize * occupancy.height as usize {
            return Err(ControllerError::InvalidInput(format!(
                "occupancy window {}x{} holds {} cells",
                occupancy.width,
                occupancy.height,
                occupancy.data.len()
            )));
        }
        let border = (config.border_m / frame.resolution_m).ceil() as i64 + 1;
        let mut min_col = i64::MAX;
        let mut min_row = i64::MAX;
        let mut max_col = i64::MIN;
        let mut max_row = i64::MIN;
        let mut include = |col: i64, row: i64, pad: i64| {
            min_col = min_col.min(col - pad);
            min_row = min_row.min(row - pad);
            max_col = max_col.max(col + pad);
            max_row = max_row.max(row + pad);
        };
        if occupancy.width > 0 && occupancy.height > 0 {
            let o = occupancy.origin;
            include(i64::from(o.col), i64::from(o.row), 0);
            include(
                i64::from(o.col) + i64::from(occupancy.width) - 1,
                i64::from(o.row) + i64::from(occupancy.height) - 1,
                0,
            );
        }
        for p in extra_points_in_odom {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(ControllerError::InvalidInput(format!("non-finite point {p:?}")));
            }
            // Cells far outside i32 would wrap; the area check below refuses them anyway.
            let [mx, my] = frame.map_from_odom(*p);
            let col = (mx / frame.resolution_m).floor();
            let row = (my / frame.resolution_m).floor();
            if col.abs() > 1e8 || row.abs() > 1e8 {
                return Err(ControllerError::PlanAreaTooLarge {
                    cells: usize::MAX,
                    max: config.max_plan_cells,
                });
            }
            include(col as i64, row as i64, border);
        }
        if min_col > max_col {
            return Err(ControllerError::InvalidInput("empty occupancy window and no points".into()));
        }
        let width = (max_col - min_col + 1) as usize;
        let height = (max_row - min_row + 1) as usize;
        let cells = width.saturating_mul(height);
        if cells > config.max_plan_cells {
            return Err(ControllerError::PlanAreaTooLarge { cells, max: config.max_plan_cells });
        }
        let origin = Cell { col: min_col as i32, row: min_row as i32 };
        let mut classes = vec![CellClass::Unknown; cells];
        // Copy the window row by row.
        let dc = (i64::from(occupancy.origin.col) - min_col) as usize;
        let dr = (i64::from(occupancy.origin.row) - min_row) as usize;
        let ow = occupancy.width as usize;
        for (r, row) in occupancy.data.chunks(ow.max(1)).enumerate() {
            let base = (r + dr) * width + dc;
            for (c, occ) in row.iter().enumerate() {
                classes[base + c] = match occ {
                    Occupancy::Free => CellClass::Free,
                    Occupancy::Unknown => CellClass::Unknown,
                    Occupancy::Obstacle => CellClass::Obstacle,
                };
            }
        }
        let mut map =
            Self { frame, origin, width, height, classes, clearance: vec![0; cells], clearance_cap: 0 };
        map.inflate(config.robot_radius_m + config.inflation_margin_m, config.clearance_radius_m);
        Ok(map)
    }

    /// Marks the cells whose centre lies within `radius_m` of an obstacle cell's centre as
    /// inflated (exactly, by stamping a disc around each obstacle rim cell), and records every
    /// cell's distance to the nearest obstacle up to `clearance_radius_m` (a two-pass chamfer
    /// transform: octile distance, at most 8 % above the Euclidean one; it only shapes costs).
    fn inflate(&mut self, radius_m: f64, clearance_radius_m: f64) {
        let res = self.frame.resolution_m;
        // The epsilon keeps a radius of exactly n cells (0.18 + 0.02 = 0.19999...) at n.
        let reach = (radius_m / res + 1e-9).floor() as i64;
        let limit = (radius_m / res) * (radius_m / res) + 1e-6;
        let mut offsets = Vec::new();
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let d2 = dr * dr + dc * dc;
                if (d2 as f64) <= limit && d2 > 0 {
                    offsets.push((dc, dr));
                }
            }
        }
        let (w, h) = (self.width as i64, self.height as i64);
        let is_obstacle = |classes: &[CellClass], c: i64, r: i64| {
            c >= 0 && r >= 0 && c < w && r < h && classes[(r * w + c) as usize] == CellClass::Obstacle
        };
        let mut rim = Vec::new();
        for r in 0..h {
            for c in 0..w {
                if self.classes[(r * w + c) as usize] != CellClass::Obstacle {
                    continue;
                }
                // Only the rim of an obstacle blob can reach cells the interior cannot.
                let interior = is_obstacle(&self.classes, c - 1, r)
                    && is_obstacle(&self.classes, c + 1, r)
                    && is_obstacle(&self.classes, c, r - 1)
                    && is_obstacle(&self.classes, c, r + 1);
                if !interior {
                    rim.push((c, r));
                }
            }
        }
        for &(c, r) in &rim {
            for &(oc, or) in &offsets {
                let (nc, nr) = (c + oc, r + or);
                if nc < 0 || nr < 0 || nc >= w || nr >= h {
                    continue;
                }
                let k = (nr * w + nc) as usize;
                if matches!(self.classes[k], CellClass::Free | CellClass::Unknown) {
                    self.classes[k] = CellClass::Inflated;
                }
            }
        }
        self.chamfer(clearance_radius_m.max(radius_m) / res);
    }

    /// Two-pass 8-neighbour chamfer distance (in cells, x100) to the nearest obstacle, capped.
    fn chamfer(&mut self, cap_cells: f64) {
        let cap = (cap_cells * 100.0).ceil() as u32 + 141;
        let classes = &self.classes;
        self.clearance = vln_core::chamfer_distance(
            self.width,
            self.height,
            |k| classes[k] == CellClass::Obstacle,
            100,
            141,
            cap,
        );
        self.clearance_cap = cap;
    }

    /// Distance from the centre of a dense index to the nearest obstacle cell's centre, metres;
    /// `None` when it is farther than the clearance radius.
    pub fn clearance_m(&self, index: usize) -> Option<f64> {
        let d = *self.clearance.get(index)?;
        (d < self.clearance_cap).then(|| f64::from(d) / 100.0 * self.frame.resolution_m)
    }

    /// The map frame of the cells.
    pub fn frame(&self) -> MapFrame {
        self.frame
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The dense index of a cell, or `None` outside.
    pub fn index_of(&self, cell: Cell) -> Option<usize> {
        let c = i64::from(cell.col) - i64::from(self.origin.col);
        let r = i64::from(cell.row) - i64::from(self.origin.row);
        if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
            return None;
        }
        Some(r as usize * self.width + c as usize)
    }

    /// The cell of a dense index.
    pub fn cell_at(&self, index: usize) -> Cell {
        Cell {
            col: self.origin.col + (index % self.width) as i32,
            row: self.origin.row + (index / self.width) as i32,
        }
    }

    /// The class of a dense index (`Unknown` outside).
    pub fn class_at(&self, index: usize) -> CellClass {
        self.classes.get(index).copied().unwrap_or(CellClass::Unknown)
    }

    /// The class of a cell (`Unknown` outside the planning area).
    pub fn class_of(&self, cell: Cell) -> CellClass {
        self.index_of(cell).map_or(CellClass::Unknown, |i| self.classes[i])
    }

    /// The centre of a dense index in the odometry frame.
    pub fn centre_in_odom(&self, index: usize) -> [f64; 2] {
        self.frame.cell_centre_in_odom(self.cell_at(index))
    }
}

/// Squared distance from point `p` to the segment `a`-`b`.
fn point_segment_dist2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1];
    let t = if len2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1]) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1]];
    d[0] * d[0] + d[1] * d[1]
}

/// Whether the segment `a`-`b` crosses the axis-aligned box `[lo, hi]` (Liang-Barsky clipping).
fn segment_hits_box(a: [f64; 2], b: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> bool {
    let mut t0: f64 = 0.0;
    let mut t1: f64 = 1.0;
    for axis in 0..2 {
        let d = b[axis] - a[axis];
        if d.abs() < 1e-15 {
            if a[axis] < lo[axis] || a[axis] > hi[axis] {
                return false;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[axis] - a[axis]) / d, (hi[axis] - a[axis]) / d);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// Distance between the segment `a`-`b` and the box `[lo, hi]` (0 when they touch). For a segment
/// and a convex polygon that do not cross, the minimum is reached at a segment end or a corner.
fn segment_box_distance(a: [f64; 2], b: [f64; 2], lo: [f64; 2], hi: [f64; 2]) -> f64 {
    if segment_hits_box(a, b, lo, hi) {
        return 0.0;
    }
    let clamp_dist2 = |p: [f64; 2]| {
        let dx = (lo[0] - p[0]).max(0.0).max(p[0] - hi[0]);
        let dy = (lo[1] - p[1]).max(0.0).max(p[1] - hi[1]);
        dx * dx + dy * dy
    };
    let corners = [[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]];
    let mut best = clamp_dist2(a).min(clamp_dist2(b));
    for c in corners {
        best = best.min(point_segment_dist2(c, a, b));
    }
    best.sqrt()
}

/// The first obstacle cell that a disc of `radius_m` would touch while driving `distance_m` straight
/// ahead from `pose`, or `None` when the sweep is clear. Cells wholly behind the robot's centre are
/// ignored: driving forward only moves away from them; so are cells the footprint already overlaps
/// unless the sweep comes more than half a cell closer to them.
pub fn forward_sweep_hit(
    occupancy: &OccupancyGrid,
    pose: Pose2,
    distance_m: f64,
    radius_m: f64,
) -> Option<Cell> {
    let frame = occupancy.frame;
    let res = frame.resolution_m;
    let a = [pose.x_m, pose.y_m];
    let heading = [pose.yaw_rad.cos(), pose.yaw_rad.sin()];
    let b = [a[0] + distance_m * heading[0], a[1] + distance_m * heading[1]];
    let reach = distance_m + radius_m + res;
    let lo_cell = frame.cell_of([a[0].min(b[0]) - reach, a[1].min(b[1]) - reach]);
    let hi_cell = frame.cell_of([a[0].max(b[0]) + reach, a[1].max(b[1]) + reach]);
    // Odometry y is map -row, so the row range comes out reversed.
    let (row_lo, row_hi) = (lo_cell.row.min(hi_cell.row), lo_cell.row.max(hi_cell.row));
    let (col_lo, col_hi) = (lo_cell.col.min(hi_cell.col), lo_cell.col.max(hi_cell.col));
    let half = res / 2.0;
    for row in row_lo..=row_hi {
        for col in col_lo..=col_hi {
            let cell = Cell { col, row };
            if occupancy.get(cell) != Some(&Occupancy::Obstacle) {
                continue;
            }
            let c = frame.cell_centre_in_odom(cell);
            let lo = [c[0] - half, c[1] - half];
            let hi = [c[0] + half, c[1] + half];
            // Largest forward coordinate of the cell's corners, relative to the robot.
            let ahead = [[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]]
                .iter()
                .map(|p| (p[0] - a[0]) * heading[0] + (p[1] - a[1]) * heading[1])
                .fold(f64::NEG_INFINITY, f64::max);
            if ahead <= 0.0 {
                continue;
            }
            let swept = segment_box_distance(a, b, lo, hi);
            let now = segment_box_distance(a, a, lo, hi);
            // A cell the footprint already overlaps (a robot stopped against an obstacle: the
            // cell's square reaches past the surface it touches) blocks only a motion that
            // brings the robot closer to it than half a cell: moving along or away from it is
            // how the robot leaves.
            let blocks = if now < radius_m { swept < now - half } else { swept < radius_m };
            if blocks {
                return Some(cell);
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid() -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 4.0, 4.0).unwrap();
        OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 80, 80, Occupancy::Free)
    }

    #[test]
    fn a_robot_against_a_mapped_cell_may_drive_along_or_away_from_it_but_not_into_it() {
        let mut g = grid();
        let cell = g.frame.cell_of([0.2, 0.0]);
        *g.get_mut(cell).unwrap() = Occupancy::Obstacle;
        // The cell's square starts 0.175 m ahead: inside the 0.18 m footprint of a robot at 0.
        let at = |deg: f64| Pose2::new(0.0, 0.0, f64::to_radians(deg));
        assert_eq!(forward_sweep_hit(&g, at(0.0), 0.25, 0.18), Some(cell), "into it");
        assert_eq!(
            forward_sweep_hit(&g, at(30.0), 0.25, 0.18),
            Some(cell),
            "closer by more than half a cell"
        );
        assert_eq!(forward_sweep_hit(&g, at(85.0), 0.25, 0.18), None, "along it");
        assert_eq!(forward_sweep_hit(&g, at(120.0), 0.25, 0.18), None, "away from it");
        // A cell clear of the footprint still blocks a sweep that would touch it.
        let far = Pose2::new(-0.2, 0.0, 0.0);
        assert_eq!(forward_sweep_hit(&g, far, 0.25, 0.18), Some(cell));
    }

    #[test]
    fn inflation_covers_the_radius_and_not_more() {
        let mut g = grid();
        let frame = g.frame;
        let obstacle = frame.cell_of([1.0, 0.0]);
        *g.get_mut(obstacle).unwrap() = Occupancy::Obstacle;
        let cfg =
            PlannerConfig { robot_radius_m: 0.18, inflation_margin_m: 0.02, ..PlannerConfig::default() };
        let map = Costmap::build(&g, &[], &cfg).unwrap();
        assert_eq!(map.class_of(obstacle), CellClass::Obstacle);
        // 4 cells = 0.20 m away: inflated; 5 cells = 0.25 m: free.
        let c4 = Cell { col: obstacle.col + 4, row: obstacle.row };
        let c5 = Cell { col: obstacle.col + 5, row: obstacle.row };
        assert_eq!(map.class_of(c4), CellClass::Inflated);
        assert_eq!(map.class_of(c5), CellClass::Free);
        // Diagonal (2, 3) is 0.180 m: inflated; (3, 3) is 0.212 m: free.
        assert_eq!(map.class_of(Cell { col: obstacle.col + 2, row: obstacle.row + 3 }), CellClass::Inflated);
        assert_eq!(map.class_of(Cell { col: obstacle.col + 3, row: obstacle.row + 3 }), CellClass::Free);
    }

    #[test]
    fn planning_area_grows_to_hold_points_outside_the_window() {
        let g = grid();
        let cfg = PlannerConfig::default();
        let map = Costmap::build(&g, &[[5.0, 0.0]], &cfg).unwrap();
        let far = g.frame.cell_of([5.0, 0.0]);
        assert!(map.index_of(far).is_some());
        assert_eq!(map.class_of(far), CellClass::Unknown);
        let tiny = PlannerConfig { max_plan_cells: 1000, ..PlannerConfig::default() };
        assert!(matches!(Costmap::build(&g, &[], &tiny), Err(ControllerError::PlanAreaTooLarge { .. })));
        assert!(Costmap::build(&g, &[[f64::NAN, 0.0]], &cfg).is_err());
        let mut broken = grid();
        broken.data.pop();
        assert!(matches!(Costmap::build(&broken, &[], &cfg), Err(ControllerError::InvalidInput(_))));
    }

    #[test]
    fn sweep_sees_obstacles_ahead_but_not_behind() {
        let mut g = grid();
        let frame = g.frame;
        let pose = Pose2::new(0.0, 0.0, 0.0);
        // An obstacle 0.35 m ahead: the disc's front edge (0.25 + 0.18) reaches it.
        *g.get_mut(frame.cell_of([0.35, 0.0])).unwrap() = Occupancy::Obstacle;
        assert!(forward_sweep_hit(&g, pose, 0.25, 0.18).is_some());
        // Facing away from it, the same obstacle is behind.
        assert!(forward_sweep_hit(&g, Pose2::new(0.0, 0.0, std::f64::consts::PI), 0.25, 0.18).is_none());
        // Facing sideways, it is 0.35 m to the right of the swept lane: clear.
        assert!(
            forward_sweep_hit(&g, Pose2::new(0.0, 0.0, std::f64::consts::FRAC_PI_2), 0.25, 0.18).is_none()
        );
        // 0.5 m ahead is beyond 0.25 + 0.18 + half a cell.
        let mut g2 = grid();
        *g2.get_mut(frame.cell_of([0.5, 0.0])).unwrap() = Occupancy::Obstacle;
        assert!(forward_sweep_hit(&g2, pose, 0.25, 0.18).is_none());
    }

    proptest! {
        // The exact segment/box distance agrees with a dense sampling of both shapes.
        #[test]
        fn segment_box_distance_matches_sampling(
            ax in -1.0..1.0f64, ay in -1.0..1.0f64, bx in -1.0..1.0f64, by in -1.0..1.0f64,
            cx in -1.0..1.0f64, cy in -1.0..1.0f64,
        ) {
            let lo = [cx - 0.025, cy - 0.025];
            let hi = [cx + 0.025, cy + 0.025];
            let exact = segment_box_distance([ax, ay], [bx, by], lo, hi);
            let mut sampled = f64::INFINITY;
            for i in 0..=400 {
                let t = f64::from(i) / 400.0;
                let p = [ax + t * (bx - ax), ay + t * (by - ay)];
                let dx = (lo[0] - p[0]).max(0.0).max(p[0] - hi[0]);
                let dy = (lo[1] - p[1]).max(0.0).max(p[1] - hi[1]);
                sampled = sampled.min(dx.hypot(dy));
            }
            let step = ((bx - ax).hypot(by - ay)) / 400.0;
            prop_assert!(exact <= sampled + 1e-9);
            prop_assert!(sampled - exact <= step + 1e-9);
        }
    }
}
