//! Recordings as users of realsense2_camera make them: `scripts/reencode_bag.py` (Debian's
//! python3-rosbag) re-encodes `lab_corner.bag` with JPEG and PNG colour
//! (`/camera/color/image_raw/compressed`), compressedDepth depth, and depth left unaligned
//! (`/camera/depth/image_rect_raw` with its own CameraInfo and the colour-to-depth transform on
//! `/tf_static`). `vln map --bag` with `--topic` remaps must build the same map from each as from
//! the raw bag: the same occupancy (IoU of obstacle and of free cells), the landmarks in the same
//! places; lossless encodings give the identical map, JPEG colour changes no geometry.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use vln_core::Occupancy;
use vln_mapper::VlMap;
use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

/// The four re-encoded bags, made once per test run.
fn reencoded() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reencoded_lab_corner");
        let repo = repo_root();
        let out = Command::new("/usr/bin/python3")
            .arg(repo.join("scripts/reencode_bag.py"))
            .arg(repo.join("tests/data/bags/lab_corner.bag"))
            .args(["--mode", "all", "--out-dir"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "reencode_bag.py failed: {}", String::from_utf8_lossy(&out.stderr));
        dir
    })
}

/// `vln map` of `bag` with ground-truth semantics and the true pose, with `--topic` remaps;
/// returns the summary and the saved map.
fn vln_map(bag: &Path, name: &str, remaps: &[&str]) -> (serde_json::Value, VlMap) {
    vln_map_with(bag, name, remaps, "", true)
}

/// [`vln_map`] with more config lines, and with the true pose or the recorded odometry.
fn vln_map_with(
    bag: &Path,
    name: &str,
    remaps: &[&str],
    extra_config: &str,
    true_pose: bool,
) -> (serde_json::Value, VlMap) {
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("recordings").join(name);
    std::fs::create_dir_all(&out_dir).unwrap();
    let config = out_dir.join("mapper.yaml");
    let text = repo_root().join("models/generated/text_encoder.onnx");
    std::fs::write(&config, format!("text_encoder:\n  model_path: {}\n{extra_config}", text.display()))
        .unwrap();
    let mut cmd = Command::new(VLN);
    cmd.args(["map", "--bag"]).arg(bag).arg("--out").arg(&out_dir).arg("--config").arg(&config);
    cmd.args(["--encoder", "ground_truth"]);
    if true_pose {
        cmd.args(["--pose-topic", "/vln/sim/ground_truth"]);
    }
    for label in ["chair", "box", "counter"] {
        cmd.args(["--where-is", label]);
    }
    for remap in remaps {
        cmd.args(["--topic", remap]);
    }
    let out = cmd.output().unwrap();
    assert!(out.status.success(), "vln map {name} failed: {}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    (summary, VlMap::load(&out_dir.join("map.vlmap")).unwrap())
}

fn raw() -> &'static (serde_json::Value, VlMap) {
    static RAW: OnceLock<(serde_json::Value, VlMap)> = OnceLock::new();
    RAW.get_or_init(|| vln_map(&repo_root().join("tests/data/bags/lab_corner.bag"), "raw", &[]))
}

/// IoU of the cells in state `state` on the two maps (same cell frame: both start at the
/// same true pose).
fn iou(a: &VlMap, b: &VlMap, state: Occupancy) -> f64 {
    let (ga, gb) = (a.occupancy_grid(), b.occupancy_grid());
    let in_b = |cell| b.occupancy(cell) == state;
    // Union: every cell of a's window in the state on either map, plus b's outside that window.
    let union_in_a = ga.iter().filter(|(c, s)| **s == state || in_b(*c)).count();
    let only_b = gb.iter().filter(|(c, s)| **s == state && ga.get(*c).is_none()).count();
    let both = ga.iter().filter(|(c, s)| **s == state && in_b(*c)).count();
    both as f64 / (union_in_a + only_b).max(1) as f64
}

/// Every cluster centre of `label` in the summary.
fn centres(summary: &serde_json::Value, label: &str) -> Vec<[f64; 2]> {
    summary["landmarks"][label]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| [c["centre_in_odom_m"][0].as_f64().unwrap(), c["centre_in_odom_m"][1].as_f64().unwrap()])
        .collect()
}

/// The landmarks of `summary` each within `tolerance_m` of the raw bag's, one for one.
fn same_landmarks(summary: &serde_json::Value, tolerance_m: f64, name: &str) {
    let (raw_summary, _) = raw();
    for label in ["chair", "box", "counter"] {
        let (want, got) = (centres(raw_summary, label), centres(summary, label));
        assert_eq!(want.len(), got.len(), "{name}: {label}: {got:?} against the raw bag's {want:?}");
        for w in &want {
            let nearest = got.iter().map(|g| (g[0] - w[0]).hypot(g[1] - w[1])).fold(f64::INFINITY, f64::min);
            assert!(nearest <= tolerance_m, "{name}: {label} {w:?} moved {nearest:.3} m: {got:?}");
        }
    }
}

