//! `vln map --bag FILE --out DIR`: builds the map offline from a recorded bag with the mapper
//! node's own pipeline (`vln_nodes::mapper_node`), as fast as it can, every frame encoded; writes
//! `map.vlmap` (FORMAT.md), `occupancy.png`, `semantic.png` (with an encoder) and `summary.json` to
//! DIR and prints the summary on stdout. The PNGs have one pixel per cell at their top left and a
//! panel on the right with a 1 m scale bar and a legend (`vln_eval::draw`). `--where-is LABEL` adds where each landmark was found.
//! `--truth FILE` grounds every label of an objects file the same way and reports how far the
//! map's clusters are from the true objects (`truth.rs`), with `truth.png`: the map with the
//! footprints drawn over it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use rosbag::{ChunkRecord, MessageRecord, RosBag};
use serde_json::json;
use vln_core::Stamp;
use vln_core::{Occupancy, OccupancyGrid, Pose2};
use vln_eval::draw::{occupancy_legend, semantic_legend, with_panel, LegendEntry};
use vln_eval::InProcessQuery;
use vln_localizer::{Cluster, Localizer, LocalizerConfig};
use vln_mapper::{FrameOutcome, PoseBuffer, PoseBufferConfig, SimdLevel, SkipReason, VlMap};
use vln_nodes::localizer::LocalizerNodeConfig;
use vln_nodes::mapper_node::{
    encode_and_fuse, EncoderKind, Encoders, MapperCore, MapperNodeConfig, MapperTopics,
};

use crate::latency::{LatencyClock, Periodic};
use crate::truth::{self, Truth, TruthReport};

/// Arguments of `vln map`.
#[derive(Debug, clap::Args)]
pub struct MapArgs {
    /// The bag to read (plain, lz4 or bz2).
    #[arg(long)]
    pub bag: PathBuf,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Mapper config in the layout of config/vln_mapper.yaml (defaults when absent).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override the config's encoder: onnx, ground_truth or none.
    #[arg(long)]
    pub encoder: Option<String>,
    /// Read poses from this topic instead of the config's odometry topic (for instance the
    /// simulator's /vln/sim/ground_truth, to map in the world frame without drift).
    #[arg(long)]
    pub pose_topic: Option<String>,
    /// Set one name of the config's `topics` section, NAME=TOPIC, as a remap does (for instance
    /// `color=/camera/color/image_raw/compressed` or `depth_camera_info=/camera/depth/camera_info`);
    /// repeatable.
    #[arg(long = "topic", value_name = "NAME=TOPIC")]
    pub topics: Vec<String>,
    /// After building, report where this landmark is on the map (every cluster, nearest to the
    /// start first), as the localizer node's where-is service does; repeatable.
    #[arg(long = "where-is", value_name = "LABEL")]
    pub where_is: Vec<String>,
    /// After building, measure the map against the true objects of this file (label and
    /// footprint per object, in the map's frame; format in docs/vln_mapper.md): per label found or
    /// not, centre error and wrong clusters, under "truth" in the summary, a table on stderr, and
    /// DIR/truth.png with the footprints drawn over the map.
    #[arg(long, value_name = "FILE")]
    pub truth: Option<PathBuf>,
    /// With --truth: a cluster whose centre is farther than this from every footprint of its
    /// label counts as a wrong cluster, metres.
    #[arg(long = "truth-margin-m", value_name = "M", default_value_t = 0.3, value_parser = truth::margin_m)]
    pub truth_margin_m: f64,
    /// Measure the loop's latency on the bag's clock (see `latency.rs`), grounding this landmark
    /// at the localizer's rate as it goes: per frame, camera stamp to map updated, to features
    /// fused, to semantic layer published and to landmark grounded (p50 / p99 / max), under
    /// "latency" in the summary.
    #[arg(long, value_name = "LABEL")]
    pub latency: Option<String>,
    /// Encode at most one frame per this many seconds of bag time; the frames between keep their
    /// geometry but get no features, as on a robot whose encoder is slower than its camera (a
    /// CPU-only LSeg: docs/vln_mapper.md). 0 encodes every frame.
    #[arg(long = "features-period-s", value_name = "S", default_value_t = 0.0, value_parser = non_negative_s)]
    pub features_period_s: f64,
    /// Correct each frame's odometry pose by matching its depth against the map (the config's
    /// `pose_correction`, switched on); the summary's `trajectory` then says what it did.
    #[arg(long = "pose-correction")]
    pub pose_correction: bool,
    /// True poses (nav_msgs/Odometry in the world frame) to measure the trajectory against: the
    /// summary's `trajectory` has the ATE, the worst and final errors and the drift per metre of
    /// the poses the frames were mapped at, when the bag has this topic.
    #[arg(long = "truth-pose-topic", value_name = "TOPIC", default_value = "/vln/sim/ground_truth")]
    pub truth_pose_topic: String,
}

