//! Matching frames to odometry by stamp. Odometry may arrive late, out of order or with gaps; a
//! frame gets the pose interpolated between the two messages around its stamp when both lie within
//! the tolerance, the nearest message's pose when only one does, and a clear error otherwise.

use std::collections::BTreeMap;

use vln_core::{wrap_angle, Pose2, Stamp};

use crate::{MapError, PoseBufferConfig};

/// A window of recent odometry poses, ordered by stamp.
#[derive(Debug, Clone)]
pub struct PoseBuffer {
    config: PoseBufferConfig,
    poses: BTreeMap<Stamp, Pose2>,
}

impl PoseBuffer {
    /// An empty buffer.
    pub fn new(config: PoseBufferConfig) -> Self {
        Self { config, poses: BTreeMap::new() }
    }

    /// Adds an odometry pose (in any order). Non-finite poses are refused; messages older than
    /// `history_s` behind the newest are forgotten.
    pub fn insert(&mut self, stamp: Stamp, odom_from_base: Pose2) -> Result<(), MapError> {
        let p = odom_from_base;
        if !(p.x_m.is_finite() && p.y_m.is_finite() && p.yaw_rad.is_finite()) {
            return Err(MapError::InvalidPose { x_m: p.x_m, y_m: p.y_m, yaw_rad: p.yaw_rad });
        }
        self.poses.insert(stamp, p);
        if let Some((&newest, _)) = self.poses.last_key_value() {
            let keep_from = newest.plus_secs(-self.config.history_s);
            self.poses = self.poses.split_off(&keep_from);
        }
        Ok(())
    }

    /// Messages held.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// The stamp of the newest message held.
    pub fn newest_stamp(&self) -> Option<Stamp> {
        self.poses.last_key_value().map(|(s, _)| *s)
    }

