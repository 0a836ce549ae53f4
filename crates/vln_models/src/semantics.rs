//! The simulator's semantics chosen by config: `semantics: {kind: ground_truth, ...}` or
//! `{kind: lseg_like, ...}` in a profile file, built into one boxed [`VisualEncoder`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::lseg_like::{LsegLikeConfig, LsegLikeSemanticEncoder};
use crate::text::TextEncoder;
use crate::visual::{GroundTruthSemanticEncoder, GroundTruthSemanticsConfig, VisualEncoder};
use crate::ModelError;

/// Which object-id-image encoder stands in for the vision-language model in the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SemanticsConfig {
    /// Each object's pixels carry its label's exact text embedding (no VLM errors).
    GroundTruth(GroundTruthSemanticsConfig),
    /// Coarse, noisy, confusable features, about as hard to ground as LSeg's.
    LsegLike(LsegLikeConfig),
}

impl Default for SemanticsConfig {
    fn default() -> Self {
        SemanticsConfig::GroundTruth(GroundTruthSemanticsConfig::default())
    }
}

impl SemanticsConfig {
    /// The `kind` tag, for logs.
    pub fn kind(&self) -> &'static str {
        match self {
            SemanticsConfig::GroundTruth(_) => "ground_truth",
            SemanticsConfig::LsegLike(_) => "lseg_like",
        }
    }

    /// The encoder of this config, its labels embedded with `text`.
    pub fn build(
        &self,
        labels_by_id: &BTreeMap<u32, String>,
        text: &mut dyn TextEncoder,
    ) -> Result<Box<dyn VisualEncoder + Send>, ModelError> {
        Ok(match self {
            SemanticsConfig::GroundTruth(config) => {
                Box::new(GroundTruthSemanticEncoder::new(config.clone(), labels_by_id, text)?)
            }
            SemanticsConfig::LsegLike(config) => {
                Box::new(LsegLikeSemanticEncoder::new(config.clone(), labels_by_id, text)?)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_tags_choose_the_encoder_and_ground_truth_is_the_default() {
        assert_eq!(SemanticsConfig::default(), SemanticsConfig::GroundTruth(Default::default()));
        let c: SemanticsConfig = serde_json::from_str(r#"{"kind": "lseg_like", "seed": 5}"#).unwrap();
        assert_eq!(c, SemanticsConfig::LsegLike(LsegLikeConfig { seed: 5, ..Default::default() }));
        let c: SemanticsConfig =
            serde_json::from_str(r#"{"kind": "ground_truth", "output_width": 80}"#).unwrap();
        assert!(matches!(c, SemanticsConfig::GroundTruth(g) if g.output_width == 80));
        assert!(serde_json::from_str::<SemanticsConfig>(r#"{"kind": "lseg_like", "bogus": 1}"#).is_err());
        assert!(serde_json::from_str::<SemanticsConfig>(r#"{"kind": "clip"}"#).is_err());
    }
}
