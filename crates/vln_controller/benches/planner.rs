//! Map-planner decision time on a 20 m x 20 m map (400 x 400 cells of 5 cm) with furniture-sized
//! obstacles; the target is under 20 ms per decision on one core. Each case is measured twice:
//! in wall time (criterion's default) and in the benchmark thread's CPU time, which stays
//! meaningful when other jobs share the machine's cores.

// criterion_group! generates an undocumented function.
#![allow(missing_docs)]

use std::hint::black_box;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use vln_controller::{ControllerConfig, Costmap, MapController};
use vln_core::{Cell, MapFrame, Occupancy, OccupancyGrid, Pose2};

/// A 20 m square map: observed floor in the middle 16 m, unknown around it, a border wall, a
/// regular scatter of 0.4-0.8 m boxes and a long wall with one door.
fn map() -> OccupancyGrid {
    let frame = MapFrame { resolution_m: 0.05, width_cells: 400, height_cells: 400 };
    let mut grid = OccupancyGrid::filled(frame, Cell { col: 0, row: 0 }, 400, 400, Occupancy::Unknown);
    for row in 40..360 {
        for col in 40..360 {
            if let Some(c) = grid.get_mut(Cell { col, row }) {
                *c = Occupancy::Free;
            }
        }
    }
    let mut set = |c0: i32, r0: i32, w: i32, h: i32| {
        for row in r0..r0 + h {
            for col in c0..c0 + w {
                if let Some(c) = grid.get_mut(Cell { col, row }) {
                    *c = Occupancy::Obstacle;
                }
            }
        }
    };
    set(38, 38, 324, 2);
    set(38, 360, 324, 2);
    set(38, 38, 2, 324);
    set(360, 38, 2, 324);
    // Boxes on a jittered lattice (deterministic).
    for i in 0..10 {
        for j in 0..10 {
            if (i * 7 + j * 3) % 4 == 0 {
                continue;
            }
            let c = 50 + i * 31 + (j * 13) % 9;
            let r = 50 + j * 31 + (i * 11) % 9;
            set(c, r, 8 + (i + j) % 9, 8 + (i * j) % 9);
        }
    }
    // A wall at col 300 with a door near the bottom.
    set(300, 40, 3, 280);
    grid
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, clock: &str) {
    let grid = map();
    let config = ControllerConfig::default();
    let start = Pose2::new(0.0, 0.0, 0.0);
    // Odom (0, 0) is cell (200, 200); the goal is 6.5 m ahead beyond the wall, 4 m to the left.
    let far_goal = [6.5, 4.0];
    let mut controller = MapController::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
    let first = controller.decide(start, far_goal, &grid).unwrap_or_else(|e| panic!("{e}"));
    assert!(!first.reason.is_terminal(), "benchmark goal must be reachable: {first:?}");
    c.bench_function(&format!("{clock}/planner_decision_400x400_far_goal"), |b| {
        b.iter(|| {
            let mut ctl = MapController::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
            black_box(ctl.decide(black_box(start), black_box(far_goal), &grid))
        })
    });
    c.bench_function(&format!("{clock}/costmap_build_400x400"), |b| {
        b.iter(|| {
            black_box(Costmap::build(&grid, &[[0.0, 0.0], far_goal], &config.planner).map(|m| m.width()))
        })
    });
    let near_goal = [2.0, -1.0];
    c.bench_function(&format!("{clock}/planner_decision_400x400_near_goal"), |b| {
        b.iter(|| {
            let mut ctl = MapController::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
            black_box(ctl.decide(black_box(start), black_box(near_goal), &grid))
        })
    });
    // Worst case: the goal is walled in, so A* explores every reachable cell before giving up.
    let mut closed = grid.clone();
    for row in 250..=290 {
        for col in 250..=290 {
            if row == 250 || row == 290 || col == 250 || col == 290 {
                if let Some(c) = closed.get_mut(Cell { col, row }) {
                    *c = Occupancy::Obstacle;
                }
            }
        }
    }
    let trapped = closed.frame.cell_centre_in_odom(Cell { col: 270, row: 270 });
    let verdict = controller.decide(start, trapped, &closed).unwrap_or_else(|e| panic!("{e}"));
    assert!(verdict.reason.is_terminal(), "worst case must be unreachable: {verdict:?}");
    c.bench_function(&format!("{clock}/planner_decision_400x400_unreachable"), |b| {
        b.iter(|| {
            let mut ctl = MapController::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
            black_box(ctl.decide(black_box(start), black_box(trapped), &closed))
        })
    });
}

/// CPU time of the calling thread, from /proc/thread-self/schedstat (nanoseconds on the CPU).
struct ThreadCpuTime;

fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or_else(|| panic!("cannot read /proc/thread-self/schedstat"))
}

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns().saturating_sub(start)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, value: &u64) -> f64 {
        *value as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NanosFormatter
    }
}

/// Shows nanoseconds as ms / us like criterion's wall-time output, marked as CPU time.
struct NanosFormatter;

impl ValueFormatter for NanosFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical >= 1e6 { (1e6, "ms cpu") } else { (1e3, "us cpu") };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, throughput: &Throughput, values: &mut [f64]) -> &'static str {
        let per = match throughput {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => *n as f64,
        };
        values.iter_mut().for_each(|v| *v = per * 1e9 / *v);
        "per cpu second"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns cpu"
    }
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "wall");
}

fn bench_cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench(c, "cpu");
}

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = bench_cpu
}
criterion_main!(wall, cpu);
