//! Instruction parser core: the macro-action types of DESIGN.md with validation, the rule-based
//! offline parser and the OpenAI-compatible LLM backend. Knows nothing of ROS.

pub mod action;

pub use action::MacroAction;
