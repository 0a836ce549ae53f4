//! `vln models check` on the generated models: good files pass with exit 0; a file that breaks
//! the contract names the tensor; files that meet the shapes but not the rest (features not
//! normalised, a vocabulary that is not CLIP's, encoders of different C) fail with exit 2 and say
//! which check and why.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Command, Output};

use vln_testkit::repo_root;

const VLN: &str = env!("CARGO_BIN_EXE_vln");

fn model(name: &str) -> String {
    repo_root().join("models/generated").join(name).display().to_string()
}

fn check(args: &[&str]) -> (Option<i32>, serde_json::Value, Output) {
    let out = Command::new(VLN).args(["models", "check", "--json"]).args(args).output().unwrap();
    let report = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out.status.code(), report, out)
}

/// The failed checks of each model: (kind, check name, detail).
fn failures(report: &serde_json::Value) -> Vec<(String, String, String)> {
    let mut out = Vec::new();
    for m in report["models"].as_array().unwrap() {
        for c in m["checks"].as_array().unwrap() {
            if !c["ok"].as_bool().unwrap() {
                let s = |k: &str| m.get(k).or(c.get(k)).unwrap().as_str().unwrap().to_string();
                out.push((
                    s("kind"),
                    c["name"].as_str().unwrap().to_string(),
                    c["detail"].as_str().unwrap().to_string(),
                ));
            }
        }
    }
    out
}

#[test]
fn the_generated_models_pass_every_check() {
    let (code, report, out) = check(&[
        "--visual-encoder",
        &model("visual_encoder_lseg480.onnx"),
        "--text-encoder",
        &model("text_encoder_c512.onnx"),
        "--policy",
        &model("point_goal_policy_resnet50.onnx"),
    ]);
    assert_eq!(code, Some(0), "{}\n{report:#}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(report["ok"], true);
    let checks: usize =
        report["models"].as_array().unwrap().iter().map(|m| m["checks"].as_array().unwrap().len()).sum();
    assert!(checks >= 14, "{report:#}");
    // The plain-text form says the same.
    let text = Command::new(VLN)
        .args(["models", "check", "--text-encoder", &model("text_encoder.onnx")])
        .output()
        .unwrap();
    assert!(text.status.success());
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(
        text.contains("ok    the tokenizer gives CLIP's token ids") && text.contains("all checks passed"),
        "{text}"
    );
}

#[test]
fn wrong_files_fail_naming_the_tensor_or_the_check() {
    let (code, report, _) = check(&[
        "--visual-encoder",
        &model("wrong_visual_encoder.onnx"),
        "--policy",
        &model("wrong_point_goal_policy.onnx"),
    ]);
    assert_eq!(code, Some(2), "{report:#}");
    let failed = failures(&report);
    assert!(
        failed.iter().any(|(k, _, d)| k == "visual encoder" && d.contains("tensor `image`")),
        "{failed:?}"
    );
    assert!(failed.iter().any(|(k, _, d)| k == "policy" && d.contains("tensor `logits`")), "{failed:?}");

    // The shapes hold, the features are not unit vectors.
    let (code, report, _) = check(&["--visual-encoder", &model("unnormalised_visual_encoder.onnx")]);
    assert_eq!(code, Some(2), "{report:#}");
    let failed = failures(&report);
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0].1, "features are L2-normalised per pixel", "{failed:?}");

    // Encoders that cannot share a map.
    let (code, report, _) = check(&[
        "--visual-encoder",
        &model("visual_encoder.onnx"),
        "--text-encoder",
        &model("text_encoder_c512.onnx"),
    ]);
    assert_eq!(code, Some(2), "{report:#}");
    let failed = failures(&report);
    assert!(
        failed.iter().any(|(_, n, d)| n == "visual and text encoders share C" && d.contains("32")),
        "{failed:?}"
    );

    // A missing file says how to make it.
    let (code, report, _) = check(&["--policy", "/nonexistent/ddppo.onnx"]);
    assert_eq!(code, Some(2));
    assert!(failures(&report)[0].2.contains("export_ddppo.py"), "{report:#}");
}

#[test]
fn a_vocabulary_that_is_not_clips_is_caught_from_a_mapper_config() {
    // CLIP's merges with two swapped: "chair" (token 4269 = merge 4269 - 512, line 1 + that) takes
    // another merge's place, so the tokenizer gives it another id.
    let dir = tempfile::tempdir().unwrap();
    let mut text = String::new();
    let gz = std::fs::read(repo_root().join("models/clip/bpe_simple_vocab_16e6.txt.gz")).unwrap();
    flate2::read::GzDecoder::new(gz.as_slice()).read_to_string(&mut text).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.swap(1 + 4269 - 512, 20_000);
    let vocab = dir.path().join("shifted_vocab.txt.gz");
    let mut enc =
        flate2::write::GzEncoder::new(std::fs::File::create(&vocab).unwrap(), flate2::Compression::fast());
    enc.write_all(lines.join("\n").as_bytes()).unwrap();
    enc.finish().unwrap();
    let config: PathBuf = dir.path().join("mapper.yaml");
    std::fs::write(
        &config,
        format!(
            "visual_encoder:\n  model_path: {}\ntext_encoder:\n  model_path: {}\n  vocab_path: {}\n",
            model("visual_encoder.onnx"),
            model("text_encoder.onnx"),
            vocab.display()
        ),
    )
    .unwrap();
    let (code, report, _) = check(&["--config", config.to_str().unwrap()]);
    assert_eq!(code, Some(2), "{report:#}");
    let failed = failures(&report);
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0].1, "the tokenizer gives CLIP's token ids");
    assert!(failed[0].2.contains("\"chair\"") && failed[0].2.contains("4269"), "{failed:?}");
    // The same config with the visual encoder flag replaced still reads the config's settings.
    let (code, report, _) =
        check(&["--config", config.to_str().unwrap(), "--text-encoder", &model("text_encoder_c512.onnx")]);
    assert_eq!(code, Some(2));
    assert!(
        failures(&report).iter().any(|(_, n, _)| n == "the tokenizer gives CLIP's token ids"),
        "{report:#}"
    );
    // Not a config of either kind.
    let bad = dir.path().join("bad.yaml");
    std::fs::write(&bad, "no_such_section: 1\n").unwrap();
    let out =
        Command::new(VLN).args(["models", "check", "--config", bad.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("neither a mapper config"), "{out:?}");
}
