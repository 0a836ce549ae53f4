//! The one typed configuration of the localizer core: label list, clustering, cluster choice,
//! spatial goals and plan execution. Every field has its default written once, in the `Default`
//! impls below, and unknown fields are rejected so a typo in a config file is an error.

use serde::{Deserialize, Serialize};

use crate::labels::MATTERPORT_40;
use crate::LocalizerError;

/// Everything the localizer core can be tuned with (each section's `Default` holds its defaults).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizerConfig {
    /// How a landmark's object is found on the map: ours (`evidence`) or the paper's (`paper`).
    pub grounding: GroundingMode,
    /// The label list sent to the mapper.
    pub labels: LabelConfig,
    /// DBSCAN over the cells that won for a landmark.
    pub clustering: ClusterConfig,
    /// Which cluster is "the" landmark.
    pub choice: ChoiceConfig,
    /// Where each macro-action puts its waypoint.
    pub goals: GoalConfig,
    /// Plan sequencing, step completion and the search behaviour.
    pub executor: ExecutorConfig,
    /// Frontier exploration when the look-around does not find a landmark.
    pub explore: ExploreConfig,
}

/// How a landmark is grounded on the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroundingMode {
    /// The paper's (VLMaps): the cells whose best label is the landmark phrase, DBSCAN, and the
    /// nearest cluster in front. Kept as the baseline.
    Paper,
    /// Ours: as `paper` for a plain noun; a landmark with an attribute of
    /// `labels.attribute_groups` ("the red chair") is found among the clusters of its noun's
    /// cells (the cells won by the noun or any of its attribute variants), each read by the mean
    /// of its cells' scores for the variants: only a cluster that reads as the landmark's own
    /// attribute by at least `choice.min_attribute_margin` is that landmark, and when none does
    /// the landmark is not found (with the reason), however many of the noun are on the map.
    #[default]
    Evidence,
}

/// The label list `[landmark(s)..., default labels..., other]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelConfig {
    /// Labels that compete with the landmark for every cell (so a "chair" cell is not won by the
    /// landmark "table" only because nothing else was asked for).
    pub default_labels: Vec<String>,
    /// The catch-all label appended last.
    pub other_label: String,
    /// Groups of attributes that tell objects of one kind apart (`evidence` grounding): a landmark
    /// whose first word is in a group is read against the same noun with each other word of the
    /// group. Synonyms must not share a group (they would tie).
    pub attribute_groups: Vec<Vec<String>>,
    /// `evidence` grounding: a default label at least this close to the landmark's kind in text
    /// space (cosine of the two embeddings) names the same object ("sofa" for "couch"), and its
    /// cells count as the landmark's. Compounds of a default ("coffee table" for "table", 0.976 with
    /// the lexical stand-in) and near kinds ("armchair" for "chair", 0.913) must stay below it; the
    /// stand-in puts one WordNet synset's words at 1.0. Real CLIP compresses both: measure its pairs
    /// before lowering this. Above 1 turns it off.
    pub synonym_min_cosine: f32,
}

/// DBSCAN parameters, in metres and cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClusterConfig {
    /// DBSCAN neighbourhood radius, metres (between cell centres).
    pub eps_m: f64,
    /// DBSCAN core-point threshold: cells (the cell itself included) within `eps_m`; at least 2.
    pub min_points: usize,
    /// Clusters with fewer cells than this are dropped as noise. With the mapper's depth filter
    /// (on by default) an object's seen face is about one cell thick, so a 0.5 m face is about
    /// 10 cells.
    pub min_cluster_cells: usize,
    /// Cells whose best score is below this do not count for the landmark (-1 keeps all).
    pub min_score: f32,
}

