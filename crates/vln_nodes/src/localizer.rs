//! Glue of the `vln_localizer` node around the pure [`vln_localizer::PlanExecutor`]: plans in
//! (`/vln/plan`, a new plan replaces the running one), odometry, the mapper's occupancy grid and
//! the bridge's completions in; `/vln/goal`, the latched `/vln/status` and rviz markers out; the
//! map is asked through the mapper's `/vln/vlmap/query` service with text embeddings from the ONNX
//! CLIP text encoder (cached per label). A map service that does not answer is retried at every
//! update with the reason in the status, and fails the plan after a configured number of tries.

use serde::{Deserialize, Serialize};
use vln_core::{Cell, LabelGrid, LabelScore, MapFrame, OccupancyGrid, Pose2, QueryAnswer, Stamp};
use vln_localizer::{
    ControllerReport, ExecutionState, ExecutionStatus, ExecutorInput, LandmarkFix, LocalizerConfig,
    LocalizerError, MapQuery, PlanExecutor, Update,
};
use vln_models::{TextEncoder, TextEncoderConfig};
use vln_msgs::{geometry_msgs, std_msgs, visualization_msgs as viz, vln_msgs as vm};
use vln_ros::convert::{quaternion_from_yaw, stamp_from_time, time_from_stamp};

use crate::map_frame::MapPose;

/// Topic and service names of the localizer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizerTopics {
    /// Plans in (vln_msgs/Plan).
    pub plan: String,
    /// Odometry in (nav_msgs/Odometry).
    pub odom: String,
    /// Transforms in (tf2_msgs/TFMessage): the mapper's `map -> odom` when it corrects the pose.
    pub tf: String,
    /// The mapper's occupancy grid in (nav_msgs/OccupancyGrid).
    pub occupancy: String,
    /// The bridge's completions in (vln_msgs/DiscreteAction).
    pub action_done: String,
    /// Point goals out (vln_msgs/PointGoal).
    pub goal: String,
    /// Progress out, latched (vln_msgs/EpisodeStatus).
    pub status: String,
    /// rviz markers out (visualization_msgs/MarkerArray).
    pub markers: String,
    /// The mapper's query service (vln_msgs/QueryMap).
    pub query_service: String,
    /// The "where is X?" service offered (vln_msgs/WhereIs).
    pub where_is_service: String,
}

impl Default for LocalizerTopics {
    fn default() -> Self {
        Self {
            plan: "/vln/plan".into(),
            odom: "/odom".into(),
            tf: "/tf".into(),
            occupancy: "/vln/vlmap/occupancy".into(),
            action_done: "/vln/action_done".into(),
            goal: "/vln/goal".into(),
            status: "/vln/status".into(),
            markers: "/vln/markers".into(),
            query_service: "/vln/vlmap/query".into(),
            where_is_service: "~where_is".into(),
        }
    }
}

/// The `vln_localizer` node's configuration (`config/vln_localizer.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizerNodeConfig {
    /// The localizer core: labels, clustering, choice, spatial goals, plan execution.
    pub localizer: LocalizerConfig,
    /// The CLIP text encoder (its C must equal the mapper's feature dimension).
    pub text_encoder: TextEncoderConfig,
    /// Topic and service names.
    pub topics: LocalizerTopics,
    /// The odometry frame: goals and markers are given in it while no `map -> odom` is known.
    pub odom_frame: String,
    /// The map frame: once the mapper publishes `map -> odom` (pose correction on), poses,
    /// goals and markers are in it.
    pub map_frame: String,
    /// Updates per second on the timer (each `/vln/action_done` also updates).
    pub update_rate_hz: f64,
    /// A map query that has not answered within this fails, seconds.
    pub query_timeout_s: f64,
    /// Consecutive failed map queries before the plan fails.
    pub max_query_failures: u32,
    /// Longest plan accepted, steps.
    pub max_plan_steps: usize,
    /// Where the node records the plan it runs and the roslaunch run (`/run_id`), so that a node
    /// respawned in the same run does not run that plan again when the parser's latched copy
    /// reaches it (relative: the node's working directory, ROS_HOME under roslaunch); empty: off.
    pub state_path: String,
}

impl Default for LocalizerNodeConfig {
    fn default() -> Self {
        Self {
            localizer: LocalizerConfig::default(),
            text_encoder: TextEncoderConfig::default(),
            topics: LocalizerTopics::default(),
            odom_frame: "odom".into(),
            map_frame: "map".into(),
            update_rate_hz: 2.0,
            query_timeout_s: 5.0,
            max_query_failures: 5,
            max_plan_steps: 32,
            state_path: "vln_localizer_plan.json".into(),
        }
    }
}

impl LocalizerNodeConfig {
    /// Checks the node's own fields (the core checks its config when it is built).
    pub fn validate(&self) -> Result<(), String> {
        self.localizer.validate().map_err(|e| e.to_string())?;
        for (name, v) in [("update_rate_hz", self.update_rate_hz), ("query_timeout_s", self.query_timeout_s)]
        {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be positive and finite, got {v}"));
            }
        }
        if self.max_query_failures == 0 || self.max_plan_steps == 0 {
            return Err("max_query_failures and max_plan_steps must be at least 1".into());
        }
        Ok(())
    }
}

