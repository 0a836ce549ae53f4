//! Grounding one landmark macro-action on a 20 m x 20 m explored map, the issue's < 50 ms target,
//! measured on the real path and in its parts so each can be compared with its owner's numbers:
//!
//! - `ground_end_to_end/*`: what the localizer costs per step through [`Localizer::ground`]: the
//!   label list `[landmark, 40 defaults, other]` looked up in a text-embedding cache (as the
//!   mapper node's caching text encoder answers a repeated label; its own cost is measured by
//!   vln_models' `text_encoding` bench), the mapper's real [`VlMap::query`] at C = 512 over
//!   160,000 feature cells, DBSCAN, the choice, the goal and the move out of obstacles. Three
//!   cases: `uncached` (the map's label cache off: every cell scored against 42 labels, as the
//!   very first query of a run), `cached_10000_changed` (the node's steady state: 10,000 cells
//!   re-fused since the previous query) and `new_landmark_10000_changed` (the same, with a
//!   landmark never asked before, whose column is scored on every cell).
//! - `mapper_query/*`: `VlMap::query` alone, uncached (owned by vln_mapper).
//! - `cluster_and_goal/*`: the localizer's own part on the query's answer ([`Localizer::ground_on`]).
//!
//! `move_to_left_red_chair` asks for an attributed landmark: `evidence` grounding adds its noun
//! and the noun with the ten other colours (52 labels, 11 of them scored on every cell).
//!
//! The map's cells hold the embedding of the label of what lies there (as the ground-truth
//! semantic encoder writes them): floor everywhere, a few chairs, a table, a counter, a sofa, a
//! door, and a sprinkling of stray single chair cells that DBSCAN must drop. Embeddings are
//! deterministic unit vectors per label string (a C = 512 text tower is not needed to time a dot
//! product and an argmax).
// criterion_group! generates an undocumented function; a bench that cannot set up should stop.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use vln_core::{Cell, Occupancy, OccupancyGrid, Pose2, QueryAnswer};
use vln_localizer::{find_clusters, Grounding, Localizer, LocalizerConfig, LocalizerError, MapQuery};
use vln_mapper::{MapperConfig, VlMap};
use vln_parser::MacroAction;

/// Objects as (label, centre x, centre y, half size), metres in the odometry frame.
const OBJECTS: [(&str, f64, f64, f64); 10] = [
    ("chair", 3.0, 1.0, 0.3),
    ("chair", -4.0, 2.0, 0.3),
    ("chair", 6.0, -5.0, 0.4),
    ("chair", -7.0, -6.0, 0.25),
    ("table", 2.0, -3.0, 1.0),
    ("counter", -2.0, 6.0, 0.8),
    ("sofa", 8.0, 8.0, 1.5),
    ("door", 0.0, -8.0, 0.5),
    ("cabinet", 5.0, 5.0, 0.5),
    ("red chair", -3.0, -3.0, 0.3),
];

/// Map side, cells (20 m at 5 cm).
const SIDE: i32 = 400;

/// Feature channels, as LSeg / CLIP ViT-B/32.
const C: usize = 512;

/// A text-embedding cache: one deterministic unit vector per label string, made on first use.
#[derive(Default)]
struct TextCache(HashMap<String, Vec<f32>>);

impl TextCache {
    fn embedding(&mut self, label: &str) -> &[f32] {
        self.0.entry(label.to_owned()).or_insert_with(|| {
            // FNV-1a of the label seeds a linear congruential sequence of values in [-0.5, 0.5).
            let mut state = label
                .bytes()
                .fold(0xcbf2_9ce4_8422_2325_u64, |h, b| (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3));
            let v: Vec<f32> = (0..C)
                .map(|_| {
                    state =
                        state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                    (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
                })
                .collect();
            let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
            v.into_iter().map(|x| x / norm).collect()
        })
    }

    /// `labels x C`, row-major.
    fn encode(&mut self, labels: &[&str]) -> Vec<f32> {
        labels.iter().flat_map(|l| self.embedding(l).to_vec()).collect()
    }
}

/// The mapper seen from the localizer, in process: what the mapper node's query service does
/// (text embeddings from the cache, then the map's query).
struct MapperQuery<'a> {
    map: &'a VlMap,
    text: &'a mut TextCache,
}

