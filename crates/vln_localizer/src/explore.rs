//! Frontier exploration for a landmark that is not on the map: where to drive next to see it.
//!
//! A frontier is known free floor next to never-observed cells (Yamauchi 1997). As ROS's
//! explore_lite does, frontiers are searched over the cells the robot can reach from where it
//! stands (a Dijkstra search over free cells kept `robot_radius_m` away from obstacles), grouped
//! into 8-connected pieces, and small pieces (holes in the floor's coverage) are dropped. Each
//! piece is scored, as VLFM scores frontiers by a vision-language value map, by what the map
//! already suggests about the landmark near it (cells the landmark won that did not make an
//! object yet: a glimpse through a doorway), by the unknown area it opens and by the path to it:
//!
//! `score = semantic_weight * hint_cells + gain_weight * unknown_m2 - distance_weight * path_m`
//!
//! Pure: occupancy, robot position and hints in, frontiers out (best first). Nothing here knows
//! about ROS or the simulator.
//!
//! Paths keep `robot_radius_m` from obstacles where they can and pass closer, down to
//! `min_clearance_m`, at `squeeze_cost` times the cost (a doorway whose mapped edges are noisy),
//! as the controller's planner plans through its inflation band when it must.

use serde::{Deserialize, Serialize};
use vln_core::{chamfer_distance, Cell, Occupancy, OccupancyGrid};

use crate::config::{ExploreConfig, MAX_SQUEEZE_COST};

/// One frontier piece and its score.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frontier {
    /// The piece's cell the robot drives to: the reachable member nearest to its centroid
    /// (explore_lite's "middle"), odometry frame, metres.
    pub target_in_odom: [f64; 2],
    /// Mean of the member cells' centres, metres.
    pub centroid_in_odom: [f64; 2],
    /// Member cells.
    pub size_cells: usize,
    /// Length of the path from the robot to the target over reachable free cells, metres.
    pub path_m: f64,
    /// Never-observed area within `gain_radius_m` of the target, square metres.
    pub unknown_m2: f64,
    /// Cells the landmark won without making an object, within `semantic_radius_m` of the target.
    pub hint_cells: usize,
    /// The combined score (higher is better).
    pub score: f64,
}

/// 10 x the cell edge: straight steps cost 10, diagonal ones 14 (integer Dijkstra).
const STRAIGHT: u32 = 10;
const DIAGONAL: u32 = 14;

const NEIGHBOURS_8: [(i32, i32, u32); 8] = [
    (1, 0, STRAIGHT),
    (-1, 0, STRAIGHT),
    (0, 1, STRAIGHT),
    (0, -1, STRAIGHT),
    (1, 1, DIAGONAL),
    (1, -1, DIAGONAL),
    (-1, 1, DIAGONAL),
    (-1, -1, DIAGONAL),
];

