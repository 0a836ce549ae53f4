//! Plan execution as a pure state machine: the node feeds it the pose, the time, the controller's
//! stop reports and the occupancy grid at every update, and publishes what comes out (the goal
//! re-expressed from the current pose, the status, the landmarks for markers).
//!
//! Pure motions are fixed at the pose where their step starts. Landmark goals are re-grounded at
//! every update as the map improves, but against the viewpoint of the step's start (so "left of
//! the chair" does not rotate around the chair as the robot walks) and on the cluster chosen
//! before (so the goal does not jump to another chair). A landmark that is not on the map makes
//! the robot turn in place to look around; when it is still not found, the robot explores
//! ([`crate::explore`]): it drives to the best frontier, looks around there, and goes on to the
//! next until the landmark is grounded (re-grounded at every update) or a budget is spent, and
//! the step fails with a reason. With `explore.enabled: false` the step fails after the
//! look-around (the paper's behaviour).

use serde::{Deserialize, Serialize};
use vln_core::{wrap_angle, OccupancyGrid, PolarGoal, Pose2, Stamp};
use vln_parser::MacroAction;

use crate::config::LocalizerConfig;
use crate::explore::{find_frontiers, sweep_order, view_gains_m2, Frontier};
use crate::goals::{pure_motion_goal, SpatialGoal};
use crate::ground::{Grounding, LandmarkFix, Localizer, MapQuery};
use crate::labels::LabelList;
use crate::LocalizerError;
use vln_core::QueryAnswer;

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
    /// Looking for a landmark that is not on the map: turning in place, or exploring (driving to
    /// a frontier; the status reason says which).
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
    /// This drives to a frontier while exploring.
    pub exploring: bool,
    /// Grows whenever the step's goal changes kind or frontier (a look, a frontier, the
    /// landmark's goal): a controller stop from before the current phase is for an older goal.
    pub phase: u32,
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
    /// While exploring: the frontiers of the last decision, best first (for markers).
    pub frontiers: Vec<Frontier>,
}

#[derive(Debug, Clone)]
struct Search {
    looks: u32,
    /// Looks before this look-around is over.
    max_looks: u32,
    position_in_odom: [f64; 2],
    heading_rad: f64,
    /// When the current look's heading was reached (the look counts once it has settled).
    reached_at: Option<Stamp>,
    /// The headings still to look at after this one, last first (a look toward the unknown);
    /// `None`: each look turns on by the step from where the last one ended.
    planned_rad: Option<Vec<f64>>,
}

impl Search {
    /// A look-around of `max_looks` turns by `turn_deg` from `pose`, the first heading asked.
    fn from(pose: Pose2, max_looks: u32, turn_deg: f64) -> Self {
        Self {
            looks: 0,
            max_looks,
            position_in_odom: [pose.x_m, pose.y_m],
            heading_rad: wrap_angle(pose.yaw_rad + turn_deg.to_radians()),
            reached_at: None,
            planned_rad: None,
        }
    }

    /// Looks at the headings (of `looks` around, `turn_deg` apart) whose view would show
    /// `min_look_gain_m2` of never-observed area, the shorter side first; `None` when none would.
    fn toward_unknown(
        pose: Pose2,
        grid: &OccupancyGrid,
        looks: u32,
        turn_deg: f64,
        config: &crate::config::ExploreConfig,
    ) -> Option<Self> {
        let offsets: Vec<f64> =
            (1..looks).map(|k| wrap_angle(f64::from(k) * turn_deg.to_radians())).collect();
        let headings: Vec<f64> = offsets.iter().map(|o| wrap_angle(pose.yaw_rad + o)).collect();
        let gains = view_gains_m2(grid, [pose.x_m, pose.y_m], &headings, config);
        let wanted: Vec<f64> = offsets
            .iter()
            .zip(&gains)
            .filter(|(_, &g)| g >= config.min_look_gain_m2)
            .map(|(&o, _)| o)
            .collect();
        let mut planned: Vec<f64> =
            sweep_order(&wanted).into_iter().map(|o| wrap_angle(pose.yaw_rad + o)).collect();
        tracing::debug!(looks = planned.len(), of = offsets.len(), ?gains, "looks toward the unknown");
        planned.reverse();
        let first = planned.pop()?;
        Some(Self {
            looks: 0,
            max_looks: planned.len() as u32 + 1,
            position_in_odom: [pose.x_m, pose.y_m],
            heading_rad: first,
            reached_at: None,
            planned_rad: Some(planned),
        })
    }

