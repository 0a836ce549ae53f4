//! The recurrent DD-PPO point-goal policy (habitat-baselines PointNav) through ONNX Runtime.
//!
//! Per step the wrapper feeds the contract's inputs:
//! - `depth` [1,H,W,1]: the depth frame in metres, invalid readings (0, NaN, inf) as 0, clipped to
//!   `min_depth_m..max_depth_m` (0..10) and divided by `max_depth_m`, as habitat's depth sensor
//!   normalises; then resized so its shorter side equals the model's (bilinear) and centre-cropped to
//!   H x W, as habitat-baselines' `ResizeShortestEdge` + `CenterCropper` do. H and W come from the
//!   model (256 x 256 for the public checkpoints).
//! - `pointgoal`: habitat's goal sensor gives (rho, phi) with phi > 0 meaning the goal is to the LEFT;
//!   a [1,2] input gets exactly that, a [1,3] input gets the features the network computes from it,
//!   [rho, cos(-phi), sin(-phi)] (`models/export_ddppo.py` writes [1,2] and keeps that step inside).
//! - `hidden_state` [1,L,D], kept across steps (public checkpoints: L = 4, the h and c of a 2-layer
//!   LSTM, D = 512), `prev_action` [1,1] and `mask` [1,1]: 0 on an episode's first step (the network
//!   then zeroes its state and the previous-action embedding), 1 afterwards.
//!
//! The action is the argmax of the logits, or a sample from their softmax with a seeded generator
//! (reproducible runs). Actions: 0 stop, 1 forward, 2 turn left, 3 turn right. The checkpoints were
//! trained with 0.25 m steps and 10 deg turns; [`PolicyConfig::turn_angle_deg`] records the angle the
//! robot really turns (15 deg on the LoCoBot) for whoever executes the action.

use std::path::PathBuf;

use image::{imageops, ImageBuffer, Luma};
use ort::session::Session;
use ort::value::TensorRef;
use rand::distributions::{Distribution, WeightedIndex};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use vln_core::{DiscreteAction, PolarGoal};

use crate::contract::{ModelContract, ModelKind, NUM_ACTIONS};
use crate::runtime::{open_session, RuntimeOptions};
use crate::ModelError;

/// How the action is chosen from the logits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionSelection {
    /// The most likely action (deterministic).
    #[default]
    Argmax,
    /// A sample from the softmax, with the generator seeded by [`PolicyConfig::seed`].
    Sample,
}

/// Config of the point-goal policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// The policy in the contract's form (`models/export_ddppo.py`).
    pub model_path: PathBuf,
    /// Session options.
    pub runtime: RuntimeOptions,
    /// Argmax or seeded sampling.
    pub action_selection: ActionSelection,
    /// Seed of the sampling generator.
    pub seed: u64,
    /// Depth readings below this are clipped up to it, metres (habitat: 0).
    pub min_depth_m: f32,
    /// Depth readings above this are clipped down to it; the input is depth / this (habitat: 10).
    pub max_depth_m: f32,
    /// The angle one turn action rotates the robot, degrees. The public checkpoints were trained with
    /// 10; the LoCoBot bridge turns 15. Not used by the network: carried for the executor and logs.
    pub turn_angle_deg: f64,
    /// The distance one forward action moves, metres (habitat: 0.25).
    pub forward_step_m: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            model_path: PathBuf::from("models/ddppo_gibson_resnet50.onnx"),
            runtime: RuntimeOptions::default(),
            action_selection: ActionSelection::Argmax,
            seed: 0,
            min_depth_m: 0.0,
            max_depth_m: 10.0,
            turn_angle_deg: 15.0,
            forward_step_m: 0.25,
        }
    }
}

/// A depth frame in metres, row-major; 0 or non-finite means no reading.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width * height` depths, metres.
    pub depth_m: &'a [f32],
}

/// What one step decided.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyDecision {
    /// The chosen action.
    pub action: DiscreteAction,
    /// The four logits, in action order.
    pub logits: [f32; 4],
}

