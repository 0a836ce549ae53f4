use nalgebra::{Matrix2, Matrix3, Vector3};
use vln_core::{wrap_angle, Pose2};

use crate::{LikelihoodField, Scan, ScanMatchConfig, ScanMatchError};

/// A scan placed on the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Match {
    /// The corrected pose of the base in the map's frame.
    pub map_from_base: Pose2,
    /// Mean likelihood of the scan's points there (0..1).
    pub score: f64,
    /// The same at the prior, for the log.
    pub prior_score: f64,
    /// Weakest over strongest translation information: near 0, one direction is unconstrained.
    pub information_ratio: f64,
    /// Poses the correlative search scored.
    pub candidates: usize,
}

/// Why a scan was not used; the caller keeps odometry.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    /// Too little of the view is in the height band (the floor, far walls).
    #[error("{points} scan points, fewer than {min}")]
    TooFewPoints {
        /// Points in the scan.
        points: usize,
        /// `min_points`.
        min: usize,
    },
    /// The best pose explains the scan poorly (the map does not hold this place yet, or moved).
    #[error("match score {score:.3} below {min:.3}")]
    LowScore {
        /// Mean likelihood at the best pose.
        score: f64,
        /// `min_score`.
        min: f64,
    },
    /// The correction the refinement wants leaves the search window: a jump, not drift.
    #[error("correction ({dx_m:.3} m, {dy_m:.3} m, {dyaw_deg:.1} deg) leaves the search window")]
    OutsideWindow {
        /// Along the map's x, metres.
        dx_m: f64,
        /// Along the map's y, metres.
        dy_m: f64,
        /// Heading, degrees.
        dyaw_deg: f64,
    },
    /// The view constrains one direction only (a blank wall, a corridor).
    #[error("degenerate view: information ratio {ratio:.3} below {min:.3}")]
    Degenerate {
        /// Weakest over strongest translation information.
        ratio: f64,
        /// `min_information_ratio`.
        min: f64,
    },
}

/// Whether a new match is due: after the first pose, once the robot has moved or turned past the
/// gate since the last due pose (odometry poses; matching a standing robot again adds nothing).
#[derive(Debug, Clone)]
pub struct MotionGate {
    translation_m: f64,
    rotation_rad: f64,
    last: Option<Pose2>,
}

impl MotionGate {
    /// The gate of `config`.
    pub fn new(config: &ScanMatchConfig) -> Self {
        Self {
            translation_m: config.gate_translation_m,
            rotation_rad: config.gate_rotation_deg.to_radians(),
            last: None,
        }
    }

    /// True (and the gate moves to `odom_from_base`) when a match is due there.
    pub fn due(&mut self, odom_from_base: Pose2) -> bool {
        let due = match self.last {
            None => true,
            Some(last) => {
                last.distance_to(odom_from_base) >= self.translation_m
                    || wrap_angle(odom_from_base.yaw_rad - last.yaw_rad).abs() >= self.rotation_rad
            }
        };
        if due {
            self.last = Some(odom_from_base);
        }
        due
    }
}

/// The correlative search and its refinement.
#[derive(Debug, Clone)]
pub struct ScanMatcher {
    config: ScanMatchConfig,
}

impl ScanMatcher {
    /// A matcher of checked settings.
    pub fn new(config: ScanMatchConfig) -> Result<Self, ScanMatchError> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &ScanMatchConfig {
        &self.config
    }

    /// Places `scan` on `field` near `prior` (the odometry's guess of `map_from_base`).
    pub fn match_scan(&self, field: &LikelihoodField, scan: &Scan, prior: Pose2) -> Result<Match, Rejection> {
        let c = &self.config;
        let points = &scan.points_in_base;
        if points.len() < c.min_points {
            return Err(Rejection::TooFewPoints { points: points.len(), min: c.min_points });
        }
        let (coarse, candidates) = self.correlative(field, scan, prior);
        let (refined, information) = self.refine(field, points, coarse);
        let (dx_m, dy_m) = (refined.x_m - prior.x_m, refined.y_m - prior.y_m);
        let dyaw = wrap_angle(refined.yaw_rad - prior.yaw_rad);
        // Half a cell of slack: the coarse search reaches the window at cell steps.
        let slack = 0.5 * field.resolution_m();
        if dx_m.abs() > c.linear_window_m + slack
            || dy_m.abs() > c.linear_window_m + slack
            || dyaw.abs() > c.angular_window_deg.to_radians()
        {
            return Err(Rejection::OutsideWindow { dx_m, dy_m, dyaw_deg: dyaw.to_degrees() });
        }
        let score = mean_value(field, points, refined);
        if score < c.min_score {
            return Err(Rejection::LowScore { score, min: c.min_score });
        }
        let ratio = information_ratio(&information);
        if ratio < c.min_information_ratio {
            return Err(Rejection::Degenerate { ratio, min: c.min_information_ratio });
        }
        Ok(Match {
            map_from_base: refined,
            score,
            prior_score: mean_value(field, points, prior),
            information_ratio: ratio,
            candidates,
        })
    }

