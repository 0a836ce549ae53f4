//! `vln_mapper` node: RealSense colour + aligned depth + CameraInfo, /odom, /tf_static (and the
//! simulator's label topics for `encoder: ground_truth`) in; /vln/vlmap/occupancy and
//! /vln/vlmap/semantic out at `publish_rate_hz`; /vln/vlmap/query (vln_msgs/QueryMap) and ~save
//! (std_srvs/Trigger) served; the map saved every `autosave_period_s` and on shutdown, and resumed
//! when roslaunch respawns the node in the same run. Geometry runs in the image callbacks; the
//! encoder runs on its own thread on the newest integrated frame, the layers are built on another
//! (`vln_nodes::mapper_worker`). Config: `config/vln_mapper.yaml`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use tracing::{debug, info, warn};
use vln_msgs::{nav_msgs, sensor_msgs, std_msgs, std_srvs, tf2_msgs, vln_msgs as vm};
use vln_nodes::mapper_node::{
    answer_query, occupancy_msg, save_path, semantic_msg, start_core, EncoderKind, Encoders, MapStore,
    MapperNodeConfig, PoseSource,
};
use vln_nodes::mapper_worker::SharedMapper;
use vln_ros::compressed::ImageTransport;
use vln_ros::convert::stamp_from_time;

