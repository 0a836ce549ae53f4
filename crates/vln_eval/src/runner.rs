//! The episode runner: the simulator, the mapper, the localizer's plan executor and a controller in
//! one process, in lockstep (render, map, ground, decide, act), deterministic for a seed.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use vln_controller::{
    turn_to_heading, BumperSide, ControllerConfig, DepthView, LocalController, MapController,
    PolicyController, PolicyInput,
};
use vln_core::{DiscreteAction, LabelGrid, OccupancyGrid, Pose2, Stamp};
use vln_localizer::{ExecutionState, ExecutorInput, LocalizerConfig, LocalizerError, MapQuery, PlanExecutor};
use vln_mapper::{DepthFrame, DepthImage, FeatureImage, MapperConfig, VlMap};
use vln_models::{
    CameraFrame, GroundTruthSemanticEncoder, GroundTruthSemanticsConfig, OnnxTextEncoder, PointGoalPolicy,
    PolicyConfig, TextEncoder, TextEncoderConfig, VisualEncoder,
};
use vln_parser::{MacroAction, RuleParser};
use vln_sim::{SimConfig, Simulator, World, LABEL_FLOOR, LABEL_WALL};

use crate::task::Task;
use crate::EvalError;

/// Everything the runner can be tuned with; defaults are those of the nodes' cores.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// The mapper core (its `feature_dim` is set to the text encoder's).
    pub mapper: MapperConfig,
    /// The localizer core.
    pub localizer: LocalizerConfig,
    /// The controller core.
    pub controller: ControllerConfig,
    /// Ground-truth semantics (the features the mapper fuses).
    pub semantics: GroundTruthSemanticsConfig,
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
            localizer: LocalizerConfig::default(),
            controller: ControllerConfig::default(),
            semantics: GroundTruthSemanticsConfig::default(),
            text_encoder: TextEncoderConfig {
                model_path: PathBuf::from("models/generated/text_encoder.onnx"),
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
    /// Stopped within the file's success radius of the goal.
    pub success: bool,
    /// Stopped within 0.5 m of the goal.
    pub success_0_5m: bool,
    /// Distance from the true final position to the goal, metres.
    pub dist_to_goal_m: f64,
    /// Moving actions executed (forward and turns).
    pub steps: u32,
    /// The success radius used, metres.
    pub success_radius_m: f64,
    /// The true final pose in the world: x (m), y (m), yaw (deg).
    pub final_pose: [f64; 3],
    /// The goal in the world, metres.
    pub goal: [f64; 2],
    /// How the plan ended: succeeded, failed, running (cut at the step limit) or parse_failed.
    pub outcome: String,
    /// The executor's (or parser's) last status text.
    pub reason: String,
    /// The plan the parser produced.
    pub plan: serde_json::Value,
    /// Collisions during the episode.
    pub collisions: u32,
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
    fn query(&mut self, labels: &[String]) -> Result<LabelGrid, LocalizerError> {
        let names: Vec<&str> = labels.iter().map(String::as_str).collect();
        let embeddings = self.text.encode(&names).map_err(|e| LocalizerError::Query(e.to_string()))?;
        self.map.query(&embeddings.data, labels.len()).map_err(|e| LocalizerError::Query(e.to_string()))
    }
}

/// The DD-PPO policy of `vln_models` behind the controller's seam.
pub struct OnnxPolicy(pub PointGoalPolicy);

impl vln_controller::PointGoalPolicy for OnnxPolicy {
    type Error = vln_models::ModelError;

    fn act(&mut self, input: &PolicyInput<'_>) -> Result<DiscreteAction, Self::Error> {
        let depth = vln_models::DepthImage {
            width: input.depth.width,
            height: input.depth.height,
            depth_m: input.depth.depth_m,
        };
        Ok(self.0.step_after(&depth, input.goal, input.prev_action)?.action)
    }
}

enum Controller {
    Map(Box<MapController>),
    Policy(Box<PolicyController<OnnxPolicy>>),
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

    fn controller(&self) -> Result<Controller, EvalError> {
        Ok(match &self.config.policy {
            None => Controller::Map(Box::new(MapController::new(self.config.controller.clone())?)),
            Some(p) => {
                let policy = PointGoalPolicy::load(p)?;
                Controller::Policy(Box::new(PolicyController::new(
                    OnnxPolicy(policy),
                    self.config.controller.clone(),
                )?))
            }
        })
    }

