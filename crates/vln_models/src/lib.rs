//! ONNX models of vln-ros: runtime wiring, contracts, visual and text encoders, point-goal policy.
