//! The camera model and depth handling on RGB-D frames nobody here made (tests/data/real): the
//! floor of a real TUM frame back-projects to one flat plane, and two frames of a sequence fused
//! with their poses put the surfaces both see on the same points.

// Test helpers outside #[test] functions may unwrap too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use vln_core::Intrinsics;

const KINECT: Intrinsics = Intrinsics { width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5 };

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/real")
}

/// A 16-bit depth PNG as metres per pixel (0 = no return), row-major.
fn load_depth_m(path: &Path, units_per_m: f64) -> Vec<f64> {
    let img = image::open(path).unwrap().into_luma16();
    assert_eq!((img.width(), img.height()), (640, 480), "{}", path.display());
    img.pixels().map(|p| f64::from(p[0]) / units_per_m).collect()
}

/// Camera-frame points of every `step`-th valid pixel, with their pixel row.
fn back_project(depth_m: &[f64], step: usize) -> Vec<(Vector3<f64>, usize)> {
    let mut out = Vec::new();
    for v in (0..480).step_by(step) {
        for u in (0..640).step_by(step) {
            let z = depth_m[v * 640 + u];
            if z > 0.0 {
                out.push((Vector3::from(KINECT.back_project(u as f64, v as f64, z)), v));
            }
        }
    }
    out
}

/// Least-squares plane through points: (unit normal, offset) with n . p = offset.
fn fit_plane(points: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (i_min, _) =
        eig.eigenvalues.iter().enumerate().fold(
            (0, f64::INFINITY),
            |best, (i, &e)| {
                if e < best.1 {
                    (i, e)
                } else {
                    best
                }
            },
        );
    let normal = eig.eigenvectors.column(i_min).into_owned().normalize();
    (normal, normal.dot(&mean))
}

/// RANSAC for the plane with most points within `tol_m`, refined by least squares on its inliers.
fn ransac_plane(
    points: &[Vector3<f64>],
    tol_m: f64,
    rng: &mut ChaCha8Rng,
) -> (Vector3<f64>, f64, Vec<Vector3<f64>>) {
    let mut best: Option<(Vector3<f64>, f64)> = None;
    let mut best_count = 0;
    for _ in 0..500 {
        let [a, b, c] = [0, 1, 2].map(|_| points[rng.gen_range(0..points.len())]);
        let n = (b - a).cross(&(c - a));
        if n.norm() < 1e-6 {
            continue;
        }
        let n = n.normalize();
        let d = n.dot(&a);
        let count = points.iter().filter(|p| (n.dot(p) - d).abs() < tol_m).count();
        if count > best_count {
            best_count = count;
            best = Some((n, d));
        }
    }
    let (n, d) = best.unwrap();
    let inliers: Vec<_> = points.iter().copied().filter(|p| (n.dot(p) - d).abs() < tol_m).collect();
    let (n, d) = fit_plane(&inliers);
    let inliers: Vec<_> = points.iter().copied().filter(|p| (n.dot(p) - d).abs() < tol_m).collect();
    let (n, d) = fit_plane(&inliers);
    (n, d, inliers)
}

fn rms(points: &[Vector3<f64>], n: &Vector3<f64>, d: f64) -> f64 {
    (points.iter().map(|p| (n.dot(p) - d).powi(2)).sum::<f64>() / points.len() as f64).sqrt()
}

#[test]
fn tum_floor_is_one_flat_plane() {
    let depth = load_depth_m(&data_dir().join("tum/TUM_depth.png"), 5000.0);
    let valid = depth.iter().filter(|&&z| z > 0.0).count();
    assert!(valid > 200_000, "{valid} valid pixels");
    let points = back_project(&depth, 2);
    // The floor fills the bottom of the image (the camera looks forward and down).
    let low: Vec<Vector3<f64>> = points.iter().filter(|(_, v)| *v >= 380).map(|(p, _)| *p).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    // 5 cm: Kinect depth is quantised in disparity, about 1.7 cm per step at 2.5 m.
    let (n, d, inliers) = ransac_plane(&low, 0.05, &mut rng);
    let residual = rms(&inliers, &n, d);
    println!(
        "TUM floor: {} of {} low points on the plane, residual RMS {:.2} mm, camera {:.3} m above it, normal {:?}",
        inliers.len(),
        low.len(),
        residual * 1000.0,
        d.abs(),
        n
    );
    assert!(inliers.len() > low.len() * 8 / 10, "{} of {}", inliers.len(), low.len());
    assert!(residual < 0.015, "floor residual RMS {residual} m");
    // The floor's normal points up, i.e. mostly along -y of the optical frame (image up).
    let up = if n.y < 0.0 { n } else { -n };
    assert!(up.y < -0.7, "normal {n:?} is not the floor's");
    // One height: every part of the floor (near and far, left, middle and right) sits on the
    // plane; a step or a bend would put a part's mean off it.
    let pixels = back_project(&depth, 2);
    for (v_lo, v_hi) in [(380, 430), (430, 480)] {
        for (lo, hi) in [(-10.0, -0.3), (-0.3, 0.3), (0.3, 10.0)] {
            let part: Vec<f64> = pixels
                .iter()
                .filter(|(p, v)| *v >= v_lo && *v < v_hi && p.x / p.z >= lo && p.x / p.z < hi)
                .map(|(p, _)| n.dot(p) - d)
                .filter(|r| r.abs() < 0.05)
                .collect();
            assert!(
                part.len() > 300,
                "only {} floor points in rows {v_lo}..{v_hi}, x/z {lo}..{hi}",
                part.len()
            );
            let offset = part.iter().sum::<f64>() / part.len() as f64;
            println!(
                "  rows {v_lo}..{v_hi}, x/z {lo}..{hi}: {} points, mean offset {:.2} mm",
                part.len(),
                offset * 1000.0
            );
            assert!(offset.abs() < 0.01, "rows {v_lo}..{v_hi}, x/z {lo}..{hi} is {offset} m off the plane");
        }
    }
    assert!(d.abs() > 0.3 && d.abs() < 2.5, "camera height {} m", d.abs());
}

