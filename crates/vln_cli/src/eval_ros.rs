//! `vln eval --ros`: each task on the real nodes instead of the in-process cores. Per task it
//! writes the simulator node's config with the task file's simulator settings and the task's
//! seed, starts `roslaunch vln sim.launch` at the task's start pose (roslaunch starts a master
//! when none runs), follows the instruction with `vln instruct --max-steps`, reads the outcome
//! from its `summary.json` and the simulator's ground truth, and shuts the graph down before the
//! next task. Slower than the in-process run and timing-dependent, but it checks the real graph.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use nix::sys::signal::{kill, killpg, Signal};
use nix::unistd::Pid;
use vln_core::Pose2;
use vln_eval::{score, EpisodeEnd, Task, TaskFile, TaskResult};

use crate::instruct::Summary;

/// What `--ros` needs besides the task.
#[derive(Debug, Clone)]
pub struct RosEval {
    /// The world file (absolute, so the launched nodes find it from ROS_HOME).
    pub world_path: PathBuf,
    /// The profile: its semantics go to the mapper.
    pub profile: vln_eval::ProfileFile,
    /// The simulator's config: the profile's and the task file's `sim:` over the defaults.
    pub sim: vln_sim::SimConfig,
    /// `policy:=` for the controller; the map planner when unset.
    pub policy: Option<PathBuf>,
    /// `text_encoder:=` for mapper and localizer; the launch file's default when unset.
    pub text_model: Option<PathBuf>,
    /// `pose_correction:=true`: the mapper corrects odometry and publishes `map -> odom`.
    pub pose_correction: bool,
    /// Seconds for the graph to come up before an instruction is given up on.
    pub wait_s: f64,
}

