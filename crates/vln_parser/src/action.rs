//! The macro-actions of DESIGN.md as Rust types, serialised exactly as documented
//! (`{"name": "move_forward", "dist": 0.5}`; a plan is a JSON array of them).

use serde::{Deserialize, Serialize};

fn default_dist_m() -> f64 {
    0.5
}

fn default_angle_deg() -> f64 {
    90.0
}

/// One step of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "snake_case", deny_unknown_fields)]
pub enum MacroAction {
    /// Straight ahead by `dist` metres.
    MoveForward {
        /// Distance, metres.
        #[serde(default = "default_dist_m")]
        dist: f64,
    },
    /// Rotate in place to the left by `angle` degrees.
    TurnLeft {
        /// Angle, degrees.
        #[serde(default = "default_angle_deg")]
        angle: f64,
    },
    /// Rotate in place to the right by `angle` degrees.
    TurnRight {
        /// Angle, degrees.
        #[serde(default = "default_angle_deg")]
        angle: f64,
    },
    /// Go to the nearest matching landmark in front.
    MoveTo {
        /// Landmark noun phrase.
        landmark: String,
    },
    /// The landmark's left side, as seen from the robot.
    MoveToLeft {
        /// Landmark noun phrase.
        landmark: String,
    },
    /// The landmark's right side, as seen from the robot.
    MoveToRight {
        /// Landmark noun phrase.
        landmark: String,
    },
    /// Between the robot and the landmark.
    MoveToFront {
        /// Landmark noun phrase.
        landmark: String,
    },
    /// Beyond the landmark.
    MoveToBack {
        /// Landmark noun phrase.
        landmark: String,
    },
    /// Midpoint of the two landmarks.
    MoveInBetween {
        /// First landmark.
        landmark: String,
        /// Second landmark.
        landmark2: String,
    },
    /// Turn in place towards the landmark.
    Face {
        /// Landmark noun phrase.
        landmark: String,
    },
}
