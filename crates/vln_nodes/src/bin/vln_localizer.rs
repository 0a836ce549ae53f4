//! `vln_localizer` node: `/vln/plan`, `/odom`, `/vln/vlmap/occupancy` and `/vln/action_done` in;
//! `/vln/goal`, `/vln/status` (latched) and `/vln/markers` out; the map asked through the mapper's
//! `/vln/vlmap/query` service; `~where_is` answers "where is X?". Config:
//! `config/vln_localizer.yaml` (see `vln_nodes::localizer::LocalizerNodeConfig`).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use tracing::{info, warn};
use vln_core::Clock;
use vln_msgs::{visualization_msgs as viz, vln_msgs as vm};
use vln_nodes::localizer::{
    load_text_encoder, LocalizerNode, LocalizerNodeConfig, LocalizerOut, PlanRecord, RosQueryTransport,
    ServiceMapQuery,
};
use vln_nodes::{subscribe_occupancy, subscribe_odometry, subscribe_tf, WarnOnce};
use vln_ros::RosClock;

struct Io {
    goal: rosrust::Publisher<vm::PointGoal>,
    status: rosrust::Publisher<vm::EpisodeStatus>,
    markers: rosrust::Publisher<viz::MarkerArray>,
}

impl Io {
    fn send(&self, out: LocalizerOut) {
        let results = [
            out.goal.map(|m| self.goal.send(m)),
            out.status.map(|m| self.status.send(m)),
            out.markers.map(|m| self.markers.send(m)),
        ];
        for e in results.into_iter().flatten().filter_map(Result::err) {
            warn!(error = %e, "could not publish");
        }
    }
}

type Node = LocalizerNode<ServiceMapQuery<RosQueryTransport>>;

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_localizer")?;
    let config: LocalizerNodeConfig = vln_ros::load_config(&ros)?;
    let topics = config.topics.clone();
    let state_path = config.state_path.clone();
    let encoder = load_text_encoder(&config.text_encoder)
        .map_err(|e| anyhow!(e))
        .context("loading the text encoder")?;
    let transport = RosQueryTransport::new(&ros, &topics.query_service, config.query_timeout_s)
        .map_err(|e| anyhow!(e))?;
    let period = Duration::from_secs_f64(1.0 / config.update_rate_hz);
    let node: Node = LocalizerNode::new(config, ServiceMapQuery::new(encoder, transport))
        .map_err(|e| anyhow!(e))
        .context("localizer config")?;
    let clock = RosClock::new(Arc::clone(&ros));
    let state = vln_ros::launch_run_id(&ros).and_then(|run_id| PlanRecord::new(&state_path, run_id));
    let mut node = node;
    node.set_plan_before_restart(state.as_ref().and_then(PlanRecord::running_before_restart));
    let node = Arc::new(Mutex::new(node));
    let mut status = ros.publish(&topics.status, 10).map_err(ros_err)?;
    status.set_latching(true);
    let io = Arc::new(Io {
        goal: ros.publish(&topics.goal, 10).map_err(ros_err)?,
        status,
        markers: ros.publish(&topics.markers, 2).map_err(ros_err)?,
    });
    let warn = Arc::new(WarnOnce::default());

    let _odom = subscribe_odometry(&ros, &topics.odom, &node, &warn, |n, pose| n.on_odometry(pose))
        .map_err(ros_err)?;
    let _tf = subscribe_tf(&ros, &topics.tf, &node, &warn, |n, m| n.on_tf(m)).map_err(ros_err)?;
    let _occupancy =
        subscribe_occupancy(&ros, &topics.occupancy, &node, &warn, |n, _, grid| n.on_occupancy(grid))
            .map_err(ros_err)?;
    let (n, o, c) = (Arc::clone(&node), Arc::clone(&io), clock.clone());
    let _plan = ros
        .subscribe(&topics.plan, 10, move |msg: vm::Plan| {
            let Ok(mut n) = n.lock() else { return };
            let before = n.plan_stamp();
            o.send(n.on_plan(&msg, c.now()));
            if let (Some(record), Some(stamp)) = (&state, n.plan_stamp().filter(|s| Some(*s) != before)) {
                if let Err(e) = record.save(stamp) {
                    warn!(error = %format!("{e:#}"), "could not record the running plan");
                }
            }
        })
        .map_err(ros_err)?;
    let (n, o, c) = (Arc::clone(&node), Arc::clone(&io), clock.clone());
    let _done = ros
        .subscribe(&topics.action_done, 10, move |msg: vm::DiscreteAction| {
            let Ok(mut n) = n.lock() else { return };
            o.send(n.on_action_done(&msg, c.now()));
        })
        .map_err(ros_err)?;
    let n = Arc::clone(&node);
    let _where_is = ros
        .service::<vm::WhereIs, _>(&topics.where_is_service, move |req| {
            let mut n = n.lock().map_err(|_| "localizer state poisoned".to_string())?;
            Ok(n.where_is(&req.label))
        })
        .map_err(ros_err)?;
    info!(query = %topics.query_service, "localizer ready");

    while ros.is_ok() {
        std::thread::sleep(period);
        let Ok(mut n) = node.lock() else { break };
        io.send(n.update(clock.now()));
    }
    Ok(())
}

fn ros_err(e: rosrust::error::Error) -> anyhow::Error {
    anyhow!("ROS: {e}")
}
