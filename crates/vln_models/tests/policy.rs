//! The DD-PPO policy wrapper on the generated recurrent test policy: outputs equal Python
//! onnxruntime's over an episode, the recurrent state carries over and resets, goal conventions.

// Test helpers outside #[test] functions unwrap too.
#![allow(clippy::unwrap_used)]

mod common;

use std::f64::consts::FRAC_PI_2;

use common::{f32s, max_abs_diff, model, reference};
use vln_core::PolarGoal;
use vln_models::{ActionSelection, DepthImage, DiscreteAction, ModelError, PointGoalPolicy, PolicyConfig};

fn policy(name: &str) -> PointGoalPolicy {
    PointGoalPolicy::load(&PolicyConfig { model_path: model(name), ..Default::default() }).unwrap()
}

/// A fixed depth frame at the test policy's input size (32 x 32), metres.
fn depth_frame(seed: u32) -> Vec<f32> {
    (0..32 * 32).map(|i| ((i * 7 + seed * 13) % 97) as f32 / 97.0 * 8.0 + 0.3).collect()
}

fn view(depth: &[f32]) -> DepthImage<'_> {
    DepthImage { width: 32, height: 32, depth_m: depth }
}

fn check_episode_against_reference(name: &str) {
    let reference = reference();
    let r = &reference[name.trim_end_matches(".onnx")];
    let mut p = policy(name);
    assert_eq!(p.depth_input_size(), (32, 32));
    assert_eq!(p.goal_dims() as u64, r["goal_dims"].as_u64().unwrap());
    for (i, step) in r["steps"].as_array().unwrap().iter().enumerate() {
        let depth = f32s(&step["depth_m"]);
        let goal =
            PolarGoal { rho_m: step["rho_m"].as_f64().unwrap(), phi_rad: step["phi_rad"].as_f64().unwrap() };
        // the reference feeds mask 0 on step 0 and the previous argmax afterwards: what step() does
        assert_eq!(step["mask"].as_f64().unwrap(), if i == 0 { 0.0 } else { 1.0 });
        let decision = p.step(&view(&depth), goal).unwrap();
        let diff = max_abs_diff(&decision.logits, &f32s(&step["logits"]));
        assert!(diff < 1e-5, "{name} step {i}: logits differ by {diff}");
        let hidden_diff = max_abs_diff(p.hidden_state(), &f32s(&step["hidden_out"]));
        assert!(hidden_diff < 1e-5, "{name} step {i}: hidden state differs by {hidden_diff}");
        assert_eq!(decision.action.index() as u64, step["argmax_action"].as_u64().unwrap());
    }
}

#[test]
fn policy_episode_matches_python_onnxruntime() {
    check_episode_against_reference("point_goal_policy.onnx");
}

#[test]
fn policy_with_raw_rho_phi_goal_matches_python_onnxruntime() {
    check_episode_against_reference("point_goal_policy_goal2.onnx");
}

#[test]
fn recurrent_state_carries_over_between_steps() {
    let goal = PolarGoal { rho_m: 2.0, phi_rad: 0.4 };
    let (a, b, last) = (depth_frame(1), depth_frame(2), depth_frame(3));
    let mut p1 = policy("point_goal_policy.onnx");
    let mut p2 = policy("point_goal_policy.onnx");
    p1.step_after(&view(&a), goal, None).unwrap();
    p2.step_after(&view(&b), PolarGoal { rho_m: 4.0, phi_rad: -1.0 }, None).unwrap();
    // the same observation and previous action after different histories
    let d1 = p1.step_after(&view(&last), goal, Some(DiscreteAction::MoveForward)).unwrap();
    let d2 = p2.step_after(&view(&last), goal, Some(DiscreteAction::MoveForward)).unwrap();
    let diff = max_abs_diff(&d1.logits, &d2.logits);
    assert!(diff > 1e-3, "the history must matter: logits differ by only {diff}");
}

#[test]
fn new_episode_resets_the_state() {
    let goal = PolarGoal { rho_m: 3.0, phi_rad: -0.7 };
    let first = depth_frame(5);
    let mut fresh = policy("point_goal_policy.onnx");
    let expected = fresh.step(&view(&first), goal).unwrap();

    let mut used = policy("point_goal_policy.onnx");
    for s in 0..4 {
        used.step(&view(&depth_frame(10 + s)), PolarGoal { rho_m: 1.0 + f64::from(s), phi_rad: 0.3 })
            .unwrap();
    }
    assert!(used.hidden_state().iter().any(|&h| h != 0.0));
    used.reset();
    assert!(used.hidden_state().iter().all(|&h| h == 0.0));
    let after_reset = used.step(&view(&first), goal).unwrap();
    assert!(max_abs_diff(&after_reset.logits, &expected.logits) < 1e-6);

    // `None` as the executed action also starts an episode
    used.step(&view(&depth_frame(20)), goal).unwrap();
    let restarted = used.step_after(&view(&first), goal, None).unwrap();
    assert!(max_abs_diff(&restarted.logits, &expected.logits) < 1e-6);

    // without the reset, the same frame gives something else
    let continued = used.step_after(&view(&first), goal, Some(DiscreteAction::TurnLeft)).unwrap();
    assert!(max_abs_diff(&continued.logits, &expected.logits) > 1e-3);
}

