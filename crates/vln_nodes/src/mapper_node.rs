//! The glue of the `vln_mapper` node, shared with `vln map --bag`: the node's config
//! (`config/vln_mapper.yaml`), ROS messages into the pure [`FramePipeline`] (decoding failures
//! become skip reasons), the camera extrinsics from /tf_static, the configured visual encoder, and
//! the map out as messages (nav_msgs/OccupancyGrid, the semantic colour image, QueryMap answers).

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rosrust::RosMsg;
use serde::{Deserialize, Serialize};
use tracing::{debug, info, warn};
use vln_core::{Cell, Occupancy, OccupancyGrid, Stamp};
use vln_mapper::{
    ColorInput, DepthBuffer, DepthInput, EncodeJob, FeatureImage, FramePipeline, LabelInput, MapperConfig,
    PoseCorrectionConfig, PoseCorrector, SemanticImage, SkipReason, SyncConfig, VlMap,
};
use vln_models::{
    CameraFrame, LsegEncoderConfig, OnnxTextEncoder, OnnxVisualEncoder, SemanticsConfig, TextEncoder,
    TextEncoderConfig, VisualEncoder,
};
use vln_msgs::{nav_msgs, sensor_msgs, std_msgs, tf2_msgs, vln_msgs as vm};
use vln_ros::compressed;
use vln_ros::compressed::ImageTransport;
use vln_ros::convert::{intrinsics_from_camera_info, pose_from_odometry, stamp_from_time};
use vln_ros::images::{self, DepthValues};
use vln_ros::wire;

/// Which visual encoder fills the map's features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderKind {
    /// The LSeg-style ONNX encoder (`visual_encoder`), with the CLIP text encoder for labels.
    Onnx,
    /// Simulator only: the label image's object ids turned into their labels' text embeddings.
    GroundTruth,
    /// Geometry and occupancy only.
    None,
}

/// Where the camera's pose on the base comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExtrinsicsSource {
    /// The /tf_static chain `base_frame` -> ... -> `camera_frame`; the config's `map.camera_mount`
    /// until it has arrived.
    TfStatic,
    /// Always `map.camera_mount`.
    Config,
}

/// Where the robot's pose at each frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// nav_msgs/Odometry on `topics.odom` (the Kobuki driver, the simulator).
    Odometry,
    /// The transform `odom_frame` -> `base_frame` on `topics.tf` (a bag with /tf but no odometry
    /// topic, or a motion-capture pose such as the TUM RGB-D benchmark's `/world` -> `/kinect`).
    /// The base's height, pitch and roll in `odom_frame` (z = 0 on the floor, z up) go into the
    /// camera extrinsics, so a hand-held camera body can be the base.
    Tf,
}

/// Topic and service names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperTopics {
    /// Colour images (rgb8 or bgr8); a name ending in `/compressed` is read as image_transport's
    /// compressed stream (sensor_msgs/CompressedImage, JPEG or PNG).
    pub color: String,
    /// Depth (16UC1 mm or 32FC1 m), aligned to colour unless `depth_camera_info` is set; a name
    /// ending in `/compressedDepth` is read as image_transport's compressedDepth stream.
    pub depth: String,
    /// The colour camera's CameraInfo.
    pub camera_info: String,
    /// The depth camera's CameraInfo, for depth recorded without `align_depth`
    /// (`/camera/depth/image_rect_raw`): depth is then registered to the colour camera with it and
    /// the /tf_static transform between the two optical frames. Empty: depth is aligned to colour.
    pub depth_camera_info: String,
    /// Odometry (nav_msgs/Odometry, frame odom).
    pub odom: String,
    /// Static transforms (camera extrinsics).
    pub tf_static: String,
    /// Transforms (tf2_msgs/TFMessage), read with `pose_source: tf` (poses, and the extrinsics
    /// chain when it is published there); `map -> odom` is published on it with pose correction.
    pub tf: String,
    /// The bridge's "motion finished" (vln_msgs/DiscreteAction); empty: not subscribed.
    pub action_done: String,
    /// The simulator's object-id image (mono16), for `encoder: ground_truth`.
    pub label_image: String,
    /// The simulator's label names (std_msgs/String, JSON array by id), for `encoder: ground_truth`.
    pub label_names: String,
    /// Occupancy out (nav_msgs/OccupancyGrid).
    pub occupancy: String,
    /// Semantic colour image out (sensor_msgs/Image rgb8, one pixel per cell, rows = map rows).
    pub semantic: String,
    /// The query service (vln_msgs/QueryMap).
    pub query_service: String,
    /// The save service (std_srvs/Trigger).
    pub save_service: String,
}

impl Default for MapperTopics {
    fn default() -> Self {
        Self {
            color: "/camera/color/image_raw".into(),
            depth: "/camera/aligned_depth_to_color/image_raw".into(),
            camera_info: "/camera/color/camera_info".into(),
            depth_camera_info: String::new(),
            odom: "/odom".into(),
            tf_static: "/tf_static".into(),
            tf: "/tf".into(),
            action_done: "/vln/action_done".into(),
            label_image: "/vln/sim/label_image".into(),
            label_names: "/vln/sim/label_names".into(),
            occupancy: "/vln/vlmap/occupancy".into(),
            semantic: "/vln/vlmap/semantic".into(),
            query_service: "/vln/vlmap/query".into(),
            save_service: "~save".into(),
        }
    }
}

/// Every parameter of the `vln_mapper` node (and of `vln map`, which reads the same file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapperNodeConfig {
    /// The map core (resolution, depth range, heights, camera mount, pose matching).
    pub map: MapperConfig,
    /// Frame assembly.
    pub sync: SyncConfig,
    /// Which visual encoder; `map.feature_dim` is taken from it.
    pub encoder: EncoderKind,
    /// The ONNX visual encoder (`encoder: onnx`).
    pub visual_encoder: LsegEncoderConfig,
    /// The ONNX text encoder (labels of the semantic layer; ground-truth label embeddings).
    pub text_encoder: TextEncoderConfig,
    /// The simulator's semantic stand-in (`encoder: ground_truth`): `kind: ground_truth` (exact
    /// label embeddings) or `kind: lseg_like` (coarse, noisy, confusable; docs/semantics.md); an
    /// evaluation profile's `semantics` when `~profile` is set.
    pub semantics: SemanticsConfig,
    /// Labels of the semantic colour layer (index i gets `label_colour(i)`).
    pub default_labels: Vec<String>,
    /// Where the camera extrinsics come from.
    pub extrinsics: ExtrinsicsSource,
    /// Where each frame's pose comes from.
    pub pose_source: PoseSource,
    /// Depth scan matching against the map (`map -> odom`); off by default. On, the node maps
    /// each frame at its corrected pose, publishes the layers in `map_frame` and `map -> odom` on
    /// `topics.tf` (docs/vln_mapper.md, "Pose correction").
    pub pose_correction: PoseCorrectionConfig,
    /// The base frame of the extrinsics chain.
    pub base_frame: String,
    /// The camera optical frame of the extrinsics chain.
    pub camera_frame: String,
    /// Frame of the published OccupancyGrid and semantic image without pose correction, and the
    /// child of `map -> odom` with it.
    pub odom_frame: String,
    /// Frame of the layers and parent of `map -> odom` with pose correction (REP-105's `map`).
    pub map_frame: String,
    /// `map -> odom` is published this often with pose correction, Hz (REP-105 consumers look
    /// it up at their own stamps; AMCL and gmapping publish at 20-50 Hz).
    pub tf_publish_rate_hz: f64,
    /// `map -> odom` is stamped this far ahead of now, seconds (AMCL's `transform_tolerance`):
    /// a lookup at the newest odometry stamp finds it without extrapolating.
    pub transform_tolerance_s: f64,
    /// Occupancy and semantic layers published this often, Hz.
    pub publish_rate_hz: f64,
    /// The per-frame processing time (geometry, fusion, encoder; mean ms per frame) is logged at
    /// info level this often, seconds; 0: never.
    pub timing_log_period_s: f64,
    /// Where the map is saved (`~save`, autosave, shutdown); empty: never saved.
    pub save_path: String,
    /// Save on shutdown.
    pub save_on_shutdown: bool,
    /// The map is also saved to `save_path` this often, seconds, so that a crash loses at most this
    /// much of it; 0: only on `~save` and shutdown.
    pub autosave_period_s: f64,
    /// On start, continue from the map at `save_path` when this same roslaunch run (the master's
    /// `/run_id`) wrote it: a node respawned after a crash goes on with its map, a new launch
    /// starts empty. Ignored when `load_path` is set.
    pub resume_same_run: bool,
    /// A saved map to continue from; empty: start empty.
    pub load_path: String,
    /// Topic and service names.
    pub topics: MapperTopics,
}

