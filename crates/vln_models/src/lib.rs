//! ONNX models of vln-ros, run by ONNX Runtime through `ort`: the one place that finds and loads the
//! runtime library and picks the execution provider ([`runtime`]), the input/output contract each
//! model kind must meet, checked at load time ([`contract`]), the pixel-wise visual encoders behind
//! the [`VisualEncoder`] trait (the LSeg-style ONNX encoder, and for the simulator the ground-truth
//! semantics encoder and the LSeg-like stand-in, chosen by [`SemanticsConfig`]), the CLIP tokenizer and text encoder behind [`TextEncoder`] (with a per-label cache),
//! the recurrent DD-PPO point-goal policy wrapper [`PointGoalPolicy`], and the checks of a user's
//! exported files against all of it ([`check`], `vln models check`). Nothing here knows ROS.

pub mod check;
pub mod contract;
mod error;
pub mod lseg_like;
pub mod policy;
pub mod runtime;
pub mod semantics;
pub mod text;
pub mod visual;

pub use contract::{Dim, ModelContract, ModelKind, TensorSpec};
pub use error::ModelError;
pub use lseg_like::{LsegLikeConfig, LsegLikeSemanticEncoder, MPCAT40};
pub use policy::{ActionSelection, DepthImage, PointGoalPolicy, PolicyConfig, PolicyDecision};
pub use runtime::{ExecutionProvider, RuntimeOptions};
pub use semantics::SemanticsConfig;
pub use text::{
    text_cosines, ClipTokenizer, OnnxTextEncoder, TextEmbeddings, TextEncoder, TextEncoderConfig,
};
pub use visual::{
    CameraFrame, FeatureImage, GroundTruthSemanticEncoder, GroundTruthSemanticsConfig, LsegEncoderConfig,
    OnnxVisualEncoder, Preprocess, VisualEncoder, WindowsConfig,
};
pub use vln_core::DiscreteAction;
