//! The episode runner: the simulator, the mapper, the localizer's plan executor and a controller in
//! one process, in lockstep (render, map, ground, decide, act), deterministic for a seed.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use vln_controller::{
    BumperSide, ControllerConfig, DepthView, FollowGoal, GoalFollower, LocalController, MapController,
    Observation, Outcome,
};
use vln_core::{DiscreteAction, LabelGrid, OccupancyGrid, Pose2, QueryAnswer, Stamp};
use vln_localizer::{
    ControllerReport, ExecutionState, ExecutorInput, LocalizerConfig, LocalizerError, MapQuery, PlanExecutor,
};
use vln_mapper::{
    DepthFrame, DepthImage, FeatureImage, MapperConfig, PoseCorrectionConfig, PoseCorrector, VlMap,
};
use vln_models::{
    CameraFrame, OnnxTextEncoder, PolicyConfig, SemanticsConfig, TextEncoder, TextEncoderConfig,
    VisualEncoder,
};
use vln_parser::{MacroAction, RuleParser};
use vln_sim::{SimConfig, Simulator, World, LABEL_FLOOR, LABEL_WALL};

use crate::score::{score, EpisodeEnd};
use crate::task::Task;
use crate::EvalError;

/// Everything the runner can be tuned with; defaults are those of the nodes' cores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The mapper core (its `feature_dim` is set to the text encoder's).
    pub mapper: MapperConfig,
    /// Depth pose correction (the mapper node's `pose_correction`): on, each frame is mapped, and
    /// the robot located, at its corrected pose in `map`; off, at odometry.
    pub pose_correction: PoseCorrectionConfig,
    /// The localizer core.
    pub localizer: LocalizerConfig,
    /// The controller core.
    pub controller: ControllerConfig,
    /// The semantic stand-in whose features the mapper fuses (a profile's `semantics`): exact
    /// ground truth, or LSeg-like (seeded per task with the task's seed on top of its own).
    pub semantics: SemanticsConfig,
    /// The text encoder that embeds labels for the semantics and the map queries.
    pub text_encoder: TextEncoderConfig,
    /// The DD-PPO policy; the map planner drives when this is unset.
    pub policy: Option<PolicyConfig>,
    /// Iterations of the loop allowed per moving step before the episode is cut (stops, waits and
    /// query failures count as iterations too, so a stuck episode always ends).
    pub iterations_per_step: u32,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            mapper: MapperConfig::default(),
            pose_correction: PoseCorrectionConfig::default(),
            localizer: LocalizerConfig::default(),
            controller: ControllerConfig::default(),
            semantics: SemanticsConfig::default(),
            text_encoder: TextEncoderConfig {
                model_path: PathBuf::from("models/generated/text_encoder_lexical.onnx"),
                ..TextEncoderConfig::default()
            },
            policy: None,
            iterations_per_step: 3,
        }
    }
}