/// The recurrent point-goal policy.
pub struct PointGoalPolicy {
    session: Session,
    config: PolicyConfig,
    depth_height: u32,
    depth_width: u32,
    goal_dims: usize,
    state_shape: [usize; 3],
    hidden: Vec<f32>,
    prev_action: i64,
    new_episode: bool,
    rng: ChaCha8Rng,
    depth_input: Vec<f32>,
}

impl std::fmt::Debug for PointGoalPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointGoalPolicy")
            .field("depth_height", &self.depth_height)
            .field("depth_width", &self.depth_width)
            .field("goal_dims", &self.goal_dims)
            .field("state_shape", &self.state_shape)
            .field("new_episode", &self.new_episode)
            .finish_non_exhaustive()
    }
}

impl PointGoalPolicy {
    /// Loads the model, checks it against the policy contract (H, W, L, D fixed; the hidden state's
    /// input and output shapes equal), and starts an episode.
    pub fn load(config: &PolicyConfig) -> Result<Self, ModelError> {
        let depth_range_ok = config.max_depth_m.is_finite()
            && config.min_depth_m.is_finite()
            && config.min_depth_m >= 0.0
            && config.min_depth_m < config.max_depth_m;
        if !depth_range_ok {
            return Err(ModelError::Config(format!(
                "policy depth range {}..{} m must satisfy 0 <= min < max",
                config.min_depth_m, config.max_depth_m
            )));
        }
        let path = &config.model_path;
        let session = open_session(
            path,
            &config.runtime,
            "point-goal policy",
            "export it with models/export_ddppo.py, see models/README.md",
        )?;
        let contract = ModelContract::of(ModelKind::PointGoalPolicy);
        let shapes = contract.check(&session, path)?;
        let depth = &shapes.inputs[0];
        if depth[1] <= 0 || depth[2] <= 0 {
            return Err(contract.shape_error(
                path,
                "depth",
                "f32 [1,H,W,1] with H and W fixed".into(),
                format!("{depth:?} (dynamic)"),
            ));
        }
        let goal_dims = match shapes.inputs[1][1] {
            2 => 2,
            3 => 3,
            other => {
                return Err(contract.shape_error(
                    path,
                    "pointgoal",
                    "f32 [1,2] or [1,3] (fixed)".into(),
                    format!("f32 [1,{other}]"),
                ))
            }
        };
        let hidden_in = &shapes.inputs[2];
        let hidden_out = &shapes.outputs[1];
        if hidden_in[1] <= 0 || hidden_in[2] <= 0 {
            return Err(contract.shape_error(
                path,
                "hidden_state",
                "f32 [1,L,D] with L and D fixed".into(),
                format!("{hidden_in:?} (dynamic)"),
            ));
        }
        if hidden_out[1..] != hidden_in[1..] && hidden_out[1] > 0 && hidden_out[2] > 0 {
            return Err(contract.shape_error(
                path,
                "hidden_state_out",
                format!("f32 [1,{},{}] (as hidden_state)", hidden_in[1], hidden_in[2]),
                format!("f32 {hidden_out:?}"),
            ));
        }
        let state_shape = [1, hidden_in[1] as usize, hidden_in[2] as usize];
        let mut policy = Self {
            session,
            config: config.clone(),
            depth_height: depth[1] as u32,
            depth_width: depth[2] as u32,
            goal_dims,
            state_shape,
            hidden: vec![0.0; state_shape.iter().product()],
            prev_action: 0,
            new_episode: true,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            depth_input: Vec::new(),
        };
        policy.reset();
        tracing::info!(
            depth_h = policy.depth_height,
            depth_w = policy.depth_width,
            goal_dims,
            layers = state_shape[1],
            hidden = state_shape[2],
            turn_angle_deg = config.turn_angle_deg,
            "point-goal policy ready"
        );
        Ok(policy)
    }

    /// The config in use.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// The model's depth input size (height, width).
    pub fn depth_input_size(&self) -> (u32, u32) {
        (self.depth_height, self.depth_width)
    }

    /// Width of the model's goal input (2 or 3).
    pub fn goal_dims(&self) -> usize {
        self.goal_dims
    }

    /// The recurrent state that the next step will feed ([1,L,D], row-major).
    pub fn hidden_state(&self) -> &[f32] {
        &self.hidden
    }

