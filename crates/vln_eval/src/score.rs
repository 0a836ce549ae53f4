//! How an episode is scored, the same for the in-process run and `--ros`: an episode succeeds
//! only when it says it succeeded *and* the robot really is where the instruction meant. Where
//! that is comes from the world by definitions a person would accept, written into the task file
//! by `tests/tasks/make_tasks.py` (goal regions around the objects' footprints), never from the
//! localizer's own constants:
//!
//! - `beside`: within `reach_m` of the object's footprint and beyond its edge in the direction of
//!   the side (left / right as seen from where the robot approaches, or its front);
//! - `near`: within `reach_m` of the object's footprint ("go to X");
//! - `between`: in the gap between two footprints: between their facing edges, and off the line
//!   joining their centres by at most the narrower object's half-width plus a margin;
//! - `disc`: within a radius of a point (pure motion: half the asked distance, so a robot that
//!   does not move fails).
//!
//! A multi-step task also checks where the robot was when each checked step of the plan finished
//! (`checkpoints`). The point goal (`goal`) gives the distance that the tables average.

use serde::{Deserialize, Serialize};
use vln_core::Pose2;

/// An object's footprint on the floor, world frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "shape", deny_unknown_fields)]
pub enum Footprint {
    /// A rectangle `size` (x, y along its own axes) at `centre`, turned by `yaw_deg`.
    Box {
        /// Centre, metres.
        centre: [f64; 2],
        /// Side lengths, metres.
        size: [f64; 2],
        /// Counter-clockwise from +x, degrees.
        #[serde(default)]
        yaw_deg: f64,
    },
    /// A disc.
    Cylinder {
        /// Centre, metres.
        centre: [f64; 2],
        /// Radius, metres.
        radius: f64,
    },
}

impl Footprint {
    /// The centre of the footprint.
    pub fn centre(&self) -> [f64; 2] {
        match *self {
            Footprint::Box { centre, .. } | Footprint::Cylinder { centre, .. } => centre,
        }
    }

    /// How far the footprint reaches from its centre along the unit direction `dir` (support
    /// function).
    pub fn support(&self, dir: [f64; 2]) -> f64 {
        match *self {
            Footprint::Cylinder { radius, .. } => radius,
            Footprint::Box { size, yaw_deg, .. } => {
                let (s, c) = yaw_deg.to_radians().sin_cos();
                let along_x = dir[0] * c + dir[1] * s;
                let along_y = -dir[0] * s + dir[1] * c;
                size[0] / 2.0 * along_x.abs() + size[1] / 2.0 * along_y.abs()
            }
        }
    }

    /// Distance from `p` to the footprint (0 inside), metres: the simulator's collision geometry.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let footprint = match *self {
            Footprint::Box { centre, size, yaw_deg } => {
                vln_sim::Footprint::rect(centre, size, yaw_deg.to_radians())
            }
            Footprint::Cylinder { centre, radius } => vln_sim::Footprint::Circle { centre, radius },
        };
        footprint.signed_distance_m(p).max(0.0)
    }
}

/// Where the robot must be, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
pub enum GoalRegion {
    /// Within `radius_m` of `centre`.
    Disc {
        /// Centre, metres.
        centre: [f64; 2],
        /// Radius, metres.
        radius_m: f64,
    },
    /// Beside an object: within `reach_m` of its footprint and beyond its edge along `dir` (a unit
    /// vector: the side's direction as seen from the approach).
    Beside {
        /// The object's label (for the reports).
        object: String,
        /// Its footprint.
        footprint: Footprint,
        /// Unit direction of the side, world frame.
        dir: [f64; 2],
        /// How far from the footprint still counts as beside it, metres.
        reach_m: f64,
    },
    /// Near an object: within `reach_m` of its footprint, on any side.
    Near {
        /// The object's label (for the reports).
        object: String,
        /// Its footprint.
        footprint: Footprint,
        /// How far from the footprint still counts as at it, metres.
        reach_m: f64,
    },
    /// In the gap between two objects.
    Between {
        /// The two labels (for the reports).
        objects: [String; 2],
        /// Their footprints.
        footprints: [Footprint; 2],
        /// How far beyond the narrower object's half-width (across the line joining the centres)
        /// still counts as between them, metres.
        margin_m: f64,
    },
    /// The landmark is not in the world: the right end is a refusal (the episode fails with
    /// "not found"), and no place counts as reached.
    Absent {
        /// The landmark asked for (for the reports).
        object: String,
    },
}

