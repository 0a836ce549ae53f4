//! The frame pipeline shared by the `vln_mapper` node and `vln map --bag`: decoded colour, depth,
//! camera info, optional ground-truth label images and odometry go in, in any order and with
//! drops; frames are assembled by stamp (within a tolerance), matched to the odometry pose at
//! their stamp, and integrated (geometry and occupancy at every frame). Each integrated frame
//! becomes an [`EncodeJob`] for the visual encoder, which the caller runs (on a worker thread in
//! the node, so a slow encoder never holds geometry back) and hands back to [`FramePipeline::fuse`].
//!
//! Every bad input has a [`SkipReason`]: it is counted, logged once per reason (with the reason),
//! the frame is skipped, and the map is left as it was.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use tracing::{trace, warn};
use vln_core::{Intrinsics, Pose2, Stamp};

use crate::frame::{DepthFrame, DepthImage, FeatureImage};
use crate::{
    check_color_matches_depth, FeatureStats, GeometryStats, MapError, MapperConfig, PoseBuffer,
    PoseCorrector, VlMap,
};

/// How frames are assembled from the separate streams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SyncConfig {
    /// Colour, depth and label images belong to one frame when their stamps differ by at most
    /// this, seconds (the aligned D435 streams share stamps exactly).
    pub tolerance_s: f64,
    /// An image with no partner this long (in stamp time) after the newest image is dropped
    /// (counted as unmatched), seconds.
    pub max_wait_s: f64,
    /// A complete frame waits this long (stamp time, behind the newest image) for odometry at or
    /// after its stamp before it is matched with what there is, seconds.
    pub pose_wait_s: f64,
    /// Encoder jobs kept waiting for the encoder; the oldest is dropped beyond this (1: the encoder
    /// always gets the newest frame; 0: no features at all).
    pub max_queued_jobs: usize,
    /// An image stamped more than this after the newest odometry is refused (`future_stamp`), s:
    /// one image on the wall clock in a sim-time graph would otherwise count every later frame
    /// as waited too long.
    pub max_ahead_of_odometry_s: f64,
}

impl Default for SyncConfig {
    fn default() -> Self {
        Self {
            tolerance_s: 0.02,
            max_wait_s: 0.5,
            pose_wait_s: 0.2,
            max_queued_jobs: 1,
            max_ahead_of_odometry_s: 5.0,
        }
    }
}

impl SyncConfig {
    /// Checks every value.
    pub fn validate(&self) -> Result<(), MapError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        if !(ok(self.tolerance_s)
            && ok(self.max_wait_s)
            && ok(self.pose_wait_s)
            && ok(self.max_ahead_of_odometry_s))
        {
            return Err(MapError::InvalidConfig(
                "sync tolerance_s, max_wait_s, pose_wait_s, max_ahead_of_odometry_s must be >= 0".into(),
            ));
        }
        Ok(())
    }
}

/// Why a frame (or one input message) was not used. Serialised in snake case for summaries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// A colour image that could not be decoded (encoding, step or size wrong).
    BadColorImage,
    /// A depth image that could not be decoded.
    BadDepthImage,
    /// A ground-truth label image that could not be decoded.
    BadLabelImage,
    /// A CameraInfo whose K cannot describe a camera.
    BadCameraInfo,
    /// An odometry message with NaN or infinite values.
    BadOdometry,
    /// A frame before any CameraInfo arrived.
    MissingCameraInfo,
    /// The CameraInfo's size differs from the depth image's.
    CameraInfoSizeMismatch,
    /// Colour and depth images of one frame have different sizes.
    ColorDepthSizeMismatch,
    /// The label image's size differs from the colour image's.
    LabelSizeMismatch,
    /// A colour image no depth image matched (a drop on the other stream).
    UnmatchedColor,
    /// A depth image no colour image (or, for ground truth, no label image) matched.
    UnmatchedDepth,
    /// A label image no frame matched.
    UnmatchedLabel,
    /// No odometry within the pose tolerance of the frame's stamp (a gap, or none yet).
    NoPose,
    /// Too many depth pixels are zero / NaN / negative.
    InvalidDepth,
    /// The map refused the frame for another reason (absurd pose or extrinsics).
    FrameRejected,
    /// The encoder failed on the frame (geometry was still used).
    EncoderFailed,
    /// The map refused the encoder's features (wrong shape or channel count).
    FeaturesRejected,
    /// Unaligned depth that cannot be registered to the colour camera yet (no depth CameraInfo,
    /// no colour CameraInfo, or no /tf_static path between the two optical frames).
    UnregisteredDepth,
    /// An image stamped more than `sync.max_ahead_of_odometry_s` after the newest odometry (a
    /// publisher on the wall clock in a sim-time graph, a corrupt stamp).
    FutureStamp,
}