    /// Starts a new episode: the next step feeds mask 0, a zero state and previous action 0.
    pub fn reset(&mut self) {
        self.hidden.iter_mut().for_each(|h| *h = 0.0);
        self.prev_action = 0;
        self.new_episode = true;
    }

    /// The goal input the model gets for `goal` (see the module doc).
    pub fn goal_input(&self, goal: PolarGoal) -> Vec<f32> {
        goal_features(goal, self.goal_dims)
    }

    /// The depth input the model gets for `depth` ([1,H,W,1] row-major).
    pub fn depth_input(&self, depth: &DepthImage<'_>) -> Result<Vec<f32>, ModelError> {
        preprocess_depth(
            depth,
            self.depth_height,
            self.depth_width,
            self.config.min_depth_m,
            self.config.max_depth_m,
        )
    }

    /// One step with the policy's own record of the previous action (the one it chose last).
    pub fn step(&mut self, depth: &DepthImage<'_>, goal: PolarGoal) -> Result<PolicyDecision, ModelError> {
        let prev = if self.new_episode { None } else { DiscreteAction::from_index(self.prev_action).ok() };
        self.step_after(depth, goal, prev)
    }

    /// One step, told which action was actually executed before it (`None`: this is the episode's
    /// first step, which resets the recurrent state). Use this when a safety layer may replace the
    /// policy's choice, so the network sees what really happened.
    pub fn step_after(
        &mut self,
        depth: &DepthImage<'_>,
        goal: PolarGoal,
        executed_before: Option<DiscreteAction>,
    ) -> Result<PolicyDecision, ModelError> {
        if !(goal.rho_m.is_finite() && goal.phi_rad.is_finite() && goal.rho_m >= 0.0) {
            return Err(ModelError::InvalidInput(format!(
                "point goal rho {} m, phi {} rad must be finite with rho >= 0",
                goal.rho_m, goal.phi_rad
            )));
        }
        let depth_input = self.depth_input(depth)?;
        self.depth_input = depth_input;
        let (mask, prev_action) = match executed_before {
            None => {
                self.reset();
                (0.0f32, 0i64)
            }
            Some(action) => (1.0f32, action.index() as i64),
        };
        let goal_input = self.goal_input(goal);
        let depth_shape = [1usize, self.depth_height as usize, self.depth_width as usize, 1];
        let prev = [prev_action];
        let mask_value = [mask];
        let run = |e: ort::Error| ModelError::ort("preparing the policy inputs", e);
        let inputs = ort::inputs![
            "depth" => TensorRef::from_array_view((depth_shape, self.depth_input.as_slice())).map_err(run)?,
            "pointgoal" => TensorRef::from_array_view(([1usize, self.goal_dims], goal_input.as_slice())).map_err(run)?,
            "hidden_state" => TensorRef::from_array_view((self.state_shape, self.hidden.as_slice())).map_err(run)?,
            "prev_action" => TensorRef::from_array_view(([1usize, 1], prev.as_slice())).map_err(run)?,
            "mask" => TensorRef::from_array_view(([1usize, 1], mask_value.as_slice())).map_err(run)?,
        ];
        let outputs = self.session.run(inputs).map_err(|e| ModelError::ort("running the policy", e))?;
        let (_, logits) = outputs["logits"]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::ort("reading the logits", e))?;
        let (_, hidden) = outputs["hidden_state_out"]
            .try_extract_tensor::<f32>()
            .map_err(|e| ModelError::ort("reading the new hidden state", e))?;
        let logits: [f32; 4] = logits.try_into().map_err(|_| {
            ModelError::InvalidInput(format!(
                "policy returned {} logits, expected {NUM_ACTIONS}",
                logits.len()
            ))
        })?;
        if hidden.len() != self.hidden.len() {
            return Err(ModelError::InvalidInput(format!(
                "policy returned a hidden state of {} values, expected {}",
                hidden.len(),
                self.hidden.len()
            )));
        }
        if logits.iter().any(|l| !l.is_finite()) || hidden.iter().any(|h| !h.is_finite()) {
            return Err(ModelError::InvalidInput("policy returned non-finite logits or state".into()));
        }
        self.hidden.copy_from_slice(hidden);
        drop(outputs);
        let index = match self.config.action_selection {
            ActionSelection::Argmax => argmax(&logits),
            ActionSelection::Sample => sample(&logits, &mut self.rng)?,
        };
        let action =
            DiscreteAction::from_index(index as i64).map_err(|e| ModelError::InvalidInput(e.to_string()))?;
        self.prev_action = action.index() as i64;
        self.new_episode = false;
        tracing::trace!(?action, mask, prev_action, "policy step");
        Ok(PolicyDecision { action, logits })
    }
}