fn main() -> Result<()> {
    let ros = vln_ros::start_node("vln_mapper")?;
    // VLN_SIMD (portable | avx2 | avx512) chooses the kernels' path; a bad value stops the node.
    vln_mapper::init_simd().context("environment")?;
    // `~profile` (sim.launch profile:=NAME): its `semantics` (the simulator's stand-in) over the file.
    let sections = [vln_ros::ProfileSection { from: "semantics", to: &["semantics"] }];
    let config: MapperNodeConfig = vln_ros::load_config_with_profile(&ros, &sections)?;
    config.validate()?;
    let encoders = Encoders::load(&config)?;
    let store = save_path(&config).map(|p| MapStore::new(p, vln_ros::launch_run_id(&ros)));
    let (core, resumed_cells) =
        start_core(&config, encoders.feature_dim(), usize::from(encoders.wants_frames()), store.as_ref())?;
    info!(encoder = ?config.encoder, feature_dim = encoders.feature_dim(), resumed_cells, "mapper ready");
    let core = Arc::new(SharedMapper::new(core, config.timing_log_period_s, Instant::now()));
    let t = &config.topics;
    let ros_err = |e: rosrust::error::Error| anyhow::anyhow!("ROS: {e}");

    // Inputs: each callback feeds the pipeline and integrates what is ready, under the lock.
    // The image transport follows the topic's name (image_transport's `/compressed`, `/compressedDepth`).
    let c = Arc::clone(&core);
    let _color = match ImageTransport::of_topic(&t.color) {
        ImageTransport::Raw => {
            ros.subscribe(&t.color, 5, move |m: sensor_msgs::Image| c.feed(|k| k.on_color(&m)))
        }
        _ => ros.subscribe(&t.color, 5, move |m: sensor_msgs::CompressedImage| {
            c.feed(|k| k.on_compressed_color(&m))
        }),
    }
    .map_err(ros_err)?;
    let c = Arc::clone(&core);
    let _depth = match ImageTransport::of_topic(&t.depth) {
        ImageTransport::Raw => {
            ros.subscribe(&t.depth, 5, move |m: sensor_msgs::Image| c.feed(|k| k.on_depth(&m)))
        }
        _ => ros.subscribe(&t.depth, 5, move |m: sensor_msgs::CompressedImage| {
            c.feed(|k| k.on_compressed_depth(&m))
        }),
    }
    .map_err(ros_err)?;
    info!(color = %t.color, depth = %t.depth, depth_camera_info = %t.depth_camera_info, "image topics");
    let c = Arc::clone(&core);
    let _info = ros
        .subscribe(&t.camera_info, 5, move |m: sensor_msgs::CameraInfo| c.feed(|k| k.on_camera_info(&m)))
        .map_err(ros_err)?;
    let _depth_info = if t.depth_camera_info.is_empty() {
        None
    } else {
        let c = Arc::clone(&core);
        Some(
            ros.subscribe(&t.depth_camera_info, 5, move |m: sensor_msgs::CameraInfo| {
                c.feed(|k| k.on_depth_camera_info(&m))
            })
            .map_err(ros_err)?,
        )
    };
    let c = Arc::clone(&core);
    let _odom = ros
        .subscribe(&t.odom, 100, move |m: nav_msgs::Odometry| c.feed(|k| k.on_odometry(&m)))
        .map_err(ros_err)?;
    let _tf_poses = if config.pose_source == PoseSource::Tf {
        let c = Arc::clone(&core);
        Some(
            ros.subscribe(&t.tf, 100, move |m: tf2_msgs::TFMessage| c.feed(|k| k.on_tf(&m)))
                .map_err(ros_err)?,
        )
    } else {
        None
    };
    let c = Arc::clone(&core);
    let _tf = ros
        .subscribe(&t.tf_static, 10, move |m: tf2_msgs::TFMessage| c.feed(|k| k.on_tf_static(&m)))
        .map_err(ros_err)?;
    let _done = if t.action_done.is_empty() {
        None
    } else {
        // A finished motion asks for the layers as soon as a frame taken after it is in (the
        // controller plans on them, and on the `map -> odom` that frame corrected).
        let c = Arc::clone(&core);
        Some(
            ros.subscribe(&t.action_done, 10, move |m: vm::DiscreteAction| {
                c.request_publish(vln_ros::convert::stamp_if_set(m.header.stamp))
            })
            .map_err(ros_err)?,
        )
    };
    let (_labels, _names) = if config.encoder == EncoderKind::GroundTruth {
        let c = Arc::clone(&core);
        let l = ros
            .subscribe(&t.label_image, 5, move |m: sensor_msgs::Image| c.feed(|k| k.on_label_image(&m)))
            .map_err(ros_err)?;
        let c = Arc::clone(&core);
        let s = ros
            .subscribe(&t.label_names, 1, move |m: std_msgs::String| c.set_label_names(m.data))
            .map_err(ros_err)?;
        (Some(l), Some(s))
    } else {
        (None, None)
    };

    let labels = encoders.default_label_embeddings.clone();
    // The encoder's thread: the newest integrated frame, encoded outside the lock, fused with its
    // own pose.
    let worker = {
        let c = Arc::clone(&core);
        let mut enc = encoders;
        std::thread::spawn(move || c.run_encoder(&mut enc))
    };

    // Outputs at the configured rate.
    let occ_pub = ros.publish::<nav_msgs::OccupancyGrid>(&t.occupancy, 2).map_err(ros_err)?;
    let sem_pub = ros.publish::<sensor_msgs::Image>(&t.semantic, 2).map_err(ros_err)?;
    let k_labels = config.default_labels.len();
    let publisher = {
        let (c, r) = (Arc::clone(&core), Arc::clone(&ros));
        let period = Duration::from_secs_f64(1.0 / config.publish_rate_hz.max(1e-3));
        let frame_id = config.layers_frame().to_owned();
        std::thread::spawn(move || {
            // Under the lock only what needs the map: the occupancy window and the semantic layer
            // (label scores cached between builds); the messages are made and sent outside it.
            let build = |k: &vln_nodes::mapper_node::MapperCore| {
                let map = k.pipeline.map();
                let sem = (k_labels > 0 && labels.len() == k_labels * map.feature_dim())
                    .then(|| map.semantic(&labels, k_labels));
                // Stamped with the newest frame in the map (the data's time, as a sensor message
                // is), so "newer than my stop" means taken after it.
                let stamp = k.pipeline.newest_integrated().unwrap_or_else(|| stamp_from_time(r.now()));
                (stamp, map.occupancy_grid(), sem)
            };
            let send = |(stamp, grid, sem): (vln_core::Stamp, vln_core::OccupancyGrid, Option<_>)| {
                if let Err(e) = occ_pub.send(occupancy_msg(&grid, &frame_id, stamp)) {
                    warn!(error = %e, "could not publish the occupancy");
                }
                let sem: Option<Result<vln_mapper::SemanticImage, vln_mapper::MapError>> = sem;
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
            };
            c.run_publisher(period, build, send);
        })
    };

    // With pose correction, `map -> odom` at tf_publish_rate_hz (REP-105), stamped ahead as AMCL
    // does; the corrector's newest transform is read under the lock and sent outside it.
    let map_to_odom = if config.pose_correction.enabled {
        let tf_pub = ros.publish::<tf2_msgs::TFMessage>(&t.tf, 10).map_err(ros_err)?;
        let (c, r) = (Arc::clone(&core), Arc::clone(&ros));
        let period = Duration::from_secs_f64(1.0 / config.tf_publish_rate_hz);
        let ahead_s = config.transform_tolerance_s;
        let (map_frame, odom_frame) = (config.map_frame.clone(), config.odom_frame.clone());
        info!(map_frame = %map_frame, odom_frame = %odom_frame, rate_hz = config.tf_publish_rate_hz,
            topic = %t.tf, "pose correction on: publishing map -> odom");
        Some(std::thread::spawn(move || {
            while c.sleep_unless_stopped(period) {
                let Some(map_from_odom) = c
                    .lock()
                    .map(|k| k.core.pipeline.pose_corrector().map(|p| p.map_from_odom()).unwrap_or_default())
                else {
                    break;
                };
                let stamp = stamp_from_time(r.now()).plus_secs(ahead_s);
                let msg =
                    vln_nodes::mapper_node::map_to_odom_msg(&map_frame, &odom_frame, stamp, map_from_odom);
                if let Err(e) = tf_pub.send(msg) {
                    warn!(error = %e, "could not publish map -> odom");
                }
            }
        }))
    } else {
        None
    };

    let c = Arc::clone(&core);
    let _query = ros
        .service::<vm::QueryMap, _>(&t.query_service, move |req| {
            let k = c.lock().ok_or_else(|| "map lock poisoned".to_string())?;
            Ok(answer_query(k.core.pipeline.map(), &req))
        })
        .map_err(ros_err)?;
    // Autosave: the map is copied under the lock and written outside it.
    let autosave = (config.autosave_period_s > 0.0).then_some(()).and(store.clone()).map(|store| {
        let c = Arc::clone(&core);
        let period = Duration::from_secs_f64(config.autosave_period_s);
        std::thread::spawn(move || {
            let mut failures = 0u32;
            while c.sleep_unless_stopped(period) {
                let last = Instant::now();
                let Some(map) = c.lock().map(|k| k.core.pipeline.map().clone()) else { break };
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
                (Some(store), Some(k)) => match store.save(k.core.pipeline.map()) {
                    Ok(()) => {
                        res.success = true;
                        res.message = format!(
                            "saved {} cells to {}",
                            k.core.pipeline.map().observed_cells(),
                            store.path().display()
                        );
                    }
                    Err(e) => res.message = format!("{e:#}"),
                },
                (None, _) => res.message = "save_path is empty: saving is off".into(),
                (_, None) => res.message = "map lock poisoned".into(),
            }
            info!(success = res.success, message = %res.message, "save requested");
            Ok(res)
        })
        .map_err(ros_err)?;

    ros.spin();
    core.stop();
    let _ = worker.join();
    let _ = publisher.join();
    if let Some(m) = map_to_odom {
        let _ = m.join();
    }
    if let Some(a) = autosave {
        let _ = a.join();
    }
    let guard = core.lock().ok_or_else(|| anyhow::anyhow!("map lock poisoned"))?;
    let k = &guard.core;
    let stats = k.pipeline.stats();
    info!(frames_used = stats.frames_used, frames_fused = stats.frames_fused, skipped = ?stats.skipped,
          cells = k.pipeline.map().observed_cells(), "mapper stopping");
    if let (Some(store), true) = (&store, config.save_on_shutdown) {
        store.save(k.pipeline.map())?;
        info!(path = %store.path().display(), "map saved");
    }
    Ok(())
}