/// One task's outcome over ROS and the true trajectory in the world.
pub fn run_task(
    eval: &RosEval,
    world: &vln_sim::World,
    tasks: &TaskFile,
    index: usize,
    work_dir: &Path,
) -> Result<(TaskResult, Vec<Pose2>)> {
    let task = &tasks.tasks[index];
    let seed = tasks.seed_of(index);
    let max_steps = tasks.max_steps_of(index);
    std::fs::create_dir_all(work_dir).with_context(|| format!("creating {}", work_dir.display()))?;
    let profile = work_dir.join("profile.yaml");
    write_profile(&profile, eval, seed)?;

    let mut launch =
        Launch::start(&launch_args(eval, task, seed, &profile), &work_dir.join("roslaunch.log"))?;
    let exe = std::env::current_exe().context("locating the vln executable")?;
    // A generous wall-clock bound: the step limit ends a wandering episode first.
    let timeout_s = 120.0 + 5.0 * f64::from(max_steps);
    let instruct_log = work_dir.join("instruct.log");
    let mut instruct = Command::new(&exe)
        .args(["instruct", "--timeout-s", &timeout_s.to_string(), "--wait-s", &eval.wait_s.to_string()])
        .args(["--max-steps", &max_steps.to_string(), "--out"])
        .arg(work_dir)
        .arg(&task.instruction)
        .stdout(log_file(&instruct_log)?)
        .stderr(log_file(&instruct_log.with_extension("err.log"))?)
        .spawn()
        .context("running vln instruct")?;
    // The graph ending first (a required node, the simulator, died) ends the task: nothing would
    // answer the instruction any more.
    let status = loop {
        if let Some(status) = instruct.try_wait().context("waiting for vln instruct")? {
            break status;
        }
        if let Some(launch_status) = launch.exited() {
            let _ = instruct.kill();
            let _ = instruct.wait();
            bail!(
                "the graph ended ({launch_status}) before the instruction did; see {}",
                work_dir.join("roslaunch.log").display()
            );
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    launch.stop();
    let summary_path = work_dir.join("summary.json");
    let summary: Summary = match std::fs::read_to_string(&summary_path) {
        Ok(text) => {
            serde_json::from_str(&text).with_context(|| format!("reading {}", summary_path.display()))?
        }
        Err(e) => bail!(
            "vln instruct ({status}) left no summary ({e}); see {} and {}",
            instruct_log.display(),
            work_dir.join("roslaunch.log").display()
        ),
    };
    let trajectory: Vec<Pose2> =
        summary.trajectory_in_world.iter().map(|p| Pose2::new(p[0], p[1], p[2])).collect();
    let Some(end) = trajectory.last().copied() else {
        bail!("no ground truth from the simulator (see {})", work_dir.join("roslaunch.log").display());
    };
    let success_radius_m = tasks.success_radius_of(index);
    let arrivals: Vec<(usize, Pose2)> =
        summary.step_arrivals_in_world.iter().map(|(i, p)| (*i, Pose2::new(p[0], p[1], p[2]))).collect();
    let verdict = score(
        task.goal,
        task.region.as_ref(),
        success_radius_m,
        &task.checkpoints,
        &EpisodeEnd {
            outcome: &summary.outcome,
            final_pose: end,
            arrivals: &arrivals,
            reason: &summary.reason,
        },
    );
    let wrong_object = vln_eval::wrong_object(
        task.region.as_ref(),
        world,
        &summary.outcome,
        verdict.in_region,
        [end.x_m, end.y_m],
    );
    let start = Pose2::new(task.start[0], task.start[1], task.start[2].to_radians());
    // The simulator node's ground truth, one pose every 2 cm or 5 deg of motion (vln instruct).
    let metrics = vln_eval::path_metrics(
        world,
        eval.sim.robot_radius_m,
        task,
        success_radius_m,
        verdict.success,
        &trajectory,
    );
    let mut result = TaskResult {
        task: task.id.clone(),
        group: task.group(),
        instruction: task.instruction.clone(),
        success: verdict.success,
        success_0_5m: verdict.success_0_5m,
        success_0_1m: verdict.success_0_1m,
        in_region: verdict.in_region,
        checkpoints: verdict.checkpoints,
        arrivals: summary
            .step_arrivals_in_world
            .iter()
            .map(|(i, p)| (*i, [p[0], p[1], p[2].to_degrees()]))
            .collect(),
        dist_to_goal_m: verdict.dist_to_goal_m,
        asked_m: task.distance_m,
        travelled_m: task.distance_m.map(|_| (end.x_m - start.x_m).hypot(end.y_m - start.y_m)),
        path_length_m: None,
        shortest_path_m: None,
        spl: None,
        steps: summary.steps,
        success_radius_m,
        final_pose: [end.x_m, end.y_m, end.yaw_rad.to_degrees()],
        goal: task.goal,
        // vln instruct says "refused" where the in-process run says "parse_failed"
        outcome: if summary.outcome == "refused" { "parse_failed".into() } else { summary.outcome },
        reason: summary.reason,
        plan: serde_json::json!(summary.plan),
        collisions: summary.collisions,
        wrong_object,
        seed,
    };
    result.set_path_metrics(&metrics);
    Ok((result, trajectory))
}

/// The task's profile for the launched nodes: the profile's semantics, and as its `sim` the whole
/// simulator config of the in-process run (profile and task file `sim:` over the defaults) with
/// the task's seed. sim.launch lays a profile over config/vln_sim.yaml, so this is the same
/// simulated robot as in process.
fn write_profile(path: &Path, eval: &RosEval, seed: u64) -> Result<()> {
    let mut sim = eval.sim.clone();
    sim.seed = seed;
    let profile = vln_eval::ProfileFile { sim: serde_yaml::to_value(&sim)?, ..eval.profile.clone() };
    std::fs::write(path, serde_yaml::to_string(&profile)?)
        .with_context(|| format!("writing {}", path.display()))
}

fn launch_args(eval: &RosEval, task: &Task, seed: u64, profile: &Path) -> Vec<String> {
    let mut args = vec![
        "vln".to_owned(),
        "sim.launch".to_owned(),
        format!("world_file:={}", eval.world_path.display()),
        format!("seed:={seed}"),
        format!("start_x:={}", task.start[0]),
        format!("start_y:={}", task.start[1]),
        format!("start_yaw_deg:={}", task.start[2]),
        format!("profile_file:={}", profile.display()),
    ];
    if let Some(policy) = &eval.policy {
        args.push(format!("policy:={}", policy.display()));
    }
    if let Some(model) = &eval.text_model {
        args.push(format!("text_encoder:={}", model.display()));
    }
    if eval.pose_correction {
        args.push("pose_correction:=true".to_owned());
    }
    args
}

fn log_file(path: &Path) -> Result<File> {
    File::create(path).with_context(|| format!("creating {}", path.display()))
}

/// A running `roslaunch`, in its own process group so that stopping it reaches every node.
struct Launch {
    child: Child,
}

impl Launch {
    fn start(args: &[String], log: &Path) -> Result<Self> {
        let out = log_file(log)?;
        let child = Command::new("roslaunch")
            .args(args)
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .process_group(0)
            .spawn()
            .context("starting roslaunch (is ROS installed and scripts/env.sh sourced?)")?;
        Ok(Self { child })
    }

    /// The exit status once roslaunch has ended.
    fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Ctrl-C as a user would (nodes save and shut down), then the whole group if it lingers.
    fn stop(&mut self) {
        if matches!(self.child.try_wait(), Ok(Some(_))) {
            return;
        }
        let pid = Pid::from_raw(self.child.id() as i32);
        let _ = kill(pid, Signal::SIGINT);
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        tracing::warn!("roslaunch did not stop within 30 s; killing its process group");
        let _ = killpg(pid, Signal::SIGKILL);
        let _ = self.child.wait();
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        self.stop();
    }
}