impl GoalRegion {
    /// Whether the world point `p` lies in the region.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        match self {
            GoalRegion::Disc { centre, radius_m } => (p[0] - centre[0]).hypot(p[1] - centre[1]) <= *radius_m,
            GoalRegion::Beside { footprint, dir, reach_m, .. } => {
                let c = footprint.centre();
                let along = (p[0] - c[0]) * dir[0] + (p[1] - c[1]) * dir[1];
                along >= footprint.support(*dir) && footprint.distance(p) <= *reach_m
            }
            GoalRegion::Near { footprint, reach_m, .. } => footprint.distance(p) <= *reach_m,
            GoalRegion::Between { footprints: [a, b], margin_m, .. } => {
                let (ca, cb) = (a.centre(), b.centre());
                let (dx, dy) = (cb[0] - ca[0], cb[1] - ca[1]);
                let length = dx.hypot(dy);
                if length <= f64::EPSILON {
                    return false;
                }
                let d = [dx / length, dy / length];
                let n = [-d[1], d[0]];
                let (px, py) = (p[0] - ca[0], p[1] - ca[1]);
                let along = px * d[0] + py * d[1];
                let across = px * n[0] + py * n[1];
                // between the facing edges, and not farther aside than the narrower one reaches
                let from = a.support(d);
                let to = length - b.support([-d[0], -d[1]]);
                let half_width = a.support(n).min(b.support(n)) + margin_m;
                along >= from && along <= to && across.abs() <= half_width
            }
            GoalRegion::Absent { .. } => false,
        }
    }

    /// The labels of the objects the region is about (none for an absent landmark).
    pub fn objects(&self) -> Vec<&str> {
        match self {
            GoalRegion::Disc { .. } | GoalRegion::Absent { .. } => Vec::new(),
            GoalRegion::Beside { object, .. } | GoalRegion::Near { object, .. } => vec![object.as_str()],
            GoalRegion::Between { objects, .. } => objects.iter().map(String::as_str).collect(),
        }
    }
}

/// A step of the plan whose end is checked: where the robot must be when step `after_step`
/// (0-based index of the expected plan) finishes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    /// The step of the plan.
    pub after_step: usize,
    /// Where the robot must be then.
    pub region: GoalRegion,
}

/// What the episode left for scoring.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeEnd<'a> {
    /// The episode's own outcome: `succeeded`, `failed`, `parse_failed`, `step_limit`, ...
    pub outcome: &'a str,
    /// The true pose where the robot ended, world frame.
    pub final_pose: Pose2,
    /// The true pose when each step of the plan finished: (step index, pose).
    pub arrivals: &'a [(usize, Pose2)],
    /// Why it ended (the executor's reason).
    pub reason: &'a str,
}

/// The verdict on an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// The episode said it succeeded, and every checkpoint and the final region (or the success
    /// radius around the point goal, for tasks without a region) hold.
    pub success: bool,
    /// Succeeded and ended within 0.5 m of the point goal.
    pub success_0_5m: bool,
    /// Succeeded and ended within 0.1 m of the point goal.
    pub success_0_1m: bool,
    /// Distance from the true final position to the point goal, metres.
    pub dist_to_goal_m: f64,
    /// Whether the final position is in the goal region (or within the success radius).
    pub in_region: bool,
    /// Per checkpoint: whether the robot was in its region when its step finished (false when
    /// the step never finished).
    pub checkpoints: Vec<bool>,
}

/// Whether an episode that said it succeeded ended at the wrong object: outside its region and
/// nearer to the footprint of an object that is not one of the region's than to any that is; or,
/// for a landmark that is not in the world, whether it went anywhere at all.
pub fn wrong_object(
    region: Option<&GoalRegion>,
    world: &vln_sim::World,
    outcome: &str,
    in_region: bool,
    p: [f64; 2],
) -> bool {
    let Some(region) = region else { return false };
    if outcome != "succeeded" || in_region {
        return false;
    }
    if matches!(region, GoalRegion::Absent { .. }) {
        return true;
    }
    let targets = region.objects();
    if targets.is_empty() {
        return false;
    }
    let distance = |o: &&vln_sim::Object| vln_sim::object_footprint(o).signed_distance_m(p);
    world
        .objects
        .iter()
        .min_by(|a, b| distance(a).total_cmp(&distance(b)))
        .is_some_and(|o| !targets.contains(&o.label.as_str()))
}

