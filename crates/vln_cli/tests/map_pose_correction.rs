//! `vln map --pose-correction` and the summary's `trajectory`: on a simulator bag (which records
//! the true pose on /vln/sim/ground_truth) the trajectory error of the poses the frames were mapped
//! at is reported with and without correction, and with correction what the corrector did.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

fn vln_map(dir: &str, extra: &[&str]) -> serde_json::Value {
    let out_dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(dir);
    let out = Command::new(VLN)
        .args(["map", "--bag"])
        .arg(repo_root().join("tests/data/bags/lab_two_spins.bag"))
        .arg("--out")
        .arg(&out_dir)
        .args(["--encoder", "none"])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn the_trajectory_error_is_reported_with_and_without_correction() {
    let plain = vln_map("map_trajectory_plain", &[]);
    let t = &plain["trajectory"];
    assert_eq!(t["pose_correction"], false, "{t}");
    let frames = plain["frames_used"].as_u64().unwrap();
    assert_eq!(t["against_truth"]["frames"].as_u64(), Some(frames), "{t}");
    // The fixture's odometry drifts little (docs: tests/data/bags/README.md): about a centimetre.
    let ate = t["against_truth"]["ate_rmse_m"].as_f64().unwrap();
    assert!(ate > 0.0 && ate < 0.03, "{t}");
    assert!((t["against_truth"]["path_m"].as_f64().unwrap() - 1.0).abs() < 0.1, "{t}");
    assert!(t.get("corrections").is_none());

    let corrected = vln_map("map_trajectory_corrected", &["--pose-correction"]);
    let t = &corrected["trajectory"];
    assert_eq!(t["pose_correction"], true, "{t}");
    let c = &t["corrections"];
    let attempts = c["attempts"].as_u64().unwrap();
    let accepted = c["accepted"].as_u64().unwrap();
    let refused: u64 = c["refused"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    // Every frame past the motion gate was either accepted or refused with a reason.
    assert!(attempts > 20 && accepted + refused == attempts, "{c}");
    assert!(t["against_truth"]["ate_rmse_m"].as_f64().unwrap().is_finite(), "{t}");
    assert_eq!(t["map_from_odom"].as_array().unwrap().len(), 3, "{t}");
    println!(
        "lab_two_spins: ATE {:.3} m at odometry, {:.3} m corrected ({accepted} of {attempts} matches taken)",
        ate,
        t["against_truth"]["ate_rmse_m"].as_f64().unwrap()
    );
}
