//! The top-down map frame of the paper: 5 cm cells, origin at the top-left corner of the initial
//! extent, x (columns) to the right, y (rows) down, the robot's start pose (the odometry origin)
//! at the centre cell facing +x. Cell indices are signed: when the robot leaves the initial
//! extent the map grows and cells left of or above it get negative indices, so indices never move.

use serde::{Deserialize, Serialize};

use crate::CoreError;

/// A grid cell: column (x right) and row (y down).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column index, increasing to the right (the robot's initial forward direction).
    pub col: i32,
    /// Row index, increasing downwards (the robot's initial right).
    pub row: i32,
}

/// The relation between the odometry frame (x forward, y left) and the map's cells.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapFrame {
    /// Cell edge, metres.
    pub resolution_m: f64,
    /// Columns of the initial extent.
    pub width_cells: u32,
    /// Rows of the initial extent.
    pub height_cells: u32,
}

impl MapFrame {
    /// A frame of `resolution_m` cells whose initial extent is `width_m` x `height_m`.
    pub fn new(resolution_m: f64, width_m: f64, height_m: f64) -> Result<Self, CoreError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(CoreError::InvalidResolution(resolution_m));
        }
        Ok(Self {
            resolution_m,
            width_cells: (width_m / resolution_m).round().max(1.0) as u32,
            height_cells: (height_m / resolution_m).round().max(1.0) as u32,
        })
    }

    /// The cell holding the odometry origin (the robot's start).
    pub fn origin_cell(&self) -> Cell {
        Cell { col: (self.width_cells / 2) as i32, row: (self.height_cells / 2) as i32 }
    }

    /// A point in the odometry frame in map metres (x right, y down from the top-left corner).
    pub fn map_from_odom(&self, point_in_odom: [f64; 2]) -> [f64; 2] {
        let o = self.origin_cell();
        let res = self.resolution_m;
        [(f64::from(o.col) + 0.5) * res + point_in_odom[0], (f64::from(o.row) + 0.5) * res - point_in_odom[1]]
    }

    /// A point in map metres expressed in the odometry frame.
    pub fn odom_from_map(&self, point_in_map: [f64; 2]) -> [f64; 2] {
        let o = self.origin_cell();
        let res = self.resolution_m;
        [point_in_map[0] - (f64::from(o.col) + 0.5) * res, (f64::from(o.row) + 0.5) * res - point_in_map[1]]
    }

    /// The cell containing a point of the odometry frame.
    pub fn cell_of(&self, point_in_odom: [f64; 2]) -> Cell {
        let [mx, my] = self.map_from_odom(point_in_odom);
        Cell { col: (mx / self.resolution_m).floor() as i32, row: (my / self.resolution_m).floor() as i32 }
    }

    /// The centre of a cell in the odometry frame.
    pub fn cell_centre_in_odom(&self, cell: Cell) -> [f64; 2] {
        let res = self.resolution_m;
        self.odom_from_map([(f64::from(cell.col) + 0.5) * res, (f64::from(cell.row) + 0.5) * res])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn robot_starts_at_the_centre_facing_plus_x() {
        let frame = MapFrame::new(0.05, 20.0, 20.0).unwrap();
        assert_eq!(frame.cell_of([0.0, 0.0]), Cell { col: 200, row: 200 });
        // Forward is +col, left is -row (y down).
        assert_eq!(frame.cell_of([1.0, 0.0]), Cell { col: 220, row: 200 });
        assert_eq!(frame.cell_of([0.0, 1.0]), Cell { col: 200, row: 180 });
        // Leaving the initial extent gives negative indices rather than an error.
        assert!(frame.cell_of([-11.0, 0.0]).col < 0);
        assert!(MapFrame::new(0.0, 1.0, 1.0).is_err());
    }

    proptest! {
        #[test]
        fn cell_centre_lies_in_its_cell(x in -30.0..30.0f64, y in -30.0..30.0f64) {
            let frame = MapFrame::new(0.05, 20.0, 20.0).unwrap();
            let cell = frame.cell_of([x, y]);
            let c = frame.cell_centre_in_odom(cell);
            prop_assert!((c[0] - x).abs() <= 0.025 + 1e-9 && (c[1] - y).abs() <= 0.025 + 1e-9);
            prop_assert_eq!(frame.cell_of(c), cell);
            let back = frame.odom_from_map(frame.map_from_odom([x, y]));
            prop_assert!((back[0] - x).abs() < 1e-9 && (back[1] - y).abs() < 1e-9);
        }
    }
}
