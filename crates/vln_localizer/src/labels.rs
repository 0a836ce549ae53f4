//! The label list of a query: the landmark(s) first, then the default labels that compete with
//! them for every cell, then the catch-all. Per-cell argmax over this list (done by the mapper) is
//! what makes a cell "won" by the landmark.

use serde::{Deserialize, Serialize};

use crate::config::LabelConfig;
use crate::LocalizerError;

/// The 40 Matterport3D categories (mpcat40), VLMaps' default label list (`vln_core::MATTERPORT_40`).
pub use vln_core::MATTERPORT_40;

/// A query's label list; the landmarks are its first entries, then the labels each landmark must
/// be told apart from (whose per-cell scores the query also returns), then the default labels.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelList {
    labels: Vec<String>,
    landmarks: usize,
    scored: usize,
    /// The default labels' indices (the candidates for synonyms), without the catch-all.
    defaults: std::ops::Range<usize>,
    families: Vec<Family>,
}

/// The labels of one landmark in a query.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Family {
    /// The labels whose cells are the landmark's kind of object: the phrase, and for an
    /// attributed landmark ("red chair") its noun ("chair") and the noun with each other attribute
    /// of the group ("green chair", "blue chair", ...).
    pub members: Vec<u16>,
    /// The attribute variants whose scores tell one object of the kind from another, the
    /// landmark's own first; only the landmark for a landmark without an attribute. All of them
    /// are among the query's scored labels.
    pub variants: Vec<u16>,
    /// The label naming the landmark's kind: its noun for an attributed landmark, else the
    /// landmark itself.
    pub kind: u16,
    /// Default labels taken for the landmark's kind under another name ("sofa" for "couch",
    /// [`LabelList::merge_synonyms`]); they are members too.
    pub synonyms: Vec<u16>,
}

fn normalise(label: &str) -> String {
    label.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

/// A landmark's attribute and noun, if its first word is in one of `groups` and a noun follows:
/// `("red", "chair", the colour group)`.
fn split_attribute<'a>(
    landmark: &'a str,
    groups: &'a [Vec<String>],
) -> Option<(&'a str, &'a str, &'a [String])> {
    let (first, noun) = landmark.split_once(' ')?;
    let group = groups.iter().find(|g| g.iter().any(|a| normalise(a) == first))?;
    Some((first, noun, group.as_slice()))
}

impl LabelList {
    /// The paper's list (VLMaps): `[landmarks..., default labels without the landmarks..., other]`.
    /// Landmarks are trimmed, lower-cased and whitespace-collapsed; a default label equal to a
    /// landmark is left out so the landmark does not compete with itself; duplicates among the
    /// landmarks are kept once.
    pub fn new(landmarks: &[&str], config: &LabelConfig) -> Result<Self, LocalizerError> {
        Self::build(landmarks, config, false)
    }

    /// [`LabelList::new`] with each attributed landmark's contrasts after the landmarks: its noun
    /// and the noun with every other attribute of its group (`config.attribute_groups`), so that
    /// "the red chair" is read against "green chair", "blue chair", ... on the chairs' own cells.
    pub fn with_contrasts(landmarks: &[&str], config: &LabelConfig) -> Result<Self, LocalizerError> {
        Self::build(landmarks, config, true)
    }

