//! `vln eval`: runs a task file closed-loop in the simulated LoCoBot (all cores in this process,
//! lockstep and seeded; or with `--ros` the real nodes under roslaunch, see [`crate::eval_ros`]),
//! prints one JSON object per task on stdout and then the summary table, shows a progress bar on
//! stderr, and writes per task the final map and the trajectory (PNG) and `summary.json` into
//! `--out`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use vln_eval::{
    error_result, summarise, write_map_png, write_report, write_trajectory_png, EvalConfig, NodeTimings,
    Profile, ReportInput, Runner, TaskFile, TaskImages,
};
use vln_models::PolicyConfig;
use vln_sim::World;

use crate::eval_ros::{self, RosEval};
use crate::latency::Spread;

/// Arguments of `vln eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The task file (DESIGN.md "World and task files").
    #[arg(long)]
    tasks: PathBuf,
    /// The world file; defaults to the task file's `world:`.
    #[arg(long)]
    world: Option<PathBuf>,
    /// Folder for the maps, trajectories and summary.json (created if missing).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Evaluation config (YAML: mapper, localizer, controller, semantics, text_encoder, policy).
    #[arg(long)]
    config: Option<PathBuf>,
    /// A DD-PPO policy (ONNX) to drive instead of the map planner.
    #[arg(long)]
    policy: Option<PathBuf>,
    /// The text encoder model (ONNX); overrides the config.
    #[arg(long)]
    text_model: Option<PathBuf>,
    /// The profile (`config/profiles/NAME.yaml`, or a path): the simulator's noise, the semantic
    /// stand-in and the text encoder; the task file's `sim:` is laid over its `sim`.
    #[arg(long, default_value = vln_eval::DEFAULT_PROFILE)]
    profile: String,
    /// Run only the tasks whose id contains this.
    #[arg(long)]
    only: Option<String>,
    /// Run each task on the real nodes (`roslaunch vln sim.launch`, then `vln instruct`) instead
    /// of the in-process cores; the nodes read config/*.yaml, so `--config` does not apply.
    #[arg(long)]
    ros: bool,
    /// Correct the odometry pose on the map with depth scan matching (the mapper's
    /// `pose_correction`; with `--ros`, `sim.launch pose_correction:=true`).
    #[arg(long)]
    pose_correction: bool,
    /// With `--ros`: seconds for each task's graph to come up.
    #[arg(long, default_value_t = 60.0, value_parser = crate::seconds, allow_negative_numbers = true)]
    wait_s: f64,
}

