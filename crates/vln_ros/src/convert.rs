//! Conversions between ROS messages and core types.

use vln_core::{Intrinsics, Pose2, Stamp};
use vln_msgs::{geometry_msgs, nav_msgs, sensor_msgs};

use crate::RosError;

/// A ROS time as a core stamp.
pub fn stamp_from_time(time: rosrust::Time) -> Stamp {
    Stamp::from_sec_nsec(i64::from(time.sec), i64::from(time.nsec))
}

/// A header's stamp, when it was set: a publisher that fills none leaves it at zero.
pub fn stamp_if_set(time: rosrust::Time) -> Option<Stamp> {
    Some(stamp_from_time(time)).filter(|s| *s > Stamp::default())
}

/// A core stamp as a ROS time (clamped at zero: ROS 1 times are unsigned).
pub fn time_from_stamp(stamp: Stamp) -> rosrust::Time {
    rosrust::Time::from_nanos(stamp.nanos.max(0))
}

/// Heading (yaw) of a quaternion, radians.
pub fn yaw_from_quaternion(q: &geometry_msgs::Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// A quaternion for a heading about +z.
pub fn quaternion_from_yaw(yaw_rad: f64) -> geometry_msgs::Quaternion {
    let half = yaw_rad / 2.0;
    geometry_msgs::Quaternion { x: 0.0, y: 0.0, z: half.sin(), w: half.cos() }
}

/// The planar pose of an odometry message (`odom_from_base`) and its stamp.
pub fn pose_from_odometry(odom: &nav_msgs::Odometry) -> Result<(Stamp, Pose2), RosError> {
    let p = &odom.pose.pose;
    let values =
        [p.position.x, p.position.y, p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w];
    if values.iter().any(|v| !v.is_finite()) {
        return Err(RosError::BadMessage { kind: "nav_msgs/Odometry", reason: "non-finite pose".into() });
    }
    let norm = values[2..].iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(RosError::BadMessage {
            kind: "nav_msgs/Odometry",
            reason: format!("orientation quaternion has norm {norm:.4}, not 1"),
        });
    }
    let pose = Pose2::new(p.position.x, p.position.y, yaw_from_quaternion(&p.orientation));
    Ok((stamp_from_time(odom.header.stamp), pose))
}

/// Pinhole intrinsics from a CameraInfo's K matrix.
pub fn intrinsics_from_camera_info(info: &sensor_msgs::CameraInfo) -> Result<Intrinsics, RosError> {
    let k = &info.K;
    let intrinsics =
        Intrinsics { width: info.width, height: info.height, fx: k[0], fy: k[4], cx: k[2], cy: k[5] };
    intrinsics
        .validate()
        .map_err(|e| RosError::BadMessage { kind: "sensor_msgs/CameraInfo", reason: e.to_string() })?;
    Ok(intrinsics)
}

/// A CameraInfo message for pinhole intrinsics without distortion (as the aligned D435 streams).
pub fn camera_info_from_intrinsics(k: &Intrinsics, frame_id: &str, stamp: Stamp) -> sensor_msgs::CameraInfo {
    let mut info = sensor_msgs::CameraInfo::default();
    info.header.frame_id = frame_id.into();
    info.header.stamp = time_from_stamp(stamp);
    info.width = k.width;
    info.height = k.height;
    info.distortion_model = "plumb_bob".into();
    info.D = vec![0.0; 5];
    info.K = [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0];
    info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    info.P = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0];
    info
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_round_trips_through_quaternions() {
        for yaw in [-3.0, -1.0, 0.0, 0.5, 3.1] {
            let q = quaternion_from_yaw(yaw);
            assert!((yaw_from_quaternion(&q) - yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn odometry_with_a_broken_quaternion_is_refused() {
        let mut odom = nav_msgs::Odometry::default();
        assert!(pose_from_odometry(&odom).is_err(), "all-zero quaternion must be refused");
        odom.pose.pose.orientation = quaternion_from_yaw(0.7);
        odom.pose.pose.position.x = 1.5;
        let (_, pose) = pose_from_odometry(&odom).unwrap();
        assert!((pose.yaw_rad - 0.7).abs() < 1e-12 && (pose.x_m - 1.5).abs() < 1e-12);
        odom.pose.pose.position.y = f64::NAN;
        assert!(pose_from_odometry(&odom).is_err());
    }

    #[test]
    fn camera_info_round_trips() {
        let k = Intrinsics::D435_640X480;
        let info = camera_info_from_intrinsics(&k, "camera_color_optical_frame", Stamp::from_secs_f64(3.0));
        assert_eq!(intrinsics_from_camera_info(&info).unwrap(), k);
        let mut bad = info.clone();
        bad.K[0] = 0.0;
        assert!(intrinsics_from_camera_info(&bad).is_err());
    }

    #[test]
    fn stamps_round_trip() {
        let s = Stamp::from_sec_nsec(1_700_000_000, 123_456_789);
        assert_eq!(stamp_from_time(time_from_stamp(s)), s);
    }
}