impl MapperNodeConfig {
    /// Checks the node's own fields and the map's (the pipeline checks the rest when it is built).
    pub fn validate(&self) -> Result<()> {
        self.map.validate().context("config map")?;
        anyhow::ensure!(
            self.autosave_period_s.is_finite() && self.autosave_period_s >= 0.0,
            "config autosave_period_s must be >= 0, got {}",
            self.autosave_period_s
        );
        anyhow::ensure!(
            self.tf_publish_rate_hz.is_finite()
                && self.tf_publish_rate_hz > 0.0
                && self.tf_publish_rate_hz <= 1000.0,
            "config tf_publish_rate_hz must be in (0, 1000], got {}",
            self.tf_publish_rate_hz
        );
        anyhow::ensure!(
            self.transform_tolerance_s.is_finite() && self.transform_tolerance_s >= 0.0,
            "config transform_tolerance_s must be >= 0, got {}",
            self.transform_tolerance_s
        );
        anyhow::ensure!(
            !self.pose_correction.enabled || self.map_frame != self.odom_frame,
            "config map_frame and odom_frame must differ with pose_correction.enabled (both {:?})",
            self.map_frame
        );
        Ok(())
    }

    /// The frame the map's layers are in: `map_frame` with pose correction, `odom_frame` without.
    pub fn layers_frame(&self) -> &str {
        if self.pose_correction.enabled {
            &self.map_frame
        } else {
            &self.odom_frame
        }
    }
}

/// `map -> odom` as a `/tf` message stamped `stamp`.
pub fn map_to_odom_msg(
    map_frame: &str,
    odom_frame: &str,
    stamp: Stamp,
    map_from_odom: vln_core::Pose2,
) -> tf2_msgs::TFMessage {
    let mut t = vln_msgs::geometry_msgs::TransformStamped::default();
    t.header.frame_id = map_frame.into();
    t.header.stamp = vln_ros::convert::time_from_stamp(stamp);
    t.child_frame_id = odom_frame.into();
    t.transform.translation.x = map_from_odom.x_m;
    t.transform.translation.y = map_from_odom.y_m;
    t.transform.rotation = vln_ros::convert::quaternion_from_yaw(map_from_odom.yaw_rad);
    tf2_msgs::TFMessage { transforms: vec![t] }
}

impl Default for MapperNodeConfig {
    fn default() -> Self {
        Self {
            map: MapperConfig::default(),
            sync: SyncConfig::default(),
            encoder: EncoderKind::Onnx,
            visual_encoder: LsegEncoderConfig::default(),
            text_encoder: TextEncoderConfig::default(),
            semantics: SemanticsConfig::default(),
            default_labels: vln_core::MAP_LAYER_LABELS.map(String::from).to_vec(),
            extrinsics: ExtrinsicsSource::TfStatic,
            pose_source: PoseSource::Odometry,
            pose_correction: PoseCorrectionConfig::default(),
            base_frame: "base_footprint".into(),
            camera_frame: "camera_color_optical_frame".into(),
            odom_frame: "odom".into(),
            map_frame: "map".into(),
            tf_publish_rate_hz: 30.0,
            transform_tolerance_s: 0.1,
            publish_rate_hz: 1.0,
            timing_log_period_s: 10.0,
            save_path: "vln_map.vlmap".into(),
            save_on_shutdown: true,
            autosave_period_s: 10.0,
            resume_same_run: true,
            load_path: String::new(),
            topics: MapperTopics::default(),
        }
    }
}

/// Static transforms by child frame: the parent and `parent_from_child`.
#[derive(Debug, Clone, Default)]
pub struct TfTree {
    parent_of: HashMap<String, (String, Isometry3<f64>)>,
}

fn frame_name(name: &str) -> String {
    crate::map_frame::frame_name(name).to_owned()
}

impl TfTree {
    /// Adds the transforms of a TFMessage (later ones replace earlier ones of the same child).
    pub fn insert(&mut self, msg: &tf2_msgs::TFMessage) {
        for t in &msg.transforms {
            let tr = &t.transform.translation;
            let r = &t.transform.rotation;
            let q = UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z));
            let iso = Isometry3::from_parts(Translation3::new(tr.x, tr.y, tr.z), q);
            self.parent_of.insert(frame_name(&t.child_frame_id), (frame_name(&t.header.frame_id), iso));
        }
    }

    /// `target_from_source` between any two frames of one tree (through their common root),
    /// `None` while a link is missing.
    pub fn lookup(&self, target: &str, source: &str) -> Option<Isometry3<f64>> {
        let (root_t, root_from_target) = self.to_root(target);
        let (root_s, root_from_source) = self.to_root(source);
        (root_t == root_s).then(|| root_from_target.inverse() * root_from_source)
    }

    /// The root of `frame`'s tree and `root_from_frame`.
    fn to_root(&self, frame: &str) -> (String, Isometry3<f64>) {
        let (mut cur, mut acc) = (frame_name(frame), Isometry3::identity());
        for _ in 0..64 {
            let Some((parent, parent_from_cur)) = self.parent_of.get(&cur) else { break };
            acc = parent_from_cur * acc;
            cur = parent.clone();
        }
        (cur, acc)
    }

    /// `base_from_child` through the chain of parents, `None` while a link is missing.
    pub fn chain(&self, base: &str, child: &str) -> Option<Isometry3<f64>> {
        let (base, mut cur) = (frame_name(base), frame_name(child));
        let mut acc = Isometry3::identity();
        for _ in 0..64 {
            if cur == base {
                return Some(acc);
            }
            let (parent, parent_from_cur) = self.parent_of.get(&cur)?;
            acc = parent_from_cur * acc;
            cur = parent.clone();
        }
        None
    }
}

