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
    /// Too few of the scan's points fall on cells the map has observed (a view of new ground).
    #[error("{fraction:.2} of the scan on mapped cells, below {min:.2}")]
    Unmapped {
        /// Fraction of the points on known cells at the best pose.
        fraction: f64,
        /// `min_known_fraction`.
        min: f64,
    },
    /// The best pose explains the scan poorly (the map does not hold this place yet, or moved).
    #[error("match score {score:.3} below {min:.3}")]
    LowScore {
        /// Mean likelihood at the best pose.
        score: f64,
        /// `min_score`.
        min: f64,
    },
    /// The match explains the scan hardly better than the prior: the correction would be depth
    /// noise (the D435's is correlated over patches), and taking it would let map and pose drift
    /// together.
    #[error("match score {score:.3} gains less than {min_gain:.3} over the prior's {prior_score:.3}")]
    NoGain {
        /// Mean likelihood at the match.
        score: f64,
        /// Mean likelihood at the prior.
        prior_score: f64,
        /// `min_score_gain`.
        min_gain: f64,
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

    /// Places `scan` on `field` near `prior` (the odometry's guess of `map_from_base`), searching
    /// the whole `linear_window_m`.
    pub fn match_scan(&self, field: &LikelihoodField, scan: &Scan, prior: Pose2) -> Result<Match, Rejection> {
        let c = &self.config;
        self.match_scan_within(field, scan, prior, c.linear_window_m, c.angular_window_deg.to_radians())
    }

    /// As [`match_scan`](Self::match_scan) with windows of `linear_window_m` and
    /// `angular_window_rad` (at most the config's): the caller sizes them to what odometry can
    /// have got wrong since the last match (a turn on the spot cannot have slipped 0.2 m, a gyro's
    /// heading is off by a degree, and a wide window lets a partial view alias onto the wrong wall).
    pub fn match_scan_within(
        &self,
        field: &LikelihoodField,
        scan: &Scan,
        prior: Pose2,
        linear_window_m: f64,
        angular_window_rad: f64,
    ) -> Result<Match, Rejection> {
        let c = &self.config;
        let linear_window_m = linear_window_m.clamp(field.resolution_m(), c.linear_window_m);
        let angular_window_rad = angular_window_rad.clamp(0.0, c.angular_window_deg.to_radians());
        let points = &scan.points_in_base;
        if points.len() < c.min_points {
            return Err(Rejection::TooFewPoints { points: points.len(), min: c.min_points });
        }
        let (coarse, candidates) = self.correlative(field, scan, prior, linear_window_m, angular_window_rad);
        let Some(coarse) = coarse else {
            let (_, known) = mean_value(field, points, prior);
            return Err(Rejection::Unmapped { fraction: known, min: c.min_known_fraction });
        };
        let (refined, information) = self.refine(field, points, coarse, prior.yaw_rad);
        let (dx_m, dy_m) = (refined.x_m - prior.x_m, refined.y_m - prior.y_m);
        let dyaw = wrap_angle(refined.yaw_rad - prior.yaw_rad);
        // Half a cell of slack: the coarse search reaches the window at cell steps.
        let slack = 0.5 * field.resolution_m();
        if dx_m.abs() > linear_window_m + slack
            || dy_m.abs() > linear_window_m + slack
            || dyaw.abs() > angular_window_rad + 0.5f64.to_radians()
        {
            return Err(Rejection::OutsideWindow { dx_m, dy_m, dyaw_deg: dyaw.to_degrees() });
        }
        let (score, known) = mean_value(field, points, refined);
        if known < c.min_known_fraction {
            return Err(Rejection::Unmapped { fraction: known, min: c.min_known_fraction });
        }
        if score < c.min_score {
            return Err(Rejection::LowScore { score, min: c.min_score });
        }
        let ratio = information_ratio(&information);
        if ratio < c.min_information_ratio {
            return Err(Rejection::Degenerate { ratio, min: c.min_information_ratio });
        }
        let prior_score = mean_value(field, points, prior).0;
        if score - prior_score < c.min_score_gain {
            return Err(Rejection::NoGain { score, prior_score, min_gain: c.min_score_gain });
        }
        Ok(Match { map_from_base: refined, score, prior_score, information_ratio: ratio, candidates })
    }

    /// The best pose on the window's lattice: every angle (the step that moves the farthest point
    /// by one cell) times every cell offset, scored by the mean of the field over the points on
    /// known cells (a candidate with fewer than `min_known_fraction` of them is not one); None when
    /// no candidate qualifies.
    fn correlative(
        &self,
        field: &LikelihoodField,
        scan: &Scan,
        prior: Pose2,
        linear_window_m: f64,
        window: f64,
    ) -> (Option<Pose2>, usize) {
        let c = &self.config;
        let res = field.resolution_m();
        let reach_m = scan.max_range_m().max(res);
        let angle_step = (1.0 - res * res / (2.0 * reach_m * reach_m)).clamp(-1.0, 1.0).acos();
        let angles = (window / angle_step).ceil() as i64;
        let cells = (linear_window_m / res).round() as i64;
        let n = scan.points_in_base.len() as f64;
        let min_known = (c.min_known_fraction * n).ceil().max(1.0) as usize;
        let mut best = (f64::NEG_INFINITY, None);
        let mut candidates = 0;
        let mut indices = Vec::with_capacity(scan.points_in_base.len());
        for k in -angles..=angles {
            let yaw = prior.yaw_rad + (k as f64 * angle_step).clamp(-window, window);
            let pose = Pose2::new(prior.x_m, prior.y_m, yaw);
            indices.clear();
            indices.extend(scan.points_in_base.iter().map(|p| field.cell_index(pose.point_from_base(*p))));
            for dr in -cells..=cells {
                for dc in -cells..=cells {
                    let (mut sum, mut known) = (0.0, 0usize);
                    for &(col, row) in &indices {
                        let v = field.at(col + dc, row + dr);
                        if !v.is_nan() {
                            sum += v;
                            known += 1;
                        }
                    }
                    candidates += 1;
                    if known < min_known {
                        continue;
                    }
                    // A slight preference for the prior breaks ties (a flat field, symmetric rooms).
                    let offset = ((dc * dc + dr * dr) as f64).sqrt() / (cells.max(1) as f64)
                        + (k.abs() as f64) / (angles.max(1) as f64);
                    let score = sum / known as f64 - 1e-3 * offset;
                    if score > best.0 {
                        // Columns grow with x, rows against y.
                        let candidate =
                            Pose2::new(prior.x_m + dc as f64 * res, prior.y_m - dr as f64 * res, yaw);
                        best = (score, Some(candidate));
                    }
                }
            }
        }
        (best.1, candidates)
    }

    /// Gauss-Newton from `start` (the correlative search's pose) on Cartographer's Ceres
    /// scan-matcher cost: the points' misfit sum (1 - M(pose * p))^2 / N, plus
    /// `translation_weight`^2 times the squared translation from `start` (the search has placed
    /// the scan to a cell; the refinement interpolates and must not wander on a noisy scan), plus
    /// `rotation_weight`^2 times the squared heading change from the odometry's `prior_yaw_rad`
    /// (a gyro's heading is better than a noisy scan's; 0 for wheel-only heading); returns the
    /// pose and the points' normal matrix at it.
    fn refine(
        &self,
        field: &LikelihoodField,
        points: &[[f64; 2]],
        start: Pose2,
        prior_yaw_rad: f64,
    ) -> (Pose2, Matrix3<f64>) {
        let c = &self.config;
        let (wt, wr) = (c.translation_weight * c.translation_weight, c.rotation_weight * c.rotation_weight);
        let n = points.len().max(1) as f64;
        let total = |pose: Pose2| {
            let (cost, h, g) = normal_equations(field, points, pose);
            let (dx, dy) = (pose.x_m - start.x_m, pose.y_m - start.y_m);
            let dyaw = wrap_angle(pose.yaw_rad - prior_yaw_rad);
            let cost = cost / n + wt * (dx * dx + dy * dy) + wr * dyaw * dyaw;
            let h_all = h / n + Matrix3::from_diagonal(&Vector3::new(wt, wt, wr));
            let g_all = g / n + Vector3::new(wt * dx, wt * dy, wr * dyaw);
            (cost, h_all, g_all, h)
        };
        let mut pose = start;
        let (mut cost, mut h, mut g, mut h_points) = total(pose);
        for _ in 0..self.config.refine_iterations {
            // A little damping keeps the step finite where the field is flat in some direction.
            let damped = h + Matrix3::identity() * (1e-6 + 1e-3 * h.diagonal().max());
            let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-g))) else { break };
            let next = Pose2::new(pose.x_m + step[0], pose.y_m + step[1], pose.yaw_rad + step[2]);
            let (next_cost, next_h, next_g, next_points) = total(next);
            if next_cost >= cost {
                break;
            }
            (pose, cost, h, g, h_points) = (next, next_cost, next_h, next_g, next_points);
            if step[0].hypot(step[1]) < 1e-4 && step[2].abs() < 1e-5 {
                break;
            }
        }
        (pose, h_points)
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
        // Points on unknown cells carry no evidence.
        let Some((value, [gx, gy])) = field.value_and_gradient(q) else { continue };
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

/// The mean field value over the points on known cells, and the fraction of points on them.
fn mean_value(field: &LikelihoodField, points: &[[f64; 2]], pose: Pose2) -> (f64, f64) {
    let values: Vec<f64> = points
        .iter()
        .filter_map(|p| field.value_and_gradient(pose.point_from_base(*p)).map(|(v, _)| v))
        .collect();
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    (mean, values.len() as f64 / points.len().max(1) as f64)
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
