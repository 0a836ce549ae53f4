//! The runner end to end on the shipped task files: the smoke tasks succeed with noise on, the
//! same seed gives the same episode, another seed a different one, complex-4 of the paper goes
//! round an obstacle it only finds with the bumper, and task file errors name the field.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{repo, runner};
use vln_eval::{summarise, write_map_png, write_trajectory_png, Runner, TaskFile};
use vln_sim::World;

fn smoke() -> (TaskFile, World) {
    let path = repo().join("tests/tasks/smoke.yaml");
    let tasks = TaskFile::from_path(&path).unwrap();
    let world_path = TaskFile::resolve_world(tasks.world.as_deref().unwrap(), path.parent()).unwrap();
    (tasks, World::from_path(&world_path).unwrap())
}

#[test]
fn smoke_tasks_succeed_and_write_their_images() {
    let (tasks, world) = smoke();
    assert!(
        tasks.sim_config(None).unwrap().actuation.forward_noise_std_m > 0.0,
        "noise must be on by default"
    );
    let mut runner = runner();
    let out = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for (i, task) in tasks.tasks.iter().enumerate() {
        let (result, record) = runner
            .run_task(
                &world,
                &tasks.sim_config(None).unwrap(),
                task,
                tasks.seed_of(i),
                tasks.max_steps_of(i),
                tasks.success_radius_of(i),
            )
            .unwrap();
        assert_eq!(result.outcome, "succeeded", "{result:?}");
        assert!(result.success && result.dist_to_goal_m < 0.5, "{result:?}");
        assert!(result.steps > 0);
        assert_eq!(record.trajectory_in_world.len(), result.steps as usize + 1);
        let map = out.path().join(format!("{}_map.png", task.id));
        let trajectory = out.path().join(format!("{}_trajectory.png", task.id));
        write_map_png(&map, &record).unwrap();
        write_trajectory_png(
            &trajectory,
            &world,
            task,
            tasks.success_radius_of(i),
            &record.trajectory_in_world,
        )
        .unwrap();
        let img = image::open(&trajectory).unwrap();
        // the world at 60 px per metre, then the panel with the scale bar and the legend
        assert!(img.width() > (world.size_m[0] * 60.0).ceil() as u32);
        assert!(img.height() >= (world.size_m[1] * 60.0).ceil() as u32);
        assert!(image::open(&map).unwrap().width() > 0);
        results.push(result);
    }
    let summary = summarise(&results);
    assert_eq!(summary.overall.success_rate, 1.0);
}

#[test]
fn same_seed_same_episode_other_seed_other_noise() {
    let (tasks, world) = smoke();
    let mut runner = runner();
    let task = &tasks.tasks[0];
    let run = |runner: &mut Runner, seed| {
        runner
            .run_task(
                &world,
                &tasks.sim_config(None).unwrap(),
                task,
                seed,
                tasks.max_steps_of(0),
                tasks.success_radius_of(0),
            )
            .unwrap()
    };
    let (a, ra) = run(&mut runner, 7);
    let (b, rb) = run(&mut runner, 7);
    assert_eq!(a, b);
    assert_eq!(ra.trajectory_in_world, rb.trajectory_in_world);
    let (c, _) = run(&mut runner, 8);
    assert_ne!(a.final_pose, c.final_pose, "the seed must change the actuation noise");
}

/// complex-4 of the paper evaluation: on the way to the right of the red chair the path grazes the
/// green chair's far corner, which the camera never saw. Without bumper feedback the robot pushed
/// into it until the step's update limit (289 contacts); with the contact layer it goes round.
#[test]
fn complex_4_goes_round_the_chair_corner_the_camera_never_saw() {
    let path = repo().join("tests/tasks/paper.yaml");
    let tasks = TaskFile::from_path(&path).unwrap();
    let world_path = TaskFile::resolve_world(tasks.world.as_deref().unwrap(), path.parent()).unwrap();
    let world = World::from_path(&world_path).unwrap();
    let i = tasks.tasks.iter().position(|t| t.id == "complex-4").unwrap();
    let task = &tasks.tasks[i];
    let (result, _) = runner()
        .run_task(
            &world,
            &tasks.sim_config(None).unwrap(),
            task,
            tasks.seed_of(i),
            tasks.max_steps_of(i),
            tasks.success_radius_m,
        )
        .unwrap();
    assert_eq!(result.outcome, "succeeded", "{result:?}");
    assert!(result.success && result.dist_to_goal_m < 0.5, "{result:?}");
    assert!(result.collisions <= 10, "{} collisions", result.collisions);
}

#[test]
fn task_file_errors_name_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.yaml");
    std::fs::write(&path, "world: lab\ntasks:\n  - {id: a, instruction: go, start: [1, 1], goal: [2, 2]}\n")
        .unwrap();
    let err = TaskFile::from_path(&path).unwrap_err().to_string();
    assert!(err.contains("bad.yaml") && err.contains("line 3"), "{err}");
    let err = TaskFile::resolve_world("no_such_world", Some(dir.path())).unwrap_err().to_string();
    assert!(err.contains("no_such_world"), "{err}");
    let err = TaskFile::from_path(&dir.path().join("missing.yaml")).unwrap_err().to_string();
    assert!(err.contains("missing.yaml"), "{err}");
}