#[test]
fn lossless_colour_and_compressed_depth_build_the_identical_map_and_jpeg_the_same_geometry() {
    let dir = reencoded();
    let (raw_summary, raw_map) = raw();
    assert!(raw_summary["frames_used"].as_u64().unwrap() >= 30, "{raw_summary}");
    let colour = "color=/camera/color/image_raw/compressed";
    let depth = "depth=/camera/aligned_depth_to_color/image_raw/compressedDepth";
    for (name, bag, remaps) in [
        ("png", "png.bag", vec![colour]),
        ("compressed_depth", "compressed_depth.bag", vec![depth]),
        ("jpeg", "jpeg.bag", vec![colour]),
    ] {
        let (summary, map) = vln_map(&dir.join(bag), name, &remaps);
        assert_eq!(summary["frames_used"], raw_summary["frames_used"], "{name}: {summary}");
        assert_eq!(summary["skipped"], raw_summary["skipped"], "{name}: {summary}");
        for state in [Occupancy::Obstacle, Occupancy::Free] {
            assert_eq!(iou(raw_map, &map, state), 1.0, "{name}: {state:?} cells differ");
        }
        same_landmarks(&summary, 1e-9, name);
    }
}

#[test]
fn unaligned_depth_is_registered_to_the_colour_camera_and_builds_the_same_map() {
    let dir = reencoded();
    let (raw_summary, raw_map) = raw();
    let bag = dir.join("unaligned.bag");
    let remaps = ["depth=/camera/depth/image_rect_raw", "depth_camera_info=/camera/depth/camera_info"];
    let (summary, map) = vln_map(&bag, "unaligned", &remaps);
    // Each depth image comes before its CameraInfo (as a driver publishes them): the first one
    // waits for it, none is lost.
    assert_eq!(summary["frames_used"], raw_summary["frames_used"], "{summary}");
    assert_eq!(summary["skipped"], raw_summary["skipped"], "{summary}");
    let obstacle = iou(raw_map, &map, Occupancy::Obstacle);
    let free = iou(raw_map, &map, Occupancy::Free);
    println!("unaligned: obstacle IoU {obstacle:.3}, free IoU {free:.3}");
    assert!(obstacle >= 0.95 && free >= 0.95, "obstacle IoU {obstacle:.3}, free IoU {free:.3}");
    same_landmarks(&summary, 0.1, "unaligned");

    // The same depth used as if aligned (no depth CameraInfo) is the wrong map: the check above
    // can fail.
    let (_, wrong) = vln_map(&bag, "unaligned_as_aligned", &["depth=/camera/depth/image_rect_raw"]);
    let obstacle = iou(raw_map, &wrong, Occupancy::Obstacle);
    assert!(obstacle < 0.9, "unregistered depth gave obstacle IoU {obstacle:.3}");
}

#[test]
fn a_remap_of_an_unknown_topic_name_is_refused_with_the_names() {
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags/lab_corner.bag"))
        .args(["--out", env!("CARGO_TARGET_TMPDIR"), "--encoder", "none", "--topic", "colour=/x"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no topic named \"colour\"") && err.contains("depth_camera_info"), "{err}");
}

#[test]
fn a_recording_without_label_images_maps_geometry_with_ground_truth_semantics_and_says_so() {
    // lab_corner with its label topic remapped away: a real robot's recording.
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("recordings/no_labels");
    let text = repo_root().join("models/generated/text_encoder.onnx");
    std::fs::create_dir_all(&out_dir).unwrap();
    let config = out_dir.join("mapper.yaml");
    std::fs::write(&config, format!("text_encoder:\n  model_path: {}\n", text.display())).unwrap();
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags/lab_corner.bag"))
        .arg("--out")
        .arg(&out_dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "ground_truth", "--topic", "label_image=/not/recorded", "--where-is", "box"])
        .output()
        .unwrap();
    // Geometry is mapped and written, but a run whose encoder fused nothing says so and fails.
    assert_eq!(out.status.code(), Some(3), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (raw_summary, _) = raw();
    assert_eq!(summary["frames_used"], raw_summary["frames_used"], "{summary}");
    assert_eq!(summary["frames_fused"], 0, "{summary}");
    assert!(out_dir.join("map.vlmap").is_file());
    assert_eq!(summary["landmarks"]["box"].as_array().unwrap().len(), 0, "{summary}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no label image has come"), "{err}");
    assert!(err.contains("fused the features of none of the") && err.contains("--encoder none"), "{err}");
}

#[test]
fn poses_from_tf_build_the_map_that_the_odometry_topic_builds() {
    // The fixture bags carry odom -> base_footprint on /tf with every /odom message.
    let bag = repo_root().join("tests/data/bags/lab_corner.bag");
    let (odom_summary, odom_map) = vln_map_with(&bag, "odom_topic", &[], "", false);
    let (tf_summary, tf_map) = vln_map_with(&bag, "tf_poses", &[], "pose_source: tf\n", false);
    assert_eq!(tf_summary["frames_used"], odom_summary["frames_used"], "{tf_summary}");
    for state in [Occupancy::Obstacle, Occupancy::Free] {
        let iou = iou(&odom_map, &tf_map, state);
        println!("poses from /tf: {state:?} IoU {iou:.4}");
        assert!(iou > 0.99, "{state:?} IoU {iou:.3}");
    }
}