/// [rho, phi] or [rho, cos(-phi), sin(-phi)] (phi > 0: goal to the left).
pub fn goal_features(goal: PolarGoal, goal_dims: usize) -> Vec<f32> {
    let rho = goal.rho_m as f32;
    if goal_dims == 2 {
        vec![rho, goal.phi_rad as f32]
    } else {
        vec![rho, (-goal.phi_rad).cos() as f32, (-goal.phi_rad).sin() as f32]
    }
}

/// Depth in metres -> the policy's [1,H,W,1] input (see the module doc).
pub fn preprocess_depth(
    depth: &DepthImage<'_>,
    height: u32,
    width: u32,
    min_depth_m: f32,
    max_depth_m: f32,
) -> Result<Vec<f32>, ModelError> {
    let (src_w, src_h) = (depth.width, depth.height);
    if src_w == 0 || src_h == 0 || depth.depth_m.len() != src_w as usize * src_h as usize {
        return Err(ModelError::InvalidInput(format!(
            "depth image {src_w}x{src_h} holds {} values",
            depth.depth_m.len()
        )));
    }
    let normalised: Vec<f32> = depth
        .depth_m
        .iter()
        .map(|&d| {
            let d = if d.is_finite() && d > 0.0 { d } else { 0.0 };
            d.clamp(min_depth_m, max_depth_m) / max_depth_m
        })
        .collect();
    if (src_w, src_h) == (width, height) {
        return Ok(normalised);
    }
    // Resize so the shorter side matches, then crop the centre.
    let scale = f64::max(f64::from(width) / f64::from(src_w), f64::from(height) / f64::from(src_h));
    let new_w = ((f64::from(src_w) * scale).round() as u32).max(width);
    let new_h = ((f64::from(src_h) * scale).round() as u32).max(height);
    let source: ImageBuffer<Luma<f32>, Vec<f32>> = ImageBuffer::from_raw(src_w, src_h, normalised)
        .ok_or_else(|| ModelError::InvalidInput("depth image does not match its size".into()))?;
    let resized = imageops::resize(&source, new_w, new_h, imageops::FilterType::Triangle);
    let x0 = (new_w - width) / 2;
    let y0 = (new_h - height) / 2;
    let cropped = imageops::crop_imm(&resized, x0, y0, width, height).to_image();
    Ok(cropped.into_raw())
}

fn argmax(logits: &[f32; 4]) -> usize {
    let mut best = 0;
    for (i, &l) in logits.iter().enumerate() {
        if l > logits[best] {
            best = i;
        }
    }
    best
}

fn sample(logits: &[f32; 4], rng: &mut ChaCha8Rng) -> Result<usize, ModelError> {
    let max = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let weights: Vec<f64> = logits.iter().map(|&l| f64::from(l - max).exp()).collect();
    let dist = WeightedIndex::new(&weights)
        .map_err(|e| ModelError::InvalidInput(format!("softmax weights: {e}")))?;
    Ok(dist.sample(rng))
}

/// The policy as the controller's decision seam: `vln_controller::PolicyController` asks it for
/// an action, saying which action the robot really executed before (a vetoed forward is a turn).
impl vln_controller::PointGoalPolicy for PointGoalPolicy {
    type Error = ModelError;

    fn act(&mut self, input: &vln_controller::PolicyInput<'_>) -> Result<DiscreteAction, ModelError> {
        let depth =
            DepthImage { width: input.depth.width, height: input.depth.height, depth_m: input.depth.depth_m };
        Ok(self.step_after(&depth, input.goal, input.prev_action)?.action)
    }
}