fn non_negative_s(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if s.is_finite() && s >= 0.0 => Ok(s),
        _ => Err(format!("{text:?} is not a number of seconds >= 0")),
    }
}

/// Which encoder jobs `build` runs: one per `period_s` of bag time at most (the others are
/// counted and dropped), every job when the period is 0.
#[derive(Debug, Default)]
pub struct FeaturePace {
    period_s: f64,
    last_encoded_s: Option<f64>,
    skipped: u64,
}

impl FeaturePace {
    /// A pace of one encoded frame per `period_s` seconds of stamp time.
    pub fn new(period_s: f64) -> Self {
        Self { period_s, ..Self::default() }
    }

    /// Whether the frame stamped `stamp_s` gets encoded; counts it when it does not.
    fn admits(&mut self, stamp_s: f64) -> bool {
        let due = self.last_encoded_s.is_none_or(|last| stamp_s - last >= self.period_s);
        if due {
            self.last_encoded_s = Some(stamp_s);
        } else {
            self.skipped += 1;
        }
        due
    }
}

/// What `build` measures the map against after building.
#[derive(Debug, Default)]
pub struct Queries<'a> {
    /// `--where-is` labels.
    pub where_is: &'a [String],
    /// `--truth`'s objects and `--truth-margin-m`.
    pub truth: Option<(&'a Truth, f64)>,
    /// `--latency`'s landmark.
    pub latency: Option<&'a str>,
    /// `--truth-pose-topic`.
    pub truth_pose_topic: Option<&'a str>,
}

/// Runs `vln map`.
pub fn run(args: &MapArgs) -> Result<ExitCode> {
    let mut config = match &args.config {
        Some(path) => {
            let text =
                std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            serde_yaml::from_str::<MapperNodeConfig>(&text)
                .with_context(|| format!("config {}", path.display()))?
        }
        None => MapperNodeConfig::default(),
    };
    if let Some(kind) = &args.encoder {
        config.encoder = serde_json::from_value::<EncoderKind>(serde_json::Value::String(kind.clone()))
            .with_context(|| format!("--encoder {kind}: expected onnx, ground_truth or none"))?;
    }
    if let Some(topic) = &args.pose_topic {
        config.topics.odom = topic.clone();
    }
    config.topics = remap_topics(&config.topics, &args.topics)?;
    if args.pose_correction {
        config.pose_correction.enabled = true;
    }
    config.map.validate().context("config map")?;
    // Read before the bag, so a mistake in the file costs no replay.
    let truth = args.truth.as_deref().map(Truth::load).transpose()?;
    let queries = Queries {
        where_is: &args.where_is,
        truth: truth.as_ref().map(|t| (t, args.truth_margin_m)),
        latency: args.latency.as_deref(),
        truth_pose_topic: Some(&args.truth_pose_topic),
    };
    let pace = FeaturePace::new(args.features_period_s);
    let (summary, report) = build(&config, &args.bag, &args.out, &queries, pace)?;
    if let Some(report) = report {
        // stdout is the JSON; the table is for the person at the terminal.
        use std::io::Write as _;
        write!(std::io::stderr(), "{}", report.table()).context("writing the truth table")?;
    }
    println!("{}", serde_json::to_string_pretty(&summary)?);
    if let Some(problem) = no_semantics(&config, &summary) {
        tracing::error!("{problem}");
        return Ok(ExitCode::from(NO_SEMANTICS_EXIT));
    }
    Ok(ExitCode::SUCCESS)
}

