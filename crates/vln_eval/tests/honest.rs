//! The benchmark cannot be passed by doing nothing: no shipped task starts in its own goal, a
//! robot that never moves (its controller claims every goal reached at once) scores 0% and SPL 0
//! on every shipped task file (and every goal there can be reached in the true free space), a refused instruction is a failure, and the task generator shares no
//! constant with the localizer whose results it judges.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::PathBuf;

use common::{repo, runner};
use vln_controller::{Decision, LocalController, Observation, Reason};
use vln_core::DiscreteAction;
use vln_eval::{Task, TaskFile};
use vln_localizer::LocalizerConfig;
use vln_sim::World;

fn shipped_task_files() -> Vec<(PathBuf, TaskFile, World)> {
    let dir = repo().join("tests/tasks");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    files
        .into_iter()
        .map(|path| {
            let tasks = TaskFile::from_path(&path).unwrap();
            let world = TaskFile::resolve_world(tasks.world.as_deref().unwrap(), path.parent()).unwrap();
            let world = World::from_path(&world).unwrap();
            (path, tasks, world)
        })
        .collect()
}

fn starts_in_goal(tasks: &TaskFile, index: usize) -> bool {
    let task: &Task = &tasks.tasks[index];
    let start = [task.start[0], task.start[1]];
    let near = (start[0] - task.goal[0]).hypot(start[1] - task.goal[1]) <= tasks.success_radius_of(index);
    match &task.region {
        Some(region) => region.contains(start),
        None => near,
    }
}

/// Whether the robot fits somewhere in `region`: a point of a 5 cm grid over the world inside the
/// region where the simulator's collision disc is free.
fn robot_fits_in(region: &vln_eval::GoalRegion, sim: &vln_sim::Simulator, world: &World) -> bool {
    let (nx, ny) = ((world.size_m[0] / 0.05) as usize, (world.size_m[1] / 0.05) as usize);
    (0..nx).any(|i| {
        (0..ny).any(|j| {
            let p = [0.025 + 0.05 * i as f64, 0.025 + 0.05 * j as f64];
            region.contains(p) && sim.clearance_m(p[0], p[1]) >= 0.0
        })
    })
}

#[test]
fn no_shipped_task_starts_in_its_goal_and_every_goal_has_room_for_the_robot() {
    for (path, tasks, world) in shipped_task_files() {
        for (i, task) in tasks.tasks.iter().enumerate() {
            let start = vln_core::Pose2::new(task.start[0], task.start[1], task.start[2].to_radians());
            let sim = vln_sim::Simulator::new(
                world.clone(),
                vln_sim::SimConfig::default(),
                start,
                Default::default(),
            )
            .unwrap_or_else(|e| panic!("{}: {}: {e}", path.display(), task.id));
            let absent = matches!(task.region, Some(vln_eval::GoalRegion::Absent { .. }));
            for region in task.region.iter().chain(task.checkpoints.iter().map(|c| &c.region)) {
                if absent {
                    // No place to reach: the landmark is not in the world (the goal is a refusal).
                    assert!(
                        !world.objects.iter().any(|o| task.instruction.to_lowercase().contains(&o.label)),
                        "{}: {}: the 'absent' landmark is in the world",
                        path.display(),
                        task.id
                    );
                    continue;
                }
                assert!(
                    robot_fits_in(region, &sim, &world),
                    "{}: {}: no room for the robot in {region:?}",
                    path.display(),
                    task.id
                );
            }
            assert!(!starts_in_goal(&tasks, i), "{}: {} starts in its goal", path.display(), task.id);
            // the point goal is inside its own region: the distance and the verdict agree
            if let Some(region) = task.region.as_ref().filter(|_| !absent) {
                assert!(
                    region.contains(task.goal),
                    "{}: {} goal outside its region",
                    path.display(),
                    task.id
                );
            }
            for c in &task.checkpoints {
                assert!(
                    !c.region.contains([task.start[0], task.start[1]]),
                    "{}: {}",
                    path.display(),
                    task.id
                );
            }
        }
    }
}

/// A robot that never drives: every position goal is "reached" at once (turns in place are
/// still turned, by the goal follower).
struct DoNothing;

impl LocalController for DoNothing {
    fn reset(&mut self) {}
    fn decide(&mut self, _: &Observation<'_>) -> Result<Decision, vln_controller::ControllerError> {
        Ok(Decision { action: DiscreteAction::Stop, reason: Reason::GoalReached { distance_m: 0.0 } })
    }
    fn steps_taken(&self) -> u32 {
        0
    }
}

