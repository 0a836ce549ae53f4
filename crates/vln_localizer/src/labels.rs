//! The label list of a query: the landmark(s) first, then the default labels that compete with
//! them for every cell, then the catch-all. Per-cell argmax over this list (done by the mapper) is
//! what makes a cell "won" by the landmark.

use serde::{Deserialize, Serialize};

use crate::config::LabelConfig;
use crate::LocalizerError;

/// The 40 Matterport3D categories (mpcat40), VLMaps' default label list (`vln_core::MATTERPORT_40`).
pub use vln_core::MATTERPORT_40;

/// A query's label list; the landmarks are its first entries.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LabelList {
    labels: Vec<String>,
    landmarks: usize,
}

fn normalise(label: &str) -> String {
    label.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

impl LabelList {
    /// `[landmarks..., default labels without the landmarks..., other]`. Landmarks are trimmed,
    /// lower-cased and whitespace-collapsed; a default label equal to a landmark is left out so the
    /// landmark does not compete with itself; duplicates among the landmarks are kept once.
    pub fn new(landmarks: &[&str], config: &LabelConfig) -> Result<Self, LocalizerError> {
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
        let other = normalise(&config.other_label);
        for default in config.default_labels.iter().map(|d| normalise(d)).chain(std::iter::once(other)) {
            if !default.is_empty() && !labels.contains(&default) {
                labels.push(default);
            }
        }
        if labels.len() > vln_core::MAX_QUERY_LABELS {
            return Err(LocalizerError::TooManyLabels(labels.len()));
        }
        Ok(Self { labels, landmarks: n_landmarks })
    }

    /// All labels, in query order (this is what the text encoder and the mapper get).
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// How many of the first labels are landmarks.
    pub fn landmark_count(&self) -> usize {
        self.landmarks
    }

    /// The label index of a landmark phrase, if it is one of this list's landmarks.
    pub fn landmark_index(&self, landmark: &str) -> Option<u16> {
        let l = normalise(landmark);
        self.labels[..self.landmarks].iter().position(|x| *x == l).and_then(|i| u16::try_from(i).ok())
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
    fn empty_landmark_is_rejected() {
        let cfg = LabelConfig::default();
        assert_eq!(LabelList::new(&["   "], &cfg), Err(LocalizerError::EmptyLandmark));
        assert_eq!(LabelList::new(&[], &cfg), Err(LocalizerError::EmptyLandmark));
    }

    #[test]
    fn a_list_beyond_the_query_label_index_is_refused() {
        let many: Vec<String> = (0..vln_core::MAX_QUERY_LABELS).map(|i| format!("thing {i}")).collect();
        let cfg = LabelConfig { default_labels: many, other_label: "other".into() };
        // 32768 defaults + the landmark + other: two too many.
        let e = LabelList::new(&["box"], &cfg).unwrap_err();
        assert_eq!(e, LocalizerError::TooManyLabels(vln_core::MAX_QUERY_LABELS + 2));
        let cfg = LabelConfig {
            default_labels: cfg.default_labels[..vln_core::MAX_QUERY_LABELS - 2].to_vec(),
            other_label: "other".into(),
        };
        let list = LabelList::new(&["box"], &cfg).unwrap();
        assert_eq!(list.labels().len(), vln_core::MAX_QUERY_LABELS);
    }

    #[test]
    fn default_labels_are_configurable() {
        let cfg =
            LabelConfig { default_labels: vec!["floor".into(), "wall".into()], other_label: "other".into() };
        let list = LabelList::new(&["box"], &cfg).unwrap();
        assert_eq!(list.labels(), ["box", "floor", "wall", "other"]);
    }
}
