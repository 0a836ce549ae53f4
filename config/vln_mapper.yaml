# Online visual-language mapper (vln_mapper node and `vln map --config`). Every field is optional;
# these are the defaults. Unknown fields are errors.

# Visual encoder: onnx (LSeg-style model below, CLIP text encoder for labels), ground_truth
# (simulator only: /vln/sim/label_image ids turned into their labels' text embeddings), or none
# (geometry and occupancy only). The map's feature_dim is taken from the encoder.
encoder: onnx
visual_encoder:
  # The encoder in the contract's form (models/export_lseg.py, see models/README.md).
  model_path: models/lseg_vit_l16_480.onnx
  # input_size: [480, 360]   (for a model whose H and W are dynamic: the size frames are fitted
  #                            to; unset, frames go in at their own size. A fixed model's size is
  #                            its own; a different input_size is an error.)
  # How a frame is fitted to the input: resize (squash to it), letterbox (keep the aspect, pad with
  # black), or windows (VLMaps: long side to windows.long_side_px, pad, input-sized windows
  # windows.stride_px apart, overlaps averaged; 2 model runs per 640x480 frame at 480x480). The
  # features are placed back on the depth pixels they came from in every mode.
  preprocess: letterbox
  windows:
    long_side_px: 520
    stride_px: 320
  mean: [0.5, 0.5, 0.5]
  std: [0.5, 0.5, 0.5]
  runtime:
    # cpu, cuda or tensorrt (the last two need the onnxruntime-gpu library at ORT_DYLIB_PATH);
    # a provider the library lacks is an error, never a silent CPU fallback.
    execution_provider: cpu
    device_id: 0
    # Threads inside one operator; 0 lets ONNX Runtime choose.
    intra_threads: 0
text_encoder:
  # CLIP text tower (models/export_clip_text.py); the built-in BPE vocabulary is used unless
  # vocab_path is given.
  model_path: models/clip_text_vit_b32.onnx
  runtime:
    execution_provider: cpu
    device_id: 0
    intra_threads: 0
  max_batch: 64
# The simulator's semantic stand-in for encoder: ground_truth (an evaluation profile's `semantics`
# replaces it when the launch file passes profile:=): kind ground_truth (exact label embeddings)
# or lseg_like (coarse, noisy, confusable; docs/semantics.md lists its fields).
semantics:
  kind: ground_truth
  # Resolution of the ground-truth feature image (an encoder works below camera resolution).
  output_width: 160
  output_height: 120
  # Label of ids the simulator's names do not cover.
  unknown_label: other
# Labels of the /vln/vlmap/semantic colour layer (label i gets colour i).
default_labels: [wall, floor, chair, table, sofa, bed, cabinet, counter, sink, toilet, plant,
  tv monitor, door, window, shelf, box, trash can, refrigerator, oven, other]

map:
  # Cell edge, metres.
  resolution_m: 0.05
  # Edge of the square initial extent (fixes cell (0, 0); the map grows past it).
  initial_size_m: 20.0
  # Channels C; replaced by the encoder's (kept for encoder: none).
  feature_dim: 512
  # Depth kept between these, metres (D435 depth is poor far away).
  min_depth_m: 0.1
  max_depth_m: 3.5
  # Metres per unit of 16UC1 depth (0.001: millimetres).
  depth_u16_scale_m: 0.001
  # Edge-preserving depth smoothing before projection (separable mean over neighbours within
  # depth_filter_jump_fraction of the pixel's depth), half-width in pixels; 0 turns it off.
  # Unsmoothed D435 noise puts false obstacles up to 2 cells in front of walls (obstacle IoU 0.58;
  # 0.85 with radius 4).
  depth_filter_radius_px: 4
  depth_filter_jump_fraction: 0.05
  # Drop the pixels at depth edges (a 4-neighbour farther or nearer by more than the jump
  # fraction): stereo "flying pixels" there draw lines of false obstacles behind objects.
  drop_depth_edges: true
  # Points up to this height are floor (free); between it and robot_height_m obstacles.
  floor_margin_m: 0.05
  robot_height_m: 0.65
  # Points above this are dropped (ceiling, lamps).
  ceiling_m: 2.0
  # Obstacle points a cell needs to count as an obstacle.
  min_obstacle_points: 3
  # A frame with more zero / NaN / negative depth than this fraction is skipped.
  max_invalid_depth_fraction: 0.95
  # Camera pose on the base, used until /tf_static gives it (or always with extrinsics: config).
  camera_mount:
    height_m: 0.53
    forward_m: 0.0
    tilt_deg: -15.7
  pose_buffer:
    # A frame uses odometry at most this far from its stamp, seconds (interpolated between two).
    tolerance_s: 0.1
    # Odometry kept, seconds.
    history_s: 30.0
  # Label columns whose per-cell scores are kept between queries (4 bytes per feature cell
  # each): a repeated query re-scores only the cells changed since, a new label costs only its
  # own column. Queries with more labels skip the cache; 0 turns it off.
  query_cache_labels: 64
  # A cell's mean feature weighs its newest frame at least 1 / (N + 1): past N frames' worth of
  # samples the running mean becomes exponential, so f16 features keep learning.
  feature_memory_frames: 500