/// How the landmark cluster is chosen among several.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChoiceConfig {
    /// Half-angle of the cone in front of the robot, degrees: the nearest cluster inside it wins;
    /// when none is inside, the nearest overall.
    pub front_cone_half_angle_deg: f64,
    /// While a step runs, the landmark is re-grounded on the cluster nearest to the one chosen
    /// before if it lies within this distance, metres, so the target does not jump between objects.
    pub track_radius_m: f64,
    /// "The chair near the table": the largest gap, metres, between a landmark cluster's edge and
    /// its reference's for the landmark to count as next to it. A chair pulled up to a table is
    /// within 0.3 m; furniture grouped together in a room, within about a metre.
    pub near_max_gap_m: f64,
    /// `evidence` grounding: how much better, in mean cosine over its cells, a cluster must read
    /// as the landmark's attribute than as any other of the group to be that landmark. LSeg-like
    /// features put a colour's margin at about 0.01 on an object's own cells.
    pub min_attribute_margin: f32,
    /// While a step runs, the followed cluster is given up for another only when the choice rule
    /// prefers the other clearly: in the front cone where the followed one is not, or nearer to
    /// the step's viewpoint by more than this, metres (hysteresis: clusters grow and shift as the
    /// map fills, and the goal must not jump between objects on noise). Negative: never switch.
    pub switch_margin_m: f64,
}

/// Where the spatial goals go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalConfig {
    /// `move_to`: gap between the landmark's extent and the waypoint, metres.
    pub move_to_standoff_m: f64,
    /// `move_to_left` / `move_to_right`: gap beside the landmark's extent, metres.
    pub side_clearance_m: f64,
    /// `move_to_front`: gap between the landmark's extent and the waypoint, towards the robot, metres.
    pub front_distance_m: f64,
    /// `move_to_back`: gap beyond the landmark's extent, metres.
    pub back_distance_m: f64,
    /// A waypoint is moved to the nearest free cell that has no obstacle within this radius, metres
    /// (about the robot's radius), when such a cell exists; else to the nearest free cell.
    pub obstacle_clearance_m: f64,
    /// How far the nearest free cell is searched for, metres.
    pub free_search_radius_m: f64,
    /// Also move waypoints that fall on never-observed cells (off by default: the far side of a
    /// landmark is often unobserved when the step starts).
    pub snap_unknown: bool,
}

/// Plan execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    /// A position goal is reached within this distance, metres. Keep it below half the
    /// controller's forward step (0.25 m): above that, a pure motion of n steps finishes one step
    /// short (the eval measured 0.25 m errors on "move forward 1 m" with 0.25).
    pub position_tolerance_m: f64,
    /// A heading goal (turns, face) is reached within this angle, degrees. Keep it above half the
    /// controller's turn increment (15 deg) or turns can never finish by tolerance alone.
    pub heading_tolerance_deg: f64,
    /// A step fails when it has not finished after this many updates. Counted anew whenever the
    /// step's goal changes kind: the look-around, each drive to a frontier and the look-around
    /// there (bounded by `explore`'s budgets), and the landmark's goal once it is found.
    pub max_updates_per_step: u32,
    /// A step fails when it has not finished after this long, seconds (counted as the updates).
    pub step_timeout_s: f64,
    /// When a landmark is not found, the robot turns in place by this much per look, degrees
    /// (positive = left).
    pub search_turn_deg: f64,
    /// Looks before the step fails with "not found".
    pub search_max_turns: u32,
    /// After each look's heading is reached, the robot holds it this long, seconds, before the
    /// map is searched again: the mapper (and an encoder slower than the camera) must first fuse
    /// what the camera sees there. Set it above the encoder's latency on a real robot.
    pub search_settle_s: f64,
}

/// The largest `explore.squeeze_cost`.
pub const MAX_SQUEEZE_COST: f64 = 100.0;