#[test]
fn a_robot_that_does_nothing_scores_zero_on_every_shipped_task_file() {
    // The paper's look-around only: a robot that never drives "reaches" every frontier at once and
    // would look around at each until its step limit (19 minutes over the multi-room files) for the
    // same verdict: it never leaves its start, and no start lies in a region (checked above).
    let mut config = runner().config().clone();
    config.localizer.explore.enabled = false;
    // A robot that never moves cannot end in a region whatever its camera sees (no start lies in
    // one, checked above), so the frames are rendered at a quarter of the D435's 640 x 480: the
    // renderer and the depth filters were 2/3 of this test's time, and the verdicts are the same.
    let small_camera = |tasks: &TaskFile| {
        let mut sim = tasks.sim_config(None).unwrap();
        sim.camera.intrinsics = sim.camera.intrinsics.scaled_to(160, 120);
        sim
    };
    // The files split over two threads, one runner each (the machines have two cores; the
    // multi-room files' long step limits make this the slowest test of the suite).
    let (first, second): (Vec<_>, Vec<_>) =
        shipped_task_files().into_iter().enumerate().partition(|(i, _)| i % 2 == 0);
    let run_files = |files: &[(usize, (PathBuf, TaskFile, World))]| {
        let mut runner = vln_eval::Runner::new(config.clone()).unwrap();
        let mut total = 0;
        for (_, (path, tasks, world)) in files {
            for (i, task) in tasks.tasks.iter().enumerate() {
                let (result, record) = runner
                    .run_task_with(
                        world,
                        &small_camera(tasks),
                        task,
                        tasks.seed_of(i),
                        tasks.max_steps_of(i),
                        tasks.success_radius_of(i),
                        Box::new(DoNothing),
                    )
                    .unwrap();
                let start = record.trajectory_in_world[0];
                let end = record.trajectory_in_world.last().copied().unwrap_or(start);
                assert!((end.x_m - start.x_m).hypot(end.y_m - start.y_m) < 1e-9, "{}: it moved", task.id);
                if matches!(task.region, Some(vln_eval::GoalRegion::Absent { .. })) {
                    // A landmark that is not there: refusing after the look-around is the right answer,
                    // and a robot that only turns in place gives it too. These tasks are reported in
                    // their own group ("absent") for the wrong-object rate, never in a headline SR.
                    assert_eq!(task.group(), "absent", "{}: {}", path.display(), task.id);
                    assert!(!result.wrong_object);
                    assert_eq!((result.shortest_path_m, result.spl), (None, None), "no SPL without a place");
                    continue;
                }
                assert!(
                    !result.success,
                    "{}: {} succeeded by doing nothing: {result:?}",
                    path.display(),
                    task.id
                );
                assert!(!result.success_0_5m || result.dist_to_goal_m <= 0.5);
                // SPL 0, and every goal can be reached in the world's true free space
                assert!(result.path_length_m.is_some_and(|p| p < 1e-9), "{}: {result:?}", task.id);
                assert!(
                    result.shortest_path_m.is_some_and(|l| l > 0.0),
                    "{}: {} no path",
                    path.display(),
                    task.id
                );
                assert_eq!(result.spl, Some(0.0), "{}: {}", path.display(), task.id);
                total += 1;
            }
        }
        total
    };
    let total = std::thread::scope(|scope| {
        let other = scope.spawn(|| run_files(&second));
        run_files(&first) + other.join().unwrap()
    });
    assert!(total >= 50, "{total} tasks");
}

#[test]
fn a_refused_instruction_is_a_failure_even_at_the_goal() {
    let (_, tasks, world) =
        shipped_task_files().into_iter().find(|(p, ..)| p.ends_with("smoke.yaml")).unwrap();
    let mut task = tasks.tasks[0].clone();
    task.instruction = "Sing me a song.".into();
    // the goal 0.4 m from the start, inside a 1 m radius: only the outcome can fail it
    task.goal = [task.start[0] + 0.4, task.start[1]];
    task.distance_m = None;
    task.success_radius_m = Some(1.0);
    let (result, _) = runner().run_task(&world, &tasks.sim_config(None).unwrap(), &task, 1, 40, 1.0).unwrap();
    assert_eq!(result.outcome, "parse_failed");
    assert!(result.in_region && !result.success && !result.success_0_5m, "{result:?}");
}

/// Every number of a YAML value's leaves.
fn numbers(value: &serde_yaml::Value, out: &mut Vec<f64>) {
    match value {
        serde_yaml::Value::Number(n) => out.extend(n.as_f64()),
        serde_yaml::Value::Mapping(m) => m.values().for_each(|v| numbers(v, out)),
        serde_yaml::Value::Sequence(s) => s.iter().for_each(|v| numbers(v, out)),
        _ => {}
    }
}

#[test]
fn the_task_generator_shares_no_constant_with_the_localizer() {
    let source = std::fs::read_to_string(repo().join("tests/tasks/make_tasks.py")).unwrap();
    let config = serde_yaml::to_value(LocalizerConfig::default()).unwrap();
    let mut judged = Vec::new();
    // what decides where the robot goes: the goal geometry and which landmark it chooses
    numbers(&config["goals"], &mut judged);
    numbers(&config["choice"]["front_cone_half_angle_deg"], &mut judged);
    assert!(judged.len() >= 6, "{judged:?}");
    // the generator's module constants: NAME = number
    let mut constants = Vec::new();
    for line in source.lines() {
        let Some((name, value)) = line.split_once('=') else { continue };
        let name = name.trim();
        if !name.is_empty() && name.chars().all(|c| c.is_ascii_uppercase() || c == '_') {
            if let Ok(v) = value.trim().parse::<f64>() {
                constants.push((name.to_owned(), v));
            }
        }
    }
    assert!(constants.iter().any(|(n, _)| n == "REACH_M"), "{constants:?}");
    for (name, v) in &constants {
        assert!(!judged.iter().any(|j| (j - v).abs() < 1e-9), "{name} = {v} is a localizer constant");
    }
    // and it never reads the localizer's config or names its fields
    for field in ["side_clearance", "front_distance", "front_cone", "vln_localizer"] {
        assert!(!source.contains(field), "make_tasks.py mentions {field}");
    }
}
