//! The `vln` command: offline tools over the same cores as the nodes (DESIGN.md "Command line").
//! `vln parse` turns an instruction into a plan. Each subcommand lives in its own module; this
//! file only reads the arguments and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod eval;
mod eval_ros;
mod instruct;
mod map;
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
    /// Give a running vln-ros graph an instruction and follow the episode until it ends.
    Instruct(instruct::InstructArgs),
    /// Build the map offline from a bag; prints a JSON summary.
    Map(map::MapArgs),
    /// Run a task file closed-loop in the simulated LoCoBot; prints JSON per task and a summary.
    Eval(eval::EvalArgs),
}

fn main() -> ExitCode {
    // stdout carries the command's output; logs go to stderr, default level warn.
    vln_ros::init_logging("warn");
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Parse(args) => parse::run(args),
        Command::Instruct(args) => instruct::run(args),
        Command::Map(args) => map::run(args),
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