/// The outcome of one task, as printed on stdout (one JSON object per task).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    /// The task's id.
    pub task: String,
    /// Its experiment group.
    pub group: String,
    /// The instruction.
    pub instruction: String,
    /// The episode said it succeeded and the robot really ended in the goal region (within the
    /// success radius of the goal for tasks without a region) and passed every checkpoint
    /// ([`crate::score`]).
    pub success: bool,
    /// Succeeded (by its own outcome) and ended within 0.5 m of the point goal.
    pub success_0_5m: bool,
    /// Succeeded (by its own outcome) and ended within 0.1 m of the point goal.
    #[serde(default)]
    pub success_0_1m: bool,
    /// The true final position is in the goal region (or within the radius), whatever the outcome.
    #[serde(default)]
    pub in_region: bool,
    /// Per checkpoint of the task: the robot was in its region when that step finished.
    #[serde(default)]
    pub checkpoints: Vec<bool>,
    /// Where the robot really was when each step of the plan finished: (step index, true pose
    /// `[x_m, y_m, yaw_deg]` in the world).
    #[serde(default)]
    pub arrivals: Vec<(usize, [f64; 3])>,
    /// Distance from the true final position to the point goal, metres.
    pub dist_to_goal_m: f64,
    /// Pure motion: the distance the instruction asked for, metres.
    #[serde(default)]
    pub asked_m: Option<f64>,
    /// Pure motion: the distance really travelled from the start, metres.
    #[serde(default)]
    pub travelled_m: Option<f64>,
    /// The length of the path the robot really travelled (the simulator's true trajectory),
    /// metres; none when the task did not run.
    #[serde(default)]
    pub path_length_m: Option<f64>,
    /// The shortest path from the start through every checkpoint's region into the goal region in
    /// the world's true free space ([`crate::geodesic`]), metres; none for a landmark that is not
    /// in the world and for a goal the robot cannot reach.
    #[serde(default)]
    pub shortest_path_m: Option<f64>,
    /// Success weighted by path length, `success * shortest / max(path, shortest)`
    /// ([`crate::spl`]); none where the shortest path is none.
    #[serde(default)]
    pub spl: Option<f64>,
    /// Moving actions executed (forward and turns).
    pub steps: u32,
    /// The success radius used, metres.
    pub success_radius_m: f64,
    /// The true final pose in the world: x (m), y (m), yaw (deg).
    pub final_pose: [f64; 3],
    /// The goal in the world, metres.
    pub goal: [f64; 2],
    /// How the episode ended: succeeded, failed, parse_failed, step_limit, iteration_limit, or
    /// error (the task could not be run; the reason says why).
    pub outcome: String,
    /// The executor's (or parser's) last status text.
    pub reason: String,
    /// The plan the parser produced.
    pub plan: serde_json::Value,
    /// Collisions during the episode.
    pub collisions: u32,
    /// The episode said it succeeded but ended at another object than the task's (nearer to
    /// another object's footprint than to any of the task's, and outside the goal region), or it
    /// went somewhere for a landmark that is not in the world.
    #[serde(default)]
    pub wrong_object: bool,
    /// The seed of the episode's noise.
    pub seed: u64,
}

/// What an episode leaves besides its result: for the output images.
#[derive(Debug, Clone)]
pub struct EpisodeRecord {
    /// True poses of the base in the world, one per executed action (start first).
    pub trajectory_in_world: Vec<Pose2>,
    /// Where the odometry frame (= the map's) sits in the world.
    pub world_from_odom: Pose2,
    /// The final occupancy layer.
    pub occupancy: OccupancyGrid,
    /// The final semantic answer for the plan's label list (None when the plan had no landmark
    /// or could not be parsed).
    pub labels: Option<LabelGrid>,
    /// The names of that answer's labels: label index `i` of `labels` is `label_names[i]`.
    pub label_names: Vec<String>,
    /// How long each node's core took per loop iteration (wall seconds, this machine).
    pub timings: NodeTimings,
}

/// Wall time of each node's work per iteration of the episode loop, seconds: what the nodes
/// would spend per step on this machine. Measured by the harness, not by the cores.
#[derive(Debug, Clone, Default)]
pub struct NodeTimings {
    /// Mapper: integrate the depth frame, encode it, fuse the features.
    pub mapper_s: Vec<f64>,
    /// Localizer: one plan-executor update (grounding queries included).
    pub localizer_s: Vec<f64>,
    /// Controller: one decision of the goal follower.
    pub controller_s: Vec<f64>,
}

impl NodeTimings {
    /// Adds `other`'s times to these (over the tasks of a run).
    pub fn append(&mut self, other: &NodeTimings) {
        self.mapper_s.extend(&other.mapper_s);
        self.localizer_s.extend(&other.localizer_s);
        self.controller_s.extend(&other.controller_s);
    }
}