/// `vln map`'s exit status when an encoder was configured, frames were mapped, and not one frame's
/// features went into the map (the map and summary are still written).
pub const NO_SEMANTICS_EXIT: u8 = 3;

/// Why a run with an encoder has a map without semantics, when it has one.
fn no_semantics(config: &MapperNodeConfig, summary: &serde_json::Value) -> Option<String> {
    let count = |key: &str| summary[key].as_u64().unwrap_or(0);
    if config.encoder == EncoderKind::None || count("frames_used") == 0 || count("frames_fused") > 0 {
        return None;
    }
    let skipped = &summary["skipped"];
    let reason = |key: &str| skipped[key].as_u64().unwrap_or(0);
    let why = match (reason("features_rejected"), reason("encoder_failed")) {
        (0, 0) if config.encoder == EncoderKind::GroundTruth => {
            "no label image came on the label_image topic (a recording without the simulator's labels: \
             use --encoder none for geometry only, or --encoder onnx)"
                .to_string()
        }
        (0, 0) => "the encoder was given no frame".to_string(),
        (rejected, failed) => format!(
            "the map refused the features of {rejected} frames and the encoder failed on {failed} \
             (the first reason of each is logged above)"
        ),
    };
    Some(format!(
        "encoder {:?} fused the features of none of the {} frames mapped: {why}; the map has geometry only",
        config.encoder,
        count("frames_used")
    ))
}

/// `topics` with each NAME=TOPIC of `remaps` applied; an unknown NAME is an error listing the names.
fn remap_topics(topics: &MapperTopics, remaps: &[String]) -> Result<MapperTopics> {
    let mut fields = serde_json::to_value(topics)?;
    for remap in remaps {
        let (name, topic) =
            remap.split_once('=').with_context(|| format!("--topic {remap:?}: expected NAME=TOPIC"))?;
        let Some(slot) = fields.get_mut(name) else {
            let names: Vec<&String> = fields.as_object().map(|o| o.keys().collect()).unwrap_or_default();
            anyhow::bail!("--topic {remap:?}: no topic named {name:?} (one of {names:?})");
        };
        *slot = serde_json::Value::String(topic.to_string());
    }
    Ok(serde_json::from_value(fields)?)
}