/// How a query request reaches the mapper (the ROS service in the node, anything in tests).
pub trait QueryTransport: Send {
    /// One request; `Err` says why there is no answer.
    fn call(&self, request: vm::QueryMapReq) -> Result<vm::QueryMapRes, String>;
}

/// [`MapQuery`] through the mapper's service: labels -> text embeddings (cached per label by the
/// encoder) -> `QueryMap` request -> per-cell best labels.
pub struct ServiceMapQuery<T> {
    encoder: Box<dyn TextEncoder>,
    transport: T,
}

impl<T: QueryTransport> ServiceMapQuery<T> {
    /// A query over `transport` with `encoder`'s embeddings.
    pub fn new(encoder: Box<dyn TextEncoder>, transport: T) -> Self {
        Self { encoder, transport }
    }
}

impl<T: QueryTransport> MapQuery for ServiceMapQuery<T> {
    fn query(&mut self, labels: &[String], scored: usize) -> Result<QueryAnswer, LocalizerError> {
        let texts: Vec<&str> = labels.iter().map(String::as_str).collect();
        let embeddings =
            self.encoder.encode(&texts).map_err(|e| LocalizerError::Query(format!("text encoder: {e}")))?;
        let request = vm::QueryMapReq {
            num_labels: labels.len() as u32,
            text_embeddings: embeddings.data,
            num_scored_labels: scored as u32,
        };
        let response = self.transport.call(request).map_err(LocalizerError::Query)?;
        answer_from_response(response, labels.len(), scored)
    }

    fn text_cosines(&mut self, phrase: &str, labels: &[String]) -> Result<Option<Vec<f32>>, LocalizerError> {
        vln_models::text_cosines(self.encoder.as_mut(), phrase, labels)
            .map(Some)
            .map_err(|e| LocalizerError::Query(format!("text encoder: {e}")))
    }
}

/// The mapper's answer with the scores of its first `scored` labels, every size checked (the
/// scores are moved, not copied: `scored` x cells floats).
pub fn answer_from_response(
    mut res: vm::QueryMapRes,
    num_labels: usize,
    scored: usize,
) -> Result<QueryAnswer, LocalizerError> {
    let best = label_grid_from_response(&res, num_labels)?;
    let answer = QueryAnswer { best, scored, scores: std::mem::take(&mut res.label_scores) };
    if !answer.is_consistent() {
        return Err(LocalizerError::Query(format!(
            "answer of {} cells holds {} label scores for {scored} labels",
            answer.best.data.len(),
            answer.scores.len()
        )));
    }
    Ok(answer)
}

/// The mapper's answer as a label grid, every size and index checked.
pub fn label_grid_from_response(
    res: &vm::QueryMapRes,
    num_labels: usize,
) -> Result<LabelGrid, LocalizerError> {
    let bad = |m: String| LocalizerError::Query(m);
    if !res.success {
        return Err(bad(format!("the mapper refused the query: {}", res.message)));
    }
    if !(res.resolution_m.is_finite() && res.resolution_m > 0.0) {
        return Err(bad(format!("answer with resolution {} m", res.resolution_m)));
    }
    let n = res.width as usize * res.height as usize;
    if res.best_label.len() != n || res.score.len() != n {
        return Err(bad(format!(
            "answer of {}x{} cells holds {} labels and {} scores",
            res.width,
            res.height,
            res.best_label.len(),
            res.score.len()
        )));
    }
    let frame = MapFrame {
        resolution_m: res.resolution_m,
        width_cells: res.frame_width_cells,
        height_cells: res.frame_height_cells,
    };
    let mut data = Vec::with_capacity(n);
    for (&label, &score) in res.best_label.iter().zip(&res.score) {
        data.push(match label {
            l if l < 0 => None,
            l if (l as usize) < num_labels => Some(LabelScore { label: l as u16, score }),
            l => return Err(bad(format!("answer names label {l} of {num_labels}"))),
        });
    }
    Ok(LabelGrid {
        frame,
        origin: Cell { col: res.origin_col, row: res.origin_row },
        width: res.width,
        height: res.height,
        data,
    })
}

/// The plan the localizer runs, recorded with the roslaunch run so that a respawned node knows
/// which plan its previous life was running (JSON, written atomically).
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRecord {
    path: std::path::PathBuf,
    run_id: String,
}

#[derive(Debug, Serialize, Deserialize)]
struct PlanRecordFile {
    run_id: String,
    plan_stamp_ns: i64,
}

impl PlanRecord {
    /// The record at `path` for the run `run_id`; `None` when recording is off (empty path) or the
    /// node runs outside roslaunch (no run id).
    pub fn new(path: &str, run_id: String) -> Option<Self> {
        (!path.is_empty() && !run_id.is_empty()).then(|| Self { path: path.into(), run_id })
    }

