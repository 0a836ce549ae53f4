//! Grounding a macro-action on the map: the label query (through [`MapQuery`]), clustering, the
//! choice of the landmark instance, the spatial relation and the move out of obstacles.

use serde::{Deserialize, Serialize};
use vln_core::{OccupancyGrid, Pose2, QueryAnswer};
use vln_parser::MacroAction;

use crate::cluster::{
    choose_cluster, clearly_better, find_clusters_of, read_attribute, track_cluster, ChoiceReason, Cluster,
};
use crate::config::{GroundingMode, LocalizerConfig};
use crate::goals::{between_target, closest_pair, pure_motion_goal, relation_target, snap_goal, SpatialGoal};
use crate::labels::LabelList;
use crate::LocalizerError;

/// The mapper seen from the localizer: per-cell best label for a list of label strings, and the
/// scores of its first `scored` labels. The node implements it with the `/vln/vlmap/query` service
/// (text embeddings computed and cached on its side); tests implement it with hand-built grids.
pub trait MapQuery {
    /// The answer for `labels` (label indices in the answer refer to this slice), with every
    /// cell's score for `labels[..scored]`. Failures are reported as [`LocalizerError::Query`].
    fn query(&mut self, labels: &[String], scored: usize) -> Result<QueryAnswer, LocalizerError>;

    /// The text cosine of `phrase` with each of `labels`, from the same embeddings the query
    /// uses; `None` where there is no text encoder (hand-built answers): then no default label is
    /// taken for a synonym ([`LabelList::merge_synonyms`]).
    fn text_cosines(&mut self, phrase: &str, labels: &[String]) -> Result<Option<Vec<f32>>, LocalizerError> {
        let _ = (phrase, labels);
        Ok(None)
    }
}

/// A fixed answer, whatever the labels: for tests, benches and offline tools that built the
/// answer against a known label list.
#[derive(Debug, Clone)]
pub struct FixedAnswer(pub QueryAnswer);

impl MapQuery for FixedAnswer {
    fn query(&mut self, _labels: &[String], _scored: usize) -> Result<QueryAnswer, LocalizerError> {
        Ok(self.0.clone())
    }
}

/// One landmark as it was located for a goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LandmarkFix {
    /// The landmark phrase.
    pub landmark: String,
    /// All its clusters on the map.
    pub clusters: Vec<Cluster>,
    /// Index of the chosen cluster in `clusters`.
    pub chosen: usize,
    /// Why it was chosen.
    pub reason: ChoiceReason,
}

impl LandmarkFix {
    /// The chosen cluster.
    pub fn chosen_cluster(&self) -> Option<&Cluster> {
        self.clusters.get(self.chosen)
    }
}

/// The result of grounding one macro-action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Grounding {
    /// A waypoint (and the landmarks it was derived from, empty for pure motions).
    Goal {
        /// The waypoint.
        goal: SpatialGoal,
        /// The landmarks used, in the action's order.
        landmarks: Vec<LandmarkFix>,
    },
    /// Some landmark has no cluster on the map (yet).
    NotFound {
        /// The landmarks that were not found.
        missing: Vec<String>,
        /// Why, where there is more to say than "no cells": objects of the kind that were seen
        /// and refused ("2 chairs, none reads as red chair: ...").
        #[serde(default)]
        why: Vec<String>,
    },
}

/// A landmark's clusters on the map: the ones that are the landmark, and why the others of its
/// kind are not.
#[derive(Debug, Clone, PartialEq)]
pub struct LandmarkClusters {
    /// The clusters that are the landmark, largest first.
    pub accepted: Vec<Cluster>,
    /// The clusters of the landmark's kind that are not it (a chair that reads as green for "the
    /// red chair"), with their readings.
    pub refused: Vec<Cluster>,
}

impl LandmarkClusters {
    /// Why no cluster was accepted, when some were refused.
    pub fn why_refused(&self, landmark: &str) -> Option<String> {
        if !self.accepted.is_empty() || self.refused.is_empty() {
            return None;
        }
        let readings: Vec<String> = self
            .refused
            .iter()
            .map(|c| match &c.attribute {
                Some(a) => format!(
                    "at ({:.2}, {:.2}) reads as '{}' (margin {:+.3})",
                    c.centre_in_odom[0], c.centre_in_odom[1], a.best, a.margin
                ),
                None => format!(
                    "at ({:.2}, {:.2}) has no scores to read",
                    c.centre_in_odom[0], c.centre_in_odom[1]
                ),
            })
            .collect();
        Some(format!(
            "{} object(s) of the kind of '{landmark}' on the map, none reads as it: {}",
            self.refused.len(),
            readings.join("; ")
        ))
    }
}

