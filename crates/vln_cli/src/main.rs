//! The `vln` command: offline tools over the same cores as the nodes (DESIGN.md "Command line").
//! `vln parse` turns an instruction into a plan. Each subcommand lives in its own module; this
//! file only reads the arguments and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod eval;
mod eval_ros;
mod instruct;
mod latency;
mod map;
mod models;
mod parse;
mod truth;

/// A command-line duration in seconds: finite and not negative (clap reports anything else as a
/// usage error, exit 2).
pub(crate) fn seconds(text: &str) -> Result<f64, String> {
    let s: f64 = text.trim().parse().map_err(|e| format!("'{text}' is not a number of seconds: {e}"))?;
    if s.is_finite() && s >= 0.0 {
        Ok(s)
    } else {
        Err(format!("seconds must be finite and >= 0, got {text}"))
    }
}

#[derive(Debug, Parser)]
#[command(name = "vln", version = vln_ros::VERSION, about = "vln-ros: vision-and-language navigation tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Parse an instruction into macro-actions; prints the plan as a JSON array.
    Parse(parse::ParseArgs),
    /// Give a running vln-ros graph an instruction and follow the episode until it ends.
    Instruct(instruct::InstructArgs),
    /// Build the map offline from a bag; prints a JSON summary.
    Map(map::MapArgs),
    /// Run a task file closed-loop in the simulated LoCoBot; prints JSON per task and a summary.
    Eval(eval::EvalArgs),
    /// Check exported model files against the contracts the nodes load them with.
    Models(models::ModelsArgs),
}

/// Checks `VLN_SIMD` before a command that maps.
fn init_simd() -> anyhow::Result<()> {
    vln_mapper::init_simd()?;
    Ok(())
}

fn main() -> ExitCode {
    // stdout carries the command's output; logs go to stderr, default level warn.
    vln_ros::init_logging("warn");
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Parse(args) => parse::run(args),
        Command::Instruct(args) => instruct::run(args),
        // VLN_SIMD (portable | avx2 | avx512) chooses the mapper kernels' path.
        Command::Map(args) => init_simd().and_then(|()| map::run(args)),
        Command::Eval(args) => init_simd().and_then(|()| eval::run(args)),
        Command::Models(args) => models::run(args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            tracing::error!("{error:#}");
            ExitCode::FAILURE
        }
    }
}
