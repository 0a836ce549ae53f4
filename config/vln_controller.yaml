# Local controller (vln_controller node): point goal -> one discrete action per completed step.
# Every field is optional; these are the defaults. Unknown fields are errors.

# Goals in odom_frame or map_frame are used as given; others are placed from rho / phi and the
# current pose. Once the mapper publishes map -> odom on topics.tf (its pose_correction on), the
# pose is map_from_odom * odometry and plans are made in map_frame.
odom_frame: odom
map_frame: map
# How often the node checks whether it can decide, Hz.
poll_rate_hz: 50.0
# After each action, wait for a frame stamped after its completion (the occupancy grid for the
# planner, the depth image for the policy) before deciding again...
wait_for_newer_frame: true
# ...but decide on the newest one after this long, seconds (logged).
frame_wait_timeout_s: 3.0
# An action the bridge has not reported within this is taken as lost (a bridge that restarted)
# and decided again, seconds; above the bridge's action_timeout_s + settle_timeout_s.
action_done_timeout_s: 15.0
# Lost actions and motions stopped for stale odometry are decided again, up to this many per
# goal, once odometry is back; then the goal stops with the reason.
max_retries_per_goal: 3

controller:
  # The step sizes of the whole chain: the bridge executes what the action message asks.
  steps:
    forward_m: 0.25
    turn_deg: 15.0
  # Stop with "step limit" after this many moving actions for one goal (the paper's timeout).
  max_steps: 500
  # Stop with "goal reached" within this distance, metres.
  goal_radius_m: 0.2
  # Inside goal_radius_m, stop only this close: a goal ahead is approached with a shortened
  # forward step when that brings it at least this much closer, at most 2 per goal; 0: the
  # paper's fixed steps (stop anywhere inside goal_radius_m), metres.
  final_step_radius_m: 0.05
  # Heading-only goals (turns, face, look-around) are reached within this, degrees
  # (>= steps.turn_deg / 2, and at most the localizer's executor.heading_tolerance_deg).
  heading_tolerance_deg: 8.0
  # A goal that moves farther than this is a new goal (step count and policy state reset), metres.
  new_goal_distance_m: 0.5
  planner:
    robot_radius_m: 0.18
    inflation_margin_m: 0.06
    clearance_radius_m: 0.5
    clearance_cost: 3.0
    allow_unknown: true
    unknown_cost: 3.0
    lookahead_m: 0.5
    heading_tolerance_deg: 10.0
    # ...but in open floor (the forward sweep clear of obstacles by robot_radius_m +
    # inflation_margin_m), farther than lookahead_m + a forward step from the goal along the
    # path, drive forward up to this heading error, degrees (>= heading_tolerance_deg;
    # equal: one tolerance everywhere, as before): one step of habitat's LoCoBot noise swings the
    # heading to the look-ahead point by about 20 deg.
    open_heading_tolerance_deg: 30.0
    # Never drive forward with an obstacle cell this close ahead of the footprint, metres.
    forward_clearance_m: 0.25
    goal_snap_radius_m: 1.0
    border_m: 1.0
    max_plan_cells: 4000000
    # No path outside the inflation band (a robot wedged against an object): plan once more
    # through the band before calling the goal unreachable.
    squeeze_when_blocked: true
    # Bumper contacts: on a forward step that ends against something, an arc of cells just in
    # front of the footprint becomes an obstacle for the next plans (laid over the map before
    # inflation), so the robot goes round what the camera never saw.
    contact:
      enabled: true
      # Radial depth of the marked band beyond the footprint's edge, metres.
      depth_m: 0.05
      # Half the marked arc around the pressed bumper's direction, degrees.
      half_angle_deg: 30.0
      # Direction of the left / right bumpers from straight ahead, degrees.
      side_angle_deg: 45.0
      # Forget a contact after this many further moving actions (0: keep until restart).
      keep_actions: 300
      # Keep at most this many contacts (the oldest goes first).
      max_contacts: 100

# The DD-PPO policy decides instead of the map planner when this section is present
# (models/export_ddppo.py makes the file; turn_angle_deg / forward_step_m come from
# controller.steps):
# policy:
#   model_path: models/ddppo_gibson_resnet50.onnx
#   runtime: {execution_provider: cpu, device_id: 0, intra_threads: 0}
#   action_selection: argmax      # or sample
#   seed: 0
#   min_depth_m: 0.0
#   max_depth_m: 10.0

topics:
  goal: /vln/goal
  depth: /camera/aligned_depth_to_color/image_raw
  occupancy: /vln/vlmap/occupancy
  odom: /odom
  # The mapper's map -> odom (pose correction).
  tf: /tf
  action_done: /vln/action_done
  # kobuki_msgs/BumperEvent: a press during a forward step is marked on the contact layer.
  bumper: /mobile_base/events/bumper
  action: /vln/action
  # std_msgs/String, latched: the last decision's reason.
  status: ~status
