//! Language indexing and spatial goals: grounding macro-actions on the visual-language map.
//! The label list `[landmark, default labels..., other]` is sent to the mapper through the
//! [`MapQuery`] trait, the cells that won for the landmark are clustered with DBSCAN, the instance
//! nearest in front of the robot is chosen (the paper's grounding, [`GroundingMode::Paper`]), and
//! each macro-action of DESIGN.md becomes a waypoint in the odometry frame plus the egocentric
//! polar goal the controller wants. [`GroundingMode::Evidence`] (the default) reads an attributed
//! landmark on whole clusters against the other attributes of its group and re-grounds a step's
//! landmark when the map shows a clearly better one. A landmark that is not on the map is looked
//! for by turning in place and then by frontier exploration ([`explore`]). [`PlanExecutor`] is
//! the pure state machine that sequences a plan (time and pose injected); the `vln_localizer` ROS
//! node is a thin shell around it. Nothing here knows about ROS.

pub mod cluster;
pub mod config;
pub mod executor;
pub mod explore;
pub mod goals;
pub mod ground;
pub mod labels;
pub mod snap;

pub use cluster::{
    choose_cluster, find_clusters, find_clusters_of, read_attribute, AttributeReading, ChoiceReason, Cluster,
};
pub use config::{
    ChoiceConfig, ClusterConfig, ExecutorConfig, ExploreConfig, GoalConfig, GroundingMode, LabelConfig,
    LocalizerConfig,
};
pub use executor::{
    Completion, ControllerReport, ExecutionState, ExecutionStatus, ExecutorInput, GoalCommand, PlanExecutor,
    Update,
};
pub use explore::{find_frontiers, Frontier};
pub use goals::SpatialGoal;
pub use ground::{FixedAnswer, Grounding, LandmarkClusters, LandmarkFix, Localizer, MapQuery};
pub use labels::{Family, LabelList, MATTERPORT_40};
pub use snap::Snap;

/// Errors of the localizer core.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocalizerError {
    /// A configuration value out of range.
    #[error("invalid localizer config: {0}")]
    InvalidConfig(String),
    /// A landmark phrase that is empty after trimming.
    #[error("landmark must not be empty")]
    EmptyLandmark,
    /// More labels than a query's label index can hold (`vln_core::MAX_QUERY_LABELS`).
    #[error("{0} labels: a map query holds at most 32768 (its label index is an int16)")]
    TooManyLabels(usize),
    /// A macro-action that cannot be grounded as given.
    #[error("invalid macro-action: {0}")]
    InvalidAction(String),
    /// A grid whose data does not match its size.
    #[error("malformed grid: {0}")]
    MalformedGrid(String),
    /// The map query failed (service down, bad answer); the step is left unchanged.
    #[error("map query failed: {0}")]
    Query(String),
    /// No free cell near a waypoint that fell inside an obstacle.
    #[error("no free cell within {radius_cells} cells of cell ({col}, {row})")]
    NoFreeCell {
        /// Column of the waypoint's cell.
        col: i32,
        /// Row of the waypoint's cell.
        row: i32,
        /// Search radius, cells.
        radius_cells: i32,
    },
    /// A plan with no steps.
    #[error("the plan is empty")]
    EmptyPlan,
}