    fn build(landmarks: &[&str], config: &LabelConfig, contrasts: bool) -> Result<Self, LocalizerError> {
        let mut labels: Vec<String> = Vec::new();
        for landmark in landmarks {
            let l = normalise(landmark);
            if l.is_empty() {
                return Err(LocalizerError::EmptyLandmark);
            }
            if !labels.contains(&l) {
                labels.push(l);
            }
        }
        if labels.is_empty() {
            return Err(LocalizerError::EmptyLandmark);
        }
        let n_landmarks = labels.len();
        // Per landmark: its variants and its other members, as label strings.
        let mut named: Vec<(Vec<String>, Vec<String>)> = Vec::with_capacity(n_landmarks);
        for landmark in labels.clone() {
            let split = if contrasts { split_attribute(&landmark, &config.attribute_groups) } else { None };
            let Some((attribute, noun, group)) = split else {
                named.push((vec![landmark], Vec::new()));
                continue;
            };
            let mut variants = vec![landmark.clone()];
            for a in group.iter().map(|a| normalise(a)) {
                if a != attribute && !a.is_empty() {
                    variants.push(format!("{a} {noun}"));
                }
            }
            for v in &variants {
                if !labels.contains(v) {
                    labels.push(v.clone());
                }
            }
            named.push((variants, vec![noun.to_owned()]));
        }
        // Scores are only read to tell attribute variants apart: none asked when there are none.
        let scored = if named.iter().any(|(variants, _)| variants.len() > 1) { labels.len() } else { 0 };
        // The nouns only compete for the cells (their scores are never read): after the scored
        // labels, when they are not defaults already.
        for (_, nouns) in &named {
            for noun in nouns {
                if !labels.contains(noun) {
                    labels.push(noun.clone());
                }
            }
        }
        let defaults_from = labels.len();
        for default in config.default_labels.iter().map(|d| normalise(d)) {
            if !default.is_empty() && !labels.contains(&default) {
                labels.push(default);
            }
        }
        let defaults_to = labels.len();
        let other = normalise(&config.other_label);
        if !other.is_empty() && !labels.contains(&other) {
            labels.push(other);
        }
        if labels.len() > vln_core::MAX_QUERY_LABELS {
            return Err(LocalizerError::TooManyLabels(labels.len()));
        }
        let index = |name: &str| labels.iter().position(|x| x == name).map(|i| i as u16);
        let families = named
            .iter()
            .map(|(variants, nouns)| {
                let variants: Vec<u16> = variants.iter().filter_map(|v| index(v)).collect();
                let mut members = variants.clone();
                members.extend(nouns.iter().filter_map(|n| index(n)));
                let kind = nouns.first().and_then(|n| index(n)).unwrap_or(variants[0]);
                Family { members, variants, kind, synonyms: Vec::new() }
            })
            .collect();
        Ok(Self { labels, landmarks: n_landmarks, scored, defaults: defaults_from..defaults_to, families })
    }

    /// Takes for each landmark's kind every default label at least `min_cosine` from it in text
    /// space: the same object under another name ("sofa" on the map, "couch" asked), whose cells
    /// then count as the landmark's. `cosines(kind, defaults)` gives the kind's text cosine with
    /// each default label; `None` (no text space known, as for a hand-built map) merges nothing.
    /// A compound of the kind ("coffee table" for "table") must stay below `min_cosine`.
    pub fn merge_synonyms<F>(&mut self, min_cosine: f32, mut cosines: F) -> Result<(), LocalizerError>
    where
        F: FnMut(&str, &[String]) -> Result<Option<Vec<f32>>, LocalizerError>,
    {
        let defaults = &self.labels[self.defaults.clone()];
        if defaults.is_empty() {
            return Ok(());
        }
        for family in &mut self.families {
            let kind = &self.labels[usize::from(family.kind)];
            let Some(cos) = cosines(kind, defaults)? else {
                return Ok(());
            };
            if cos.len() != defaults.len() {
                return Err(LocalizerError::Query(format!(
                    "{} text cosines for {} default labels",
                    cos.len(),
                    defaults.len()
                )));
            }
            for (offset, &c) in cos.iter().enumerate() {
                let Ok(index) = u16::try_from(self.defaults.start + offset) else { break };
                if c >= min_cosine && !family.members.contains(&index) {
                    tracing::debug!(
                        kind = kind.as_str(),
                        synonym = self.labels[usize::from(index)].as_str(),
                        cosine = c,
                        "a default label names the landmark's kind"
                    );
                    family.members.push(index);
                    family.synonyms.push(index);
                }
            }
        }
        Ok(())
    }

