//! Landmark instances: DBSCAN (linfa-clustering) over the cells whose best label is the landmark,
//! small clusters dropped, and the choice of one cluster relative to the robot.

use linfa::traits::Transformer;
use linfa_clustering::Dbscan;
use ndarray::Array2;
use serde::{Deserialize, Serialize};
use vln_core::{wrap_angle, Cell, LabelGrid, Pose2, QueryAnswer};

use crate::config::{ChoiceConfig, ClusterConfig};
use crate::LocalizerError;

/// One instance of a landmark on the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cluster {
    /// Centre of the object's footprint, odometry frame, metres: the centre of the rectangle
    /// fitted to the member cells (see [`footprint_centre`]).
    pub centre_in_odom: [f64; 2],
    /// Member cell count.
    pub size_cells: usize,
    /// Top-left cell of the bounding box (smallest column and row).
    pub bbox_min: Cell,
    /// Bottom-right cell of the bounding box (largest column and row).
    pub bbox_max: Cell,
    /// Distance from the centre to the farthest member cell's far edge, metres.
    pub radius_m: f64,
    /// Mean score of the member cells.
    pub mean_score: f32,
    /// Centres of the member cells, odometry frame, metres (kept for extents along any direction).
    pub cells_in_odom: Vec<[f64; 2]>,
    /// Cell edge of the map the cluster came from, metres.
    pub resolution_m: f64,
    /// How the cluster reads against its landmark's attribute variants (`evidence` grounding of a
    /// landmark with an attribute); `None` otherwise.
    #[serde(default)]
    pub attribute: Option<AttributeReading>,
}

/// A cluster's mean score over its cells for each attribute variant of its landmark's noun, in
/// short: which variant it reads as and by how much.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttributeReading {
    /// The variant it reads best as ("green chair").
    pub best: String,
    /// The landmark's mean score less the best other variant's (positive: it reads as the
    /// landmark).
    pub margin: f32,
}

impl Cluster {
    /// How far the landmark reaches from its centre along the unit direction `dir`, metres,
    /// including half a cell: the distance a waypoint on that side must keep to be clear of it.
    pub fn extent_along(&self, dir: [f64; 2]) -> f64 {
        let [cx, cy] = self.centre_in_odom;
        let reach = self
            .cells_in_odom
            .iter()
            .map(|p| (p[0] - cx) * dir[0] + (p[1] - cy) * dir[1])
            .fold(0.0_f64, f64::max);
        reach + 0.5 * self.resolution_m
    }

    /// Distance from a pose to the cluster's centre, metres.
    pub fn distance_from(&self, pose: Pose2) -> f64 {
        (self.centre_in_odom[0] - pose.x_m).hypot(self.centre_in_odom[1] - pose.y_m)
    }

    /// Bearing of the cluster's centre from a pose, radians, positive to the left.
    pub fn bearing_from(&self, pose: Pose2) -> f64 {
        let dy = self.centre_in_odom[1] - pose.y_m;
        let dx = self.centre_in_odom[0] - pose.x_m;
        wrap_angle(dy.atan2(dx) - pose.yaw_rad)
    }
}

/// The clusters of the cells that won for `label` in a query's answer, largest first.
pub fn find_clusters(
    grid: &LabelGrid,
    label: u16,
    config: &ClusterConfig,
) -> Result<Vec<Cluster>, LocalizerError> {
    find_clusters_of(grid, &[label], config)
}

