//! Spatial goals of the macro-actions: pure motions by geometry from a pose, landmark relations
//! from the chosen cluster(s) as seen from a viewpoint, then moved out of obstacles.

use serde::{Deserialize, Serialize};
use vln_core::{wrap_angle, OccupancyGrid, PolarGoal, Pose2};

use crate::cluster::Cluster;
use crate::config::GoalConfig;
use crate::snap::{snap_to_free, Snap, SnapParams};
use crate::LocalizerError;
use vln_parser::MacroAction;

/// A waypoint in the odometry frame, with a heading for in-place rotations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpatialGoal {
    /// Where the robot should be, odometry frame, metres.
    pub target_in_odom: [f64; 2],
    /// For turns and `face`: the heading to reach, radians in the odometry frame; the robot
    /// rotates in place and does not drive.
    pub heading_rad: Option<f64>,
    /// Whether the target was moved out of an obstacle.
    pub snap: Snap,
}

impl SpatialGoal {
    /// A position goal, as given.
    pub fn position(target_in_odom: [f64; 2]) -> Self {
        Self { target_in_odom, heading_rad: None, snap: Snap::Kept }
    }

    /// A rotate-in-place goal at a position.
    pub fn heading(position_in_odom: [f64; 2], heading_rad: f64) -> Self {
        Self {
            target_in_odom: position_in_odom,
            heading_rad: Some(wrap_angle(heading_rad)),
            snap: Snap::Kept,
        }
    }

    /// The goal re-expressed from `pose` as the controller wants it. For position goals, the
    /// egocentric polar point (phi > 0 to the left). For heading goals, rho is the distance to the
    /// rotation's position (about 0) and phi the signed rotation still to do (> 0 = turn left), so
    /// a point-goal policy sees "turn by phi" rather than a meaningless bearing of a point under it.
    pub fn polar_from(&self, pose: Pose2) -> PolarGoal {
        match self.heading_rad {
            Some(h) => PolarGoal {
                rho_m: (self.target_in_odom[0] - pose.x_m).hypot(self.target_in_odom[1] - pose.y_m),
                phi_rad: wrap_angle(h - pose.yaw_rad),
            },
            None => pose.polar_to(self.target_in_odom),
        }
    }
}

/// The goal of a pure motion fixed at the pose where its step starts; `None` for landmark actions.
pub fn pure_motion_goal(action: &MacroAction, start: Pose2) -> Result<Option<SpatialGoal>, LocalizerError> {
    let finite = |what: &str, v: f64| {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(LocalizerError::InvalidAction(format!("{what} must be finite, got {v}")))
        }
    };
    let position = [start.x_m, start.y_m];
    Ok(match action {
        MacroAction::MoveForward { dist } => Some(SpatialGoal {
            target_in_odom: start.point_from_base([finite("move_forward dist", *dist)?, 0.0]),
            heading_rad: None,
            snap: Snap::Kept,
        }),
        MacroAction::TurnLeft { angle } => Some(SpatialGoal::heading(
            position,
            start.yaw_rad + finite("turn_left angle", *angle)?.to_radians(),
        )),
        MacroAction::TurnRight { angle } => Some(SpatialGoal::heading(
            position,
            start.yaw_rad - finite("turn_right angle", *angle)?.to_radians(),
        )),
        _ => None,
    })
}

/// The unit vector from the viewpoint to the landmark's centre (the robot's heading if it stands
/// on the centre).
fn towards(viewpoint: Pose2, c: [f64; 2]) -> [f64; 2] {
    let (dx, dy) = (c[0] - viewpoint.x_m, c[1] - viewpoint.y_m);
    let n = dx.hypot(dy);
    if n < 1e-6 {
        [viewpoint.yaw_rad.cos(), viewpoint.yaw_rad.sin()]
    } else {
        [dx / n, dy / n]
    }
}

