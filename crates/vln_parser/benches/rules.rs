//! Speed of the rule-based parser: the paper's instruction, the golden set, and the 1,021 R2R
//! instructions (the issue asks for the whole R2R set in under a second).

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)] // bench harness code

use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};
use vln_parser::RuleParser;

const PAPER: &str =
    "Go to the left side of the green chair. Then, navigate to the right of the red chair ahead. \
                     Turn right by 45 degrees and then navigate in between the box and the counter.";

fn r2r() -> Vec<String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/r2r/R2R_val_seen_instructions.json");
    let data: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    data.as_array()
        .unwrap()
        .iter()
        .flat_map(|p| p["instructions"].as_array().unwrap().iter().map(|i| i.as_str().unwrap().to_owned()))
        .collect()
}

fn golden() -> Vec<String> {
    include_str!("../tests/golden/rules.jsonl")
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["instruction"].as_str().unwrap().to_owned()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let parser = RuleParser::new(16, 2000);
    c.bench_function("rules/paper_instruction", |b| b.iter(|| parser.parse(black_box(PAPER))));

    let golden = golden();
    let mut group = c.benchmark_group("rules");
    group.throughput(Throughput::Elements(golden.len() as u64));
    group.bench_function("golden_set", |b| {
        b.iter(|| golden.iter().filter(|t| parser.parse(black_box(t)).is_ok()).count())
    });
    let r2r = r2r();
    group.throughput(Throughput::Elements(r2r.len() as u64));
    group.bench_function("r2r_all_1021", |b| {
        b.iter(|| r2r.iter().filter(|t| parser.parse(black_box(t)).is_ok()).count())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