/// Messages into the pipeline: decoding, conversions, extrinsics. Used by the node's callbacks and
/// by `vln map`'s bag loop.
pub struct MapperCore {
    /// The pipeline and its map.
    pub pipeline: FramePipeline,
    tf: TfTree,
    extrinsics: ExtrinsicsSource,
    base_frame: String,
    camera_frame: String,
    have_tf: bool,
    /// Unaligned depth: registered to the colour camera with these (see `topics.depth_camera_info`).
    registration: Option<Registration>,
    warned_depth_frame: bool,
    /// `pose_source: tf`: the frames of the pose (odom, base); `None` with odometry.
    pose_from_tf: Option<(String, String)>,
    /// `encoder: ground_truth`: the label image topic.
    label_topic: Option<String>,
    warned_no_labels: bool,
}

/// Frames integrated without a label image before `encoder: ground_truth` says it maps geometry only.
const FRAMES_BEFORE_NO_LABELS_WARNING: u64 = 10;

/// What registering unaligned depth to the colour camera needs, as it arrives.
#[derive(Debug, Clone, Default)]
struct Registration {
    depth: Option<vln_core::Intrinsics>,
    u16_scale_m: f64,
    logged: bool,
    /// The newest depth image that came before the depth CameraInfo (a driver publishes the
    /// image, then its info), and its frame: registered when the info arrives.
    pending: Option<(DepthInput, String)>,
}

impl MapperCore {
    /// A core over an empty map (or the map at `config.load_path`) with `feature_dim` channels.
    pub fn new(config: &MapperNodeConfig, feature_dim: usize, max_queued_jobs: usize) -> Result<Self> {
        let want_labels = config.encoder == EncoderKind::GroundTruth;
        let sync = SyncConfig { max_queued_jobs, ..config.sync.clone() };
        let pipeline = if config.load_path.is_empty() {
            let map_config = MapperConfig { feature_dim, ..config.map.clone() };
            FramePipeline::new(map_config, sync, want_labels).context("building the map")?
        } else {
            let map = VlMap::load(std::path::Path::new(&config.load_path))
                .with_context(|| format!("loading the map {}", config.load_path))?;
            if map.feature_dim() != feature_dim {
                bail!(
                    "the map {} has C = {}, the encoder {feature_dim}",
                    config.load_path,
                    map.feature_dim()
                );
            }
            FramePipeline::resume(map, sync, want_labels)?
        };
        let mut pipeline = pipeline;
        if config.pose_correction.enabled {
            pipeline
                .set_pose_corrector(PoseCorrector::new(&config.pose_correction).context("pose_correction")?);
        }
        Ok(Self {
            pipeline,
            tf: TfTree::default(),
            extrinsics: config.extrinsics,
            base_frame: config.base_frame.clone(),
            camera_frame: config.camera_frame.clone(),
            have_tf: false,
            registration: (!config.topics.depth_camera_info.is_empty()).then(|| Registration {
                u16_scale_m: config.map.depth_u16_scale_m,
                ..Registration::default()
            }),
            warned_depth_frame: false,
            pose_from_tf: (config.pose_source == PoseSource::Tf)
                .then(|| (config.odom_frame.clone(), config.base_frame.clone())),
            label_topic: want_labels.then(|| config.topics.label_image.clone()),
            warned_no_labels: false,
        })
    }

    /// A colour image.
    pub fn on_color(&mut self, msg: &sensor_msgs::Image) {
        self.push_color(stamp_from_time(msg.header.stamp), images::decode_rgb(msg));
    }

    /// A compressed colour image (image_transport's `compressed`: JPEG or PNG).
    pub fn on_compressed_color(&mut self, msg: &sensor_msgs::CompressedImage) {
        self.push_color(stamp_from_time(msg.header.stamp), compressed::decode_compressed_rgb(msg));
    }

    fn push_color(&mut self, stamp: Stamp, decoded: Result<images::RgbBuffer, images::ImageError>) {
        match decoded {
            Ok(b) => {
                self.pipeline.push_color(ColorInput { stamp, width: b.width, height: b.height, rgb: b.rgb })
            }
            Err(e) => self.pipeline.skip(SkipReason::BadColorImage, Some(stamp), &e.to_string()),
        }
    }

    /// A depth image.
    pub fn on_depth(&mut self, msg: &sensor_msgs::Image) {
        self.push_depth(stamp_from_time(msg.header.stamp), &msg.header.frame_id, images::decode_depth(msg));
    }

    /// A compressed depth image (image_transport's `compressedDepth`).
    pub fn on_compressed_depth(&mut self, msg: &sensor_msgs::CompressedImage) {
        let decoded = compressed::decode_compressed_depth(msg);
        self.push_depth(stamp_from_time(msg.header.stamp), &msg.header.frame_id, decoded);
    }

    fn push_depth(
        &mut self,
        stamp: Stamp,
        frame_id: &str,
        decoded: Result<images::DepthBuffer, images::ImageError>,
    ) {
        let b = match decoded {
            Ok(b) => b,
            Err(e) => return self.pipeline.skip(SkipReason::BadDepthImage, Some(stamp), &e.to_string()),
        };
        let depth = match b.values {
            DepthValues::Millimetres(v) => DepthBuffer::U16(v),
            DepthValues::Metres(v) => DepthBuffer::F32M(v),
        };
        let depth = DepthInput { stamp, width: b.width, height: b.height, depth };
        self.register_and_push(depth, frame_id);
    }

    fn register_and_push(&mut self, depth: DepthInput, frame_id: &str) {
        let stamp = depth.stamp;
        let Some(reg) = self.registration.as_mut() else {
            if !self.warned_depth_frame
                && !frame_id.is_empty()
                && frame_name(frame_id) != frame_name(&self.camera_frame)
            {
                warn!(depth_frame = frame_id, colour_frame = %self.camera_frame,
                      "depth is not in the colour camera's frame but is used as aligned to it: set \
                       topics.depth_camera_info to register unaligned depth (or camera_frame)");
                self.warned_depth_frame = true;
            }
            self.pipeline.push_depth(depth);
            return self.check_labels_heard();
        };
        let color_from_depth = self.tf.lookup(&self.camera_frame, frame_id);
        let color = self.pipeline.intrinsics();
        if reg.depth.is_none() && color.is_some() && color_from_depth.is_some() {
            // Wait for this image's CameraInfo; an older waiting image is dropped.
            if let Some((old, _)) = reg.pending.replace((depth, frame_id.to_string())) {
                let reason = "unaligned depth replaced by a newer one before the depth CameraInfo";
                self.pipeline.skip(SkipReason::UnregisteredDepth, Some(old.stamp), reason);
            }
            return;
        }
        let (Some(color), Some(depth_k), Some(color_from_depth)) = (color, reg.depth, color_from_depth)
        else {
            let reason = format!(
                "unaligned depth in {frame_id:?} before {}",
                [
                    color.is_none().then_some("the colour CameraInfo"),
                    reg.depth.is_none().then_some("the depth CameraInfo"),
                    color_from_depth.is_none().then_some("a /tf_static path to the colour optical frame"),
                ]
                .into_iter()
                .flatten()
                .collect::<Vec<_>>()
                .join(", ")
            );
            return self.pipeline.skip(SkipReason::UnregisteredDepth, Some(stamp), &reason);
        };
        if !reg.logged {
            let t = color_from_depth.translation.vector;
            info!(depth_frame = frame_id, colour_frame = %self.camera_frame, x_m = t.x, y_m = t.y, z_m = t.z,
                  "registering unaligned depth to the colour camera");
            reg.logged = true;
        }
        match vln_mapper::register_depth(&depth, &depth_k, &color, &color_from_depth, reg.u16_scale_m) {
            Ok(registered) => self.pipeline.push_depth(registered),
            Err(e) => self.pipeline.skip(SkipReason::BadDepthImage, Some(stamp), &e.to_string()),
        }
        self.check_labels_heard();
    }

