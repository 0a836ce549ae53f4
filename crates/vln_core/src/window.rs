//! Dense rectangular windows over the map's cells: the occupancy layer and the per-cell label
//! answers that the mapper hands to the localizer and the controller.

use serde::{Deserialize, Serialize};

use crate::{Cell, MapFrame};

/// What is known of a cell's traversability.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Occupancy {
    /// Never observed.
    #[default]
    Unknown,
    /// Observed floor, no obstacle.
    Free,
    /// Observed obstacle between the floor margin and the robot's height.
    Obstacle,
}

/// The best label of an observed cell for one query.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LabelScore {
    /// Index into the query's label list.
    pub label: u16,
    /// Similarity of the cell's feature to that label's text embedding.
    pub score: f32,
}

/// A dense window of cells `[origin.col, origin.col + width) x [origin.row, origin.row + height)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridWindow<T> {
    /// How cells relate to the odometry frame.
    pub frame: MapFrame,
    /// The top-left cell of the window.
    pub origin: Cell,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major values, `width * height` of them.
    pub data: Vec<T>,
}

/// The occupancy layer.
pub type OccupancyGrid = GridWindow<Occupancy>;

/// Per-cell best labels of a query; `None` for unobserved cells.
pub type LabelGrid = GridWindow<Option<LabelScore>>;

impl<T: Clone> GridWindow<T> {
    /// A window filled with `value`.
    pub fn filled(frame: MapFrame, origin: Cell, width: u32, height: u32, value: T) -> Self {
        Self { frame, origin, width, height, data: vec![value; width as usize * height as usize] }
    }
}

impl<T> GridWindow<T> {
    /// The row-major index of `cell`, or `None` outside the window.
    pub fn index_of(&self, cell: Cell) -> Option<usize> {
        let c = i64::from(cell.col) - i64::from(self.origin.col);
        let r = i64::from(cell.row) - i64::from(self.origin.row);
        if c < 0 || r < 0 || c >= i64::from(self.width) || r >= i64::from(self.height) {
            return None;
        }
        Some(r as usize * self.width as usize + c as usize)
    }

    /// The cell at a row-major index.
    pub fn cell_at(&self, index: usize) -> Cell {
        let w = self.width.max(1) as usize;
        Cell { col: self.origin.col + (index % w) as i32, row: self.origin.row + (index / w) as i32 }
    }

    /// The value of `cell`, or `None` outside the window.
    pub fn get(&self, cell: Cell) -> Option<&T> {
        self.index_of(cell).and_then(|i| self.data.get(i))
    }

    /// The value of `cell` for writing, or `None` outside the window.
    pub fn get_mut(&mut self, cell: Cell) -> Option<&mut T> {
        self.index_of(cell).and_then(|i| self.data.get_mut(i))
    }

    /// Iterates over `(cell, value)` in row-major order.
    pub fn iter(&self) -> impl Iterator<Item = (Cell, &T)> + '_ {
        self.data.iter().enumerate().map(|(i, v)| (self.cell_at(i), v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trips_and_rejects_outside() {
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        let mut grid = OccupancyGrid::filled(frame, Cell { col: -3, row: 5 }, 4, 3, Occupancy::Unknown);
        let cell = Cell { col: -1, row: 6 };
        *grid.get_mut(cell).unwrap() = Occupancy::Obstacle;
        let i = grid.index_of(cell).unwrap();
        assert_eq!(grid.cell_at(i), cell);
        assert_eq!(grid.get(cell), Some(&Occupancy::Obstacle));
        assert_eq!(grid.get(Cell { col: 1, row: 6 }), None);
        assert_eq!(grid.get(Cell { col: -1, row: 4 }), None);
        assert_eq!(grid.iter().filter(|(_, v)| **v == Occupancy::Obstacle).count(), 1);
    }
}