    /// Records that the plan stamped `stamp` is running.
    pub fn save(&self, stamp: Stamp) -> anyhow::Result<()> {
        use anyhow::Context;
        let text = serde_json::to_string(&PlanRecordFile {
            run_id: self.run_id.clone(),
            plan_stamp_ns: stamp.nanos,
        })?;
        crate::write_atomically(&self.path, text.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))
    }

    /// The plan this run's previous life of the node was running, if the record is this run's.
    pub fn running_before_restart(&self) -> Option<Stamp> {
        let text = std::fs::read_to_string(&self.path).ok()?;
        let file: PlanRecordFile = serde_json::from_str(&text).ok()?;
        (file.run_id == self.run_id).then_some(Stamp { nanos: file.plan_stamp_ns })
    }
}

/// What one update (or plan) asks the node to publish.
#[derive(Debug, Clone, Default)]
pub struct LocalizerOut {
    /// The goal for the controller.
    pub goal: Option<vm::PointGoal>,
    /// The status, when it changed.
    pub status: Option<vm::EpisodeStatus>,
    /// Markers, when there is a goal.
    pub markers: Option<viz::MarkerArray>,
}

/// The localizer's state between callbacks.
pub struct LocalizerNode<Q> {
    config: LocalizerNodeConfig,
    executor: PlanExecutor,
    query: Q,
    pose: MapPose,
    occupancy: Option<OccupancyGrid>,
    /// The controller's stop for the current step since the last update: reached, or the reason
    /// it gave up (the executor decides what it means).
    controller_stop: Option<Result<(), String>>,
    /// The goal being sent: its step, whether it is a look around, and since when. A stop
    /// stamped before it began answers the previous goal (a look that just found the landmark).
    goal_phase: Option<(u32, u32, Stamp)>,
    instruction: String,
    /// A failure the executor cannot know of (the map service is gone).
    failure: Option<(usize, String)>,
    query_failures: u32,
    last_status: Option<(u8, u32, String)>,
    /// Moving actions (forward, turns) the bridge completed for the current plan: the episode's
    /// steps, as the paper and `vln eval` count them.
    moving_steps: u32,
    /// The stamp of the plan that was running when this node's previous life ended (same run).
    plan_before_restart: Option<Stamp>,
    /// The stamp of the last plan started.
    plan_stamp: Option<Stamp>,
    /// The base is to be stopped (a goal where it stands) as soon as a pose is known.
    stop_pending: bool,
}

impl<Q: MapQuery> LocalizerNode<Q> {
    /// A node around `query` with a checked config.
    pub fn new(config: LocalizerNodeConfig, query: Q) -> Result<Self, String> {
        config.validate()?;
        let executor = PlanExecutor::new(config.localizer.clone()).map_err(|e| e.to_string())?;
        Ok(Self {
            pose: MapPose::new(&config.map_frame, &config.odom_frame),
            config,
            executor,
            query,
            occupancy: None,
            controller_stop: None,
            goal_phase: None,
            instruction: String::new(),
            failure: None,
            query_failures: 0,
            last_status: None,
            moving_steps: 0,
            plan_before_restart: None,
            plan_stamp: None,
            stop_pending: false,
        })
    }

    /// The stamp of the plan that was running when this node's previous life (a crash, in the
    /// same roslaunch run) ended. When the parser's latched copy of that plan arrives, it is not
    /// run again: that would repeat its motions ("move forward 1 m" twice). It fails with the
    /// reason and the base is stopped.
    pub fn set_plan_before_restart(&mut self, stamp: Option<Stamp>) {
        self.plan_before_restart = stamp.filter(|s| *s > Stamp::default());
    }

    /// The stamp of the last plan started (for the node to record).
    pub fn plan_stamp(&self) -> Option<Stamp> {
        self.plan_stamp
    }

    /// The config in force.
    pub fn config(&self) -> &LocalizerNodeConfig {
        &self.config
    }

    /// The newest odometry pose (carried into `map` once `map -> odom` is known).
    pub fn on_odometry(&mut self, odom_from_base: Pose2) {
        self.pose.on_odometry(odom_from_base);
    }

    /// A `/tf` message: the mapper's `map -> odom`, when it holds one.
    pub fn on_tf(&mut self, msg: &vln_msgs::tf2_msgs::TFMessage) -> Result<(), String> {
        self.pose.on_tf(msg).map(|_| ())
    }

    /// The frame goals, markers and answers are given in.
    pub fn frame(&self) -> &str {
        self.pose.frame()
    }

    /// The newest occupancy grid.
    pub fn on_occupancy(&mut self, grid: OccupancyGrid) {
        self.occupancy = Some(grid);
    }

