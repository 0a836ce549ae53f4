//! SPL, success weighted by path length (Anderson et al. 2018, "On Evaluation of Embodied
//! Navigation Agents"; as habitat-lab computes it): for a task,
//!
//! `SPL = S * l / max(p, l)`
//!
//! with `S` the task's outcome-aware success (1 or 0, [`crate::score`]), `l` the length of the
//! shortest path from the start through every checkpoint's region in order into the final region
//! in the world's true free space ([`crate::geodesic`]), and `p` the length of the path the robot
//! really travelled (the simulator's true trajectory). The tables average it over the tasks where
//! it is defined: not for a landmark that is not in the world (there is no place to reach; success
//! is a refusal), nor for a goal the robot's disc cannot reach in the true free space (logged as a
//! warning). A task that could not run has `S` = 0, so its SPL is 0 where `l` exists.

use vln_core::Pose2;
use vln_sim::World;

use crate::geodesic::{FreeSpace, CELL_M};
use crate::score::GoalRegion;
use crate::task::Task;

/// The path metrics of one task.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathMetrics {
    /// `p`: the length of the true trajectory, metres (none without a trajectory).
    pub path_length_m: Option<f64>,
    /// `l`: the shortest path to the goal in the true free space, metres (none when SPL is not
    /// defined: an absent landmark, or a goal the robot cannot reach).
    pub shortest_path_m: Option<f64>,
    /// SPL, when `l` (and, for a success, `p`) exists.
    pub spl: Option<f64>,
}

/// The length of a trajectory: the sum of the distances between consecutive positions, metres;
/// none for an empty one.
pub fn path_length_m(trajectory: &[Pose2]) -> Option<f64> {
    (!trajectory.is_empty())
        .then(|| trajectory.windows(2).map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m)).sum())
}

/// `S * l / max(p, l)`: 0 for a failure; 1 for a success that travelled no farther than the
/// shortest path (also when both are 0).
pub fn spl(success: bool, shortest_m: f64, path_m: f64) -> f64 {
    let longest = path_m.max(shortest_m);
    match (success, longest > 0.0) {
        (false, _) => 0.0,
        (true, false) => 1.0,
        (true, true) => shortest_m / longest,
    }
}

/// The regions a task's shortest path must reach in order: its checkpoints' (by step) and last its
/// final region; for a task without one (pure motion) the point goal itself, as habitat-lab's
/// PointNav measures it (its success disc is half the asked distance: a path to the disc's edge
/// would score a perfect run 0.5); none when one of them is a landmark that is not in the world.
pub fn stages(task: &Task, success_radius_m: f64) -> Option<Vec<GoalRegion>> {
    let mut checkpoints: Vec<_> = task.checkpoints.iter().collect();
    checkpoints.sort_by_key(|c| c.after_step);
    // The cell holding the point goal (a disc of one cell reaches the nearest cell centre).
    let point_radius_m = CELL_M.min(success_radius_m);
    let last =
        task.region.clone().unwrap_or(GoalRegion::Disc { centre: task.goal, radius_m: point_radius_m });
    let out: Vec<GoalRegion> =
        checkpoints.into_iter().map(|c| c.region.clone()).chain(std::iter::once(last)).collect();
    (!out.iter().any(|r| matches!(r, GoalRegion::Absent { .. }))).then_some(out)
}

/// The shortest path of `task` in `world` for a robot disc of `robot_radius_m` ([`stages`] from
/// the start, on [`CELL_M`] cells), metres; none when it is not defined (an absent landmark) or
/// the goal cannot be reached (logged as a warning).
pub fn shortest_path_m(
    world: &World,
    robot_radius_m: f64,
    task: &Task,
    success_radius_m: f64,
) -> Option<f64> {
    let stages = stages(task, success_radius_m)?;
    let refs: Vec<&GoalRegion> = stages.iter().collect();
    let space = FreeSpace::new(world, robot_radius_m, CELL_M);
    let path = space.shortest_path([task.start[0], task.start[1]], &refs);
    if path.is_none() {
        tracing::warn!(task = %task.id, "no path to the goal in the world's free space: the task is left out of SPL");
    }
    path.map(|p| p.length_m)
}

/// The path metrics of a task whose verdict is `success` and whose true trajectory is
/// `trajectory` (empty when it did not run).
pub fn path_metrics(
    world: &World,
    robot_radius_m: f64,
    task: &Task,
    success_radius_m: f64,
    success: bool,
    trajectory: &[Pose2],
) -> PathMetrics {
    let path_length_m = path_length_m(trajectory);
    let shortest_path_m = shortest_path_m(world, robot_radius_m, task, success_radius_m);
    let spl = match (shortest_path_m, path_length_m) {
        (Some(l), Some(p)) => Some(spl(success, l, p)),
        (Some(_), None) if !success => Some(0.0),
        _ => None,
    };
    PathMetrics { path_length_m, shortest_path_m, spl }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_weighs_success_by_the_shortest_over_the_longer_path() {
        assert_eq!(spl(false, 2.0, 2.0), 0.0);
        assert_eq!(spl(true, 2.0, 4.0), 0.5);
        assert_eq!(spl(true, 2.0, 1.5), 1.0, "shorter than the shortest path (it ended early in the region)");
        assert_eq!(spl(true, 0.0, 0.0), 1.0);
    }

    #[test]
    fn path_length_sums_the_steps() {
        assert_eq!(path_length_m(&[]), None);
        assert_eq!(path_length_m(&[Pose2::new(1.0, 1.0, 0.0)]), Some(0.0));
        let turn_then_go = [Pose2::new(0.0, 0.0, 0.0), Pose2::new(0.0, 0.0, 1.0), Pose2::new(3.0, 4.0, 1.0)];
        assert_eq!(path_length_m(&turn_then_go), Some(5.0));
    }
}