impl MapQuery for MapperQuery<'_> {
    fn query(&mut self, labels: &[String], scored: usize) -> Result<QueryAnswer, LocalizerError> {
        let names: Vec<&str> = labels.iter().map(String::as_str).collect();
        let embeddings = self.text.encode(&names);
        self.map
            .query_scored(&embeddings, labels.len(), scored)
            .map_err(|e| LocalizerError::Query(e.to_string()))
    }
}

/// A fully observed 400 x 400-cell C = 512 map and its occupancy (objects are obstacles), with
/// the mapper's label cache on or off.
fn maps(text: &mut TextCache, cache: bool) -> (VlMap, OccupancyGrid) {
    let mut config = MapperConfig { feature_dim: C, ..MapperConfig::default() };
    if !cache {
        config.query_cache_labels = 0;
    }
    let mut map = VlMap::new(config).unwrap();
    let frame = map.frame();
    let origin = frame.origin_cell();
    let lo = Cell { col: origin.col - SIDE / 2, row: origin.row - SIDE / 2 };
    let mut occ = OccupancyGrid::filled(frame, lo, SIDE as u32, SIDE as u32, Occupancy::Free);
    let names: Vec<&str> = ["floor"].into_iter().chain(OBJECTS.iter().map(|o| o.0)).collect();
    let embeddings = text.encode(&names);
    let row = |k: usize| &embeddings[k * C..(k + 1) * C];
    let floor = row(0);
    for i in 0..occ.data.len() {
        let cell = occ.cell_at(i);
        let p = frame.cell_centre_in_odom(cell);
        let mut feature = if i % 997 == 0 { row(1) } else { floor };
        for (k, (_, x, y, half)) in OBJECTS.iter().enumerate() {
            if (p[0] - x).abs() < *half && (p[1] - y).abs() < *half {
                feature = row(k + 1);
                occ.data[i] = Occupancy::Obstacle;
            }
        }
        map.set_feature(cell, feature, 1).unwrap();
    }
    (map, occ)
}

