//! Feature fusion: the running-mean rule (first feature stored, then the mean over n + 1), checked
//! exactly on f16-representable values and against an independent per-pixel reference.

mod common;

use std::collections::HashMap;

use rand::Rng;
use vln_core::{CameraMount, Cell, Intrinsics, Pose2, Stamp};
use vln_mapper::{DepthFrame, DepthImage, FeatureImage, MapperConfig, VlMap};

fn config(dim: usize) -> MapperConfig {
    // The per-pixel reference projects raw depth: no smoothing, no edge dropping (their own unit
    // tests check them).
    MapperConfig {
        feature_dim: dim,
        depth_filter_radius_px: 0,
        drop_depth_edges: false,
        ..MapperConfig::default()
    }
}

/// A feature image with the same C-vector at every pixel.
fn constant_features(value: &[f32], w: usize, h: usize) -> Vec<f32> {
    value.iter().flat_map(|&v| std::iter::repeat_n(v, w * h)).collect()
}

#[test]
fn first_feature_is_stored_then_the_mean_over_n_plus_one() {
    let k = Intrinsics::D435_640X480.scaled_to(64, 48);
    let mount = CameraMount::default();
    let depth = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let frame =
        DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, Pose2::default());
    let mut map = VlMap::new(config(3)).unwrap();
    // Values whose means are exact in f16, so the comparison can be exact.
    let steps: [([f32; 3], [f32; 3]); 3] = [
        ([1.0, 0.0, 0.5], [1.0, 0.0, 0.5]),
        ([0.0, 1.0, 0.5], [0.5, 0.5, 0.5]),
        ([0.5, 0.5, 2.0], [0.5, 0.5, 1.0]),
    ];
    let mut counts: HashMap<Cell, u32> = HashMap::new();
    for (i, (value, expected_mean)) in steps.iter().enumerate() {
        let data = constant_features(value, 16, 12);
        let feats = FeatureImage { channels: 3, height: 12, width: 16, data: &data, grid: None };
        let stats = map.fuse_features(&frame, &feats).unwrap();
        assert!(stats.samples > 1000);
        if i == 0 {
            assert_eq!(stats.new_feature_cells, stats.cells_updated);
        } else {
            assert_eq!(stats.new_feature_cells, 0);
        }
        for rec in map.records() {
            assert_eq!(
                map.feature(rec.cell).unwrap(),
                expected_mean.to_vec(),
                "step {i} cell {:?}",
                rec.cell
            );
            let prev = counts.insert(rec.cell, rec.feature_count).unwrap_or(0);
            // Every frame adds the same samples to the same cell: counts grow linearly.
            assert_eq!(rec.feature_count, prev + rec.feature_count / (i as u32 + 1));
        }
    }
}

/// The reference: project every pixel with vln_core's model, take the encoder pixel covering it,
/// and apply the running-mean rule sample by sample in f64.
fn reference_fuse(
    means: &mut HashMap<Cell, (Vec<f64>, u32)>,
    map: &VlMap,
    k: &Intrinsics,
    depth: &[f32],
    pose: Pose2,
    feats: &FeatureImage<'_>,
) {
    let mount = CameraMount::default();
    let cfg = map.config();
    for v in 0..k.height as usize {
        for u in 0..k.width as usize {
            let z = f64::from(depth[v * k.width as usize + u]);
            if !(z.is_finite() && z >= cfg.min_depth_m && z <= cfg.max_depth_m) {
                continue;
            }
            let p = common::point_in_base(k, &mount, u as f64, v as f64, z);
            if p[2] > cfg.ceiling_m {
                continue;
            }
            let cell = map.frame().cell_of(pose.point_from_base([p[0], p[1]]));
            let ex =
                (((u as f64 + 0.5) * feats.width as f64 / f64::from(k.width)) as usize).min(feats.width - 1);
            let ey = (((v as f64 + 0.5) * feats.height as f64 / f64::from(k.height)) as usize)
                .min(feats.height - 1);
            let e = ey * feats.width + ex;
            let sample: Vec<f64> = (0..feats.channels)
                .map(|c| f64::from(feats.data[c * feats.width * feats.height + e]))
                .collect();
            let entry = means.entry(cell).or_insert_with(|| (vec![0.0; feats.channels], 0));
            entry.1 += 1;
            let n = f64::from(entry.1);
            if entry.1 == 1 {
                entry.0 = sample;
            } else {
                for (m, s) in entry.0.iter_mut().zip(&sample) {
                    *m += (s - *m) / n;
                }
            }
        }
    }
}

#[test]
fn fused_means_match_a_per_pixel_reference() {
    let mount = CameraMount::default();
    // An integer ratio (64x48 depth, 16x12 encoder) and a non-integer one (80x60, 26x20); C = 5
    // (fewer channels than one 8-channel summing block), 8 (exactly one), 20 (two and a rest) and
    // 44 (five and a rest).
    for (dw, dh, fw, fh, dim) in [
        (64u32, 48u32, 16usize, 12usize, 8usize),
        (80, 60, 26, 20, 8),
        (80, 60, 26, 20, 5),
        (64, 48, 16, 12, 20),
        (80, 60, 26, 20, 44),
    ] {
        let k = Intrinsics::D435_640X480.scaled_to(dw, dh);
        let depth = common::render_floor_and_wall(&k, &mount, Some(1.8));
        let mut map = VlMap::new(config(dim)).unwrap();
        let mut reference = HashMap::new();
        let mut rng = common::rng(7);
        for pose in [Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.3, 0.1, 0.2), Pose2::new(0.5, -0.2, -0.1)] {
            let data: Vec<f32> = (0..dim * fw * fh).map(|_| rng.gen_range(-1.0..1.0)).collect();
            let feats = FeatureImage { channels: dim, height: fh, width: fw, data: &data, grid: None };
            let frame = DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, pose);
            map.fuse_features(&frame, &feats).unwrap();
            reference_fuse(&mut reference, &map, &k, &depth, pose, &feats);
        }
        assert_eq!(map.feature_cells(), reference.len());
        for (cell, (mean, n)) in &reference {
            let rec = map.record(*cell).unwrap();
            assert_eq!(rec.feature_count, *n, "count of {cell:?}");
            let got = map.feature(*cell).unwrap();
            for (g, m) in got.iter().zip(mean) {
                assert!((f64::from(*g) - m).abs() < 2e-3, "{cell:?}: {g} vs {m}");
            }
        }
    }
}

#[test]
fn geometry_and_features_are_separate_updates() {
    let k = Intrinsics::D435_640X480.scaled_to(64, 48);
    let mount = CameraMount::default();
    let depth = common::render_floor_and_wall(&k, &mount, Some(2.0));
    let frame =
        DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, Pose2::default());
    let mut map = VlMap::new(config(4)).unwrap();
    map.integrate_depth(&frame).unwrap();
    assert!(map.observed_cells() > 0);
    assert_eq!(map.feature_cells(), 0);
    let before: Vec<_> = map.records().iter().map(|r| (r.cell, r.obstacle_points, r.floor_points)).collect();
    let data = constant_features(&[0.5; 4], 16, 12);
    map.fuse_features(&frame, &FeatureImage { channels: 4, height: 12, width: 16, data: &data, grid: None })
        .unwrap();
    // Fusion adds features but leaves the geometry's counts alone.
    let after: Vec<_> = map
        .records()
        .iter()
        .take(before.len())
        .map(|r| (r.cell, r.obstacle_points, r.floor_points))
        .collect();
    assert_eq!(before, after);
    assert!(map.feature_cells() > 0);
}
