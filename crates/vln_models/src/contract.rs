//! The input/output contract of each model kind (DESIGN.md, `models/README.md`), checked when a model
//! is loaded so that a wrong export fails at start-up with the tensor named, not at the first frame.
//!
//! | kind | inputs | outputs |
//! |---|---|---|
//! | visual encoder | `image` f32 [1,3,H,W] | `features` f32 [1,C,h,w] |
//! | text encoder | `token_ids` i64 [K,77] | `embeddings` f32 [K,C] |
//! | point-goal policy | `depth` f32 [1,H,W,1], `pointgoal` f32 [1,2 or 3], `hidden_state` f32 [1,L,D], `prev_action` i64 [1,1], `mask` f32 [1,1] | `logits` f32 [1,4], `hidden_state_out` f32 [1,L,D] |
//!
//! A dimension written as a number must be that number in the model, or dynamic there (the wrapper
//! always feeds the contract's value). Letters are free; the wrappers read them from the model when
//! they need them (C, and the policy's H, W, L, D must then be fixed in the file).

use std::fmt;
use std::path::Path;

use ort::session::Session;
use ort::value::{TensorElementType, ValueType};

use crate::ModelError;

/// CLIP's context length: every text is padded or truncated to this many tokens.
pub const CONTEXT_LENGTH: usize = 77;

/// One dimension of a contract shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dim {
    /// Must be this size (or dynamic in the model).
    Fixed(i64),
    /// One of these sizes (or dynamic in the model).
    OneOf(&'static [i64]),
    /// Any size; the letter is for messages.
    Free(&'static str),
}

impl fmt::Display for Dim {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Dim::Fixed(n) => write!(f, "{n}"),
            Dim::OneOf(options) => {
                let texts: Vec<String> = options.iter().map(|n| n.to_string()).collect();
                write!(f, "{}", texts.join("|"))
            }
            Dim::Free(name) => f.write_str(name),
        }
    }
}

impl Dim {
    fn accepts(self, actual: i64) -> bool {
        if actual < 0 {
            return true; // dynamic in the model: the wrapper feeds a valid size
        }
        match self {
            Dim::Fixed(n) => actual == n,
            Dim::OneOf(options) => options.contains(&actual),
            Dim::Free(_) => true,
        }
    }
}

/// The contract of one tensor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorSpec {
    /// The tensor's name in the ONNX graph.
    pub name: &'static str,
    /// Element type.
    pub dtype: TensorElementType,
    /// Shape, one entry per axis.
    pub dims: Vec<Dim>,
}

impl TensorSpec {
    fn describe(&self) -> String {
        let dims: Vec<String> = self.dims.iter().map(|d| d.to_string()).collect();
        format!("{} [{}]", dtype_name(self.dtype), dims.join(","))
    }
}

/// The model kinds of the project.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// Pixel-wise visual-language encoder (LSeg-style).
    VisualEncoder,
    /// CLIP text tower.
    TextEncoder,
    /// Recurrent point-goal policy (DD-PPO).
    PointGoalPolicy,
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ModelKind::VisualEncoder => "visual encoder",
            ModelKind::TextEncoder => "text encoder",
            ModelKind::PointGoalPolicy => "point-goal policy",
        })
    }
}

/// The inputs and outputs a model kind must have.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelContract {
    /// Which kind.
    pub kind: ModelKind,
    /// Required inputs (the model must have exactly these).
    pub inputs: Vec<TensorSpec>,
    /// Required outputs (the model may have more; only these are read).
    pub outputs: Vec<TensorSpec>,
}

/// Number of discrete actions of the point-goal task (stop, forward, left, right).
pub const NUM_ACTIONS: i64 = 4;

impl ModelContract {
    /// The contract of `kind`.
    pub fn of(kind: ModelKind) -> Self {
        use Dim::{Fixed, Free, OneOf};
        use TensorElementType::{Float32, Int64};
        let spec = |name, dtype, dims| TensorSpec { name, dtype, dims };
        match kind {
            ModelKind::VisualEncoder => ModelContract {
                kind,
                inputs: vec![spec("image", Float32, vec![Fixed(1), Fixed(3), Free("H"), Free("W")])],
                outputs: vec![spec("features", Float32, vec![Fixed(1), Free("C"), Free("h"), Free("w")])],
            },
            ModelKind::TextEncoder => ModelContract {
                kind,
                inputs: vec![spec("token_ids", Int64, vec![Free("K"), Fixed(CONTEXT_LENGTH as i64)])],
                outputs: vec![spec("embeddings", Float32, vec![Free("K"), Free("C")])],
            },
            ModelKind::PointGoalPolicy => ModelContract {
                kind,
                inputs: vec![
                    spec("depth", Float32, vec![Fixed(1), Free("H"), Free("W"), Fixed(1)]),
                    spec("pointgoal", Float32, vec![Fixed(1), OneOf(&[2, 3])]),
                    spec("hidden_state", Float32, vec![Fixed(1), Free("L"), Free("D")]),
                    spec("prev_action", Int64, vec![Fixed(1), Fixed(1)]),
                    spec("mask", Float32, vec![Fixed(1), Fixed(1)]),
                ],
                outputs: vec![
                    spec("logits", Float32, vec![Fixed(1), Fixed(NUM_ACTIONS)]),
                    spec("hidden_state_out", Float32, vec![Fixed(1), Free("L"), Free("D")]),
                ],
            },
        }
    }

