//! The `vln` command: offline tools over the same cores as the nodes (DESIGN.md "Command line").
//! `vln parse` turns an instruction into a plan. Each subcommand lives in its own module; this
//! file only reads the arguments and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod eval;
mod parse;

#[derive(Debug, Parser)]
#[command(name = "vln", version, about = "vln-ros: vision-and-language navigation tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Parse an instruction into macro-actions; prints the plan as a JSON array.
    Parse(parse::ParseArgs),
    /// Run a task file closed-loop in the simulated LoCoBot; prints JSON per task and a summary.
    Eval(eval::EvalArgs),
}

fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Parse(args) => parse::run(args),
        Command::Eval(args) => eval::run(args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            tracing::error!("{error:#}");
            ExitCode::FAILURE
        }
    }
}

/// Logs to stderr (stdout carries the command's output), filtered by `RUST_LOG`, default warn.
fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal();
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .with_writer(std::io::stderr)
        .try_init();
}