    /// A new plan replaces the running one; a plan that does not validate is refused with the
    /// reason (in the status when nothing runs) and the running one goes on.
    pub fn on_plan(&mut self, msg: &vm::Plan, now: Stamp) -> LocalizerOut {
        let given_at = stamp_from_time(msg.header.stamp);
        if self.plan_before_restart == Some(given_at) {
            self.plan_before_restart = None;
            let reason = format!(
                "the localizer restarted while running this plan (given at {:.1} s): it is not run \
                 again, as that would repeat its motions; the base is stopped. Give the instruction again",
                given_at.as_secs_f64()
            );
            tracing::warn!(instruction = %msg.instruction, %reason, "plan from before a restart");
            self.instruction = msg.instruction.clone();
            self.failure = Some((0, reason));
            self.last_status = None;
            self.stop_pending = true;
            return self.update(now);
        }
        let started = crate::plan::plan_from_msg(msg, self.config.max_plan_steps)
            .map_err(|e| format!("{e:#}"))
            .and_then(|plan| self.executor.start(plan.actions().to_vec()).map_err(|e| e.to_string()));
        match started {
            Ok(()) => {
                tracing::info!(instruction = %msg.instruction, steps = msg.actions.len(), "plan started");
                self.plan_stamp = Some(given_at);
                self.instruction = msg.instruction.clone();
                self.failure = None;
                self.query_failures = 0;
                self.controller_stop = None;
                self.goal_phase = None;
                self.last_status = None;
                self.moving_steps = 0;
                self.update(now)
            }
            Err(reason) => {
                tracing::warn!(%reason, "plan refused");
                let running = matches!(
                    self.executor.status().state,
                    ExecutionState::Running | ExecutionState::Searching
                ) && self.failure.is_none();
                if running {
                    return LocalizerOut::default();
                }
                let mut status = self.status_msg(&self.executor.status(), now);
                status.state = vm::EpisodeStatus::FAILED;
                status.instruction = msg.instruction.clone();
                status.reason = format!("plan refused: {reason}");
                self.last_status = None;
                LocalizerOut { status: Some(status), ..LocalizerOut::default() }
            }
        }
    }

    /// A completion from the bridge. A stop for the current step tells the executor that the
    /// controller is done with it: reached, or given up with a reason (unreachable goal, goal
    /// inside an obstacle, step limit, a failed motion), which fails the plan
    /// (`vln_localizer::ControllerReport`).
    pub fn on_action_done(&mut self, msg: &vm::DiscreteAction, now: Stamp) -> LocalizerOut {
        let status = self.executor.status();
        let active = matches!(status.state, ExecutionState::Running | ExecutionState::Searching);
        // A moving action the base executed (a refused or unknown one moved nothing).
        let moving =
            (vm::DiscreteAction::MOVE_FORWARD..=vm::DiscreteAction::TURN_RIGHT).contains(&msg.action);
        let executed = msg.success || msg.forward_m != 0.0 || msg.turn_rad != 0.0;
        if active && moving && executed && self.failure.is_none() {
            self.moving_steps += 1;
        }
        let stamp = vln_ros::convert::stamp_if_set(msg.header.stamp);
        let before_this_goal = matches!((self.goal_phase, stamp), (Some((_, _, since)), Some(stamp))
            if stamp < since);
        if msg.action == vm::DiscreteAction::STOP
            && active
            && msg.action_index as usize == status.action_index
        {
            if before_this_goal {
                tracing::debug!(?stamp, "a stop for the previous goal of this step, ignored");
                return self.update(now);
            }
            self.controller_stop = Some(if msg.success { Ok(()) } else { Err(msg.reason.clone()) });
        }
        self.update(now)
    }

    /// One update of the executor; returns what to publish.
    pub fn update(&mut self, now: Stamp) -> LocalizerOut {
        if self.failure.is_some() {
            let status = self.status_msg(&self.executor.status(), now);
            let goal = self.stop_goal(now);
            return LocalizerOut { status: self.changed(status), goal, ..LocalizerOut::default() };
        }
        let Some(pose) = self.pose.pose() else {
            let mut status = self.status_msg(&self.executor.status(), now);
            if status.state == vm::EpisodeStatus::RUNNING {
                status.reason = format!("{}: waiting for odometry", status.reason);
            }
            return LocalizerOut { status: self.changed(status), ..LocalizerOut::default() };
        };
        let stop = self.controller_stop.take();
        let input = ExecutorInput {
            now,
            pose,
            controller: stop.as_ref().map(ControllerReport::from),
            occupancy: self.occupancy.as_ref(),
        };
        let result = self.executor.update(&input, &mut self.query);
        let (update, query_error): (Option<Update>, Option<LocalizerError>) = match result {
            Ok(mut u) => {
                let e = u.query_error.take();
                (Some(u), e)
            }
            Err(e) => (None, Some(e)),
        };
        let mut out = LocalizerOut::default();
        let mut status = match &update {
            Some(u) => self.status_msg(&u.status, now),
            None => self.status_msg(&self.executor.status(), now),
        };
        match query_error {
            Some(e) => {
                self.query_failures += 1;
                let n = self.query_failures;
                let max = self.config.max_query_failures;
                if n >= max {
                    let reason = format!("map query failed {n} times in a row, giving up: {e}");
                    tracing::warn!(%reason, "plan failed");
                    self.failure = Some((status.action_index as usize, reason));
                    status = self.status_msg(&self.executor.status(), now);
                } else {
                    status.reason =
                        format!("{}: map query failed ({n} of {max}), retrying: {e}", status.reason);
                }
            }
            None if update.is_some() => self.query_failures = 0,
            None => {}
        }
        if let Some(u) = update.filter(|_| self.failure.is_none()) {
            if let Some(goal) = &u.goal {
                let phase = (goal.action_index as u32, goal.phase);
                if self.goal_phase.map(|(i, s, _)| (i, s)) != Some(phase) {
                    self.goal_phase = Some((phase.0, phase.1, now));
                }
                let mut msg = vm::PointGoal {
                    rho_m: goal.polar.rho_m,
                    phi_rad: goal.polar.phi_rad,
                    target_yaw_rad: goal.heading_rad.unwrap_or(f64::NAN),
                    heading_only: goal.heading_rad.is_some(),
                    action_index: goal.action_index as u32,
                    step: u.status.updates as u32,
                    ..Default::default()
                };
                msg.header.frame_id = self.pose.frame().to_owned();
                msg.header.stamp = time_from_stamp(now);
                msg.target.x = goal.target_in_odom[0];
                msg.target.y = goal.target_in_odom[1];
                out.markers =
                    Some(markers(self.pose.frame(), now, &u.landmarks, &u.frontiers, goal.target_in_odom));
                out.goal = Some(msg);
            }
        }
        out.status = self.changed(status);
        out
    }

