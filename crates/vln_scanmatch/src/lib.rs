//! Depth scan-to-map matching for pose correction: a depth frame becomes a planar scan (the points
//! of a height band, projected through the tilted camera's mount rather than read off image rows),
//! and the scan is matched against a likelihood field of the occupancy map around the odometry
//! prior, first by an exhaustive correlative search over a window of poses (Olson 2009;
//! Cartographer's real-time correlative scan matcher: about +-0.1 m and +-20 deg, the angle step
//! the one that moves the farthest point by a cell), then by Gauss-Newton on the interpolated field.
//! A match is refused (and the caller keeps odometry) when the scan is too small, the fit poor,
//! the best pose on the window's edge, or the view degenerate (a blank wall constrains one
//! direction only). Pure: no ROS, no clock; the node decides when to call it ([`MotionGate`]).

mod config;
mod field;
mod matcher;
mod scan;

pub use config::ScanMatchConfig;
pub use field::LikelihoodField;
pub use matcher::{Match, MotionGate, Rejection, ScanMatcher};
pub use scan::{scan_from_depth, Scan};

/// What went wrong building a scan or a field (a refused match is a [`Rejection`], not an error).
#[derive(Debug, thiserror::Error)]
pub enum ScanMatchError {
    /// A configuration value out of its range.
    #[error("scan matcher config: {0}")]
    Config(String),
    /// A depth image whose size disagrees with its intrinsics or buffer.
    #[error("depth image: {0}")]
    Depth(String),
}
