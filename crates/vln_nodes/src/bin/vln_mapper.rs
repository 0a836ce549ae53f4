//! `vln_mapper` node: RealSense colour + aligned depth + CameraInfo, /odom, /tf_static (and the
//! simulator's label topics for `encoder: ground_truth`) in; /vln/vlmap/occupancy and
//! /vln/vlmap/semantic out at `publish_rate_hz`; /vln/vlmap/query (vln_msgs/QueryMap) and ~save
//! (std_srvs/Trigger) served; the map saved every `autosave_period_s` and on shutdown, and resumed
//! when roslaunch respawns the node in the same run. Geometry runs in the image callbacks; the
//! encoder runs on its own thread on the newest integrated frame. Config: `config/vln_mapper.yaml`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tracing::{debug, info, warn};
use vln_msgs::{nav_msgs, sensor_msgs, std_msgs, std_srvs, tf2_msgs, vln_msgs as vm};
use vln_nodes::mapper_node::{
    answer_query, label_names_from_json, occupancy_msg, save_path, semantic_msg, start_core, EncoderKind,
    Encoders, FrameTiming, FrameWork, MapStore, MapperCore, MapperNodeConfig, PoseSource,
};
use vln_ros::compressed::ImageTransport;
use vln_ros::convert::stamp_from_time;

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_mapper")?;
    // VLN_SIMD (portable | avx2 | avx512) chooses the kernels' path; a bad value stops the node.
    vln_mapper::init_simd().context("environment")?;
    // `~profile` (sim.launch profile:=NAME): its `semantics` (the simulator's stand-in) over the file.
    let sections = [vln_ros::ProfileSection { from: "semantics", to: &["semantics"] }];
    let config: MapperNodeConfig = vln_ros::load_config_with_profile(&ros, &sections)?;
    config.map.validate().context("config map")?;
    anyhow::ensure!(
        config.autosave_period_s.is_finite() && config.autosave_period_s >= 0.0,
        "config autosave_period_s must be >= 0, got {}",
        config.autosave_period_s
    );
    let encoders = Encoders::load(&config)?;
    let store = save_path(&config).map(|p| MapStore::new(p, vln_ros::launch_run_id(&ros)));
    let (core, resumed_cells) =
        start_core(&config, encoders.feature_dim(), usize::from(encoders.wants_frames()), store.as_ref())?;
    info!(encoder = ?config.encoder, feature_dim = encoders.feature_dim(), resumed_cells, "mapper ready");
    let core = Arc::new(Mutex::new((core, FrameTiming::new(config.timing_log_period_s, Instant::now()))));
    let t = &config.topics;
    let ros_err = |e: rosrust::error::Error| anyhow::anyhow!("ROS: {e}");

    // Inputs: each callback feeds the pipeline and integrates what is ready, under the lock.
    let fresh = Arc::new(AtomicBool::new(false));
    // The image transport follows the topic's name (image_transport's `/compressed`, `/compressedDepth`).
    let c = Arc::clone(&core);
    let _color = match ImageTransport::of_topic(&t.color) {
        ImageTransport::Raw => {
            ros.subscribe(&t.color, 5, move |m: sensor_msgs::Image| with(&c, |k| k.on_color(&m)))
        }
        _ => ros.subscribe(&t.color, 5, move |m: sensor_msgs::CompressedImage| {
            with(&c, |k| k.on_compressed_color(&m))
        }),
    }
    .map_err(ros_err)?;
    let c = Arc::clone(&core);
    let _depth = match ImageTransport::of_topic(&t.depth) {
        ImageTransport::Raw => {
            ros.subscribe(&t.depth, 5, move |m: sensor_msgs::Image| with(&c, |k| k.on_depth(&m)))
        }
        _ => ros.subscribe(&t.depth, 5, move |m: sensor_msgs::CompressedImage| {
            with(&c, |k| k.on_compressed_depth(&m))
        }),
    }
    .map_err(ros_err)?;
    info!(color = %t.color, depth = %t.depth, depth_camera_info = %t.depth_camera_info, "image topics");
    let c = Arc::clone(&core);
    let _info = ros
        .subscribe(&t.camera_info, 5, move |m: sensor_msgs::CameraInfo| with(&c, |k| k.on_camera_info(&m)))
        .map_err(ros_err)?;
    let _depth_info = if t.depth_camera_info.is_empty() {
        None
    } else {
        let c = Arc::clone(&core);
        Some(
            ros.subscribe(&t.depth_camera_info, 5, move |m: sensor_msgs::CameraInfo| {
                with(&c, |k| k.on_depth_camera_info(&m))
            })
            .map_err(ros_err)?,
        )
    };
    let c = Arc::clone(&core);
    let _odom = ros
        .subscribe(&t.odom, 100, move |m: nav_msgs::Odometry| with(&c, |k| k.on_odometry(&m)))
        .map_err(ros_err)?;
    let _tf_poses = if config.pose_source == PoseSource::Tf {
        let c = Arc::clone(&core);
        Some(
            ros.subscribe(&t.tf, 100, move |m: tf2_msgs::TFMessage| with(&c, |k| k.on_tf(&m)))
                .map_err(ros_err)?,
        )
    } else {
        None
    };
    let c = Arc::clone(&core);
    let _tf = ros
        .subscribe(&t.tf_static, 10, move |m: tf2_msgs::TFMessage| with(&c, |k| k.on_tf_static(&m)))
        .map_err(ros_err)?;
    let _done = if t.action_done.is_empty() {
        None
    } else {
        // A finished motion asks for the layers right after the next frame (the controller plans on them).
        let f = Arc::clone(&fresh);
        Some(
            ros.subscribe(&t.action_done, 10, move |_: vm::DiscreteAction| f.store(true, Ordering::SeqCst))
                .map_err(ros_err)?,
        )
    };
    let names: Arc<Mutex<Option<String>>> = Arc::new(Mutex::new(None));
    let (_labels, _names) = if config.encoder == EncoderKind::GroundTruth {
        let c = Arc::clone(&core);
        let l = ros
            .subscribe(&t.label_image, 5, move |m: sensor_msgs::Image| with(&c, |k| k.on_label_image(&m)))
            .map_err(ros_err)?;
        let n = Arc::clone(&names);
        let s = ros
            .subscribe(&t.label_names, 1, move |m: std_msgs::String| {
                if let Ok(mut slot) = n.lock() {
                    *slot = Some(m.data);
                }
            })
            .map_err(ros_err)?;
        (Some(l), Some(s))
    } else {
        (None, None)
    };

    let labels = encoders.default_label_embeddings.clone();
    // The encoder's thread: the newest integrated frame, encoded outside the lock, fused with its
    // own pose.
    let worker = {
        let (c, n, r) = (Arc::clone(&core), Arc::clone(&names), Arc::clone(&ros));
        let mut enc = encoders;
        std::thread::spawn(move || {
            while r.is_ok() {
                if let Some(text) = n.lock().ok().and_then(|mut s| s.take()) {
                    match label_names_from_json(&text).and_then(|names| enc.set_label_names(&names)) {
                        Ok(()) => {}
                        Err(e) => warn!(error = %format!("{e:#}"), "label names refused"),
                    }
                }
                let job = c.lock().ok().and_then(|mut k| k.0.pipeline.take_job());
                let Some(job) = job else {
                    std::thread::sleep(Duration::from_millis(3));
                    continue;
                };
                let encode_start = Instant::now();
                let encoded = enc.encode(&job);
                let encode_time = encode_start.elapsed();
                match encoded {
                    Ok(f) => {
                        let view = vln_mapper::FeatureImage {
                            channels: f.c,
                            height: f.h,
                            width: f.w,
                            data: &f.data,
                            grid: f.grid,
                        };
                        if let Ok(mut guard) = c.lock() {
                            let (k, timing) = &mut *guard;
                            let fuse_start = Instant::now();
                            let fused_before = k.pipeline.stats().frames_fused;
                            k.pipeline.fuse(&job, &view);
                            let fused = k.pipeline.stats().frames_fused - fused_before;
                            timing.record(FrameWork::Fusion, fused, fuse_start.elapsed());
                            timing.record(FrameWork::Encoder, 1, encode_time);
                            timing.log_if_due(Instant::now());
                        }
                    }
                    Err(e) => {
                        if let Ok(mut k) = c.lock() {
                            k.0.pipeline.encoder_failed(&job, &format!("{e:#}"));
                        }
                    }
                }
            }
        })
    };

    // Outputs at the configured rate.
    let occ_pub = ros.publish::<nav_msgs::OccupancyGrid>(&t.occupancy, 2).map_err(ros_err)?;
    let sem_pub = ros.publish::<sensor_msgs::Image>(&t.semantic, 2).map_err(ros_err)?;
    let k_labels = config.default_labels.len();
    let publisher = {
        let (c, r, f) = (Arc::clone(&core), Arc::clone(&ros), Arc::clone(&fresh));
        let period = Duration::from_secs_f64(1.0 / config.publish_rate_hz.max(1e-3));
        let frame_id = config.odom_frame.clone();
        std::thread::spawn(move || {
            let mut last = Instant::now().checked_sub(period).unwrap_or_else(Instant::now);
            let mut used_at_request = None;
            while r.is_ok() {
                std::thread::sleep(Duration::from_millis(10));
                let used = c.lock().map(|k| k.0.pipeline.stats().frames_used).unwrap_or(0);
                if f.swap(false, Ordering::SeqCst) {
                    used_at_request = Some(used);
                }
                let requested = used_at_request.is_some_and(|u| used > u);
                if last.elapsed() < period && !requested {
                    continue;
                }
                last = Instant::now();
                used_at_request = None;
                let stamp = stamp_from_time(r.now());
                let (occ, sem) = {
                    let Ok(k) = c.lock() else { break };
                    let map = k.0.pipeline.map();
                    let occ = occupancy_msg(&map.occupancy_grid(), &frame_id, stamp);
                    let sem = (k_labels > 0 && labels.len() == k_labels * map.feature_dim())
                        .then(|| map.semantic(&labels, k_labels));
                    (occ, sem)
                };
                if let Err(e) = occ_pub.send(occ) {
                    warn!(error = %e, "could not publish the occupancy");
                }
                match sem
                    .map(|s| s.map_err(anyhow::Error::from).and_then(|s| semantic_msg(&s, &frame_id, stamp)))
                {
                    Some(Ok(msg)) => {
                        if let Err(e) = sem_pub.send(msg) {
                            warn!(error = %e, "could not publish the semantic layer");
                        }
                    }
                    Some(Err(e)) => warn!(error = %format!("{e:#}"), "no semantic layer"),
                    None => {}
                }
            }
        })
    };

    let c = Arc::clone(&core);
    let _query = ros
        .service::<vm::QueryMap, _>(&t.query_service, move |req| {
            let k = c.lock().map_err(|_| "map lock poisoned".to_string())?;
            Ok(answer_query(k.0.pipeline.map(), &req))
        })
        .map_err(ros_err)?;
    // Autosave: the map is copied under the lock and written outside it.
    let autosave = (config.autosave_period_s > 0.0).then_some(()).and(store.clone()).map(|store| {
        let (c, r) = (Arc::clone(&core), Arc::clone(&ros));
        let period = Duration::from_secs_f64(config.autosave_period_s);
        std::thread::spawn(move || {
            let mut last = Instant::now();
            let mut failures = 0u32;
            while r.is_ok() {
                std::thread::sleep(Duration::from_millis(50));
                if last.elapsed() < period {
                    continue;
                }
                last = Instant::now();
                let Some(map) = c.lock().ok().map(|k| k.0.pipeline.map().clone()) else { break };
                match store.save(&map) {
                    Ok(()) if failures > 0 => {
                        info!(failures, cells = map.observed_cells(), path = %store.path().display(),
                            "autosave works again");
                        failures = 0;
                    }
                    Ok(()) => debug!(cells = map.observed_cells(), ms = last.elapsed().as_secs_f64() * 1e3,
                        path = %store.path().display(), "map autosaved"),
                    Err(e) => {
                        failures += 1;
                        warn!(error = %format!("{e:#}"), failures, "autosave failed; the map stays in memory");
                    }
                }
            }
        })
    });

    let c = Arc::clone(&core);
    let save_to = store.clone();
    let _save = ros
        .service::<std_srvs::Trigger, _>(&t.save_service, move |_req| {
            let mut res = std_srvs::TriggerRes::default();
            match (&save_to, c.lock()) {
                (Some(store), Ok(k)) => match store.save(k.0.pipeline.map()) {
                    Ok(()) => {
                        res.success = true;
                        res.message = format!(
                            "saved {} cells to {}",
                            k.0.pipeline.map().observed_cells(),
                            store.path().display()
                        );
                    }
                    Err(e) => res.message = format!("{e:#}"),
                },
                (None, _) => res.message = "save_path is empty: saving is off".into(),
                (_, Err(_)) => res.message = "map lock poisoned".into(),
            }
            info!(success = res.success, message = %res.message, "save requested");
            Ok(res)
        })
        .map_err(ros_err)?;

    ros.spin();
    let _ = worker.join();
    let _ = publisher.join();
    if let Some(a) = autosave {
        let _ = a.join();
    }
    let guard = core.lock().map_err(|_| anyhow::anyhow!("map lock poisoned"))?;
    let k = &guard.0;
    let stats = k.pipeline.stats();
    info!(frames_used = stats.frames_used, frames_fused = stats.frames_fused, skipped = ?stats.skipped,
          cells = k.pipeline.map().observed_cells(), "mapper stopping");
    if let (Some(store), true) = (&store, config.save_on_shutdown) {
        store.save(k.pipeline.map())?;
        info!(path = %store.path().display(), "map saved");
    }
    Ok(())
}

/// The core and the processing-time window of its frames, behind one lock.
type Shared = Mutex<(MapperCore, FrameTiming)>;

/// Runs `f` on the core and integrates whatever is ready (timed: geometry per integrated frame).
fn with(core: &Shared, f: impl FnOnce(&mut MapperCore)) {
    if let Ok(mut guard) = core.lock() {
        let (k, timing) = &mut *guard;
        f(k);
        let start = Instant::now();
        let integrated = k
            .pipeline
            .process()
            .iter()
            .filter(|o| matches!(o, vln_mapper::FrameOutcome::Integrated { .. }))
            .count();
        if integrated > 0 {
            timing.record(FrameWork::Geometry, integrated as u64, start.elapsed());
        }
        timing.log_if_due(Instant::now());
    }
}