    /// When a stop is pending and the pose is known: a goal where the base stands (the controller
    /// is done at once and stops).
    fn stop_goal(&mut self, now: Stamp) -> Option<vm::PointGoal> {
        let pose = self.pose.pose().filter(|_| self.stop_pending)?;
        self.stop_pending = false;
        let mut msg = vm::PointGoal { target_yaw_rad: f64::NAN, ..Default::default() };
        msg.header.frame_id = self.pose.frame().to_owned();
        msg.header.stamp = time_from_stamp(now);
        msg.target.x = pose.x_m;
        msg.target.y = pose.y_m;
        Some(msg)
    }

    /// "Where is X?": every cluster of `label`, nearest first.
    pub fn where_is(&mut self, label: &str) -> vm::WhereIsRes {
        let mut res = vm::WhereIsRes { frame_id: self.pose.frame().to_owned(), ..Default::default() };
        let pose = self.pose.pose().unwrap_or_default();
        match self.executor.localizer().where_is_explained(label, pose, &mut self.query) {
            Ok((clusters, why)) => {
                res.success = true;
                res.message = match clusters.first() {
                    None => match why {
                        Some(why) => format!("'{label}' is not on the map: {why}"),
                        None => format!("'{label}' is not on the map"),
                    },
                    Some(c) => format!(
                        "{} instance(s) of '{label}'; nearest at ({:.2}, {:.2}), {:.2} m away",
                        clusters.len(),
                        c.centre_in_odom[0],
                        c.centre_in_odom[1],
                        c.distance_from(pose)
                    ),
                };
                for c in &clusters {
                    res.centres.push(geometry_msgs::Point {
                        x: c.centre_in_odom[0],
                        y: c.centre_in_odom[1],
                        z: 0.0,
                    });
                    res.radii_m.push(c.radius_m);
                    res.sizes_cells.push(c.size_cells as u32);
                    res.distances_m.push(c.distance_from(pose));
                    res.bearings_rad.push(c.bearing_from(pose));
                }
            }
            Err(e) => res.message = e.to_string(),
        }
        res
    }

    fn changed(&mut self, status: vm::EpisodeStatus) -> Option<vm::EpisodeStatus> {
        let key = (status.state, status.action_index, status.reason.clone());
        if self.last_status.as_ref() == Some(&key) {
            return None;
        }
        self.last_status = Some(key);
        Some(status)
    }

    fn status_msg(&self, s: &ExecutionStatus, now: Stamp) -> vm::EpisodeStatus {
        let mut msg = vm::EpisodeStatus {
            state: match s.state {
                ExecutionState::Idle => vm::EpisodeStatus::IDLE,
                ExecutionState::Running => vm::EpisodeStatus::RUNNING,
                ExecutionState::Searching => vm::EpisodeStatus::SEARCHING,
                ExecutionState::Succeeded => vm::EpisodeStatus::SUCCEEDED,
                ExecutionState::Failed => vm::EpisodeStatus::FAILED,
            },
            instruction: self.instruction.clone(),
            action_index: s.action_index as u32,
            num_actions: s.num_actions as u32,
            action: s.action.as_ref().and_then(|a| serde_json::to_string(a).ok()).unwrap_or_default(),
            step: self.moving_steps,
            reason: s.reason.clone(),
            ..Default::default()
        };
        if let Some((index, reason)) = &self.failure {
            msg.state = vm::EpisodeStatus::FAILED;
            msg.action_index = *index as u32;
            msg.action = self
                .executor
                .plan()
                .get(*index)
                .and_then(|a| serde_json::to_string(a).ok())
                .unwrap_or_default();
            msg.reason = reason.clone();
        }
        msg.header.stamp = time_from_stamp(now);
        msg
    }
}

fn colour(r: f32, g: f32, b: f32, a: f32) -> std_msgs::ColorRGBA {
    std_msgs::ColorRGBA { r, g, b, a }
}

/// A cluster's label in rviz: the landmark, whether it was chosen, and with evidence grounding
/// of an attribute how the cluster reads ("red chair (chosen), reads as red chair +0.012").
fn marker_text(landmark: &str, cluster: &vln_localizer::Cluster, chosen: bool) -> String {
    let mut text = if chosen { format!("{landmark} (chosen)") } else { landmark.to_owned() };
    if let Some(a) = &cluster.attribute {
        text.push_str(&format!(", reads as {} {:+.3}", a.best, a.margin));
    }
    text
}

