//! The config files of the three navigation nodes state the real defaults: each parses (unknown
//! fields would be errors) into exactly the `Default` of its node's config struct, so the file
//! documents what the node does when a field is left out.
#![allow(clippy::unwrap_used)]

use vln_nodes::bridge::BridgeNodeConfig;
use vln_nodes::controller::ControllerNodeConfig;
use vln_nodes::localizer::LocalizerNodeConfig;
use vln_testkit::repo_root;

fn load<T: serde::de::DeserializeOwned>(name: &str) -> T {
    let text = std::fs::read_to_string(repo_root().join("config").join(name)).unwrap();
    serde_yaml::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn node_config_files_hold_the_defaults() {
    let bridge: BridgeNodeConfig = load("vln_bridge.yaml");
    assert_eq!(bridge, BridgeNodeConfig::default());
    bridge.validate().unwrap();
    let controller: ControllerNodeConfig = load("vln_controller.yaml");
    assert_eq!(controller, ControllerNodeConfig::default());
    assert!(controller.policy.is_none(), "the map planner is the default");
    controller.validate().unwrap();
    let localizer: LocalizerNodeConfig = load("vln_localizer.yaml");
    assert_eq!(localizer, LocalizerNodeConfig::default());
    localizer.validate().unwrap();
}

#[test]
fn a_misspelt_field_is_an_error_naming_it() {
    let err = serde_yaml::from_str::<ControllerNodeConfig>("controller:\n  max_step: 3\n").unwrap_err();
    assert!(err.to_string().contains("max_step"), "{err}");
    let err = serde_yaml::from_str::<BridgeNodeConfig>("control_rate: 3\n").unwrap_err();
    assert!(err.to_string().contains("control_rate"), "{err}");
    let with_policy: ControllerNodeConfig =
        serde_yaml::from_str("policy:\n  model_path: models/generated/point_goal_policy.onnx\n").unwrap();
    assert!(with_policy.policy.is_some());
}