/// Replays the bag through the pipeline and writes DIR; returns the summary, with the clusters
/// of each `where_is` label found on the final map, and the truth report when asked.
pub fn build(
    config: &MapperNodeConfig,
    bag_path: &Path,
    out: &Path,
    queries: &Queries<'_>,
    mut pace: FeaturePace,
) -> Result<(serde_json::Value, Option<TruthReport>)> {
    let mut encoders = Encoders::load(config)?;
    let queue = if encoders.wants_frames() { usize::MAX } else { 0 };
    let mut core = MapperCore::new(config, encoders.feature_dim(), queue)?;
    let bag = RosBag::new(bag_path).with_context(|| format!("opening the bag {}", bag_path.display()))?;
    let t = &config.topics;
    let mut topics: BTreeMap<u32, String> = BTreeMap::new();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let (mut geometry, mut features) = (Duration::ZERO, Duration::ZERO);
    // With --latency: the virtual clock and the landmark grounded on it.
    let mut latency = match queries.latency {
        Some(label) => {
            anyhow::ensure!(
                encoders.text.is_some(),
                "--latency needs a text encoder: use --encoder onnx or ground_truth"
            );
            anyhow::ensure!(
                config.publish_rate_hz > 0.0,
                "--latency needs publish_rate_hz > 0 (the semantic layer's period)"
            );
            let ground_period_s = 1.0 / LocalizerNodeConfig::default().update_rate_hz;
            Some((LatencyClock::new(1.0 / config.publish_rate_hz, ground_period_s), label))
        }
        None => None,
    };
    // The poses frames were mapped at, and the true poses when the bag has them.
    let mut mapped_at: Vec<(Stamp, Pose2)> = Vec::new();
    let mut truth_poses =
        PoseBuffer::new(PoseBufferConfig { history_s: f64::MAX, ..PoseBufferConfig::default() });
    let mut truth_seen = false;
    let start = Instant::now();
    for record in bag.chunk_records() {
        let ChunkRecord::Chunk(chunk) = record.context("reading a bag chunk")? else { continue };
        for message in chunk.messages() {
            match message.context("reading a bag record")? {
                MessageRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                MessageRecord::MessageData(m) => {
                    let Some(topic) = topics.get(&m.conn_id) else { continue };
                    *counts.entry(topic.clone()).or_insert(0) += 1;
                    if Some(topic.as_str()) == queries.truth_pose_topic {
                        truth_seen = true;
                        record_truth(&mut truth_poses, m.data);
                    }
                    if let Some((clock, label)) = latency.as_mut() {
                        let time_s = m.time as f64 * 1e-9;
                        let due = |c: &LatencyClock| c.due_before(time_s);
                        run_periodic(clock, due, core.pipeline.map(), &mut encoders, config, label)?;
                        clock.arrive(time_s);
                    }
                    let began = Instant::now();
                    let image = topic == &t.color || topic == &t.depth || topic == &t.label_image;
                    core.on_recorded(&mut encoders, config, topic, m.data);
                    // The node integrates after every message; a plain replay after images only
                    // (the same map, fewer calls).
                    let outcomes =
                        if image || latency.is_some() { core.pipeline.process() } else { Vec::new() };
                    geometry += integrated(latency.as_mut(), began, &outcomes);
                    mapped_at.extend(poses_of(&outcomes));
                    features += fuse_jobs(&mut core, &mut encoders, latency.as_mut(), &mut pace);
                }
            }
        }
    }
    let began = Instant::now();
    let outcomes = core.pipeline.flush();
    geometry += integrated(latency.as_mut(), began, &outcomes);
    mapped_at.extend(poses_of(&outcomes));
    features += fuse_jobs(&mut core, &mut encoders, latency.as_mut(), &mut pace);
    // The bag is over, the clock is not: the publications and groundings still owed to the
    // frames fused last, at their ticks.
    if let Some((clock, label)) = latency.as_mut() {
        run_periodic(clock, LatencyClock::owed, core.pipeline.map(), &mut encoders, config, label)?;
    }
    let wall = start.elapsed();

    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let map = core.pipeline.map();
    map.save(&out.join("map.vlmap")).context("saving the map")?;
    let px_per_m = 1.0 / map.frame().resolution_m;
    let grid = map.occupancy_grid();
    let occupancy = or_blank(occupancy_picture(&grid));
    write_png(&out.join("occupancy.png"), &occupancy, px_per_m, &occupancy_legend())?;
    let k = config.default_labels.len();
    let wrote_semantic = k > 0 && encoders.default_label_embeddings.len() == k * map.feature_dim();
    let mut semantic = None;
    if wrote_semantic {
        let image = map.semantic(&encoders.default_label_embeddings, k)?;
        let legend = semantic_legend(image.data.iter().copied(), &config.default_labels);
        let rgb: Vec<u8> = image.data.iter().flatten().copied().collect();
        let picture = or_blank(image::RgbImage::from_raw(image.width, image.height, rgb));
        write_png(&out.join("semantic.png"), &picture, px_per_m, &legend)?;
        semantic = Some((picture, legend));
    }
    let mut files = vec!["map.vlmap", "occupancy.png"];
    if wrote_semantic {
        files.push("semantic.png");
    }
    let truth_report = match queries.truth {
        Some((truth, margin_m)) => {
            let clusters = ground_labels(map, &mut encoders, &truth.labels(), "--truth")?;
            let centres = cluster_centres(&clusters);
            let report = truth::report(truth, &centres, margin_m);
            // Over the semantic picture when there is one (it shows which label went where),
            // else over the occupancy one; both start at the grid's origin cell, one pixel a cell.
            let (mut picture, mut legend) = semantic.unwrap_or((occupancy, occupancy_legend()));
            legend.extend(truth::draw(&mut picture, &grid.frame, grid.origin, truth, &centres)?);
            write_png(&out.join("truth.png"), &picture, px_per_m, &legend)?;
            files.push("truth.png");
            Some(report)
        }
        None => None,
    };
    let stats = core.pipeline.stats();
    let used = stats.frames_used.max(1) as f64;
    let memory = map.memory();
    let skipped: BTreeMap<&str, u64> =
        stats.skipped.iter().map(|(r, n)| (SkipReason::as_str(*r), *n)).collect();
    let landmarks = landmarks_json(&ground_labels(map, &mut encoders, queries.where_is, "--where-is")?);
    let mut summary = json!({
        "landmarks": landmarks,
        "bag": bag_path.display().to_string(),
        "out": out.display().to_string(),
        "encoder": config.encoder,
        "feature_dim": map.feature_dim(),
        "frames_used": stats.frames_used,
        "frames_fused": stats.frames_fused,
        "frames_skipped": stats.skipped_total(),
        "frames_not_encoded_by_pace": pace.skipped,
        "skipped": skipped,
        "messages": counts,
        "ms_per_frame": wall.as_secs_f64() * 1e3 / used,
        "geometry_ms_per_frame": geometry.as_secs_f64() * 1e3 / used,
        "features_ms_per_frame": features.as_secs_f64() * 1e3 / stats.frames_fused.max(1) as f64,
        "wall_s": wall.as_secs_f64(),
        "cells_observed": map.observed_cells(),
        "feature_cells": map.feature_cells(),
        "feature_bytes": memory.feature_bytes,
        "map_bytes": memory.total_bytes,
        "files": files,
    });
    if let Some(report) = &truth_report {
        // Only when asked, so the summary of a plain run keeps its fields.
        summary["truth"] = serde_json::to_value(report)?;
    }
    if truth_seen || core.pipeline.pose_corrector().is_some() {
        summary["trajectory"] = trajectory_json(&mapped_at, truth_seen.then_some(&truth_poses), &core)?;
    }
    if let Some((clock, _)) = &latency {
        summary["latency"] = serde_json::to_value(clock.report(SimdLevel::active().name()))?;
    }
    std::fs::write(out.join("summary.json"), serde_json::to_string_pretty(&summary)?)
        .context("writing summary.json")?;
    Ok((summary, truth_report))
}

