//! The launch files parse with Debian's roslaunch, start the nodes they should, and load each
//! node's parameters from `config/` into its private namespace. `locobot.launch` is checked with
//! `drivers:=false` (realsense2_camera and kobuki are not Debian packages), and the scale-out
//! variant with the mapper on another machine parses too.
#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers panic on purpose

use std::process::Command;

use vln_testkit::{repo_root, ros_env};

fn roslaunch(args: &[&str]) -> String {
    let log_dir = tempfile::tempdir().unwrap();
    let out = Command::new("/usr/bin/roslaunch")
        .args(args)
        .envs(ros_env("http://localhost:1/", log_dir.path()))
        .output()
        .expect("running roslaunch (scripts/setup.sh installs it)");
    assert!(
        out.status.success(),
        "roslaunch {args:?} failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn nodes_of(args: &[&str]) -> Vec<String> {
    let mut full = vec!["--nodes"];
    full.extend_from_slice(args);
    let mut nodes: Vec<String> =
        roslaunch(&full).lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect();
    nodes.sort();
    nodes
}

fn params_of(args: &[&str]) -> serde_json::Value {
    let mut full = vec!["--dump-params"];
    full.extend_from_slice(args);
    let yaml = roslaunch(&full);
    serde_yaml::from_str(&yaml).unwrap()
}

const FIVE: [&str; 5] = ["/vln_bridge", "/vln_controller", "/vln_localizer", "/vln_mapper", "/vln_parser"];

#[test]
fn sim_launch_runs_the_simulator_and_the_five_nodes_with_their_configs() {
    let nodes = nodes_of(&["vln", "sim.launch"]);
    let mut expected: Vec<String> = FIVE.iter().map(|s| s.to_string()).collect();
    expected.push("/vln_sim".into());
    expected.sort();
    assert_eq!(nodes, expected);

    let params = params_of(&["vln", "sim.launch", "seed:=42"]);
    assert_eq!(params["/use_sim_time"], true);
    assert_eq!(params["/vln_sim/sim/seed"], 42);
    for node in ["vln_sim", "vln_mapper", "vln_localizer", "vln_controller", "vln_bridge", "vln_parser"] {
        let loaded =
            params.as_object().unwrap().keys().filter(|k| k.starts_with(&format!("/{node}/"))).count();
        assert!(loaded > 0, "no parameters loaded for {node}");
    }
    // The profile (default paper_locobot) goes to the simulator and the mapper, which lay its
    // sections over their config files; the simulator's text encoder is the lexical one.
    for node in ["vln_sim", "vln_mapper"] {
        let profile = params[format!("/{node}/profile")].as_str().unwrap().to_owned();
        assert!(profile.ends_with("config/profiles/paper_locobot.yaml"), "{node}: {profile}");
        assert!(std::path::Path::new(&profile).is_file(), "{profile}");
    }
    // Each shipped profile's text encoder is the one sim.launch picks for it.
    for profile in ["ideal", "paper_locobot", "slippery"] {
        let arg = format!("profile:={profile}");
        let params = params_of(&["vln", "sim.launch", &arg]);
        assert!(params["/vln_sim/profile"]
            .as_str()
            .unwrap()
            .ends_with(&format!("config/profiles/{profile}.yaml")));
        let file =
            std::fs::read_to_string(repo_root().join(format!("config/profiles/{profile}.yaml"))).unwrap();
        let file: serde_yaml::Value = serde_yaml::from_str(&file).unwrap();
        let want = file["text_encoder"].as_str().unwrap();
        let text = params["/vln_mapper/text_encoder/model_path"].as_str().unwrap();
        assert!(text.ends_with(want), "{profile}: launch {text}, profile {want}");
        assert_eq!(params["/vln_localizer/text_encoder/model_path"].as_str().unwrap(), text);
    }
    let onnx = params_of(&["vln", "sim.launch", "encoder:=onnx"]);
    let onnx_text = onnx["/vln_mapper/text_encoder/model_path"].as_str().unwrap();
    assert!(onnx_text.ends_with("models/generated/text_encoder_c512.onnx"), "{onnx_text}");
    let onnx_visual = onnx["/vln_mapper/visual_encoder/model_path"].as_str().unwrap();
    assert!(onnx_visual.ends_with("models/generated/visual_encoder_palette480.onnx"), "{onnx_visual}");
    let with_rviz = nodes_of(&["vln", "sim.launch", "rviz:=true"]);
    assert!(with_rviz.contains(&"/rviz".to_string()), "{with_rviz:?}");
}

#[test]
fn locobot_launch_without_drivers_runs_the_five_nodes() {
    let nodes = nodes_of(&["vln", "locobot.launch", "drivers:=false"]);
    assert_eq!(nodes, FIVE.to_vec());
    // no evaluation profile on the real robot
    let params = params_of(&["vln", "locobot.launch", "drivers:=false"]);
    assert_eq!(params["/vln_mapper/profile"], "");
    let scaled_out = nodes_of(&["vln", "locobot.launch", "drivers:=false", "mapper_host:=gpu-workstation"]);
    assert_eq!(scaled_out, FIVE.to_vec());
}

#[test]
fn replay_launch_plays_a_bag_into_the_mapper_and_localizer() {
    let bag = repo_root().join("tests/data/bags/lab_spin.bag");
    let bag_arg = format!("bag:={}", bag.display());
    let nodes = nodes_of(&["vln", "replay.launch", &bag_arg]);
    assert_eq!(nodes, ["/rosbag_play", "/vln_localizer", "/vln_mapper", "/vln_parser"]);
    let params = params_of(&["vln", "replay.launch", &bag_arg]);
    assert_eq!(params["/use_sim_time"], true);
    // Each roslaunch run gets its own launch id (a respawn keeps it; the next launch does not).
    let again = params_of(&["vln", "replay.launch", &bag_arg]);
    let id = params["/vln/launch_id"].as_str().unwrap_or_default().to_string();
    assert!(!id.is_empty() && again["/vln/launch_id"].as_str() != Some(id.as_str()), "{id}");
    let sim = params_of(&["vln", "sim.launch"]);
    assert!(sim["/vln/launch_id"].as_str().is_some_and(|s| !s.is_empty() && s != id));
    // The config's topics unless the bag's are given.
    assert_eq!(params["/vln_mapper/topics/color"], "/camera/color/image_raw");
    let compressed = params_of(&["vln", "replay.launch", &bag_arg, "color_topic:=/c/image_raw/compressed"]);
    assert_eq!(compressed["/vln_mapper/topics/color"], "/c/image_raw/compressed");
    assert_eq!(compressed["/vln_mapper/topics/depth"], params["/vln_mapper/topics/depth"]);
}