    /// The next look's heading once the current one has settled at `yaw_rad`.
    fn next_heading(&mut self, yaw_rad: f64, turn_rad: f64) -> f64 {
        match self.planned_rad.as_mut() {
            Some(planned) => planned.pop().unwrap_or(yaw_rad),
            None => wrap_angle(yaw_rad + turn_rad),
        }
    }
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
    // Boxed: most steps never explore.
    explore: Option<Box<Exploration>>,
    phase: u32,
}

/// Exploration within one step.
#[derive(Debug, Clone, Default)]
struct Exploration {
    /// Frontiers arrived at (and looked around from).
    visited: u32,
    /// Metres driven since exploring began.
    travelled_m: f64,
    last_position: Option<[f64; 2]>,
    /// The frontier being driven to; `None` while looking around.
    target: Option<Frontier>,
    /// Goals sent for the current target (a controller stop counts only after one).
    sent: u32,
    /// Visited frontiers and frontiers the controller could not reach.
    blacklist: Vec<[f64; 2]>,
    /// The frontiers of the last decision, best first.
    frontiers: Vec<Frontier>,
    /// Looks of the first look-around (for the reason when the step fails).
    first_looks: u32,
    /// Already looked around again because no frontier was reachable from here.
    looked_here: bool,
}

impl Active {
    /// The step's goal changes kind or frontier: a new phase, and the step's update and time
    /// limits count from here (a look-around or a drive to a frontier has its own).
    fn next_phase(&mut self, now: Stamp) {
        self.phase += 1;
        self.updates = 0;
        self.started_at = now;
    }

    /// The frontier at `target` counts as visited (arrived at, or filled in as the robot came
    /// near): it joins the blacklist and the robot looks around there.
    fn visited_frontier(
        &mut self,
        target: [f64; 2],
        input: &ExecutorInput<'_>,
        config: &crate::config::ExploreConfig,
        turn_deg: f64,
    ) {
        let looks = config.looks_on_arrival;
        self.search = match input.occupancy {
            Some(grid) if config.look_toward_unknown => {
                Search::toward_unknown(input.pose, grid, looks, turn_deg, config)
            }
            _ => (looks > 0).then(|| Search::from(input.pose, looks, turn_deg)),
        };
        if let Some(x) = self.explore.as_mut() {
            x.visited += 1;
            x.blacklist.push(target);
            tracing::info!(
                index = self.index,
                visited = x.visited,
                looks = self.search.as_ref().map_or(0, |s| s.max_looks),
                "frontier visited, looking around"
            );
        }
        self.next_phase(input.now);
    }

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
            explore: None,
            phase: 0,
        }
    }
}

#[derive(Debug, Clone)]
enum State {
    Idle,
    // Boxed: the other states are small.
    Active(Box<Active>),
    Succeeded,
    Failed { index: usize, reason: String },
}

