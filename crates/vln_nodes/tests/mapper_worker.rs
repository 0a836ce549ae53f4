//! The mapper node's threads (`vln_nodes::mapper_worker`) without ROS, with an encoder slower than
//! the camera: `lab_corner.bag` is fed at four times its recorded rate while the encoder (the
//! generated palette encoder of the LSeg geometry, plus 400 ms per frame) keeps up with a third of
//! the frames. Geometry must still take every frame, the encoder only the newest, and every
//! feature must land where its own frame's pose puts it: each cell the map calls "red" or "green"
//! lies on the lab's red chair, green chair or plant (true pose, so the map frame is the world's).
//! The publisher builds on its period and everything stops when told.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use rosbag::{ChunkRecord, MessageRecord, RosBag};
use vln_core::Cell;
use vln_models::{
    CameraFrame, FeatureImage, LsegEncoderConfig, ModelError, OnnxTextEncoder, TextEncoder,
    TextEncoderConfig, VisualEncoder,
};
use vln_nodes::mapper_node::{EncoderKind, Encoders, MapperCore, MapperNodeConfig};
use vln_nodes::mapper_worker::SharedMapper;
use vln_testkit::repo_root;

/// Oriented boxes and circles of config/worlds/lab.yaml that are red or green: (centre, size or
/// radius, yaw_deg).
const RED_THINGS: [([f64; 2], [f64; 2], f64); 1] = [([6.5, 4.1], [0.5, 0.5], -15.0)];
const GREEN_THINGS: [([f64; 2], [f64; 2], f64); 2] =
    [([5.3, 3.7], [0.5, 0.5], 10.0), ([7.5, 0.5], [0.5, 0.5], 0.0)]; // chair; plant (r 0.25)

/// A visual encoder that takes `delay` longer than the one it wraps (a large model on a CPU).
struct Slow(Box<dyn VisualEncoder>, Duration);

impl VisualEncoder for Slow {
    fn feature_dim(&self) -> usize {
        self.0.feature_dim()
    }

    fn encode(&mut self, frame: &CameraFrame<'_>) -> Result<FeatureImage, ModelError> {
        std::thread::sleep(self.1);
        self.0.encode(frame)
    }
}

fn models() -> PathBuf {
    repo_root().join("models/generated")
}

fn config() -> MapperNodeConfig {
    let mut config = MapperNodeConfig {
        encoder: EncoderKind::Onnx,
        visual_encoder: LsegEncoderConfig {
            model_path: models().join("visual_encoder_palette480.onnx"),
            ..LsegEncoderConfig::default()
        },
        text_encoder: TextEncoderConfig {
            model_path: models().join("text_encoder_c512.onnx"),
            ..TextEncoderConfig::default()
        },
        default_labels: ["red", "green", "blue", "yellow", "brown", "gray"].map(String::from).to_vec(),
        save_path: String::new(),
        ..MapperNodeConfig::default()
    };
    config.topics.odom = "/vln/sim/ground_truth".into();
    config
}

