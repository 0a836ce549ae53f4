//! Text encoding with the generated C = 512 text encoder: uncached (tokenise + model run) against
//! cached (a repeated label costs a hash lookup), for one label and for a 20-label query.

// criterion_group! generates an undocumented function; a bench that cannot load its model should stop.
#![allow(missing_docs, clippy::unwrap_used)]

use std::path::PathBuf;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use vln_models::{ClipTokenizer, OnnxTextEncoder, TextEncoder, TextEncoderConfig};

const LABELS: [&str; 20] = [
    "chair",
    "table",
    "sofa",
    "bed",
    "toilet",
    "sink",
    "counter",
    "cabinet",
    "shelf",
    "tv monitor",
    "plant",
    "door",
    "window",
    "box",
    "trash can",
    "green chair",
    "kitchen counter",
    "lamp",
    "picture",
    "other",
];

fn model(name: &str) -> PathBuf {
    let dir = std::env::var_os("VLN_TEST_MODELS_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/generated"));
    let path = dir.join(name);
    assert!(path.is_file(), "{} is missing: run `python3 models/make_test_models.py`", path.display());
    path
}

fn bench(c: &mut Criterion) {
    let tokenizer = ClipTokenizer::bundled().unwrap();
    c.bench_function("tokenize one label", |b| {
        b.iter(|| tokenizer.encode(black_box("the red chair ahead")).unwrap())
    });

    let mut encoder = OnnxTextEncoder::load(&TextEncoderConfig {
        model_path: model("text_encoder_c512.onnx"),
        ..Default::default()
    })
    .unwrap();
    c.bench_function("text encode 1 label, uncached (C=512)", |b| {
        b.iter(|| {
            encoder.clear_cache();
            encoder.encode(black_box(&["green chair"])).unwrap()
        })
    });
    c.bench_function("text encode 1 label, cached (C=512)", |b| {
        encoder.encode(&["green chair"]).unwrap();
        b.iter(|| encoder.encode(black_box(&["green chair"])).unwrap())
    });
    c.bench_function("text encode 20 labels, uncached (C=512)", |b| {
        b.iter(|| {
            encoder.clear_cache();
            encoder.encode(black_box(&LABELS)).unwrap()
        })
    });
    c.bench_function("text encode 20 labels, cached (C=512)", |b| {
        encoder.encode(&LABELS).unwrap();
        b.iter(|| encoder.encode(black_box(&LABELS)).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
