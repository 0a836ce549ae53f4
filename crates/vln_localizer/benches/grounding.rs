//! Grounding one landmark macro-action on a 20 m x 20 m explored map (400 x 400 cells, a few
//! landmark blobs among other labels): clustering plus goal, the issue's < 50 ms target.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use vln_core::{Cell, LabelGrid, LabelScore, MapFrame, Occupancy, OccupancyGrid, Pose2};
use vln_localizer::{find_clusters, FixedAnswer, Localizer, LocalizerConfig};
use vln_parser::MacroAction;

/// Blobs as (label, centre x, centre y, half size), metres in the odometry frame.
const BLOBS: [(u16, f64, f64, f64); 9] = [
    (0, 3.0, 1.0, 0.3),
    (0, -4.0, 2.0, 0.3),
    (0, 6.0, -5.0, 0.4),
    (0, -7.0, -6.0, 0.25),
    (5, 2.0, -3.0, 1.0),
    (12, -2.0, 6.0, 0.8),
    (26, 8.0, 8.0, 1.5),
    (3, 0.0, -8.0, 0.5),
    (9, 5.0, 5.0, 0.5),
];

fn maps() -> (LabelGrid, OccupancyGrid) {
    let frame = MapFrame::new(0.05, 20.0, 20.0).unwrap();
    let origin = Cell { col: 0, row: 0 };
    let mut labels = LabelGrid::filled(frame, origin, 400, 400, None);
    let mut occ = OccupancyGrid::filled(frame, origin, 400, 400, Occupancy::Free);
    for i in 0..labels.data.len() {
        let p = frame.cell_centre_in_odom(labels.cell_at(i));
        // Floor (label 1) with a sprinkling of stray single landmark cells (noise DBSCAN drops).
        let stray = i % 997 == 0;
        let mut v = LabelScore { label: if stray { 0 } else { 1 }, score: 0.3 };
        for (label, x, y, half) in BLOBS {
            if (p[0] - x).abs() < half && (p[1] - y).abs() < half {
                v = LabelScore { label, score: 0.8 };
                occ.data[i] = Occupancy::Obstacle;
            }
        }
        labels.data[i] = Some(v);
    }
    (labels, occ)
}

fn bench(c: &mut Criterion) {
    let (labels, occ) = maps();
    let localizer = Localizer::new(LocalizerConfig::default()).unwrap();
    let pose = Pose2::new(0.0, 0.0, 0.3);
    let action = MacroAction::MoveToLeft { landmark: "chair".into() };
    let list = localizer.label_list(&["chair"]).unwrap();
    c.bench_function("ground_move_to_left_400x400", |b| {
        b.iter(|| localizer.ground_on(&action, pose, Some(&occ), &[], &labels, &list).unwrap())
    });
    let mut answer = FixedAnswer(labels.clone());
    c.bench_function("ground_via_query_move_to_left_400x400", |b| {
        b.iter(|| localizer.ground(&action, pose, Some(&occ), &[], &mut answer).unwrap())
    });
    let between = MacroAction::MoveInBetween { landmark: "chair".into(), landmark2: "table".into() };
    let list2 = localizer.label_list(&["chair", "table"]).unwrap();
    let mut labels2 = labels.clone();
    for v in labels2.data.iter_mut().flatten() {
        if v.label == 5 {
            v.label = 1; // the table of the list [chair, table, ...] is index 1; floor moves away
        } else if v.label == 1 {
            v.label = 7;
        }
    }
    c.bench_function("ground_in_between_400x400", |b| {
        b.iter(|| localizer.ground_on(&between, pose, Some(&occ), &[], &labels2, &list2).unwrap())
    });
    let cfg = LocalizerConfig::default().clustering;
    c.bench_function("find_clusters_400x400", |b| b.iter(|| find_clusters(&labels, 0, &cfg).unwrap()));
}

criterion_group!(benches, bench);
criterion_main!(benches);
