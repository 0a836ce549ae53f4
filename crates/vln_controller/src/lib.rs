//! Local controller core: map-based planner and DD-PPO point-goal policy wrapper.
