//! Wheel slip in the closed loop (issue 14): with odometry over-reporting distance by a third
//! (the calibrated simulator with `odometry.translation_scale: 1.33`, the condition), a
//! robot that trusts it stops short of the distance it was asked to drive by a quarter. With the
//! mapper's depth pose correction (`pose_correction.enabled`) the localizer and the controller
//! work on the corrected pose and the true distance travelled is within 0.05 m of the asked one at
//! 0.5, 1 and 2 m. Under `slippery` (the same on top of habitat-sim's actuation noise and the
//! D435's depth error) the 2 m error falls to the no-slip profile's level. Judged on the
//! simulator's true pose, on seeds the matcher's constants were not chosen on.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::repo;
use vln_eval::{EvalConfig, Profile, Runner, TaskFile, TaskResult};
use vln_sim::World;

fn runner(profile: &Profile, correction: bool) -> Runner {
    let models = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| repo().join("models/generated"));
    let mut config = EvalConfig { semantics: profile.file.semantics.clone(), ..EvalConfig::default() };
    config.text_encoder.model_path = models.join("text_encoder_lexical.onnx");
    config.pose_correction.enabled = correction;
    Runner::new(config).unwrap()
}

/// "Move forward D meters" from the lab's west side, facing east (3.5 m of free floor ahead).
fn pure_motion(runner: &mut Runner, profile: &Profile, slip: &str, distance_m: f64, seed: u64) -> TaskResult {
    let yaml = format!(
        "world: lab\n{slip}tasks:\n  - {{id: pure-{distance_m}, instruction: Move forward {distance_m} meters, \
         start: [1.5, 3.0, 0], goal: [{}, 3.0], distance_m: {distance_m}, success_radius_m: 0.25}}\n",
        1.5 + distance_m
    );
    let tasks = TaskFile::from_yaml_str(&yaml, None).unwrap();
    let world = World::from_path(&repo().join("config/worlds/lab.yaml")).unwrap();
    let sim = tasks.sim_config(Some(profile)).unwrap();
    let (result, _) = runner.run_task(&world, &sim, &tasks.tasks[0], seed, 100, 0.25).unwrap();
    result
}

fn profile(name: &str) -> Profile {
    Profile::load(name, &[&repo().join("tests/tasks")]).unwrap()
}

const SLIP: &str = "sim: {odometry: {translation_scale: 1.33}}\n";

#[test]
fn slip_no_longer_shortens_pure_motion_with_pose_correction() {
    let profile = profile("ideal");
    let mut corrected = runner(&profile, true);
    let mut odometry = runner(&profile, false);
    let mut rows = Vec::new();
    for distance_m in [0.5, 1.0, 2.0] {
        for seed in [31, 32] {
            let with = pure_motion(&mut corrected, &profile, SLIP, distance_m, seed);
            let without = pure_motion(&mut odometry, &profile, SLIP, distance_m, seed);
            let err = |r: &TaskResult| (r.travelled_m.unwrap() - distance_m).abs();
            rows.push(format!(
                "{distance_m} m seed {seed}: error {:.3} m with correction ({}), {:.3} m without ({})",
                err(&with),
                with.outcome,
                err(&without),
                without.outcome
            ));
            assert!(with.success && err(&with) <= 0.05, "{}\n{with:?}", rows.join("\n"));
            // Odometry alone really is fooled: 25% over-reported is 20% short.
            assert!(err(&without) >= 0.1 * distance_m, "{}\n{without:?}", rows.join("\n"));
        }
    }
    println!("{}", rows.join("\n"));
}

#[test]
fn under_the_slippery_profile_two_metres_come_back_to_the_no_slip_level() {
    let slippery = profile("slippery");
    let mut corrected = runner(&slippery, true);
    let mut odometry = runner(&slippery, false);
    let mut rows = Vec::new();
    let (mut with_sum, mut without_sum) = (0.0, 0.0);
    for seed in [33, 34, 35] {
        let with = pure_motion(&mut corrected, &slippery, "", 2.0, seed);
        let without = pure_motion(&mut odometry, &slippery, "", 2.0, seed);
        let (w, wo) = ((with.travelled_m.unwrap() - 2.0).abs(), (without.travelled_m.unwrap() - 2.0).abs());
        rows.push(format!(
            "seed {seed}: error {w:.3} m with correction ({}), {wo:.3} m without",
            with.outcome
        ));
        assert!(with.success, "{}\n{with:?}", rows.join("\n"));
        with_sum += w;
        without_sum += wo;
    }
    let (with_mean, without_mean) = (with_sum / 3.0, without_sum / 3.0);
    // paper_locobot (no slip) leaves 0.116 m at 2 m (README, Table I): habitat's actuation noise
    // and the controller's 0.2 m goal radius; 25% slip adds about 0.25 m to that.
    assert!(with_mean <= 0.2 && without_mean >= 0.3, "{}", rows.join("\n"));
    println!("{}", rows.join("\n"));
}
