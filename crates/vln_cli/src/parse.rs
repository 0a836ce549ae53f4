//! `vln parse [--backend rules|openai] [--config FILE] TEXT`: prints the plan as a JSON array on
//! stdout; exits 2 with the reason on stderr when the instruction cannot be parsed (DESIGN.md).
//! The logic lives in `vln_parser::parse_once`; this is only argument and output handling.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use vln_parser::{BackendKind, ParserConfig};

/// Backend names on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// The built-in offline parser.
    Rules,
    /// An OpenAI-compatible chat-completions service (settings from the config file).
    Openai,
}

impl From<BackendArg> for BackendKind {
    fn from(arg: BackendArg) -> BackendKind {
        match arg {
            BackendArg::Rules => BackendKind::Rules,
            BackendArg::Openai => BackendKind::Openai,
        }
    }
}

/// Arguments of `vln parse`.
#[derive(Debug, Clone, clap::Args)]
pub struct ParseArgs {
    /// Backend to use instead of the one in the config.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
    /// Parser config (YAML, as config/vln_parser.yaml); built-in defaults without it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The instruction.
    pub text: String,
}

/// Runs `vln parse`. Exit 0 with the plan on stdout, 2 when the instruction gives no plan; an
/// unreadable config is an `Err` (the caller's usual failure exit).
pub fn run(args: &ParseArgs) -> anyhow::Result<ExitCode> {
    let config = match &args.config {
        Some(path) => {
            ParserConfig::from_yaml_file(path).with_context(|| format!("loading {}", path.display()))?
        }
        None => ParserConfig::default(),
    };
    match vln_parser::parse_once(&config, args.backend.map(BackendKind::from), &args.text) {
        Ok(parsed) => {
            if let Some(reason) = &parsed.fallback_reason {
                writeln!(std::io::stderr(), "vln parse: answered by the rules backend: {reason}")?;
            }
            writeln!(std::io::stdout(), "{}", parsed.plan.to_json())?;
            Ok(ExitCode::SUCCESS)
        }
        Err(vln_parser::ParseError::Config(msg)) => Err(anyhow::anyhow!("parser configuration: {msg}")),
        Err(error) => {
            writeln!(std::io::stderr(), "vln parse: cannot parse the instruction: {error}")?;
            Ok(ExitCode::from(2))
        }
    }
}
