//! habitat-sim's LoCoBot actuation noise: PyRobot's measurements of the real LoCoBot's base, one
//! set per controller, as habitat-sim applies them to every discrete step.
//!
//! Source: facebookresearch/habitat-sim, `src_python/habitat_sim/agent/controls/pyrobot_noisy_controls.py`
//! at commit 57ee4941dc4765240f0f91f70b2c97a919bf9038 (`pyrobot_noise_models["LoCoBot"]`). There each
//! error is a Gaussian given by its mean and its VARIANCE (a diagonal covariance; the sampler takes
//! `sqrt` of it), truncated at 3 standard deviations about the mean and, for the commanded
//! component, from below at -0.95 x the commanded amount (the base always moves a little). Linear
//! errors are metres (forward along the heading, then to the RIGHT of it), rotation errors radians
//! (counter-clockwise). `noise_multiplier` scales each sample. A forward step's rotation error
//! keeps its sign (a bias to the left); a turn's is multiplied by the turn's sign (both turns
//! overshoot on average); a turn's translation error keeps its sign.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::HabitatController;

/// One error component: mean and variance, as habitat-sim lists them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanVariance {
    /// Mean (metres or radians).
    pub mean: f64,
    /// Variance (square metres or square radians).
    pub variance: f64,
}

impl MeanVariance {
    /// Standard deviation, `sqrt(variance)`.
    pub fn std(&self) -> f64 {
        self.variance.sqrt()
    }
}

/// The errors of one kind of motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionNoise {
    /// Forward (along the heading) and rightward translation errors, metres.
    pub linear: [MeanVariance; 2],
    /// Rotation error, radians, counter-clockwise.
    pub rotation: MeanVariance,
}

/// A controller's errors for forward steps and turns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerNoise {
    /// During `move_forward`.
    pub linear_motion: MotionNoise,
    /// During `turn_left` / `turn_right`.
    pub rotational_motion: MotionNoise,
}

const fn mv(mean: f64, variance: f64) -> MeanVariance {
    MeanVariance { mean, variance }
}

/// habitat-sim's `pyrobot_noise_models["LoCoBot"][controller]`.
pub fn locobot(controller: HabitatController) -> ControllerNoise {
    match controller {
        HabitatController::Ilqr => ControllerNoise {
            linear_motion: MotionNoise {
                linear: [mv(0.014, 0.006), mv(0.009, 0.005)],
                rotation: mv(0.008, 0.004),
            },
            rotational_motion: MotionNoise {
                linear: [mv(0.003, 0.002), mv(0.003, 0.003)],
                rotation: mv(0.023, 0.012),
            },
        },
        HabitatController::Proportional => ControllerNoise {
            linear_motion: MotionNoise {
                linear: [mv(0.017, 0.007), mv(0.042, 0.023)],
                rotation: mv(0.031, 0.026),
            },
            rotational_motion: MotionNoise {
                linear: [mv(0.001, 0.001), mv(0.005, 0.004)],
                rotation: mv(0.043, 0.017),
            },
        },
        HabitatController::Movebase => ControllerNoise {
            linear_motion: MotionNoise {
                linear: [mv(0.074, 0.019), mv(0.036, 0.033)],
                rotation: mv(0.189, 0.038),
            },
            rotational_motion: MotionNoise {
                linear: [mv(0.002, 0.0), mv(0.003, 0.002)],
                rotation: mv(0.219, 0.019),
            },
        },
    }
}

/// A draw of `g` truncated to `mean +- 3 std` and, when given, to at least `lower`.
pub fn sample_truncated<R: Rng>(g: MeanVariance, lower: Option<f64>, rng: &mut R) -> f64 {
    let std = g.std();
    if std.is_nan() || std <= 0.0 {
        return g.mean;
    }
    let (mut a, b) = (-3.0, 3.0);
    if let Some(lo) = lower {
        a = f64::max((lo - g.mean) / std, a);
    }
    if a >= b {
        return g.mean + std * a;
    }
    // Rejection: the window holds at least ~98% of the mass for every step size in use.
    for _ in 0..1000 {
        let z: f64 = StandardNormal.sample(rng);
        if (a..=b).contains(&z) {
            return g.mean + std * z;
        }
    }
    g.mean + std * (a + b) / 2.0
}