/// Every cluster of each label on the map, nearest to the start (the odometry origin) first, by
/// the localizer's own grounding (labels competing with its default list, DBSCAN). `--where-is`
/// and `--truth` both ground through here, so their answers are the same; `flag` names the one
/// asking in the error when there is no text encoder.
fn ground_labels(
    map: &VlMap,
    encoders: &mut Encoders,
    labels: &[String],
    flag: &str,
) -> Result<Vec<(String, Vec<Cluster>)>> {
    if labels.is_empty() {
        return Ok(Vec::new());
    }
    let Some(text) = encoders.text.as_mut() else {
        anyhow::bail!("{flag} needs a text encoder: use --encoder onnx or ground_truth");
    };
    let localizer = Localizer::new(LocalizerConfig::default())?;
    let mut query = InProcessQuery { map, text };
    labels
        .iter()
        .map(|label| {
            let clusters = localizer
                .where_is(label, Pose2::new(0.0, 0.0, 0.0), &mut query)
                .with_context(|| format!("where is {label:?}"))?;
            Ok((label.clone(), clusters))
        })
        .collect()
}

/// The stamps and poses of the frames `outcomes` integrated.
fn poses_of(outcomes: &[FrameOutcome]) -> impl Iterator<Item = (Stamp, Pose2)> + '_ {
    outcomes.iter().filter_map(|o| match o {
        FrameOutcome::Integrated { stamp, map_from_base, .. } => Some((*stamp, *map_from_base)),
        FrameOutcome::Skipped { .. } => None,
    })
}

