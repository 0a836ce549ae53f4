//! `vln_sim` node: the simulated LoCoBot and its D435. Publishes the camera topics, /odom, /tf,
//! /tf_static, /clock (simulated time), ground truth and labels; follows
//! /mobile_base/commands/velocity or a script of discrete actions. Config: `config/vln_sim.yaml`;
//! topics and parameters: `crates/vln_nodes/src/sim_node.rs` and docs/vln_sim.md.

use anyhow::Result;
use vln_nodes::sim_node::{self, SimNodeConfig};

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_sim")?;
    // `~profile` (sim.launch profile:=NAME): its `sim` section over config/vln_sim.yaml.
    let sections = [vln_ros::ProfileSection { from: "sim", to: &["sim"] }];
    let config: SimNodeConfig = vln_ros::load_config_with_profile(&ros, &sections)?;
    sim_node::run(&ros, config)?;
    ros.shutdown_sender().shutdown();
    Ok(())
}
