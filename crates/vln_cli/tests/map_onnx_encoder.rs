//! The ONNX path of `vln map --bag --encoder onnx` with an encoder of the exported LSeg's geometry
//! (a fixed 480 x 480 input, 512 channels at H/2) on the 640 x 480 frames of a fixture bag: no
//! frame's features are refused, and known objects are found where they stand (`lab_corner.bag`
//! sees both chairs unoccluded). The encoder is
//! `visual_encoder_palette480.onnx` (models/make_test_models.py): each pixel's feature is the text
//! embedding of its nearest colour word, so `--where-is green` must find the lab's green chair,
//! `--where-is red` its red chair. (The default `letterbox` here; `resize` and `windows` place
//! features as exactly, checked cell by cell in crates/vln_nodes/tests/encoder_geometry.rs.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

/// True centres of config/worlds/lab.yaml.
const GREEN_CHAIR: [f64; 2] = [5.3, 3.7];
const RED_CHAIR: [f64; 2] = [6.5, 4.1];

fn vln_map(
    out_dir: &Path,
    model: &str,
    preprocess: &str,
    extra: &[&str],
) -> (Option<i32>, serde_json::Value, String) {
    let models = repo_root().join("models/generated");
    std::fs::create_dir_all(out_dir).unwrap();
    let config = out_dir.join("mapper.yaml");
    // The label list a user of this encoder would write: its words, so the floor is "gray".
    std::fs::write(
        &config,
        format!(
            "visual_encoder:\n  model_path: {}\n  preprocess: {preprocess}\ntext_encoder:\n  model_path: {}\n\
             default_labels: [red, green, blue, yellow, brown, gray, other]\n",
            models.join(model).display(),
            models.join("text_encoder_c512.onnx").display()
        ),
    )
    .unwrap();
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags/lab_corner.bag"))
        .arg("--out")
        .arg(out_dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "onnx", "--pose-topic", "/vln/sim/ground_truth"])
        .args(["--where-is", "green", "--where-is", "red"])
        .args(extra)
        .output()
        .unwrap();
    let summary = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out.status.code(), summary, String::from_utf8_lossy(&out.stderr).into_owned())
}

fn nearest_m(summary: &serde_json::Value, label: &str, truth: [f64; 2]) -> f64 {
    summary["landmarks"][label]
        .as_array()
        .unwrap_or_else(|| panic!("no answer for {label}: {}", summary["landmarks"]))
        .iter()
        .map(|c| {
            let x = c["centre_in_odom_m"][0].as_f64().unwrap();
            let y = c["centre_in_odom_m"][1].as_f64().unwrap();
            (x - truth[0]).hypot(y - truth[1])
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn fixed_480_encoder_fuses_every_frame_and_finds_the_chairs() {
    let preprocess = "letterbox";
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("map_onnx_{preprocess}"));
    let (code, summary, stderr) = vln_map(&dir, "visual_encoder_palette480.onnx", preprocess, &[]);
    assert_eq!(code, Some(0), "{preprocess}: {stderr}");
    assert_eq!(summary["frames_not_encoded_by_pace"], 0, "{summary}");
    let used = summary["frames_used"].as_u64().unwrap();
    assert!(used > 15, "{summary}");
    assert_eq!(summary["frames_fused"].as_u64(), Some(used), "{preprocess}: {summary}");
    assert!(summary["skipped"].get("features_rejected").is_none(), "{preprocess}: {summary}");
    assert_eq!(summary["feature_dim"], 512);
    let green = nearest_m(&summary, "green", GREEN_CHAIR);
    let red = nearest_m(&summary, "red", RED_CHAIR);
    println!("{preprocess}: green chair {green:.2} m, red chair {red:.2} m from a cluster centre");
    // The camera sees the chairs' near faces: a centre within the chair's half-diagonal and a cell.
    assert!(green < 0.45, "{preprocess}: green chair {green:.2} m off: {}", summary["landmarks"]);
    assert!(red < 0.45, "{preprocess}: red chair {red:.2} m off: {}", summary["landmarks"]);
}

#[test]
fn an_encoder_slower_than_the_camera_encodes_one_frame_per_period_and_still_finds_the_chairs() {
    // The bag's 31 frames come at 3 Hz over 10.3 s: one per 3 s of bag time is 4 frames
    // (t = 100, 103, 106, 109 s); every frame keeps its geometry.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("map_onnx_paced");
    let (code, summary, stderr) =
        vln_map(&dir, "visual_encoder_palette480.onnx", "letterbox", &["--features-period-s", "3"]);
    assert_eq!(code, Some(0), "{stderr}");
    let used = summary["frames_used"].as_u64().unwrap();
    assert_eq!(summary["frames_fused"], 4, "{summary}");
    assert_eq!(summary["frames_not_encoded_by_pace"].as_u64(), Some(used - 4), "{summary}");
    assert!(nearest_m(&summary, "green", GREEN_CHAIR) < 0.45, "{}", summary["landmarks"]);
    assert!(nearest_m(&summary, "red", RED_CHAIR) < 0.45, "{}", summary["landmarks"]);
}

#[test]
fn a_negative_features_period_is_refused() {
    let out = Command::new(VLN)
        .args(["map", "--bag", "x.bag", "--out", "/tmp/never", "--features-period-s=-1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not a number of seconds >= 0"));
}

#[test]
fn a_run_whose_encoder_fused_nothing_fails_loudly() {
    // A 2 x 2 input is smaller than the generated encoder's 4 x 4 patch: it fails on every frame.
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("map_onnx_failing");
    let models = repo_root().join("models/generated");
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("mapper.yaml");
    std::fs::write(
        &config,
        format!(
            "visual_encoder:\n  model_path: {}\n  input_size: [2, 2]\ntext_encoder:\n  model_path: {}\n",
            models.join("visual_encoder.onnx").display(),
            models.join("text_encoder.onnx").display()
        ),
    )
    .unwrap();
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags/lab_spin.bag"))
        .arg("--out")
        .arg(&dir)
        .arg("--config")
        .arg(&config)
        .args(["--encoder", "onnx"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary["frames_used"].as_u64().unwrap() > 15, "{summary}");
    assert_eq!(summary["frames_fused"], 0, "{summary}");
    assert!(stderr.contains("fused the features of none of the"), "{stderr}");
    assert!(stderr.contains("the encoder failed on"), "{stderr}");
    // The geometry is still there.
    assert!(dir.join("map.vlmap").is_file() && dir.join("occupancy.png").is_file());
}