impl SkipReason {
    /// The snake-case name used in logs and summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            SkipReason::BadColorImage => "bad_color_image",
            SkipReason::BadDepthImage => "bad_depth_image",
            SkipReason::BadLabelImage => "bad_label_image",
            SkipReason::BadCameraInfo => "bad_camera_info",
            SkipReason::BadOdometry => "bad_odometry",
            SkipReason::MissingCameraInfo => "missing_camera_info",
            SkipReason::CameraInfoSizeMismatch => "camera_info_size_mismatch",
            SkipReason::ColorDepthSizeMismatch => "color_depth_size_mismatch",
            SkipReason::LabelSizeMismatch => "label_size_mismatch",
            SkipReason::UnmatchedColor => "unmatched_color",
            SkipReason::UnmatchedDepth => "unmatched_depth",
            SkipReason::UnmatchedLabel => "unmatched_label",
            SkipReason::NoPose => "no_pose",
            SkipReason::InvalidDepth => "invalid_depth",
            SkipReason::FrameRejected => "frame_rejected",
            SkipReason::EncoderFailed => "encoder_failed",
            SkipReason::FeaturesRejected => "features_rejected",
            SkipReason::UnregisteredDepth => "unregistered_depth",
            SkipReason::FutureStamp => "future_stamp",
        }
    }
}

impl std::fmt::Display for SkipReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An owned depth buffer (decoded message data).
#[derive(Debug, Clone, PartialEq)]
pub enum DepthBuffer {
    /// 16UC1, scaled by `MapperConfig::depth_u16_scale_m`.
    U16(Vec<u16>),
    /// 32FC1, metres.
    F32M(Vec<f32>),
}

impl DepthBuffer {
    fn view(&self) -> DepthImage<'_> {
        match self {
            DepthBuffer::U16(d) => DepthImage::U16(d),
            DepthBuffer::F32M(d) => DepthImage::F32M(d),
        }
    }
}

/// A decoded colour image.
#[derive(Debug, Clone, PartialEq)]
pub struct ColorInput {
    /// Header stamp.
    pub stamp: Stamp,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// RGB bytes, row-major.
    pub rgb: Vec<u8>,
}

/// A decoded depth image (aligned to colour).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthInput {
    /// Header stamp.
    pub stamp: Stamp,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The values.
    pub depth: DepthBuffer,
}

/// A decoded ground-truth label image (the simulator's object ids).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelInput {
    /// Header stamp.
    pub stamp: Stamp,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Object id per pixel.
    pub ids: Vec<u32>,
}

/// An integrated frame waiting for the encoder: what the encoder needs, and the depth and pose
/// its features must be fused with.
#[derive(Debug, Clone)]
pub struct EncodeJob {
    /// The frame's stamp.
    pub stamp: Stamp,
    /// Colour image (same size as the depth image).
    pub color: ColorInput,
    /// Ground-truth object ids, when the pipeline collects them.
    pub object_ids: Option<Vec<u32>>,
    depth: DepthBuffer,
    intrinsics: Intrinsics,
    base_from_camera: Isometry3<f64>,
    odom_from_base: Pose2,
}

impl EncodeJob {
    /// The base's odometry pose the frame was integrated with.
    pub fn odom_from_base(&self) -> Pose2 {
        self.odom_from_base
    }

    fn depth_frame(&self) -> DepthFrame<'_> {
        DepthFrame {
            stamp: self.stamp,
            depth: self.depth.view(),
            intrinsics: self.intrinsics,
            base_from_camera: self.base_from_camera,
            odom_from_base: self.odom_from_base,
        }
    }
}

/// What the pipeline has done so far.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PipelineStats {
    /// Frames whose geometry went into the map.
    pub frames_used: u64,
    /// Encoder outputs fused into the map.
    pub frames_fused: u64,
    /// Encoder jobs replaced by a newer frame before the encoder took them.
    pub jobs_dropped: u64,
    /// Skips by reason.
    pub skipped: BTreeMap<SkipReason, u64>,
}