    /// With `encoder: ground_truth`, says once when frames keep coming without label images
    /// (a recording of a real robot): the map is then geometry only.
    fn check_labels_heard(&mut self) {
        if self.warned_no_labels
            || self.pipeline.has_labels()
            || self.pipeline.stats().frames_used < FRAMES_BEFORE_NO_LABELS_WARNING
        {
            return;
        }
        if let Some(topic) = &self.label_topic {
            self.warned_no_labels = true;
            warn!(%topic, frames = self.pipeline.stats().frames_used,
                  "encoder ground_truth but no label image has come (not a simulator recording?): mapping \
                   geometry only, landmarks will not be found; use encoder onnx with real models");
        }
    }

    /// The depth camera's CameraInfo (used only when depth is registered to colour).
    pub fn on_depth_camera_info(&mut self, msg: &sensor_msgs::CameraInfo) {
        let Some(reg) = self.registration.as_mut() else { return };
        match intrinsics_from_camera_info(msg) {
            Ok(k) => reg.depth = Some(k),
            Err(e) => {
                return self.pipeline.skip(SkipReason::BadCameraInfo, None, &format!("depth camera: {e}"))
            }
        }
        if let Some((depth, frame_id)) = reg.pending.take() {
            self.register_and_push(depth, &frame_id);
        }
    }

    /// A ground-truth label image.
    pub fn on_label_image(&mut self, msg: &sensor_msgs::Image) {
        let stamp = stamp_from_time(msg.header.stamp);
        if let Some(topic) = self.label_topic.as_ref().filter(|_| !self.pipeline.has_labels()) {
            info!(%topic, "ground-truth label images arriving: semantic features on");
        }
        match images::decode_mono16(msg) {
            Ok(ids) => self.pipeline.push_labels(LabelInput {
                stamp,
                width: msg.width,
                height: msg.height,
                ids: ids.into_iter().map(u32::from).collect(),
            }),
            Err(e) => self.pipeline.skip(SkipReason::BadLabelImage, Some(stamp), &e.to_string()),
        }
    }

    /// A CameraInfo.
    pub fn on_camera_info(&mut self, msg: &sensor_msgs::CameraInfo) {
        match intrinsics_from_camera_info(msg) {
            Ok(k) => self.pipeline.set_intrinsics(k),
            Err(e) => self.pipeline.skip(SkipReason::BadCameraInfo, None, &e.to_string()),
        }
    }

    /// An odometry message (ignored with `pose_source: tf`).
    pub fn on_odometry(&mut self, msg: &nav_msgs::Odometry) {
        if self.pose_from_tf.is_some() {
            return;
        }
        match pose_from_odometry(msg) {
            Ok((stamp, pose)) => self.pipeline.push_odometry(stamp, pose),
            Err(e) => self.pipeline.skip(SkipReason::BadOdometry, None, &e.to_string()),
        }
    }

    /// Transforms (`pose_source: tf`): each message that completes `odom_frame` -> `base_frame`
    /// gives the pose at its newest stamp, its planar part to the pose buffer and the base's
    /// height, pitch and roll to the extrinsics. Ignored with `pose_source: odometry`.
    pub fn on_tf(&mut self, msg: &tf2_msgs::TFMessage) {
        let Some((odom, base)) = self.pose_from_tf.clone() else { return };
        self.tf.insert(msg);
        let Some(odom_from_base) = self.tf.chain(&odom, &base) else { return };
        let Some(stamp) = msg.transforms.iter().map(|t| stamp_from_time(t.header.stamp)).max() else {
            return;
        };
        let (pose, level_from_base) = planar_pose(&odom_from_base);
        if !pose.x_m.is_finite() || !pose.y_m.is_finite() || !pose.yaw_rad.is_finite() {
            return self.pipeline.skip(SkipReason::BadOdometry, Some(stamp), "a /tf pose with NaN values");
        }
        let base_from_camera = match self.extrinsics {
            ExtrinsicsSource::TfStatic => self.tf.chain(&self.base_frame, &self.camera_frame),
            ExtrinsicsSource::Config => Some(self.pipeline.map().config().camera_mount.base_from_camera()),
        };
        let Some(base_from_camera) = base_from_camera else { return };
        if !self.have_tf {
            let t = level_from_base.translation.vector;
            info!(odom = %odom, base = %base, height_m = t.z, camera = %self.camera_frame, "poses from /tf");
            self.have_tf = true;
        }
        self.pipeline.set_base_from_camera(level_from_base * base_from_camera);
        self.pipeline.push_odometry(stamp, pose);
    }

    /// Static transforms: sets the extrinsics once the chain to the camera is complete (and keeps
    /// the camera-to-camera transforms that registration needs).
    pub fn on_tf_static(&mut self, msg: &tf2_msgs::TFMessage) {
        self.tf.insert(msg);
        // With poses from /tf, the extrinsics are set with each pose (they include the base's tilt).
        if self.extrinsics != ExtrinsicsSource::TfStatic || self.pose_from_tf.is_some() {
            return;
        }
        if let Some(iso) = self.tf.chain(&self.base_frame, &self.camera_frame) {
            if !self.have_tf {
                let t = iso.translation.vector;
                info!(x_m = t.x, y_m = t.y, z_m = t.z, base = %self.base_frame, camera = %self.camera_frame,
                      "camera extrinsics from /tf_static");
            }
            self.have_tf = true;
            self.pipeline.set_base_from_camera(iso);
        }
    }

