//! The lexical text encoder (`text_encoder_lexical.onnx`, made by models/make_test_models.py from
//! WordNet): run through the real tokenizer and `OnnxTextEncoder`, its similarities must behave like
//! CLIP ViT-B/32's on short labels. Every number checked is printed (`cargo test -- --nocapture`).

// Test helpers outside #[test] functions unwrap too.
#![allow(clippy::unwrap_used)]

mod common;

use common::{dot, f32s, max_abs_diff, model, reference};
use vln_models::{OnnxTextEncoder, TextEncoder, TextEncoderConfig};

fn encoder() -> OnnxTextEncoder {
    // No skipping: scripts/setup.sh makes the file, and a missing file fails here with the command.
    OnnxTextEncoder::load(&TextEncoderConfig {
        model_path: model("text_encoder_lexical.onnx"),
        ..Default::default()
    })
    .unwrap()
}

fn cosine(text: &mut OnnxTextEncoder, a: &str, b: &str) -> f32 {
    let e = text.encode(&[a, b]).unwrap();
    let c = dot(e.row(0).unwrap(), e.row(1).unwrap());
    println!("cos({a:?}, {b:?}) = {c:.3}");
    c
}

#[test]
fn lexical_encoder_matches_python_onnxruntime() {
    let reference = reference();
    let r = &reference["text_encoder_lexical"];
    let labels: Vec<String> =
        r["labels"].as_array().unwrap().iter().map(|l| l.as_str().unwrap().to_string()).collect();
    let refs: Vec<&str> = labels.iter().map(String::as_str).collect();
    let mut text = encoder();
    assert_eq!(text.dim(), 64);
    let e = text.encode(&refs).unwrap();
    let diff = max_abs_diff(&e.data, &f32s(&r["embeddings"]));
    assert!(diff < 1e-5, "max difference to Python onnxruntime {diff}");
    assert_eq!(e.len(), labels.len());
    for (i, label) in labels.iter().enumerate() {
        let row = e.row(i).unwrap();
        assert!((dot(row, row) - 1.0).abs() < 1e-4, "{label:?} is not unit length");
    }
}

#[test]
fn unrelated_short_labels_share_a_common_component() {
    let mut text = encoder();
    // CLIP ViT-B/32 puts short unrelated labels at 0.6-0.9, not near 0.
    for (a, b) in [("chair", "printer"), ("box", "sofa"), ("door", "plant"), ("lamp", "counter")] {
        let c = cosine(&mut text, a, b);
        assert!((0.6..=0.9).contains(&c), "cos({a:?}, {b:?}) = {c:.3}, expected 0.6..0.9");
    }
}

#[test]
fn synonyms_and_near_kinds_are_closer() {
    let mut text = encoder();
    // couch and sofa are one WordNet synset
    let c = cosine(&mut text, "couch", "sofa");
    assert!(c > 0.95, "couch / sofa {c:.3}");
    // fridge is a hyponym of refrigerator
    let fridge = cosine(&mut text, "fridge", "refrigerator");
    let fridge_box = cosine(&mut text, "fridge", "box");
    assert!(
        fridge > 0.88 && fridge > fridge_box + 0.1,
        "fridge / refrigerator {fridge:.3} vs box {fridge_box:.3}"
    );
    let armchair_chair = cosine(&mut text, "armchair", "chair");
    let armchair_table = cosine(&mut text, "armchair", "table");
    assert!(
        armchair_chair > armchair_table,
        "armchair: chair {armchair_chair:.3} vs table {armchair_table:.3}"
    );
    let stool_chair = cosine(&mut text, "stool", "chair");
    let stool_lamp = cosine(&mut text, "stool", "lamp");
    assert!(stool_chair > stool_lamp, "stool: chair {stool_chair:.3} vs lamp {stool_lamp:.3}");
    // every near pair above the unrelated ones
    let unrelated = cosine(&mut text, "chair", "printer");
    assert!(armchair_chair > unrelated && stool_chair > unrelated && fridge > unrelated);
}

#[test]
fn word_order_matters_and_the_head_noun_dominates() {
    let mut text = encoder();
    let swapped = cosine(&mut text, "green chair", "chair green");
    assert!(swapped < 0.99, "\"green chair\" and \"chair green\" must differ ({swapped:.3})");
    let to_chair = cosine(&mut text, "green chair", "chair");
    let to_green = cosine(&mut text, "green chair", "green");
    assert!(to_chair > to_green, "head: chair {to_chair:.3} vs green {to_green:.3}");
    let to_red_chair = cosine(&mut text, "green chair", "red chair");
    let to_green_lamp = cosine(&mut text, "green chair", "green lamp");
    assert!(to_red_chair > to_green_lamp, "red chair {to_red_chair:.3} vs green lamp {to_green_lamp:.3}");
    // the modifier still counts: the green chair is nearer "green chair" than the red one is
    let exact = cosine(&mut text, "green chair", "green chair");
    assert!(exact > to_red_chair + 0.005, "exact {exact:.3} vs red chair {to_red_chair:.3}");
}

#[test]
fn similarity_table_of_models_readme() {
    // The table in models/README.md; printed so it can be refreshed from `--nocapture`.
    let mut text = encoder();
    let pairs = [
        ("chair", "printer"),
        ("box", "sofa"),
        ("chair", "lamp"),
        ("green", "chair"),
        ("chair", "table"),
        ("stool", "chair"),
        ("armchair", "chair"),
        ("desk", "table"),
        ("fridge", "refrigerator"),
        ("couch", "sofa"),
        ("green", "red"),
        ("green chair", "chair green"),
        ("green chair", "chair"),
        ("green chair", "green"),
        ("green chair", "red chair"),
        ("green chair", "green lamp"),
    ];
    for (a, b) in pairs {
        let c = cosine(&mut text, a, b);
        assert!((0.0..=1.0 + 1e-5).contains(&c));
    }
}