/// The clusters of the cells whose best label is any of `labels`, largest first.
pub fn find_clusters_of(
    grid: &LabelGrid,
    labels: &[u16],
    config: &ClusterConfig,
) -> Result<Vec<Cluster>, LocalizerError> {
    let expected = grid.width as usize * grid.height as usize;
    if grid.data.len() != expected {
        return Err(LocalizerError::MalformedGrid(format!(
            "label grid has {} values for {}x{} cells",
            grid.data.len(),
            grid.width,
            grid.height
        )));
    }
    let mut cells: Vec<(Cell, f32)> = Vec::new();
    for (cell, value) in grid.iter() {
        if let Some(s) = value {
            if labels.contains(&s.label) && s.score >= config.min_score {
                cells.push((cell, s.score));
            }
        }
    }
    if cells.len() < config.min_points.max(1) {
        tracing::trace!(?labels, cells = cells.len(), "too few landmark cells to cluster");
        return Ok(Vec::new());
    }
    let frame = grid.frame;
    let mut points = Array2::<f64>::zeros((cells.len(), 2));
    for (i, (cell, _)) in cells.iter().enumerate() {
        let [x, y] = frame.cell_centre_in_odom(*cell);
        points[[i, 0]] = x;
        points[[i, 1]] = y;
    }
    let assignment = Dbscan::params(config.min_points)
        .tolerance(config.eps_m)
        .transform(&points)
        .map_err(|e| LocalizerError::InvalidConfig(format!("clustering: {e}")))?;
    let n_clusters = assignment.iter().flatten().map(|c| c + 1).max().unwrap_or(0);
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); n_clusters];
    for (i, c) in assignment.iter().enumerate() {
        if let Some(c) = c {
            members[*c].push(i);
        }
    }
    let dropped: Vec<usize> =
        members.iter().map(Vec::len).filter(|&n| n > 0 && n < config.min_cluster_cells).collect();
    let mut clusters: Vec<Cluster> = members
        .into_iter()
        .filter(|m| !m.is_empty() && m.len() >= config.min_cluster_cells)
        .map(|m| {
            let n = m.len() as f64;
            let pts: Vec<[f64; 2]> = m.iter().map(|&i| [points[[i, 0]], points[[i, 1]]]).collect();
            let [cx, cy] = footprint_centre(&pts);
            let radius = pts.iter().map(|p| (p[0] - cx).hypot(p[1] - cy)).fold(0.0, f64::max)
                + frame.resolution_m * std::f64::consts::FRAC_1_SQRT_2;
            let member_cells = m.iter().map(|&i| cells[i].0);
            let (mut min, mut max) =
                (Cell { col: i32::MAX, row: i32::MAX }, Cell { col: i32::MIN, row: i32::MIN });
            for c in member_cells {
                min = Cell { col: min.col.min(c.col), row: min.row.min(c.row) };
                max = Cell { col: max.col.max(c.col), row: max.row.max(c.row) };
            }
            let mean_score = (m.iter().map(|&i| f64::from(cells[i].1)).sum::<f64>() / n) as f32;
            Cluster {
                centre_in_odom: [cx, cy],
                size_cells: m.len(),
                bbox_min: min,
                bbox_max: max,
                radius_m: radius,
                mean_score,
                cells_in_odom: pts,
                resolution_m: frame.resolution_m,
                attribute: None,
            }
        })
        .collect();
    clusters.sort_by_key(|c| std::cmp::Reverse(c.size_cells));
    tracing::trace!(
        ?labels,
        cells = cells.len(),
        clusters = clusters.len(),
        ?dropped,
        "clustered landmark cells (dropped: sizes of the clusters under min_cluster_cells)"
    );
    Ok(clusters)
}

/// How `cluster` reads against `variants` (label indices, the landmark's first) over its cells:
/// the mean score of each, from the answer's per-label scores. `None` when the answer holds no
/// score of some variant for any of its cells.
pub fn read_attribute(
    cluster: &Cluster,
    answer: &QueryAnswer,
    variants: &[u16],
    names: &[String],
) -> Option<AttributeReading> {
    let frame = answer.best.frame;
    let cells: Vec<Cell> = cluster.cells_in_odom.iter().map(|p| frame.cell_of(*p)).collect();
    let mut means = Vec::with_capacity(variants.len());
    for &v in variants {
        let (mut sum, mut n) = (0.0f64, 0u32);
        for &cell in &cells {
            if let Some(score) = answer.score(v, cell) {
                sum += f64::from(score);
                n += 1;
            }
        }
        if n == 0 {
            return None;
        }
        means.push(sum / f64::from(n));
    }
    let own = *means.first()?;
    let (best_other, other_mean) = means
        .iter()
        .enumerate()
        .skip(1)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or((0, f64::NEG_INFINITY), |(i, m)| (i, *m));
    let best = if own >= other_mean { variants[0] } else { variants[best_other] };
    Some(AttributeReading {
        best: names.get(usize::from(best)).cloned().unwrap_or_default(),
        margin: if other_mean.is_finite() { (own - other_mean) as f32 } else { f32::INFINITY },
    })
}

