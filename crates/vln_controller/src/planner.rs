//! Shortest paths on the costmap: 8-connected A* (no corner cutting), unknown cells at a cost,
//! inflated cells closed except where the robot already stands, goals inside obstacles moved to
//! the nearest free cell.

use vln_core::{Cell, OccupancyGrid};

use crate::costmap::{CellClass, Costmap};
use crate::{ControllerError, PlannerConfig};

/// Cost of one orthogonal step over free floor; diagonal steps cost 141 (integer costs keep A*'s
/// ordering exact).
const STEP_COST: u64 = 100;
const DIAGONAL_COST: u64 = 141;

/// A planned path, from the robot's cell to the goal.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    /// Way points in the odometry frame: cell centres from the robot's cell, ending at the goal
    /// point itself (or the centre of the free cell that replaced a blocked goal).
    pub points_in_odom: Vec<[f64; 2]>,
    /// Length of the polyline, metres.
    pub length_m: f64,
    /// How many of the path's cells were never observed.
    pub unknown_cells: usize,
    /// The goal actually planned to.
    pub goal_in_odom: [f64; 2],
    /// How far the planned goal is from the requested one, metres (0 unless it was blocked).
    pub goal_shift_m: f64,
    /// The point to steer at: the farthest path point within the look-ahead distance that the
    /// robot sees in a straight line (the controller moves it a step out when it is nearer:
    /// [`Path::steer_at_least`]).
    pub steer_in_odom: [f64; 2],
}

impl Path {
    /// Moves the steering point to the first path point at least `min_m` from `position` when
    /// it is nearer (and the path goes that far). The controller passes its forward step: a
    /// point nearer than one step is passed by the step itself, and the heading to it swings
    /// with every few centimetres of drift (beside a doorway's corner, where the farthest point
    /// in sight is often 0.15-0.2 m away, the robot turned 40-80 deg back and forth at each step).
    pub fn steer_at_least(&mut self, position: [f64; 2], min_m: f64) {
        let dist = |p: &[f64; 2]| (p[0] - position[0]).hypot(p[1] - position[1]);
        if dist(&self.steer_in_odom) < min_m {
            if let Some(p) = self.points_in_odom.iter().find(|p| dist(p) >= min_m) {
                self.steer_in_odom = *p;
            }
        }
    }
}

/// Why no path was found.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanFailure {
    /// The goal and every cell within the snap radius of it are obstacles or too close to one.
    GoalBlocked,
    /// No path connects the robot to the goal.
    Unreachable,
}

/// The result of one planning call.
pub type PlanOutcome = Result<Path, PlanFailure>;

/// Plans over `occupancy` from `start_in_odom` to `goal_in_odom`.
pub fn plan(
    occupancy: &OccupancyGrid,
    start_in_odom: [f64; 2],
    goal_in_odom: [f64; 2],
    config: &PlannerConfig,
) -> Result<PlanOutcome, ControllerError> {
    let map = Costmap::build(occupancy, &[start_in_odom, goal_in_odom], config)?;
    Ok(plan_on(&map, start_in_odom, goal_in_odom, config))
}

/// Per-cell traversal rules for one planning call.
struct Traversal<'a> {
    map: &'a Costmap,
    config: &'a PlannerConfig,
    start_cell: Cell,
    escape_radius_m: f64,
    /// The second try after no path was found: the inflation band may be crossed anywhere (at a
    /// higher cost), only obstacle and unknown cells are closed.
    squeeze: bool,
}

