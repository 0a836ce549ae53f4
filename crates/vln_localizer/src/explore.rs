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

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};
use vln_core::{chamfer_distance, Cell, Occupancy, OccupancyGrid};

use crate::config::ExploreConfig;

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
    let squeeze = config.squeeze_cost.max(1.0);
    // Chamfer distance (3-4 weights: thirds of a cell) to the nearest obstacle cell.
    let obstacle_thirds = chamfer_distance(w, h, |i| grid.data[i] == Occupancy::Obstacle, 3, 4, u32::MAX / 2);
    let (rc, rr) = to_local(grid.frame.cell_of(robot_in_odom));
    // Twice the clearance: a robot wedged against noisy edges must get out of their band first.
    let escape_cost = (2.0 * config.robot_radius_m / res * f64::from(STRAIGHT)).ceil() as u32;
    let passable = |i: usize, cost_so_far: u32| {
        (grid.data[i] == Occupancy::Free && obstacle_thirds[i] >= min_thirds)
            || (cost_so_far <= escape_cost && grid.data[i] != Occupancy::Unknown)
    };
    let step_cost = |j: usize, step: u32| {
        if obstacle_thirds[j] >= clear_thirds {
            step
        } else {
            (f64::from(step) * squeeze).round() as u32
        }
    };

    let mut cost = vec![u32::MAX; w * h];
    let Some(start) = at(rc, rr) else {
        return Vec::new();
    };
    cost[start] = 0;
    let mut heap = BinaryHeap::from([Reverse((0u32, start))]);
    while let Some(Reverse((d, i))) = heap.pop() {
        if d > cost[i] {
            continue;
        }
        let (c, r) = ((i % w) as i32, (i / w) as i32);
        for (dc, dr, step) in NEIGHBOURS_8 {
            let Some(j) = at(c + dc, r + dr) else { continue };
            let nd = d + step_cost(j, step);
            if nd < cost[j] && passable(j, nd) {
                cost[j] = nd;
                heap.push(Reverse((nd, j)));
            }
        }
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
}
