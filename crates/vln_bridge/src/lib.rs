//! The driver bridge's pure core: it executes one discrete action (forward 0.25 m, turn 15 deg) as
//! a stream of velocity commands closed on odometry, with speed limits, acceleration ramps,
//! tolerances, a per-action timeout and safety stops on bumper / cliff / wheel-drop events, stale
//! odometry and shutdown, and reports the achieved motion. Time comes in with every call (no clock
//! is read here); the `vln_bridge` node feeds [`ActionExecutor`] odometry, sensor events and
//! control ticks and publishes the [`Twist`]s and [`Completion`]s it returns.

pub mod config;
pub mod executor;

pub use config::BridgeConfig;
pub use executor::{
    ActionExecutor, Completion, FailureReason, Hazard, Motion, OdomSample, Outcome, Output, SafetyEvent,
    Twist,
};

/// Errors of the bridge core.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BridgeError {
    /// A config value out of range.
    #[error("invalid bridge config: {0}")]
    InvalidConfig(String),
    /// A motion was started while another one runs.
    #[error("a motion is already running")]
    Busy,
    /// A motion was started after shutdown.
    #[error("the bridge has shut down")]
    ShutDown,
    /// A motion with a non-finite amount.
    #[error("invalid motion {0}")]
    InvalidMotion(String),
}