    /// One recorded message (a bag record's bytes on `topic`), dispatched as the node's subscribers
    /// do; the image transport follows the topic's name. Undecodable bytes are skipped with their
    /// reason. `vln map`'s bag loop and the fuzz target `mapper_record` use it.
    pub fn on_recorded(
        &mut self,
        encoders: &mut Encoders,
        config: &MapperNodeConfig,
        topic: &str,
        data: &[u8],
    ) {
        let t = &config.topics;
        let bad = |core: &mut Self, reason: SkipReason, e: &dyn std::fmt::Display| {
            core.pipeline.skip(reason, None, &format!("undecodable {topic} record: {e}"));
        };
        // Arrays are checked against the record before rosrust reserves them (vln_ros::wire).
        use sensor_msgs::{CameraInfo, CompressedImage, Image};
        let raw = ImageTransport::of_topic(topic) == ImageTransport::Raw;
        if topic == t.color && raw {
            match wire::decode::<Image>(data, wire::IMAGE) {
                Ok(m) => self.on_color(&m),
                Err(e) => bad(self, SkipReason::BadColorImage, &e),
            }
        } else if topic == t.color {
            match wire::decode::<CompressedImage>(data, wire::COMPRESSED_IMAGE) {
                Ok(m) => self.on_compressed_color(&m),
                Err(e) => bad(self, SkipReason::BadColorImage, &e),
            }
        } else if topic == t.depth && raw {
            match wire::decode::<Image>(data, wire::IMAGE) {
                Ok(m) => self.on_depth(&m),
                Err(e) => bad(self, SkipReason::BadDepthImage, &e),
            }
        } else if topic == t.depth {
            match wire::decode::<CompressedImage>(data, wire::COMPRESSED_IMAGE) {
                Ok(m) => self.on_compressed_depth(&m),
                Err(e) => bad(self, SkipReason::BadDepthImage, &e),
            }
        } else if topic == t.camera_info {
            match wire::decode::<CameraInfo>(data, wire::CAMERA_INFO) {
                Ok(m) => self.on_camera_info(&m),
                Err(e) => bad(self, SkipReason::BadCameraInfo, &e),
            }
        } else if !t.depth_camera_info.is_empty() && topic == t.depth_camera_info {
            match wire::decode::<CameraInfo>(data, wire::CAMERA_INFO) {
                Ok(m) => self.on_depth_camera_info(&m),
                Err(e) => bad(self, SkipReason::BadCameraInfo, &e),
            }
        } else if topic == t.odom {
            match nav_msgs::Odometry::decode(data) {
                Ok(m) => self.on_odometry(&m),
                Err(e) => bad(self, SkipReason::BadOdometry, &e),
            }
        } else if config.pose_source == PoseSource::Tf && topic == t.tf {
            match tf2_msgs::TFMessage::decode(data) {
                Ok(m) => self.on_tf(&m),
                Err(e) => bad(self, SkipReason::BadOdometry, &e),
            }
        } else if topic == t.tf_static {
            if let Ok(m) = tf2_msgs::TFMessage::decode(data) {
                self.on_tf_static(&m);
            }
        } else if config.encoder == EncoderKind::GroundTruth && topic == t.label_image {
            match wire::decode::<Image>(data, wire::IMAGE) {
                Ok(m) => self.on_label_image(&m),
                Err(e) => bad(self, SkipReason::BadLabelImage, &e),
            }
        } else if config.encoder == EncoderKind::GroundTruth && topic == t.label_names {
            let names = std_msgs::String::decode(data)
                .map_err(anyhow::Error::from)
                .and_then(|m| label_names_from_json(&m.data))
                .and_then(|names| encoders.set_label_names(&names));
            if let Err(e) = names {
                tracing::warn!(error = %format!("{e:#}"), "label names refused");
            }
        }
    }
}

/// `odom_from_base` split into the planar pose (x, y and the heading of the base's x axis) and
/// the rest (`level_from_base`: the base's height, pitch and roll over the floor), so that
/// `odom_from_base = planar * level_from_base`.
pub fn planar_pose(odom_from_base: &Isometry3<f64>) -> (vln_core::Pose2, Isometry3<f64>) {
    let t = odom_from_base.translation.vector;
    let heading = odom_from_base.rotation * nalgebra::Vector3::x();
    let yaw = heading.y.atan2(heading.x);
    let planar = Isometry3::from_parts(
        Translation3::new(t.x, t.y, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    );
    (vln_core::Pose2::new(t.x, t.y, yaw), planar.inverse() * odom_from_base)
}

/// Which part of the mapper's per-frame work a duration belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameWork {
    /// Geometry and occupancy of one integrated frame (projection, rays, merge).
    Geometry,
    /// Fusing one encoder output into the map.
    Fusion,
    /// Running the visual encoder on one frame.
    Encoder,
}

/// Mean processing time per frame over a window of `period` (wall time), for the node's
/// periodic "mapper processing time" line.
#[derive(Debug, Clone)]
pub struct FrameTiming {
    period: Duration,
    window_start: Instant,
    /// (frames, seconds) per `FrameWork`, in its declaration order.
    sums: [(u64, f64); 3],
}

/// One window of [`FrameTiming`]: frames and mean milliseconds per frame of each kind of work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingReport {
    /// Wall time the window covers, seconds.
    pub window_s: f64,
    /// Frames integrated (geometry).
    pub frames: u64,
    /// Mean geometry time per integrated frame, ms (0 when no frame).
    pub geometry_ms_per_frame: f64,
    /// Encoder outputs fused.
    pub fused: u64,
    /// Mean fusion time per fused frame, ms.
    pub fusion_ms_per_frame: f64,
    /// Frames encoded.
    pub encoded: u64,
    /// Mean encoder time per frame, ms.
    pub encoder_ms_per_frame: f64,
}

impl FrameTiming {
    /// A window of `period_s` seconds starting at `now`; a period of 0 (or less) never reports.
    pub fn new(period_s: f64, now: Instant) -> Self {
        let period = if period_s.is_finite() && period_s > 0.0 {
            Duration::from_secs_f64(period_s)
        } else {
            Duration::MAX
        };
        Self { period, window_start: now, sums: [(0, 0.0); 3] }
    }

    /// Adds `frames` frames of `work` that took `elapsed` in all.
    pub fn record(&mut self, work: FrameWork, frames: u64, elapsed: Duration) {
        let s = &mut self.sums[work as usize];
        s.0 += frames;
        s.1 += elapsed.as_secs_f64();
    }

    /// The finished window's means when `period` has passed since it started (and a new window
    /// from `now`), else `None`.
    pub fn report(&mut self, now: Instant) -> Option<TimingReport> {
        let window = now.checked_duration_since(self.window_start)?;
        if window < self.period {
            return None;
        }
        let ms = |(n, s): (u64, f64)| if n > 0 { s * 1000.0 / n as f64 } else { 0.0 };
        let [g, f, e] = self.sums;
        self.sums = [(0, 0.0); 3];
        self.window_start = now;
        Some(TimingReport {
            window_s: window.as_secs_f64(),
            frames: g.0,
            geometry_ms_per_frame: ms(g),
            fused: f.0,
            fusion_ms_per_frame: ms(f),
            encoded: e.0,
            encoder_ms_per_frame: ms(e),
        })
    }

    /// Logs the window's means at info level when it is over (see [`FrameTiming::report`]).
    pub fn log_if_due(&mut self, now: Instant) {
        if let Some(r) = self.report(now) {
            info!(
                window_s = r.window_s,
                frames = r.frames,
                geometry_ms_per_frame = r.geometry_ms_per_frame,
                fused = r.fused,
                fusion_ms_per_frame = r.fusion_ms_per_frame,
                encoded = r.encoded,
                encoder_ms_per_frame = r.encoder_ms_per_frame,
                "mapper processing time"
            );
        }
    }
}

/// The label names of `/vln/sim/label_names` (a JSON array indexed by id) as an id table.
pub fn label_names_from_json(text: &str) -> Result<BTreeMap<u32, String>> {
    let names: Vec<String> =
        serde_json::from_str(text).context("label names must be a JSON array of strings")?;
    Ok(names.into_iter().enumerate().filter(|(_, n)| !n.is_empty()).map(|(i, n)| (i as u32, n)).collect())
}

/// The configured encoder and the text encoder behind the labels.
pub struct Encoders {
    /// The text encoder (absent for `encoder: none`).
    pub text: Option<OnnxTextEncoder>,
    /// The visual encoder; for ground truth it exists once the label names are known.
    pub visual: Option<Box<dyn VisualEncoder>>,
    /// Embeddings of `default_labels`, K x C row-major.
    pub default_label_embeddings: Vec<f32>,
    kind: EncoderKind,
    semantics: SemanticsConfig,
    dim: usize,
}

