# vln_sim: the simulated LoCoBot (loaded into ~ by launch/sim.launch and launch/record.launch).
# Every key is optional (defaults in crates/vln_nodes/src/sim_node.rs and crates/vln_sim/src/config.rs).
world: config/worlds/lab.yaml     # launch files pass $(find vln)/config/worlds/<world>.yaml
start: {x_m: 4.0, y_m: 3.0, yaw_deg: 0.0}
start_time_s: 100.0               # simulated time at start (/clock)
real_time_factor: 1.0             # simulated seconds per wall second (bounded by rendering)
camera_rate_hz: 10.0              # colour + depth + camera_info + labels, simulated time
odom_rate_hz: 50.0                # /odom, /tf, ground truth, /clock; velocity integration step
cmd_timeout_s: 0.6                # a velocity command older than this counts as zero
publish_labels: true
sim:                              # the simulated robot: see crates/vln_sim/src/config.rs for every key
  seed: 0                         # same seed, same run (actuation, odometry and depth noise)
  # camera: {intrinsics: {...}, mount: {height_m: 0.53, forward_m: 0.0, tilt_deg: -15.7}, min_range_m: 0.2, max_range_m: 10.0}
  # depth_noise: {sigma_at_1m_m: 0.004, edge_jump_fraction: 0.05, edge_dropout_prob: 0.7, random_dropout_prob: 0.002}
  # odometry: {translation_scale: 1.0, translation_noise_frac: 0.01, rotation_noise_frac: 0.01, yaw_noise_rad_per_m: 0.005}
  # realism presets (gyro drift, habitat-sim LoCoBot actuation noise, D435 depth model, latency): the sim: of config/profiles/*.yaml
script:
  actions: []                     # e.g. [turn_left, move_forward, stop]; empty: follow velocity commands
  pause_s: 0.5
  tail_s: 1.0
  wait_for_subscribers: 0         # e.g. 1 when recording: start once the recorder listens
  wait_timeout_s: 30.0
  on_end: exit                    # exit | idle
