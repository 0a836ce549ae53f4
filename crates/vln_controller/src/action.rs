//! The discrete actions and their step sizes live in `vln_core`, shared with the policy, the bridge
//! and the simulator; re-exported here where the controller's users look for them.

pub use vln_core::{ActionSteps, DiscreteAction};
