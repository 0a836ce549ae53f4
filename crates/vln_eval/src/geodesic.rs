//! Shortest paths in the world's true free space, the `l` of SPL ([`crate::spl`]): from the world's
//! collision geometry, never from the robot's map.
//!
//! The floor is cut into square cells ([`CELL_M`], 5 cm); a cell is free when the robot's
//! collision disc fits at its centre (`vln_sim`'s collision clearance >= 0: walls, objects and the
//! room's border grown by the robot's radius). Dijkstra (crate `pathfinding`) searches the cells
//! 8-connected, a side step costing one cell and a diagonal sqrt(2) cells (a diagonal only where
//! both cells beside it are free, so no corner is cut). A path must reach the regions of
//! `stages` in order and end in the last one: the search is layered, its state (cell, index of the
//! next region to reach), and a cell in that region moves the state on to the next region at no
//! cost, which is exact (reaching a region as early as possible never costs anything).
//!
//! An 8-connected path is up to 8% longer than the straight line it stands for (at 22.5 deg off an
//! axis), and its corners are cell centres that stand off the obstacles they go round; both would
//! make every SPL look better than it is. The grid path is therefore refined before its length is
//! taken, every step keeping it collision-free by the simulator's exact sweep of the disc and never
//! lengthening it: straightened (the shortest polyline through a subsequence of its points whose
//! legs the disc drives straight, never skipping the point where a region was reached), then a few
//! times over: a corner added halfway along each leg, the path pulled taut (each free corner moved
//! towards the line joining its neighbours as far as its legs stay clear; each point where a region
//! was reached, and the end, moved within its region to where its legs are shortest), and
//! straightened again. Round the 0.9 m doorway of `tests/spl.rs` the result is 2 cm longer than the
//! exact geodesic (the grid path 28 cm), never shorter.

use std::f64::consts::SQRT_2;

use pathfinding::prelude::dijkstra;
use vln_sim::collision::CollisionWorld;
use vln_sim::World;

use crate::score::GoalRegion;

/// Side of a cell of the free-space grid, metres.
pub const CELL_M: f64 = 0.05;

/// The world's free space for a robot disc of a given radius, on a grid of square cells.
#[derive(Debug, Clone)]
pub struct FreeSpace {
    collision: CollisionWorld,
    cell_m: f64,
    cols: usize,
    rows: usize,
    free: Vec<bool>,
}

/// A shortest path found by [`FreeSpace::shortest_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct ShortestPath {
    /// Length of the refined path (the polyline through `waypoints`), metres.
    pub length_m: f64,
    /// Length of the 8-connected grid path before refining, from the centre of the start's cell
    /// to the centre of the first cell in the last region, metres.
    pub grid_length_m: f64,
    /// The refined path, world frame, metres: the start (or the free cell it starts from) first,
    /// a point of the last region last.
    pub waypoints: Vec<[f64; 2]>,
}

/// The eight neighbours of a cell: column step, row step, diagonal.
const NEIGHBOURS: [(isize, isize, bool); 8] = [
    (1, 0, false),
    (-1, 0, false),
    (0, 1, false),
    (0, -1, false),
    (1, 1, true),
    (1, -1, true),
    (-1, 1, true),
    (-1, -1, true),
];

impl FreeSpace {
    /// The free cells of `world` (cells of `cell_m`, > 0) for a robot disc of `robot_radius_m`.
    pub fn new(world: &World, robot_radius_m: f64, cell_m: f64) -> Self {
        let collision = CollisionWorld::new(world, robot_radius_m);
        let cell_m = if cell_m.is_finite() && cell_m > 0.0 { cell_m } else { CELL_M };
        let count = |size: f64| (size / cell_m).ceil().max(0.0) as usize;
        let (cols, rows) = (count(world.size_m[0]), count(world.size_m[1]));
        let mut space = Self { collision, cell_m, cols, rows, free: Vec::new() };
        // A cell whose centre lies beyond the room's edge has negative clearance: blocked.
        space.free = (0..cols * rows).map(|i| space.is_free(space.centre(i))).collect();
        space
    }

