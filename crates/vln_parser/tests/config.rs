//! The typed config and the user-facing YAML file stay in step.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test code

use vln_parser::{BackendKind, ParseError, ParserConfig};

#[test]
fn shipped_yaml_equals_the_defaults() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/vln_parser.yaml");
    let from_file = ParserConfig::from_yaml_file(&path).unwrap();
    assert_eq!(from_file, ParserConfig::default());
}

#[test]
fn missing_fields_take_defaults_and_unknown_fields_are_errors() {
    let c = ParserConfig::from_yaml_str("backend: openai\nllm:\n  model: llama3\n").unwrap();
    assert_eq!(c.backend, BackendKind::Openai);
    assert_eq!(c.llm.model, "llama3");
    assert_eq!(c.max_steps, ParserConfig::default().max_steps);
    for bad in ["backend: gpt\n", "colour: red\n", "llm:\n  temprature: 1\n"] {
        assert!(matches!(ParserConfig::from_yaml_str(bad), Err(ParseError::Config(_))), "{bad}");
    }
}

#[test]
fn unusable_values_are_refused() {
    for bad in [
        "max_steps: 0\n",
        "max_input_chars: 0\n",
        "llm:\n  request_timeout_s: -1\n",
        "llm:\n  base_url: ''\n",
    ] {
        let e = ParserConfig::from_yaml_str(bad).unwrap_err();
        assert!(matches!(e, ParseError::Config(_)), "{bad}: {e}");
    }
}

#[test]
fn cli_logic_uses_the_backend_override() {
    // Config says openai at an unreachable address without fallback; the override wins.
    let mut config =
        ParserConfig { backend: BackendKind::Openai, fallback_to_rules: false, ..Default::default() };
    config.llm.base_url = "http://127.0.0.1:9/v1".to_owned();
    let parsed = vln_parser::parse_once(&config, Some(BackendKind::Rules), "Turn around").unwrap();
    assert_eq!(parsed.backend, BackendKind::Rules);
    assert_eq!(parsed.plan.to_json(), r#"[{"name":"turn_left","angle":180.0}]"#);
    let e = vln_parser::parse_once(&ParserConfig::default(), None, "Sing a song").unwrap_err();
    assert!(matches!(e, ParseError::UnparsedClause { index: 0, .. }), "{e}");
}