impl PipelineStats {
    /// All skips.
    pub fn skipped_total(&self) -> u64 {
        self.skipped.values().sum()
    }
}

/// What became of one frame that left the pipeline's queues.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameOutcome {
    /// Geometry integrated.
    Integrated {
        /// The frame's stamp.
        stamp: Stamp,
        /// What the geometry update did.
        stats: GeometryStats,
        /// The pose the frame was integrated at, in the map's frame (odometry's, or corrected
        /// odometry with a pose corrector).
        map_from_base: Pose2,
    },
    /// Skipped.
    Skipped {
        /// The frame's stamp.
        stamp: Stamp,
        /// Why.
        reason: SkipReason,
    },
}

struct Assembled {
    color: ColorInput,
    depth: DepthInput,
    labels: Option<LabelInput>,
}

/// The frame pipeline: synchroniser, pose matching, map updates, encoder hand-off.
pub struct FramePipeline {
    map: VlMap,
    sync: SyncConfig,
    want_labels: bool,
    /// Whether a label image has arrived: until then frames are integrated without one (geometry
    /// only, no encoder job), so a recording without the simulator's labels still maps.
    labels_seen: bool,
    poses: PoseBuffer,
    intrinsics: Option<Intrinsics>,
    base_from_camera: Option<Isometry3<f64>>,
    colors: BTreeMap<Stamp, ColorInput>,
    depths: BTreeMap<Stamp, DepthInput>,
    labels: BTreeMap<Stamp, LabelInput>,
    ready: BTreeMap<Stamp, Assembled>,
    newest_image: Option<Stamp>,
    /// The stamp of the newest frame whose geometry went into the map: the time the map's
    /// layers (and, with correction, `map -> odom`) are as of.
    newest_integrated: Option<Stamp>,
    jobs: VecDeque<EncodeJob>,
    stats: PipelineStats,
    logged: BTreeSet<SkipReason>,
    corrector: Option<PoseCorrector>,
}

impl FramePipeline {
    /// A pipeline over an empty map. `want_labels`: features need a ground-truth label image; from
    /// the first label image on, frames wait for theirs; before it they are geometry only.
    pub fn new(config: MapperConfig, sync: SyncConfig, want_labels: bool) -> Result<Self, MapError> {
        sync.validate()?;
        let poses = PoseBuffer::new(config.pose_buffer.clone());
        Self::with_map(VlMap::new(config)?, sync, want_labels, poses)
    }

    /// A pipeline that continues an existing map (a resumed run).
    pub fn resume(map: VlMap, sync: SyncConfig, want_labels: bool) -> Result<Self, MapError> {
        sync.validate()?;
        let poses = PoseBuffer::new(map.config().pose_buffer.clone());
        Self::with_map(map, sync, want_labels, poses)
    }

    fn with_map(
        map: VlMap,
        sync: SyncConfig,
        want_labels: bool,
        poses: PoseBuffer,
    ) -> Result<Self, MapError> {
        Ok(Self {
            map,
            sync,
            want_labels,
            labels_seen: false,
            poses,
            intrinsics: None,
            base_from_camera: None,
            colors: BTreeMap::new(),
            depths: BTreeMap::new(),
            labels: BTreeMap::new(),
            ready: BTreeMap::new(),
            newest_image: None,
            newest_integrated: None,
            jobs: VecDeque::new(),
            stats: PipelineStats::default(),
            logged: BTreeSet::new(),
            corrector: None,
        })
    }

    /// The map.
    pub fn map(&self) -> &VlMap {
        &self.map
    }

    /// Counters so far.
    pub fn stats(&self) -> &PipelineStats {
        &self.stats
    }

    /// Whether extrinsics were set (from /tf_static); otherwise the config's mount is used.
    pub fn has_extrinsics(&self) -> bool {
        self.base_from_camera.is_some()
    }

    /// Counts a skip and logs it the first time its reason occurs (later ones at trace level).
    pub fn skip(&mut self, reason: SkipReason, stamp: Option<Stamp>, detail: &str) {
        *self.stats.skipped.entry(reason).or_insert(0) += 1;
        let secs = stamp.map(Stamp::as_secs_f64);
        if self.logged.insert(reason) {
            warn!(reason = reason.as_str(), stamp = ?secs, detail, "input skipped (logged once per reason)");
        } else {
            trace!(reason = reason.as_str(), stamp = ?secs, detail, "input skipped");
        }
    }