fn bench(c: &mut Criterion) {
    let mut text = TextCache::default();
    let (map, occ) = maps(&mut text, false);
    assert_eq!(map.feature_cells(), (SIDE * SIDE) as usize);
    let (mut cached, _) = maps(&mut text, true);
    let localizer = Localizer::new(LocalizerConfig::default()).unwrap();
    let pose = Pose2::new(0.0, 0.0, 0.3);
    let actions = [
        (
            "move_to_left_chair",
            MacroAction::MoveToLeft { landmark: "chair".into(), near: None },
            vec!["chair"],
        ),
        // Evidence grounding of an attributed landmark: 12 more labels (the noun with the other
        // colours), whose per-cell scores come back with the answer, read on every chair.
        (
            "move_to_left_red_chair",
            MacroAction::MoveToLeft { landmark: "red chair".into(), near: None },
            vec!["red chair"],
        ),
        (
            "move_in_between_chair_table",
            MacroAction::MoveInBetween { landmark: "chair".into(), landmark2: "table".into() },
            vec!["chair", "table"],
        ),
    ];

    let mut group = c.benchmark_group("ground_end_to_end");
    group.sample_size(10);
    for (name, action, _) in &actions {
        let mut query = MapperQuery { map: &map, text: &mut text };
        // The check that the bench measures a success, not an early NotFound.
        let grounding = localizer.ground(action, pose, Some(&occ), &[], &mut query).unwrap();
        assert!(matches!(grounding, Grounding::Goal { .. }), "{name}: {grounding:?}");
        group.bench_function(BenchmarkId::new("C512_400x400_uncached", name), |b| {
            b.iter(|| localizer.ground(action, pose, Some(&occ), &[], &mut query).unwrap())
        });
    }
    // The node's steady state: the mapper's label cache holds the labels of earlier queries, and
    // the floor cells of a PATCH x PATCH square (10,000 cells, 5 m x 5 m: more than a camera
    // sees in half a second) were re-fused since the last query (untimed), as the frames between
    // two of the localizer's 2 Hz queries would do. The square moves on every query.
    const PATCH: usize = 100;
    let floor = text.embedding("floor").to_vec();
    let mut next = 0usize;
    let refuse = |map: &mut VlMap, next: &mut usize| {
        let side = SIDE as usize;
        let (col0, row0) = ((*next * PATCH) % side, (*next * PATCH / side * PATCH) % side);
        for row in row0..row0 + PATCH {
            for col in col0..col0 + PATCH {
                let i = row * side + col;
                if occ.data[i] == Occupancy::Free {
                    map.set_feature(occ.cell_at(i), &floor, 2).unwrap();
                }
            }
        }
        *next += 1;
    };
    for (name, action, _) in &actions {
        localizer
            .ground(action, pose, Some(&occ), &[], &mut MapperQuery { map: &cached, text: &mut text })
            .unwrap();
        group.bench_function(BenchmarkId::new("C512_400x400_cached_10000_changed", name), |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    refuse(&mut cached, &mut next);
                    let mut query = MapperQuery { map: &cached, text: &mut text };
                    let start = std::time::Instant::now();
                    let grounding = localizer.ground(action, pose, Some(&occ), &[], &mut query).unwrap();
                    total += start.elapsed();
                    assert!(matches!(grounding, Grounding::Goal { .. }), "{name}: {grounding:?}");
                }
                total
            })
        });
    }
    // A landmark the cache has never seen (a new step's "green chair", not among the defaults):
    // its column is scored on every cell. Each iteration names a new label and writes its
    // embedding into the first chair's cells (untimed, on top of the re-fused floor square).
    let chair_cells: Vec<Cell> = (0..occ.data.len())
        .map(|i| occ.cell_at(i))
        .filter(|&cell| {
            let p = cached.frame().cell_centre_in_odom(cell);
            let (_, x, y, half) = OBJECTS[0];
            (p[0] - x).abs() < half && (p[1] - y).abs() < half
        })
        .collect();
    let mut fresh = 0u32;
    group.bench_function(BenchmarkId::new("C512_400x400_new_landmark_10000_changed", "move_to_left"), |b| {
        b.iter_custom(|iters| {
            let mut total = std::time::Duration::ZERO;
            for _ in 0..iters {
                fresh += 1;
                let label = format!("chair number {fresh}");
                let embedding = text.embedding(&label).to_vec();
                for &cell in &chair_cells {
                    cached.set_feature(cell, &embedding, 1).unwrap();
                }
                refuse(&mut cached, &mut next);
                let action = MacroAction::MoveToLeft { landmark: label, near: None };
                let mut query = MapperQuery { map: &cached, text: &mut text };
                let start = std::time::Instant::now();
                let grounding = localizer.ground(&action, pose, Some(&occ), &[], &mut query).unwrap();
                total += start.elapsed();
                assert!(matches!(grounding, Grounding::Goal { .. }), "{grounding:?}");
            }
            total
        })
    });
    group.finish();

    let mut group = c.benchmark_group("mapper_query");
    group.sample_size(10);
    for (name, _, landmarks) in &actions {
        let list = localizer.label_list(landmarks).unwrap();
        let names: Vec<&str> = list.labels().iter().map(String::as_str).collect();
        let embeddings = text.encode(&names);
        let id = format!("C512_400x400_{}labels_uncached", names.len());
        group.bench_function(BenchmarkId::new(id, name), |b| {
            b.iter(|| map.query(&embeddings, names.len()).unwrap())
        });
    }
    group.finish();

    let mut group = c.benchmark_group("cluster_and_goal");
    for (name, action, landmarks) in &actions {
        let list = localizer.label_list(landmarks).unwrap();
        let names: Vec<&str> = list.labels().iter().map(String::as_str).collect();
        let answer = map.query_scored(&text.encode(&names), names.len(), list.scored_count()).unwrap();
        let grid = &answer.best;
        group.bench_function(BenchmarkId::new("400x400", name), |b| {
            b.iter(|| localizer.ground_on(action, pose, Some(&occ), &[], &answer, &list).unwrap())
        });
        if *name == "move_to_left_chair" {
            let cfg = &localizer.config().clustering;
            let clusters = find_clusters(grid, 0, cfg).unwrap();
            assert_eq!(clusters.len(), 4, "the four chairs, stray cells dropped");
            group.bench_function("find_clusters_400x400_chair", |b| {
                b.iter(|| find_clusters(grid, 0, cfg).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
