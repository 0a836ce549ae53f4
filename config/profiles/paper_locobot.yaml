# The simulated LoCoBot made as hard as the paper's real robot (Kobuki base, RealSense D435).
# `sim` is a partial SimConfig merged over the defaults (crates/vln_sim/src/config.rs,
# docs/vln_sim.md); unknown keys are errors.
description: "The paper's LoCoBot: gyro heading drift, miscalibrated wheel odometry, habitat-sim's measured LoCoBot actuation noise, D435 depth error with correlated noise, flying pixels and dark holes, camera latency."
sim:
  odometry:
    heading_source: gyro          # the Kobuki driver fuses its gyro for yaw, not the wheels
    gyro_drift_deg_per_min: 2.0   # a MEMS gyro's uncompensated bias: a couple of degrees a minute
    gyro_noise_std_deg: 0.1       # per-sample jitter of the reported heading (vibration, quantisation)
    translation_scale: 1.03       # wheel radius / load calibration error of a few percent
    translation_noise_frac: 0.02  # per-metre wheel noise (floor joints, small slips), twice the ideal
  actuation:
    noise_model: habitat_locobot  # habitat-sim pyrobot_noisy_controls.py: PyRobot's measured LoCoBot noise
    habitat_controller: proportional  # the PyRobot controller closest to the bridge's P-control on odometry
    habitat_noise_multiplier: 1.0 # as measured (habitat's own default)
  depth_noise:
    model: d435                   # Intel's RMS error z^2 * subpixel / (f_px * baseline), spatially correlated
    d435_subpixel: 0.08           # Intel's typical subpixel accuracy for a textured scene
    d435_baseline_m: 0.050        # D435 stereo baseline, 50 mm (datasheet)
    d435_hfov_deg: 87.0           # D435 depth HFOV at 640 px: f = 320 / tan(43.5 deg) ~ 337 px
    correlation_px: 8             # errors come in blobs of about the stereo matcher's window
    independent_fraction: 0.1     # a small share of the variance is independent per pixel
    flying_pixel_prob: 0.3        # edge pixels often take a depth between the two sides (no filter on)
    edge_dropout_prob: 0.4        # the rest of the edge pixels are mostly lost (occlusion shadow)
    dark_dropout_luminance: 40.0  # dark surfaces (luminance < 40 of 255) give the matcher little texture
    dark_dropout_prob: 0.5        # half of their pixels have no return
  camera:
    image_latency_s: 0.06         # LoCoBot: exposure + USB + driver queue, the image is ~60 ms old at its stamp
    colour_depth_offset_s: 0.017  # colour and depth sensors unsynchronised: up to half a 30 Hz frame
# LSeg-like semantics (docs/semantics.md has every field, its source or reason): features in
# 16 px blocks bled across boundaries, noun plus a weak attribute, per-frame noise, confusions with
# the nearest kinds of the mpcat40 vocabulary, small objects lost. The defaults of
# vln_models::LsegLikeConfig; the evaluation adds the task's seed to `seed`.
semantics:
  kind: lseg_like
# CLIP-like similarities built from WordNet (models/README.md): unrelated short labels at cosine
# 0.6-0.9, "couch" = "sofa", "green chair" ~ "red chair" 0.98. launch/sim.launch picks the same.
text_encoder: models/generated/text_encoder_lexical.onnx
