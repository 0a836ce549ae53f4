//! The vln-ros ROS node binaries and what they share beyond `vln_ros`: conversions between the
//! cores' domain types (plans, ...) and vln_msgs. Each binary's `main` is short: load the config
//! from its private namespace, build the core, wire topics, spin.

pub mod bridge;
pub mod controller;
pub mod localizer;
pub mod mapper_node;
pub mod plan;
pub mod sim_node;

/// Logs a bad input once per (input, reason) pair, then stays quiet about it (nodes skip bad
/// messages and keep running; a stream of identical warnings would bury everything else).
#[derive(Debug, Default)]
pub struct WarnOnce(std::sync::Mutex<std::collections::HashSet<(String, String)>>);

impl WarnOnce {
    /// Warns about `reason` for `input` unless that pair was reported before.
    pub fn warn(&self, input: &str, reason: &str) {
        let Ok(mut seen) = self.0.lock() else { return };
        if seen.insert((input.to_owned(), reason.to_owned())) {
            tracing::warn!(input, reason, "bad input skipped (reported once)");
        }
    }
}