    /// Checks `session` against the contract; `path` is for the message. Returns the declared shapes
    /// of the contract's inputs and outputs, in contract order (dynamic axes are -1).
    pub fn check(&self, session: &Session, path: &Path) -> Result<CheckedShapes, ModelError> {
        let violation = |tensor: &str, expected: String, actual: String| ModelError::ContractViolation {
            kind: self.kind.to_string(),
            path: path.to_path_buf(),
            tensor: tensor.to_string(),
            expected,
            actual,
        };
        let mut inputs = Vec::new();
        for spec in &self.inputs {
            let Some(outlet) = session.inputs().iter().find(|o| o.name() == spec.name) else {
                let names: Vec<&str> = session.inputs().iter().map(|o| o.name()).collect();
                return Err(violation(
                    spec.name,
                    format!("an input {}", spec.describe()),
                    format!("no such input (inputs: {})", names.join(", ")),
                ));
            };
            inputs.push(
                check_tensor(spec, outlet.dtype())
                    .map_err(|actual| violation(spec.name, spec.describe(), actual))?,
            );
        }
        if let Some(extra) =
            session.inputs().iter().find(|o| !self.inputs.iter().any(|spec| spec.name == o.name()))
        {
            let names: Vec<&str> = self.inputs.iter().map(|s| s.name).collect();
            return Err(violation(
                extra.name(),
                format!("only the inputs {}", names.join(", ")),
                format!("an extra input {}", describe_value(extra.dtype())),
            ));
        }
        let mut outputs = Vec::new();
        for spec in &self.outputs {
            let Some(outlet) = session.outputs().iter().find(|o| o.name() == spec.name) else {
                let names: Vec<&str> = session.outputs().iter().map(|o| o.name()).collect();
                return Err(violation(
                    spec.name,
                    format!("an output {}", spec.describe()),
                    format!("no such output (outputs: {})", names.join(", ")),
                ));
            };
            outputs.push(
                check_tensor(spec, outlet.dtype())
                    .map_err(|actual| violation(spec.name, spec.describe(), actual))?,
            );
        }
        Ok(CheckedShapes { inputs, outputs })
    }

    /// Error for a dimension a wrapper needs fixed but the model leaves dynamic, or that disagrees
    /// between two tensors.
    pub fn shape_error(&self, path: &Path, tensor: &str, expected: String, actual: String) -> ModelError {
        ModelError::ContractViolation {
            kind: self.kind.to_string(),
            path: path.to_path_buf(),
            tensor: tensor.to_string(),
            expected,
            actual,
        }
    }
}

/// The declared shapes of a checked model (dynamic axes are -1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckedShapes {
    /// Input shapes, in contract order.
    pub inputs: Vec<Vec<i64>>,
    /// Output shapes, in contract order.
    pub outputs: Vec<Vec<i64>>,
}

fn check_tensor(spec: &TensorSpec, value: &ValueType) -> Result<Vec<i64>, String> {
    let (Some(dtype), Some(shape)) = (value.tensor_type(), value.tensor_shape()) else {
        return Err(format!("a non-tensor value {}", describe_value(value)));
    };
    let dims: Vec<i64> = shape.iter().copied().collect();
    let ok = dtype == spec.dtype
        && dims.len() == spec.dims.len()
        && spec.dims.iter().zip(&dims).all(|(d, &actual)| d.accepts(actual));
    if ok {
        Ok(dims)
    } else {
        Err(describe_value(value))
    }
}

/// "f32 [1,3,height,width]": the model's declaration, with its own names for dynamic axes.
pub fn describe_value(value: &ValueType) -> String {
    match value {
        ValueType::Tensor { ty, shape, dimension_symbols } => {
            let dims: Vec<String> = shape
                .iter()
                .enumerate()
                .map(|(i, &d)| {
                    if d >= 0 {
                        d.to_string()
                    } else {
                        match dimension_symbols.get(i).filter(|s| !s.is_empty()) {
                            Some(symbol) => symbol.to_string(),
                            None => "?".to_string(),
                        }
                    }
                })
                .collect();
            format!("{} [{}]", dtype_name(*ty), dims.join(","))
        }
        other => format!("{other:?}"),
    }
}

fn dtype_name(dtype: TensorElementType) -> String {
    match dtype {
        TensorElementType::Float32 => "f32".to_string(),
        TensorElementType::Float16 => "f16".to_string(),
        TensorElementType::Float64 => "f64".to_string(),
        TensorElementType::Int64 => "i64".to_string(),
        TensorElementType::Int32 => "i32".to_string(),
        TensorElementType::Uint8 => "u8".to_string(),
        TensorElementType::Bool => "bool".to_string(),
        other => format!("{other:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_dims_accept_their_size_or_dynamic_only() {
        assert!(Dim::Fixed(3).accepts(3));
        assert!(Dim::Fixed(3).accepts(-1));
        assert!(!Dim::Fixed(3).accepts(1));
        assert!(Dim::OneOf(&[2, 3]).accepts(2));
        assert!(!Dim::OneOf(&[2, 3]).accepts(4));
        assert!(Dim::Free("C").accepts(512));
    }

    #[test]
    fn contract_descriptions_read_like_the_design() {
        let c = ModelContract::of(ModelKind::PointGoalPolicy);
        let texts: Vec<String> = c.inputs.iter().map(|s| s.describe()).collect();
        assert_eq!(texts[0], "f32 [1,H,W,1]");
        assert_eq!(texts[1], "f32 [1,2|3]");
        assert_eq!(texts[3], "i64 [1,1]");
        assert_eq!(ModelContract::of(ModelKind::TextEncoder).inputs[0].describe(), "i64 [K,77]");
    }
}