/// A true pose message into `truth`; a broken one is logged and skipped.
fn record_truth(truth: &mut PoseBuffer, data: &[u8]) {
    use rosrust::RosMsg as _;
    let pose = vln_msgs::nav_msgs::Odometry::decode(data)
        .map_err(|e| e.to_string())
        .and_then(|m| vln_ros::convert::pose_from_odometry(&m).map_err(|e| e.to_string()));
    match pose.and_then(|(stamp, pose)| truth.insert(stamp, pose).map_err(|e| e.to_string())) {
        Ok(()) => {}
        Err(e) => tracing::warn!(error = %e, "skipping a true-pose message"),
    }
}

/// The summary's `trajectory`: the error of the mapped poses against the true ones (when the bag
/// has them) and what the pose corrector did (when it ran).
fn trajectory_json(
    mapped_at: &[(Stamp, Pose2)],
    truth: Option<&PoseBuffer>,
    core: &MapperCore,
) -> Result<serde_json::Value> {
    let mut out = json!({ "pose_correction": core.pipeline.pose_corrector().is_some() });
    if let Some(truth) = truth {
        let (estimated, true_poses): (Vec<Pose2>, Vec<Pose2>) =
            mapped_at.iter().filter_map(|(stamp, pose)| Some((*pose, truth.pose_at(*stamp).ok()?))).unzip();
        out["against_truth"] =
            serde_json::to_value(vln_eval::trajectory::trajectory_error(&estimated, &true_poses))?;
    }
    if let Some(corrector) = core.pipeline.pose_corrector() {
        out["corrections"] = serde_json::to_value(corrector.stats())?;
        let m = corrector.map_from_odom();
        out["map_from_odom"] = json!([m.x_m, m.y_m, m.yaw_rad]);
    }
    Ok(out)
}

/// Encodes and fuses every waiting job; returns the time it took, and moves the latency clock on
/// by it, marking the frames whose features were fused (not those the encoder or the map refused).
fn fuse_jobs(
    core: &mut MapperCore,
    encoders: &mut Encoders,
    mut latency: Option<&mut (LatencyClock, &str)>,
    pace: &mut FeaturePace,
) -> Duration {
    let mut total = Duration::ZERO;
    while let Some(job) = core.pipeline.take_job() {
        if !pace.admits(job.stamp.as_secs_f64()) {
            continue;
        }
        let before = core.pipeline.stats().frames_fused;
        let began = Instant::now();
        encode_and_fuse(&mut core.pipeline, encoders, &job);
        let took = began.elapsed();
        total += took;
        if let Some((clock, _)) = latency.as_deref_mut() {
            clock.work(took.as_secs_f64());
            if core.pipeline.stats().frames_fused > before {
                clock.fused(job.stamp.as_secs_f64());
            }
        }
    }
    total
}

/// The time since `began` (the geometry work just done); moves the latency clock on by it and
/// records the frames `outcomes` integrated.
fn integrated(
    latency: Option<&mut (LatencyClock, &str)>,
    began: Instant,
    outcomes: &[FrameOutcome],
) -> Duration {
    let took = began.elapsed();
    if let Some((clock, _)) = latency {
        clock.work(took.as_secs_f64());
        let stamps: Vec<f64> = outcomes
            .iter()
            .filter_map(|o| match o {
                FrameOutcome::Integrated { stamp, .. } => Some(stamp.as_secs_f64()),
                FrameOutcome::Skipped { .. } => None,
            })
            .collect();
        clock.integrated(&stamps);
    }
    took
}

