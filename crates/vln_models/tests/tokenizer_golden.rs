//! The CLIP tokenizer reproduces open_clip's ids exactly (golden file from
//! models/make_tokenizer_golden.py): punctuation, numbers, case, whitespace, non-ASCII, and texts
//! longer than the context, truncated to 77 with the end token kept.

// Test helpers outside #[test] functions unwrap too.
#![allow(clippy::unwrap_used)]

use vln_models::ClipTokenizer;

#[test]
fn tokenizer_matches_open_clip_golden_ids() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/clip_golden.json")).unwrap();
    let golden: serde_json::Value = serde_json::from_str(&text).unwrap();
    let tokenizer = ClipTokenizer::bundled().unwrap();
    let cases = golden["cases"].as_array().unwrap();
    assert!(cases.len() >= 20);
    let mut truncated = 0;
    for case in cases {
        let input = case["text"].as_str().unwrap();
        let expected: Vec<i64> =
            case["ids"].as_array().unwrap().iter().map(|v| v.as_i64().unwrap()).collect();
        let padded = tokenizer.encode(input).unwrap();
        assert_eq!(padded.len(), 77);
        assert_eq!(&padded[..expected.len()], expected.as_slice(), "ids of {input:?}");
        assert!(padded[expected.len()..].iter().all(|&id| id == 0), "padding of {input:?}");
        if expected.len() == 77 {
            truncated += 1;
            assert_eq!(padded[76], 49407, "the end token survives truncation of {input:?}");
        }
    }
    assert!(truncated >= 3, "the golden file covers truncation");
}