    /// The best pose on the window's lattice: every angle (the step that moves the farthest point
    /// by one cell) times every cell offset, scored by the mean of the field at the points' cells.
    fn correlative(&self, field: &LikelihoodField, scan: &Scan, prior: Pose2) -> (Pose2, usize) {
        let c = &self.config;
        let res = field.resolution_m();
        let reach_m = scan.max_range_m().max(res);
        let angle_step = (1.0 - res * res / (2.0 * reach_m * reach_m)).clamp(-1.0, 1.0).acos();
        let window = c.angular_window_deg.to_radians();
        let angles = (window / angle_step).ceil() as i64;
        let cells = (c.linear_window_m / res).round() as i64;
        let n = scan.points_in_base.len() as f64;
        let mut best = (f64::NEG_INFINITY, prior);
        let mut candidates = 0;
        let mut indices = Vec::with_capacity(scan.points_in_base.len());
        for k in -angles..=angles {
            let yaw = prior.yaw_rad + (k as f64 * angle_step).clamp(-window, window);
            let pose = Pose2::new(prior.x_m, prior.y_m, yaw);
            indices.clear();
            indices.extend(scan.points_in_base.iter().map(|p| field.cell_index(pose.point_from_base(*p))));
            for dr in -cells..=cells {
                for dc in -cells..=cells {
                    let sum: f64 = indices.iter().map(|&(col, row)| field.at(col + dc, row + dr)).sum();
                    // A slight preference for the prior breaks ties (a flat field, symmetric rooms).
                    let offset = ((dc * dc + dr * dr) as f64).sqrt() / (cells.max(1) as f64)
                        + (k.abs() as f64) / (angles.max(1) as f64);
                    let score = sum / n - 1e-3 * offset;
                    candidates += 1;
                    if score > best.0 {
                        // Columns grow with x, rows against y.
                        let candidate =
                            Pose2::new(prior.x_m + dc as f64 * res, prior.y_m - dr as f64 * res, yaw);
                        best = (score, candidate);
                    }
                }
            }
        }
        (best.1, candidates)
    }

    /// Gauss-Newton on sum (1 - M(pose * p))^2 with the interpolated field, from `start`; returns
    /// the pose and the normal matrix at it.
    fn refine(&self, field: &LikelihoodField, points: &[[f64; 2]], start: Pose2) -> (Pose2, Matrix3<f64>) {
        let mut pose = start;
        let (mut cost, mut h, mut g) = normal_equations(field, points, pose);
        for _ in 0..self.config.refine_iterations {
            // A little damping keeps the step finite where the field is flat in some direction.
            let damped = h + Matrix3::identity() * (1e-6 + 1e-3 * h.diagonal().max());
            let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-g))) else { break };
            let next = Pose2::new(pose.x_m + step[0], pose.y_m + step[1], pose.yaw_rad + step[2]);
            let (next_cost, next_h, next_g) = normal_equations(field, points, next);
            if next_cost >= cost {
                break;
            }
            (pose, cost, h, g) = (next, next_cost, next_h, next_g);
            if step[0].hypot(step[1]) < 1e-4 && step[2].abs() < 1e-5 {
                break;
            }
        }
        (pose, h)
    }
}

/// Cost, normal matrix J^T J and gradient J^T r of the residuals 1 - M at `pose`.
fn normal_equations(
    field: &LikelihoodField,
    points: &[[f64; 2]],
    pose: Pose2,
) -> (f64, Matrix3<f64>, Vector3<f64>) {
    let (s, c) = pose.yaw_rad.sin_cos();
    let mut cost = 0.0;
    let mut h = Matrix3::zeros();
    let mut g = Vector3::zeros();
    for p in points {
        let q = pose.point_from_base(*p);
        let (value, [gx, gy]) = field.value_and_gradient(q);
        let r = 1.0 - value;
        // d q / d yaw for q = R(yaw) p + t.
        let (dqx, dqy) = (-s * p[0] - c * p[1], c * p[0] - s * p[1]);
        let j = Vector3::new(-gx, -gy, -(gx * dqx + gy * dqy));
        cost += r * r;
        h += j * j.transpose();
        g += j * r;
    }
    (cost, h, g)
}

fn mean_value(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> f64 {
    let sum: f64 = points.iter().map(|p| field.value_and_gradient(pose.point_from_base(*p)).0).sum();
    sum / points.len().max(1) as f64
}

/// Weakest over strongest eigenvalue of the translation block (0 when nothing constrains it).
fn information_ratio(h: &Matrix3<f64>) -> f64 {
    let block = Matrix2::new(h[(0, 0)], h[(0, 1)], h[(1, 0)], h[(1, 1)]);
    let eig = block.symmetric_eigenvalues();
    let (lo, hi) = (eig.min(), eig.max());
    if hi <= 0.0 {
        0.0
    } else {
        (lo / hi).max(0.0)
    }
}
