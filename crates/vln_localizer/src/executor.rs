//! Plan execution as a pure state machine: the node feeds it the pose, the time, the controller's
//! stop reports and the occupancy grid at every update, and publishes what comes out (the goal
//! re-expressed from the current pose, the status, the landmarks for markers).
//!
//! Pure motions are fixed at the pose where their step starts. Landmark goals are re-grounded at
//! every update as the map improves, but against the viewpoint of the step's start (so "left of
//! the chair" does not rotate around the chair as the robot walks) and on the cluster chosen
//! before (so the goal does not jump to another chair). A landmark that is not on the map makes
//! the robot turn in place to look around, and the step fails with a reason after a limit.

use serde::{Deserialize, Serialize};
use vln_core::{wrap_angle, OccupancyGrid, PolarGoal, Pose2, Stamp};
use vln_parser::MacroAction;

use crate::config::LocalizerConfig;
use crate::goals::{pure_motion_goal, SpatialGoal};
use crate::ground::{Grounding, LandmarkFix, Localizer, MapQuery};
use crate::LocalizerError;

/// What the node knows at an update.
#[derive(Debug, Clone, Copy)]
pub struct ExecutorInput<'a> {
    /// Current time (injected).
    pub now: Stamp,
    /// Robot pose in the odometry frame.
    pub pose: Pose2,
    /// The controller's stop since the last update, if it stopped. Counts only once the current
    /// step's goal has been sent at least once (a stop meant for the previous step does not
    /// finish this one). A stop that reached its goal finishes a position step (a heading step
    /// finishes by tolerance only); a stop that gave up fails the plan with its reason.
    pub controller: Option<ControllerReport<'a>>,
    /// The latest occupancy grid, if any (waypoints are moved out of obstacles on it).
    pub occupancy: Option<&'a OccupancyGrid>,
}

/// How the controller ended its work on the current goal (`vln_controller::Outcome::Stopped`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerReport<'a> {
    /// It reached the goal, the nearest free cell to it, or the heading.
    Reached,
    /// It gave up (unreachable, goal in an obstacle, step limit, failed motion), with the reason.
    Failed(&'a str),
}

impl<'a> From<&'a Result<(), String>> for ControllerReport<'a> {
    /// A stop as `/vln/action_done` tells it: success, or the reason it gave up.
    fn from(stop: &'a Result<(), String>) -> Self {
        match stop {
            Ok(()) => ControllerReport::Reached,
            Err(why) => ControllerReport::Failed(why),
        }
    }
}

/// The coarse state, as `vln_msgs/EpisodeStatus` has it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExecutionState {
    /// No plan.
    Idle,
    /// Executing a step.
    Running,
    /// Turning to look for a landmark that is not on the map.
    Searching,
    /// Every step finished.
    Succeeded,
    /// A step failed; see the reason.
    Failed,
}

/// Progress of the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExecutionStatus {
    /// The coarse state.
    pub state: ExecutionState,
    /// Index of the current (or failed, or last) step.
    pub action_index: usize,
    /// Steps in the plan.
    pub num_actions: usize,
    /// The current step's macro-action.
    pub action: Option<MacroAction>,
    /// Updates since the plan started.
    pub updates: u64,
    /// The failure reason, or a short description of what is happening.
    pub reason: String,
}

/// The goal to send to the controller at this update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalCommand {
    /// Index of the macro-action in the plan.
    pub action_index: usize,
    /// The waypoint in the odometry frame, metres.
    pub target_in_odom: [f64; 2],
    /// The waypoint from the current pose (see [`SpatialGoal::polar_from`]).
    pub polar: PolarGoal,
    /// For turns, `face` and search looks: the heading to reach; the robot rotates in place.
    pub heading_rad: Option<f64>,
    /// This is a look-around turn of the search behaviour.
    pub searching: bool,
}

/// Why a step finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Completion {
    /// Within the position tolerance of the waypoint.
    Reached,
    /// The controller stopped (its own judgement that the goal is reached).
    ControllerStopped,
    /// Heading within the tolerance.
    HeadingReached,
}

/// Everything an update produces.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// Progress after this update.
    pub status: ExecutionStatus,
    /// The goal to publish, if a step is running.
    pub goal: Option<GoalCommand>,
    /// The landmarks behind the goal (clusters and the chosen one), for markers.
    pub landmarks: Vec<LandmarkFix>,
    /// A step that finished at this update, and how.
    pub completed: Option<(usize, Completion)>,
    /// A map query failure while starting the next step (that step is started and retried at
    /// the next update).
    pub query_error: Option<LocalizerError>,
}

