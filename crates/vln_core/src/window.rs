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

/// A map query's whole answer: each cell's best label, and for the query's first `scored` labels
/// (the landmarks and the labels they must be told apart from) every cell's score, so that a
/// decision about an object can weigh all of its cells rather than each cell's winner alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryAnswer {
    /// The best label of each cell.
    pub best: LabelGrid,
    /// How many of the query's first labels have their scores below.
    pub scored: usize,
    /// `scored` grids over `best`'s window, one per label, row-major, label after label; NaN
    /// for unobserved cells.
    pub scores: Vec<f32>,
}

impl QueryAnswer {
    /// An answer without per-label scores.
    pub fn best_only(best: LabelGrid) -> Self {
        Self { best, scored: 0, scores: Vec::new() }
    }

    /// Whether the sizes agree: `scored` grids of the window's size.
    pub fn is_consistent(&self) -> bool {
        let cells = self.best.width as usize * self.best.height as usize;
        self.best.data.len() == cells && self.scores.len() == self.scored * cells
    }

    /// The score of `label` (one of the first `scored`) at `cell`; `None` outside the window, for
    /// a label without scores, or for an unobserved cell.
    pub fn score(&self, label: u16, cell: Cell) -> Option<f32> {
        let label = usize::from(label);
        if label >= self.scored {
            return None;
        }
        let i = self.best.index_of(cell)?;
        let cells = self.best.width as usize * self.best.height as usize;
        self.scores.get(label * cells + i).copied().filter(|s| !s.is_nan())
    }
}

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

    #[test]
    fn an_answers_scores_are_looked_up_per_label_and_cell() {
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        let mut best = LabelGrid::filled(frame, Cell { col: 2, row: 3 }, 2, 2, None);
        best.data[1] = Some(LabelScore { label: 1, score: 0.9 });
        let nan = f32::NAN;
        let answer = QueryAnswer { best, scored: 2, scores: vec![nan, 0.4, nan, nan, nan, 0.9, nan, nan] };
        assert!(answer.is_consistent());
        let cell = Cell { col: 3, row: 3 };
        assert_eq!(answer.score(0, cell), Some(0.4));
        assert_eq!(answer.score(1, cell), Some(0.9));
        assert_eq!(answer.score(2, cell), None);
        assert_eq!(answer.score(0, Cell { col: 2, row: 3 }), None);
        assert_eq!(answer.score(0, Cell { col: 9, row: 9 }), None);
        assert!(!QueryAnswer { scored: 3, ..answer }.is_consistent());
    }
}