/// Scores an episode against a task's point goal, final region (`None`: a disc of
/// `success_radius_m` around the goal) and checkpoints.
pub fn score(
    goal: [f64; 2],
    region: Option<&GoalRegion>,
    success_radius_m: f64,
    checkpoints: &[Checkpoint],
    end: &EpisodeEnd<'_>,
) -> Score {
    let p = [end.final_pose.x_m, end.final_pose.y_m];
    let dist_to_goal_m = (p[0] - goal[0]).hypot(p[1] - goal[1]);
    let in_region = match region {
        Some(r) => r.contains(p),
        None => dist_to_goal_m <= success_radius_m,
    };
    let checks: Vec<bool> = checkpoints
        .iter()
        .map(|c| {
            end.arrivals
                .iter()
                .find(|(step, _)| *step == c.after_step)
                .is_some_and(|(_, pose)| c.region.contains([pose.x_m, pose.y_m]))
        })
        .collect();
    let said_so = end.outcome == "succeeded";
    if let Some(GoalRegion::Absent { .. }) = region {
        // The one right answer is to say the landmark is not there.
        let refused = end.outcome == "failed" && end.reason.contains("not found");
        return Score {
            success: refused,
            success_0_5m: refused,
            success_0_1m: refused,
            dist_to_goal_m,
            in_region: refused,
            checkpoints: checks,
        };
    }
    Score {
        success: said_so && in_region && checks.iter().all(|&c| c),
        success_0_5m: said_so && dist_to_goal_m <= 0.5,
        success_0_1m: said_so && dist_to_goal_m <= 0.1,
        dist_to_goal_m,
        in_region,
        checkpoints: checks,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chair() -> Footprint {
        Footprint::Box { centre: [5.0, 3.0], size: [0.5, 0.4], yaw_deg: 90.0 }
    }

    #[test]
    fn footprints_measure_distance_and_reach() {
        let f = chair();
        // turned 90 deg: 0.4 m along x, 0.5 m along y
        assert!((f.support([1.0, 0.0]) - 0.2).abs() < 1e-9);
        assert!((f.support([0.0, 1.0]) - 0.25).abs() < 1e-9);
        assert_eq!(f.distance([5.0, 3.0]), 0.0);
        assert!((f.distance([5.7, 3.0]) - 0.5).abs() < 1e-9);
        assert!((f.distance([5.5, 3.55]) - 0.3f64.hypot(0.3)).abs() < 1e-9);
        let disc = Footprint::Cylinder { centre: [0.0, 0.0], radius: 0.3 };
        assert!((disc.distance([1.0, 0.0]) - 0.7).abs() < 1e-12);
        assert_eq!(disc.support([0.6, 0.8]), 0.3);
    }

    #[test]
    fn beside_means_past_the_edge_and_near_the_footprint() {
        // approached from the west: its left is +y
        let left =
            GoalRegion::Beside { object: "chair".into(), footprint: chair(), dir: [0.0, 1.0], reach_m: 1.0 };
        assert!(left.contains([5.0, 3.8]));
        assert!(!left.contains([5.0, 4.4]), "1.15 m from the footprint");
        assert!(!left.contains([4.3, 3.0]), "in front of it, not beside");
        assert!(!left.contains([5.0, 2.2]), "on the other side");
        assert!(left.contains([5.6, 3.5]), "beside, towards the back corner");
    }

    #[test]
    fn near_is_any_side_within_reach() {
        let r = GoalRegion::Near { object: "chair".into(), footprint: chair(), reach_m: 1.0 };
        assert!(r.contains([4.1, 3.0]) && r.contains([5.0, 4.2]) && r.contains([5.0, 3.0]));
        assert!(!r.contains([3.7, 3.0]), "1.1 m from its front edge");
    }

    #[test]
    fn between_is_the_gap_the_two_span() {
        let a = Footprint::Box { centre: [0.0, 0.0], size: [1.0, 1.0], yaw_deg: 0.0 };
        let b = Footprint::Cylinder { centre: [3.0, 0.0], radius: 0.25 };
        let r = GoalRegion::Between {
            objects: ["box".into(), "chair".into()],
            footprints: [a, b],
            margin_m: 0.2,
        };
        assert!(r.contains([1.5, 0.0]));
        assert!(r.contains([0.6, 0.4]));
        assert!(!r.contains([0.4, 0.0]), "inside the box");
        assert!(!r.contains([2.9, 0.0]), "inside the chair");
        assert!(!r.contains([1.5, 0.5]), "farther aside than the chair's 0.25 m and the margin");
        assert!(!r.contains([-1.0, 0.0]), "behind the box");
    }

    #[test]
    fn success_needs_the_episode_to_say_so_and_the_robot_to_be_there() {
        let goal = [2.0, 0.0];
        let there = EpisodeEnd {
            outcome: "succeeded",
            final_pose: Pose2::new(1.95, 0.0, 0.0),
            arrivals: &[],
            reason: "",
        };
        let s = score(goal, None, 0.25, &[], &there);
        assert!(s.success && s.success_0_5m && s.success_0_1m && s.in_region);
        let refused = EpisodeEnd { outcome: "parse_failed", ..there.clone() };
        let s = score(goal, None, 0.25, &[], &refused);
        assert!(!s.success && !s.success_0_5m && s.in_region, "a refusal never succeeds");
        let short = EpisodeEnd { final_pose: Pose2::new(1.6, 0.0, 0.0), ..there.clone() };
        let s = score(goal, None, 0.25, &[], &short);
        assert!(!s.success && s.success_0_5m && !s.success_0_1m);
        assert!((s.dist_to_goal_m - 0.4).abs() < 1e-9);
    }

    #[test]
    fn every_checkpoint_must_hold() {
        let first =
            Checkpoint { after_step: 0, region: GoalRegion::Disc { centre: [1.0, 0.0], radius_m: 0.3 } };
        let arrivals = [(0, Pose2::new(1.1, 0.0, 0.0)), (1, Pose2::new(2.0, 0.0, 0.0))];
        let end = EpisodeEnd {
            outcome: "succeeded",
            final_pose: Pose2::new(2.0, 0.0, 0.0),
            arrivals: &arrivals,
            reason: "",
        };
        let s = score([2.0, 0.0], None, 0.5, std::slice::from_ref(&first), &end);
        assert!(s.success);
        assert_eq!(s.checkpoints, vec![true]);
        let wrong = [(0, Pose2::new(0.2, 0.0, 0.0)), (1, Pose2::new(2.0, 0.0, 0.0))];
        let s = score(
            [2.0, 0.0],
            None,
            0.5,
            std::slice::from_ref(&first),
            &EpisodeEnd { arrivals: &wrong, ..end.clone() },
        );
        assert!(!s.success && s.in_region);
        let s = score([2.0, 0.0], None, 0.5, &[first], &EpisodeEnd { arrivals: &[], ..end });
        assert!(!s.success, "a step that never finished fails its checkpoint");
    }

    #[test]
    fn an_absent_landmark_is_found_only_by_refusing() {
        let absent = GoalRegion::Absent { object: "piano".into() };
        let end = |outcome, reason| EpisodeEnd {
            outcome,
            final_pose: Pose2::new(1.0, 0.0, 0.0),
            arrivals: &[],
            reason,
        };
        let s = score(
            [0.0, 0.0],
            Some(&absent),
            1.0,
            &[],
            &end("failed", "landmark 'piano' not found on the map"),
        );
        assert!(s.success && s.in_region);
        // Going somewhere, or failing for another reason, is not a refusal.
        assert!(!score([0.0, 0.0], Some(&absent), 1.0, &[], &end("succeeded", "all 1 steps done")).success);
        assert!(!score([0.0, 0.0], Some(&absent), 1.0, &[], &end("failed", "goal is unreachable")).success);
        assert!(!score([0.0, 0.0], Some(&absent), 1.0, &[], &end("step_limit", "not found")).success);
        assert!(absent.objects().is_empty() && !absent.contains([0.0, 0.0]));
    }
}
