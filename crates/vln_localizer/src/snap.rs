//! Moving waypoints out of obstacles: the nearest free cell by breadth-first rings on the
//! occupancy grid (Chebyshev layers of the 8-connected grid, refined to the Euclidean nearest).

use vln_core::{Cell, Occupancy, OccupancyGrid};

use crate::LocalizerError;

/// How a waypoint was adjusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Snap {
    /// The waypoint was acceptable where it was (or outside the known map).
    Kept,
    /// Moved to the nearest free cell with the requested clearance.
    MovedClear,
    /// Moved to the nearest free cell; none with the clearance was within reach.
    MovedFree,
}

/// Parameters of [`snap_to_free`], in cells.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SnapParams {
    /// Obstacle-free radius wanted around the waypoint, cells.
    pub clearance_cells: i32,
    /// Search radius (Chebyshev), cells.
    pub max_radius_cells: i32,
    /// Also move waypoints that sit on unknown cells.
    pub snap_unknown: bool,
}

fn obstacle_within(grid: &OccupancyGrid, cell: Cell, radius: i32) -> bool {
    let r2 = radius * radius;
    for dr in -radius..=radius {
        for dc in -radius..=radius {
            if dr * dr + dc * dc > r2 {
                continue;
            }
            let c = Cell { col: cell.col + dc, row: cell.row + dr };
            if grid.get(c) == Some(&Occupancy::Obstacle) {
                return true;
            }
        }
    }
    false
}

/// Finds the Euclidean-nearest cell to `start` (other than needing no move) satisfying `accept`,
/// searching Chebyshev rings (the layers of an 8-connected BFS) up to `max_radius`.
fn nearest_matching(start: Cell, max_radius: i32, accept: &dyn Fn(Cell) -> bool) -> Option<Cell> {
    let mut best: Option<(i64, Cell)> = None;
    let mut stop_at = max_radius;
    let mut k = 0;
    while k <= stop_at {
        for dr in -k..=k {
            for dc in -k..=k {
                if dr.abs() != k && dc.abs() != k {
                    continue; // interior of the ring, visited in an earlier layer
                }
                let cell = Cell { col: start.col + dc, row: start.row + dr };
                let d2 = i64::from(dr) * i64::from(dr) + i64::from(dc) * i64::from(dc);
                if best.is_some_and(|(bd, _)| bd <= d2) || !accept(cell) {
                    continue;
                }
                best = Some((d2, cell));
            }
        }
        if let Some((d2, _)) = best {
            // A cell in a later ring can still be nearer by Euclidean distance only up to ring
            // ceil(sqrt(d2)); stop there.
            stop_at = stop_at.min((d2 as f64).sqrt().ceil() as i32);
        }
        k += 1;
    }
    best.map(|(_, c)| c)
}

