//! `vln models check [--visual-encoder F] [--text-encoder F] [--policy F] [--config FILE]...
//! [--json]`: checks exported model files against the contracts the nodes load them with
//! (`vln_models::check`) and prints what is wrong with each; exit 2 on any failure. A `--config`
//! is a mapper config (its `visual_encoder` and `text_encoder` sections: paths, input size,
//! preprocessing, vocabulary) or a controller config (its `policy` section); a file flag replaces
//! that section's path.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use vln_models::check::{
    check_policy, check_shared_dim, check_text_encoder, check_visual_encoder, ModelReport,
};
use vln_models::{LsegEncoderConfig, PolicyConfig, TextEncoderConfig};
use vln_nodes::controller::ControllerNodeConfig;
use vln_nodes::mapper_node::MapperNodeConfig;

/// `vln models ...`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelsArgs {
    #[command(subcommand)]
    command: ModelsCommand,
}

#[derive(Debug, Clone, clap::Subcommand)]
enum ModelsCommand {
    /// Check exported models against the contracts; exit 2 when any check fails.
    Check(CheckArgs),
}

/// Arguments of `vln models check`.
#[derive(Debug, Clone, clap::Args)]
pub struct CheckArgs {
    /// An LSeg-style visual encoder (with the config's visual_encoder settings, if any).
    #[arg(long)]
    visual_encoder: Option<PathBuf>,
    /// A CLIP text tower (with the config's text_encoder settings, if any).
    #[arg(long)]
    text_encoder: Option<PathBuf>,
    /// A DD-PPO point-goal policy (with the config's policy settings, if any).
    #[arg(long)]
    policy: Option<PathBuf>,
    /// A mapper config (config/vln_mapper.yaml) or controller config (config/vln_controller.yaml)
    /// whose model sections are checked; may be given twice.
    #[arg(long)]
    config: Vec<PathBuf>,
    /// Print the reports as JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// What to check, gathered from the config files and the flags.
#[derive(Default)]
struct Targets {
    visual: Option<LsegEncoderConfig>,
    text: Option<TextEncoderConfig>,
    policy: Option<PolicyConfig>,
}

fn targets(args: &CheckArgs) -> Result<Targets> {
    let mut t = Targets::default();
    for path in &args.config {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        // deny_unknown_fields tells the two kinds apart.
        let mapper = serde_yaml::from_str::<MapperNodeConfig>(&text);
        let controller = serde_yaml::from_str::<ControllerNodeConfig>(&text);
        match (mapper, controller) {
            (Ok(m), _) => {
                t.visual = Some(m.visual_encoder);
                t.text = Some(m.text_encoder);
            }
            (_, Ok(c)) => match c.policy {
                Some(p) => t.policy = Some(p),
                None => {
                    bail!("{}: a controller config without a policy section has no model", path.display())
                }
            },
            (Err(m), Err(c)) => {
                bail!("{}: neither a mapper config ({m}) nor a controller config ({c})", path.display())
            }
        }
    }
    if let Some(p) = &args.visual_encoder {
        t.visual = Some(LsegEncoderConfig { model_path: p.clone(), ..t.visual.unwrap_or_default() });
    }
    if let Some(p) = &args.text_encoder {
        t.text = Some(TextEncoderConfig { model_path: p.clone(), ..t.text.unwrap_or_default() });
    }
    if let Some(p) = &args.policy {
        t.policy = Some(PolicyConfig { model_path: p.clone(), ..t.policy.unwrap_or_default() });
    }
    if t.visual.is_none() && t.text.is_none() && t.policy.is_none() {
        bail!("nothing to check: give --visual-encoder, --text-encoder, --policy or --config");
    }
    Ok(t)
}

/// Runs `vln models check`.
pub fn run(args: &ModelsArgs) -> Result<ExitCode> {
    let ModelsCommand::Check(args) = &args.command;
    let t = targets(args)?;
    let mut reports: Vec<ModelReport> = Vec::new();
    let mut visual_dim = None;
    if let Some(config) = &t.visual {
        let (report, dim) = check_visual_encoder(config);
        visual_dim = dim;
        reports.push(report);
    }
    if let Some(config) = &t.text {
        let (mut report, text_dim) = check_text_encoder(config);
        report.checks.extend(check_shared_dim(visual_dim, text_dim));
        reports.push(report);
    }
    if let Some(config) = &t.policy {
        reports.push(check_policy(config));
    }
    let ok = reports.iter().all(ModelReport::ok);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "ok": ok, "models": reports }))?);
    } else {
        for report in &reports {
            println!("{} {}", report.kind, report.path);
            for check in &report.checks {
                println!("  {}  {}: {}", if check.ok { "ok  " } else { "FAIL" }, check.name, check.detail);
            }
        }
        println!("{}", if ok { "all checks passed" } else { "some checks failed" });
    }
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(2) })
}