/// Frontier exploration ([`crate::explore`]): when a landmark is still not on the map after the
/// look-around, drive to the best frontier, look around there, and repeat until the landmark is
/// grounded or a budget is spent. Off, the robot only looks around in place (the paper's
/// behaviour, the baseline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExploreConfig {
    /// Explore after a failed look-around; `false`: fail "not found" there (the paper).
    pub enabled: bool,
    /// The robot's centre keeps this far from obstacles on the paths to frontiers, metres: at least
    /// the controller's inflation (`vln_controller`'s footprint radius plus margin, 0.24 m), or it
    /// is sent to frontiers its planner finds unreachable (the Kobuki's radius is 0.18 m).
    pub robot_radius_m: f64,
    /// Paths may pass closer to obstacles than `robot_radius_m`, down to this, metres (the
    /// Kobuki's radius, 0.18 m), at `squeeze_cost` times the cost: a 0.9 m doorway whose mapped
    /// edges are a few noisy cells thick leaves no room at `robot_radius_m`.
    pub min_clearance_m: f64,
    /// Cost factor of a path cell closer to an obstacle than `robot_radius_m` (1 to 100).
    pub squeeze_cost: f64,
    /// Frontier pieces shorter than this are holes in the floor's coverage, not openings, metres.
    pub min_frontier_m: f64,
    /// Cost of a metre of path to a frontier.
    pub distance_weight: f64,
    /// Value of a square metre of never-observed area within `gain_radius_m` of a frontier.
    pub gain_weight: f64,
    /// Radius of the unknown area counted for a frontier, metres (about the depth range's half).
    pub gain_radius_m: f64,
    /// Value of one cell the landmark won without making an object, near a frontier.
    pub semantic_weight: f64,
    /// How near a frontier such a cell counts, metres.
    pub semantic_radius_m: f64,
    /// A visited frontier, or one the controller could not reach, keeps frontiers whose target is
    /// within this of it out, metres.
    pub blacklist_radius_m: f64,
    /// Give up after visiting this many frontiers in one step.
    pub max_frontiers: u32,
    /// Give up after driving this far while exploring in one step, metres.
    pub max_distance_m: f64,
    /// Looks (of `executor.search_turn_deg`) on arrival at a frontier: the most there are (with
    /// `look_toward_unknown`) or all of them (without).
    pub looks_on_arrival: u32,
    /// On arrival, look only at the headings (of the `looks_on_arrival` around) whose view would
    /// show at least `min_look_gain_m2` of never-observed area (rays over the map, `view_fov_deg`
    /// wide, to `view_range_m`, stopped by obstacles), turning the shorter side first; `false`: a
    /// full look-around of `looks_on_arrival`. Off by default: on the multi-room tasks it saved
    /// turns but saw less, drove farther and found fewer landmarks (README, Table IV).
    pub look_toward_unknown: bool,
    /// The depth camera's horizontal field of view, degrees (D435 depth: 87).
    pub view_fov_deg: f64,
    /// How far a look counts as seeing, metres (below the mapper's `max_depth_m`, 3.5 m, where
    /// the D435's depth is still fused).
    pub view_range_m: f64,
    /// A heading that would show less never-observed area than this is not looked at, m^2.
    pub min_look_gain_m2: f64,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            robot_radius_m: 0.25,
            min_clearance_m: 0.18,
            squeeze_cost: 3.0,
            min_frontier_m: 0.4,
            distance_weight: 1.0,
            gain_weight: 1.0,
            gain_radius_m: 1.5,
            semantic_weight: 1.0,
            semantic_radius_m: 1.5,
            blacklist_radius_m: 0.5,
            max_frontiers: 12,
            max_distance_m: 80.0,
            looks_on_arrival: 12,
            look_toward_unknown: false,
            view_fov_deg: 87.0,
            view_range_m: 3.0,
            min_look_gain_m2: 0.5,
        }
    }
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            default_labels: MATTERPORT_40.iter().map(|s| (*s).to_owned()).collect(),
            other_label: "other".to_owned(),
            attribute_groups: [
                &[
                    "red", "orange", "yellow", "green", "blue", "purple", "pink", "brown", "black", "white",
                    "grey",
                ][..],
                &["wooden", "metal", "glass", "plastic", "leather"][..],
            ]
            .iter()
            .map(|g| g.iter().map(|a| (*a).to_owned()).collect())
            .collect(),
            synonym_min_cosine: 0.99,
        }
    }
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self { eps_m: 0.12, min_points: 4, min_cluster_cells: 10, min_score: -1.0 }
    }
}