impl Traversal<'_> {
    /// The cost multiplier (x100) of entering a cell, or `None` when the robot's centre may not.
    fn cost(&self, index: usize) -> Option<u64> {
        let cfg = self.config;
        let base = match self.map.class_at(index) {
            CellClass::Free => 1.0,
            CellClass::Unknown if cfg.allow_unknown => cfg.unknown_cost,
            CellClass::Unknown | CellClass::Obstacle => return None,
            CellClass::Inflated => {
                // The robot may already stand in the inflation band (it drifted, or the map moved);
                // let it leave through the cells its footprint already covers.
                let c = self.map.cell_at(index);
                let res = self.map.frame().resolution_m;
                let dc = f64::from(c.col - self.start_cell.col) * res;
                let dr = f64::from(c.row - self.start_cell.row) * res;
                if self.squeeze {
                    1.0 + 2.0 * cfg.clearance_cost
                } else if dc.hypot(dr) > self.escape_radius_m {
                    return None;
                } else {
                    1.0 + cfg.clearance_cost
                }
            }
        };
        let inflation_m = self.escape_radius_m;
        let near = match self.map.clearance_m(index) {
            Some(d) if cfg.clearance_radius_m > inflation_m && d < cfg.clearance_radius_m => {
                cfg.clearance_cost
                    * ((cfg.clearance_radius_m - d) / (cfg.clearance_radius_m - inflation_m)).min(1.0)
            }
            _ => 0.0,
        };
        // Truncating x + 0.5 rounds (costs are positive) without a libm call.
        Some(((base + near) * 100.0 + 0.5) as u64)
    }

    /// Whether the straight segment between two points crosses only enterable cells.
    fn visible(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let frame = self.map.frame();
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = (len / (frame.resolution_m / 2.0)).ceil().max(1.0) as usize;
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            self.map.index_of(frame.cell_of(p)).and_then(|k| self.cost(k)).is_some()
        })
    }
}

/// Plans over an already built costmap (which must contain both points).
pub fn plan_on(
    map: &Costmap,
    start_in_odom: [f64; 2],
    goal_in_odom: [f64; 2],
    config: &PlannerConfig,
) -> PlanOutcome {
    let frame = map.frame();
    let (Some(start), Some(requested_goal)) =
        (map.index_of(frame.cell_of(start_in_odom)), map.index_of(frame.cell_of(goal_in_odom)))
    else {
        return Err(PlanFailure::Unreachable);
    };
    let rules = Traversal {
        map,
        config,
        start_cell: map.cell_at(start),
        escape_radius_m: config.robot_radius_m + config.inflation_margin_m,
        squeeze: false,
    };
    let goal = if rules.cost(requested_goal).is_some() {
        requested_goal
    } else {
        match nearest_enterable(map, requested_goal, start, config.goal_snap_radius_m, &|i| {
            rules.cost(i).is_some()
        }) {
            Some(g) => g,
            None => return Err(PlanFailure::GoalBlocked),
        }
    };
    // Entry costs (x100) of every cell, 0 where the robot's centre may not go: computed once so
    // that the search does no per-neighbour geometry.
    let entry_costs = |rules: &Traversal<'_>| -> Vec<u32> {
        (0..map.width() * map.height())
            .map(|i| rules.cost(i).map_or(0, |m| u32::try_from(m).unwrap_or(u32::MAX)))
            .collect()
    };
    let costs = entry_costs(&rules);
    let (goal_col, goal_row) = (goal % map.width(), goal / map.width());
    let heuristic = |index: usize| {
        let dx = (index % map.width()).abs_diff(goal_col) as u64;
        let dy = (index / map.width()).abs_diff(goal_row) as u64;
        let (lo, hi) = (dx.min(dy), dx.max(dy));
        DIAGONAL_COST * lo + STEP_COST * (hi - lo)
    };
    let found = grid_astar(&costs, map.width(), map.height(), start, goal, heuristic);
    // Wedged in the inflation band (a bumper contact, noise round an object the robot stands
    // next to): try once more through the band, as a recovery; the forward-safety check still
    // keeps the footprint itself off obstacles.
    let found = match found {
        Some(cells) => Some(cells),
        None if config.squeeze_when_blocked => {
            let squeezed = Traversal { squeeze: true, ..rules };
            let cells =
                grid_astar(&entry_costs(&squeezed), map.width(), map.height(), start, goal, heuristic);
            if cells.is_some() {
                tracing::debug!("no path outside the inflation band: planned through it");
            }
            cells
        }
        None => None,
    };
    let Some(cells) = found else {
        return Err(PlanFailure::Unreachable);
    };
    let unknown_cells = cells.iter().filter(|&&i| map.class_at(i) == CellClass::Unknown).count();
    let mut points: Vec<[f64; 2]> = cells.iter().map(|&i| map.centre_in_odom(i)).collect();
    let shifted = goal != requested_goal;
    let planned_goal = if shifted { map.centre_in_odom(goal) } else { goal_in_odom };
    // The robot's own cell is replaced by its exact position, the goal's cell by the goal.
    if let Some(first) = points.first_mut() {
        *first = start_in_odom;
    }
    if points.len() == 1 {
        points.push(planned_goal);
    } else if let Some(last) = points.last_mut() {
        *last = planned_goal;
    }
    let length_m = points.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let goal_shift_m = (planned_goal[0] - goal_in_odom[0]).hypot(planned_goal[1] - goal_in_odom[1]);
    let steer_in_odom = steer_point(&points, start_in_odom, config.lookahead_m, &|a, b| rules.visible(a, b));
    Ok(Path {
        points_in_odom: points,
        length_m,
        unknown_cells,
        goal_in_odom: planned_goal,
        goal_shift_m,
        steer_in_odom,
    })
}

