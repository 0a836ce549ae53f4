//! ONNX models of vln-ros, run by ONNX Runtime through `ort`: the one place that finds and loads the
//! runtime library and picks the execution provider ([`runtime`]), the input/output contract each
//! model kind must meet, checked at load time ([`contract`]), the pixel-wise visual encoders behind
//! the [`VisualEncoder`] trait (the LSeg-style ONNX encoder and the ground-truth semantics encoder for
//! the simulator), the CLIP tokenizer and text encoder behind [`TextEncoder`] (with a per-label cache),
//! and the recurrent DD-PPO point-goal policy wrapper [`PointGoalPolicy`]. Nothing here knows ROS.

pub mod contract;
mod error;
pub mod policy;
pub mod runtime;
pub mod text;
pub mod visual;

pub use contract::{Dim, ModelContract, ModelKind, TensorSpec};
pub use error::ModelError;
pub use policy::{ActionSelection, DepthImage, PointGoalPolicy, PolicyConfig, PolicyDecision};
pub use runtime::{ExecutionProvider, RuntimeOptions};
pub use text::{ClipTokenizer, OnnxTextEncoder, TextEmbeddings, TextEncoder, TextEncoderConfig};
pub use visual::{
    CameraFrame, FeatureImage, GroundTruthSemanticEncoder, GroundTruthSemanticsConfig, LsegEncoderConfig,
    OnnxVisualEncoder, VisualEncoder,
};
pub use vln_core::DiscreteAction;
