//! Pose correction while mapping (REP-105's `map -> odom`): each frame's odometry pose is carried
//! into the map's frame by `map_from_odom`, and, once the robot has moved past the gate, the
//! frame's depth scan is matched against the obstacle hits the map already holds around that pose
//! (vln_scanmatch); an accepted match moves `map_from_odom`, a refused one keeps it (odometry
//! then). With correction on, the map's frame is `map`, no longer `odom`; the frame types keep
//! their `odom` names (the map's frame is whatever frame the poses it is given live in).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use tracing::{debug, trace};
use vln_core::{Cell, GridWindow, Pose2};
use vln_scanmatch::{
    scan_from_depth, LikelihoodField, Match, MotionGate, Rejection, ScanMatchConfig, ScanMatcher,
};

use crate::{DepthFrame, DepthImage, MapError, VlMap};

/// The `pose_correction` section of the mapper's config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseCorrectionConfig {
    /// Off: every frame is mapped at its odometry pose, as before.
    pub enabled: bool,
    /// Half-size of the square of the map matched against, metres around the robot (the D435
    /// sees 3.5 m; a little more holds what the search window can reach).
    pub window_radius_m: f64,
    /// The translation window of a match: this, plus `window_per_m` of the distance odometry has
    /// reported since the last accepted match, up to `matcher.linear_window_m`, metres.
    pub min_window_m: f64,
    /// How much of the distance travelled odometry may have got wrong (wheel slip of up to a
    /// third, the slippery profile's worst).
    pub window_per_m: f64,
    /// The heading window of a match: this, plus `window_deg_per_deg` of the turn odometry has
    /// reported since the last accepted match, up to `matcher.angular_window_deg`, degrees (a
    /// gyro's heading drifts by about a degree a minute).
    pub min_window_deg: f64,
    /// How much of the turn odometry may have got wrong (wheel-only heading on a slippery floor).
    pub window_deg_per_deg: f64,
    /// The scan and the search.
    pub matcher: ScanMatchConfig,
}

impl Default for PoseCorrectionConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            window_radius_m: 4.0,
            min_window_m: 0.05,
            window_per_m: 0.35,
            min_window_deg: 3.0,
            window_deg_per_deg: 0.1,
            matcher: ScanMatchConfig::default(),
        }
    }
}

/// What the corrector did, for the summary and the logs.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct CorrectionStats {
    /// Frames past the motion gate (a match was tried).
    pub attempts: u64,
    /// Matches accepted (they moved `map_from_odom`).
    pub accepted: u64,
    /// Matches refused, by reason (odometry kept).
    pub refused: BTreeMap<&'static str, u64>,
    /// The largest single correction accepted, metres.
    pub largest_correction_m: f64,
    /// The last match accepted.
    #[serde(skip)]
    pub last: Option<Match>,
}

/// Keeps `map_from_odom` and corrects it on the map being built.
#[derive(Debug, Clone)]
pub struct PoseCorrector {
    matcher: ScanMatcher,
    gate: MotionGate,
    window_radius_m: f64,
    min_window_m: f64,
    window_per_m: f64,
    min_window_rad: f64,
    window_rad_per_rad: f64,
    /// Odometry distance and turn since the last accepted match, and the odometry pose they were
    /// measured to.
    travelled_m: f64,
    turned_rad: f64,
    last_odom: Option<Pose2>,
    map_from_odom: Pose2,
    stats: CorrectionStats,
}

