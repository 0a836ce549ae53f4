//! REP-105's `map -> odom` for the nodes that act on the robot's pose (localizer, controller,
//! bridge). The mapper publishes `map -> odom` on `/tf` when it corrects the pose
//! (`pose_correction.enabled`); a consumer composes the newest one with each odometry reading,
//! as AMCL's clients do, and works in `map`. Until a `map -> odom` transform arrives (correction
//! off: none ever does) the pose is odometry's and the frame is `odom`, exactly as without it.

use vln_core::Pose2;
use vln_msgs::tf2_msgs;

/// The robot's pose in the frame the map lives in.
#[derive(Debug, Clone)]
pub struct MapPose {
    map_frame: String,
    odom_frame: String,
    map_from_odom: Option<Pose2>,
    odom_from_base: Option<Pose2>,
}

/// A tf frame id without its leading slash (tf2 ignores it; ROS 1 tools still write it).
pub(crate) fn frame_name(name: &str) -> &str {
    name.trim_start_matches('/')
}

impl MapPose {
    /// Poses in `odom_frame` until a `map_frame -> odom_frame` transform arrives.
    pub fn new(map_frame: &str, odom_frame: &str) -> Self {
        Self {
            map_frame: frame_name(map_frame).to_owned(),
            odom_frame: frame_name(odom_frame).to_owned(),
            map_from_odom: None,
            odom_from_base: None,
        }
    }

    /// Takes the newest `map -> odom` out of a `/tf` message; `Ok(false)` when it holds none
    /// (the odometry's own `odom -> base_footprint`), an error (and nothing changed) when the
    /// transform is not finite.
    pub fn on_tf(&mut self, msg: &tf2_msgs::TFMessage) -> Result<bool, String> {
        let Some(t) = msg.transforms.iter().rev().find(|t| {
            frame_name(&t.header.frame_id) == self.map_frame
                && frame_name(&t.child_frame_id) == self.odom_frame
        }) else {
            return Ok(false);
        };
        let tr = &t.transform.translation;
        let yaw = vln_ros::convert::yaw_from_quaternion(&t.transform.rotation);
        let map_from_odom = Pose2::new(tr.x, tr.y, yaw);
        if !(map_from_odom.x_m.is_finite() && map_from_odom.y_m.is_finite() && yaw.is_finite()) {
            return Err(format!("{} -> {} is not finite", self.map_frame, self.odom_frame));
        }
        self.map_from_odom = Some(map_from_odom);
        Ok(true)
    }

    /// Takes an odometry pose and returns the pose in [`MapPose::frame`].
    pub fn on_odometry(&mut self, odom_from_base: Pose2) -> Pose2 {
        self.odom_from_base = Some(odom_from_base);
        self.map_from_odom().compose(odom_from_base)
    }

    /// The newest pose in [`MapPose::frame`], once odometry has arrived.
    pub fn pose(&self) -> Option<Pose2> {
        self.odom_from_base.map(|p| self.map_from_odom().compose(p))
    }

    /// `map -> odom`: identity until the first transform.
    pub fn map_from_odom(&self) -> Pose2 {
        self.map_from_odom.unwrap_or_default()
    }

    /// Whether a `map -> odom` has arrived (poses are in `map`).
    pub fn in_map(&self) -> bool {
        self.map_from_odom.is_some()
    }

    /// The frame poses are given in: `map` once `map -> odom` is known, `odom` before.
    pub fn frame(&self) -> &str {
        if self.in_map() {
            &self.map_frame
        } else {
            &self.odom_frame
        }
    }

    /// A point given in `frame_id` in [`MapPose::frame`], when it is one of the two frames.
    pub fn point_in_frame(&self, frame_id: &str, point: [f64; 2]) -> Option<[f64; 2]> {
        let frame_id = frame_name(frame_id);
        if frame_id == self.frame() {
            Some(point)
        } else if frame_id == self.odom_frame {
            Some(self.map_from_odom().point_from_base(point))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use vln_msgs::geometry_msgs;

    fn tf(parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> tf2_msgs::TFMessage {
        let mut t = geometry_msgs::TransformStamped::default();
        t.header.frame_id = parent.into();
        t.child_frame_id = child.into();
        t.transform.translation.x = x;
        t.transform.translation.y = y;
        t.transform.rotation = vln_ros::convert::quaternion_from_yaw(yaw);
        tf2_msgs::TFMessage { transforms: vec![t] }
    }

    #[test]
    fn without_map_to_odom_the_pose_is_odometry_in_odom() {
        let mut p = MapPose::new("map", "odom");
        assert!(!p.on_tf(&tf("odom", "base_footprint", 1.0, 0.0, 0.0)).unwrap());
        let odom = Pose2::new(1.0, 2.0, 0.5);
        assert_eq!(p.on_odometry(odom), odom);
        assert_eq!(p.frame(), "odom");
        assert_eq!(p.point_in_frame("odom", [3.0, 4.0]), Some([3.0, 4.0]));
        assert_eq!(p.point_in_frame("map", [3.0, 4.0]), None, "no map frame yet");
    }

    #[test]
    fn map_to_odom_is_composed_with_each_odometry_pose() {
        let mut p = MapPose::new("/map", "odom");
        assert!(p.pose().is_none());
        assert!(p.on_tf(&tf("map", "/odom", 0.5, -0.25, std::f64::consts::FRAC_PI_2)).unwrap());
        assert_eq!(p.frame(), "map");
        let pose = p.on_odometry(Pose2::new(1.0, 0.0, 0.0));
        assert!((pose.x_m - 0.5).abs() < 1e-12 && (pose.y_m - 0.75).abs() < 1e-12, "{pose:?}");
        assert!((pose.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // A goal still given in odom is carried into map; one in map is kept.
        let q = p.point_in_frame("odom", [1.0, 0.0]).unwrap();
        assert!((q[0] - 0.5).abs() < 1e-12 && (q[1] - 0.75).abs() < 1e-12, "{q:?}");
        assert_eq!(p.point_in_frame("map", [1.0, 0.0]), Some([1.0, 0.0]));
        assert_eq!(p.point_in_frame("base_footprint", [1.0, 0.0]), None);
        // A new correction moves the pose without new odometry.
        p.on_tf(&tf("map", "odom", 0.0, 0.0, 0.0)).unwrap();
        assert_eq!(p.pose(), Some(Pose2::new(1.0, 0.0, 0.0)));
    }

    #[test]
    fn a_transform_that_is_not_finite_is_refused_and_changes_nothing() {
        let mut p = MapPose::new("map", "odom");
        p.on_tf(&tf("map", "odom", 0.1, 0.0, 0.0)).unwrap();
        let err = p.on_tf(&tf("map", "odom", f64::NAN, 0.0, 0.0)).unwrap_err();
        assert!(err.contains("map -> odom"), "{err}");
        assert_eq!(p.map_from_odom(), Pose2::new(0.1, 0.0, 0.0));
    }
}