enum StepGoal {
    Goal(SpatialGoal, Vec<LandmarkFix>),
    Search(SpatialGoal),
    Explore(SpatialGoal),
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
        self.state = State::Active(Box::new(Active::new(0)));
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
                let landmarks = self.plan.get(a.index).map(MacroAction::landmarks).unwrap_or_default();
                if let Some(Exploration { target: Some(f), visited, travelled_m, frontiers, .. }) =
                    a.explore.as_deref()
                {
                    return mk(
                        ExecutionState::Searching,
                        a.index,
                        format!(
                            "step {} of {n} ({name}): exploring for {landmarks:?} (not on the map after \
                             looking around): to the frontier at ({:.2}, {:.2}), {:.1} m away by path, \
                             {:.1} m2 unknown near it, {} landmark cell(s) seen near it, score {:.2}, best of {}; \
                             {visited} frontier(s) visited, {travelled_m:.1} m driven",
                            a.index + 1,
                            f.target_in_odom[0],
                            f.target_in_odom[1],
                            f.path_m,
                            f.unknown_m2,
                            f.hint_cells,
                            f.score,
                            frontiers.len().max(1),
                        ),
                    );
                }
                match &a.search {
                    Some(s) => mk(
                        ExecutionState::Searching,
                        a.index,
                        format!(
                            "step {} of {n} ({name}): looking for {landmarks:?}, look {} of {}{}",
                            a.index + 1,
                            s.looks + 1,
                            s.max_looks,
                            match &a.explore {
                                Some(x) => format!(" at frontier {} (exploring)", x.visited),
                                None => String::new(),
                            }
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
        Update {
            status: self.status(),
            goal: None,
            landmarks: Vec::new(),
            completed,
            query_error: None,
            frontiers: Vec::new(),
        }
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
                    "step {} ({}) did not finish within {} updates of its goal",
                    active.index + 1,
                    action.name(),
                    cfg.max_updates_per_step
                );
                return Ok(self.fail(active.index, reason, completed));
            }
            let elapsed = input.now.secs_since(active.started_at);
            if elapsed > cfg.step_timeout_s {
                let reason = format!(
                    "step {} ({}) did not finish within {} s of its goal",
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
                StepGoal::Explore(goal) => (goal, Vec::new(), false),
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
                            active = Box::new(Active::new(active.index + 1));
                            continue;
                        }
                    }
                    (goal, landmarks, false)
                }
            };
            active.updates += 1;
            active.goals_sent += 1;
            let exploring = active.explore.as_ref().is_some_and(|x| x.target.is_some());
            let frontiers = active.explore.as_ref().map(|x| x.frontiers.clone()).unwrap_or_default();
            let command = GoalCommand {
                action_index: active.index,
                target_in_odom: goal.target_in_odom,
                polar: goal.polar_from(input.pose),
                heading_rad: goal.heading_rad,
                searching,
                exploring,
                phase: active.phase,
            };
            self.state = State::Active(active);
            self.updates += 1;
            return Ok(Update {
                status: self.status(),
                goal: Some(command),
                landmarks,
                completed,
                query_error: None,
                frontiers,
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
        // While looking around or exploring, the robot has moved: choose the cluster from where
        // it is now.
        let viewpoint =
            if active.search.is_some() || active.explore.is_some() { input.pose } else { active.viewpoint };
        let labels = self.localizer.label_list_for(&action.landmarks(), query)?;
        let answer = query.query(labels.labels(), labels.scored_count())?;
        let grounding = self.localizer.ground_on(
            action,
            viewpoint,
            input.occupancy,
            &active.tracked,
            &answer,
            &labels,
        )?;
        let cfg = &self.localizer.config().executor;
        match grounding {
            Grounding::Goal { goal, landmarks } => {
                let looked = active.search.take().is_some();
                let explored = active.explore.take();
                if looked || explored.is_some() {
                    tracing::info!(
                        index = active.index,
                        frontiers_visited = explored.as_ref().map_or(0, |x| x.visited),
                        driven_m = explored.as_ref().map_or(0.0, |x| x.travelled_m),
                        "landmark found while looking around or exploring"
                    );
                    // The controller's stop so far was for a look or a frontier, not for this
                    // goal: the step is judged only once this goal has been sent.
                    active.goals_sent = 0;
                    active.next_phase(input.now);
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
                let explore_cfg = &self.localizer.config().explore;
                let not_found = |active: &Active, looks: u32, end: &str| {
                    let why = if why.is_empty() { String::new() } else { format!(" ({})", why.join("; ")) };
                    let explored = match &active.explore {
                        Some(x) => format!(
                            " and exploring {} frontier(s) over {:.1} m: {end}",
                            x.visited, x.travelled_m
                        ),
                        None => String::new(),
                    };
                    format!(
                        "landmark {} not found on the map after looking around {} times by {} deg{explored}{why}",
                        missing.iter().map(|m| format!("'{m}'")).collect::<Vec<_>>().join(" and "),
                        active.explore.as_ref().map_or(looks, |x| x.first_looks),
                        cfg.search_turn_deg
                    )
                };
                if let Some(x) = active.explore.as_mut() {
                    let here = [input.pose.x_m, input.pose.y_m];
                    if let Some(last) = x.last_position.replace(here) {
                        x.travelled_m += (here[0] - last[0]).hypot(here[1] - last[1]);
                    }
                }
                // The frontiers are searched at most once per update (a full search of the map).
                let mut searched_now = false;
                // Driving to a frontier.
                if let Some(x) = active.explore.as_mut() {
                    if let Some(target) = x.target.clone() {
                        let t = target.target_in_odom;
                        let d = (t[0] - input.pose.x_m).hypot(t[1] - input.pose.y_m);
                        let report = if x.sent > 0 { input.controller } else { None };
                        let arrived =
                            d <= cfg.position_tolerance_m || report == Some(ControllerReport::Reached);
                        if let Some(ControllerReport::Failed(why)) = report {
                            tracing::info!(index = active.index, target = ?t, why, "frontier given up");
                            x.blacklist.push(t);
                            x.target = None;
                        } else if arrived {
                            x.target = None;
                            active.visited_frontier(t, input, explore_cfg, cfg.search_turn_deg);
                        } else {
                            // Keep the frontier while it is one (hysteresis); choose again once
                            // the map has filled it in.
                            let hints = landmark_hints(&answer, &labels, &missing);
                            let occupancy = input.occupancy;
                            x.frontiers = occupancy
                                .map(|occ| {
                                    find_frontiers(
                                        occ,
                                        [input.pose.x_m, input.pose.y_m],
                                        &hints,
                                        &x.blacklist,
                                        explore_cfg,
                                    )
                                })
                                .unwrap_or_default();
                            searched_now = true;
                            let r2 = explore_cfg.blacklist_radius_m.powi(2);
                            let still = x.frontiers.iter().any(|f| {
                                (f.target_in_odom[0] - t[0]).powi(2) + (f.target_in_odom[1] - t[1]).powi(2)
                                    <= r2
                            });
                            if still {
                                x.sent += 1;
                                return Ok(StepGoal::Explore(SpatialGoal::position(t)));
                            }
                            x.target = None;
                            if d <= explore_cfg.gain_radius_m {
                                // Filled in as the robot came near: what it was to open is in
                                // view, so this counts as arriving (look around, then choose).
                                active.visited_frontier(t, input, explore_cfg, cfg.search_turn_deg);
                            } else {
                                tracing::debug!(index = active.index, target = ?t, "frontier filled in, choosing again");
                            }
                        }
                    }
                }
                if active.search.is_none() {
                    if let Some(x) = active.explore.as_mut() {
                        // Between frontiers: choose the next one.
                        if x.visited >= explore_cfg.max_frontiers {
                            let end =
                                format!("the budget of {} frontiers is spent", explore_cfg.max_frontiers);
                            return Ok(StepGoal::Fail(not_found(active, 0, &end)));
                        }
                        if x.travelled_m >= explore_cfg.max_distance_m {
                            let end = format!("the budget of {} m is spent", explore_cfg.max_distance_m);
                            return Ok(StepGoal::Fail(not_found(active, 0, &end)));
                        }
                        let Some(occupancy) = input.occupancy else {
                            return Ok(StepGoal::Fail(not_found(active, 0, "no occupancy map to explore")));
                        };
                        if !searched_now {
                            let hints = landmark_hints(&answer, &labels, &missing);
                            x.frontiers = find_frontiers(
                                occupancy,
                                [input.pose.x_m, input.pose.y_m],
                                &hints,
                                &x.blacklist,
                                explore_cfg,
                            );
                        }
                        let Some(best) = x.frontiers.first().cloned() else {
                            if x.looked_here || explore_cfg.looks_on_arrival == 0 {
                                return Ok(StepGoal::Fail(not_found(
                                    active,
                                    0,
                                    "no reachable frontier is left",
                                )));
                            }
                            // None from here: the robot may stand in a tight spot whose mapped
                            // edges close it in. Look around once (the map round it fills in)
                            // before giving up.
                            x.looked_here = true;
                            tracing::info!(
                                index = active.index,
                                "no reachable frontier from here: looking around once more"
                            );
                            active.next_phase(input.now);
                            active.search = Some(Search::from(
                                input.pose,
                                explore_cfg.looks_on_arrival,
                                cfg.search_turn_deg,
                            ));
                            let s = active.search.as_ref().map_or(0.0, |s| s.heading_rad);
                            return Ok(StepGoal::Search(SpatialGoal::heading(
                                [input.pose.x_m, input.pose.y_m],
                                s,
                            )));
                        };
                        x.looked_here = false;
                        tracing::info!(
                            index = active.index,
                            target = ?best.target_in_odom,
                            path_m = best.path_m,
                            unknown_m2 = best.unknown_m2,
                            hint_cells = best.hint_cells,
                            score = best.score,
                            candidates = x.frontiers.len(),
                            "exploring: driving to a frontier"
                        );
                        let t = best.target_in_odom;
                        x.target = Some(best);
                        x.sent = 1;
                        active.next_phase(input.now);
                        return Ok(StepGoal::Explore(SpatialGoal::position(t)));
                    }
                }
                let turn_rad = cfg.search_turn_deg.to_radians();
                let tolerance_rad = cfg.heading_tolerance_deg.to_radians();
                let search = match active.search.as_mut() {
                    None => {
                        if cfg.search_max_turns == 0 && !explore_cfg.enabled {
                            return Ok(StepGoal::Fail(not_found(active, 0, "")));
                        }
                        active.next_phase(input.now);
                        active.search.insert(Search::from(
                            input.pose,
                            cfg.search_max_turns,
                            cfg.search_turn_deg,
                        ))
                    }
                    Some(s) => s,
                };
                let reached = wrap_angle(input.pose.yaw_rad - search.heading_rad).abs() <= tolerance_rad;
                let reached_at =
                    if reached { *search.reached_at.get_or_insert(input.now) } else { input.now };
                // Only a look that has settled counts: the map must hold what it saw.
                let settled = reached && input.now.secs_since(reached_at) >= cfg.search_settle_s;
                if settled {
                    search.looks += 1;
                    search.heading_rad = search.next_heading(input.pose.yaw_rad, turn_rad);
                    search.reached_at = None;
                }
                if search.looks >= search.max_looks {
                    let looks = search.looks;
                    active.search = None;
                    if !explore_cfg.enabled {
                        return Ok(StepGoal::Fail(not_found(active, looks, "")));
                    }
                    let x = active.explore.get_or_insert_with(|| {
                        Box::new(Exploration {
                            first_looks: looks,
                            last_position: Some([input.pose.x_m, input.pose.y_m]),
                            ..Exploration::default()
                        })
                    });
                    x.target = None;
                    // Choose the first (or next) frontier at this same update.
                    return self.step_goal(active, action, input, query);
                }
                Ok(StepGoal::Search(SpatialGoal::heading(search.position_in_odom, search.heading_rad)))
            }
        }
    }
}

/// Cells that one of the `missing` landmarks (its own label or a synonym) won on the map without
/// making an object yet: a glimpse through a doorway, a face too small or too far to cluster.
fn landmark_hints(answer: &QueryAnswer, labels: &LabelList, missing: &[String]) -> Vec<[f64; 2]> {
    let mut wanted: Vec<u16> = Vec::new();
    for name in missing {
        if let Some(f) = labels.family(name) {
            wanted.extend(f.variants.first().copied());
            wanted.extend(f.synonyms.iter().copied());
        }
    }
    if wanted.is_empty() {
        return Vec::new();
    }
    let grid = &answer.best;
    grid.iter()
        .filter(|(_, v)| v.is_some_and(|b| wanted.contains(&b.label)))
        .map(|(cell, _)| grid.frame.cell_centre_in_odom(cell))
        .collect()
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