    /// Whether no message is held.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The base's odometry pose at `stamp`.
    pub fn pose_at(&self, stamp: Stamp) -> Result<Pose2, MapError> {
        let tol = self.config.tolerance_s;
        let before = self.poses.range(..=stamp).next_back();
        let after = self.poses.range(stamp..).next();
        let near = |s: Stamp| stamp.secs_since(s).abs() <= tol;
        match (before, after) {
            (Some((&s0, &p0)), Some((&s1, &p1))) if near(s0) && near(s1) => {
                if s0 == s1 {
                    return Ok(p0);
                }
                let f = stamp.secs_since(s0) / s1.secs_since(s0);
                Ok(Pose2::new(
                    p0.x_m + f * (p1.x_m - p0.x_m),
                    p0.y_m + f * (p1.y_m - p0.y_m),
                    p0.yaw_rad + f * wrap_angle(p1.yaw_rad - p0.yaw_rad),
                ))
            }
            (Some((&s0, &p0)), _) if near(s0) => Ok(p0),
            (_, Some((&s1, &p1))) if near(s1) => Ok(p1),
            (None, None) => {
                Err(MapError::NoPoseForStamp { stamp, reason: "no odometry received yet".to_string() })
            }
            (b, a) => {
                let gap = |x: Option<(&Stamp, &Pose2)>| x.map(|(s, _)| stamp.secs_since(*s).abs());
                let nearest = gap(b).into_iter().chain(gap(a)).fold(f64::INFINITY, f64::min);
                Err(MapError::NoPoseForStamp {
                    stamp,
                    reason: format!("nearest odometry is {nearest:.3} s away, tolerance {tol} s"),
                })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn buffer() -> PoseBuffer {
        PoseBuffer::new(PoseBufferConfig { tolerance_s: 0.1, history_s: 10.0 })
    }

    #[test]
    fn interpolates_between_neighbours_inserted_out_of_order() {
        let mut b = buffer();
        b.insert(Stamp::from_secs_f64(1.05), Pose2::new(1.0, 2.0, 3.0)).unwrap();
        b.insert(Stamp::from_secs_f64(1.0), Pose2::new(0.0, 0.0, 3.0)).unwrap();
        let p = b.pose_at(Stamp::from_secs_f64(1.04)).unwrap();
        assert!((p.x_m - 0.8).abs() < 1e-6 && (p.y_m - 1.6).abs() < 1e-6 && (p.yaw_rad - 3.0).abs() < 1e-6);
        // Yaw interpolates the short way across +-pi.
        b.insert(Stamp::from_secs_f64(2.0), Pose2::new(0.0, 0.0, 3.1)).unwrap();
        b.insert(Stamp::from_secs_f64(2.1), Pose2::new(0.0, 0.0, -3.1)).unwrap();
        let p = b.pose_at(Stamp::from_secs_f64(2.05)).unwrap();
        assert!((p.yaw_rad.abs() - std::f64::consts::PI).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn uses_one_side_within_tolerance_and_errors_beyond() {
        let mut b = buffer();
        assert!(matches!(b.pose_at(Stamp::from_secs_f64(1.0)), Err(MapError::NoPoseForStamp { .. })));
        b.insert(Stamp::from_secs_f64(1.0), Pose2::new(1.0, 0.0, 0.0)).unwrap();
        // A gap in odometry: the next message is 1 s later.
        b.insert(Stamp::from_secs_f64(2.0), Pose2::new(2.0, 0.0, 0.0)).unwrap();
        assert_eq!(b.pose_at(Stamp::from_secs_f64(1.05)).unwrap().x_m, 1.0);
        assert_eq!(b.pose_at(Stamp::from_secs_f64(1.95)).unwrap().x_m, 2.0);
        let err = b.pose_at(Stamp::from_secs_f64(1.5)).unwrap_err();
        assert!(matches!(err, MapError::NoPoseForStamp { .. }));
        assert!(err.to_string().contains("0.500 s away"), "{err}");
        assert!(b.pose_at(Stamp::from_secs_f64(5.0)).is_err());
        assert!(b
            .insert(Stamp::from_secs_f64(3.0), Pose2 { x_m: f64::NAN, y_m: 0.0, yaw_rad: 0.0 })
            .is_err());
    }

    #[test]
    fn forgets_old_messages() {
        let mut b = buffer();
        for i in 0..100 {
            b.insert(Stamp::from_secs_f64(f64::from(i)), Pose2::new(f64::from(i), 0.0, 0.0)).unwrap();
        }
        assert_eq!(b.len(), 11);
        assert!(b.pose_at(Stamp::from_secs_f64(50.0)).is_err());
        assert_eq!(b.pose_at(Stamp::from_secs_f64(95.0)).unwrap().x_m, 95.0);
    }

    proptest! {
        #[test]
        fn interpolation_lies_on_the_segment(x0 in -10.0..10.0f64, x1 in -10.0..10.0f64,
                                             y0 in -10.0..10.0f64, y1 in -10.0..10.0f64,
                                             f in 0.0..1.0f64, order in proptest::bool::ANY) {
            let mut b = buffer();
            let (s0, s1) = (Stamp::from_secs_f64(100.0), Stamp::from_secs_f64(100.08));
            let (p0, p1) = (Pose2::new(x0, y0, 0.0), Pose2::new(x1, y1, 0.0));
            if order { b.insert(s0, p0).unwrap(); b.insert(s1, p1).unwrap(); }
            else { b.insert(s1, p1).unwrap(); b.insert(s0, p0).unwrap(); }
            let s = Stamp { nanos: s0.nanos + (f * (s1.nanos - s0.nanos) as f64) as i64 };
            let p = b.pose_at(s).unwrap();
            let g = s.secs_since(s0) / s1.secs_since(s0);
            prop_assert!((p.x_m - (x0 + g * (x1 - x0))).abs() < 1e-9);
            prop_assert!((p.y_m - (y0 + g * (y1 - y0))).abs() < 1e-9);
        }
    }
}