    /// The side of a cell, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// Whether the robot's disc fits at the world point `p` (the exact geometry, not the grid).
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        self.collision.clearance_m(p) >= 0.0
    }

    /// The centre of cell `i` (row-major, row 0 along y = 0), world frame.
    fn centre(&self, i: usize) -> [f64; 2] {
        let (col, row) = (i % self.cols.max(1), i / self.cols.max(1));
        [(col as f64 + 0.5) * self.cell_m, (row as f64 + 0.5) * self.cell_m]
    }

    /// The free cell the search starts from for the world point `p`: the cell holding `p` when it
    /// is free, else the free cell whose centre is nearest to `p`.
    fn start_cell(&self, p: [f64; 2]) -> Option<usize> {
        let (col, row) = ((p[0] / self.cell_m).floor(), (p[1] / self.cell_m).floor());
        if col >= 0.0 && row >= 0.0 && (col as usize) < self.cols && (row as usize) < self.rows {
            let i = row as usize * self.cols + col as usize;
            if self.free[i] {
                return Some(i);
            }
        }
        let distance = |i: usize| {
            let c = self.centre(i);
            (c[0] - p[0]).hypot(c[1] - p[1])
        };
        (0..self.free.len()).filter(|&i| self.free[i]).min_by(|&a, &b| distance(a).total_cmp(&distance(b)))
    }

    /// The neighbour of cell `i` by (`dc`, `dr`), if it is on the grid and free (and, for a
    /// diagonal, both cells beside the step are free too).
    fn step(&self, i: usize, dc: isize, dr: isize, diagonal: bool) -> Option<usize> {
        let (col, row) = ((i % self.cols) as isize, (i / self.cols) as isize);
        let at = |c: isize, r: isize| {
            (c >= 0 && r >= 0 && (c as usize) < self.cols && (r as usize) < self.rows)
                .then(|| r as usize * self.cols + c as usize)
                .filter(|&j| self.free[j])
        };
        let to = at(col + dc, row + dr)?;
        if diagonal && (at(col + dc, row).is_none() || at(col, row + dr).is_none()) {
            return None;
        }
        Some(to)
    }

    /// Whether the robot's disc moves from `a` to `b` in a straight line without touching anything.
    fn in_sight(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let d = (b[0] - a[0]).hypot(b[1] - a[1]);
        d <= f64::EPSILON || self.collision.sweep(a, [(b[0] - a[0]) / d, (b[1] - a[1]) / d], d).1.is_none()
    }

    /// The shortest path from `start` that passes through each region of `stages` in order and
    /// ends in the last one (a cell counts as in a region when its centre is, and it is free);
    /// `None` when there is no such path in the free space (or no stage). A start whose cell is
    /// blocked starts from the nearest free cell.
    pub fn shortest_path(&self, start: [f64; 2], stages: &[&GoalRegion]) -> Option<ShortestPath> {
        let last = stages.len().checked_sub(1)?;
        let from = self.start_cell(start)?;
        let masks: Vec<Vec<bool>> = stages
            .iter()
            .map(|region| {
                (0..self.free.len()).map(|i| self.free[i] && region.contains(self.centre(i))).collect()
            })
            .collect();
        // Reaching the next region moves on to the one after it, at no cost.
        let advance = |cell: usize, mut next: usize| {
            while next < last && masks[next][cell] {
                next += 1;
            }
            next
        };
        // Integer costs (micrometres): Dijkstra needs a total order.
        let side = (self.cell_m * 1e6).round() as u64;
        let diagonal = (self.cell_m * SQRT_2 * 1e6).round() as u64;
        let (cells, cost) = dijkstra(
            &(from, advance(from, 0)),
            |&(cell, next)| {
                NEIGHBOURS.iter().filter_map(move |&(dc, dr, diag)| {
                    let to = self.step(cell, dc, dr, diag)?;
                    Some(((to, advance(to, next)), if diag { diagonal } else { side }))
                })
            },
            |&(cell, next)| next == last && masks[last][cell],
        )?;
        // From the start itself when the disc fits there (its cell's centre stands for it in the
        // search), else from the free cell the search began from.
        let first = if self.is_free(start) { start } else { self.centre(from) };
        let n = cells.len();
        let mut points = Vec::with_capacity(n);
        let mut pins = Vec::with_capacity(n);
        for (k, &(cell, next)) in cells.iter().enumerate() {
            points.push(if k == 0 { first } else { self.centre(cell) });
            // the regions reached at this point (the end: the final one too) must keep it
            pins.push(if k == 0 {
                Pin::Fixed
            } else {
                let reached = cells[k - 1].1..if k + 1 == n { last + 1 } else { next };
                if reached.is_empty() {
                    Pin::Free
                } else {
                    Pin::In(reached)
                }
            });
        }
        let (mut waypoints, mut pins) = self.straighten(&points, &pins);
        let taut = Taut { space: self, stages };
        // Corners of cell centres stand off the obstacles they go round, and one corner may stand
        // for two (both ends of a door jamb): a corner added halfway along each leg, the path
        // pulled taut, and straightened again over its new points (which turns a long leg round
        // its start at once), a few times over.
        for _ in 0..4 {
            (waypoints, pins) = subdivide(&waypoints, &pins);
            taut.pull(&mut waypoints, &pins);
            (waypoints, pins) = self.straighten(&waypoints, &pins);
        }
        Some(ShortestPath { length_m: length(&waypoints), grid_length_m: cost as f64 * 1e-6, waypoints })
    }

    /// The shortest polyline through a subsequence of `points` (from the first to the last, each
    /// leg one the disc drives straight without touching anything) that keeps every pinned point,
    /// with the pins of its points. Consecutive points are always a leg (neighbouring free cells),
    /// so there is one.
    fn straighten(&self, points: &[[f64; 2]], pins: &[Pin]) -> (Vec<[f64; 2]>, Vec<Pin>) {
        let Some(&first) = points.first() else { return (Vec::new(), Vec::new()) };
        let (mut out, mut out_pins) = (vec![first], vec![pins[0].clone()]);
        let mut from = 0;
        for to in (1..points.len()).filter(|&i| pins[i] != Pin::Free) {
            let piece = self.in_sight_shortest(&points[from..=to]);
            let corners = piece.len().saturating_sub(2);
            out.extend(piece.into_iter().skip(1));
            out_pins.extend(std::iter::repeat_n(Pin::Free, corners).chain(std::iter::once(pins[to].clone())));
            from = to;
        }
        (out, out_pins)
    }

    /// [`FreeSpace::straighten`] between two pinned points: a shortest path over the legs in sight
    /// (dynamic programming in the order of the points).
    fn in_sight_shortest(&self, points: &[[f64; 2]]) -> Vec<[f64; 2]> {
        let n = points.len();
        let mut best = vec![f64::INFINITY; n];
        let mut previous = vec![0; n];
        best[0] = 0.0;
        for j in 1..n {
            for i in 0..j {
                let through = best[i] + distance(points[i], points[j]);
                // the cheap test first: the sweep only for a leg that would shorten the path
                if through < best[j] && (i + 1 == j || self.in_sight(points[i], points[j])) {
                    best[j] = through;
                    previous[j] = i;
                }
            }
        }
        let mut path = vec![points[n - 1]];
        let mut at = n - 1;
        while at > 0 {
            at = previous[at];
            path.push(points[at]);
        }
        path.reverse();
        path
    }
}

