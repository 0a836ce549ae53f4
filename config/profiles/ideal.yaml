# The simulator as it was calibrated first: a faithful base with small zero-mean Gaussian actuation
# noise, wheel odometry with 1% noise and no systematic error, per-pixel Gaussian depth noise
# (0.004 m x z^2) with edge dropouts, no camera latency. `sim: {}` means every SimConfig default
# (crates/vln_sim/src/config.rs); a test checks that these defaults give bit-identical output.
description: "Today's defaults: well-calibrated base, odometry and depth; an optimistic upper bound."
sim: {}
# Exact semantics: every pixel of an object carries its label's text embedding (no VLM errors).
semantics:
  kind: ground_truth
# The bag-of-words test encoder (one random vector per token): unrelated labels near orthogonal,
# so exact label embeddings are never confused. launch/sim.launch picks the same for profile:=ideal.
text_encoder: models/generated/text_encoder.onnx