/// The 4x4 matrices of an Open3D `.log` file (an "i j k" line before each).
fn load_log(path: &Path) -> Vec<Matrix4<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    lines
        .chunks(5)
        .map(|chunk| {
            let values: Vec<f64> = chunk[1..]
                .iter()
                .flat_map(|l| l.split_whitespace().map(|v| v.parse::<f64>().unwrap()))
                .collect();
            Matrix4::from_row_slice(&values)
        })
        .collect()
}

/// Projective association of frame `a`'s points with frame `b`'s depth, given world_from_camera
/// poses: the distances (metres) along b's rays between a's points and b's surface, for points that
/// land on a valid pixel of b.
fn cross_frame_distances(
    depth_a: &[f64],
    depth_b: &[f64],
    pose_a: &Matrix4<f64>,
    pose_b: &Matrix4<f64>,
) -> Vec<f64> {
    let b_from_a = pose_b.try_inverse().unwrap() * pose_a;
    let mut out = Vec::new();
    for (p_a, _) in back_project(depth_a, 2) {
        let p_b = b_from_a.transform_point(&Point3::from(p_a));
        let Some([u, v]) = KINECT.project([p_b.x, p_b.y, p_b.z]) else { continue };
        let (u, v) = (u.round(), v.round());
        if !(0.0..640.0).contains(&u) || !(0.0..480.0).contains(&v) {
            continue;
        }
        let z_b = depth_b[v as usize * 640 + u as usize];
        if z_b > 0.0 {
            // Distance between the point and b's back-projected point on the same ray.
            out.push((p_b.z - z_b).abs() * (p_b.coords.norm() / p_b.z));
        }
    }
    out
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

#[test]
fn seq_frames_fused_with_their_poses_agree() {
    let dir = data_dir().join("seq");
    let poses = load_log(&dir.join("trajectory.log"));
    assert_eq!(poses.len(), 5);
    let depths: Vec<Vec<f64>> =
        (0..5).map(|i| load_depth_m(&dir.join(format!("depth/{i:05}.png")), 1000.0)).collect();
    // Frames 0 and 4 are farthest apart; the camera moved between them.
    let moved = (poses[4].fixed_view::<3, 1>(0, 3) - poses[0].fixed_view::<3, 1>(0, 3)).norm();
    assert!(moved > 0.05, "camera moved only {moved} m");
    let d = cross_frame_distances(&depths[0], &depths[4], &poses[0], &poses[4]);
    assert!(d.len() > 30_000, "{} shared points", d.len());
    let med = median(d.clone());
    let inliers: Vec<f64> = d.iter().copied().filter(|&x| x < 0.05).collect();
    let mean_in = inliers.iter().sum::<f64>() / inliers.len() as f64;
    let frac = inliers.len() as f64 / d.len() as f64;
    println!(
        "seq 0 vs 4: {} shared points, median {:.1} mm, {:.0}% within 5 cm (mean {:.1} mm), camera moved {moved:.3} m",
        d.len(),
        med * 1000.0,
        frac * 100.0,
        mean_in * 1000.0
    );
    assert!(med < 0.02, "median cross-frame distance {med} m");
    assert!(frac > 0.8, "only {frac} of shared points agree");

    // The check can fail: pretending frame 4 was taken where frame 0 was misplaces the surfaces.
    let wrong = median(cross_frame_distances(&depths[0], &depths[4], &poses[0], &poses[0]));
    println!("seq 0 vs 4 with frame 0's pose for both: median {:.1} mm", wrong * 1000.0);
    assert!(wrong > 3.0 * med && wrong > 0.02, "wrong poses gave {wrong} m vs {med} m");
}
