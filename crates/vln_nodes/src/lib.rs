//! The vln-ros ROS node binaries and what they share beyond `vln_ros`: conversions between the
//! cores' domain types (plans, ...) and vln_msgs. Each binary's `main` is short: load the config
//! from its private namespace, build the core, wire topics, spin.

pub mod mapper_node;
pub mod plan;
pub mod sim_node;
