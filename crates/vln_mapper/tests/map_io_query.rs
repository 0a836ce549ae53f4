//! Save / load, label queries on hand-made maps, and bad inputs that must leave the map unchanged.

mod common;

use proptest::prelude::*;
use rand::Rng;
use vln_core::{CameraMount, Cell, Intrinsics, LabelScore, Pose2, Stamp};
use vln_mapper::{
    check_color_matches_depth, label_colour, DepthFrame, DepthImage, FeatureImage, MapError, MapperConfig,
    PoseBuffer, VlMap, UNOBSERVED_COLOUR,
};

const DIM: usize = 8;

fn built_map() -> Result<VlMap, MapError> {
    let k = Intrinsics::D435_640X480.scaled_to(80, 60);
    let mount = CameraMount::default();
    let depth = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let mut map = VlMap::new(MapperConfig { feature_dim: DIM, ..MapperConfig::default() })?;
    let mut rng = common::rng(3);
    for pose in [Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.2, 0.4, 0.5), Pose2::new(-1.0, 0.0, 3.0)] {
        let frame = DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, pose);
        map.integrate_depth(&frame)?;
        let data: Vec<f32> = (0..DIM * 20 * 15).map(|_| rng.gen_range(-1.0..1.0)).collect();
        map.fuse_features(
            &frame,
            &FeatureImage { channels: DIM, height: 15, width: 20, data: &data, grid: None },
        )?;
    }
    Ok(map)
}

#[test]
fn save_then_load_gives_an_identical_map() {
    let map = built_map().unwrap();
    assert!(map.feature_cells() > 100);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.vlmap");
    map.save(&path).unwrap();
    let loaded = VlMap::load(&path).unwrap();
    assert_eq!(loaded, map);
    assert_eq!(loaded.occupancy_grid(), map.occupancy_grid());
    for rec in map.records() {
        assert_eq!(loaded.record(rec.cell), Some(rec));
        assert_eq!(loaded.feature(rec.cell), map.feature(rec.cell));
    }
    let text: Vec<f32> = (0..3 * DIM).map(|i| (i as f32 * 0.37).sin()).collect();
    assert_eq!(loaded.query(&text, 3).unwrap(), map.query(&text, 3).unwrap());
    // A loaded map keeps growing like the original.
    let mut a = map.clone();
    let mut b = loaded;
    let feat = vec![0.25f32; DIM];
    a.set_feature(Cell { col: -40, row: 900 }, &feat, 2).unwrap();
    b.set_feature(Cell { col: -40, row: 900 }, &feat, 2).unwrap();
    assert_eq!(a, b);
}

#[test]
fn saves_at_the_same_time_to_one_path_all_succeed_and_leave_one_whole_file() {
    // An autosave and a `~save` call of one mapper process write the same file at once.
    let map = built_map().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.vlmap");
    std::thread::scope(|s| {
        let writers: Vec<_> =
            (0..4).map(|_| s.spawn(|| (0..10).map(|_| map.save(&path)).collect::<Vec<_>>())).collect();
        for w in writers {
            for saved in w.join().unwrap() {
                saved.unwrap();
            }
        }
    });
    assert_eq!(VlMap::load(&path).unwrap(), map);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names, vec![std::ffi::OsString::from("map.vlmap")], "temporary files left behind");
    use std::os::unix::fs::PermissionsExt;
    assert_eq!(std::fs::metadata(&path).unwrap().permissions().mode() & 0o777, 0o644);
}

#[test]
fn damaged_files_are_refused() {
    let map = built_map().unwrap();
    let mut bytes = Vec::new();
    map.write_to(&mut bytes).unwrap();
    // Truncated.
    let cut = &bytes[..bytes.len() - 7];
    assert!(matches!(VlMap::read_from(&mut &cut[..]), Err(MapError::Io(_))));
    // Trailing garbage.
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(VlMap::read_from(&mut &longer[..]), Err(MapError::BadFormat(_))));
    // Wrong magic.
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(matches!(VlMap::read_from(&mut &bad[..]), Err(MapError::BadFormat(_))));
    assert_eq!(VlMap::read_from(&mut &bytes[..]).unwrap(), map);
}