/// The decision core the controller node and `vln eval` both drive: the DD-PPO policy when
/// `policy` is set (its step sizes taken from `controller.steps`, the chain's), else the map
/// planner.
pub fn build_controller(
    controller: &vln_controller::ControllerConfig,
    policy: Option<&PolicyConfig>,
) -> Result<Box<dyn vln_controller::LocalController + Send>, ModelError> {
    let config_error = |e: vln_controller::ControllerError| ModelError::Config(e.to_string());
    match policy {
        Some(policy) => {
            let steps = controller.steps;
            let policy = PolicyConfig {
                turn_angle_deg: steps.turn_deg,
                forward_step_m: steps.forward_m,
                ..policy.clone()
            };
            let loaded = PointGoalPolicy::load(&policy)?;
            tracing::info!(model = %policy.model_path.display(), "DD-PPO policy loaded");
            Ok(Box::new(
                vln_controller::PolicyController::new(loaded, controller.clone()).map_err(config_error)?,
            ))
        }
        None => Ok(Box::new(vln_controller::MapController::new(controller.clone()).map_err(config_error)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn goal_to_the_left_has_negative_sine_feature() {
        let left = goal_features(PolarGoal { rho_m: 2.0, phi_rad: FRAC_PI_2 }, 3);
        let right = goal_features(PolarGoal { rho_m: 2.0, phi_rad: -FRAC_PI_2 }, 3);
        assert!((left[0] - 2.0).abs() < 1e-6);
        assert!(left[1].abs() < 1e-6 && (left[2] + 1.0).abs() < 1e-6, "{left:?}");
        assert!(right[1].abs() < 1e-6 && (right[2] - 1.0).abs() < 1e-6, "{right:?}");
        let raw = goal_features(PolarGoal { rho_m: 2.0, phi_rad: 0.3 }, 2);
        assert_eq!(raw, vec![2.0, 0.3]);
    }

    #[test]
    fn depth_is_cleaned_clipped_and_scaled() {
        let d = [0.0, f32::NAN, 5.0, 12.0];
        let out =
            preprocess_depth(&DepthImage { width: 2, height: 2, depth_m: &d }, 2, 2, 0.0, 10.0).unwrap();
        assert_eq!(out, vec![0.0, 0.0, 0.5, 1.0]);
        assert!(preprocess_depth(&DepthImage { width: 3, height: 2, depth_m: &d }, 2, 2, 0.0, 10.0).is_err());
    }

    #[test]
    fn depth_is_resized_on_the_short_side_and_centre_cropped() {
        // 8x4 frame whose columns hold their own index in metres: after resizing to height 2 (x0.5)
        // the frame is 4x2, and the centre crop 2x2 keeps source columns 2..6.
        let d: Vec<f32> = (0..4).flat_map(|_| (0..8).map(|x| x as f32)).collect();
        let out =
            preprocess_depth(&DepthImage { width: 8, height: 4, depth_m: &d }, 2, 2, 0.0, 10.0).unwrap();
        assert_eq!(out.len(), 4);
        // the left crop column averages source columns around 2.5, the right one around 4.5
        assert!(out[0] > 0.15 && out[0] < 0.35, "{out:?}");
        assert!(out[1] > 0.35 && out[1] < 0.55, "{out:?}");
        assert!((out[0] - out[2]).abs() < 1e-6 && (out[1] - out[3]).abs() < 1e-6);
    }

    #[test]
    fn argmax_and_seeded_sampling() {
        assert_eq!(argmax(&[0.1, 2.0, -1.0, 1.9]), 1);
        let logits = [0.0, 1.0, 0.5, 0.2];
        let draw = |seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            (0..50).map(|_| sample(&logits, &mut rng).unwrap()).collect::<Vec<_>>()
        };
        assert_eq!(draw(3), draw(3));
        let many = draw(4);
        assert!((0..4).all(|a| many.contains(&a)), "every action is drawn sometimes: {many:?}");
        let peaked = [-50.0, 50.0, -50.0, -50.0];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!((0..20).all(|_| sample(&peaked, &mut rng).unwrap() == 1));
    }
}