    /// The camera intrinsics (from CameraInfo; the D435 streams keep them fixed, so the latest wins).
    pub fn set_intrinsics(&mut self, intrinsics: Intrinsics) {
        match intrinsics.validate() {
            Ok(()) => self.intrinsics = Some(intrinsics),
            Err(e) => self.skip(SkipReason::BadCameraInfo, None, &e.to_string()),
        }
    }

    /// The camera optical frame in the base frame (from /tf_static). Non-finite ones are refused.
    pub fn set_base_from_camera(&mut self, base_from_camera: Isometry3<f64>) {
        let t = base_from_camera.translation.vector;
        let q = base_from_camera.rotation.coords;
        if t.iter().chain(q.iter()).all(|v| v.is_finite()) {
            self.base_from_camera = Some(base_from_camera);
        } else {
            self.skip(SkipReason::FrameRejected, None, "camera extrinsics hold NaN or infinite values");
        }
    }

    /// An odometry pose.
    pub fn push_odometry(&mut self, stamp: Stamp, odom_from_base: Pose2) {
        if let Err(e) = self.poses.insert(stamp, odom_from_base) {
            self.skip(SkipReason::BadOdometry, Some(stamp), &e.to_string());
        }
    }

    /// A colour image.
    pub fn push_color(&mut self, color: ColorInput) {
        if !self.admit(color.stamp, color.width, color.height, SkipReason::CameraInfoSizeMismatch) {
            return;
        }
        self.note_image(color.stamp);
        self.colors.insert(color.stamp, color);
        self.assemble();
    }

    /// A depth image.
    pub fn push_depth(&mut self, depth: DepthInput) {
        if !self.admit(depth.stamp, depth.width, depth.height, SkipReason::CameraInfoSizeMismatch) {
            return;
        }
        self.note_image(depth.stamp);
        self.depths.insert(depth.stamp, depth);
        self.assemble();
    }

    /// A ground-truth label image (ignored unless the pipeline wants labels).
    pub fn push_labels(&mut self, labels: LabelInput) {
        if !self.want_labels {
            return;
        }
        if !self.admit(labels.stamp, labels.width, labels.height, SkipReason::LabelSizeMismatch) {
            return;
        }
        self.labels_seen = true;
        self.note_image(labels.stamp);
        self.labels.insert(labels.stamp, labels);
        self.assemble();
    }

    /// Whether an image may enter the synchroniser: its size is the camera's (once CameraInfo is
    /// known) and its stamp not far after the newest odometry. An image refused here leaves the
    /// frames waiting untouched (a 100 MB image or a wall-clock stamp among sim-time frames).
    fn admit(&mut self, stamp: Stamp, width: u32, height: u32, size_reason: SkipReason) -> bool {
        if let Some(k) = self.intrinsics {
            if (width, height) != (k.width, k.height) {
                let detail = format!("image {width}x{height}, the camera's is {}x{}", k.width, k.height);
                self.skip(size_reason, Some(stamp), &detail);
                return false;
            }
        }
        if let Some(newest) = self.poses.newest_stamp() {
            let ahead_s = stamp.secs_since(newest);
            if ahead_s > self.sync.max_ahead_of_odometry_s {
                let detail = format!(
                    "stamped {ahead_s:.1} s after the newest odometry (a node not on /use_sim_time?)"
                );
                self.skip(SkipReason::FutureStamp, Some(stamp), &detail);
                return false;
            }
        }
        true
    }

    fn note_image(&mut self, stamp: Stamp) {
        if self.newest_image.is_none_or(|n| stamp > n) {
            self.newest_image = Some(stamp);
        }
    }

    /// Pairs each depth image with the colour (and label) image nearest its stamp within the
    /// tolerance; drops images that waited too long.
    fn assemble(&mut self) {
        let tol = self.sync.tolerance_s;
        let depth_stamps: Vec<Stamp> = self.depths.keys().copied().collect();
        for stamp in depth_stamps {
            let Some(color_stamp) = nearest(&self.colors, stamp, tol) else { continue };
            let label_stamp = if self.want_labels && self.labels_seen {
                match nearest(&self.labels, stamp, tol) {
                    Some(s) => Some(s),
                    None => continue,
                }
            } else {
                None
            };
            let (Some(depth), Some(color)) = (self.depths.remove(&stamp), self.colors.remove(&color_stamp))
            else {
                continue;
            };
            let labels = label_stamp.and_then(|s| self.labels.remove(&s));
            self.ready.insert(stamp, Assembled { color, depth, labels });
        }
        let Some(newest) = self.newest_image else { return };
        let cutoff = newest.plus_secs(-self.sync.max_wait_s);
        for (reason, stale) in [
            (SkipReason::UnmatchedColor, drain_before(&mut self.colors, cutoff)),
            (SkipReason::UnmatchedDepth, drain_before(&mut self.depths, cutoff)),
            (SkipReason::UnmatchedLabel, drain_before(&mut self.labels, cutoff)),
        ] {
            for s in stale {
                self.skip(reason, Some(s), "no partner image within the sync tolerance");
            }
        }
    }