impl Default for ChoiceConfig {
    fn default() -> Self {
        Self {
            front_cone_half_angle_deg: 45.0,
            track_radius_m: 1.0,
            near_max_gap_m: 1.2,
            min_attribute_margin: 0.0,
            switch_margin_m: 0.5,
        }
    }
}

impl Default for GoalConfig {
    fn default() -> Self {
        Self {
            move_to_standoff_m: 0.35,
            side_clearance_m: 0.5,
            front_distance_m: 0.75,
            back_distance_m: 0.5,
            obstacle_clearance_m: 0.2,
            free_search_radius_m: 2.0,
            snap_unknown: false,
        }
    }
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        Self {
            position_tolerance_m: 0.12,
            heading_tolerance_deg: 10.0,
            max_updates_per_step: 300,
            step_timeout_s: 300.0,
            search_turn_deg: 30.0,
            search_max_turns: 12,
            search_settle_s: 1.0,
        }
    }
}

fn positive(name: &str, v: f64) -> Result<(), LocalizerError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(LocalizerError::InvalidConfig(format!("{name} must be positive and finite, got {v}")))
    }
}

fn non_negative(name: &str, v: f64) -> Result<(), LocalizerError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(LocalizerError::InvalidConfig(format!("{name} must be >= 0 and finite, got {v}")))
    }
}