/// The map seen by the localizer, in process: the label embeddings from the text encoder, the
/// query on the live map.
pub struct InProcessQuery<'a> {
    /// The map.
    pub map: &'a VlMap,
    /// The text encoder (caching).
    pub text: &'a mut dyn TextEncoder,
}

impl MapQuery for InProcessQuery<'_> {
    fn query(&mut self, labels: &[String], scored: usize) -> Result<QueryAnswer, LocalizerError> {
        let names: Vec<&str> = labels.iter().map(String::as_str).collect();
        let embeddings = self.text.encode(&names).map_err(|e| LocalizerError::Query(e.to_string()))?;
        self.map
            .query_scored(&embeddings.data, labels.len(), scored)
            .map_err(|e| LocalizerError::Query(e.to_string()))
    }

    fn text_cosines(&mut self, phrase: &str, labels: &[String]) -> Result<Option<Vec<f32>>, LocalizerError> {
        vln_models::text_cosines(self.text, phrase, labels)
            .map(Some)
            .map_err(|e| LocalizerError::Query(e.to_string()))
    }
}

/// Runs tasks; holds the text encoder (its cache spans tasks) and the policy model.
pub struct Runner {
    config: EvalConfig,
    text: OnnxTextEncoder,
    parser: RuleParser,
}

impl std::fmt::Debug for Runner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner").field("config", &self.config).finish_non_exhaustive()
    }
}

