//! Speed of the mapper core on one core: the geometry update and the feature fusion of one
//! 640x480 depth frame at several encoder resolutions and channel counts, and a 20-label query on a
//! fully observed 20 m x 20 m map. Compare with `benches/vlmaps_numpy.py` (same scene and sizes).

// criterion_group! generates an undocumented function; a bench may stop on a failed setup.
#![allow(missing_docs, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use half::slice::HalfFloatSliceExt;
use nalgebra::{Point3, Vector3};
use vln_core::{CameraMount, Cell, Intrinsics, Pose2, Stamp};
use vln_mapper::{
    register_depth, DepthBuffer, DepthFrame, DepthImage, DepthInput, FeatureImage, MapperConfig, VlMap,
};

/// Optical depth of a flat floor and a wall 2.5 m ahead (the NumPy baseline renders the same).
fn render(k: &Intrinsics, mount: &CameraMount) -> Vec<f32> {
    let base_from_camera = mount.base_from_camera();
    let origin = base_from_camera * Point3::origin();
    let mut depth = Vec::with_capacity(k.width as usize * k.height as usize);
    for v in 0..k.height {
        for u in 0..k.width {
            let r = k.ray(f64::from(u), f64::from(v));
            let d = base_from_camera * Vector3::new(r[0], r[1], r[2]);
            let floor = if d.z < 0.0 { -origin.z / d.z } else { f64::INFINITY };
            let wall = if d.x > 0.0 { (2.5 - origin.x) / d.x } else { f64::INFINITY };
            depth.push(floor.min(wall) as f32);
        }
    }
    depth
}

/// A deterministic, per-pixel L2-normalised CHW feature image.
fn features(c: usize, w: usize, h: usize) -> Vec<f32> {
    let mut data: Vec<f32> = (0..c * w * h).map(|i| ((i as f32) * 0.618_034).fract() - 0.5).collect();
    for p in 0..w * h {
        let norm = (0..c).map(|ch| data[ch * w * h + p].powi(2)).sum::<f32>().sqrt();
        for ch in 0..c {
            data[ch * w * h + p] /= norm;
        }
    }
    data
}

fn bench_frames(crit: &mut Criterion) {
    let k = Intrinsics::D435_640X480;
    let mount = CameraMount::default();
    let depth = render(&k, &mount);
    let frame =
        DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, Pose2::default());

    let mut group = crit.benchmark_group("depth_640x480");
    group.sample_size(20);
    let mut map = VlMap::new(MapperConfig::default()).expect("default config");
    group.bench_function("integrate_depth", |b| b.iter(|| map.integrate_depth(&frame).expect("frame")));
    // Unaligned depth (a D435 depth stream: fx 390, 15 mm baseline) registered to the colour camera.
    let depth_k = Intrinsics { fx: 390.0, fy: 390.0, cx: 321.0, cy: 238.5, ..k };
    let depth_mm: Vec<u16> = depth.iter().map(|z| (z * 1000.0).round().min(65535.0) as u16).collect();
    let unaligned = DepthInput {
        stamp: Stamp::default(),
        width: depth_k.width,
        height: depth_k.height,
        depth: DepthBuffer::U16(depth_mm),
    };
    let color_from_depth = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(0.015, 0.0, 0.0),
        nalgebra::UnitQuaternion::identity(),
    );
    group.bench_function("register_depth", |b| {
        b.iter(|| register_depth(&unaligned, &depth_k, &k, &color_from_depth, 0.001).expect("register"))
    });
    group.finish();

    let mut group = crit.benchmark_group("fuse_640x480");
    group.sample_size(10);
    for c in [64usize, 512] {
        for (w, h) in [(160usize, 120usize), (320, 240)] {
            let data = features(c, w, h);
            let feats = FeatureImage { channels: c, height: h, width: w, data: &data, grid: None };
            let mut map =
                VlMap::new(MapperConfig { feature_dim: c, ..MapperConfig::default() }).expect("config");
            let id = format!("C{c}_{w}x{h}");
            group.bench_function(BenchmarkId::new("fuse_features", &id), |b| {
                b.iter(|| map.fuse_features(&frame, &feats).expect("fuse"))
            });
            group.bench_function(BenchmarkId::new("depth_and_features", &id), |b| {
                b.iter(|| {
                    map.integrate_depth(&frame).expect("frame");
                    map.fuse_features(&frame, &feats).expect("fuse")
                })
            });
        }
    }
    group.finish();
}