/// The frontiers reachable from `robot_in_odom`, best first. `hints_in_odom` are the cells the
/// landmark won without making an object; frontiers whose target is within `blacklist_radius_m`
/// of a point of `blacklist_in_odom` (visited, or given up by the controller) are left out.
pub fn find_frontiers(
    grid: &OccupancyGrid,
    robot_in_odom: [f64; 2],
    hints_in_odom: &[[f64; 2]],
    blacklist_in_odom: &[[f64; 2]],
    config: &ExploreConfig,
) -> Vec<Frontier> {
    let (w, h) = (grid.width as usize, grid.height as usize);
    if w == 0 || h == 0 || grid.data.len() != w * h {
        return Vec::new();
    }
    let res = grid.frame.resolution_m;
    let at = |c: i32, r: i32| -> Option<usize> {
        (c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h).then(|| r as usize * w + c as usize)
    };
    let to_local = |cell: Cell| (cell.col - grid.origin.col, cell.row - grid.origin.row);
    let centre_of = |i: usize| grid.frame.cell_centre_in_odom(grid.cell_at(i));

    // Cells the robot's centre may pass: free and `min_clearance_m` clear of obstacles (below
    // `robot_radius_m` at a higher cost), or any observed cell within twice `robot_radius_m` of
    // its start (it stands where it stands: closer to a wall than the margin, or on a cell that
    // noise or a bumper contact marked).
    let clear_thirds = (config.robot_radius_m / res * 3.0).round() as u32;
    let min_thirds = (config.min_clearance_m.min(config.robot_radius_m) / res * 3.0).round() as u32;
    let squeeze =
        if config.squeeze_cost.is_finite() { config.squeeze_cost.clamp(1.0, MAX_SQUEEZE_COST) } else { 1.0 };
    // Chamfer distance (3-4 weights: thirds of a cell) to the nearest obstacle cell.
    let obstacle_thirds = chamfer_distance(w, h, |i| grid.data[i] == Occupancy::Obstacle, 3, 4, u32::MAX / 2);
    let (rc, rr) = to_local(grid.frame.cell_of(robot_in_odom));
    // Twice the clearance: a robot wedged against noisy edges must get out of their band first.
    let escape_cost = (2.0 * config.robot_radius_m / res * f64::from(STRAIGHT)).ceil() as u32;
    // Each cell's class, once: the search reads it for every neighbour of every cell it opens.
    const BLOCKED: u8 = 0; // unknown: never passed
    const ESCAPE_ONLY: u8 = 1; // observed but too near an obstacle: only near the start
    const SQUEEZED: u8 = 2; // free, between min_clearance_m and robot_radius_m
    const CLEAR: u8 = 3;
    let class: Vec<u8> = grid
        .data
        .iter()
        .zip(&obstacle_thirds)
        .map(|(&o, &d)| match o {
            Occupancy::Unknown => BLOCKED,
            Occupancy::Free if d >= clear_thirds => CLEAR,
            Occupancy::Free if d >= min_thirds => SQUEEZED,
            _ => ESCAPE_ONLY,
        })
        .collect();
    let squeezed = |step: u32| (f64::from(step) * squeeze).round() as u32;
    let (squeezed_straight, squeezed_diagonal) = (squeezed(STRAIGHT), squeezed(DIAGONAL));
    // The cost of stepping onto cell `j` (`step` on a clear cell), or `None` where it may not be
    // entered at `cost_so_far`.
    let enter = |j: usize, step: u32, cost_so_far: u32| -> Option<u32> {
        let squeezed_step = if step == STRAIGHT { squeezed_straight } else { squeezed_diagonal };
        match class[j] {
            CLEAR => Some(step),
            SQUEEZED => Some(squeezed_step),
            ESCAPE_ONLY if cost_so_far + squeezed_step <= escape_cost => Some(squeezed_step),
            _ => None,
        }
    };

    let mut cost = vec![u32::MAX; w * h];
    let Some(start) = at(rc, rr) else {
        return Vec::new();
    };
    cost[start] = 0;
    // Dial's bucket queue: the costs are small integers and every step costs between STRAIGHT and
    // the squeezed DIAGONAL (the dearest step), so a ring of that many buckets holds every open
    // cost (a binary heap took most of the decision's time on a 30 m x 30 m map).
    let ring = squeezed_diagonal as usize + 1;
    let mut buckets: Vec<Vec<usize>> = vec![Vec::new(); ring];
    buckets[0].push(start);
    let mut open = 1usize;
    let mut d = 0u32;
    while open > 0 {
        let slot = d as usize % ring;
        let mut bucket = std::mem::take(&mut buckets[slot]);
        open -= bucket.len();
        for &i in &bucket {
            if cost[i] != d {
                continue; // reached more cheaply since it was queued
            }
            let (c, r) = ((i % w) as i32, (i / w) as i32);
            // Away from the window's edge every neighbour exists: no bounds to check.
            let interior = c > 0 && r > 0 && (c as usize) + 1 < w && (r as usize) + 1 < h;
            for (dc, dr, step) in NEIGHBOURS_8 {
                let j = if interior {
                    (i as isize + dr as isize * w as isize + dc as isize) as usize
                } else {
                    let Some(j) = at(c + dc, r + dr) else { continue };
                    j
                };
                let Some(step_cost) = enter(j, step, d) else { continue };
                let nd = d + step_cost;
                if nd < cost[j] {
                    cost[j] = nd;
                    // Never this bucket: a step costs at least STRAIGHT and less than the ring.
                    buckets[nd as usize % ring].push(j);
                    open += 1;
                }
            }
        }
        bucket.clear();
        buckets[slot] = bucket;
        d += 1;
    }

    // Frontier cells: reached, with a never-observed 4-neighbour (outside the window counts).
    let unknown_at = |c: i32, r: i32| at(c, r).is_none_or(|j| grid.data[j] == Occupancy::Unknown);
    let is_frontier = |i: usize| {
        if cost[i] == u32::MAX || grid.data[i] != Occupancy::Free {
            return false;
        }
        let (c, r) = ((i % w) as i32, (i / w) as i32);
        unknown_at(c + 1, r) || unknown_at(c - 1, r) || unknown_at(c, r + 1) || unknown_at(c, r - 1)
    };
    let frontier: Vec<bool> = (0..w * h).map(is_frontier).collect();

    let min_cells = (config.min_frontier_m / res).ceil().max(1.0) as usize;
    let gain_r = (config.gain_radius_m / res).ceil() as i32;
    let gain_r2 = gain_r * gain_r;
    let semantic_r2 = config.semantic_radius_m * config.semantic_radius_m;
    let blacklist_r2 = config.blacklist_radius_m * config.blacklist_radius_m;
    let dist2 = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);

    let mut seen = vec![false; w * h];
    let mut frontiers = Vec::new();
    let mut piece = Vec::new();
    for seed in 0..w * h {
        if !frontier[seed] || seen[seed] {
            continue;
        }
        piece.clear();
        seen[seed] = true;
        let mut stack = vec![seed];
        while let Some(i) = stack.pop() {
            piece.push(i);
            let (c, r) = ((i % w) as i32, (i / w) as i32);
            for (dc, dr, _) in NEIGHBOURS_8 {
                if let Some(j) = at(c + dc, r + dr) {
                    if frontier[j] && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if piece.len() < min_cells {
            continue;
        }
        let n = piece.len() as f64;
        let centroid = piece.iter().fold([0.0, 0.0], |acc, &i| {
            let p = centre_of(i);
            [acc[0] + p[0] / n, acc[1] + p[1] / n]
        });
        let Some(&target) = piece
            .iter()
            .min_by(|&&a, &&b| dist2(centre_of(a), centroid).total_cmp(&dist2(centre_of(b), centroid)))
        else {
            continue;
        };
        let target_in_odom = centre_of(target);
        if blacklist_in_odom.iter().any(|&b| dist2(b, target_in_odom) <= blacklist_r2) {
            continue;
        }
        let (tc, tr) = ((target % w) as i32, (target / w) as i32);
        let mut unknown_cells = 0usize;
        for dr in -gain_r..=gain_r {
            for dc in -gain_r..=gain_r {
                if dc * dc + dr * dr <= gain_r2 {
                    // Outside the window is unobserved too (the map grows there).
                    unknown_cells +=
                        at(tc + dc, tr + dr).map_or(1, |j| usize::from(grid.data[j] == Occupancy::Unknown));
                }
            }
        }
        let hint_cells = hints_in_odom.iter().filter(|&&p| dist2(p, target_in_odom) <= semantic_r2).count();
        // Metres of path, squeezed stretches counted at their cost.
        let path_m = f64::from(cost[target]) / f64::from(STRAIGHT) * res;
        let unknown_m2 = unknown_cells as f64 * res * res;
        let score = config.semantic_weight * hint_cells as f64 + config.gain_weight * unknown_m2
            - config.distance_weight * path_m;
        frontiers.push(Frontier {
            target_in_odom,
            centroid_in_odom: centroid,
            size_cells: piece.len(),
            path_m,
            unknown_m2,
            hint_cells,
            score,
        });
    }
    frontiers.sort_by(|a, b| b.score.total_cmp(&a.score));
    tracing::debug!(
        reached = cost.iter().filter(|&&c| c != u32::MAX).count(),
        frontier_cells = frontier.iter().filter(|&&f| f).count(),
        pieces = frontiers.len(),
        blacklisted = blacklist_in_odom.len(),
        "frontier search"
    );
    frontiers
}

/// Never-observed area each of `headings_rad` (odometry frame) would bring into view from
/// `position_in_odom`, square metres: rays `view_fov_deg` wide, one per cell at `view_range_m`,
/// marched until an obstacle cell or the range (an unknown cell does not block: the camera may see
/// past it; the window's outside counts as unknown, as the map grows there).
pub fn view_gains_m2(
    grid: &OccupancyGrid,
    position_in_odom: [f64; 2],
    headings_rad: &[f64],
    config: &ExploreConfig,
) -> Vec<f64> {
    let res = grid.frame.resolution_m;
    let range_m = config.view_range_m.max(res);
    let half_fov_rad = config.view_fov_deg.to_radians() / 2.0;
    // The ray spacing is one cell at the range (the scan matcher's r/d rule).
    let rays = (2.0 * half_fov_rad / (res / range_m)).ceil().max(1.0) as usize;
    let steps = (range_m / (res / 2.0)).ceil() as usize;
    let mut unknown = std::collections::HashSet::new();
    headings_rad
        .iter()
        .map(|&heading| {
            unknown.clear();
            for k in 0..=rays {
                let a = heading - half_fov_rad + 2.0 * half_fov_rad * k as f64 / rays as f64;
                let (dx, dy) = (a.cos() * res / 2.0, a.sin() * res / 2.0);
                for s in 1..=steps {
                    let p = [position_in_odom[0] + dx * s as f64, position_in_odom[1] + dy * s as f64];
                    let cell = grid.frame.cell_of(p);
                    match grid.get(cell) {
                        Some(Occupancy::Obstacle) => break,
                        Some(Occupancy::Free) => {}
                        Some(Occupancy::Unknown) | None => {
                            unknown.insert(cell);
                        }
                    }
                }
            }
            unknown.len() as f64 * res * res
        })
        .collect()
}

/// The order to look at `offsets_rad` (turns from the current heading, each in (-pi, pi]) that
/// turns least: all of one side outward, then back across to the other side outward (the side
/// whose farthest offset is smaller goes first, so it is turned twice).
pub fn sweep_order(offsets_rad: &[f64]) -> Vec<f64> {
    let mut left: Vec<f64> = offsets_rad.iter().copied().filter(|&o| o >= 0.0).collect();
    let mut right: Vec<f64> = offsets_rad.iter().copied().filter(|&o| o < 0.0).collect();
    left.sort_by(f64::total_cmp);
    right.sort_by(|a, b| b.total_cmp(a));
    let far_left = left.last().copied().unwrap_or(0.0);
    let far_right = right.last().map_or(0.0, |r| -r);
    if far_left <= far_right {
        left.extend(right);
        left
    } else {
        right.extend(left);
        right
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use vln_core::MapFrame;

    /// A 4 m x 3 m window, all unknown, with `free` rectangles (cells) carved in.
    fn grid_with(free: &[(i32, i32, i32, i32)], obstacles: &[(i32, i32, i32, i32)]) -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 4.0, 3.0).unwrap();
        let mut grid = OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 80, 60, Occupancy::Unknown);
        for &(c0, r0, c1, r1) in free {
            for r in r0..r1 {
                for c in c0..c1 {
                    *grid.get_mut(Cell { col: c, row: r }).unwrap() = Occupancy::Free;
                }
            }
        }
        for &(c0, r0, c1, r1) in obstacles {
            for r in r0..r1 {
                for c in c0..c1 {
                    *grid.get_mut(Cell { col: c, row: r }).unwrap() = Occupancy::Obstacle;
                }
            }
        }
        grid
    }

    fn centre(grid: &OccupancyGrid, c: i32, r: i32) -> [f64; 2] {
        grid.frame.cell_centre_in_odom(Cell { col: c, row: r })
    }

    #[test]
    fn a_room_open_on_one_side_has_one_frontier_there() {
        // Free cells 10..50 x 10..50, walled on three sides; the east edge (col 49) borders unknown.
        let grid = grid_with(&[(10, 10, 50, 50)], &[(9, 9, 50, 10), (9, 50, 50, 51), (9, 9, 10, 51)]);
        let robot = centre(&grid, 30, 30);
        let found = find_frontiers(&grid, robot, &[], &[], &ExploreConfig::default());
        assert_eq!(found.len(), 1, "{found:?}");
        let f = &found[0];
        let east_edge = centre(&grid, 49, 30)[0];
        assert!((f.target_in_odom[0] - east_edge).abs() < 1e-9, "{f:?}");
        // The target is about 19 cells east of the robot.
        assert!((f.path_m - 0.95).abs() < 0.1, "{f:?}");
        assert!(f.unknown_m2 > 1.0, "{f:?}");
    }

    #[test]
    fn a_frontier_behind_a_gap_narrower_than_the_robot_is_not_reachable() {
        // Two free rooms joined by a 4-cell (0.2 m) gap in a wall (narrower than the robot at any
        // clearance); the second opens to unknown.
        let wall_with_gap = [(40, 0, 42, 28), (40, 32, 42, 60)];
        let grid = grid_with(&[(2, 2, 40, 58), (40, 28, 42, 32), (42, 2, 70, 58)], &wall_with_gap);
        let robot = centre(&grid, 20, 30);
        let cfg = ExploreConfig::default();
        assert!(cfg.robot_radius_m > 0.1);
        let found = find_frontiers(&grid, robot, &[], &[], &cfg);
        // Only the first room's own borders with unknown (rows 1 and 58, col 1), none past the wall.
        assert!(found.iter().all(|f| f.target_in_odom[0] < centre(&grid, 40, 30)[0]), "{found:?}");
        // Widen the gap to 1 m (20 cells): the far room's frontier is reachable.
        let wide = grid_with(
            &[(2, 2, 40, 58), (40, 20, 42, 40), (42, 2, 70, 58)],
            &[(40, 0, 42, 20), (40, 40, 42, 60)],
        );
        let found = find_frontiers(&wide, robot, &[], &[], &cfg);
        assert!(found.iter().any(|f| f.target_in_odom[0] > centre(&grid, 60, 30)[0]), "{found:?}");
    }

    #[test]
    fn a_doorway_narrower_than_the_preferred_clearance_is_passed_at_a_higher_cost() {
        // A 0.4 m (8-cell) gap: its middle is 0.2 m from the wall's ends, less than robot_radius_m
        // but more than min_clearance_m.
        let grid = grid_with(
            &[(2, 2, 40, 58), (40, 26, 42, 34), (42, 2, 70, 58)],
            &[(40, 0, 42, 26), (40, 34, 42, 60)],
        );
        let robot = centre(&grid, 20, 30);
        let beyond =
            |found: &[Frontier]| found.iter().any(|f| f.target_in_odom[0] > centre(&grid, 60, 30)[0]);
        let cfg = ExploreConfig::default();
        assert!(cfg.min_clearance_m < cfg.robot_radius_m && cfg.squeeze_cost > 1.0);
        assert!(beyond(&find_frontiers(&grid, robot, &[], &[], &cfg)));
        let strict = ExploreConfig { min_clearance_m: cfg.robot_radius_m, ..cfg.clone() };
        assert!(!beyond(&find_frontiers(&grid, robot, &[], &[], &strict)));
        // The squeezed stretch costs more than its length: the same frontier through a wide door
        // is nearer by path.
        let wide = grid_with(
            &[(2, 2, 40, 58), (40, 15, 42, 45), (42, 2, 70, 58)],
            &[(40, 0, 42, 15), (40, 45, 42, 60)],
        );
        let far_path = |found: Vec<Frontier>| {
            found
                .into_iter()
                .filter(|f| f.target_in_odom[0] > centre(&grid, 60, 30)[0])
                .map(|f| f.path_m)
                .fold(f64::INFINITY, f64::min)
        };
        let narrow_m = far_path(find_frontiers(&grid, robot, &[], &[], &cfg));
        let wide_m = far_path(find_frontiers(&wide, robot, &[], &[], &cfg));
        assert!(narrow_m > wide_m + 0.1, "narrow {narrow_m} wide {wide_m}");
    }

    #[test]
    fn hints_pull_the_choice_and_the_blacklist_removes_a_frontier() {
        // A corridor open at both ends: west end near the robot, east end far.
        let grid = grid_with(&[(0, 20, 80, 40)], &[(0, 19, 80, 20), (0, 40, 80, 41)]);
        let robot = centre(&grid, 20, 30);
        let cfg = ExploreConfig::default();
        let plain = find_frontiers(&grid, robot, &[], &[], &cfg);
        assert_eq!(plain.len(), 2, "{plain:?}");
        let west = centre(&grid, 0, 30);
        let east = centre(&grid, 79, 30);
        assert!((plain[0].target_in_odom[0] - west[0]).abs() < 1e-9, "nearest first: {plain:?}");
        // Ten landmark cells seen near the east end make it the better one.
        let hints: Vec<[f64; 2]> = (0..10).map(|i| centre(&grid, 75 + i % 5, 28 + i / 5)).collect();
        let hinted = find_frontiers(&grid, robot, &hints, &[], &cfg);
        assert!((hinted[0].target_in_odom[0] - east[0]).abs() < 1e-9, "{hinted:?}");
        assert_eq!(hinted[0].hint_cells, 10);
        let without_east = find_frontiers(&grid, robot, &hints, &[east], &cfg);
        assert_eq!(without_east.len(), 1);
        assert!((without_east[0].target_in_odom[0] - west[0]).abs() < 1e-9);
    }

    #[test]
    fn small_holes_are_not_frontiers_and_a_closed_room_has_none() {
        let mut grid = grid_with(
            &[(10, 10, 50, 50)],
            &[(9, 9, 51, 10), (9, 50, 51, 51), (9, 9, 10, 51), (50, 9, 51, 51)],
        );
        // A single unobserved cell in the floor.
        *grid.get_mut(Cell { col: 35, row: 35 }).unwrap() = Occupancy::Unknown;
        let found = find_frontiers(&grid, centre(&grid, 20, 20), &[], &[], &ExploreConfig::default());
        assert!(found.is_empty(), "{found:?}");
    }

    #[test]
    fn a_look_counts_the_unknown_it_would_show_and_walls_hide_what_is_behind_them() {
        // A room walled west, north and south (cells 1..60 x 1..59), open to unknown east of col 60.
        let walls = [(1, 1, 60, 2), (1, 58, 60, 59), (1, 1, 2, 59)];
        let grid = grid_with(&[(2, 2, 60, 58)], &walls);
        let robot = centre(&grid, 30, 30);
        let cfg = ExploreConfig::default();
        // The heading of the opening (towards higher columns), in the odometry frame.
        let toward = centre(&grid, 40, 30);
        let east = (toward[1] - robot[1]).atan2(toward[0] - robot[0]);
        let west = east + std::f64::consts::PI;
        let gains = view_gains_m2(&grid, robot, &[east, west], &cfg);
        // East: the 87 deg wedge beyond 1.5 m out to 3 m, a few m^2; west: the wall, nothing.
        assert!(gains[0] > 2.0, "{gains:?}");
        assert!(gains[1] < 1e-9, "{gains:?}");
        // A wall between the robot and the opening hides it.
        let mut closed_walls = walls.to_vec();
        closed_walls.push((45, 2, 46, 58));
        let closed = grid_with(&[(2, 2, 60, 58)], &closed_walls);
        assert!(view_gains_m2(&closed, robot, &[east], &cfg)[0] < 1e-9);
    }

    #[test]
    fn looks_sweep_the_shorter_side_first_then_the_other() {
        let d = f64::to_radians;
        assert_eq!(sweep_order(&[d(30.0), d(60.0), d(-30.0)]), vec![d(-30.0), d(30.0), d(60.0)]);
        assert_eq!(sweep_order(&[d(-120.0), d(90.0), d(-30.0)]), vec![d(90.0), d(-30.0), d(-120.0)]);
        assert_eq!(sweep_order(&[d(60.0), d(30.0)]), vec![d(30.0), d(60.0)]);
        assert!(sweep_order(&[]).is_empty());
    }
}