/// A* over a dense grid of entry costs (x100 of a free cell; 0 = closed), 8-connected without
/// corner cutting, with a consistent integer `heuristic`. The grid is dense and every cost is a
/// small integer, so the search keeps its state in flat arrays and its open list in a ring of
/// buckets indexed by f (Dial's queue: f never decreases under a consistent heuristic, and grows
/// by at most one edge cost plus one heuristic step per expansion). The generic A* of the
/// `pathfinding` crate (hash maps per node) measured 1.6-3x slower on the 400 x 400 bench.
fn grid_astar(
    costs: &[u32],
    width: usize,
    height: usize,
    start: usize,
    goal: usize,
    heuristic: impl Fn(usize) -> u64,
) -> Option<Vec<usize>> {
    let n = costs.len();
    if start >= n || goal >= n || width == 0 {
        return None;
    }
    let max_cost = u64::from(costs.iter().copied().max().unwrap_or(0));
    let ring = (max_cost * DIAGONAL_COST / 100 + DIAGONAL_COST + 1) as usize;
    let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); ring];
    let mut best = vec![u64::MAX; n];
    let mut parent = vec![u32::MAX; n];
    let mut closed = vec![false; n];
    best[start] = 0;
    let mut f_now = heuristic(start);
    buckets[(f_now as usize) % ring].push(start as u32);
    let mut queued = 1usize;
    let enterable = |c: usize, r: usize| costs[r * width + c] > 0;
    while queued > 0 {
        let slot = (f_now as usize) % ring;
        let Some(i) = buckets[slot].pop() else {
            f_now += 1;
            continue;
        };
        queued -= 1;
        let i = i as usize;
        // Skip stale entries: expanded already, or queued again with a lower f since.
        if closed[i] || best[i] + heuristic(i) != f_now {
            continue;
        }
        closed[i] = true;
        if i == goal {
            let mut path = vec![goal];
            let mut at = goal;
            while at != start {
                at = parent[at] as usize;
                path.push(at);
            }
            path.reverse();
            return Some(path);
        }
        let g = best[i];
        let (c, r) = (i % width, i / width);
        let left = c > 0 && enterable(c - 1, r);
        let right = c + 1 < width && enterable(c + 1, r);
        let up = r > 0 && enterable(c, r - 1);
        let down = r + 1 < height && enterable(c, r + 1);
        let moves = [
            (left, i.wrapping_sub(1), STEP_COST),
            (right, i + 1, STEP_COST),
            (up, i.wrapping_sub(width), STEP_COST),
            (down, i + width, STEP_COST),
            (left && up && enterable(c - 1, r - 1), i.wrapping_sub(width + 1), DIAGONAL_COST),
            (right && up && enterable(c + 1, r - 1), i.wrapping_sub(width).wrapping_add(1), DIAGONAL_COST),
            (left && down && enterable(c - 1, r + 1), (i + width).wrapping_sub(1), DIAGONAL_COST),
            (right && down && enterable(c + 1, r + 1), i + width + 1, DIAGONAL_COST),
        ];
        for (open_move, k, step) in moves {
            if !open_move || closed[k] {
                continue;
            }
            let ng = g + u64::from(costs[k]) * step / 100;
            if ng < best[k] {
                best[k] = ng;
                parent[k] = i as u32;
                let f = ng + heuristic(k);
                buckets[(f as usize) % ring].push(k as u32);
                queued += 1;
            }
        }
    }
    None
}

