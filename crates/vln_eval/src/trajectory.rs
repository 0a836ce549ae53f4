//! Trajectory error of a run against the true poses (TUM's absolute trajectory error with the
//! estimate aligned on its first pose, which is where odometry and the map start): per frame, the
//! distance between the estimated pose carried into the true frame and the true pose.

use serde::Serialize;
use vln_core::Pose2;

/// What [`trajectory_error`] measures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryReport {
    /// Frames compared.
    pub frames: usize,
    /// Root mean square of the position errors, metres.
    pub ate_rmse_m: f64,
    /// The largest position error, metres.
    pub max_error_m: f64,
    /// The last frame's position error, metres.
    pub final_error_m: f64,
    /// The largest heading error, degrees.
    pub max_heading_error_deg: f64,
    /// Length of the true path, metres.
    pub path_m: f64,
    /// Final error over path length (0 when the robot did not move).
    pub drift_per_m: f64,
}

/// The error of `estimated[i]` against `truth[i]` (same frames, in order; the estimate in its own
/// frame, the truth in the world's), after carrying the estimate onto the truth at the first
/// frame. None with no frames.
pub fn trajectory_error(estimated: &[Pose2], truth: &[Pose2]) -> Option<TrajectoryReport> {
    let (first_estimate, first_truth) = (estimated.first()?, truth.first()?);
    let truth_from_estimate = first_truth.compose(first_estimate.inverse());
    let pairs: Vec<(Pose2, Pose2)> =
        estimated.iter().zip(truth).map(|(e, t)| (truth_from_estimate.compose(*e), *t)).collect();
    let errors: Vec<f64> = pairs.iter().map(|(e, t)| e.distance_to(*t)).collect();
    let heading = pairs
        .iter()
        .map(|(e, t)| vln_core::wrap_angle(e.yaw_rad - t.yaw_rad).to_degrees().abs())
        .fold(0.0, f64::max);
    let path_m: f64 = truth.windows(2).map(|w| w[0].distance_to(w[1])).sum();
    let final_error_m = errors.last().copied().unwrap_or(0.0);
    Some(TrajectoryReport {
        frames: errors.len(),
        ate_rmse_m: (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt(),
        max_error_m: errors.iter().copied().fold(0.0, f64::max),
        final_error_m,
        max_heading_error_deg: heading,
        path_m,
        drift_per_m: if path_m > 0.0 { final_error_m / path_m } else { 0.0 },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_estimate_in_another_frame_is_aligned_on_the_first_pose() {
        let truth = [Pose2::new(4.0, 3.0, 0.5), Pose2::new(5.0, 3.0, 0.5), Pose2::new(5.0, 4.0, 1.0)];
        // The same motion seen from an odometry frame that starts at the origin.
        let start = truth[0];
        let exact: Vec<Pose2> = truth.iter().map(|t| start.inverse().compose(*t)).collect();
        let r = trajectory_error(&exact, &truth).unwrap();
        assert!(r.ate_rmse_m < 1e-9 && r.max_error_m < 1e-9, "{r:?}");
        assert!((r.path_m - 2.0).abs() < 1e-9);
        // The last estimate 0.3 m off: final, max and drift say so.
        let mut off = exact.clone();
        off[2].x_m += 0.3;
        let r = trajectory_error(&off, &truth).unwrap();
        assert!((r.final_error_m - 0.3).abs() < 1e-9 && (r.max_error_m - 0.3).abs() < 1e-9);
        assert!((r.ate_rmse_m - (0.09f64 / 3.0).sqrt()).abs() < 1e-9);
        assert!((r.drift_per_m - 0.15).abs() < 1e-9);
        assert!(trajectory_error(&[], &[]).is_none());
    }
}