/// The language-indexing localizer: stateless apart from its configuration.
#[derive(Debug, Clone)]
pub struct Localizer {
    config: LocalizerConfig,
}

/// The gap between two clusters' edges (centre distance less both radii), metres.
fn edge_gap(a: &Cluster, b: &Cluster) -> f64 {
    let centres =
        (a.centre_in_odom[0] - b.centre_in_odom[0]).hypot(a.centre_in_odom[1] - b.centre_in_odom[1]);
    centres - a.radius_m - b.radius_m
}

impl Localizer {
    /// A localizer with a checked configuration.
    pub fn new(config: LocalizerConfig) -> Result<Self, LocalizerError> {
        config.validate()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &LocalizerConfig {
        &self.config
    }

    /// The label list of a query for these landmarks (with the attribute contrasts of `evidence`
    /// grounding).
    pub fn label_list(&self, landmarks: &[&str]) -> Result<LabelList, LocalizerError> {
        match self.config.grounding {
            GroundingMode::Paper => LabelList::new(landmarks, &self.config.labels),
            GroundingMode::Evidence => LabelList::with_contrasts(landmarks, &self.config.labels),
        }
    }

    /// [`Localizer::label_list`], and in `evidence` grounding each landmark's synonyms among the
    /// default labels, from `query`'s text space (`labels.synonym_min_cosine`).
    pub fn label_list_for(
        &self,
        landmarks: &[&str],
        query: &mut dyn MapQuery,
    ) -> Result<LabelList, LocalizerError> {
        let mut list = self.label_list(landmarks)?;
        let min_cosine = self.config.labels.synonym_min_cosine;
        if self.config.grounding == GroundingMode::Evidence && min_cosine <= 1.0 {
            list.merge_synonyms(min_cosine, |kind, defaults| query.text_cosines(kind, defaults))?;
        }
        Ok(list)
    }

    /// The clusters of `landmark` (one of `labels`' landmarks) in `answer`: in `paper` grounding
    /// those of the cells it won; in `evidence` grounding, for a landmark with an attribute, the
    /// clusters of its kind, each accepted when it reads as the landmark by
    /// `choice.min_attribute_margin`.
    pub fn landmark_clusters(
        &self,
        answer: &QueryAnswer,
        labels: &LabelList,
        landmark: &str,
    ) -> Result<LandmarkClusters, LocalizerError> {
        let family = labels.family(landmark).ok_or_else(|| {
            LocalizerError::InvalidAction(format!("landmark '{landmark}' is not in the label list"))
        })?;
        let clusters = find_clusters_of(&answer.best, &family.members, &self.config.clustering)?;
        if family.variants.len() < 2 {
            return Ok(LandmarkClusters { accepted: clusters, refused: Vec::new() });
        }
        let min_margin = self.config.choice.min_attribute_margin;
        let (mut accepted, mut refused) = (Vec::new(), Vec::new());
        for mut c in clusters {
            c.attribute = read_attribute(&c, answer, &family.variants, labels.labels());
            if c.attribute.as_ref().is_some_and(|a| a.margin >= min_margin) {
                accepted.push(c);
            } else {
                refused.push(c);
            }
        }
        tracing::debug!(
            landmark,
            accepted = accepted.len(),
            refused = refused.len(),
            readings = ?accepted.iter().chain(&refused).map(|c| (c.centre_in_odom, c.attribute.clone())).collect::<Vec<_>>(),
            "landmark read against its attribute variants"
        );
        Ok(LandmarkClusters { accepted, refused })
    }

    /// "Where is X?": every cluster of `label` on the map, nearest to `pose` first.
    pub fn where_is(
        &self,
        label: &str,
        pose: Pose2,
        query: &mut dyn MapQuery,
    ) -> Result<Vec<Cluster>, LocalizerError> {
        Ok(self.where_is_explained(label, pose, query)?.0)
    }

    /// [`Localizer::where_is`], and when nothing is found but objects of the kind were refused,
    /// why ([`LandmarkClusters::why_refused`]).
    pub fn where_is_explained(
        &self,
        label: &str,
        pose: Pose2,
        query: &mut dyn MapQuery,
    ) -> Result<(Vec<Cluster>, Option<String>), LocalizerError> {
        let labels = self.label_list_for(&[label], query)?;
        let answer = query.query(labels.labels(), labels.scored_count())?;
        let found = self.landmark_clusters(&answer, &labels, label)?;
        let why = found.why_refused(label);
        let mut clusters = found.accepted;
        clusters.sort_by(|a, b| a.distance_from(pose).total_cmp(&b.distance_from(pose)));
        Ok((clusters, why))
    }

    /// Grounds `action` seen from `viewpoint`, querying the map only for landmark actions.
    /// `tracked` holds, per landmark of the action, the centre chosen earlier in the same step (so
    /// the goal follows the same object as the map improves); pass `&[]` at a step's start.
    pub fn ground(
        &self,
        action: &MacroAction,
        viewpoint: Pose2,
        occupancy: Option<&OccupancyGrid>,
        tracked: &[Option<[f64; 2]>],
        query: &mut dyn MapQuery,
    ) -> Result<Grounding, LocalizerError> {
        if let Some(goal) = pure_motion_goal(action, viewpoint)? {
            return Ok(Grounding::Goal { goal, landmarks: Vec::new() });
        }
        let names = action.landmarks();
        let labels = self.label_list_for(&names, query)?;
        let answer = query.query(labels.labels(), labels.scored_count())?;
        self.ground_on(action, viewpoint, occupancy, tracked, &answer, &labels)
    }

    /// The pure part of [`Localizer::ground`] for an answer already at hand.
    pub fn ground_on(
        &self,
        action: &MacroAction,
        viewpoint: Pose2,
        occupancy: Option<&OccupancyGrid>,
        tracked: &[Option<[f64; 2]>],
        answer: &QueryAnswer,
        labels: &LabelList,
    ) -> Result<Grounding, LocalizerError> {
        if let Some(goal) = pure_motion_goal(action, viewpoint)? {
            return Ok(Grounding::Goal { goal, landmarks: Vec::new() });
        }
        let names = action.landmarks();
        let mut per_landmark: Vec<Vec<Cluster>> = Vec::with_capacity(names.len());
        let mut missing = Vec::new();
        let mut why = Vec::new();
        for name in &names {
            let found = self.landmark_clusters(answer, labels, name)?;
            if found.accepted.is_empty() {
                missing.push((*name).to_owned());
                why.extend(found.why_refused(name));
            }
            per_landmark.push(found.accepted);
        }
        let between = matches!(action, MacroAction::MoveInBetween { .. });
        let same_label =
            between && names.len() == 2 && labels.landmark_index(names[0]) == labels.landmark_index(names[1]);
        if same_label && missing.is_empty() && per_landmark.first().is_some_and(|c| c.len() < 2) {
            // "Between the chairs" needs two of them.
            missing.push(names[0].to_owned());
        }
        if !missing.is_empty() {
            tracing::debug!(?missing, ?why, "landmark not found on the map");
            return Ok(Grounding::NotFound { missing, why });
        }
        let choice = &self.config.choice;
        let regrounding = self.config.grounding == GroundingMode::Evidence;
        // The cluster followed so far, unless the rule now clearly prefers another (`evidence`).
        let follow = |clusters: &[Cluster], prev: [f64; 2]| -> Option<(usize, ChoiceReason)> {
            let j = track_cluster(clusters, prev, choice)?;
            if regrounding {
                if let Some((k, _)) = choose_cluster(clusters, viewpoint, choice) {
                    if k != j && clearly_better(&clusters[k], &clusters[j], viewpoint, choice) {
                        tracing::info!(
                            from = ?clusters[j].centre_in_odom,
                            to = ?clusters[k].centre_in_odom,
                            "landmark re-grounded: the map now shows a clearly better choice"
                        );
                        return Some((k, ChoiceReason::Regrounded));
                    }
                }
            }
            Some((j, ChoiceReason::Tracked))
        };
        // "Between": the pair is kept while both are still there (the pair rule is its own).
        let pick = |i: usize, clusters: &[Cluster]| -> Option<(usize, ChoiceReason)> {
            if let Some(Some(prev)) = tracked.get(i) {
                if let Some(j) = track_cluster(clusters, *prev, choice) {
                    return Some((j, ChoiceReason::Tracked));
                }
            }
            choose_cluster(clusters, viewpoint, choice)
        };
        let mut fixes = Vec::with_capacity(names.len());
        let goal = if let (MacroAction::MoveInBetween { .. }, [a, b]) = (action, per_landmark.as_slice()) {
            let tracked_both = tracked.len() == 2 && tracked.iter().all(Option::is_some);
            let (ia, ib, reason) = match (tracked_both, pick(0, a), pick(1, b)) {
                (true, Some((ia, ChoiceReason::Tracked)), Some((ib, ChoiceReason::Tracked))) => {
                    (ia, ib, ChoiceReason::Tracked)
                }
                _ => {
                    let (ia, ib) = closest_pair(a, b, same_label)
                        .ok_or_else(|| LocalizerError::InvalidAction("no pair of landmarks".into()))?;
                    (ia, ib, ChoiceReason::NearestOverall)
                }
            };
            let goal = between_target(&a[ia], &b[ib]);
            fixes.push(LandmarkFix {
                landmark: names[0].to_owned(),
                clusters: a.clone(),
                chosen: ia,
                reason,
            });
            fixes.push(LandmarkFix {
                landmark: names[1].to_owned(),
                clusters: b.clone(),
                chosen: ib,
                reason,
            });
            goal
        } else {
            let mut per_landmark = per_landmark.into_iter();
            let clusters = per_landmark.next().unwrap_or_default();
            let references = per_landmark.next();
            let tracked_choice = tracked.first().copied().flatten().and_then(|prev| {
                if references.is_some() {
                    track_cluster(&clusters, prev, choice).map(|j| (j, ChoiceReason::Tracked))
                } else {
                    follow(&clusters, prev)
                }
            });
            let (i, reason) = match (&references, tracked_choice) {
                (_, Some(t)) => t,
                // "The chair near the table": of the chairs, the one nearest to a table, if it is
                // next to one; else the chair meant is not on the map yet (keep looking).
                (Some(refs), None) => match closest_pair(&clusters, refs, false) {
                    Some((i, j)) if edge_gap(&clusters[i], &refs[j]) <= choice.near_max_gap_m => {
                        (i, ChoiceReason::NearReference)
                    }
                    _ => {
                        let missing = format!("{} near {}", names[0], names.get(1).copied().unwrap_or(""));
                        tracing::debug!(%missing, "no landmark next to its reference on the map");
                        return Ok(Grounding::NotFound { missing: vec![missing], why: Vec::new() });
                    }
                },
                (None, None) => choose_cluster(&clusters, viewpoint, choice)
                    .ok_or_else(|| LocalizerError::InvalidAction("no cluster to choose".into()))?,
            };
            let goal = relation_target(action, viewpoint, &clusters[i], &self.config.goals)?;
            let chosen = clusters[i].clone();
            fixes.push(LandmarkFix { landmark: names[0].to_owned(), clusters, chosen: i, reason });
            if let (Some(refs), Some(name)) = (references, names.get(1)) {
                let j = closest_pair(std::slice::from_ref(&chosen), &refs, false).map_or(0, |(_, j)| j);
                tracing::debug!(
                    landmark = names[0],
                    reference = name,
                    chosen = ?chosen.centre_in_odom,
                    reference_centre = ?refs.get(j).map(|c| c.centre_in_odom),
                    references = refs.len(),
                    "landmark chosen by its reference"
                );
                fixes.push(LandmarkFix {
                    landmark: (*name).to_owned(),
                    clusters: refs,
                    chosen: j,
                    reason: ChoiceReason::NearReference,
                });
            }
            goal
        };
        let goal = match occupancy {
            Some(occ) => snap_goal(goal, occ, &self.config.goals)?,
            None => goal,
        };
        tracing::trace!(
            target_x = goal.target_in_odom[0],
            target_y = goal.target_in_odom[1],
            "grounded landmark goal"
        );
        Ok(Grounding::Goal { goal, landmarks: fixes })
    }
}
