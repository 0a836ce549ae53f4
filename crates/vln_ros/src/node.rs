//! Starting a node and reading its configuration.

use std::sync::Arc;

use rosrust::api::Ros;
use serde::de::DeserializeOwned;
use tracing::info;
use vln_core::{Clock, Stamp};

use crate::RosError;

/// Sets up logging (`RUST_LOG`, default info) and creates the node's rosrust handle. Ctrl-C
/// (SIGINT, as roslaunch sends) asks the handle to shut down, so `ros.is_ok()` loops end.
pub fn start_node(default_name: &str) -> Result<Arc<Ros>, RosError> {
    init_logging("info");
    let ros = Arc::new(Ros::new(default_name).map_err(|e| RosError::Ros(format!("{e}")))?);
    let shutdown = ros.shutdown_sender();
    // A second handler (tests that start several nodes in one process) is not an error.
    let _ = ctrlc::set_handler(move || shutdown.shutdown());
    info!(node = ros.name(), master = %rosrust_master_uri(), "node started");
    Ok(ros)
}

fn rosrust_master_uri() -> String {
    std::env::var("ROS_MASTER_URI").unwrap_or_else(|_| "(from __master:=)".into())
}

/// Logging to stderr through `tracing`, filtered by `RUST_LOG` (else `default_filter`, e.g. `info`).
pub fn init_logging(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal();
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Loads the node's config from its private namespace (`~`, filled by the launch file from
/// `config/<node>.yaml`). An empty namespace gives the defaults; a parameter the struct does not
/// know, or of the wrong type, is an error naming it (the structs deny unknown fields).
pub fn load_config<T: DeserializeOwned + Default>(ros: &Ros) -> Result<T, RosError> {
    let namespace = format!("{}/", ros.name());
    let bad = |reason: String| RosError::BadConfig { namespace: namespace.clone(), reason };
    let param = ros.param("~").ok_or_else(|| bad("cannot resolve ~".into()))?;
    let present = param.exists().map_err(|e| bad(format!("{e}")))?;
    if !present {
        info!(namespace = %namespace, "no parameters set: using the defaults");
        return Ok(T::default());
    }
    // Through JSON, so that integers stand in for floats (`dist: 1` for `dist: 1.0`) as YAML
    // users expect, and serde's own messages name the unknown or mistyped field.
    let value: serde_json::Value = param.get().map_err(|e| bad(format!("{e}")))?;
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}

/// ROS time (wall time, or `/clock` when `/use_sim_time` is set) as the cores' clock.
#[derive(Clone)]
pub struct RosClock {
    ros: Arc<Ros>,
}

impl RosClock {
    /// The clock of a node handle.
    pub fn new(ros: Arc<Ros>) -> Self {
        Self { ros }
    }
}

impl Clock for RosClock {
    fn now(&self) -> Stamp {
        crate::convert::stamp_from_time(self.ros.now())
    }
}