/// What a point of a path may do while the path is pulled taut.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Pin {
    /// Go anywhere its legs stay in sight.
    Free,
    /// Stay (the start).
    Fixed,
    /// Stay in these regions of the stages (where they were reached; the last point is in the
    /// final region).
    In(std::ops::Range<usize>),
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}

fn length(path: &[[f64; 2]]) -> f64 {
    path.windows(2).map(|w| distance(w[0], w[1])).sum()
}

/// `path` with a free corner added halfway along each leg.
fn subdivide(path: &[[f64; 2]], pins: &[Pin]) -> (Vec<[f64; 2]>, Vec<Pin>) {
    let mut out = Vec::with_capacity(2 * path.len());
    let mut out_pins = Vec::with_capacity(2 * path.len());
    for (i, (&p, pin)) in path.iter().zip(pins).enumerate() {
        if i > 0 {
            let a = path[i - 1];
            out.push([0.5 * (a[0] + p[0]), 0.5 * (a[1] + p[1])]);
            out_pins.push(Pin::Free);
        }
        out.push(p);
        out_pins.push(pin.clone());
    }
    (out, out_pins)
}

/// Pulls a collision-free path taut: every move shortens it and keeps its legs in sight.
struct Taut<'a> {
    space: &'a FreeSpace,
    stages: &'a [&'a GoalRegion],
}

