# paper_locobot on a slippery floor: the wheels spin, so odometry over-reports distance by 20-33%,
# and the heading is noisier. Everything else as paper_locobot.yaml (kept in sync by hand).
description: "paper_locobot on a slippery floor: odometry over-reports distance by 25% and the heading is noisier."
sim:
  odometry:
    heading_source: gyro          # as paper_locobot: the Kobuki's gyro gives yaw
    gyro_drift_deg_per_min: 2.0   # as paper_locobot
    gyro_noise_std_deg: 0.5       # more heading noise: wheel slip jolts the base (5x paper_locobot)
    translation_scale: 1.25       # spinning wheels over-report distance by 20-33%; the middle
    translation_noise_frac: 0.05  # slip varies from metre to metre
  actuation:
    noise_model: habitat_locobot  # as paper_locobot (habitat-sim pyrobot_noisy_controls.py)
    habitat_controller: proportional  # as paper_locobot
    habitat_noise_multiplier: 1.0 # as paper_locobot
  depth_noise:
    model: d435                   # as paper_locobot: Intel's RMS formula, correlated
    d435_subpixel: 0.08           # as paper_locobot
    d435_baseline_m: 0.050        # as paper_locobot
    d435_hfov_deg: 87.0           # as paper_locobot
    correlation_px: 8             # as paper_locobot
    independent_fraction: 0.1     # as paper_locobot
    flying_pixel_prob: 0.3        # as paper_locobot
    edge_dropout_prob: 0.4        # as paper_locobot
    dark_dropout_luminance: 40.0  # as paper_locobot
    dark_dropout_prob: 0.5        # as paper_locobot
  camera:
    image_latency_s: 0.06         # as paper_locobot
    colour_depth_offset_s: 0.017  # as paper_locobot
# LSeg-like semantics (docs/semantics.md has every field, its source or reason): features in
# 16 px blocks bled across boundaries, noun plus a weak attribute, per-frame noise, confusions with
# the nearest kinds of the mpcat40 vocabulary, small objects lost. The defaults of
# vln_models::LsegLikeConfig; the evaluation adds the task's seed to `seed`.
semantics:
  kind: lseg_like
# CLIP-like similarities built from WordNet (models/README.md): unrelated short labels at cosine
# 0.6-0.9, "couch" = "sofa", "green chair" ~ "red chair" 0.98. launch/sim.launch picks the same.
text_encoder: models/generated/text_encoder_lexical.onnx
