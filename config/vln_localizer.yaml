# Language localizer (vln_localizer node): plan in, one grounded point goal per step out.
# Every field is optional; these are the defaults. Unknown fields are errors.

# Goals, markers and where-is answers are given in this frame.
odom_frame: odom
# Once the mapper publishes map -> odom on topics.tf (its pose_correction on), poses, goals and
# markers are in this frame.
map_frame: map
# Executor updates per second (each /vln/action_done also updates).
update_rate_hz: 2.0
# A map query that has not answered within this fails, seconds.
query_timeout_s: 5.0
# Consecutive failed map queries before the plan fails with the reason in /vln/status.
max_query_failures: 5
# Longest plan accepted, steps.
max_plan_steps: 32
# The running plan and the roslaunch run (/run_id) are recorded here (relative: ROS_HOME under
# roslaunch; empty: off): a node respawned after a crash does not run the parser's latched copy of
# that plan again (it would repeat its motions) but fails it with the reason and stops the base.
state_path: vln_localizer_plan.json

# CLIP text encoder; its embedding size must equal the mapper's feature size. The BPE
# vocabulary compiled into vln_models is used unless vocab_path is given.
text_encoder:
  model_path: models/clip_text_vit_b32.onnx
  runtime: {execution_provider: cpu, device_id: 0, intra_threads: 0}
  max_batch: 64

localizer:
  labels:
    # Labels that compete with the landmark for every cell (Matterport's 40 categories).
    default_labels: ["wall","floor","chair","door","table","picture","cabinet","cushion","window","sofa","bed","curtain","chest of drawers","plant","sink","stairs","ceiling","toilet","stool","towel","mirror","tv monitor","shower","column","bathtub","counter","fireplace","lighting","beam","railing","shelving","blinds","gym equipment","seating","board panel","furniture","appliances","clothes","objects","misc"]
    other_label: other
    # evidence grounding: a default label at least this close to the landmark's kind in text space
    # is the same object under another name ("sofa" for "couch"); its cells count as the
    # landmark's. The lexical stand-in puts one synset's words at 1.0 and compounds ("coffee table"
    # / "table") at 0.97-0.98; measure a real CLIP's pairs before lowering it. Above 1: off.
    synonym_min_cosine: 0.99
  clustering:
    eps_m: 0.12
    min_points: 4
    # Smaller clusters are noise; with the mapper's depth filter a seen face is one cell thick
    # (a 0.5 m face: about 10 cells).
    min_cluster_cells: 10
    min_score: -1.0
  choice:
    # The nearest cluster inside this cone in front of the robot wins; else the nearest overall.
    front_cone_half_angle_deg: 45.0
    track_radius_m: 1.0
    # "The chair near the table": a landmark counts as next to its reference when the gap between
    # their clusters' edges is at most this, metres (a chair at a table: 0.3 m).
    near_max_gap_m: 1.2
  goals:
    move_to_standoff_m: 0.35
    side_clearance_m: 0.5
    front_distance_m: 0.75
    back_distance_m: 0.5
    obstacle_clearance_m: 0.2
    free_search_radius_m: 2.0
    snap_unknown: false
  executor:
    position_tolerance_m: 0.12
    heading_tolerance_deg: 10.0
    max_updates_per_step: 300
    step_timeout_s: 300.0
    # A landmark not on the map: turn by this per look (positive = left), fail after the looks.
    search_turn_deg: 30.0
    search_max_turns: 12
    # Hold each look this long, seconds, so the map holds what the camera saw before it is
    # searched again (above the encoder's latency on a real robot).
    search_settle_s: 1.0
  # Still not found after the look-around: explore (frontiers of the occupancy layer reachable
  # with robot_radius_m of clearance, or down to min_clearance_m at squeeze_cost times the cost;
  # pieces shorter than min_frontier_m dropped), driving to the
  # best by score = semantic_weight * landmark cells seen near it (within semantic_radius_m)
  # + gain_weight * unknown m2 within gain_radius_m - distance_weight * path metres, looking
  # around there (looks_on_arrival), and on to the next; a visited or unreachable frontier keeps
  # others within blacklist_radius_m out. The step fails after max_frontiers frontiers or
  # max_distance_m metres. enabled: false is the paper's look-around only (the baseline).
  explore:
    enabled: true
    robot_radius_m: 0.25
    min_clearance_m: 0.18
    squeeze_cost: 3.0
    min_frontier_m: 0.4
    distance_weight: 1.0
    gain_weight: 1.0
    gain_radius_m: 1.5
    semantic_weight: 1.0
    semantic_radius_m: 1.5
    blacklist_radius_m: 0.5
    max_frontiers: 12
    max_distance_m: 80.0
    looks_on_arrival: 12
    # On arrival, look only at headings (of the looks_on_arrival around) whose view (view_fov_deg
    # wide, to view_range_m, rays stopped by obstacles) shows at least min_look_gain_m2 of
    # never-observed area, the shorter side first; false: all looks_on_arrival looks (measured
    # better on the multi-room tasks: README, Table IV).
    look_toward_unknown: false
    view_fov_deg: 87.0
    view_range_m: 3.0
    min_look_gain_m2: 0.5

topics:
  plan: /vln/plan
  odom: /odom
  # The mapper's map -> odom (pose correction).
  tf: /tf
  occupancy: /vln/vlmap/occupancy
  action_done: /vln/action_done
  goal: /vln/goal
  # vln_msgs/EpisodeStatus, latched.
  status: /vln/status
  markers: /vln/markers
  query_service: /vln/vlmap/query
  # vln_msgs/WhereIs: "where is X?" at any time.
  where_is_service: ~where_is