impl Encoders {
    /// Loads what the config asks for (clear errors when a model is missing).
    pub fn load(config: &MapperNodeConfig) -> Result<Self> {
        let mut text = match config.encoder {
            EncoderKind::None => None,
            _ => Some(OnnxTextEncoder::load(&config.text_encoder).context("loading the text encoder")?),
        };
        let visual: Option<Box<dyn VisualEncoder>> = match config.encoder {
            EncoderKind::Onnx => Some(Box::new(
                OnnxVisualEncoder::load(&config.visual_encoder).context("loading the visual encoder")?,
            )),
            _ => None,
        };
        let dim = match (&visual, &text) {
            (Some(v), Some(t)) if v.feature_dim() != t.dim() => {
                bail!("visual encoder C = {} but text encoder C = {}", v.feature_dim(), t.dim())
            }
            (_, Some(t)) => t.dim(),
            _ => config.map.feature_dim,
        };
        let mut default_label_embeddings = Vec::new();
        if let Some(t) = text.as_mut() {
            if !config.default_labels.is_empty() {
                let labels: Vec<&str> = config.default_labels.iter().map(String::as_str).collect();
                let e = t.encode(&labels).context("embedding the default labels")?;
                for i in 0..e.len() {
                    default_label_embeddings.extend_from_slice(e.row(i).unwrap_or(&[]));
                }
            }
        }
        Ok(Self {
            text,
            visual,
            default_label_embeddings,
            kind: config.encoder,
            semantics: config.semantics.clone(),
            dim,
        })
    }

    /// Channels C of the features.
    pub fn feature_dim(&self) -> usize {
        self.dim
    }

    /// Whether frames should be handed to the encoder at all.
    pub fn wants_frames(&self) -> bool {
        self.kind != EncoderKind::None
    }

    /// Builds the ground-truth encoder from the simulator's label names.
    pub fn set_label_names(&mut self, names: &BTreeMap<u32, String>) -> Result<()> {
        if self.kind != EncoderKind::GroundTruth {
            return Ok(());
        }
        let Some(text) = self.text.as_mut() else { return Ok(()) };
        let encoder =
            self.semantics.build(names, text).context("building the simulator's semantics encoder")?;
        info!(labels = names.len(), semantics = self.semantics.kind(), "simulator semantics encoder ready");
        self.visual = Some(encoder);
        Ok(())
    }

    /// Gives fused features back to the encoder (their memory is reused for the next frame).
    pub fn recycle(&mut self, encoded: Result<vln_models::FeatureImage>) {
        if let (Ok(features), Some(visual)) = (encoded, self.visual.as_mut()) {
            visual.recycle(features);
        }
    }

    /// Encodes a job's frame.
    pub fn encode(&mut self, job: &EncodeJob) -> Result<vln_models::FeatureImage> {
        let Some(visual) = self.visual.as_mut() else {
            bail!("the ground-truth encoder has no label names yet ({} not received)", "label_names");
        };
        let frame = CameraFrame {
            width: job.color.width,
            height: job.color.height,
            rgb: &job.color.rgb,
            object_ids: job.object_ids.as_deref(),
        };
        Ok(visual.encode(&frame)?)
    }
}

/// Runs the encoder on a job and fuses the result (or counts the failure).
pub fn encode_and_fuse(pipeline: &mut FramePipeline, encoders: &mut Encoders, job: &EncodeJob) {
    let encoded = encoders.encode(job);
    fuse_encoded(pipeline, job, &encoded);
    encoders.recycle(encoded);
}

/// Fuses the encoder's output for `job` (with the job's own depth and pose), or counts the
/// encoder's failure; true when features went into the map.
pub fn fuse_encoded(
    pipeline: &mut FramePipeline,
    job: &EncodeJob,
    encoded: &Result<vln_models::FeatureImage>,
) -> bool {
    match encoded {
        Ok(f) => {
            let view = FeatureImage { channels: f.c, height: f.h, width: f.w, data: &f.data, grid: f.grid };
            pipeline.fuse(job, &view).is_some()
        }
        Err(e) => {
            pipeline.encoder_failed(job, &format!("{e:#}"));
            false
        }
    }
}

/// The occupancy layer as a nav_msgs/OccupancyGrid in the odometry frame: the map window with its
/// rows flipped (ROS grids grow along +y = left, map rows grow down = right), origin at the
/// window's bottom-left corner in odom metres; 0 free, 100 obstacle, -1 unknown.
pub fn occupancy_msg(grid: &OccupancyGrid, frame_id: &str, stamp: Stamp) -> nav_msgs::OccupancyGrid {
    let res = grid.frame.resolution_m;
    let o = grid.frame.origin_cell();
    let (w, h) = (grid.width as usize, grid.height as usize);
    let bottom_row = grid.origin.row + grid.height as i32 - 1;
    let mut data = vec![-1i8; w * h];
    for j in 0..h {
        let row = bottom_row - j as i32;
        for i in 0..w {
            let cell = Cell { col: grid.origin.col + i as i32, row };
            data[j * w + i] = match grid.get(cell) {
                Some(Occupancy::Free) => 0,
                Some(Occupancy::Obstacle) => 100,
                _ => -1,
            };
        }
    }
    let header = images::header(stamp, frame_id);
    let origin = vln_msgs::geometry_msgs::Pose {
        position: vln_msgs::geometry_msgs::Point {
            x: (f64::from(grid.origin.col - o.col) - 0.5) * res,
            y: (f64::from(o.row - bottom_row) - 0.5) * res,
            z: 0.0,
        },
        orientation: vln_msgs::geometry_msgs::Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
    };
    nav_msgs::OccupancyGrid {
        info: nav_msgs::MapMetaData {
            map_load_time: header.stamp,
            resolution: res as f32,
            width: grid.width,
            height: grid.height,
            origin,
        },
        header,
        data,
    }
}

/// The semantic layer as an rgb8 image (row 0 = the window's top map row, as seen from above with
/// the robot's start heading to the right).
pub fn semantic_msg(image: &SemanticImage, frame_id: &str, stamp: Stamp) -> Result<sensor_msgs::Image> {
    let rgb: Vec<u8> = image.data.iter().flatten().copied().collect();
    Ok(images::encode_rgb8(images::header(stamp, frame_id), image.width, image.height, &rgb)?)
}

/// Answers a QueryMap request from the map.
pub fn answer_query(map: &VlMap, req: &vm::QueryMapReq) -> vm::QueryMapRes {
    let frame = map.frame();
    let mut res = vm::QueryMapRes {
        feature_dim: map.feature_dim() as u32,
        resolution_m: frame.resolution_m,
        frame_width_cells: frame.width_cells,
        frame_height_cells: frame.height_cells,
        ..Default::default()
    };
    if req.num_labels as usize > vln_core::MAX_QUERY_LABELS {
        res.message = format!(
            "{} labels: a query holds at most {} (best_label is an int16)",
            req.num_labels,
            vln_core::MAX_QUERY_LABELS
        );
        warn!(labels = req.num_labels, "map query refused: too many labels");
        return res;
    }
    let started = std::time::Instant::now();
    let scored_before = map.query_cache_stats().scored;
    match map.query_scored(&req.text_embeddings, req.num_labels as usize, req.num_scored_labels as usize) {
        Ok(answer) => {
            let grid = &answer.best;
            debug!(
                labels = req.num_labels,
                cells = map.feature_cells(),
                rescored = map.query_cache_stats().scored - scored_before,
                ms = started.elapsed().as_secs_f64() * 1e3,
                "map query answered"
            );
            res.success = true;
            res.origin_col = grid.origin.col;
            res.origin_row = grid.origin.row;
            res.width = grid.width;
            res.height = grid.height;
            // Every index fits: num_labels <= MAX_QUERY_LABELS was checked above.
            res.best_label = grid
                .data
                .iter()
                .map(|l| l.map_or(-1, |l| i16::try_from(l.label).unwrap_or(i16::MAX)))
                .collect();
            res.score = grid.data.iter().map(|l| l.map_or(0.0, |l| l.score)).collect();
            res.label_scores = answer.scores;
        }
        Err(e) => {
            warn!(error = %e, "map query refused");
            res.message = e.to_string();
        }
    }
    res
}

