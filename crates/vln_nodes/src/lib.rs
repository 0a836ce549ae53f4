//! The vln-ros ROS node binaries and what they share beyond `vln_ros`: conversions between the
//! cores' domain types (plans, ...) and vln_msgs. Each binary's `main` is short: load the config
//! from its private namespace, build the core, wire topics, spin.

pub mod bridge;
pub mod controller;
pub mod localizer;
pub mod map_frame;
pub mod mapper_node;
pub mod mapper_worker;
pub mod plan;
pub mod sensor_faults;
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

/// Subscribes `topic` for a node behind a mutex: each message is decoded with `decode` and the
/// value handed to `apply` under the lock; a message that does not decode is reported once per
/// reason as `input` and skipped (the node keeps running, its state untouched).
#[allow(clippy::too_many_arguments)] // a subscription's whole wiring, in the order it reads
pub fn subscribe_decoded<M, T, E, N, D, A>(
    ros: &rosrust::api::Ros,
    topic: &str,
    queue: usize,
    node: &std::sync::Arc<std::sync::Mutex<N>>,
    warn: &std::sync::Arc<WarnOnce>,
    input: &'static str,
    decode: D,
    apply: A,
) -> Result<rosrust::Subscriber, rosrust::error::Error>
where
    M: rosrust::Message,
    E: std::fmt::Display,
    N: Send + 'static,
    D: Fn(&M) -> Result<T, E> + Send + Sync + 'static,
    A: Fn(&mut N, T, &M) + Send + Sync + 'static,
{
    let (node, warn) = (std::sync::Arc::clone(node), std::sync::Arc::clone(warn));
    ros.subscribe(topic, queue, move |msg: M| match decode(&msg) {
        Ok(value) => {
            if let Ok(mut node) = node.lock() {
                apply(&mut node, value, &msg);
            }
        }
        Err(e) => warn.warn(input, &e.to_string()),
    })
}

/// [`subscribe_decoded`] for `/odom`: the base pose in the odometry frame.
pub fn subscribe_odometry<N: Send + 'static>(
    ros: &rosrust::api::Ros,
    topic: &str,
    node: &std::sync::Arc<std::sync::Mutex<N>>,
    warn: &std::sync::Arc<WarnOnce>,
    apply: impl Fn(&mut N, vln_core::Pose2) + Send + Sync + 'static,
) -> Result<rosrust::Subscriber, rosrust::error::Error> {
    subscribe_decoded(
        ros,
        topic,
        50,
        node,
        warn,
        "odometry",
        |m: &vln_msgs::nav_msgs::Odometry| vln_ros::convert::pose_from_odometry(m).map(|(_, pose)| pose),
        move |n, pose, _| apply(n, pose),
    )
}

/// Subscribes `/tf` for the mapper's `map -> odom` ([`map_frame::MapPose`]): each message goes
/// to `apply` under the lock; a transform it refuses is reported once per reason and skipped.
pub fn subscribe_tf<N: Send + 'static>(
    ros: &rosrust::api::Ros,
    topic: &str,
    node: &std::sync::Arc<std::sync::Mutex<N>>,
    warn: &std::sync::Arc<WarnOnce>,
    apply: impl Fn(&mut N, &vln_msgs::tf2_msgs::TFMessage) -> Result<(), String> + Send + Sync + 'static,
) -> Result<rosrust::Subscriber, rosrust::error::Error> {
    let (node, warn) = (std::sync::Arc::clone(node), std::sync::Arc::clone(warn));
    ros.subscribe(topic, 100, move |msg: vln_msgs::tf2_msgs::TFMessage| {
        if let Ok(mut node) = node.lock() {
            if let Err(e) = apply(&mut node, &msg) {
                warn.warn("tf", &e);
            }
        }
    })
}

/// [`subscribe_decoded`] for the mapper's occupancy grid, with its stamp.
pub fn subscribe_occupancy<N: Send + 'static>(
    ros: &rosrust::api::Ros,
    topic: &str,
    node: &std::sync::Arc<std::sync::Mutex<N>>,
    warn: &std::sync::Arc<WarnOnce>,
    apply: impl Fn(&mut N, vln_core::Stamp, vln_core::OccupancyGrid) + Send + Sync + 'static,
) -> Result<rosrust::Subscriber, rosrust::error::Error> {
    subscribe_decoded(
        ros,
        topic,
        2,
        node,
        warn,
        "occupancy",
        vln_ros::occupancy::occupancy_from_msg,
        move |n, grid, m: &vln_msgs::nav_msgs::OccupancyGrid| {
            apply(n, vln_ros::convert::stamp_from_time(m.header.stamp), grid)
        },
    )
}

/// Writes `bytes` to `path` atomically ([`vln_mapper::write_atomically`]): the nodes' state kept
/// across restarts is never half a file.
pub fn write_atomically(path: &std::path::Path, bytes: &[u8]) -> std::io::Result<()> {
    vln_mapper::write_atomically(path, |w| w.write_all(bytes))
}
