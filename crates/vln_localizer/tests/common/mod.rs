//! Hand-built maps for the localizer's tests: a 20 m x 20 m frame, square landmark blobs.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use vln_core::{Cell, LabelGrid, LabelScore, MapFrame, Occupancy, OccupancyGrid, QueryAnswer};
use vln_localizer::{LocalizerError, MapQuery};

/// Label index the floor wins with in these maps (any non-landmark index).
pub const FLOOR: u16 = 7;

pub fn frame() -> MapFrame {
    MapFrame::new(0.05, 20.0, 20.0).unwrap()
}

/// A square blob of `label` centred at `centre` (odom metres) with half-size `half_m`.
#[derive(Debug, Clone, Copy)]
pub struct Blob {
    pub label: u16,
    pub centre: [f64; 2],
    pub half_m: f64,
}

pub fn blob(label: u16, centre: [f64; 2], half_m: f64) -> Blob {
    Blob { label, centre, half_m }
}

fn inside(b: &Blob, p: [f64; 2]) -> bool {
    (p[0] - b.centre[0]).abs() < b.half_m && (p[1] - b.centre[1]).abs() < b.half_m
}

/// The whole 400 x 400 frame observed: floor everywhere, blobs where given.
pub fn label_grid(blobs: &[Blob]) -> LabelGrid {
    let f = frame();
    let mut grid = LabelGrid::filled(f, Cell { col: 0, row: 0 }, f.width_cells, f.height_cells, None);
    for i in 0..grid.data.len() {
        let p = f.cell_centre_in_odom(grid.cell_at(i));
        let mut v = LabelScore { label: FLOOR, score: 0.3 };
        for b in blobs {
            if inside(b, p) {
                v = LabelScore { label: b.label, score: 0.9 };
            }
        }
        grid.data[i] = Some(v);
    }
    grid
}

/// Free everywhere, obstacles on the blobs and on extra obstacle squares.
pub fn occupancy(obstacles: &[Blob]) -> OccupancyGrid {
    let f = frame();
    let mut grid =
        OccupancyGrid::filled(f, Cell { col: 0, row: 0 }, f.width_cells, f.height_cells, Occupancy::Free);
    for i in 0..grid.data.len() {
        let p = f.cell_centre_in_odom(grid.cell_at(i));
        if obstacles.iter().any(|b| inside(b, p)) {
            grid.data[i] = Occupancy::Obstacle;
        }
    }
    grid
}

pub fn occupancy_at(grid: &OccupancyGrid, p: [f64; 2]) -> Occupancy {
    *grid.get(grid.frame.cell_of(p)).unwrap()
}

/// A map query that records the label lists it was asked for and answers with a grid that the
/// test can change between calls.
#[derive(Debug, Clone)]
pub struct Recorder {
    pub answer: LabelGrid,
    pub asked: Vec<Vec<String>>,
    pub fail: bool,
}

impl Recorder {
    pub fn new(answer: LabelGrid) -> Self {
        Self { answer, asked: Vec::new(), fail: false }
    }
}

impl MapQuery for Recorder {
    fn query(&mut self, labels: &[String], _scored: usize) -> Result<QueryAnswer, LocalizerError> {
        if self.fail {
            return Err(LocalizerError::Query("service unavailable".into()));
        }
        self.asked.push(labels.to_vec());
        Ok(QueryAnswer::best_only(self.answer.clone()))
    }
}