/// The saved-map path of the config, `None` when saving is off.
pub fn save_path(config: &MapperNodeConfig) -> Option<PathBuf> {
    (!config.save_path.is_empty()).then(|| PathBuf::from(&config.save_path))
}

/// Where the mapper keeps its map across restarts: the map file (written atomically by
/// [`VlMap::save`]) and beside it, in `<file>.run`, the roslaunch run that wrote it.
#[derive(Debug, Clone, PartialEq)]
pub struct MapStore {
    path: PathBuf,
    run_id: Option<String>,
}

impl MapStore {
    /// The store at `path` for the run `run_id` (`None`: not under roslaunch, never resumed).
    pub fn new(path: PathBuf, run_id: Option<String>) -> Self {
        Self { path, run_id: run_id.filter(|r| !r.is_empty()) }
    }

    /// The map file.
    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    fn marker(&self) -> PathBuf {
        let mut name = self.path.file_name().unwrap_or_default().to_os_string();
        name.push(".run");
        self.path.with_file_name(name)
    }

    /// Saves `map`, then marks the file as this run's.
    pub fn save(&self, map: &VlMap) -> Result<()> {
        map.save(&self.path).with_context(|| format!("saving the map to {}", self.path.display()))?;
        let marker = self.marker();
        match &self.run_id {
            Some(run) => {
                crate::write_atomically(&marker, run.as_bytes())
                    .with_context(|| format!("writing {}", marker.display()))?;
            }
            // Saved outside a run: no run may resume it.
            None => match std::fs::remove_file(&marker) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(e).with_context(|| format!("removing {}", marker.display()))
                }
                _ => {}
            },
        }
        Ok(())
    }

    /// Whether the map file was last saved by this run (the node is a respawn of itself).
    pub fn saved_by_this_run(&self) -> bool {
        let Some(run) = &self.run_id else {
            return false;
        };
        self.path.is_file() && std::fs::read_to_string(self.marker()).is_ok_and(|m| m == *run)
    }
}

