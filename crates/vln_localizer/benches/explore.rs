//! One exploration decision ([`find_frontiers`]: obstacle distance, the reachability search,
//! frontier pieces, their unknown area and hints, the scores) on a 30 m x 30 m map (600 x 600
//! cells at 5 cm), the issue's <= 20 ms target on one core. The map is a house-like grid of
//! 5 m rooms joined by 1 m doorways; `half_explored` leaves the rooms of one half never observed
//! (many frontiers, the search spread over half the map), `mostly_explored` leaves one room
//! unobserved (the search covers almost every cell). 40 landmark hint cells near one doorway.
// criterion_group! generates an undocumented function; a bench that cannot set up should stop.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid};
use vln_localizer::{find_frontiers, ExploreConfig};

const SIZE_M: f64 = 30.0;
const ROOM_M: f64 = 5.0;

/// Rooms of `ROOM_M` with walls 0.1 m thick and a 1 m doorway in the middle of each wall; a room
/// is observed when `observed(room_col, room_row)`.
fn house(observed: impl Fn(i32, i32) -> bool) -> OccupancyGrid {
    let frame = MapFrame::new(0.05, SIZE_M, SIZE_M).unwrap();
    let n = frame.width_cells;
    let mut grid = OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, n, n, Occupancy::Unknown);
    let cells_per_room = (ROOM_M / 0.05) as i32;
    for i in 0..grid.data.len() {
        let cell = grid.cell_at(i);
        let (rc, rr) = (cell.col / cells_per_room, cell.row / cells_per_room);
        if !observed(rc, rr) {
            continue;
        }
        let (lc, lr) = (cell.col % cells_per_room, cell.row % cells_per_room);
        let on_wall = lc < 2 || lr < 2;
        let mid = (cells_per_room / 2 - 10..cells_per_room / 2 + 10).contains(if lc < 2 { &lr } else { &lc });
        grid.data[i] = if on_wall && !mid { Occupancy::Obstacle } else { Occupancy::Free };
    }
    grid
}

fn bench(c: &mut Criterion) {
    let config = ExploreConfig::default();
    let half = house(|rc, _| rc < 3);
    let mostly = house(|rc, rr| !(rc == 5 && rr == 5));
    let robot = half.frame.cell_centre_in_odom(Cell { col: 250, row: 300 });
    let hints: Vec<[f64; 2]> = (0..40)
        .map(|i| half.frame.cell_centre_in_odom(Cell { col: 305 + i % 5, row: 300 + i / 5 }))
        .collect();
    // The decisions are real: frontiers exist and the best one is reachable.
    assert!(!find_frontiers(&half, robot, &hints, &[], &config).is_empty());
    assert!(!find_frontiers(&mostly, robot, &hints, &[], &config).is_empty());
    let mut group = c.benchmark_group("explore_30m_x_30m");
    group.bench_function("half_explored", |b| b.iter(|| find_frontiers(&half, robot, &hints, &[], &config)));
    group.bench_function("mostly_explored", |b| {
        b.iter(|| find_frontiers(&mostly, robot, &hints, &[], &config))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