sync:
  # Colour, depth and label images with stamps this close form one frame, seconds.
  tolerance_s: 0.02
  # An image without partner is dropped (counted) once the newest image is this much newer, s.
  max_wait_s: 0.5
  # A frame waits at most this long (stamp time) for odometry at or after its stamp, seconds.
  pose_wait_s: 0.2
  # Frames waiting for the encoder (the node keeps 1: the newest; vln map encodes every frame).
  max_queued_jobs: 1
  # An image stamped more than this after the newest odometry is refused (future_stamp), seconds.
  max_ahead_of_odometry_s: 5.0

# Each frame's pose: odometry (nav_msgs/Odometry on topics.odom) or tf (odom_frame -> base_frame on
# topics.tf; the base's height, pitch and roll over the floor go into the extrinsics, so a hand-held
# camera's motion-capture pose works too; odom_frame must have z = 0 on the floor and z up).
# Depth scan matching against the map, the `map -> odom` correction of wheel slip (REP-105): off.
# On (sim.launch pose_correction:=true), frames are mapped at the corrected pose, the layers are
# published in map_frame, and map -> odom goes out on topics.tf at tf_publish_rate_hz, stamped
# transform_tolerance_s ahead (as AMCL does); localizer, controller and bridge then work in map.
# Its fields and defaults: docs/vln_mapper.md, "Pose correction".
pose_correction:
  enabled: false
map_frame: map
tf_publish_rate_hz: 30.0
transform_tolerance_s: 0.1

pose_source: odometry
# tf_static: the chain base_frame -> ... -> camera_frame from /tf_static (map.camera_mount until
# it arrives); config: always map.camera_mount.
extrinsics: tf_static
base_frame: base_footprint
camera_frame: camera_color_optical_frame
# Frame of the published OccupancyGrid and semantic image without pose correction.
odom_frame: odom
# Occupancy and semantic layers are published this often (and right after the first frame that
# follows a /vln/action_done).
publish_rate_hz: 1.0
# Mean processing time per frame (geometry, fusion, encoder, ms) logged at info level this often,
# seconds; 0: never.
timing_log_period_s: 10.0
# The map file written by ~save, every autosave_period_s and on shutdown (relative to the node's
# working directory, ROS_HOME under roslaunch); empty turns saving off. Writes are atomic.
save_path: vln_map.vlmap
save_on_shutdown: true
# Autosave period, seconds: a crash loses at most this much of the map; 0: off.
autosave_period_s: 10.0
# A node respawned in the same roslaunch run (/run_id, recorded beside the map in <save_path>.run)
# continues from its autosave; a new launch starts empty.
resume_same_run: true
# A saved map to continue from; empty starts an empty map.
load_path: ""

topics:
  color: /camera/color/image_raw
  depth: /camera/aligned_depth_to_color/image_raw
  camera_info: /camera/color/camera_info
  odom: /odom
  tf_static: /tf_static
  # Read with pose_source: tf; map -> odom is published on it with pose_correction.
  tf: /tf
  # Empty: not subscribed.
  action_done: /vln/action_done
  label_image: /vln/sim/label_image
  label_names: /vln/sim/label_names
  occupancy: /vln/vlmap/occupancy
  semantic: /vln/vlmap/semantic
  query_service: /vln/vlmap/query
  save_service: ~save