/// Runs `vln eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let tasks = TaskFile::from_path(&args.tasks)?;
    let world_path = match (&args.world, &tasks.world) {
        (Some(p), _) => p.clone(),
        (None, Some(name)) => TaskFile::resolve_world(name, args.tasks.parent())?,
        (None, None) => bail!("no world: give --world or set `world:` in {}", args.tasks.display()),
    };
    let world = World::from_path(&world_path)?;
    // Looked for beside the task file, the world file and this program (the project's checkout).
    let exe = std::env::current_exe().context("locating the vln executable")?;
    let bases: Vec<&Path> =
        [args.tasks.parent(), world_path.parent(), exe.parent()].into_iter().flatten().collect();
    let profile = Profile::load(&args.profile, &bases)?;
    let sim = tasks.sim_config(Some(&profile)).with_context(|| format!("{}", args.tasks.display()))?;
    log_profile(&profile);
    if args.ros && args.config.is_some() {
        bail!("--config sets the in-process cores; with --ros the nodes read config/*.yaml");
    }
    let mut config = match &args.config {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            serde_yaml::from_str::<EvalConfig>(&text)
                .with_context(|| format!("eval config {}", path.display()))?
        }
        None => EvalConfig::default(),
    };
    if let Some(policy) = &args.policy {
        config.policy =
            Some(PolicyConfig { model_path: policy.clone(), ..config.policy.unwrap_or_default() });
    }
    if args.pose_correction {
        config.pose_correction.enabled = true;
    }
    // The profile chooses the semantic stand-in and its text encoder; --text-model overrides it.
    config.semantics = profile.file.semantics.clone();
    if let Some(model) = args.text_model.clone().or_else(|| profile.text_encoder_path()) {
        config.text_encoder.model_path = model;
    }
    // Either the real nodes or the in-process cores run the tasks; only that one is set up.
    let mut backend = if args.ros {
        Backend::Ros(Box::new(RosEval {
            world_path: std::path::absolute(&world_path)?,
            profile: profile.file.clone(),
            sim: sim.clone(),
            policy: args.policy.as_deref().map(std::path::absolute).transpose()?,
            text_model: args.text_model.as_deref().map(std::path::absolute).transpose()?,
            pose_correction: args.pose_correction,
            wait_s: args.wait_s,
        }))
    } else {
        Backend::InProcess(Box::new(Runner::new(config).context("setting up the evaluation")?))
    };
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    }
    let selected: Vec<usize> = (0..tasks.tasks.len())
        .filter(|&i| args.only.as_deref().is_none_or(|s| tasks.tasks[i].id.contains(s)))
        .collect();
    if selected.is_empty() {
        bail!("no task id contains {:?}", args.only.as_deref().unwrap_or_default());
    }
    let bar = ProgressBar::new(selected.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let mut results = Vec::with_capacity(selected.len());
    // Kept typed too: a task that could not run has no distance (NaN), which JSON writes as null.
    let mut typed: Vec<vln_eval::TaskResult> = Vec::with_capacity(selected.len());
    let mut stdout = std::io::stdout().lock();
    let mut timings = NodeTimings::default();
    for &i in &selected {
        let task = &tasks.tasks[i];
        bar.set_message(task.id.clone());
        let started = std::time::Instant::now();
        let stem = file_stem(&task.id);
        let radius = tasks.success_radius_of(i);
        let ran = match &mut backend {
            Backend::Ros(ros) => {
                // The graph's own outputs (map.png, summary.json, logs) go into one folder per task.
                let work_dir = match &args.out {
                    Some(out) => out.join(&stem),
                    None => std::env::temp_dir().join(format!("vln_eval_{}", std::process::id())).join(&stem),
                };
                eval_ros::run_task(ros, &world, &tasks, i, &work_dir)
                    .with_context(|| format!("task {} over ROS", task.id))
            }
            Backend::InProcess(runner) => runner
                .run_task(&world, &sim, task, tasks.seed_of(i), tasks.max_steps_of(i), radius)
                .with_context(|| format!("task {}", task.id))
                .and_then(|(result, record)| {
                    if let Some(out) = &args.out {
                        write_map_png(&out.join(format!("{stem}_map.png")), &record)?;
                    }
                    timings.append(&record.timings);
                    Ok((result, record.trajectory_in_world))
                }),
        };
        // One task that cannot run is recorded as an error; the run goes on to the summary.
        let (result, trajectory) = match ran {
            Ok(r) => r,
            Err(e) => {
                let reason = format!("{e:#}");
                tracing::error!(task = %task.id, %reason, "task failed to run");
                let mut result = error_result(task, tasks.seed_of(i), radius, reason);
                // A failure: SPL 0 where the task has a shortest path.
                result.set_path_metrics(&vln_eval::path_metrics(
                    &world,
                    sim.robot_radius_m,
                    task,
                    radius,
                    false,
                    &[],
                ));
                (result, Vec::new())
            }
        };
        let mut line = serde_json::to_value(&result)?;
        line["seconds"] = serde_json::json!((started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0);
        bar.suspend(|| writeln!(stdout, "{line}"))?;
        if let Some(out) = &args.out {
            write_trajectory_png(
                &out.join(format!("{stem}_trajectory.png")),
                &world,
                task,
                radius,
                &trajectory,
            )?;
        }
        results.push(line);
        typed.push(result);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = summarise(&typed);
    write!(stdout, "{}", summary.table())?;
    // Per loop iteration, each node's core on this machine (in process only: over ROS the nodes
    // log their own times).
    let decision_ms = serde_json::json!({
        "simd": vln_mapper::SimdLevel::active().name(),
        "mapper": Spread::of(&timings.mapper_s),
        "localizer": Spread::of(&timings.localizer_s),
        "controller": Spread::of(&timings.controller_s),
    });
    if !timings.mapper_s.is_empty() {
        tracing::info!(%decision_ms, "time per step of each node's core, ms");
    }
    if let Some(out) = &args.out {
        let doc = serde_json::json!({
            "tasks_file": args.tasks.display().to_string(),
            "profile": profile.name,
            "world": world_path.display().to_string(),
            "summary": summary,
            "decision_ms": decision_ms,
            "results": results,
        });
        write_json(&out.join("summary.json"), &doc)?;
        // Under --ros the map picture is the graph's own, in the task's folder.
        let images: Vec<TaskImages> = selected
            .iter()
            .map(|&i| {
                let stem = file_stem(&tasks.tasks[i].id);
                if args.ros {
                    TaskImages {
                        trajectory: Some(format!("{stem}_trajectory.png")),
                        map: Some(format!("{stem}/map.png")),
                    }
                } else {
                    TaskImages::for_stem(&stem)
                }
            })
            .collect();
        let title = format!("vln eval: {}", args.tasks.display());
        let tasks_file = args.tasks.clone();
        write_report(
            out,
            &ReportInput {
                title: &title,
                profile: &profile.name,
                tasks_file: &tasks_file,
                summary: &summary,
                results: &typed,
                images: &images,
            },
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Logs which profile runs (the tables on stdout depend on it).
fn log_profile(profile: &Profile) {
    tracing::info!(profile = %profile.name, path = %profile.path.display(), "profile");
}

/// What runs the tasks.
enum Backend {
    /// The cores in this process, lockstep and seeded.
    InProcess(Box<Runner>),
    /// The real nodes, one roslaunch per task.
    Ros(Box<RosEval>),
}

/// A task id as a file name: anything but letters, digits, `-` and `_` becomes `_`.
fn file_stem(id: &str) -> String {
    id.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn write_json(path: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