fn bench_query(crit: &mut Criterion) {
    let mut group = crit.benchmark_group("query_20m_x_20m");
    group.sample_size(10);
    for c in [64usize, 512] {
        // The same map twice: without the label cache (every query scores every cell) and with
        // it (the default: a repeated query scores only the cells changed since).
        let fill = |config: MapperConfig| {
            let mut map = VlMap::new(config).expect("config");
            let mut feat = vec![0.0f32; c];
            for row in 0..400 {
                for col in 0..400 {
                    for (i, f) in feat.iter_mut().enumerate() {
                        *f = (((row * 400 + col) * 31 + i * 7) as f32 * 0.618_034).fract() - 0.5;
                    }
                    map.set_feature(Cell { col: col as i32, row: row as i32 }, &feat, 1).expect("feature");
                }
            }
            map
        };
        let uncached =
            fill(MapperConfig { feature_dim: c, query_cache_labels: 0, ..MapperConfig::default() });
        let mut cached = fill(MapperConfig { feature_dim: c, ..MapperConfig::default() });
        let mem = uncached.memory();
        println!(
            "memory C={c}: {} feature cells, {:.1} bytes per cell ({:.3} x C*2), {mem:?}",
            mem.feature_cells,
            mem.bytes_per_feature_cell(),
            mem.bytes_per_feature_cell() / (c * 2) as f64
        );
        let labels = 20;
        let text = features(c, labels, 1);
        // features() is CHW with one row: transpose to labels x C.
        let text: Vec<f32> = (0..labels)
            .flat_map(|l| (0..c).map(move |ch| (l, ch)))
            .map(|(l, ch)| text[ch * labels + l])
            .collect();
        group.bench_function(BenchmarkId::new("labels20_uncached", format!("C{c}")), |b| {
            b.iter(|| uncached.query(&text, labels).expect("query"))
        });
        // The node's first query of labels it never asked: through the cache, which makes a
        // column per label (each iteration asks 20 labels never asked before, so every column
        // is new and the least recently used ones go).
        let mut fresh = 0u32;
        group.bench_function(BenchmarkId::new("labels20_cached_new_labels", format!("C{c}")), |b| {
            b.iter(|| {
                fresh += 1;
                let new_text: Vec<f32> = text.iter().map(|v| v + fresh as f32 * 1e-3).collect();
                cached.query(&new_text, labels).expect("query")
            })
        });
        cached.query(&text, labels).expect("query");
        group.bench_function(BenchmarkId::new("labels20_cached_unchanged", format!("C{c}")), |b| {
            b.iter(|| cached.query(&text, labels).expect("query"))
        });
        // Between queries, CHANGED cells get new features (untimed), as the frames fused between
        // two of the localizer's queries (0.5 s apart) would; one frame's count is printed below.
        const CHANGED: i32 = 10_000;
        let new_feat = vec![0.01f32; c];
        let mut next = 0i32;
        group.bench_function(BenchmarkId::new("labels20_cached_10000_changed", format!("C{c}")), |b| {
            b.iter_custom(|iters| {
                let mut total = std::time::Duration::ZERO;
                for _ in 0..iters {
                    for _ in 0..CHANGED {
                        let cell = Cell { col: next % 400, row: (next / 400) % 400 };
                        cached.set_feature(cell, &new_feat, 2).expect("feature");
                        next += 1;
                    }
                    let start = std::time::Instant::now();
                    criterion::black_box(cached.query(&text, labels).expect("query"));
                    total += start.elapsed();
                }
                total
            })
        });
        let k = Intrinsics::D435_640X480;
        let mount = CameraMount::default();
        let depth = render(&k, &mount);
        let frame =
            DepthFrame::with_mount(Stamp::default(), DepthImage::F32M(&depth), k, &mount, Pose2::default());
        let data = features(c, 160, 120);
        let mut one = VlMap::new(MapperConfig { feature_dim: c, ..MapperConfig::default() }).expect("config");
        let stats = one
            .fuse_features(
                &frame,
                &FeatureImage { channels: c, height: 120, width: 160, data: &data, grid: None },
            )
            .expect("fuse");
        println!("one 640x480 frame (floor and a wall 2.5 m ahead) changes {} cells", stats.cells_updated);
        let mem = cached.memory();
        println!(
            "query cache C={c}: {} columns, {} bytes ({:.1} bytes per cell)",
            cached.query_cache_stats().columns,
            mem.query_cache_bytes,
            mem.query_cache_bytes as f64 / mem.feature_cells as f64
        );
        // The query's two floors, measured apart: widening every cell's f16 feature to f32 (into a
        // reused 1024-cell buffer), and the f32 matrix product alone (ndarray / matrixmultiply,
        // 160,000 x C times C x 20, as 157 products of a cache-resident 1024-row block).
        let cells: usize = 400 * 400;
        let rows = 1024;
        let halves: Vec<half::f16> =
            (0..rows * c).map(|i| half::f16::from_f32((i as f32 * 0.618_034).fract() - 0.5)).collect();
        let mut wide = vec![0.0f32; rows * c];
        group.bench_function(BenchmarkId::new("widen_f16_only", format!("C{c}")), |b| {
            b.iter(|| {
                for _ in 0..cells.div_ceil(rows) {
                    halves.convert_to_f32_slice(&mut wide);
                }
                wide[0]
            })
        });
        let feats = ndarray::Array2::from_shape_vec((rows, c), wide.clone()).expect("shape");
        let text_m = ndarray::Array2::from_shape_vec((labels, c), text.clone()).expect("shape");
        let mut scores = ndarray::Array2::<f32>::zeros((rows, labels));
        group.bench_function(BenchmarkId::new("matmul_f32_only", format!("C{c}")), |b| {
            b.iter(|| {
                for _ in 0..cells.div_ceil(rows) {
                    ndarray::linalg::general_mat_mul(1.0, &feats, &text_m.t(), 0.0, &mut scores);
                }
                scores[[0, 0]]
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_frames, bench_query);
criterion_main!(benches);
