//! `vln_controller` node: `/vln/goal`, `/odom`, `/vln/vlmap/occupancy`, the depth camera,
//! `/vln/action_done` and the bumper in, one `/vln/action` per completed step out (map planner by
//! default, the DD-PPO policy when `policy` is configured), `~status` with the last decision's
//! reason. A bumper press during a forward step is marked on the planner's contact layer.
//! Config: `config/vln_controller.yaml` (see `vln_nodes::controller::ControllerNodeConfig`).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use tracing::{info, warn};
use vln_core::Clock;
use vln_msgs::{kobuki_msgs, sensor_msgs, std_msgs, vln_msgs as vm};
use vln_nodes::controller::{build_core, ControllerNode, ControllerNodeConfig, DepthFrame};
use vln_nodes::{subscribe_decoded, subscribe_occupancy, subscribe_odometry, subscribe_tf, WarnOnce};
use vln_ros::RosClock;

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_controller")?;
    let config: ControllerNodeConfig = vln_ros::load_config(&ros)?;
    let core = build_core(&config).map_err(|e| anyhow!(e)).context("building the decision core")?;
    let topics = config.topics.clone();
    let period = Duration::from_secs_f64(1.0 / config.poll_rate_hz);
    let node = ControllerNode::new(config, core).map_err(|e| anyhow!(e)).context("controller config")?;
    let uses_policy = node.uses_policy();
    let mut node = node;
    // Step ids apart from a previous life's (roslaunch respawns this node): 2^20 per life.
    node.number_steps_from((std::process::id() % 4096) << 20 | 1);
    let node = Arc::new(Mutex::new(node));
    let clock = RosClock::new(Arc::clone(&ros));
    let action_pub = Arc::new(ros.publish::<vm::DiscreteAction>(&topics.action, 10).map_err(ros_err)?);
    let mut status_pub = ros.publish::<std_msgs::String>(&topics.status, 10).map_err(ros_err)?;
    status_pub.set_latching(true);
    let warn = Arc::new(WarnOnce::default());

    let _odom = subscribe_odometry(&ros, &topics.odom, &node, &warn, |n, pose| n.on_odometry(pose))
        .map_err(ros_err)?;
    let _tf = subscribe_tf(&ros, &topics.tf, &node, &warn, |n, m| n.on_tf(m)).map_err(ros_err)?;
    let _occupancy = subscribe_occupancy(&ros, &topics.occupancy, &node, &warn, |n, stamp, grid| {
        n.on_occupancy(stamp, grid)
    })
    .map_err(ros_err)?;
    // Depth only matters to the policy; the planner works on the mapper's grid.
    let _depth = if uses_policy {
        Some(
            subscribe_decoded(
                &ros,
                &topics.depth,
                2,
                &node,
                &warn,
                "depth",
                vln_ros::images::decode_depth,
                |n, buf, m: &sensor_msgs::Image| {
                    let depth_m =
                        (0..buf.values.len()).map(|i| buf.values.metres_at(i).unwrap_or(0.0)).collect();
                    n.on_depth(DepthFrame {
                        stamp: vln_ros::convert::stamp_from_time(m.header.stamp),
                        width: buf.width,
                        height: buf.height,
                        depth_m,
                    });
                },
            )
            .map_err(ros_err)?,
        )
    } else {
        None
    };
    let (n, w) = (Arc::clone(&node), Arc::clone(&warn));
    let _goal = ros
        .subscribe(&topics.goal, 10, move |msg: vm::PointGoal| {
            if let Ok(mut n) = n.lock() {
                if let Err(e) = n.on_goal(&msg) {
                    w.warn("goal", &e);
                }
            }
        })
        .map_err(ros_err)?;
    let (n, p, c) = (Arc::clone(&node), Arc::clone(&action_pub), clock.clone());
    let _done = ros
        .subscribe(&topics.action_done, 10, move |msg: vm::DiscreteAction| {
            let Ok(mut n) = n.lock() else { return };
            if let Some(stop) = n.on_action_done(&msg, c.now()) {
                if let Err(e) = p.send(stop) {
                    warn!(error = %e, "could not publish the stop");
                }
            }
        })
        .map_err(ros_err)?;
    let (n, w) = (Arc::clone(&node), Arc::clone(&warn));
    let _bumper = ros
        .subscribe(&topics.bumper, 10, move |msg: kobuki_msgs::BumperEvent| {
            let Ok(mut n) = n.lock() else { return };
            if let Err(e) = n.on_bumper(msg.bumper, msg.state) {
                w.warn("bumper", &e);
            }
        })
        .map_err(ros_err)?;
    info!(policy = uses_policy, action = %topics.action, "controller ready");

    let mut last_status = String::new();
    while ros.is_ok() {
        std::thread::sleep(period);
        let Ok(mut n) = node.lock() else { break };
        if let Some(action) = n.poll(clock.now()) {
            if let Err(e) = action_pub.send(action) {
                warn!(error = %e, "could not publish the action");
            }
        }
        if n.last_reason() != last_status {
            last_status = n.last_reason().to_owned();
            if let Err(e) = status_pub.send(std_msgs::String { data: last_status.clone() }) {
                warn!(error = %e, "could not publish the status");
            }
        }
    }
    Ok(())
}

fn ros_err(e: rosrust::error::Error) -> anyhow::Error {
    anyhow!("ROS: {e}")
}