/// The centre of the object's footprint from the cells seen of it (cell centres, odometry
/// frame): the centre of the bounding rectangle, of the orientation (searched in 1 deg steps) in
/// which the cells lie closest to the rectangle's sides (the search-based L-shape fit of vehicle
/// detection in 2-D scans).
///
/// A map only holds the surfaces that the camera saw, and far more cells of the faces turned
/// towards the robot than of the others, so the mean of the cells lies on the near side (by half
/// the object's depth when only its front face was seen). A rectangle fitted to the faces does not
/// depend on how densely each was seen: two faces at a corner (an L of cells), three (a U) or a
/// full outline give the footprint and its true centre whatever the object's yaw. (The
/// minimum-area rectangle does not: for an L it ties with the one along the L's diagonal.) One
/// face alone still gives that face's centre; nothing on the map tells the depth behind it.
/// An empty set gives the origin.
pub fn footprint_centre(cells_in_odom: &[[f64; 2]]) -> [f64; 2] {
    let mut best: Option<(f64, [f64; 2])> = None;
    for step in 0..90u32 {
        let (s, c) = f64::from(step).to_radians().sin_cos();
        let along = |p: &[f64; 2]| (c * p[0] + s * p[1], -s * p[0] + c * p[1]);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (a, b) in cells_in_odom.iter().map(along) {
            lo = [lo[0].min(a), lo[1].min(b)];
            hi = [hi[0].max(a), hi[1].max(b)];
        }
        let cost: f64 = cells_in_odom
            .iter()
            .map(along)
            .map(|(a, b)| (a - lo[0]).min(hi[0] - a).min(b - lo[1]).min(hi[1] - b))
            .sum();
        if best.is_none_or(|(best_cost, _)| cost < best_cost - 1e-9) {
            let (a, b) = (0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]));
            best = Some((cost, [c * a - s * b, s * a + c * b]));
        }
    }
    match best {
        Some((_, centre)) if centre.iter().all(|v| v.is_finite()) => centre,
        _ => [0.0, 0.0],
    }
}

/// Why a cluster was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ChoiceReason {
    /// The nearest cluster inside the front cone.
    InFront,
    /// None was in the front cone: the nearest overall.
    NearestOverall,
    /// The cluster nearest to the one chosen earlier in the same step.
    Tracked,
    /// The cluster nearest to a cluster of the landmark's `near` reference ("the chair near the
    /// table"); for the reference, its cluster nearest to the chosen landmark.
    NearReference,
    /// Chosen again while the step ran: the map now shows a cluster that the choice rule
    /// prefers clearly (by `choice.switch_margin_m`) to the one followed so far.
    Regrounded,
}

/// Whether `a` is clearly a better choice than `b` from `pose` by the rule of
/// [`choose_cluster`]: in the front cone where `b` is not, or both on the same side of the cone
/// and `a` nearer by more than `config.switch_margin_m`.
pub fn clearly_better(a: &Cluster, b: &Cluster, pose: Pose2, config: &ChoiceConfig) -> bool {
    if config.switch_margin_m < 0.0 {
        return false;
    }
    let half_cone = config.front_cone_half_angle_deg.to_radians();
    let in_front = |c: &Cluster| c.bearing_from(pose).abs() <= half_cone;
    match (in_front(a), in_front(b)) {
        (true, false) => true,
        (false, true) => false,
        _ => a.distance_from(pose) + config.switch_margin_m < b.distance_from(pose),
    }
}

/// The index of the chosen cluster: the nearest inside the front cone of `pose`, else the nearest
/// overall; `None` when there are no clusters.
pub fn choose_cluster(
    clusters: &[Cluster],
    pose: Pose2,
    config: &ChoiceConfig,
) -> Option<(usize, ChoiceReason)> {
    let half_cone = config.front_cone_half_angle_deg.to_radians();
    let nearest = |filter: &dyn Fn(&Cluster) -> bool| {
        clusters
            .iter()
            .enumerate()
            .filter(|(_, c)| filter(c))
            .min_by(|(_, a), (_, b)| a.distance_from(pose).total_cmp(&b.distance_from(pose)))
            .map(|(i, _)| i)
    };
    if let Some(i) = nearest(&|c: &Cluster| c.bearing_from(pose).abs() <= half_cone) {
        return Some((i, ChoiceReason::InFront));
    }
    nearest(&|_| true).map(|i| (i, ChoiceReason::NearestOverall))
}