/// The bag's records (recorded time in seconds, topic, bytes), in order.
fn records() -> Vec<(f64, String, Vec<u8>)> {
    let bag = RosBag::new(repo_root().join("tests/data/bags/lab_corner.bag")).unwrap();
    let mut topics = std::collections::BTreeMap::new();
    let mut out = Vec::new();
    for record in bag.chunk_records() {
        let ChunkRecord::Chunk(chunk) = record.unwrap() else { continue };
        for message in chunk.messages() {
            match message.unwrap() {
                MessageRecord::Connection(c) => {
                    topics.insert(c.id, c.topic.to_string());
                }
                MessageRecord::MessageData(m) => {
                    let t = m.time as f64 * 1e-9;
                    out.push((t, topics[&m.conn_id].clone(), m.data.to_vec()));
                }
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Distance from `p` to an oriented box (0 inside).
fn to_box(p: [f64; 2], centre: [f64; 2], size: [f64; 2], yaw_deg: f64) -> f64 {
    let (s, c) = (-yaw_deg.to_radians()).sin_cos();
    let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
    let (lx, ly) = (c * dx - s * dy, s * dx + c * dy);
    let ex = (lx.abs() - size[0] / 2.0).max(0.0);
    let ey = (ly.abs() - size[1] / 2.0).max(0.0);
    ex.hypot(ey)
}

#[test]
fn a_slow_encoder_never_holds_geometry_back_and_features_keep_their_frames_pose() {
    let config = config();
    let mut encoders = Encoders::load(&config).unwrap();
    let fast = encoders.visual.take().unwrap();
    encoders.visual = Some(Box::new(Slow(fast, Duration::from_millis(400))));
    // The node keeps one job waiting: the newest frame.
    let core = MapperCore::new(&config, encoders.feature_dim(), 1).unwrap();
    let shared = Arc::new(SharedMapper::new(core, 0.0, Instant::now()));

    let worker = {
        let s = Arc::clone(&shared);
        std::thread::spawn(move || s.run_encoder(&mut encoders))
    };
    let published: Arc<Mutex<Vec<(Instant, u64)>>> = Arc::default();
    let period = Duration::from_millis(500);
    let publisher = {
        let (s, p) = (Arc::clone(&shared), Arc::clone(&published));
        std::thread::spawn(move || {
            s.run_publisher(
                period,
                |k| k.pipeline.stats().frames_used,
                |used| p.lock().unwrap().push((Instant::now(), used)),
            )
        })
    };

    // The callbacks' side: every record, paced at 4x the recorded rate.
    let records = records();
    let mut no_encoder =
        Encoders::load(&MapperNodeConfig { encoder: EncoderKind::None, ..config.clone() }).unwrap();
    let start = Instant::now();
    let t0 = records[0].0;
    let colour_images = records.iter().filter(|r| r.1 == config.topics.color).count() as u64;
    for (t, topic, data) in &records {
        let due = Duration::from_secs_f64((t - t0) / 4.0);
        if let Some(wait) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        shared.feed(|k| k.on_recorded(&mut no_encoder, &config, topic, data));
    }
    let fed_s = start.elapsed().as_secs_f64();
    // The last job is encoded, then everything stops.
    let drained = vln_testkit::wait_for(Duration::from_secs(10), || {
        shared.lock().filter(|s| s.core.pipeline.queued_jobs() == 0).map(|_| ())
    });
    assert!(drained.is_some(), "the encoder never took the last frame");
    std::thread::sleep(Duration::from_millis(600));
    let stop_at = Instant::now();
    shared.stop();
    worker.join().unwrap();
    publisher.join().unwrap();
    assert!(stop_at.elapsed() < Duration::from_secs(2), "stopping took {:?}", stop_at.elapsed());

    let state = shared.lock().unwrap();
    let stats = state.core.pipeline.stats().clone();
    println!("fed {colour_images} frames in {fed_s:.1} s: {stats:?}");
    // Geometry at frame rate: every colour image became a frame (the bag has no gaps).
    assert!(stats.frames_used + 1 >= colour_images && colour_images > 20, "{stats:?}");
    // The encoder took only what it could: the newest frame each time, the rest dropped.
    assert!(stats.jobs_dropped > 0, "{stats:?}");
    assert!(stats.frames_fused >= 3 && stats.frames_fused * 2 < stats.frames_used, "{stats:?}");
    assert_eq!(
        stats.frames_fused + stats.jobs_dropped + stats.skipped_total(),
        stats.frames_used,
        "{stats:?}"
    );

    // Each cell's word, from the features: red and green cells lie on red and green things.
    let map = state.core.pipeline.map();
    let mut text = OnnxTextEncoder::load(&config.text_encoder).unwrap();
    let words = text.encode(&["red", "green", "blue", "yellow", "brown", "gray"]).unwrap();
    let (mut on, mut off) = ([0usize; 2], [0usize; 2]);
    for rec in map.records() {
        let Some(f) = map.feature(rec.cell) else { continue };
        let score = |i: usize| words.row(i).unwrap().iter().zip(&f).map(|(a, b)| a * b).sum::<f32>();
        let best = (0..6).max_by(|&a, &b| score(a).total_cmp(&score(b))).unwrap();
        if best > 1 {
            continue;
        }
        let p = map.frame().cell_centre_in_odom(Cell { col: rec.cell.col, row: rec.cell.row });
        let things: &[([f64; 2], [f64; 2], f64)] = if best == 0 { &RED_THINGS } else { &GREEN_THINGS };
        let d = things.iter().map(|(c, s, y)| to_box(p, *c, *s, *y)).fold(f64::INFINITY, f64::min);
        if d <= 0.15 {
            on[best] += 1;
        } else {
            off[best] += 1;
        }
    }
    println!(
        "red cells on / off the red chair: {} / {}; green on / off: {} / {}",
        on[0], off[0], on[1], off[1]
    );
    for (i, word) in ["red", "green"].iter().enumerate() {
        assert!(on[i] >= 5, "{word}: only {} cells on its objects", on[i]);
        assert!(off[i] * 20 <= on[i] + off[i], "{word}: {} of {} cells elsewhere", off[i], on[i] + off[i]);
    }

    // The publisher built on its period while frames came (and not much more often).
    let published = published.lock().unwrap();
    let expected = (fed_s / period.as_secs_f64()) as usize;
    assert!(published.len() + 1 >= expected && published.len() <= expected + 4, "{} builds", published.len());
}

/// A geometry-only mapper and its publisher thread, recording what `build` makes of each build.
/// The period is long: only a request can explain a second build.
#[allow(clippy::type_complexity)]
fn geometry_only_with_publisher<T: Send + 'static>(
    build: fn(&MapperCore) -> T,
) -> (MapperNodeConfig, Arc<SharedMapper>, Arc<Mutex<Vec<T>>>, std::thread::JoinHandle<()>) {
    let mut config = config();
    config.encoder = EncoderKind::None;
    let core = MapperCore::new(&config, 512, 0).unwrap();
    let shared = Arc::new(SharedMapper::new(core, 0.0, Instant::now()));
    let published: Arc<Mutex<Vec<T>>> = Arc::default();
    let publisher = {
        let (s, p) = (Arc::clone(&shared), Arc::clone(&published));
        std::thread::spawn(move || {
            s.run_publisher(Duration::from_secs(60), build, |built| p.lock().unwrap().push(built))
        })
    };
    (config, shared, published, publisher)
}

#[test]
fn a_finished_motion_gets_its_layers_right_after_the_next_frame() {
    let (config, shared, published, publisher) =
        geometry_only_with_publisher(|k| (Instant::now(), k.pipeline.stats().frames_used));
    let mut none = Encoders::load(&config).unwrap();
    let records = records();
    let colour = config.topics.color.clone();
    // Half the bag, then the request, then the rest up to the next frame.
    let half = records.len() / 2;
    for (_, topic, data) in &records[..half] {
        shared.feed(|k| k.on_recorded(&mut none, &config, topic, data));
    }
    vln_testkit::wait_for(Duration::from_secs(5), || (published.lock().unwrap().len() == 1).then_some(()))
        .expect("the first build comes at once");
    let used_at_request = shared.lock().unwrap().core.pipeline.stats().frames_used;
    shared.request_publish(None);
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(published.lock().unwrap().len(), 1, "no build before a new frame");
    let mut fed_frame_at = None;
    for (_, topic, data) in &records[half..] {
        shared.feed(|k| k.on_recorded(&mut none, &config, topic, data));
        let used = shared.lock().unwrap().core.pipeline.stats().frames_used;
        if *topic != colour && used > used_at_request {
            fed_frame_at = Some(Instant::now());
            break;
        }
    }
    let fed_frame_at = fed_frame_at.expect("a frame after the request");
    let built = vln_testkit::wait_for(Duration::from_secs(5), || published.lock().unwrap().get(1).copied());
    let (at, used) = built.expect("a build after the requested frame");
    assert!(used > used_at_request, "built from {used} frames, the request came at {used_at_request}");
    assert!(
        at.duration_since(fed_frame_at) < Duration::from_millis(500),
        "{:?}",
        at.duration_since(fed_frame_at)
    );
    shared.stop();
    publisher.join().unwrap();
}

/// A completion that says when the motion ended is answered by a frame taken after it, not by a
/// frame from the motion that was still queued: the controller decides on where the robot
/// stopped (with correction, on the `map -> odom` that frame gave), and the layers carry that
/// frame's stamp.
#[test]
fn a_stamped_completion_waits_for_a_frame_taken_after_it() {
    let (config, shared, published, publisher) =
        geometry_only_with_publisher(|k| k.pipeline.newest_integrated());
    let mut none = Encoders::load(&config).unwrap();
    let records = records();
    let half = records.len() / 2;
    for (_, topic, data) in &records[..half] {
        shared.feed(|k| k.on_recorded(&mut none, &config, topic, data));
    }
    vln_testkit::wait_for(Duration::from_secs(5), || (published.lock().unwrap().len() == 1).then_some(()))
        .expect("the first build comes at once");
    let newest_at_request = shared.lock().unwrap().core.pipeline.newest_integrated().expect("frames in");
    // The motion ended 0.5 s of frames after the newest one in: the frames before that are
    // the motion's, still in the queues.
    let done_at = newest_at_request.plus_secs(0.5);
    shared.request_publish(Some(done_at));
    let mut frames_before = 0;
    for (_, topic, data) in &records[half..] {
        shared.feed(|k| k.on_recorded(&mut none, &config, topic, data));
        let newest = shared.lock().unwrap().core.pipeline.newest_integrated().unwrap();
        if newest >= done_at {
            break;
        }
        if newest > newest_at_request {
            frames_before += 1;
        }
        assert_eq!(published.lock().unwrap().len(), 1, "built on a frame from before the motion ended");
    }
    assert!(frames_before > 0, "no frame came between the request and the motion's end");
    let built = vln_testkit::wait_for(Duration::from_secs(5), || published.lock().unwrap().get(1).copied());
    let newest = built.expect("a build after the frame taken after the motion").unwrap();
    assert!(newest >= done_at, "built on {newest:?}, the motion ended at {done_at:?}");
    shared.stop();
    publisher.join().unwrap();
}