impl PoseCorrector {
    /// A corrector starting with `map` = `odom`.
    pub fn new(config: &PoseCorrectionConfig) -> Result<Self, MapError> {
        for (name, value) in [
            ("window_radius_m", config.window_radius_m),
            ("min_window_m", config.min_window_m),
            ("window_per_m", config.window_per_m),
            ("min_window_deg", config.min_window_deg),
            ("window_deg_per_deg", config.window_deg_per_deg),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(MapError::InvalidConfig(format!(
                    "pose_correction.{name} must be > 0, not {value}"
                )));
            }
        }
        let matcher = ScanMatcher::new(config.matcher.clone())
            .map_err(|e| MapError::InvalidConfig(format!("pose_correction.matcher: {e}")))?;
        Ok(Self {
            gate: MotionGate::new(&config.matcher),
            matcher,
            window_radius_m: config.window_radius_m,
            min_window_m: config.min_window_m,
            window_per_m: config.window_per_m,
            min_window_rad: config.min_window_deg.to_radians(),
            window_rad_per_rad: config.window_deg_per_deg,
            travelled_m: 0.0,
            turned_rad: 0.0,
            last_odom: None,
            map_from_odom: Pose2::default(),
            stats: CorrectionStats::default(),
        })
    }

    /// The current `map -> odom` transform.
    pub fn map_from_odom(&self) -> Pose2 {
        self.map_from_odom
    }

    /// What it has done.
    pub fn stats(&self) -> &CorrectionStats {
        &self.stats
    }

    /// The pose in the map's frame to integrate `frame` with (its `odom_from_base` is odometry),
    /// matched against `map` when the gate says a match is due.
    pub fn map_from_base(&mut self, map: &VlMap, frame: &DepthFrame<'_>) -> Pose2 {
        let odom_from_base = frame.odom_from_base;
        let prior = self.map_from_odom.compose(odom_from_base);
        if let Some(last) = self.last_odom.replace(odom_from_base) {
            self.travelled_m += last.distance_to(odom_from_base);
            self.turned_rad += vln_core::wrap_angle(odom_from_base.yaw_rad - last.yaw_rad).abs();
        }
        if map.observed_cells() == 0 || !self.gate.due(odom_from_base) {
            return prior;
        }
        self.stats.attempts += 1;
        let scale = map.config().depth_u16_scale_m;
        let depth = frame.depth;
        let depth_m = |i: usize| match depth {
            DepthImage::U16(d) => f64::from(d[i]) * scale,
            DepthImage::F32M(d) => f64::from(d[i]),
        };
        let config = self.matcher.config();
        let scan =
            match scan_from_depth(depth.len(), depth_m, &frame.intrinsics, &frame.base_from_camera, config) {
                Ok(scan) => scan,
                Err(e) => {
                    debug!(error = %e, "pose correction: no scan");
                    *self.stats.refused.entry("bad_depth").or_insert(0) += 1;
                    return prior;
                }
            };
        let field =
            LikelihoodField::from_hits(&hits_around(map, prior, self.window_radius_m), config.sigma_m);
        let window_m = self.min_window_m + self.window_per_m * self.travelled_m;
        let window_rad = self.min_window_rad + self.window_rad_per_rad * self.turned_rad;
        match self.matcher.match_scan_within(&field, &scan, prior, window_m, window_rad) {
            Ok(m) => {
                self.travelled_m = 0.0;
                self.turned_rad = 0.0;
                let moved_m = m.map_from_base.distance_to(prior);
                self.map_from_odom = m.map_from_base.compose(odom_from_base.inverse());
                self.stats.accepted += 1;
                self.stats.largest_correction_m = self.stats.largest_correction_m.max(moved_m);
                debug!(
                    moved_m,
                    score = m.score,
                    prior_score = m.prior_score,
                    ratio = m.information_ratio,
                    window_m,
                    "pose corrected"
                );
                self.stats.last = Some(m);
                m.map_from_base
            }
            Err(r) => {
                trace!(reason = %r, "pose correction refused; odometry kept");
                *self.stats.refused.entry(rejection_name(&r)).or_insert(0) += 1;
                prior
            }
        }
    }
}

impl PoseCorrector {
    /// The likelihood field of `map`'s obstacle hits in the square of `radius_m` around `pose`.
    pub fn field_around(map: &VlMap, pose: Pose2, radius_m: f64, sigma_m: f64) -> LikelihoodField {
        LikelihoodField::from_hits(&hits_around(map, pose, radius_m), sigma_m)
    }
}

fn rejection_name(r: &Rejection) -> &'static str {
    match r {
        Rejection::TooFewPoints { .. } => "too_few_points",
        Rejection::Unmapped { .. } => "unmapped",
        Rejection::LowScore { .. } => "low_score",
        Rejection::NoGain { .. } => "no_gain",
        Rejection::OutsideWindow { .. } => "outside_window",
        Rejection::Degenerate { .. } => "degenerate",
    }
}

/// The map's obstacle points per cell in the square of `radius_m` around `pose` (None: unobserved).
fn hits_around(map: &VlMap, pose: Pose2, radius_m: f64) -> GridWindow<Option<u32>> {
    let frame = map.frame();
    let lo = frame.cell_of([pose.x_m - radius_m, pose.y_m + radius_m]);
    let hi = frame.cell_of([pose.x_m + radius_m, pose.y_m - radius_m]);
    let (width, height) = ((hi.col - lo.col + 1).max(1) as u32, (hi.row - lo.row + 1).max(1) as u32);
    let mut window = GridWindow::filled(frame, lo, width, height, None);
    for row in lo.row..=hi.row {
        for col in lo.col..=hi.col {
            let cell = Cell { col, row };
            if let (Some(record), Some(slot)) = (map.record(cell), window.index_of(cell)) {
                window.data[slot] = Some(record.obstacle_points);
            }
        }
    }
    window
}