/// The mapper's core at start-up: from `config.load_path` if set; else, with
/// `config.resume_same_run`, from the map this run saved before a restart (a map that does not load
/// is logged and the node starts empty, so a bad file never keeps a respawning node down); else
/// empty. Returns the core and the number of observed cells resumed.
pub fn start_core(
    config: &MapperNodeConfig,
    feature_dim: usize,
    max_queued_jobs: usize,
    store: Option<&MapStore>,
) -> Result<(MapperCore, Option<usize>)> {
    let resume =
        store.filter(|s| config.load_path.is_empty() && config.resume_same_run && s.saved_by_this_run());
    if let Some(store) = resume {
        let from = MapperNodeConfig { load_path: store.path().display().to_string(), ..config.clone() };
        match MapperCore::new(&from, feature_dim, max_queued_jobs) {
            Ok(core) => {
                let cells = core.pipeline.map().observed_cells();
                info!(path = %store.path().display(), cells, "resumed the map this run saved before a restart");
                return Ok((core, Some(cells)));
            }
            Err(e) => warn!(path = %store.path().display(), error = format!("{e:#}"),
                "the map this run saved does not load: starting empty"),
        }
    }
    Ok((MapperCore::new(config, feature_dim, max_queued_jobs)?, None))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use vln_core::MapFrame;
    use vln_msgs::geometry_msgs;

    fn config_saving_to(path: &std::path::Path) -> MapperNodeConfig {
        MapperNodeConfig {
            encoder: EncoderKind::None,
            map: MapperConfig { feature_dim: 4, ..MapperConfig::default() },
            save_path: path.display().to_string(),
            ..MapperNodeConfig::default()
        }
    }

    fn map_with_cells(n: i32) -> VlMap {
        let mut map = VlMap::new(MapperConfig { feature_dim: 4, ..MapperConfig::default() }).unwrap();
        for i in 0..n {
            map.set_feature(Cell { col: i, row: 2 * i }, &[1.0, 0.0, 0.0, 0.0], 1).unwrap();
        }
        map
    }

    #[test]
    fn a_query_whose_label_index_overflows_int16_is_refused_and_one_that_fits_is_answered() {
        let map = map_with_cells(3);
        // Every label scores 0 but the last, which scores 1.
        let req = |k: usize| {
            let mut text_embeddings = vec![0.0f32; 4 * k];
            text_embeddings[4 * (k - 1)] = 1.0;
            vm::QueryMapReq { num_labels: k as u32, text_embeddings, num_scored_labels: 0 }
        };
        let res = answer_query(&map, &req(vln_core::MAX_QUERY_LABELS + 1));
        assert!(!res.success);
        assert!(res.message.contains("at most 32768"), "{}", res.message);
        // The largest query that fits: its last label, 32767, wins every cell and arrives as such.
        let res = answer_query(&map, &req(vln_core::MAX_QUERY_LABELS));
        assert!(res.success, "{}", res.message);
        assert_eq!(res.best_label.iter().filter(|&&l| l == i16::MAX).count(), 3);
    }

    #[test]
    fn a_respawned_mapper_resumes_only_its_own_runs_map() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("vln_map.vlmap");
        let config = config_saving_to(&path);
        let this_run = MapStore::new(path.clone(), Some("run-a".into()));
        this_run.save(&map_with_cells(7)).unwrap();
        assert!(this_run.saved_by_this_run());
        // The same run (a respawn) goes on with the 7 cells.
        let (core, resumed) = start_core(&config, 4, 0, Some(&this_run)).unwrap();
        assert_eq!(resumed, Some(7));
        assert_eq!(core.pipeline.map().observed_cells(), 7);
        // Another launch, a node outside roslaunch, or resume turned off: an empty map.
        for store in [MapStore::new(path.clone(), Some("run-b".into())), MapStore::new(path.clone(), None)] {
            assert!(!store.saved_by_this_run());
            let (core, resumed) = start_core(&config, 4, 0, Some(&store)).unwrap();
            assert_eq!((resumed, core.pipeline.map().observed_cells()), (None, 0));
        }
        let off = MapperNodeConfig { resume_same_run: false, ..config.clone() };
        assert_eq!(start_core(&off, 4, 0, Some(&this_run)).unwrap().1, None);
        // A save outside a run drops the marker: no later run resumes it.
        MapStore::new(path.clone(), None).save(&map_with_cells(3)).unwrap();
        assert!(!this_run.saved_by_this_run());
    }

    #[test]
    fn a_map_that_does_not_load_starts_the_respawned_mapper_empty() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("vln_map.vlmap");
        let config = config_saving_to(&path);
        let store = MapStore::new(path.clone(), Some("run-a".into()));
        store.save(&map_with_cells(5)).unwrap();
        // Truncated (a disk that filled up mid-write under another tool).
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let (core, resumed) = start_core(&config, 4, 0, Some(&store)).unwrap();
        assert_eq!((resumed, core.pipeline.map().observed_cells()), (None, 0));
        // A map of another feature size is refused the same way.
        store.save(&VlMap::new(MapperConfig { feature_dim: 8, ..MapperConfig::default() }).unwrap()).unwrap();
        assert_eq!(start_core(&config, 4, 0, Some(&store)).unwrap().1, None);
        // An explicit load_path that fails is still an error (the user asked for that map).
        let explicit = MapperNodeConfig { load_path: path.display().to_string(), ..config };
        assert!(start_core(&explicit, 4, 0, Some(&store)).is_err());
    }

    #[test]
    fn tf_chain_composes_parents() {
        let t = |parent: &str, child: &str, x: f64, q: [f64; 4]| geometry_msgs::TransformStamped {
            header: vln_msgs::std_msgs::Header { frame_id: parent.into(), ..Default::default() },
            child_frame_id: child.into(),
            transform: geometry_msgs::Transform {
                translation: geometry_msgs::Vector3 { x, y: 0.0, z: 0.5 },
                rotation: geometry_msgs::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] },
            },
        };
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let mut tree = TfTree::default();
        tree.insert(&tf2_msgs::TFMessage {
            transforms: vec![t("camera_link", "/optical", 0.1, [0.0, 0.0, s, s])],
        });
        assert!(tree.chain("base_footprint", "optical").is_none());
        tree.insert(&tf2_msgs::TFMessage {
            transforms: vec![t("base_footprint", "camera_link", 1.0, [0.0, 0.0, 0.0, 1.0])],
        });
        let iso = tree.chain("base_footprint", "optical").unwrap();
        let p = iso * nalgebra::Point3::new(1.0, 0.0, 0.0);
        // optical x (rotated 90 deg about z) is +y of camera_link; translations add up.
        assert!((p.x - 1.1).abs() < 1e-9 && (p.y - 1.0).abs() < 1e-9 && (p.z - 1.0).abs() < 1e-9, "{p:?}");
    }

    #[test]
    fn occupancy_message_puts_cells_at_their_odom_position() {
        let frame = MapFrame::new(0.05, 20.0, 20.0).unwrap();
        let o = frame.origin_cell();
        let mut grid =
            OccupancyGrid::filled(frame, Cell { col: o.col - 2, row: o.row - 3 }, 10, 8, Occupancy::Free);
        // The cell 1 m ahead and 0.1 m to the left of the start (left = up = smaller row).
        let cell = frame.cell_of([0.2, 0.1]);
        *grid.get_mut(cell).unwrap() = Occupancy::Obstacle;
        let msg = occupancy_msg(&grid, "odom", Stamp::default());
        let idx = msg.data.iter().position(|&v| v == 100).unwrap();
        let (i, j) = (idx % 10, idx / 10);
        let res = f64::from(msg.info.resolution);
        let x = msg.info.origin.position.x + (i as f64 + 0.5) * res;
        let y = msg.info.origin.position.y + (j as f64 + 0.5) * res;
        let centre = frame.cell_centre_in_odom(cell);
        assert!((x - centre[0]).abs() < 1e-6 && (y - centre[1]).abs() < 1e-6, "({x}, {y}) vs {centre:?}");
        assert_eq!(msg.data.iter().filter(|&&v| v == 0).count(), 79);
    }

    #[test]
    fn config_file_holds_exactly_the_defaults() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/vln_mapper.yaml");
        let text = std::fs::read_to_string(path).unwrap();
        let config: MapperNodeConfig = serde_yaml::from_str(&text).unwrap();
        assert_eq!(config, MapperNodeConfig::default());
        assert!(serde_yaml::from_str::<MapperNodeConfig>("encoder: lseg\n").is_err());
        assert!(serde_yaml::from_str::<MapperNodeConfig>("publish_hz: 2\n").is_err());
    }

    #[test]
    fn timing_reports_mean_ms_per_frame_once_per_period() {
        let t0 = Instant::now();
        let mut timing = FrameTiming::new(2.0, t0);
        timing.record(FrameWork::Geometry, 2, Duration::from_millis(10));
        timing.record(FrameWork::Geometry, 1, Duration::from_millis(5));
        timing.record(FrameWork::Fusion, 1, Duration::from_millis(7));
        assert_eq!(timing.report(t0 + Duration::from_millis(1999)), None);
        let r = timing.report(t0 + Duration::from_secs(2)).unwrap();
        assert_eq!((r.frames, r.fused, r.encoded), (3, 1, 0));
        assert!((r.geometry_ms_per_frame - 5.0).abs() < 1e-9, "{r:?}");
        assert!((r.fusion_ms_per_frame - 7.0).abs() < 1e-9, "{r:?}");
        assert_eq!(r.encoder_ms_per_frame, 0.0);
        // A new window: the old frames are gone.
        timing.record(FrameWork::Encoder, 4, Duration::from_millis(100));
        assert_eq!(timing.report(t0 + Duration::from_secs(3)), None);
        let r = timing.report(t0 + Duration::from_secs(4)).unwrap();
        assert_eq!((r.frames, r.encoded), (0, 4));
        assert!((r.encoder_ms_per_frame - 25.0).abs() < 1e-9 && (r.window_s - 2.0).abs() < 1e-9, "{r:?}");
        // Period 0: never.
        let mut off = FrameTiming::new(0.0, t0);
        assert_eq!(off.report(t0 + Duration::from_secs(1_000_000)), None);
    }

    #[test]
    fn label_names_skip_empty_entries() {
        let names = label_names_from_json(r#"["", "floor", "wall", "green chair"]"#).unwrap();
        assert_eq!(names.len(), 3);
        assert_eq!(names[&3], "green chair");
        assert!(label_names_from_json("{}").is_err());
    }
}

#[cfg(test)]
mod planar_pose_tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// The planar pose and the rest compose back to the 3D pose; the rest keeps the height and
        /// has no planar offset and no heading of its own.
        #[test]
        fn a_tilted_pose_splits_into_the_planar_pose_and_its_height_and_tilt(
            x in -20.0..20.0f64, y in -20.0..20.0f64, z in 0.0..2.0f64,
            roll in -1.0..1.0f64, pitch in -1.0..1.0f64, yaw in -3.1..3.1f64,
        ) {
            let odom_from_base = Isometry3::from_parts(
                Translation3::new(x, y, z),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            let (pose, level_from_base) = planar_pose(&odom_from_base);
            prop_assert!((pose.x_m - x).abs() < 1e-9 && (pose.y_m - y).abs() < 1e-9);
            let d = (pose.yaw_rad - yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(d.abs() < 1e-9, "yaw {} for {}", pose.yaw_rad, yaw);
            let t = level_from_base.translation.vector;
            prop_assert!(t.x.abs() < 1e-9 && t.y.abs() < 1e-9 && (t.z - z).abs() < 1e-9);
            let heading = level_from_base.rotation * nalgebra::Vector3::x();
            prop_assert!(heading.y.abs() < 1e-9 && heading.x > 0.0);
            let planar = Isometry3::from_parts(
                Translation3::new(pose.x_m, pose.y_m, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, pose.yaw_rad),
            );
            let back = planar * level_from_base;
            prop_assert!((back.to_homogeneous() - odom_from_base.to_homogeneous()).abs().max() < 1e-9);
        }
    }
}
