//! The online visual-language map of vln-ros (a VLMaps-style top-down grid built frame by frame):
//! sparse storage of the observed 5 cm cells only, each with the running mean of the C-dimensional
//! pixel features that project into it (f16 storage, f32 arithmetic), point counts, the heights
//! seen and an obstacle / free / unknown state; the projection of depth frames (geometry at frame
//! rate) and of encoder feature images (whenever the encoder finishes, with that frame's pose);
//! label queries with text embeddings; occupancy and semantic colour exports; a stamp-matching pose
//! buffer; and a documented save / load format (`FORMAT.md`). It knows nothing of ROS or ONNX: the
//! node and the `vln map` command feed it plain images and poses.

mod config;
mod correct;
mod frame;
mod fuse_kernel;
mod io;
mod map;
mod pipeline;
mod pose_buffer;
mod project;
mod query;
mod register;
mod simd;

pub use config::{MapperConfig, PoseBufferConfig};
pub use correct::{CorrectionStats, PoseCorrectionConfig, PoseCorrector};
pub use frame::{check_color_matches_depth, DepthFrame, DepthImage, FeatureImage};
pub use io::{write_atomically, FORMAT_MAGIC, FORMAT_VERSION};
pub use map::{CellRecord, MemoryReport, VlMap, MAX_MAP_CELLS};
pub use pipeline::{
    ColorInput, DepthBuffer, DepthInput, EncodeJob, FrameOutcome, FramePipeline, LabelInput, PipelineStats,
    SkipReason, SyncConfig,
};
pub use pose_buffer::PoseBuffer;
pub use project::{FeatureStats, GeometryStats};
pub use query::{label_colour, semantic_image, QueryCacheStats, SemanticImage, UNOBSERVED_COLOUR};
pub use register::register_depth;
pub use simd::{init_simd, SimdLevel, SIMD_ENV};

use vln_core::Stamp;

/// Everything that can go wrong in the mapper. A call that returns an error has not changed the map.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// A configuration value out of its range.
    #[error("invalid mapper config: {0}")]
    InvalidConfig(String),
    /// Camera intrinsics that cannot describe a real camera.
    #[error("invalid intrinsics: {0}")]
    InvalidIntrinsics(#[from] vln_core::CoreError),
    /// The depth buffer does not hold width x height values, or its size differs from the intrinsics.
    #[error("depth size mismatch: {0}")]
    DepthSizeMismatch(String),
    /// The colour image and the depth image of one frame have different sizes.
    #[error("colour image is {color_width}x{color_height} but depth is {depth_width}x{depth_height}")]
    ImageDepthSizeMismatch {
        /// Colour image width, pixels.
        color_width: u32,
        /// Colour image height, pixels.
        color_height: u32,
        /// Depth image width, pixels.
        depth_width: u32,
        /// Depth image height, pixels.
        depth_height: u32,
    },
    /// The feature image's buffer, size or channel count does not fit the map or the depth frame.
    #[error("feature image mismatch: {0}")]
    FeatureMismatch(String),
    /// Too many depth pixels are zero, NaN, infinite or negative for the frame to be trusted.
    #[error("{invalid} of {total} depth pixels are zero, NaN or negative (allowed fraction {allowed})")]
    InvalidDepth {
        /// Pixels with no usable value.
        invalid: usize,
        /// All pixels.
        total: usize,
        /// The configured `max_invalid_depth_fraction`.
        allowed: f64,
    },
    /// A pose with NaN or infinite components.
    #[error("invalid pose: x={x_m} y={y_m} yaw={yaw_rad}")]
    InvalidPose {
        /// x, metres.
        x_m: f64,
        /// y, metres.
        y_m: f64,
        /// yaw, radians.
        yaw_rad: f64,
    },
    /// No odometry message close enough to the frame's stamp.
    #[error("no pose for stamp {stamp:?}: {reason}")]
    NoPoseForStamp {
        /// The frame's stamp.
        stamp: Stamp,
        /// Why no pose could be given (nearest message and its distance, or an empty buffer).
        reason: String,
    },
    /// The points of a frame span more cells than one frame may touch (absurd intrinsics or pose).
    #[error("frame spans {cells} cells, more than the limit {limit}")]
    FrameTooLarge {
        /// Cells of the frame's bounding box.
        cells: u64,
        /// The limit.
        limit: u64,
    },
    /// A frame would grow the map's bounding box past [`MAX_MAP_CELLS`] (a pose kilometres from
    /// the rest of the map: broken odometry), or a map file's cells span more.
    #[error("the map would span {cols} x {rows} cells, more than the limit of {limit} cells")]
    MapTooLarge {
        /// Columns of the bounding box.
        cols: u64,
        /// Rows of the bounding box.
        rows: u64,
        /// The limit, [`MAX_MAP_CELLS`].
        limit: u64,
    },
    /// Text embeddings whose size is not K x C.
    #[error("query mismatch: {0}")]
    QueryMismatch(String),
    /// Reading or writing a saved map failed.
    #[error("map file I/O: {0}")]
    Io(#[from] std::io::Error),
    /// A saved map that is not in the documented format.
    #[error("bad map file: {0}")]
    BadFormat(String),
}

/// Test inputs shared by the unit tests of the SIMD kernels.
#[cfg(test)]
pub(crate) mod test_values {
    /// Deterministic values in [-1, 1) (xorshift32).
    pub(crate) fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut x = seed.wrapping_mul(2_654_435_761).max(1);
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as f32 / u32::MAX as f32 * 2.0 - 1.0
            })
            .collect()
    }
}