#[test]
fn query_picks_the_best_label_on_a_hand_made_map() {
    let mut map = VlMap::new(MapperConfig { feature_dim: 4, ..MapperConfig::default() }).unwrap();
    // Three labels along the first three axes; cells lean towards one of them.
    let text = [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let cells = [
        (Cell { col: 10, row: 5 }, [0.9, 0.1, 0.0, 0.4], 0u16, 0.9f32),
        (Cell { col: 12, row: 5 }, [0.2, 0.3, 0.1, 0.9], 1, 0.3),
        (Cell { col: 10, row: 8 }, [-0.5, -0.6, -0.2, 0.0], 2, -0.2),
    ];
    for (cell, f, _, _) in &cells {
        map.set_feature(*cell, f, 1).unwrap();
    }
    let grid = map.query(&text, 3).unwrap();
    assert_eq!((grid.origin, grid.width, grid.height), (Cell { col: 10, row: 5 }, 3, 4));
    for (cell, _, label, score) in &cells {
        let got = grid.get(*cell).unwrap().unwrap();
        assert_eq!(got.label, *label, "{cell:?}");
        assert!((got.score - score).abs() < 1e-3, "{got:?}");
    }
    // Inside the bounds but never observed: no answer.
    assert_eq!(grid.get(Cell { col: 11, row: 6 }), Some(&None));
    assert_eq!(grid.data.iter().filter(|v| v.is_some()).count(), 3);
    let image = vln_mapper::semantic_image(&grid);
    assert_eq!(image.get(Cell { col: 12, row: 5 }), Some(&label_colour(1)));
    assert_eq!(image.get(Cell { col: 11, row: 6 }), Some(&UNOBSERVED_COLOUR));
    // Wrong sizes are refused.
    assert!(matches!(map.query(&text[..11], 3), Err(MapError::QueryMismatch(_))));
    assert!(matches!(map.query(&[], 0), Err(MapError::QueryMismatch(_))));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]
    /// The matrix-product query agrees with a brute-force f64 argmax on random maps
    /// (over more than one arena block and one query block).
    #[test]
    fn query_matches_brute_force(seed in 0u64..1000, labels in 1usize..24, cells in 1usize..2100) {
        let dim = 16;
        let mut rng = common::rng(seed);
        let mut map = VlMap::new(MapperConfig { feature_dim: dim, ..MapperConfig::default() }).unwrap();
        for i in 0..cells {
            let f: Vec<f32> = (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
            map.set_feature(Cell { col: (i % 50) as i32 - 20, row: (i / 50) as i32 }, &f, 1).unwrap();
        }
        let text: Vec<f32> = (0..labels * dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let grid = map.query(&text, labels).unwrap();
        for rec in map.records() {
            let f = map.feature(rec.cell).unwrap();
            let scores: Vec<f64> = (0..labels)
                .map(|l| (0..dim).map(|c| f64::from(f[c]) * f64::from(text[l * dim + c])).sum())
                .collect();
            let got: LabelScore = grid.get(rec.cell).unwrap().unwrap();
            let best = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            // The chosen label is the best up to f32 rounding, and its score is right.
            prop_assert!(scores[got.label as usize] >= best - 1e-4);
            prop_assert!((f64::from(got.score) - scores[got.label as usize]).abs() < 1e-4);
        }
    }
}

#[test]
fn bad_inputs_give_distinct_errors_and_leave_the_map_unchanged() {
    let mut map = built_map().unwrap();
    let reference = map.clone();
    let k = Intrinsics::D435_640X480.scaled_to(80, 60);
    let mount = CameraMount::default();
    let good = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let feats_data = vec![0.1f32; DIM * 20 * 15];
    let feats = FeatureImage { channels: DIM, height: 15, width: 20, data: &feats_data, grid: None };
    let fr = |depth: &'static [f32], k: Intrinsics, pose: Pose2| {
        DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(depth), k, &mount, pose)
    };
    let leak = |v: Vec<f32>| -> &'static [f32] { Box::leak(v.into_boxed_slice()) };
    let good: &'static [f32] = leak(good);

    // Depth buffer of the wrong size.
    let short = leak(good[..good.len() - 1].to_vec());
    let e = map.integrate_depth(&fr(short, k, Pose2::default())).unwrap_err();
    assert!(matches!(e, MapError::DepthSizeMismatch(_)), "{e}");
    // Intrinsics that describe no camera.
    let mut bad_k = k;
    bad_k.fy = f64::NAN;
    let e = map.integrate_depth(&fr(good, bad_k, Pose2::default())).unwrap_err();
    assert!(matches!(e, MapError::InvalidIntrinsics(_)), "{e}");
    // All-NaN and all-zero depth.
    let nan = leak(vec![f32::NAN; good.len()]);
    let e = map.integrate_depth(&fr(nan, k, Pose2::default())).unwrap_err();
    assert!(matches!(e, MapError::InvalidDepth { .. }), "{e}");
    let zeros = vec![0u16; good.len()];
    let zf = DepthFrame::with_mount(Stamp::default(), DepthImage::U16(&zeros), k, &mount, Pose2::default());
    assert!(matches!(map.integrate_depth(&zf), Err(MapError::InvalidDepth { .. })));
    assert!(matches!(map.fuse_features(&zf, &feats), Err(MapError::InvalidDepth { .. })));
    // A pose with NaN in it.
    let nan_pose = Pose2 { x_m: 0.0, y_m: f64::NAN, yaw_rad: 0.0 };
    let e = map.integrate_depth(&fr(good, k, nan_pose)).unwrap_err();
    assert!(matches!(e, MapError::InvalidPose { .. }), "{e}");
    // Features: wrong channel count, wrong buffer, wrong aspect.
    let f7 = FeatureImage {
        channels: DIM - 1,
        height: 15,
        width: 20,
        data: &feats_data[..(DIM - 1) * 300],
        grid: None,
    };
    let e = map.fuse_features(&fr(good, k, Pose2::default()), &f7).unwrap_err();
    assert!(matches!(e, MapError::FeatureMismatch(_)), "{e}");
    let short_f = FeatureImage { channels: DIM, height: 15, width: 20, data: &feats_data[1..], grid: None };
    assert!(matches!(
        map.fuse_features(&fr(good, k, Pose2::default()), &short_f),
        Err(MapError::FeatureMismatch(_))
    ));
    let square =
        FeatureImage { channels: DIM, height: 15, width: 15, data: &feats_data[..DIM * 225], grid: None };
    assert!(matches!(
        map.fuse_features(&fr(good, k, Pose2::default()), &square),
        Err(MapError::FeatureMismatch(_))
    ));
    // Colour and depth of different sizes.
    let e = check_color_matches_depth(640, 480, 80, 60).unwrap_err();
    assert!(matches!(e, MapError::ImageDepthSizeMismatch { .. }));
    assert!(check_color_matches_depth(80, 60, 80, 60).is_ok());
    // No pose for the frame's stamp.
    let poses = PoseBuffer::new(map.config().pose_buffer.clone());
    assert!(matches!(poses.pose_at(Stamp::from_secs_f64(1.0)), Err(MapError::NoPoseForStamp { .. })));

    assert_eq!(map, reference, "a failed frame changed the map");
    // A partly invalid frame is fine: holes are dropped, the rest is used.
    let mut holes = good.to_vec();
    for (i, d) in holes.iter_mut().enumerate() {
        if i % 3 == 0 {
            *d = f32::NAN;
        } else if i % 3 == 1 {
            *d = 0.0;
        }
    }
    let holes = leak(holes);
    let stats = map.integrate_depth(&fr(holes, k, Pose2::default())).unwrap();
    assert_eq!(stats.invalid_pixels, 2 * good.len() / 3);
}