    /// Integrates every assembled frame whose pose can be decided now: odometry at or after its
    /// stamp has arrived, or it has waited `pose_wait_s`.
    pub fn process(&mut self) -> Vec<FrameOutcome> {
        self.process_inner(false)
    }

    /// Integrates every assembled frame with whatever odometry there is, and drops images that
    /// never found a partner (end of a bag).
    pub fn flush(&mut self) -> Vec<FrameOutcome> {
        let out = self.process_inner(true);
        for s in std::mem::take(&mut self.colors).into_keys() {
            self.skip(SkipReason::UnmatchedColor, Some(s), "no partner image at the end of the input");
        }
        for s in std::mem::take(&mut self.depths).into_keys() {
            self.skip(SkipReason::UnmatchedDepth, Some(s), "no partner image at the end of the input");
        }
        for s in std::mem::take(&mut self.labels).into_keys() {
            self.skip(SkipReason::UnmatchedLabel, Some(s), "no partner image at the end of the input");
        }
        out
    }

    fn process_inner(&mut self, all: bool) -> Vec<FrameOutcome> {
        let mut out = Vec::new();
        while let Some((&stamp, _)) = self.ready.first_key_value() {
            let pose_arrived = self.poses.newest_stamp().is_some_and(|s| s >= stamp);
            let waited = self.newest_image.is_some_and(|n| n.secs_since(stamp) >= self.sync.pose_wait_s);
            if !(all || pose_arrived || waited) {
                break;
            }
            let Some(frame) = self.ready.remove(&stamp) else { break };
            out.push(match self.integrate(frame) {
                Ok((stats, map_from_base)) => {
                    self.newest_integrated = self.newest_integrated.max(Some(stamp));
                    FrameOutcome::Integrated { stamp, stats, map_from_base }
                }
                Err((reason, detail)) => {
                    self.skip(reason, Some(stamp), &detail);
                    FrameOutcome::Skipped { stamp, reason }
                }
            });
        }
        out
    }

    fn integrate(&mut self, frame: Assembled) -> Result<(GeometryStats, Pose2), (SkipReason, String)> {
        let Assembled { color, depth, labels } = frame;
        let stamp = depth.stamp;
        let intrinsics = self
            .intrinsics
            .ok_or((SkipReason::MissingCameraInfo, "no CameraInfo received yet".to_string()))?;
        if (intrinsics.width, intrinsics.height) != (depth.width, depth.height) {
            return Err((
                SkipReason::CameraInfoSizeMismatch,
                format!(
                    "CameraInfo is {}x{} but depth is {}x{}",
                    intrinsics.width, intrinsics.height, depth.width, depth.height
                ),
            ));
        }
        check_color_matches_depth(color.width, color.height, depth.width, depth.height)
            .map_err(|e| (SkipReason::ColorDepthSizeMismatch, e.to_string()))?;
        if let Some(l) = &labels {
            if (l.width, l.height) != (color.width, color.height) {
                return Err((
                    SkipReason::LabelSizeMismatch,
                    format!(
                        "label image is {}x{} but colour is {}x{}",
                        l.width, l.height, color.width, color.height
                    ),
                ));
            }
        }
        let odom_from_base = self.poses.pose_at(stamp).map_err(|e| (SkipReason::NoPose, e.to_string()))?;
        let base_from_camera =
            self.base_from_camera.unwrap_or_else(|| self.map.config().camera_mount.base_from_camera());
        let mut view =
            DepthFrame { stamp, depth: depth.depth.view(), intrinsics, base_from_camera, odom_from_base };
        // With correction the map's frame is `map`: the frame goes in at the corrected pose.
        let odom_from_base = match self.corrector.as_mut() {
            Some(corrector) => corrector.map_from_base(&self.map, &view),
            None => odom_from_base,
        };
        view.odom_from_base = odom_from_base;
        let stats = self.map.integrate_depth(&view).map_err(|e| match e {
            MapError::InvalidDepth { .. } => (SkipReason::InvalidDepth, e.to_string()),
            MapError::DepthSizeMismatch(_) => (SkipReason::BadDepthImage, e.to_string()),
            _ => (SkipReason::FrameRejected, e.to_string()),
        })?;
        self.stats.frames_used += 1;
        trace!(stamp = stamp.as_secs_f64(), new_cells = stats.new_cells, "frame integrated");
        // Features from labels need the labels: a frame from before the first one is geometry only.
        let encodable = !self.want_labels || labels.is_some();
        if self.sync.max_queued_jobs > 0 && encodable {
            while self.jobs.len() >= self.sync.max_queued_jobs {
                self.jobs.pop_front();
                self.stats.jobs_dropped += 1;
            }
            self.jobs.push_back(EncodeJob {
                stamp,
                color,
                object_ids: labels.map(|l| l.ids),
                depth: depth.depth,
                intrinsics,
                base_from_camera,
                odom_from_base,
            });
        }
        Ok((stats, odom_from_base))
    }