impl Runner {
    /// Loads the text encoder and checks the configuration.
    pub fn new(config: EvalConfig) -> Result<Self, EvalError> {
        let text = OnnxTextEncoder::load(&config.text_encoder)?;
        // Checked here so a bad config fails before the first task.
        LocalizerConfig::validate(&config.localizer)?;
        MapController::new(config.controller.clone())?;
        if config.controller.heading_tolerance_deg > config.localizer.executor.heading_tolerance_deg {
            return Err(EvalError::Config(
                "controller.heading_tolerance_deg must not exceed localizer.executor.heading_tolerance_deg"
                    .into(),
            ));
        }
        if config.pose_correction.enabled {
            PoseCorrector::new(&config.pose_correction)?;
        }
        if config.iterations_per_step == 0 {
            return Err(EvalError::Config("iterations_per_step must be at least 1".into()));
        }
        let parser_defaults = vln_parser::ParserConfig::default();
        Ok(Self {
            config,
            text,
            parser: RuleParser::new(parser_defaults.max_steps, parser_defaults.max_input_chars),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &EvalConfig {
        &self.config
    }

    /// Runs one task closed-loop in `world` with `sim` settings (seed replaced by `seed`), with
    /// the configured decision core (the map planner, or the DD-PPO policy).
    pub fn run_task(
        &mut self,
        world: &World,
        sim: &SimConfig,
        task: &Task,
        seed: u64,
        max_steps: u32,
        success_radius_m: f64,
    ) -> Result<(TaskResult, EpisodeRecord), EvalError> {
        let core =
            vln_models::policy::build_controller(&self.config.controller, self.config.policy.as_ref())?;
        self.run_task_with(world, sim, task, seed, max_steps, success_radius_m, core)
    }

    /// [`Runner::run_task`] with another decision core (a baseline, or a robot that does nothing).
    #[allow(clippy::too_many_arguments)]
    pub fn run_task_with(
        &mut self,
        world: &World,
        sim: &SimConfig,
        task: &Task,
        seed: u64,
        max_steps: u32,
        success_radius_m: f64,
        core: Box<dyn LocalController + Send>,
    ) -> Result<(TaskResult, EpisodeRecord), EvalError> {
        let start = Pose2::new(task.start[0], task.start[1], task.start[2].to_radians());
        let sim_config = SimConfig { seed, ..sim.clone() };
        let mut sim = Simulator::new(world.clone(), sim_config, start, Stamp::default())
            .map_err(|e| EvalError::Task { task: task.id.clone(), reason: e.to_string() })?;
        let mut mapper_config = self.config.mapper.clone();
        mapper_config.feature_dim = self.text.dim();
        mapper_config.camera_mount = sim.config().camera.mount;
        let mut map = VlMap::new(mapper_config)?;
        let mut corrector = self
            .config
            .pose_correction
            .enabled
            .then(|| PoseCorrector::new(&self.config.pose_correction))
            .transpose()?;
        let mut semantics = semantic_encoder(world, &self.config.semantics, seed, &mut self.text)?;
        let mut follower = GoalFollower::new(&self.config.controller, core)?;
        let mut trajectory = vec![sim.true_pose()];
        let mut result = TaskResult {
            task: task.id.clone(),
            group: task.group(),
            instruction: task.instruction.clone(),
            success: false,
            success_0_5m: false,
            success_0_1m: false,
            in_region: false,
            checkpoints: Vec::new(),
            arrivals: Vec::new(),
            dist_to_goal_m: f64::NAN,
            asked_m: task.distance_m,
            travelled_m: None,
            path_length_m: None,
            shortest_path_m: None,
            spl: None,
            steps: 0,
            success_radius_m,
            final_pose: [0.0; 3],
            goal: task.goal,
            outcome: String::new(),
            reason: String::new(),
            plan: serde_json::Value::Null,
            collisions: 0,
            wrong_object: false,
            seed,
        };
        let mut landmarks: Vec<String> = Vec::new();
        let mut arrivals: Vec<(usize, Pose2)> = Vec::new();
        let mut timings = NodeTimings::default();
        match self.parser.parse(&task.instruction) {
            Err(e) => {
                result.outcome = "parse_failed".into();
                result.reason = e.to_string();
            }
            Ok(plan) => {
                result.plan = serde_json::to_value(&plan).unwrap_or(serde_json::Value::Null);
                let actions = plan.into_actions();
                landmarks = plan_landmarks(&actions);
                let mut executor = PlanExecutor::new(self.config.localizer.clone())?;
                executor.start(actions)?;
                let mut episode = Episode {
                    sim: &mut sim,
                    map: &mut map,
                    corrector: corrector.as_mut(),
                    semantics: semantics.as_mut(),
                    follower: &mut follower,
                    executor: &mut executor,
                    trajectory: &mut trajectory,
                    arrivals: &mut arrivals,
                    result: &mut result,
                    timings: &mut timings,
                };
                episode.run(
                    &mut self.text,
                    max_steps,
                    self.config.iterations_per_step,
                    self.config.policy.is_some(),
                )?;
            }
        }
        let end = sim.true_pose();
        result.final_pose = [end.x_m, end.y_m, end.yaw_rad.to_degrees()];
        result.travelled_m = task.distance_m.map(|_| (end.x_m - start.x_m).hypot(end.y_m - start.y_m));
        let verdict = score(
            task.goal,
            task.region.as_ref(),
            success_radius_m,
            &task.checkpoints,
            &EpisodeEnd {
                outcome: &result.outcome,
                final_pose: end,
                arrivals: &arrivals,
                reason: &result.reason,
            },
        );
        result.success = verdict.success;
        result.success_0_5m = verdict.success_0_5m;
        result.success_0_1m = verdict.success_0_1m;
        result.in_region = verdict.in_region;
        result.checkpoints = verdict.checkpoints;
        result.arrivals =
            arrivals.iter().map(|(i, p)| (*i, [p.x_m, p.y_m, p.yaw_rad.to_degrees()])).collect();
        result.dist_to_goal_m = verdict.dist_to_goal_m;
        let metrics = crate::spl::path_metrics(
            world,
            sim.config().robot_radius_m,
            task,
            success_radius_m,
            verdict.success,
            &trajectory,
        );
        result.set_path_metrics(&metrics);
        result.wrong_object = crate::score::wrong_object(
            task.region.as_ref(),
            world,
            &result.outcome,
            verdict.in_region,
            [end.x_m, end.y_m],
        );
        let (labels, label_names) = if landmarks.is_empty() {
            (None, Vec::new())
        } else {
            let refs: Vec<&str> = landmarks.iter().map(String::as_str).collect();
            let list = vln_localizer::LabelList::new(&refs, &self.config.localizer.labels)?;
            let mut query = InProcessQuery { map: &map, text: &mut self.text };
            (Some(query.query(list.labels(), 0)?.best), list.labels().to_vec())
        };
        let record = EpisodeRecord {
            trajectory_in_world: trajectory,
            world_from_odom: sim.world_from_odom(),
            occupancy: map.occupancy_grid(),
            labels,
            label_names,
            timings,
        };
        Ok((result, record))
    }
}

impl TaskResult {
    /// Sets the path length, the shortest path and SPL ([`crate::spl::path_metrics`]).
    pub fn set_path_metrics(&mut self, metrics: &crate::spl::PathMetrics) {
        self.path_length_m = metrics.path_length_m;
        self.shortest_path_m = metrics.shortest_path_m;
        self.spl = metrics.spl;
    }
}

#[cfg(test)]
impl TaskResult {
    /// A result for unit tests of the summaries and reports: `success` as its verdict and outcome.
    pub(crate) fn sample(task: &str, group: &str, dist: f64, steps: u32, success: bool) -> Self {
        Self {
            task: task.to_owned(),
            group: group.to_owned(),
            instruction: format!("instruction of {task}"),
            success,
            success_0_5m: success && dist <= 0.5,
            success_0_1m: success && dist <= 0.1,
            in_region: success,
            checkpoints: Vec::new(),
            arrivals: Vec::new(),
            dist_to_goal_m: dist,
            asked_m: None,
            travelled_m: None,
            path_length_m: None,
            shortest_path_m: None,
            spl: None,
            steps,
            success_radius_m: 1.0,
            final_pose: [0.0; 3],
            goal: [0.0; 2],
            outcome: if success { "succeeded" } else { "failed" }.into(),
            reason: String::new(),
            plan: serde_json::Value::Null,
            collisions: 0,
            wrong_object: false,
            seed: 0,
        }
    }
}

/// The result of a task that could not be run: outcome `error`, the reason, no success (and no
/// path metrics: [`TaskResult::set_path_metrics`] with an empty trajectory gives it SPL 0 where
/// the task has a shortest path).
pub fn error_result(task: &Task, seed: u64, success_radius_m: f64, reason: String) -> TaskResult {
    TaskResult {
        task: task.id.clone(),
        group: task.group(),
        instruction: task.instruction.clone(),
        success: false,
        success_0_5m: false,
        success_0_1m: false,
        in_region: false,
        checkpoints: vec![false; task.checkpoints.len()],
        arrivals: Vec::new(),
        dist_to_goal_m: f64::NAN,
        asked_m: task.distance_m,
        travelled_m: None,
        path_length_m: None,
        shortest_path_m: None,
        spl: None,
        steps: 0,
        success_radius_m,
        final_pose: [f64::NAN; 3],
        goal: task.goal,
        outcome: "error".into(),
        reason,
        plan: serde_json::Value::Null,
        collisions: 0,
        wrong_object: false,
        seed,
    }
}

/// One episode in lockstep: render, map, execute the plan, follow the goal, act. The plan
/// executor and the goal follower are the cores the `vln_localizer` and `vln_controller` nodes
/// run; only the transport differs (function calls instead of topics).
struct Episode<'a> {
    sim: &'a mut Simulator,
    map: &'a mut VlMap,
    corrector: Option<&'a mut PoseCorrector>,
    semantics: &'a mut (dyn VisualEncoder + Send),
    follower: &'a mut GoalFollower,
    executor: &'a mut PlanExecutor,
    trajectory: &'a mut Vec<Pose2>,
    arrivals: &'a mut Vec<(usize, Pose2)>,
    result: &'a mut TaskResult,
    timings: &'a mut NodeTimings,
}

impl Episode<'_> {
    fn wait(&mut self) -> Result<(), EvalError> {
        self.sim
            .advance(0.1)
            .map_err(|e| EvalError::Task { task: self.result.task.clone(), reason: e.to_string() })
    }

    fn run(
        &mut self,
        text: &mut OnnxTextEncoder,
        max_steps: u32,
        iterations_per_step: u32,
        uses_depth: bool,
    ) -> Result<(), EvalError> {
        let max_iterations = max_steps.saturating_mul(iterations_per_step);
        // The controller's stop since the last update, as the localizer node hears it on
        // /vln/action_done: reached, or given up with the reason.
        let mut stop: Option<Result<(), String>> = None;
        let mut last_reason = String::new();
        for _ in 0..max_iterations {
            let frame = self.sim.render_robot_view();
            let odom = self.sim.odometry();
            let intrinsics = frame.intrinsics;
            let mut depth_frame = DepthFrame::with_mount(
                frame.stamp,
                DepthImage::U16(frame.depth_mm.as_raw()),
                intrinsics,
                &self.sim.config().camera.mount,
                odom.odom_from_base,
            );
            let began = Instant::now();
            // With correction the map's frame is `map`: the frame goes in, and the robot is
            // located, at the corrected pose (as the mapper node's pipeline does).
            let pose = match self.corrector.as_deref_mut() {
                Some(corrector) => corrector.map_from_base(self.map, &depth_frame),
                None => odom.odom_from_base,
            };
            depth_frame.odom_from_base = pose;
            // A frame the mapper refuses (all depth lost against a wall) is skipped, as the node does.
            match self.map.integrate_depth(&depth_frame) {
                Ok(_) => {
                    let ids: Vec<u32> = frame.labels.as_raw().iter().map(|&v| u32::from(v)).collect();
                    let camera = CameraFrame {
                        width: intrinsics.width,
                        height: intrinsics.height,
                        rgb: frame.rgb.as_raw(),
                        object_ids: Some(&ids),
                    };
                    let features = self.semantics.encode(&camera)?;
                    let view = FeatureImage {
                        channels: features.c,
                        height: features.h,
                        width: features.w,
                        data: &features.data,
                        grid: features.grid,
                    };
                    if let Err(e) = self.map.fuse_features(&depth_frame, &view) {
                        tracing::debug!(error = %e, "features skipped");
                    }
                }
                Err(e) => tracing::debug!(error = %e, "depth frame skipped"),
            }
            self.timings.mapper_s.push(began.elapsed().as_secs_f64());
            let occupancy = self.map.occupancy_grid();
            let report = stop.take();
            let input = ExecutorInput {
                now: self.sim.now(),
                pose,
                controller: report.as_ref().map(ControllerReport::from),
                occupancy: Some(&occupancy),
            };
            let began = Instant::now();
            let update = {
                let mut query = InProcessQuery { map: self.map, text: &mut *text };
                self.executor.update(&input, &mut query)
            };
            self.timings.localizer_s.push(began.elapsed().as_secs_f64());
            let update = match update {
                Ok(u) => u,
                Err(e) => {
                    tracing::warn!(error = %e, "map query failed; waiting");
                    self.wait()?;
                    continue;
                }
            };
            if let Some((index, _)) = update.completed {
                self.arrivals.push((index, self.sim.true_pose()));
            }
            last_reason.clone_from(&update.status.reason);
            if matches!(update.status.state, ExecutionState::Succeeded | ExecutionState::Failed) {
                self.result.outcome = format!("{:?}", update.status.state).to_lowercase();
                self.result.reason = last_reason;
                return Ok(());
            }
            let Some(goal) = update.goal else {
                self.wait()?;
                continue;
            };
            let index = u32::try_from(goal.action_index).unwrap_or(u32::MAX);
            self.follower.set_goal(FollowGoal {
                action_index: index,
                target_in_odom: goal.target_in_odom,
                heading_rad: goal.heading_rad,
            })?;
            let depth_m: Vec<f32> = if uses_depth {
                frame.depth_mm.as_raw().iter().map(|&mm| f32::from(mm) * 0.001).collect()
            } else {
                Vec::new()
            };
            let depth = if uses_depth {
                Some(DepthView::new(intrinsics.width, intrinsics.height, &depth_m)?)
            } else {
                None
            };
            let observation =
                Observation { pose, goal_in_odom: goal.target_in_odom, occupancy: Some(&occupancy), depth };
            let began = Instant::now();
            let decided = self.follower.decide(&observation);
            self.timings.controller_s.push(began.elapsed().as_secs_f64());
            let decision = match decided {
                Some(Outcome::Act(d)) => d,
                Some(Outcome::Stopped { success, reason }) => {
                    tracing::debug!(step = self.result.steps, success, %reason, index, "controller stopped");
                    stop = Some(if success { Ok(()) } else { Err(reason) });
                    self.wait()?;
                    continue;
                }
                None => {
                    self.wait()?;
                    continue;
                }
            };
            tracing::debug!(step = self.result.steps, action = %decision.action, reason = %decision.reason,
                index, "decision");
            let outcome = self.sim.step_with(decision.action, decision.forward_m());
            if outcome.collision.is_some() {
                self.result.collisions += 1;
            }
            // Only a forward step's press is marked, as the controller node does (a press during
            // a turn comes from beside the robot: docs/navigation_nodes.md, *Bumper contacts*).
            if outcome.collision.is_some() && decision.action == DiscreteAction::MoveForward {
                // The bumper segment the contact pressed (as vln_sim's node publishes it); the core
                // marks it where odometry puts the robot, as the node does.
                let side = outcome
                    .bumper
                    .and_then(|b| BumperSide::from_kobuki(b.kobuki()))
                    .unwrap_or(BumperSide::Centre);
                let map_from_odom =
                    self.corrector.as_deref().map_or(Pose2::default(), PoseCorrector::map_from_odom);
                self.follower.on_contact(map_from_odom.compose(outcome.odom_pose), side)?;
            }
            self.result.steps += 1;
            self.trajectory.push(self.sim.true_pose());
            if self.result.steps >= max_steps {
                self.result.outcome = "step_limit".into();
                self.result.reason = format!("{max_steps} steps taken; last status: {last_reason}");
                return Ok(());
            }
        }
        self.result.outcome = "iteration_limit".into();
        self.result.reason = format!("loop ran {max_iterations} iterations; last status: {last_reason}");
        Ok(())
    }
}

/// The semantic stand-in of a world: object ids to their labels, floor and walls by name; an
/// LSeg-like stand-in's noise is seeded with the task's seed (added to its own).
fn semantic_encoder(
    world: &World,
    config: &SemanticsConfig,
    seed: u64,
    text: &mut dyn TextEncoder,
) -> Result<Box<dyn VisualEncoder + Send>, EvalError> {
    let mut labels_by_id = BTreeMap::new();
    labels_by_id.insert(u32::from(LABEL_FLOOR), "floor".to_owned());
    labels_by_id.insert(u32::from(LABEL_WALL), "wall".to_owned());
    for (i, object) in world.objects.iter().enumerate() {
        labels_by_id.insert(u32::from(World::object_id(i)), object.label.clone());
    }
    let mut config = config.clone();
    if let SemanticsConfig::LsegLike(c) = &mut config {
        c.seed = c.seed.wrapping_add(seed);
    }
    Ok(config.build(&labels_by_id, text)?)
}

/// The landmarks a plan mentions, in order, once each.
fn plan_landmarks(actions: &[MacroAction]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for action in actions {
        for l in action.landmarks() {
            if !out.iter().any(|o| o == l) {
                out.push(l.to_owned());
            }
        }
    }
    out
}
