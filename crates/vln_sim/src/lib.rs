//! Simulated LoCoBot: world files, D435 renderer, Kobuki kinematics.