/// Runs on `clock`, timed, each periodic piece `next` names, until it names none.
fn run_periodic(
    clock: &mut LatencyClock,
    next: impl Fn(&LatencyClock) -> Option<Periodic>,
    map: &VlMap,
    encoders: &mut Encoders,
    config: &MapperNodeConfig,
    label: &str,
) -> Result<()> {
    while let Some(kind) = next(clock) {
        let began = Instant::now();
        periodic_work(kind, map, encoders, config, label)?;
        clock.periodic(kind, began.elapsed().as_secs_f64());
    }
    Ok(())
}

/// One periodic piece of the loop: the mapper node's publication (occupancy grid and semantic
/// layer over the default labels), or the localizer's grounding of `label`.
fn periodic_work(
    kind: Periodic,
    map: &VlMap,
    encoders: &mut Encoders,
    config: &MapperNodeConfig,
    label: &str,
) -> Result<()> {
    match kind {
        Periodic::Publish => {
            std::hint::black_box(map.occupancy_grid());
            let k = config.default_labels.len();
            if k > 0 && encoders.default_label_embeddings.len() == k * map.feature_dim() {
                std::hint::black_box(map.semantic(&encoders.default_label_embeddings, k)?);
            }
        }
        Periodic::Ground => {
            std::hint::black_box(ground_labels(map, encoders, &[label.to_owned()], "--latency")?);
        }
    }
    Ok(())
}

/// The `--where-is` answer of the summary: per label, its clusters.
fn landmarks_json(found: &[(String, Vec<Cluster>)]) -> serde_json::Value {
    let mut landmarks = serde_json::Map::new();
    for (label, clusters) in found {
        let list: Vec<serde_json::Value> = clusters
            .iter()
            .map(|c| {
                json!({
                    "centre_in_odom_m": c.centre_in_odom,
                    "radius_m": c.radius_m,
                    "size_cells": c.size_cells,
                    "mean_score": c.mean_score,
                })
            })
            .collect();
        landmarks.insert(label.clone(), serde_json::Value::Array(list));
    }
    serde_json::Value::Object(landmarks)
}

/// The cluster centres per label, as the truth report and picture take them.
fn cluster_centres(found: &[(String, Vec<Cluster>)]) -> Vec<(String, Vec<[f64; 2]>)> {
    found
        .iter()
        .map(|(label, clusters)| (label.clone(), clusters.iter().map(|c| c.centre_in_odom).collect()))
        .collect()
}

/// Decodes one bag message of a topic the mapper reads and hands it to the core.
/// The occupancy layer as a picture, one pixel per cell, rows = map rows (top-down view, the
/// robot's start heading to the right): free white, obstacle black, unknown grey.
fn occupancy_picture(grid: &OccupancyGrid) -> Option<image::RgbImage> {
    let rgb = grid
        .data
        .iter()
        .flat_map(|o| match o {
            Occupancy::Free => [255u8; 3],
            Occupancy::Obstacle => [0; 3],
            Occupancy::Unknown => [128; 3],
        })
        .collect();
    image::RgbImage::from_raw(grid.width, grid.height, rgb)
}

/// `picture` (one pixel per cell; `None` when its data did not match its size), or for an empty
/// map a 1x1 unknown one, so DIR always has the same files.
fn or_blank(picture: Option<image::RgbImage>) -> image::RgbImage {
    picture
        .filter(|p| p.width() > 0 && p.height() > 0)
        .unwrap_or_else(|| image::RgbImage::from_pixel(1, 1, image::Rgb([128; 3])))
}

/// Writes `picture` with the scale bar and `legend` in a panel on its right.
fn write_png(path: &Path, picture: &image::RgbImage, px_per_m: f64, legend: &[LegendEntry]) -> Result<()> {
    with_panel(picture, Some(px_per_m), legend)?
        .save(path)
        .with_context(|| format!("writing {}", path.display()))
}
