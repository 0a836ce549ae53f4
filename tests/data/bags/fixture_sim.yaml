# vln_sim settings of the committed fixture bags (scripts/make_fixture_bags.sh passes this file as
# record.launch's sim_config): config/vln_sim.yaml with noise-free depth, because D435-like
# per-pixel depth noise makes depth images incompressible (500 KB a frame with lz4 instead of
# a few tens). Odometry drift, actuation noise and edge dropouts stay on.
world: config/worlds/lab.yaml
start_time_s: 100.0
odom_rate_hz: 50.0
publish_labels: true
sim:
  depth_noise: {sigma_at_1m_m: 0.0, edge_jump_fraction: 0.05, edge_dropout_prob: 0.7, random_dropout_prob: 0.0}
script:
  pause_s: 0.5
  tail_s: 1.0
  wait_timeout_s: 60.0