#[derive(Debug, Clone)]
struct Search {
    looks: u32,
    position_in_odom: [f64; 2],
    heading_rad: f64,
    /// When the current look's heading was reached (the look counts once it has settled).
    reached_at: Option<Stamp>,
}

#[derive(Debug, Clone)]
struct Active {
    index: usize,
    begun: bool,
    started_at: Stamp,
    viewpoint: Pose2,
    updates: u32,
    goals_sent: u32,
    fixed: Option<SpatialGoal>,
    last: Option<(SpatialGoal, Vec<LandmarkFix>)>,
    tracked: Vec<Option<[f64; 2]>>,
    search: Option<Search>,
}

impl Active {
    fn new(index: usize) -> Self {
        Self {
            index,
            begun: false,
            started_at: Stamp::default(),
            viewpoint: Pose2::default(),
            updates: 0,
            goals_sent: 0,
            fixed: None,
            last: None,
            tracked: Vec::new(),
            search: None,
        }
    }
}

#[derive(Debug, Clone)]
enum State {
    Idle,
    Active(Active),
    Succeeded,
    Failed { index: usize, reason: String },
}

enum StepGoal {
    Goal(SpatialGoal, Vec<LandmarkFix>),
    Search(SpatialGoal),
    Fail(String),
}

/// The plan executor.
#[derive(Debug, Clone)]
pub struct PlanExecutor {
    localizer: Localizer,
    plan: Vec<MacroAction>,
    state: State,
    updates: u64,
}

impl PlanExecutor {
    /// An idle executor with a checked configuration.
    pub fn new(config: LocalizerConfig) -> Result<Self, LocalizerError> {
        Ok(Self { localizer: Localizer::new(config)?, plan: Vec::new(), state: State::Idle, updates: 0 })
    }

    /// The localizer inside (for "where is X?" while a plan runs).
    pub fn localizer(&self) -> &Localizer {
        &self.localizer
    }

    /// The plan being executed.
    pub fn plan(&self) -> &[MacroAction] {
        &self.plan
    }

    /// Replaces any running plan with `plan`, starting at its first step at the next update. A plan
    /// that cannot be executed (empty, empty landmark, non-finite number) is rejected and the
    /// current one keeps running.
    pub fn start(&mut self, plan: Vec<MacroAction>) -> Result<(), LocalizerError> {
        if plan.is_empty() {
            return Err(LocalizerError::EmptyPlan);
        }
        for (i, action) in plan.iter().enumerate() {
            let check = pure_motion_goal(action, Pose2::default()).and_then(|pure| match pure {
                Some(_) => Ok(()),
                None => self.localizer.label_list(&action.landmarks()).map(|_| ()),
            });
            check.map_err(|e| LocalizerError::InvalidAction(format!("step {i} ({}): {e}", action.name())))?;
        }
        tracing::info!(steps = plan.len(), "plan started");
        self.plan = plan;
        self.state = State::Active(Active::new(0));
        self.updates = 0;
        Ok(())
    }

    /// Drops the plan; the executor becomes idle.
    pub fn cancel(&mut self) {
        self.plan.clear();
        self.state = State::Idle;
    }

    /// The current progress.
    pub fn status(&self) -> ExecutionStatus {
        let n = self.plan.len();
        let mk = |state, index: usize, reason: String| ExecutionStatus {
            state,
            action_index: index,
            num_actions: n,
            action: self.plan.get(index).cloned(),
            updates: self.updates,
            reason,
        };
        match &self.state {
            State::Idle => mk(ExecutionState::Idle, 0, "no plan".into()),
            State::Succeeded => {
                mk(ExecutionState::Succeeded, n.saturating_sub(1), format!("all {n} steps done"))
            }
            State::Failed { index, reason } => mk(ExecutionState::Failed, *index, reason.clone()),
            State::Active(a) => {
                let name = self.plan.get(a.index).map_or("?", MacroAction::name);
                match &a.search {
                    Some(s) => mk(
                        ExecutionState::Searching,
                        a.index,
                        format!(
                            "step {} of {n} ({name}): looking for {:?}, look {} of {}",
                            a.index + 1,
                            self.plan.get(a.index).map(MacroAction::landmarks).unwrap_or_default(),
                            s.looks + 1,
                            self.localizer.config().executor.search_max_turns
                        ),
                    ),
                    None => {
                        mk(ExecutionState::Running, a.index, format!("step {} of {n} ({name})", a.index + 1))
                    }
                }
            }
        }
    }