/// The query at LSeg's C = 512 (the fused AVX-512 path on CPUs that have it, the portable SIMD
/// path elsewhere) agrees with a brute-force f64 argmax: more than one arena block, a cell
/// count that is not a multiple of the kernel's four cells, label counts below, at and off the
/// kernel's five-label blocks.
#[test]
fn query_at_c512_matches_brute_force() {
    let dim = 512;
    let mut rng = common::rng(11);
    let mut map = VlMap::new(MapperConfig { feature_dim: dim, ..MapperConfig::default() }).unwrap();
    for i in 0..1031 {
        let f: Vec<f32> = (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
        map.set_feature(Cell { col: i % 40, row: i / 40 }, &f, 1).unwrap();
    }
    for labels in [1usize, 3, 5, 7, 20] {
        let text: Vec<f32> = (0..labels * dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let answer = map.query_scored(&text, labels, labels).unwrap();
        let grid = &answer.best;
        for rec in map.records() {
            let f = map.feature(rec.cell).unwrap();
            let scores: Vec<f64> = (0..labels)
                .map(|l| (0..dim).map(|c| f64::from(f[c]) * f64::from(text[l * dim + c])).sum())
                .collect();
            for (l, want) in scores.iter().enumerate() {
                let s = answer.score(l as u16, rec.cell).unwrap();
                assert!((f64::from(s) - want).abs() < 1e-3, "label {l} at {:?}: {s} vs {want}", rec.cell);
            }
            let got: LabelScore = grid.get(rec.cell).unwrap().unwrap();
            let best = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            assert!(
                scores[got.label as usize] >= best - 1e-3,
                "{labels} labels, {:?}: {got:?} vs {scores:?}",
                rec.cell
            );
            assert!(
                (f64::from(got.score) - scores[got.label as usize]).abs() < 1e-3,
                "{got:?} vs {scores:?}"
            );
        }
    }
}

/// Queries through the label cache give bit for bit what a map without the cache gives, through
/// changed and new cells (hand-set and fused), new labels, reordered and repeated labels,
/// evictions and queries larger than the cache; and they score only what changed: nothing for a
/// repeated query, the changed cells for a query after changes, every cell for a new label. At
/// C = 512 (the AVX-512 kernel where the CPU has it) and at C = 24 (the portable path).
#[test]
fn cached_queries_equal_uncached_ones_and_score_only_changes() {
    for dim in [512usize, 24] {
        let config = MapperConfig { feature_dim: dim, query_cache_labels: 6, ..MapperConfig::default() };
        let mut cached = VlMap::new(config.clone()).unwrap();
        let mut uncached = VlMap::new(MapperConfig { query_cache_labels: 0, ..config }).unwrap();
        let mut rng = common::rng(5);
        let set = |maps: [&mut VlMap; 2], cell: Cell, rng: &mut rand_chacha::ChaCha8Rng| {
            let f: Vec<f32> = (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect();
            for map in maps {
                map.set_feature(cell, &f, 2).unwrap();
            }
        };
        for i in 0..1031 {
            set([&mut cached, &mut uncached], Cell { col: i % 40, row: i / 40 }, &mut rng);
        }
        let embeddings: Vec<Vec<f32>> =
            (0..9).map(|_| (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect()).collect();
        // Asks both maps; returns how many (cell, label) scores the cached query computed.
        let check = |cached: &VlMap, uncached: &VlMap, ids: &[usize]| -> u64 {
            let text: Vec<f32> = ids.iter().flat_map(|&i| embeddings[i].clone()).collect();
            let before = cached.query_cache_stats().scored;
            // The first labels' scores too (the landmarks' in the localizer's queries).
            let scored = ids.len().min(3);
            let got = cached.query_scored(&text, ids.len(), scored).unwrap();
            let want = uncached.query_scored(&text, ids.len(), scored).unwrap();
            assert_eq!(got.best, want.best, "C={dim}, labels {ids:?}");
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got.scores), bits(&want.scores), "C={dim}, labels {ids:?}");
            assert!(got.is_consistent() && got.scored == scored);
            assert_eq!(uncached.query_cache_stats().scored, 0);
            cached.query_cache_stats().scored - before
        };
        let n = |map: &VlMap| map.feature_cells() as u64;
        assert_eq!(check(&cached, &uncached, &[0, 1, 2, 3]), 4 * n(&cached));
        assert_eq!(check(&cached, &uncached, &[0, 1, 2, 3]), 0, "an unchanged map is not re-scored");
        // 10 changed cells and 5 new ones.
        for i in (0..100).step_by(10) {
            set([&mut cached, &mut uncached], Cell { col: i % 40, row: i / 40 }, &mut rng);
        }
        for i in 0..5 {
            set([&mut cached, &mut uncached], Cell { col: 100 + i, row: -3 }, &mut rng);
        }
        assert_eq!(check(&cached, &uncached, &[0, 1, 2, 3]), 15 * 4);
        // Reordered, one new label: only its column is scored.
        assert_eq!(check(&cached, &uncached, &[3, 2, 1, 0, 4]), n(&cached));
        // A repeated label and a full cache: three columns evicted for 5, 6 and 7.
        assert_eq!(check(&cached, &uncached, &[5, 6, 7, 0, 1, 5]), 3 * n(&cached));
        assert_eq!(cached.query_cache_stats().columns, 6);
        // An evicted label comes back: scored again in full.
        assert_eq!(check(&cached, &uncached, &[2, 0]), n(&cached));
        // More labels than the cache holds: answered without it.
        assert_eq!(check(&cached, &uncached, &[0, 1, 2, 3, 4, 5, 6, 7]), 0);
        // Fused frames (the node's path) change cells too.
        let k = Intrinsics::D435_640X480.scaled_to(80, 60);
        let mount = CameraMount::default();
        let depth = common::render_floor_and_wall(&k, &mount, Some(2.0));
        let frame = DepthFrame::with_mount(
            Stamp::default(),
            DepthImage::F32M(&depth),
            k,
            &mount,
            Pose2::new(0.2, 0.3, 0.4),
        );
        let data: Vec<f32> = (0..dim * 20 * 15).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let feats = FeatureImage { channels: dim, height: 15, width: 20, data: &data, grid: None };
        let fused = cached.fuse_features(&frame, &feats).unwrap();
        uncached.fuse_features(&frame, &feats).unwrap();
        assert!(fused.cells_updated > 0);
        assert_eq!(check(&cached, &uncached, &[2, 0]), 2 * fused.cells_updated as u64);
        // A clone carries the cache and stays consistent with its own changes.
        let mut clone = cached.clone();
        let f = vec![0.5f32; dim];
        clone.set_feature(Cell { col: 0, row: 0 }, &f, 1).unwrap();
        uncached.set_feature(Cell { col: 0, row: 0 }, &f, 1).unwrap();
        assert_eq!(check(&clone, &uncached, &[2, 0]), 2);
    }
}