impl Taut<'_> {
    /// Pass after pass until the path stops getting shorter: a free corner moves towards the line
    /// joining its neighbours as far as both legs stay in sight (bisection on the exact sweep), so
    /// that it settles against the obstacle it goes round; a point pinned to regions moves within
    /// them to where its legs are shortest (a pattern search), so that the path ends where it
    /// enters the goal region rather than at the centre of a cell inside it.
    fn pull(&self, path: &mut [[f64; 2]], pins: &[Pin]) {
        for _ in 0..50 {
            let before = length(path);
            for i in 1..path.len() {
                let (a, b) = (path[i - 1], path.get(i + 1).copied());
                path[i] = match (&pins[i], b) {
                    (Pin::Free, Some(b)) => self.towards_chord(a, path[i], b),
                    (Pin::In(range), b) => self.within(range.clone(), a, path[i], b),
                    _ => continue,
                };
            }
            if before - length(path) < 1e-4 {
                break;
            }
        }
    }

    fn fits(&self, a: [f64; 2], c: [f64; 2], b: Option<[f64; 2]>) -> bool {
        self.space.in_sight(a, c) && b.is_none_or(|b| self.space.in_sight(c, b))
    }

    /// The corner `p` between `a` and `b` moved towards the nearest point of the segment a-b.
    fn towards_chord(&self, a: [f64; 2], p: [f64; 2], b: [f64; 2]) -> [f64; 2] {
        let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
        let t = (ab[0] * ap[0] + ab[1] * ap[1]) / (ab[0] * ab[0] + ab[1] * ab[1]);
        if !t.is_finite() {
            return p;
        }
        let t = t.clamp(0.0, 1.0);
        let q = [a[0] + t * ab[0], a[1] + t * ab[1]];
        let at = |s: f64| [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])];
        if self.fits(a, q, Some(b)) {
            return q;
        }
        // The whole way along p-q shortens the path (its length is convex there, least at q).
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..12 {
            let mid = 0.5 * (lo + hi);
            if self.fits(a, at(mid), Some(b)) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        at(lo)
    }

    /// The point `p` (after `a`, before `b` if any) moved within the regions `range` of the stages
    /// to where its legs are shortest: steps of 4 cm down to 1 mm in eight directions.
    fn within(
        &self,
        range: std::ops::Range<usize>,
        a: [f64; 2],
        mut p: [f64; 2],
        b: Option<[f64; 2]>,
    ) -> [f64; 2] {
        let regions = &self.stages[range];
        let cost = |c: [f64; 2]| distance(a, c) + b.map_or(0.0, |b| distance(c, b));
        let mut step = 0.04;
        while step >= 0.001 {
            loop {
                let best = (0..8)
                    .map(|k| {
                        let angle = f64::from(k) * std::f64::consts::FRAC_PI_4;
                        [p[0] + step * angle.cos(), p[1] + step * angle.sin()]
                    })
                    .filter(|&c| cost(c) < cost(p) - 1e-9)
                    .filter(|&c| regions.iter().all(|r| r.contains(c)) && self.fits(a, c, b))
                    .min_by(|&x, &y| cost(x).total_cmp(&cost(y)));
                match best {
                    Some(c) => p = c,
                    None => break,
                }
            }
            step *= 0.5;
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m x 4 m room cut at x = 3 by a wall 0.1 m thick, with a 0.9 m doorway at y in
    /// [3.0, 3.9]: the wall runs from y = 0 to 3.0, and from 3.9 to the north wall.
    fn two_rooms() -> World {
        World::from_yaml_str(
            "name: two rooms\nsize: [6.0, 4.0]\nwall_height: 2.5\nfloor_colour: [170, 160, 150]\n\
             wall_colour: [225, 225, 220]\nwalls:\n  - {from: [3.0, 0.0], to: [3.0, 3.0], thickness: 0.1}\n\
             \x20 - {from: [3.0, 3.9], to: [3.0, 4.0], thickness: 0.1}\nobjects: []\n",
        )
        .unwrap()
    }

    #[test]
    fn the_grid_knows_walls_and_the_border() {
        let space = FreeSpace::new(&two_rooms(), 0.18, CELL_M);
        assert_eq!((space.cols, space.rows), (120, 80));
        assert!(space.is_free([1.0, 1.0]));
        assert!(!space.is_free([3.0, 1.0]), "in the wall");
        assert!(!space.is_free([2.85, 1.0]), "the disc overlaps the wall");
        assert!(space.is_free([2.75, 1.0]));
        assert!(!space.is_free([0.1, 1.0]), "the disc overlaps the border");
        assert!(space.is_free([3.0, 3.45]), "in the doorway");
    }

    #[test]
    fn a_free_straight_line_is_its_own_length() {
        let space = FreeSpace::new(&two_rooms(), 0.18, CELL_M);
        let goal = GoalRegion::Disc { centre: [2.0, 2.2], radius_m: 0.1 };
        let path = space.shortest_path([0.5, 0.7], &[&goal]).unwrap();
        // 1.5 m east and 1.5 m north, ending within a cell of the disc's edge
        let straight = 1.5f64.hypot(1.5);
        assert!(path.length_m <= straight && path.length_m > straight - 0.1 - CELL_M, "{path:?}");
        assert!(path.grid_length_m + CELL_M >= path.length_m, "{path:?}");
    }

    #[test]
    fn straightening_keeps_the_region_points_and_shortens_off_axis_lines() {
        let space = FreeSpace::new(&two_rooms(), 0.18, CELL_M);
        // 22.5 deg off the x axis: the 8-connected grid is about 8% long, the straightened path not
        let goal = GoalRegion::Disc { centre: [2.5, 0.5 + 2.0 * 0.4142], radius_m: 0.05 };
        let path = space.shortest_path([0.5, 0.5], &[&goal]).unwrap();
        let straight = 2.0f64.hypot(0.8284);
        assert!(path.grid_length_m > 1.05 * straight, "{path:?}");
        assert!((path.length_m - straight).abs() < 0.06, "{path:?}");
        assert_eq!(path.waypoints.first(), Some(&[0.5, 0.5]));
    }

    #[test]
    fn a_blocked_start_starts_from_the_nearest_free_cell() {
        let space = FreeSpace::new(&two_rooms(), 0.18, CELL_M);
        let goal = GoalRegion::Disc { centre: [1.0, 2.0], radius_m: 0.2 };
        let path = space.shortest_path([0.05, 2.0], &[&goal]).unwrap();
        let first = path.waypoints[0];
        assert!(space.is_free(first) && (first[0] - 0.2).abs() < CELL_M, "{first:?}");
        assert!((path.length_m - 0.6).abs() < CELL_M, "{path:?}");
    }
}