impl LocalizerConfig {
    /// Checks the values that serde cannot: ranges, non-empty labels.
    pub fn validate(&self) -> Result<(), LocalizerError> {
        let bad = |m: String| Err(LocalizerError::InvalidConfig(m));
        if self.labels.other_label.trim().is_empty() {
            return bad("labels.other_label must not be empty".into());
        }
        if self.labels.default_labels.iter().any(|l| l.trim().is_empty()) {
            return bad("labels.default_labels must not contain empty labels".into());
        }
        if self.labels.attribute_groups.iter().flatten().any(|a| a.trim().is_empty() || a.contains(' ')) {
            return bad("labels.attribute_groups must hold single words".into());
        }
        if !self.choice.switch_margin_m.is_finite() {
            return bad(format!(
                "choice.switch_margin_m must be finite, got {}",
                self.choice.switch_margin_m
            ));
        }
        if !(self.labels.synonym_min_cosine.is_finite() && self.labels.synonym_min_cosine > 0.0) {
            return bad(format!(
                "labels.synonym_min_cosine must be positive and finite, got {}",
                self.labels.synonym_min_cosine
            ));
        }
        if !self.choice.min_attribute_margin.is_finite() {
            return bad(format!(
                "choice.min_attribute_margin must be finite, got {}",
                self.choice.min_attribute_margin
            ));
        }
        let c = &self.clustering;
        positive("clustering.eps_m", c.eps_m)?;
        if c.min_points < 2 {
            return bad(format!("clustering.min_points must be at least 2, got {}", c.min_points));
        }
        if !(c.min_score.is_finite()) {
            return bad(format!("clustering.min_score must be finite, got {}", c.min_score));
        }
        let cone = self.choice.front_cone_half_angle_deg;
        if !(cone.is_finite() && cone > 0.0 && cone <= 180.0) {
            return bad(format!("choice.front_cone_half_angle_deg must be in (0, 180], got {cone}"));
        }
        non_negative("choice.track_radius_m", self.choice.track_radius_m)?;
        non_negative("choice.near_max_gap_m", self.choice.near_max_gap_m)?;
        let g = &self.goals;
        non_negative("goals.move_to_standoff_m", g.move_to_standoff_m)?;
        non_negative("goals.side_clearance_m", g.side_clearance_m)?;
        non_negative("goals.front_distance_m", g.front_distance_m)?;
        non_negative("goals.back_distance_m", g.back_distance_m)?;
        non_negative("goals.obstacle_clearance_m", g.obstacle_clearance_m)?;
        non_negative("goals.free_search_radius_m", g.free_search_radius_m)?;
        let e = &self.executor;
        positive("executor.position_tolerance_m", e.position_tolerance_m)?;
        positive("executor.heading_tolerance_deg", e.heading_tolerance_deg)?;
        positive("executor.step_timeout_s", e.step_timeout_s)?;
        non_negative("executor.search_settle_s", e.search_settle_s)?;
        let x = &self.explore;
        non_negative("explore.robot_radius_m", x.robot_radius_m)?;
        non_negative("explore.min_clearance_m", x.min_clearance_m)?;
        // Above 100 a squeezed cell is as good as closed (set min_clearance_m to robot_radius_m
        // for that); the search's bucket ring grows with it.
        if !(x.squeeze_cost.is_finite() && (1.0..=MAX_SQUEEZE_COST).contains(&x.squeeze_cost)) {
            return bad(format!(
                "explore.squeeze_cost must be in [1, {MAX_SQUEEZE_COST}], got {}",
                x.squeeze_cost
            ));
        }
        positive("explore.min_frontier_m", x.min_frontier_m)?;
        non_negative("explore.distance_weight", x.distance_weight)?;
        non_negative("explore.gain_weight", x.gain_weight)?;
        non_negative("explore.gain_radius_m", x.gain_radius_m)?;
        non_negative("explore.semantic_weight", x.semantic_weight)?;
        non_negative("explore.semantic_radius_m", x.semantic_radius_m)?;
        non_negative("explore.blacklist_radius_m", x.blacklist_radius_m)?;
        positive("explore.max_distance_m", x.max_distance_m)?;
        if !(x.view_fov_deg.is_finite() && x.view_fov_deg > 0.0 && x.view_fov_deg <= 360.0) {
            return bad(format!("explore.view_fov_deg must be in (0, 360], got {}", x.view_fov_deg));
        }
        positive("explore.view_range_m", x.view_range_m)?;
        non_negative("explore.min_look_gain_m2", x.min_look_gain_m2)?;
        if e.max_updates_per_step == 0 {
            return bad("executor.max_updates_per_step must be at least 1".into());
        }
        if !(e.search_turn_deg.is_finite() && e.search_turn_deg != 0.0 && e.search_turn_deg.abs() <= 180.0) {
            return bad(format!(
                "executor.search_turn_deg must be non-zero and within +-180, got {}",
                e.search_turn_deg
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip_through_json() {
        let cfg = LocalizerConfig::default();
        cfg.validate().unwrap();
        let text = serde_json::to_string(&cfg).unwrap();
        let back: LocalizerConfig = serde_json::from_str(&text).unwrap();
        assert_eq!(back, cfg);
        assert_eq!(cfg.labels.default_labels.len(), 40);
    }

    #[test]
    fn partial_config_fills_defaults_and_unknown_fields_are_rejected() {
        let cfg: LocalizerConfig = serde_json::from_str(
            r#"{"clustering": {"eps_m": 0.2}, "choice": {"front_cone_half_angle_deg": 30}}"#,
        )
        .unwrap();
        assert_eq!(cfg.clustering.eps_m, 0.2);
        assert_eq!(cfg.clustering.min_points, ClusterConfig::default().min_points);
        assert_eq!(cfg.choice.front_cone_half_angle_deg, 30.0);
        let err = serde_json::from_str::<LocalizerConfig>(r#"{"clustering": {"epsilon": 0.2}}"#).unwrap_err();
        assert!(err.to_string().contains("epsilon"), "{err}");
    }

    #[test]
    fn out_of_range_values_are_rejected_with_the_field_name() {
        let mut cfg = LocalizerConfig::default();
        cfg.clustering.min_points = 1;
        assert!(cfg.validate().unwrap_err().to_string().contains("min_points"));
        let mut cfg = LocalizerConfig::default();
        cfg.choice.front_cone_half_angle_deg = 0.0;
        assert!(cfg.validate().unwrap_err().to_string().contains("front_cone"));
        let mut cfg = LocalizerConfig::default();
        cfg.executor.search_turn_deg = 0.0;
        assert!(cfg.validate().unwrap_err().to_string().contains("search_turn_deg"));
        let mut cfg = LocalizerConfig::default();
        cfg.clustering.eps_m = f64::NAN;
        assert!(cfg.validate().unwrap_err().to_string().contains("eps_m"));
    }
}
