//! A landmark asked for under another word than the label list's ("the couch", the map's "sofa"):
//! the localizer takes a default label for the landmark's kind when the text encoder puts them
//! at `labels.synonym_min_cosine` or closer. Measured with the real tokenizer and the lexical
//! stand-in for CLIP's text tower that the realistic profiles use: its one-synset words are taken,
//! compounds of a default label and near kinds are not.
#![allow(clippy::unwrap_used)]

mod common;

use common::models_dir;
use vln_localizer::{GroundingMode, Localizer, LocalizerConfig};
use vln_mapper::{MapperConfig, VlMap};
use vln_models::{OnnxTextEncoder, TextEncoderConfig};

fn lexical() -> OnnxTextEncoder {
    OnnxTextEncoder::load(&TextEncoderConfig {
        model_path: models_dir().join("text_encoder_lexical.onnx"),
        ..TextEncoderConfig::default()
    })
    .unwrap()
}

#[test]
fn one_synsets_words_are_taken_for_a_default_label_and_compounds_or_near_kinds_are_not() {
    let mut text = lexical();
    let map = VlMap::new(MapperConfig { feature_dim: 64, ..MapperConfig::default() }).unwrap();
    let synonyms = |mode: GroundingMode, landmark: &str, text: &mut OnnxTextEncoder| {
        let localizer =
            Localizer::new(LocalizerConfig { grounding: mode, ..LocalizerConfig::default() }).unwrap();
        let mut query = vln_eval::InProcessQuery { map: &map, text };
        let list = localizer.label_list_for(&[landmark], &mut query).unwrap();
        list.synonyms_of(landmark).into_iter().map(str::to_owned).collect::<Vec<_>>()
    };
    assert_eq!(synonyms(GroundingMode::Evidence, "couch", &mut text), ["sofa"]);
    assert_eq!(synonyms(GroundingMode::Evidence, "red couch", &mut text), ["sofa"]);
    // The paper's grounding (the baseline) takes none.
    assert!(synonyms(GroundingMode::Paper, "couch", &mut text).is_empty());
    // Compounds of a default label (0.97-0.98 with it) and near kinds (about 0.91) keep their own cells.
    for landmark in [
        "coffee table",
        "side table",
        "kitchen counter",
        "office chair",
        "filing cabinet",
        "armchair",
        "desk",
        "bench",
    ] {
        let found = synonyms(GroundingMode::Evidence, landmark, &mut text);
        assert!(found.is_empty(), "{landmark} taken for {found:?}");
    }
}