/// The farthest path point within `lookahead_m` of `position` that is in straight sight of it
/// (so steering at it does not cut a corner the path goes round); the next path point at least.
fn steer_point(
    points: &[[f64; 2]],
    position: [f64; 2],
    lookahead_m: f64,
    visible: &dyn Fn([f64; 2], [f64; 2]) -> bool,
) -> [f64; 2] {
    let mut best = points.get(1).or(points.first()).copied().unwrap_or(position);
    for p in points.iter().skip(2) {
        if (p[0] - position[0]).hypot(p[1] - position[1]) > lookahead_m || !visible(position, *p) {
            break;
        }
        best = *p;
    }
    best
}

/// The enterable cell nearest (by centre distance) to `index` within `radius_m`; among those within
/// a cell of the nearest, the one closest to the robot's cell `start`.
fn nearest_enterable(
    map: &Costmap,
    index: usize,
    start: usize,
    radius_m: f64,
    enterable: &dyn Fn(usize) -> bool,
) -> Option<usize> {
    let res = map.frame().resolution_m;
    let centre = map.cell_at(index);
    let from = map.cell_at(start);
    let reach = (radius_m / res).ceil() as i32;
    let mut found: Vec<(f64, usize)> = Vec::new();
    for dr in -reach..=reach {
        for dc in -reach..=reach {
            let d = f64::from(dr).hypot(f64::from(dc)) * res;
            if d > radius_m + 1e-9 {
                continue;
            }
            let cell = Cell { col: centre.col + dc, row: centre.row + dr };
            if let Some(k) = map.index_of(cell).filter(|&k| enterable(k)) {
                found.push((d, k));
            }
        }
    }
    let nearest = found.iter().map(|(d, _)| *d).fold(f64::INFINITY, f64::min);
    found.into_iter().filter(|(d, _)| *d <= nearest + res + 1e-9).map(|(_, k)| k).min_by(|&a, &b| {
        let da = f64::from(map.cell_at(a).col - from.col).hypot(f64::from(map.cell_at(a).row - from.row));
        let db = f64::from(map.cell_at(b).col - from.col).hypot(f64::from(map.cell_at(b).row - from.row));
        da.total_cmp(&db)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use vln_core::{MapFrame, Occupancy};

    fn room(width_m: f64, height_m: f64) -> OccupancyGrid {
        let frame = MapFrame::new(0.05, width_m, height_m).unwrap();
        OccupancyGrid::filled(
            frame,
            Cell { col: 0, row: 0 },
            frame.width_cells,
            frame.height_cells,
            Occupancy::Free,
        )
    }

    fn fill(grid: &mut OccupancyGrid, lo: [f64; 2], hi: [f64; 2], value: Occupancy) {
        let frame = grid.frame;
        let mut x = lo[0];
        while x <= hi[0] {
            let mut y = lo[1];
            while y <= hi[1] {
                if let Some(c) = grid.get_mut(frame.cell_of([x, y])) {
                    *c = value;
                }
                y += 0.025;
            }
            x += 0.025;
        }
    }

    /// Edge cost of one step between neighbouring cells, as the search charges it.
    fn edge(costs: &[u32], width: usize, a: usize, b: usize) -> u64 {
        let diagonal = a % width != b % width && a / width != b / width;
        u64::from(costs[b]) * if diagonal { DIAGONAL_COST } else { STEP_COST } / 100
    }

    proptest::proptest! {
        /// The bucket-queue A* finds paths exactly as cheap as a plain Bellman-Ford relaxation.
        #[test]
        fn grid_astar_is_optimal(cells in proptest::collection::vec(0u32..6, 144), start in 0usize..144, goal in 0usize..144) {
            let (w, h) = (12usize, 12usize);
            let mut costs: Vec<u32> = cells.iter().map(|&c| if c == 0 { 0 } else { 100 * c }).collect();
            costs[start] = costs[start].max(100);
            let gc = goal % w;
            let gr = goal / w;
            let heuristic = |i: usize| {
                let (dx, dy) = ((i % w).abs_diff(gc) as u64, (i / w).abs_diff(gr) as u64);
                DIAGONAL_COST * dx.min(dy) + STEP_COST * (dx.max(dy) - dx.min(dy))
            };
            let found = grid_astar(&costs, w, h, start, goal, heuristic);
            // Reference: relax every allowed move until nothing changes.
            let mut dist = vec![u64::MAX; w * h];
            dist[start] = 0;
            let mut changed = true;
            while changed {
                changed = false;
                for i in 0..w * h {
                    if dist[i] == u64::MAX { continue; }
                    let (c, r) = (i as i64 % w as i64, i as i64 / w as i64);
                    for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                        let (nc, nr) = (c + dc, r + dr);
                        if nc < 0 || nr < 0 || nc >= w as i64 || nr >= h as i64 { continue; }
                        let open = |cc: i64, rr: i64| costs[(rr * w as i64 + cc) as usize] > 0;
                        if !open(nc, nr) || (dc != 0 && dr != 0 && !(open(c + dc, r) && open(c, r + dr))) { continue; }
                        let k = (nr * w as i64 + nc) as usize;
                        let d = dist[i] + edge(&costs, w, i, k);
                        if d < dist[k] { dist[k] = d; changed = true; }
                    }
                }
            }
            match found {
                None => proptest::prop_assert_eq!(dist[goal], u64::MAX),
                Some(path) => {
                    proptest::prop_assert_eq!(path.first(), Some(&start));
                    proptest::prop_assert_eq!(path.last(), Some(&goal));
                    let cost: u64 = path.windows(2).map(|p| edge(&costs, w, p[0], p[1])).sum();
                    proptest::prop_assert_eq!(cost, dist[goal]);
                }
            }
        }
    }

    #[test]
    fn steer_point_is_the_farthest_visible_point_within_the_lookahead() {
        let pts = [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.1], [0.4, 0.2], [0.9, 0.2]];
        let all = |_: [f64; 2], _: [f64; 2]| true;
        assert_eq!(steer_point(&pts, [0.0, 0.0], 0.5, &all), [0.4, 0.2]);
        // A corner hides everything past (0.2, 0): steer at the corner.
        let hidden = |_: [f64; 2], b: [f64; 2]| b[1] == 0.0;
        assert_eq!(steer_point(&pts, [0.0, 0.0], 0.5, &hidden), [0.2, 0.0]);
        // At least the next point, even when it is beyond the look-ahead.
        assert_eq!(steer_point(&[[0.0, 0.0], [2.0, 0.0]], [0.0, 0.0], 0.5, &all), [2.0, 0.0]);
    }

    #[test]
    fn the_steering_point_is_at_least_a_step_away_when_the_path_is() {
        let points = vec![[0.0, 0.0], [0.1, 0.0], [0.2, 0.1], [0.3, 0.2], [0.5, 0.2]];
        let mut path = Path {
            points_in_odom: points.clone(),
            length_m: 0.6,
            unknown_cells: 0,
            goal_in_odom: [0.5, 0.2],
            goal_shift_m: 0.0,
            steer_in_odom: [0.1, 0.0],
        };
        path.steer_at_least([0.0, 0.0], 0.25);
        assert_eq!(path.steer_in_odom, [0.3, 0.2]);
        // Already far enough: unchanged; a path shorter than the step: unchanged.
        path.steer_at_least([0.0, 0.0], 0.25);
        assert_eq!(path.steer_in_odom, [0.3, 0.2]);
        path.steer_in_odom = [0.1, 0.0];
        path.steer_at_least([0.0, 0.0], 2.0);
        assert_eq!(path.steer_in_odom, [0.1, 0.0]);
    }

    #[test]
    fn clearance_cost_keeps_paths_off_obstacles_where_there_is_room() {
        // A pillar just right of the straight line: with the clearance cost the path bends further
        // away from it than the bare inflation requires.
        let mut g = room(6.0, 6.0);
        fill(&mut g, [0.9, -0.45], [1.1, -0.25], Occupancy::Obstacle);
        let bare = PlannerConfig { clearance_cost: 0.0, ..PlannerConfig::default() };
        let kept = PlannerConfig::default();
        let min_clearance = |cfg: &PlannerConfig| {
            let path = plan(&g, [0.0, 0.0], [2.0, 0.0], cfg).unwrap().unwrap();
            path.points_in_odom.iter().map(|p| (p[0] - 1.0).hypot(p[1] + 0.35)).fold(f64::INFINITY, f64::min)
        };
        let (b, k) = (min_clearance(&bare), min_clearance(&kept));
        assert!(b > 0.24 && k > b + 0.1, "bare {b}, with clearance cost {k}");
    }

    #[test]
    fn straight_path_on_an_empty_floor() {
        let g = room(6.0, 6.0);
        let path = plan(&g, [0.0, 0.0], [2.0, 0.0], &PlannerConfig::default()).unwrap().unwrap();
        assert!((path.length_m - 2.0).abs() < 0.05, "{}", path.length_m);
        assert_eq!(path.points_in_odom.last(), Some(&[2.0, 0.0]));
        assert_eq!(path.unknown_cells, 0);
    }

    #[test]
    fn path_goes_around_a_wall_and_keeps_clear_of_it() {
        let mut g = room(6.0, 6.0);
        fill(&mut g, [1.0, -1.0], [1.1, 1.0], Occupancy::Obstacle);
        let cfg = PlannerConfig::default();
        let path = plan(&g, [0.0, 0.0], [2.0, 0.0], &cfg).unwrap().unwrap();
        assert!(path.length_m > 2.5, "must detour, got {}", path.length_m);
        let frame = g.frame;
        for p in &path.points_in_odom[1..] {
            for (cell, occ) in g.iter() {
                if *occ == Occupancy::Obstacle {
                    let c = frame.cell_centre_in_odom(cell);
                    assert!(
                        (c[0] - p[0]).hypot(c[1] - p[1]) > cfg.robot_radius_m,
                        "{p:?} too close to {c:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn unknown_cost_trades_length_for_observed_floor() {
        // A band of unknown cells straight across the direct route, with an observed detour around
        // it: cheap unknown goes straight through, expensive unknown takes the detour, forbidden
        // unknown must detour.
        let mut g = room(6.0, 6.0);
        fill(&mut g, [0.8, -0.6], [1.2, 0.6], Occupancy::Unknown);
        let cheap = PlannerConfig { unknown_cost: 1.0, ..PlannerConfig::default() };
        let dear = PlannerConfig { unknown_cost: 20.0, ..PlannerConfig::default() };
        let banned = PlannerConfig { allow_unknown: false, ..PlannerConfig::default() };
        let through = plan(&g, [0.0, 0.0], [2.0, 0.0], &cheap).unwrap().unwrap();
        let around = plan(&g, [0.0, 0.0], [2.0, 0.0], &dear).unwrap().unwrap();
        let forced = plan(&g, [0.0, 0.0], [2.0, 0.0], &banned).unwrap().unwrap();
        assert!(through.unknown_cells > 0 && (through.length_m - 2.0).abs() < 0.1);
        assert_eq!(around.unknown_cells, 0);
        assert!(around.length_m > through.length_m + 0.2);
        assert_eq!(forced.unknown_cells, 0);
        // With unknown cells banned, a goal inside the unknown band snaps to observed floor.
        let snapped = plan(&g, [0.0, 0.0], [1.0, 0.0], &banned).unwrap().unwrap();
        assert!(snapped.goal_shift_m > 0.1);
    }

    #[test]
    fn blocked_goal_snaps_to_the_nearest_free_cell_or_is_reported() {
        let mut g = room(6.0, 6.0);
        fill(&mut g, [1.5, -0.3], [2.1, 0.3], Occupancy::Obstacle);
        let cfg = PlannerConfig::default();
        let path = plan(&g, [0.0, 0.0], [1.8, 0.0], &cfg).unwrap().unwrap();
        // Nearest enterable cell to (1.8, 0): just outside the box's inflation, which reaches
        // 0.24 m beyond its sides (the nearest sides are 0.3 m away from the goal).
        let [gx, gy] = path.goal_in_odom;
        let outside = !(1.3..=2.3).contains(&gx) || gy.abs() > 0.5;
        assert!(outside, "{gx} {gy}");
        assert!(path.goal_shift_m > 0.5 && path.goal_shift_m < 0.6, "{}", path.goal_shift_m);
        let frame = g.frame;
        assert_eq!(g.get(frame.cell_of(path.goal_in_odom)), Some(&Occupancy::Free));
        let strict = PlannerConfig { goal_snap_radius_m: 0.2, ..PlannerConfig::default() };
        assert_eq!(plan(&g, [0.0, 0.0], [1.8, 0.0], &strict).unwrap(), Err(PlanFailure::GoalBlocked));
    }

    #[test]
    fn enclosed_goal_is_unreachable() {
        let mut g = room(6.0, 6.0);
        // A closed ring of obstacles around (2, 0).
        fill(&mut g, [1.2, -0.8], [2.8, -0.7], Occupancy::Obstacle);
        fill(&mut g, [1.2, 0.7], [2.8, 0.8], Occupancy::Obstacle);
        fill(&mut g, [1.2, -0.8], [1.3, 0.8], Occupancy::Obstacle);
        fill(&mut g, [2.7, -0.8], [2.8, 0.8], Occupancy::Obstacle);
        let cfg = PlannerConfig::default();
        assert_eq!(plan(&g, [0.0, 0.0], [2.0, 0.0], &cfg).unwrap(), Err(PlanFailure::Unreachable));
    }

    #[test]
    fn robot_standing_in_the_inflation_band_can_leave_it() {
        let mut g = room(6.0, 6.0);
        fill(&mut g, [-0.5, 0.15], [2.0, 0.25], Occupancy::Obstacle); // wall 0.15 m to the left
        let path = plan(&g, [0.0, 0.0], [0.0, -1.0], &PlannerConfig::default()).unwrap().unwrap();
        assert!((path.length_m - 1.0).abs() < 0.1, "{}", path.length_m);
    }

    #[test]
    fn a_gap_narrower_than_the_inflation_is_crossed_only_as_a_recovery() {
        // Two walls with a 0.42 m gap (the footprint is 0.36 m across, the inflated one 0.48 m):
        // the goal beyond is reached through the gap only with the second try.
        let mut g = room(6.0, 6.0);
        fill(&mut g, [1.0, -3.0], [1.1, -0.21], Occupancy::Obstacle);
        fill(&mut g, [1.0, 0.21], [1.1, 3.0], Occupancy::Obstacle);
        let strict = PlannerConfig { squeeze_when_blocked: false, ..PlannerConfig::default() };
        assert_eq!(plan(&g, [0.0, 0.0], [2.0, 0.0], &strict).unwrap(), Err(PlanFailure::Unreachable));
        let path = plan(&g, [0.0, 0.0], [2.0, 0.0], &PlannerConfig::default()).unwrap().unwrap();
        assert!((path.length_m - 2.0).abs() < 0.15, "{}", path.length_m);
        // Closed walls stay closed.
        fill(&mut g, [1.0, -0.3], [1.1, 0.3], Occupancy::Obstacle);
        assert_eq!(
            plan(&g, [0.0, 0.0], [2.0, 0.0], &PlannerConfig::default()).unwrap(),
            Err(PlanFailure::Unreachable)
        );
    }
}