    /// Corrects each frame's odometry pose on the map from now on (`map -> odom`).
    pub fn set_pose_corrector(&mut self, corrector: PoseCorrector) {
        self.corrector = Some(corrector);
    }

    /// The pose corrector, when there is one.
    pub fn pose_corrector(&self) -> Option<&PoseCorrector> {
        self.corrector.as_ref()
    }

    /// The colour camera's intrinsics, once a valid CameraInfo has arrived.
    pub fn intrinsics(&self) -> Option<Intrinsics> {
        self.intrinsics
    }

    /// Whether ground-truth label images are wanted and at least one has arrived.
    pub fn has_labels(&self) -> bool {
        self.want_labels && self.labels_seen
    }

    /// The stamp of the newest frame integrated so far: what the map (its layers, and with
    /// correction `map -> odom`) is as of. A consumer that must see the robot where it stopped
    /// waits for this to pass the stop, not for a message sent after it.
    pub fn newest_integrated(&self) -> Option<Stamp> {
        self.newest_integrated
    }

    /// Encoder jobs waiting.
    pub fn queued_jobs(&self) -> usize {
        self.jobs.len()
    }

    /// The oldest waiting encoder job (with `max_queued_jobs: 1`, the newest frame).
    pub fn take_job(&mut self) -> Option<EncodeJob> {
        self.jobs.pop_front()
    }

    /// Fuses the encoder's output for `job` with the job's own depth and pose. A refused feature
    /// image is counted as `features_rejected` and changes nothing.
    pub fn fuse(&mut self, job: &EncodeJob, features: &FeatureImage<'_>) -> Option<FeatureStats> {
        match self.map.fuse_features(&job.depth_frame(), features) {
            Ok(stats) => {
                self.stats.frames_fused += 1;
                Some(stats)
            }
            Err(e) => {
                self.skip(SkipReason::FeaturesRejected, Some(job.stamp), &e.to_string());
                None
            }
        }
    }

    /// Counts an encoder failure on `job`'s frame.
    pub fn encoder_failed(&mut self, job: &EncodeJob, detail: &str) {
        self.skip(SkipReason::EncoderFailed, Some(job.stamp), detail);
    }

    /// Gives the map up (at the end of a run).
    pub fn into_map(self) -> VlMap {
        self.map
    }
}

/// The key of `map` nearest to `stamp` within `tol` seconds.
fn nearest<T>(map: &BTreeMap<Stamp, T>, stamp: Stamp, tol: f64) -> Option<Stamp> {
    let before = map.range(..=stamp).next_back().map(|(s, _)| *s);
    let after = map.range(stamp..).next().map(|(s, _)| *s);
    [before, after]
        .into_iter()
        .flatten()
        .filter(|s| stamp.secs_since(*s).abs() <= tol)
        .min_by(|a, b| stamp.secs_since(*a).abs().total_cmp(&stamp.secs_since(*b).abs()))
}

/// Removes and returns the keys older than `cutoff`.
fn drain_before<T>(map: &mut BTreeMap<Stamp, T>, cutoff: Stamp) -> Vec<Stamp> {
    let keep = map.split_off(&cutoff);
    let old = std::mem::replace(map, keep);
    old.into_keys().collect()
}