    fn idle_update(&self, completed: Option<(usize, Completion)>) -> Update {
        Update { status: self.status(), goal: None, landmarks: Vec::new(), completed, query_error: None }
    }

    /// One update: re-grounds the current step, decides whether it is done (then starts the next
    /// one, at most one transition per update), and returns the goal from the current pose. A map
    /// query failure on the current step returns `Err` and changes nothing (retry at the next
    /// update); every other problem fails the plan with a reason in the status.
    pub fn update(
        &mut self,
        input: &ExecutorInput<'_>,
        query: &mut dyn MapQuery,
    ) -> Result<Update, LocalizerError> {
        let State::Active(mut active) = self.state.clone() else {
            return Ok(self.idle_update(None));
        };
        let cfg = self.localizer.config().executor.clone();
        let mut completed = None;
        let mut first_pass = true;
        loop {
            let Some(action) = self.plan.get(active.index).cloned() else {
                self.state = State::Succeeded;
                return Ok(self.idle_update(completed));
            };
            if !active.begun {
                active.begun = true;
                active.started_at = input.now;
                active.viewpoint = input.pose;
                active.fixed = match pure_motion_goal(&action, input.pose) {
                    Ok(g) => g,
                    Err(e) => return Ok(self.fail(active.index, e.to_string(), completed)),
                };
                tracing::debug!(index = active.index, action = action.name(), "step started");
            }
            if active.updates >= cfg.max_updates_per_step {
                let reason = format!(
                    "step {} ({}) did not finish within {} updates",
                    active.index + 1,
                    action.name(),
                    cfg.max_updates_per_step
                );
                return Ok(self.fail(active.index, reason, completed));
            }
            let elapsed = input.now.secs_since(active.started_at);
            if elapsed > cfg.step_timeout_s {
                let reason = format!(
                    "step {} ({}) did not finish within {} s",
                    active.index + 1,
                    action.name(),
                    cfg.step_timeout_s
                );
                return Ok(self.fail(active.index, reason, completed));
            }
            let step_goal = match self.step_goal(&mut active, &action, input, query) {
                Ok(g) => g,
                Err(e @ LocalizerError::Query(_)) if first_pass => return Err(e),
                Err(e @ LocalizerError::Query(_)) => {
                    self.state = State::Active(active);
                    self.updates += 1;
                    let mut update = self.idle_update(completed);
                    update.query_error = Some(e);
                    return Ok(update);
                }
                Err(e) => return Ok(self.fail(active.index, e.to_string(), completed)),
            };
            let (goal, landmarks, searching) = match step_goal {
                StepGoal::Fail(reason) => return Ok(self.fail(active.index, reason, completed)),
                StepGoal::Search(goal) => (goal, Vec::new(), true),
                StepGoal::Goal(goal, landmarks) => {
                    if let (true, true, Some(ControllerReport::Failed(why))) =
                        (first_pass, active.goals_sent > 0, input.controller)
                    {
                        let reason = format!(
                            "step {} ({}): the controller gave up: {why}",
                            active.index + 1,
                            action.name()
                        );
                        return Ok(self.fail(active.index, reason, completed));
                    }
                    if first_pass && active.goals_sent > 0 {
                        if let Some(how) = completion(&goal, input, &cfg) {
                            tracing::info!(index = active.index, ?how, "step done");
                            completed = Some((active.index, how));
                            first_pass = false;
                            active = Active::new(active.index + 1);
                            continue;
                        }
                    }
                    (goal, landmarks, false)
                }
            };
            active.updates += 1;
            active.goals_sent += 1;
            let command = GoalCommand {
                action_index: active.index,
                target_in_odom: goal.target_in_odom,
                polar: goal.polar_from(input.pose),
                heading_rad: goal.heading_rad,
                searching,
            };
            self.state = State::Active(active);
            self.updates += 1;
            return Ok(Update {
                status: self.status(),
                goal: Some(command),
                landmarks,
                completed,
                query_error: None,
            });
        }
    }