    /// Runs one task closed-loop in `world` with `sim` settings (seed replaced by `seed`).
    pub fn run_task(
        &mut self,
        world: &World,
        sim: &SimConfig,
        task: &Task,
        seed: u64,
        max_steps: u32,
        success_radius_m: f64,
    ) -> Result<(TaskResult, EpisodeRecord), EvalError> {
        let start = Pose2::new(task.start[0], task.start[1], task.start[2].to_radians());
        let sim_config = SimConfig { seed, ..sim.clone() };
        let mut sim = Simulator::new(world.clone(), sim_config, start, Stamp::default())
            .map_err(|e| EvalError::Task { task: task.id.clone(), reason: e.to_string() })?;
        let mut mapper_config = self.config.mapper.clone();
        mapper_config.feature_dim = self.text.dim();
        mapper_config.camera_mount = sim.config().camera.mount;
        let mut map = VlMap::new(mapper_config)?;
        let mut semantics = ground_truth_encoder(world, &self.config.semantics, &mut self.text)?;
        let mut controller = self.controller()?;
        let mut trajectory = vec![sim.true_pose()];
        let mut result = TaskResult {
            task: task.id.clone(),
            group: task.group(),
            instruction: task.instruction.clone(),
            success: false,
            success_0_5m: false,
            dist_to_goal_m: f64::NAN,
            steps: 0,
            success_radius_m,
            final_pose: [0.0; 3],
            goal: task.goal,
            outcome: String::new(),
            reason: String::new(),
            plan: serde_json::Value::Null,
            collisions: 0,
            seed,
        };
        let mut landmarks: Vec<String> = Vec::new();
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
                self.episode(
                    &mut sim,
                    &mut map,
                    &mut semantics,
                    &mut controller,
                    &mut executor,
                    max_steps,
                    &mut trajectory,
                    &mut result,
                )?;
            }
        }
        let end = sim.true_pose();
        result.final_pose = [end.x_m, end.y_m, end.yaw_rad.to_degrees()];
        result.dist_to_goal_m = (end.x_m - task.goal[0]).hypot(end.y_m - task.goal[1]);
        result.success = result.dist_to_goal_m <= success_radius_m;
        result.success_0_5m = result.dist_to_goal_m <= 0.5;
        let labels = if landmarks.is_empty() {
            None
        } else {
            let refs: Vec<&str> = landmarks.iter().map(String::as_str).collect();
            let list = vln_localizer::LabelList::new(&refs, &self.config.localizer.labels)?;
            let mut query = InProcessQuery { map: &map, text: &mut self.text };
            Some(query.query(list.labels())?)
        };
        let record = EpisodeRecord {
            trajectory_in_world: trajectory,
            world_from_odom: sim.world_from_odom(),
            occupancy: map.occupancy_grid(),
            labels,
        };
        Ok((result, record))
    }

    #[allow(clippy::too_many_arguments)]
    fn episode(
        &mut self,
        sim: &mut Simulator,
        map: &mut VlMap,
        semantics: &mut GroundTruthSemanticEncoder,
        controller: &mut Controller,
        executor: &mut PlanExecutor,
        max_steps: u32,
        trajectory: &mut Vec<Pose2>,
        result: &mut TaskResult,
    ) -> Result<(), EvalError> {
        let turn_deg = self.config.controller.steps.turn_deg;
        let max_iterations = max_steps.saturating_mul(self.config.iterations_per_step);
        let mut controller_stopped = false;
        let mut current_goal: Option<(usize, bool)> = None;
        let mut last_reason = String::new();
        for _ in 0..max_iterations {
            let frame = sim.render_robot_view();
            let odom = sim.odometry();
            let intrinsics = frame.intrinsics;
            let depth_frame = DepthFrame::with_mount(
                frame.stamp,
                DepthImage::U16(frame.depth_mm.as_raw()),
                intrinsics,
                &sim.config().camera.mount,
                odom.odom_from_base,
            );
            // A frame the mapper refuses (all depth lost against a wall) is skipped, as the node does.
            match map.integrate_depth(&depth_frame) {
                Ok(_) => {
                    let ids: Vec<u32> = frame.labels.as_raw().iter().map(|&v| u32::from(v)).collect();
                    let camera = CameraFrame {
                        width: intrinsics.width,
                        height: intrinsics.height,
                        rgb: frame.rgb.as_raw(),
                        object_ids: Some(&ids),
                    };
                    let features = semantics.encode(&camera)?;
                    let view = FeatureImage {
                        channels: features.c,
                        height: features.h,
                        width: features.w,
                        data: &features.data,
                    };
                    if let Err(e) = map.fuse_features(&depth_frame, &view) {
                        tracing::debug!(error = %e, "features skipped");
                    }
                }
                Err(e) => tracing::debug!(error = %e, "depth frame skipped"),
            }
            let occupancy = map.occupancy_grid();
            let input = ExecutorInput {
                now: sim.now(),
                pose: odom.odom_from_base,
                controller_stopped,
                occupancy: Some(&occupancy),
            };
            let update = {
                let mut query = InProcessQuery { map, text: &mut self.text };
                executor.update(&input, &mut query)
            };
            let update = match update {
                Ok(u) => u,
                Err(e) => {
                    tracing::warn!(error = %e, "map query failed; waiting");
                    sim.advance(0.1)
                        .map_err(|e| EvalError::Task { task: result.task.clone(), reason: e.to_string() })?;
                    continue;
                }
            };
            last_reason = update.status.reason.clone();
            match update.status.state {
                ExecutionState::Succeeded | ExecutionState::Failed => {
                    result.outcome = format!("{:?}", update.status.state).to_lowercase();
                    result.reason = last_reason;
                    return Ok(());
                }
                _ => {}
            }
            let Some(goal) = update.goal else {
                controller_stopped = false;
                sim.advance(0.1)
                    .map_err(|e| EvalError::Task { task: result.task.clone(), reason: e.to_string() })?;
                continue;
            };
            let key = (goal.action_index, goal.searching);
            if current_goal != Some(key) {
                match controller {
                    Controller::Map(c) => c.reset(),
                    Controller::Policy(c) => c.reset(),
                }
                current_goal = Some(key);
            }
            let pose = odom.odom_from_base;
            let decision = match goal.heading_rad {
                Some(h) => turn_to_heading(pose, h, turn_deg / 2.0)?,
                None => match controller {
                    Controller::Map(c) => c.decide(pose, goal.target_in_odom, &occupancy)?,
                    Controller::Policy(c) => {
                        let depth_m: Vec<f32> =
                            frame.depth_mm.as_raw().iter().map(|&mm| f32::from(mm) * 0.001).collect();
                        let depth = DepthView::new(intrinsics.width, intrinsics.height, &depth_m)?;
                        c.decide(pose, goal.target_in_odom, depth, Some(&occupancy))?
                    }
                },
            };
            tracing::debug!(step = result.steps, action = %decision.action, reason = %decision.reason,
                index = goal.action_index, "decision");
            controller_stopped = decision.action == DiscreteAction::Stop;
            if controller_stopped {
                sim.advance(0.1)
                    .map_err(|e| EvalError::Task { task: result.task.clone(), reason: e.to_string() })?;
                continue;
            }
            let outcome = sim.step(decision.action);
            if outcome.collision.is_some() {
                result.collisions += 1;
                // The simulator only says "contact" (as vln_sim's node does: the centre bumper);
                // the map planner marks it where odometry puts the robot, as the node would.
                if let Controller::Map(c) = controller {
                    c.on_contact(outcome.odom_pose, BumperSide::Centre)?;
                }
            }
            result.steps += 1;
            trajectory.push(sim.true_pose());
            if result.steps >= max_steps {
                result.outcome = "step_limit".into();
                result.reason = format!("{max_steps} steps taken; last status: {last_reason}");
                return Ok(());
            }
        }
        result.outcome = "iteration_limit".into();
        result.reason = format!("loop ran {max_iterations} iterations; last status: {last_reason}");
        Ok(())
    }
}

/// The ground-truth semantics of a world: object ids to their labels, floor and walls by name.
fn ground_truth_encoder(
    world: &World,
    config: &GroundTruthSemanticsConfig,
    text: &mut dyn TextEncoder,
) -> Result<GroundTruthSemanticEncoder, EvalError> {
    let mut labels_by_id = BTreeMap::new();
    labels_by_id.insert(u32::from(LABEL_FLOOR), "floor".to_owned());
    labels_by_id.insert(u32::from(LABEL_WALL), "wall".to_owned());
    for (i, object) in world.objects.iter().enumerate() {
        labels_by_id.insert(u32::from(World::object_id(i)), object.label.clone());
    }
    Ok(GroundTruthSemanticEncoder::new(config.clone(), &labels_by_id, text)?)
}

/// The landmarks a plan mentions, in order, once each.
fn plan_landmarks(actions: &[MacroAction]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for action in actions {
        for l in vln_localizer::goals::action_landmarks(action) {
            if !out.iter().any(|o| o == l) {
                out.push(l.to_owned());
            }
        }
    }
    out
}