/// The cell a waypoint at `cell` should move to, and how. Cells outside the grid are kept (nothing
/// is known there); obstacle cells (and unknown ones if asked) are moved to the nearest free cell
/// with `clearance_cells` of obstacle-free space around it, else to the nearest free cell; free
/// cells too close to an obstacle move to a clear cell if one is within reach.
pub fn snap_to_free(
    grid: &OccupancyGrid,
    cell: Cell,
    params: SnapParams,
) -> Result<(Cell, Snap), LocalizerError> {
    let Some(here) = grid.get(cell).copied() else {
        return Ok((cell, Snap::Kept));
    };
    let clearance = params.clearance_cells.max(0);
    let is_clear = |c: Cell| grid.get(c) == Some(&Occupancy::Free) && !obstacle_within(grid, c, clearance);
    let must_move = match here {
        Occupancy::Obstacle => true,
        Occupancy::Unknown => params.snap_unknown,
        Occupancy::Free => false,
    };
    if !must_move {
        if here == Occupancy::Free && !is_clear(cell) {
            if let Some(c) = nearest_matching(cell, params.max_radius_cells, &is_clear) {
                return Ok((c, Snap::MovedClear));
            }
        }
        return Ok((cell, Snap::Kept));
    }
    if let Some(c) = nearest_matching(cell, params.max_radius_cells, &is_clear) {
        return Ok((c, Snap::MovedClear));
    }
    let is_free = |c: Cell| grid.get(c) == Some(&Occupancy::Free);
    nearest_matching(cell, params.max_radius_cells, &is_free).map(|c| (c, Snap::MovedFree)).ok_or(
        LocalizerError::NoFreeCell { col: cell.col, row: cell.row, radius_cells: params.max_radius_cells },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use vln_core::MapFrame;

    fn grid(w: u32, h: u32, fill: Occupancy) -> OccupancyGrid {
        let frame = MapFrame::new(0.05, 5.0, 5.0).unwrap();
        OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, w, h, fill)
    }

    const P: SnapParams = SnapParams { clearance_cells: 0, max_radius_cells: 50, snap_unknown: false };

    #[test]
    fn obstacle_cell_moves_to_the_euclidean_nearest_free_cell() {
        let mut g = grid(30, 30, Occupancy::Obstacle);
        // Two free cells: (20, 10) at distance 5 in a straight line, (14, 14) at Chebyshev 4 but
        // Euclidean sqrt(32) > 5 from (10, 10). The straight one wins.
        *g.get_mut(Cell { col: 15, row: 10 }).unwrap() = Occupancy::Free;
        *g.get_mut(Cell { col: 14, row: 14 }).unwrap() = Occupancy::Free;
        let (c, how) = snap_to_free(&g, Cell { col: 10, row: 10 }, P).unwrap();
        assert_eq!(c, Cell { col: 15, row: 10 });
        assert_eq!(how, Snap::MovedClear);
    }

    #[test]
    fn clearance_is_preferred_and_free_is_the_fallback() {
        let mut g = grid(40, 10, Occupancy::Free);
        for row in 0..10 {
            *g.get_mut(Cell { col: 10, row }).unwrap() = Occupancy::Obstacle;
        }
        let p = SnapParams { clearance_cells: 3, ..P };
        let (c, how) = snap_to_free(&g, Cell { col: 10, row: 5 }, p).unwrap();
        assert_eq!(how, Snap::MovedClear);
        assert_eq!(c.row, 5);
        assert!(c.col == 6 || c.col == 14, "{c:?}");
        // Free but hugging the wall: moved to a clear cell.
        let (c, how) = snap_to_free(&g, Cell { col: 11, row: 5 }, p).unwrap();
        assert_eq!((c, how), (Cell { col: 14, row: 5 }, Snap::MovedClear));
        // Clearance impossible (a 1-cell corridor): nearest free cell instead.
        let mut g = grid(20, 20, Occupancy::Obstacle);
        *g.get_mut(Cell { col: 3, row: 3 }).unwrap() = Occupancy::Free;
        let (c, how) = snap_to_free(&g, Cell { col: 5, row: 5 }, p).unwrap();
        assert_eq!((c, how), (Cell { col: 3, row: 3 }, Snap::MovedFree));
    }

    #[test]
    fn unknown_and_outside_cells_are_kept_unless_asked() {
        let mut g = grid(10, 10, Occupancy::Unknown);
        *g.get_mut(Cell { col: 2, row: 2 }).unwrap() = Occupancy::Free;
        assert_eq!(
            snap_to_free(&g, Cell { col: 7, row: 7 }, P).unwrap(),
            (Cell { col: 7, row: 7 }, Snap::Kept)
        );
        assert_eq!(
            snap_to_free(&g, Cell { col: 70, row: 7 }, P).unwrap(),
            (Cell { col: 70, row: 7 }, Snap::Kept)
        );
        let p = SnapParams { snap_unknown: true, ..P };
        assert_eq!(
            snap_to_free(&g, Cell { col: 7, row: 7 }, p).unwrap(),
            (Cell { col: 2, row: 2 }, Snap::MovedClear)
        );
    }

    #[test]
    fn no_free_cell_in_reach_is_an_error() {
        let g = grid(10, 10, Occupancy::Obstacle);
        let err = snap_to_free(&g, Cell { col: 5, row: 5 }, P).unwrap_err();
        assert!(matches!(err, LocalizerError::NoFreeCell { .. }), "{err}");
    }

    proptest! {
        #[test]
        fn a_snapped_goal_is_never_inside_an_obstacle(
            cells in proptest::collection::vec(0u8..3, 24 * 24),
            col in -3i32..27, row in -3i32..27, clearance in 0i32..4,
        ) {
            let mut g = grid(24, 24, Occupancy::Unknown);
            for (v, c) in g.data.iter_mut().zip(cells) {
                *v = [Occupancy::Unknown, Occupancy::Free, Occupancy::Obstacle][usize::from(c)];
            }
            let any_free = g.data.contains(&Occupancy::Free);
            let p = SnapParams { clearance_cells: clearance, max_radius_cells: 60, snap_unknown: false };
            match snap_to_free(&g, Cell { col, row }, p) {
                Ok((c, _)) => prop_assert_ne!(g.get(c), Some(&Occupancy::Obstacle)),
                Err(_) => prop_assert!(!any_free),
            }
        }
    }
}