    fn fail(&mut self, index: usize, reason: String, completed: Option<(usize, Completion)>) -> Update {
        tracing::warn!(index, %reason, "plan failed");
        self.state = State::Failed { index, reason };
        self.updates += 1;
        self.idle_update(completed)
    }

    fn step_goal(
        &self,
        active: &mut Active,
        action: &MacroAction,
        input: &ExecutorInput<'_>,
        query: &mut dyn MapQuery,
    ) -> Result<StepGoal, LocalizerError> {
        if let Some(goal) = active.fixed {
            return Ok(StepGoal::Goal(goal, Vec::new()));
        }
        // While looking around, the robot has turned: choose the cluster from where it looks now.
        let viewpoint = if active.search.is_some() { input.pose } else { active.viewpoint };
        let grounding = self.localizer.ground(action, viewpoint, input.occupancy, &active.tracked, query)?;
        let cfg = &self.localizer.config().executor;
        match grounding {
            Grounding::Goal { goal, landmarks } => {
                if active.search.take().is_some() {
                    tracing::info!(index = active.index, "landmark found while looking around");
                    // The controller's stop so far was for a look, not for this goal: the step is
                    // judged only once this goal has been sent.
                    active.goals_sent = 0;
                }
                active.viewpoint = viewpoint;
                active.tracked =
                    landmarks.iter().map(|f| f.chosen_cluster().map(|c| c.centre_in_odom)).collect();
                active.last = Some((goal, landmarks.clone()));
                Ok(StepGoal::Goal(goal, landmarks))
            }
            Grounding::NotFound { missing, why } => {
                if let Some((goal, landmarks)) = &active.last {
                    // Seen before in this step: keep going to where it was.
                    return Ok(StepGoal::Goal(*goal, landmarks.clone()));
                }
                let not_found = |looks: u32| {
                    let why = if why.is_empty() { String::new() } else { format!(" ({})", why.join("; ")) };
                    format!(
                        "landmark {} not found on the map after looking around {} times by {} deg{why}",
                        missing.iter().map(|m| format!("'{m}'")).collect::<Vec<_>>().join(" and "),
                        looks,
                        cfg.search_turn_deg
                    )
                };
                let turn_rad = cfg.search_turn_deg.to_radians();
                let tolerance_rad = cfg.heading_tolerance_deg.to_radians();
                let search = match active.search.as_mut() {
                    None => {
                        if cfg.search_max_turns == 0 {
                            return Ok(StepGoal::Fail(not_found(0)));
                        }
                        active.search.insert(Search {
                            looks: 0,
                            position_in_odom: [input.pose.x_m, input.pose.y_m],
                            heading_rad: wrap_angle(input.pose.yaw_rad + turn_rad),
                            reached_at: None,
                        })
                    }
                    Some(s) => {
                        let reached = wrap_angle(input.pose.yaw_rad - s.heading_rad).abs() <= tolerance_rad;
                        let reached_at =
                            if reached { *s.reached_at.get_or_insert(input.now) } else { input.now };
                        // Only a look that has settled counts: the map must hold what it saw.
                        if reached && input.now.secs_since(reached_at) >= cfg.search_settle_s {
                            s.looks += 1;
                            if s.looks >= cfg.search_max_turns {
                                return Ok(StepGoal::Fail(not_found(s.looks)));
                            }
                            s.heading_rad = wrap_angle(input.pose.yaw_rad + turn_rad);
                            s.reached_at = None;
                        }
                        s
                    }
                };
                Ok(StepGoal::Search(SpatialGoal::heading(search.position_in_odom, search.heading_rad)))
            }
        }
    }
}

fn completion(
    goal: &SpatialGoal,
    input: &ExecutorInput<'_>,
    cfg: &crate::config::ExecutorConfig,
) -> Option<Completion> {
    match goal.heading_rad {
        // A policy's stop says nothing about a rotation: headings finish by tolerance only.
        Some(h) => (wrap_angle(input.pose.yaw_rad - h).abs() <= cfg.heading_tolerance_deg.to_radians())
            .then_some(Completion::HeadingReached),
        None => {
            let d = (goal.target_in_odom[0] - input.pose.x_m).hypot(goal.target_in_odom[1] - input.pose.y_m);
            if d <= cfg.position_tolerance_m {
                Some(Completion::Reached)
            } else if input.controller == Some(ControllerReport::Reached) {
                Some(Completion::ControllerStopped)
            } else {
                None
            }
        }
    }
}
