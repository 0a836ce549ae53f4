//! `vln_bridge` node: `/vln/action` in, velocity commands on `/mobile_base/commands/velocity`
//! closed on `/odom`, `/vln/action_done` out; bumper / cliff events, stale odometry and shutdown
//! stop the base. Config: `config/vln_bridge.yaml` (see `vln_nodes::bridge::BridgeNodeConfig`).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use tracing::{info, warn};
use vln_core::Clock;
use vln_msgs::{geometry_msgs, kobuki_msgs, nav_msgs, vln_msgs as vm};
use vln_nodes::bridge::{BridgeNode, BridgeNodeConfig, BridgeOut};
use vln_nodes::WarnOnce;
use vln_ros::RosClock;

struct Io {
    twist: rosrust::Publisher<geometry_msgs::Twist>,
    done: rosrust::Publisher<vm::DiscreteAction>,
    ros: Arc<rosrust::api::Ros>,
}

impl Io {
    fn send(&self, out: BridgeOut) {
        if let Some(t) = out.twist {
            if let Err(e) = self.twist.send(t) {
                warn!(error = %e, "could not publish the velocity command");
            }
        }
        for mut d in out.done {
            d.header.stamp = self.ros.now();
            if let Err(e) = self.done.send(d) {
                warn!(error = %e, "could not publish action_done");
            }
        }
    }
}

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_bridge")?;
    let config: BridgeNodeConfig = vln_ros::load_config(&ros)?;
    let topics = config.topics.clone();
    let period = Duration::from_secs_f64(1.0 / config.control_rate_hz);
    let node =
        Arc::new(Mutex::new(BridgeNode::new(config).map_err(|e| anyhow!(e)).context("bridge config")?));
    let clock = RosClock::new(Arc::clone(&ros));
    let io = Arc::new(Io {
        twist: ros.publish(&topics.velocity, 10).map_err(ros_err)?,
        done: ros.publish(&topics.action_done, 10).map_err(ros_err)?,
        ros: Arc::clone(&ros),
    });

    let warn = Arc::new(WarnOnce::default());
    let (n, w) = (Arc::clone(&node), Arc::clone(&warn));
    let _odom = ros
        .subscribe(&topics.odom, 50, move |msg: nav_msgs::Odometry| {
            let Ok(mut node) = n.lock() else { return };
            if let Err(e) = node.on_odometry(&msg) {
                w.warn("odometry", &e.to_string());
            }
        })
        .map_err(ros_err)?;
    let _tf = vln_nodes::subscribe_tf(&ros, &topics.tf, &node, &warn, |n, m| n.on_tf(m)).map_err(ros_err)?;
    let (n, o, c) = (Arc::clone(&node), Arc::clone(&io), clock.clone());
    let _action = ros
        .subscribe(&topics.action, 10, move |msg: vm::DiscreteAction| {
            let Ok(mut node) = n.lock() else { return };
            o.send(node.on_action(&msg, c.now()));
        })
        .map_err(ros_err)?;
    let (n, o, c, w) = (Arc::clone(&node), Arc::clone(&io), clock.clone(), Arc::clone(&warn));
    let _bumper = ros
        .subscribe(&topics.bumper, 10, move |msg: kobuki_msgs::BumperEvent| {
            let Ok(mut node) = n.lock() else { return };
            match node.on_bumper(&msg, c.now()) {
                Ok(out) => o.send(out),
                Err(e) => w.warn("bumper", &e),
            }
        })
        .map_err(ros_err)?;
    let (n, o, c, w) = (Arc::clone(&node), Arc::clone(&io), clock.clone(), Arc::clone(&warn));
    let _cliff = ros
        .subscribe(&topics.cliff, 10, move |msg: kobuki_msgs::CliffEvent| {
            let Ok(mut node) = n.lock() else { return };
            match node.on_cliff(&msg, c.now()) {
                Ok(out) => o.send(out),
                Err(e) => w.warn("cliff", &e),
            }
        })
        .map_err(ros_err)?;
    info!(velocity = %topics.velocity, "bridge ready");

    // The control loop follows ROS time (sim time under /use_sim_time): a simulator running
    // faster than real time gets as many control updates per simulated second as the robot,
    // so motions end where they would (wall-time ticks overshot 15 deg turns by 2.5 deg at 3x).
    // ROS time is polled on a short wall period; a clock that jumps back (a bag restarting)
    // ticks at once.
    let poll = Duration::from_millis(2).min(period);
    let mut last_tick = clock.now();
    while ros.is_ok() {
        std::thread::sleep(poll);
        let now = clock.now();
        let since_s = now.secs_since(last_tick);
        if (0.0..period.as_secs_f64()).contains(&since_s) {
            continue;
        }
        last_tick = now;
        let Ok(mut node) = node.lock() else { break };
        io.send(node.tick(now));
    }
    if let Ok(mut node) = node.lock() {
        io.send(node.shutdown(clock.now()));
        info!("bridge shut down: base stopped");
    }
    // Let the last zero twist leave before the publishers drop.
    std::thread::sleep(Duration::from_millis(200));
    Ok(())
}

fn ros_err(e: rosrust::error::Error) -> anyhow::Error {
    anyhow!("ROS: {e}")
}