/// The cluster nearest to `previous_centre` if it lies within `config.track_radius_m`.
pub fn track_cluster(
    clusters: &[Cluster],
    previous_centre: [f64; 2],
    config: &ChoiceConfig,
) -> Option<usize> {
    let d = |c: &Cluster| {
        (c.centre_in_odom[0] - previous_centre[0]).hypot(c.centre_in_odom[1] - previous_centre[1])
    };
    clusters
        .iter()
        .enumerate()
        .filter(|(_, c)| d(c) <= config.track_radius_m)
        .min_by(|(_, a), (_, b)| d(a).total_cmp(&d(b)))
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeSet;

    use vln_core::MapFrame;

    use super::*;

    const RES: f64 = 0.05;

    /// The centres of the 5 cm cells that the faces `faces` (indices of the rectangle's sides,
    /// 0 = the side from corner 0 to corner 1, ...) of a `size` rectangle at `centre` with `yaw`
    /// pass through: what a map holds of the faces a camera saw.
    fn seen_faces(centre: [f64; 2], size: [f64; 2], yaw_deg: f64, faces: &[usize]) -> Vec<[f64; 2]> {
        let frame = MapFrame::new(RES, 20.0, 20.0).unwrap();
        let (s, c) = yaw_deg.to_radians().sin_cos();
        let corner = |i: usize| {
            let [hx, hy] = [0.5 * size[0], 0.5 * size[1]];
            let [dx, dy] = [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]][i % 4];
            [centre[0] + c * dx - s * dy, centre[1] + s * dx + c * dy]
        };
        let mut cells = BTreeSet::new();
        for &f in faces {
            let (a, b) = (corner(f), corner(f + 1));
            for k in 0..=200 {
                let t = f64::from(k) / 200.0;
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                let cell = frame.cell_of(p);
                cells.insert((cell.col, cell.row));
            }
        }
        cells.into_iter().map(|(col, row)| frame.cell_centre_in_odom(Cell { col, row })).collect()
    }

    fn mean(cells: &[[f64; 2]]) -> [f64; 2] {
        let n = cells.len() as f64;
        [cells.iter().map(|p| p[0]).sum::<f64>() / n, cells.iter().map(|p| p[1]).sum::<f64>() / n]
    }

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    #[test]
    fn two_faces_at_a_corner_give_the_true_centre_at_any_yaw() {
        for yaw in [0.0, 10.0, 20.0, -15.0, 45.0, 70.0] {
            let truth = [5.3, 3.7];
            let cells = seen_faces(truth, [0.5, 0.5], yaw, &[0, 3]);
            let centre = footprint_centre(&cells);
            assert!(dist(centre, truth) < 0.04, "yaw {yaw}: {centre:?}");
            // The mean of the same cells sits on the corner's side.
            assert!(dist(mean(&cells), truth) > 0.12, "yaw {yaw}: mean {:?}", mean(&cells));
        }
    }

    #[test]
    fn a_long_object_seen_on_its_front_and_one_end_gives_its_centre() {
        // A 0.6 m x 2.6 m counter: its front face (x = 7.3) and its south end (y = 1.7).
        let truth = [7.6, 3.0];
        let cells = seen_faces(truth, [0.6, 2.6], 0.0, &[3, 0]);
        let centre = footprint_centre(&cells);
        assert!(dist(centre, truth) < 0.04, "{centre:?}");
        assert!(dist(mean(&cells), truth) > 0.3, "mean {:?}", mean(&cells));
    }

    #[test]
    fn one_face_alone_gives_that_faces_centre() {
        let truth = [7.6, 3.0];
        let cells = seen_faces(truth, [0.6, 2.6], 0.0, &[3]);
        let centre = footprint_centre(&cells);
        assert!(dist(centre, [7.3, 3.0]) < 0.04, "{centre:?}");
    }

    #[test]
    fn a_single_cell_is_its_own_centre_and_none_is_the_origin() {
        assert!(dist(footprint_centre(&[[1.025, -2.025]]), [1.025, -2.025]) < 1e-9);
        assert_eq!(footprint_centre(&[]), [0.0, 0.0]);
    }
}