    /// The synonyms of a landmark taken from the default labels, by name.
    pub fn synonyms_of(&self, landmark: &str) -> Vec<&str> {
        self.family(landmark)
            .map(|f| f.synonyms.iter().map(|&i| self.labels[usize::from(i)].as_str()).collect())
            .unwrap_or_default()
    }

    /// All labels, in query order (this is what the text encoder and the mapper get).
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// How many of the first labels are landmarks.
    pub fn landmark_count(&self) -> usize {
        self.landmarks
    }

    /// How many of the first labels need their per-cell scores in the answer (the landmarks and
    /// their contrasts; 0 when no landmark has an attribute to tell apart).
    pub fn scored_count(&self) -> usize {
        self.scored
    }

    /// The label index of a landmark phrase, if it is one of this list's landmarks.
    pub fn landmark_index(&self, landmark: &str) -> Option<u16> {
        let l = normalise(landmark);
        self.labels[..self.landmarks].iter().position(|x| *x == l).and_then(|i| u16::try_from(i).ok())
    }

    /// The labels of a landmark phrase, if it is one of this list's landmarks.
    pub fn family(&self, landmark: &str) -> Option<&Family> {
        self.landmark_index(landmark).and_then(|i| self.families.get(usize::from(i)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn landmark_first_then_defaults_then_other_without_duplicates() {
        let cfg = LabelConfig::default();
        let list = LabelList::new(&["  Red   Chair "], &cfg).unwrap();
        assert_eq!(list.labels()[0], "red chair");
        assert_eq!(list.labels().last().map(String::as_str), Some("other"));
        assert_eq!(list.labels().len(), 1 + 40 + 1);
        assert_eq!(list.landmark_index("red chair"), Some(0));
        assert_eq!(list.landmark_index("chair"), None);

        // A landmark that is also a default label appears once, at the front.
        let list = LabelList::new(&["chair", "table"], &cfg).unwrap();
        assert_eq!(list.labels().len(), 2 + 38 + 1);
        assert_eq!(list.labels().iter().filter(|l| *l == "chair").count(), 1);
        assert_eq!(list.landmark_index("table"), Some(1));
        assert_eq!(list.landmark_count(), 2);

        // Two equal landmarks collapse into one.
        let list = LabelList::new(&["box", "Box"], &cfg).unwrap();
        assert_eq!(list.landmark_count(), 1);
    }

    #[test]
    fn an_attributed_landmark_is_read_against_its_noun_with_the_other_attributes() {
        let cfg = LabelConfig::default();
        let list = LabelList::with_contrasts(&["Red chair", "box"], &cfg).unwrap();
        let l = list.labels();
        assert_eq!(&l[..2], ["red chair", "box"]);
        let red = list.family("red chair").unwrap();
        let names = |ix: &[u16]| ix.iter().map(|&i| l[usize::from(i)].clone()).collect::<Vec<_>>();
        let variants = names(&red.variants);
        assert_eq!(variants[0], "red chair");
        assert!(
            variants.contains(&"green chair".to_owned()) && !variants[1..].contains(&"red chair".to_owned())
        );
        assert_eq!(variants.len(), cfg.attribute_groups[0].len());
        // Members: the variants and the noun; every variant's scores come back with the answer.
        assert!(names(&red.members).contains(&"chair".to_owned()));
        assert!(red.variants.iter().all(|&v| usize::from(v) < list.scored_count()));
        // No attribute, no contrast; a compound name is not an attribute ("potted plant").
        assert_eq!(list.family("box").unwrap().variants, [1]);
        let plant = LabelList::with_contrasts(&["potted plant"], &cfg).unwrap();
        assert_eq!(plant.scored_count(), 0);
        assert_eq!(plant.labels(), LabelList::new(&["potted plant"], &cfg).unwrap().labels());
        // Two attributed landmarks of one kind share their variants ("between the red and the green chair").
        let both = LabelList::with_contrasts(&["red chair", "green chair"], &cfg).unwrap();
        assert_eq!(both.labels().iter().filter(|x| *x == "green chair").count(), 1);
        assert!(both.family("green chair").unwrap().variants.contains(&0));
    }

    #[test]
    fn a_default_label_close_enough_in_text_space_is_taken_for_the_landmarks_kind() {
        let cfg = LabelConfig::default();
        let cosine = |a: &str, b: &str| match (a, b) {
            ("couch", "sofa") => 1.0,
            ("couch", "chair") | ("chair", "sofa") => 0.95,
            _ => 0.7,
        };
        let mut asked = Vec::new();
        let mut list = LabelList::with_contrasts(&["couch", "red couch", "chair"], &cfg).unwrap();
        list.merge_synonyms(0.99, |kind, defaults| {
            asked.push(kind.to_owned());
            assert!(!defaults.iter().any(|d| d == "other" || d == "couch" || d == "red couch"));
            Ok(Some(defaults.iter().map(|d| cosine(kind, d)).collect()))
        })
        .unwrap();
        // Each landmark's kind is compared: "red couch" by its noun.
        assert_eq!(asked, ["couch", "couch", "chair"]);
        assert_eq!(list.synonyms_of("couch"), ["sofa"]);
        assert_eq!(list.synonyms_of("red couch"), ["sofa"]);
        let sofa = list.labels().iter().position(|l| l == "sofa").unwrap() as u16;
        assert!(list.family("red couch").unwrap().members.contains(&sofa));
        // Not a variant: the attribute is still read on the couch's variants only.
        assert!(!list.family("red couch").unwrap().variants.contains(&sofa));
        // Below the threshold nothing is merged; a landmark is never its own synonym.
        assert!(list.synonyms_of("chair").is_empty());
        // No text space: nothing merged; a wrong count is an error.
        let mut plain = LabelList::with_contrasts(&["couch"], &cfg).unwrap();
        plain.merge_synonyms(0.99, |_, _| Ok(None)).unwrap();
        assert!(plain.synonyms_of("couch").is_empty());
        assert!(plain.merge_synonyms(0.99, |_, _| Ok(Some(vec![1.0]))).is_err());
    }

    #[test]
    fn empty_landmark_is_rejected() {
        let cfg = LabelConfig::default();
        assert_eq!(LabelList::new(&["   "], &cfg), Err(LocalizerError::EmptyLandmark));
        assert_eq!(LabelList::new(&[], &cfg), Err(LocalizerError::EmptyLandmark));
    }

    #[test]
    fn a_list_beyond_the_query_label_index_is_refused() {
        let many: Vec<String> = (0..vln_core::MAX_QUERY_LABELS).map(|i| format!("thing {i}")).collect();
        let cfg = LabelConfig { default_labels: many, ..LabelConfig::default() };
        // 32768 defaults + the landmark + other: two too many.
        let e = LabelList::new(&["box"], &cfg).unwrap_err();
        assert_eq!(e, LocalizerError::TooManyLabels(vln_core::MAX_QUERY_LABELS + 2));
        let cfg = LabelConfig {
            default_labels: cfg.default_labels[..vln_core::MAX_QUERY_LABELS - 2].to_vec(),
            ..LabelConfig::default()
        };
        let list = LabelList::new(&["box"], &cfg).unwrap();
        assert_eq!(list.labels().len(), vln_core::MAX_QUERY_LABELS);
    }

    #[test]
    fn default_labels_are_configurable() {
        let cfg = LabelConfig {
            default_labels: vec!["floor".into(), "wall".into()],
            other_label: "other".into(),
            ..LabelConfig::default()
        };
        let list = LabelList::new(&["box"], &cfg).unwrap();
        assert_eq!(list.labels(), ["box", "floor", "wall", "other"]);
    }
}