fn along(c: [f64; 2], dir: [f64; 2], dist: f64) -> [f64; 2] {
    [c[0] + dir[0] * dist, c[1] + dir[1] * dist]
}

/// The unsnapped target of a single-landmark relation, seen from `viewpoint`.
pub fn relation_target(
    action: &MacroAction,
    viewpoint: Pose2,
    landmark: &Cluster,
    config: &GoalConfig,
) -> Result<SpatialGoal, LocalizerError> {
    let c = landmark.centre_in_odom;
    let u = towards(viewpoint, c);
    let back = [-u[0], -u[1]];
    // Left of the landmark as the robot sees it: the robot's left when it faces the landmark.
    let left = [-u[1], u[0]];
    let right = [u[1], -u[0]];
    let position = |p: [f64; 2]| SpatialGoal { target_in_odom: p, heading_rad: None, snap: Snap::Kept };
    Ok(match action {
        MacroAction::MoveTo { .. } => {
            position(along(c, back, landmark.extent_along(back) + config.move_to_standoff_m))
        }
        MacroAction::MoveToFront { .. } => {
            position(along(c, back, landmark.extent_along(back) + config.front_distance_m))
        }
        MacroAction::MoveToBack { .. } => {
            position(along(c, u, landmark.extent_along(u) + config.back_distance_m))
        }
        MacroAction::MoveToLeft { .. } => {
            position(along(c, left, landmark.extent_along(left) + config.side_clearance_m))
        }
        MacroAction::MoveToRight { .. } => {
            position(along(c, right, landmark.extent_along(right) + config.side_clearance_m))
        }
        MacroAction::Face { .. } => SpatialGoal::heading([viewpoint.x_m, viewpoint.y_m], u[1].atan2(u[0])),
        other => {
            return Err(LocalizerError::InvalidAction(format!(
                "{} is not a single-landmark relation",
                other.name()
            )))
        }
    })
}

/// The two closest clusters of two landmarks (indices into `a` and `b`), `None` if there is no
/// pair. With `distinct` (both landmarks are the same label, "between the chairs") a cluster is
/// not paired with itself.
pub fn closest_pair(a: &[Cluster], b: &[Cluster], distinct: bool) -> Option<(usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (i, ca) in a.iter().enumerate() {
        for (j, cb) in b.iter().enumerate() {
            if distinct && i == j {
                continue;
            }
            let d = (ca.centre_in_odom[0] - cb.centre_in_odom[0])
                .hypot(ca.centre_in_odom[1] - cb.centre_in_odom[1]);
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, i, j));
            }
        }
    }
    best.map(|(_, i, j)| (i, j))
}

/// The midpoint of two clusters' centres.
pub fn between_target(a: &Cluster, b: &Cluster) -> SpatialGoal {
    let (p, q) = (a.centre_in_odom, b.centre_in_odom);
    SpatialGoal {
        target_in_odom: [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])],
        heading_rad: None,
        snap: Snap::Kept,
    }
}

/// Moves a position goal out of obstacles (heading goals stay where the robot is).
pub fn snap_goal(
    goal: SpatialGoal,
    occupancy: &OccupancyGrid,
    config: &GoalConfig,
) -> Result<SpatialGoal, LocalizerError> {
    if goal.heading_rad.is_some() {
        return Ok(goal);
    }
    let res = occupancy.frame.resolution_m;
    let params = SnapParams {
        clearance_cells: (config.obstacle_clearance_m / res).ceil() as i32,
        max_radius_cells: (config.free_search_radius_m / res).ceil() as i32,
        snap_unknown: config.snap_unknown,
    };
    let cell = occupancy.frame.cell_of(goal.target_in_odom);
    let (moved, snap) = snap_to_free(occupancy, cell, params)?;
    if snap == Snap::Kept {
        return Ok(goal);
    }
    Ok(SpatialGoal { target_in_odom: occupancy.frame.cell_centre_in_odom(moved), heading_rad: None, snap })
}
