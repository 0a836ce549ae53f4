//! Planar robot poses in the odometry / world frame (ROS convention: x forward, y left, yaw
//! counter-clockwise from +x) and egocentric polar goals.

use nalgebra::{Isometry2, Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::wrap_angle;

/// A planar pose: position in metres and heading in radians, in the odometry (or world) frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// Position along the frame's x axis (forward at the start), metres.
    pub x_m: f64,
    /// Position along the frame's y axis (left at the start), metres.
    pub y_m: f64,
    /// Heading, counter-clockwise from +x, radians.
    pub yaw_rad: f64,
}

impl Pose2 {
    /// A pose from its parts; the heading is wrapped to (-pi, pi].
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad: wrap_angle(yaw_rad) }
    }

    /// The pose as an isometry `frame_from_base`.
    pub fn to_isometry(self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x_m, self.y_m), self.yaw_rad)
    }

    /// The pose of an isometry `frame_from_base`.
    pub fn from_isometry(iso: &Isometry2<f64>) -> Self {
        Self::new(iso.translation.x, iso.translation.y, iso.rotation.angle())
    }

    /// `self * other`: the pose `other`, given relative to `self`, expressed in `self`'s frame.
    pub fn compose(self, other: Pose2) -> Pose2 {
        Self::from_isometry(&(self.to_isometry() * other.to_isometry()))
    }

    /// The inverse pose (`base_from_frame`).
    pub fn inverse(self) -> Pose2 {
        Self::from_isometry(&self.to_isometry().inverse())
    }

    /// A point given in the robot's base frame, expressed in this pose's frame.
    pub fn point_from_base(self, point_in_base: [f64; 2]) -> [f64; 2] {
        let p = self.to_isometry() * Point2::new(point_in_base[0], point_in_base[1]);
        [p.x, p.y]
    }

    /// A point given in this pose's frame, expressed in the robot's base frame.
    pub fn point_in_base(self, point_in_frame: [f64; 2]) -> [f64; 2] {
        let p =
            self.to_isometry().inverse_transform_point(&Point2::new(point_in_frame[0], point_in_frame[1]));
        [p.x, p.y]
    }

    /// The egocentric polar goal of a point in this pose's frame, as the point-goal policy expects it.
    pub fn polar_to(self, target_in_frame: [f64; 2]) -> PolarGoal {
        let [x, y] = self.point_in_base(target_in_frame);
        PolarGoal { rho_m: x.hypot(y), phi_rad: y.atan2(x) }
    }

    /// Euclidean distance between the positions of two poses, metres.
    pub fn distance_to(self, other: Pose2) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }
}

/// An egocentric point goal: distance and bearing from the robot.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PolarGoal {
    /// Distance to the goal, metres.
    pub rho_m: f64,
    /// Bearing of the goal, radians, in (-pi, pi]; positive means the goal is to the LEFT.
    pub phi_rad: f64,
}

impl PolarGoal {
    /// The goal as a point in the robot's base frame (x forward, y left).
    pub fn point_in_base(self) -> [f64; 2] {
        [self.rho_m * self.phi_rad.cos(), self.rho_m * self.phi_rad.sin()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn goal_to_the_left_has_positive_phi() {
        let robot = Pose2::new(0.0, 0.0, 0.0);
        let goal = robot.polar_to([0.0, 2.0]);
        assert!((goal.rho_m - 2.0).abs() < 1e-12);
        assert!((goal.phi_rad - FRAC_PI_2).abs() < 1e-12);
        let right = robot.polar_to([0.0, -2.0]);
        assert!((right.phi_rad + FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn polar_goal_respects_robot_heading() {
        // Facing +y, a point at +x is to the robot's right.
        let robot = Pose2::new(1.0, 1.0, FRAC_PI_2);
        let goal = robot.polar_to([2.0, 1.0]);
        assert!((goal.rho_m - 1.0).abs() < 1e-12);
        assert!((goal.phi_rad + FRAC_PI_2).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn compose_with_inverse_is_identity(x in -50.0..50.0f64, y in -50.0..50.0f64, yaw in -10.0..10.0f64) {
            let p = Pose2::new(x, y, yaw);
            let id = p.compose(p.inverse());
            prop_assert!(id.x_m.abs() < 1e-9 && id.y_m.abs() < 1e-9 && id.yaw_rad.abs() < 1e-9);
        }

        #[test]
        fn polar_goal_round_trips(x in -20.0..20.0f64, y in -20.0..20.0f64, yaw in -4.0..4.0f64,
                                  tx in -20.0..20.0f64, ty in -20.0..20.0f64) {
            let robot = Pose2::new(x, y, yaw);
            let goal = robot.polar_to([tx, ty]);
            let back = robot.point_from_base(goal.point_in_base());
            prop_assert!((back[0] - tx).abs() < 1e-9 && (back[1] - ty).abs() < 1e-9);
            prop_assert!(goal.phi_rad > -std::f64::consts::PI - 1e-12 && goal.phi_rad <= std::f64::consts::PI + 1e-12);
        }
    }
}