#[test]
fn goal_to_the_left_and_to_the_right_as_habitat_expects() {
    let p = policy("point_goal_policy.onnx");
    let left = p.goal_input(PolarGoal { rho_m: 2.0, phi_rad: FRAC_PI_2 });
    let right = p.goal_input(PolarGoal { rho_m: 2.0, phi_rad: -FRAC_PI_2 });
    // [rho, cos(-phi), sin(-phi)]: a goal to the left (phi > 0) has a negative third component
    assert!((left[0] - 2.0).abs() < 1e-6 && left[1].abs() < 1e-6 && (left[2] + 1.0).abs() < 1e-6, "{left:?}");
    assert!(right[1].abs() < 1e-6 && (right[2] - 1.0).abs() < 1e-6, "{right:?}");
    let raw = policy("point_goal_policy_goal2.onnx");
    assert_eq!(raw.goal_input(PolarGoal { rho_m: 2.0, phi_rad: FRAC_PI_2 }), vec![2.0, FRAC_PI_2 as f32]);

    // and the network sees the difference
    let depth = depth_frame(7);
    let mut a = policy("point_goal_policy.onnx");
    let mut b = policy("point_goal_policy.onnx");
    let dl = a.step(&view(&depth), PolarGoal { rho_m: 2.0, phi_rad: FRAC_PI_2 }).unwrap();
    let dr = b.step(&view(&depth), PolarGoal { rho_m: 2.0, phi_rad: -FRAC_PI_2 }).unwrap();
    assert!(max_abs_diff(&dl.logits, &dr.logits) > 1e-3);
}

#[test]
fn depth_is_resized_and_clipped_for_the_policy() {
    let p = policy("point_goal_policy.onnx");
    // a 64 x 48 frame of 20 m (beyond the 10 m clip) with invalid readings
    let mut depth = vec![20.0f32; 64 * 48];
    depth[0] = f32::NAN;
    let input = p.depth_input(&DepthImage { width: 64, height: 48, depth_m: &depth }).unwrap();
    assert_eq!(input.len(), 32 * 32);
    assert!(input.iter().all(|&d| (0.0..=1.0).contains(&d)));
    assert!(input[16 * 32 + 16] == 1.0, "far readings are clipped to 10 m, then / 10");
    let bad = p.depth_input(&DepthImage { width: 64, height: 48, depth_m: &depth[1..] });
    assert!(matches!(bad, Err(ModelError::InvalidInput(_))));
}

#[test]
fn sampling_is_reproducible_by_seed() {
    let run = |seed| {
        let mut p = PointGoalPolicy::load(&PolicyConfig {
            model_path: model("point_goal_policy.onnx"),
            action_selection: ActionSelection::Sample,
            seed,
            ..Default::default()
        })
        .unwrap();
        (0..30)
            .map(|s| p.step(&view(&depth_frame(s)), PolarGoal { rho_m: 2.0, phi_rad: 0.1 }).unwrap().action)
            .collect::<Vec<_>>()
    };
    assert_eq!(run(11), run(11));
    let actions = run(12);
    assert!(actions.iter().any(|a| *a != actions[0]), "sampling varies: {actions:?}");
}

#[test]
fn bad_goals_are_rejected_and_lose_nothing() {
    let mut p = policy("point_goal_policy.onnx");
    let depth = depth_frame(1);
    p.step(&view(&depth), PolarGoal { rho_m: 1.0, phi_rad: 0.0 }).unwrap();
    let state = p.hidden_state().to_vec();
    let err = p.step(&view(&depth), PolarGoal { rho_m: f64::NAN, phi_rad: 0.0 }).unwrap_err();
    assert!(matches!(err, ModelError::InvalidInput(_)));
    assert_eq!(p.hidden_state(), state.as_slice(), "a rejected step leaves the state alone");
}

#[test]
fn wrong_policy_is_rejected_naming_the_tensor() {
    let err = PointGoalPolicy::load(&PolicyConfig {
        model_path: model("wrong_point_goal_policy.onnx"),
        ..Default::default()
    })
    .unwrap_err();
    match &err {
        ModelError::ContractViolation { tensor, expected, actual, .. } => {
            assert_eq!(tensor, "logits");
            assert_eq!(expected, "f32 [1,4]");
            assert_eq!(actual, "f32 [1,3]");
        }
        other => panic!("expected a contract violation, got {other}"),
    }
}

#[test]
fn dd_ppo_sized_policy_meets_the_contract() {
    // ResNet-50 + 2-layer LSTM 512 with DD-PPO's real input and state shapes (random weights).
    let mut p = policy("point_goal_policy_resnet50.onnx");
    assert_eq!(p.depth_input_size(), (256, 256));
    assert_eq!(p.goal_dims(), 2);
    assert_eq!(p.hidden_state().len(), 4 * 512);
    let depth = vec![2.5f32; 640 * 480];
    p.step(&DepthImage { width: 640, height: 480, depth_m: &depth }, PolarGoal { rho_m: 2.0, phi_rad: 0.5 })
        .unwrap();
    assert!(p.hidden_state().iter().any(|&h| h != 0.0), "the LSTM state moved");
}
