//! No input makes the rule parser panic or run long; over-long input is refused with a clear error.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

use proptest::prelude::*;
use vln_parser::{ParseError, Plan, RuleParser};

const VOCAB: &[&str] = &[
    "go",
    "to",
    "the",
    "left",
    "right",
    "of",
    "and",
    "then",
    "turn",
    "between",
    "in",
    "front",
    "behind",
    "face",
    "chair",
    "red",
    "2",
    "meters",
    "45",
    "degrees",
    "forward",
    "around",
    ",",
    ".",
    "stop",
    "near",
    "a",
    "half",
    "one",
    "hundred",
    "side",
    "past",
    "until",
    "you",
    "reach",
    "exit",
    "take",
    "make",
    "veer",
    "by",
    "at",
    "twenty-five",
    "cm",
    "feet",
    "steps",
    "back",
    "all",
    "way",
    "end",
    "1e999",
    "0.000",
    "99999999999",
];

fn check(parser: &RuleParser, text: &str) {
    match parser.parse(text) {
        // Any plan it gives is valid by the strict rules.
        Ok(plan) => assert_eq!(Plan::from_json_str(&plan.to_json(), 16).unwrap(), plan),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
        check(&RuleParser::new(16, 2000), &text);
    }

    #[test]
    fn word_salad_never_panics(words in proptest::collection::vec(proptest::sample::select(VOCAB), 0..60)) {
        check(&RuleParser::new(16, 2000), &words.join(" "));
    }
}

#[test]
fn very_long_input_is_refused() {
    let parser = RuleParser::new(16, 2000);
    let text = "Go forward one meter and turn left. ".repeat(10_000);
    match parser.parse(&text).unwrap_err() {
        ParseError::InputTooLong { len_chars, max_chars } => {
            assert_eq!(len_chars, text.chars().count());
            assert_eq!(max_chars, 2000);
        }
        other => panic!("{other}"),
    }
    // Exactly at the limit is still parsed (and refused only for its number of steps).
    let at_limit = "turn left. ".repeat(200);
    assert_eq!(at_limit.chars().count(), 2200);
    let parser = RuleParser::new(16, 2200);
    assert!(matches!(parser.parse(&at_limit), Err(ParseError::InvalidPlan(m)) if m.contains("more than 16")));
}

#[test]
fn empty_input_is_refused() {
    let parser = RuleParser::new(16, 2000);
    assert_eq!(parser.parse("   \n").unwrap_err(), ParseError::EmptyInstruction);
    assert!(matches!(parser.parse("stop.").unwrap_err(), ParseError::InvalidPlan(_)));
}

#[test]
fn errors_point_at_the_clause() {
    let parser = RuleParser::new(16, 2000);
    match parser.parse("Go to the sofa. Then sing a song, and turn left.").unwrap_err() {
        ParseError::UnparsedClause { index, clause, .. } => {
            assert_eq!(index, 1);
            assert_eq!(clause, "sing a song");
        }
        other => panic!("{other}"),
    }
    let e = parser.parse("Move forward 3").unwrap_err();
    assert!(e.to_string().contains("no unit"), "{e}");
    let e = parser.parse("Walk forward 200 meters").unwrap_err();
    assert!(matches!(e, ParseError::InvalidAction { index: 0, .. }), "{e}");
}

#[test]
fn verb_endings_after_multibyte_characters_do_not_panic() {
    // Found by arbitrary_text_never_panics: the stem "ᥥ" ends in two equal bytes, and the
    // doubled-consonant rule cut it inside the character.
    let parser = RuleParser::new(16, 2000);
    for text in ["ᥥs", "ᥥing", "go ᥥed", "éés", "walk to the ᥥᥥs"] {
        check(&parser, text);
    }
}