/// rviz markers: every cluster of every landmark (the chosen one green, others grey) with its
/// label, while exploring the frontiers (namespace `frontiers`, as explore_lite's `~frontiers`:
/// the chosen one blue, others light blue, each with its score, path and unknown area), and the
/// waypoint as a red sphere. The first marker deletes the previous set.
pub fn markers(
    frame_id: &str,
    now: Stamp,
    landmarks: &[LandmarkFix],
    frontiers: &[vln_localizer::Frontier],
    waypoint_in_odom: [f64; 2],
) -> viz::MarkerArray {
    let mut header = std_msgs::Header { frame_id: frame_id.into(), ..Default::default() };
    header.stamp = time_from_stamp(now);
    let base = |id: i32, ns: &str, kind: u8, at: [f64; 2], z: f64| {
        let mut m = viz::Marker {
            header: header.clone(),
            ns: ns.into(),
            id,
            type_: i32::from(kind),
            action: i32::from(viz::Marker::ADD),
            ..Default::default()
        };
        m.pose.position = geometry_msgs::Point { x: at[0], y: at[1], z };
        m.pose.orientation = quaternion_from_yaw(0.0);
        m
    };
    let mut clear = viz::Marker {
        header: header.clone(),
        action: i32::from(viz::Marker::DELETEALL),
        ..Default::default()
    };
    clear.pose.orientation = quaternion_from_yaw(0.0);
    let mut out = vec![clear];
    let mut id = 0;
    for fix in landmarks {
        for (i, c) in fix.clusters.iter().enumerate() {
            let chosen = i == fix.chosen;
            let mut m = base(id, "clusters", viz::Marker::CYLINDER, c.centre_in_odom, 0.05);
            let d = (2.0 * c.radius_m).max(0.1);
            m.scale = geometry_msgs::Vector3 { x: d, y: d, z: 0.1 };
            m.color = if chosen { colour(0.1, 0.8, 0.2, 0.6) } else { colour(0.6, 0.6, 0.6, 0.4) };
            out.push(m);
            id += 1;
            let mut t = base(id, "labels", viz::Marker::TEXT_VIEW_FACING, c.centre_in_odom, 0.5);
            t.scale.z = 0.2;
            t.color = colour(1.0, 1.0, 1.0, 1.0);
            t.text = marker_text(&fix.landmark, c, chosen);
            out.push(t);
            id += 1;
        }
    }
    for (i, f) in frontiers.iter().enumerate() {
        let mut m = base(id, "frontiers", viz::Marker::SPHERE, f.target_in_odom, 0.05);
        let d = (f.size_cells as f64).sqrt().clamp(1.0, 10.0) * 0.05;
        m.scale = geometry_msgs::Vector3 { x: d, y: d, z: 0.05 };
        m.color = if i == 0 { colour(0.1, 0.3, 1.0, 0.8) } else { colour(0.5, 0.7, 1.0, 0.5) };
        out.push(m);
        id += 1;
        let mut t = base(id, "frontier_scores", viz::Marker::TEXT_VIEW_FACING, f.target_in_odom, 0.35);
        t.scale.z = 0.15;
        t.color = colour(0.7, 0.85, 1.0, 1.0);
        t.text = format!(
            "{:.2} ({:.1} m, {:.1} m2 unknown, {} hint)",
            f.score, f.path_m, f.unknown_m2, f.hint_cells
        );
        out.push(t);
        id += 1;
    }
    let mut w = base(id, "waypoint", viz::Marker::SPHERE, waypoint_in_odom, 0.1);
    w.scale = geometry_msgs::Vector3 { x: 0.2, y: 0.2, z: 0.2 };
    w.color = colour(0.9, 0.1, 0.1, 0.9);
    out.push(w);
    viz::MarkerArray { markers: out }
}

/// The text encoder of the config, boxed for [`ServiceMapQuery`].
pub fn load_text_encoder(config: &TextEncoderConfig) -> Result<Box<dyn TextEncoder>, String> {
    let encoder = vln_models::OnnxTextEncoder::load(config).map_err(|e| e.to_string())?;
    Ok(Box::new(encoder))
}

/// The mapper's query service through rosrust, with a time limit: a probe first (an absent
/// service fails at once instead of through rosrust's connection retries), then the call on a
/// helper thread so a mapper that hangs cannot stall the localizer.
pub struct RosQueryTransport {
    client: std::sync::Arc<rosrust::Client<vm::QueryMap>>,
    service: String,
    timeout: std::time::Duration,
}

impl RosQueryTransport {
    /// A client of `service` on the node `ros`.
    pub fn new(ros: &rosrust::api::Ros, service: &str, timeout_s: f64) -> Result<Self, String> {
        let client = ros.client::<vm::QueryMap>(service).map_err(|e| format!("ROS: {e}"))?;
        Ok(Self {
            client: std::sync::Arc::new(client),
            service: service.into(),
            timeout: std::time::Duration::from_secs_f64(timeout_s),
        })
    }
}

impl QueryTransport for RosQueryTransport {
    fn call(&self, request: vm::QueryMapReq) -> Result<vm::QueryMapRes, String> {
        let service = &self.service;
        self.client
            .probe(self.timeout)
            .map_err(|e| format!("map service {service} is not available: {e}"))?;
        let (tx, rx) = std::sync::mpsc::channel();
        let client = std::sync::Arc::clone(&self.client);
        std::thread::spawn(move || {
            let _ = tx.send(client.req(&request).map_err(|e| e.to_string()));
        });
        match rx.recv_timeout(self.timeout) {
            Ok(Ok(Ok(res))) => Ok(res),
            Ok(Ok(Err(message))) => Err(format!("map service {service} failed: {message}")),
            Ok(Err(e)) => Err(format!("calling map service {service}: {e}")),
            Err(_) => Err(format!("map service {service} did not answer within {:?}", self.timeout)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A node whose map answers every query with no labelled cell.
    fn node_with_empty_map() -> LocalizerNode<vln_localizer::FixedAnswer> {
        let empty = LabelGrid {
            frame: MapFrame::new(0.05, 10.0, 10.0).unwrap(),
            origin: Cell { col: 0, row: 0 },
            width: 0,
            height: 0,
            data: Vec::new(),
        };
        LocalizerNode::new(
            LocalizerNodeConfig::default(),
            vln_localizer::FixedAnswer(QueryAnswer::best_only(empty)),
        )
        .unwrap()
    }

    #[test]
    fn the_status_counts_the_moving_actions_of_the_current_plan() {
        let mut node = node_with_empty_map();
        node.on_odometry(Pose2::default());
        let plan = vm::Plan {
            instruction: "move forward 2 m".into(),
            actions: vec![vm::MacroAction { name: "move_forward".into(), dist_m: 2.0, ..Default::default() }],
            ..Default::default()
        };
        let t = Stamp::from_secs_f64(10.0);
        node.on_plan(&plan, t);
        let done = |action: u8| vm::DiscreteAction { action, success: true, ..Default::default() };
        for action in
            [vm::DiscreteAction::MOVE_FORWARD, vm::DiscreteAction::TURN_LEFT, vm::DiscreteAction::STOP]
        {
            node.on_action_done(&done(action), t);
        }
        // A refused motion and an unknown action moved nothing: not steps.
        let refused = vm::DiscreteAction { action: 1, success: false, ..Default::default() };
        node.on_action_done(&refused, t);
        node.on_action_done(&vm::DiscreteAction { action: 99, success: false, ..Default::default() }, t);
        // Two moving actions; the stop is not a step.
        assert_eq!(node.status_msg(&node.executor.status(), t).step, 2);
        // A new plan starts counting again.
        node.on_plan(&plan, t);
        assert_eq!(node.status_msg(&node.executor.status(), t).step, 0);
    }

    #[test]
    fn a_late_stop_of_the_look_that_found_the_landmark_does_not_end_the_step() {
        let mut node = node_with_empty_map();
        node.on_odometry(Pose2::default());
        let plan = vm::Plan {
            instruction: "go to the chair".into(),
            actions: vec![vm::MacroAction {
                name: "move_to".into(),
                landmark: "chair".into(),
                ..Default::default()
            }],
            ..Default::default()
        };
        let look = node.on_plan(&plan, Stamp::from_secs_f64(10.0)).goal.expect("a look");
        assert!(look.heading_only);
        // The chair comes into the map 2 m ahead (label 0, the landmark, in a 10 m frame).
        let frame = MapFrame::new(0.05, 10.0, 10.0).unwrap();
        let mut grid = LabelGrid::filled(frame, Cell { col: 0, row: 0 }, 200, 200, None);
        for i in 0..grid.data.len() {
            let p = frame.cell_centre_in_odom(grid.cell_at(i));
            let chair = (p[0] - 2.0).abs() < 0.2 && p[1].abs() < 0.2;
            grid.data[i] = Some(LabelScore { label: if chair { 0 } else { 5 }, score: 0.5 });
        }
        node.query.0 = QueryAnswer::best_only(grid);
        let goal = node.update(Stamp::from_secs_f64(12.0)).goal.expect("a goal to the chair");
        assert!(!goal.heading_only && goal.target.x > 1.0, "{goal:?}");
        let stop_at = |secs: f64| {
            let mut m =
                vm::DiscreteAction { action: vm::DiscreteAction::STOP, success: true, ..Default::default() };
            m.header.stamp = time_from_stamp(Stamp::from_secs_f64(secs));
            m
        };
        // The look's stop, decided before the chair goal was sent, arrives late: ignored.
        let out = node.on_action_done(&stop_at(11.9), Stamp::from_secs_f64(12.1));
        assert_eq!(node.executor.status().state, ExecutionState::Running, "{:?}", out.status);
        // The controller's stop for the chair goal ends the step.
        node.on_action_done(&stop_at(12.5), Stamp::from_secs_f64(12.5));
        assert_eq!(node.executor.status().state, ExecutionState::Succeeded);
    }

    #[test]
    fn a_respawned_localizer_does_not_repeat_the_plan_it_was_running() {
        let node = node_with_empty_map;
        let mut plan = vm::Plan {
            instruction: "move forward 1 m".into(),
            actions: vec![vm::MacroAction { name: "move_forward".into(), dist_m: 1.0, ..Default::default() }],
            ..Default::default()
        };
        plan.header.stamp = time_from_stamp(Stamp::from_secs_f64(40.0));
        let t = Stamp::from_secs_f64(41.0);
        // The first life runs it and says which plan it runs.
        let mut first = node();
        assert_eq!(first.on_plan(&plan, t).status.unwrap().state, vm::EpisodeStatus::RUNNING);
        assert_eq!(first.plan_stamp(), Some(Stamp::from_secs_f64(40.0)));
        // The second life is told, and the parser's latched copy of that plan reaches it.
        let mut second = node();
        second.set_plan_before_restart(first.plan_stamp());
        let out = second.on_plan(&plan, t);
        let status = out.status.expect("a status");
        assert_eq!(status.state, vm::EpisodeStatus::FAILED);
        assert_eq!(status.instruction, "move forward 1 m");
        assert!(status.reason.contains("not run again"), "{}", status.reason);
        // No pose yet: the stop goal waits for one, then is a goal where the base stands, once.
        assert!(out.goal.is_none());
        second.on_odometry(Pose2::new(1.5, -0.5, 0.3));
        let goal = second.update(t).goal.expect("the stop goal");
        assert_eq!((goal.target.x, goal.target.y, goal.rho_m), (1.5, -0.5, 0.0));
        assert!(second.update(t).goal.is_none(), "sent once");
        // The same instruction given again (a new stamp) runs.
        plan.header.stamp = time_from_stamp(Stamp::from_secs_f64(45.0));
        assert_eq!(second.on_plan(&plan, t).status.unwrap().state, vm::EpisodeStatus::RUNNING);
        // The record on disk: this run's previous life is found, another run's is not.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plan.json");
        let record = PlanRecord::new(path.to_str().unwrap(), "run-a".into()).unwrap();
        assert_eq!(record.running_before_restart(), None);
        record.save(Stamp::from_secs_f64(40.0)).unwrap();
        assert_eq!(record.running_before_restart(), Some(Stamp::from_secs_f64(40.0)));
        let other = PlanRecord::new(path.to_str().unwrap(), "run-b".into()).unwrap();
        assert_eq!(other.running_before_restart(), None);
        assert!(
            PlanRecord::new("", "run-a".into()).is_none()
                && PlanRecord::new("p.json", String::new()).is_none()
        );
        // A node that was not restarted runs whatever comes, unstamped plans too.
        let mut fresh = node();
        fresh.set_plan_before_restart(None);
        plan.header.stamp = time_from_stamp(Stamp::default());
        assert_eq!(fresh.on_plan(&plan, t).status.unwrap().state, vm::EpisodeStatus::RUNNING);
    }

    #[test]
    fn cluster_labels_in_rviz_say_how_an_attribute_reads() {
        let cluster = vln_localizer::Cluster {
            centre_in_odom: [1.0, 2.0],
            size_cells: 12,
            bbox_min: Cell { col: 0, row: 0 },
            bbox_max: Cell { col: 3, row: 3 },
            radius_m: 0.2,
            mean_score: 0.9,
            cells_in_odom: vec![[1.0, 2.0]],
            resolution_m: 0.05,
            attribute: Some(vln_localizer::AttributeReading { best: "red chair".into(), margin: 0.0123 }),
        };
        assert_eq!(marker_text("red chair", &cluster, true), "red chair (chosen), reads as red chair +0.012");
        let plain = vln_localizer::Cluster { attribute: None, ..cluster };
        assert_eq!(marker_text("chair", &plain, false), "chair");
    }

    #[test]
    fn broken_answers_are_refused_with_a_reason() {
        let mut res = vm::QueryMapRes {
            success: true,
            resolution_m: 0.05,
            frame_width_cells: 10,
            frame_height_cells: 10,
            width: 2,
            height: 1,
            best_label: vec![0, -1],
            score: vec![0.9, 0.0],
            ..Default::default()
        };
        let grid = label_grid_from_response(&res, 3).unwrap();
        assert_eq!(grid.data[0], Some(LabelScore { label: 0, score: 0.9 }));
        assert_eq!(grid.data[1], None);
        // Two labels' scores for the two cells, and an answer whose scores do not fit.
        res.label_scores = vec![0.9, f32::NAN, 0.4, f32::NAN];
        let answer = answer_from_response(res.clone(), 3, 2).unwrap();
        assert_eq!(answer.score(1, Cell { col: 0, row: 0 }), Some(0.4));
        assert!(answer_from_response(res.clone(), 3, 1)
            .unwrap_err()
            .to_string()
            .contains("4 label scores for 1 labels"));
        res.best_label[1] = 3;
        assert!(label_grid_from_response(&res, 3).unwrap_err().to_string().contains("label 3 of 3"));
        res.best_label.pop();
        assert!(label_grid_from_response(&res, 3).unwrap_err().to_string().contains("holds 1 labels"));
        res.success = false;
        res.message = "C does not match".into();
        assert!(label_grid_from_response(&res, 3).unwrap_err().to_string().contains("C does not match"));
    }
}
