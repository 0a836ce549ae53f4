# Driver bridge (vln_bridge node): discrete actions -> Kobuki velocity commands closed on /odom.
# Every field is optional; these are the defaults. Unknown fields are errors.

# Execute the forward distance / turn angle the action message asks for (the controller's
# steps, so the turn angle is set once, in config/vln_controller.yaml). When false, or when a
# message leaves them at 0, executor.steps below are used.
use_requested_motion: true
# Larger requests are refused with a failed /vln/action_done.
max_requested_forward_m: 1.0
max_requested_turn_deg: 180.0
# Control loop (velocity commands, watchdogs), Hz.
control_rate_hz: 50.0

executor:
  # Step sizes when the message does not say (keep equal to the controller's and the simulator's).
  steps:
    forward_m: 0.25
    turn_deg: 15.0
  # Hard limits: no command ever exceeds them (Kobuki: 0.7 m/s, 3.14 rad/s; keep them gentle).
  max_linear_mps: 0.2
  max_angular_rps: 1.0
  # Acceleration / deceleration of the speed ramps.
  linear_accel_mps2: 0.5
  angular_accel_rps2: 2.0
  # Smallest non-zero commands (the base does not move below them).
  min_linear_mps: 0.02
  min_angular_rps: 0.1
  # A motion is done within these of its target (odometry).
  distance_tolerance_m: 0.01
  angle_tolerance_deg: 0.5
  # Turn rate per radian of heading drift while driving forward, 1/s.
  heading_hold_gain: 2.0
  # A motion that has not finished after this long fails (and the base stops), seconds.
  action_timeout_s: 10.0
  # A motion fails (and the base stops) when the newest /odom is older than this, seconds.
  odom_timeout_s: 0.5
  # Longest interval the speed ramp integrates over between two ticks, seconds.
  max_tick_s: 0.1
  # After its target, a motion is reported done once the base has come to rest: odometry moved
  # less than still_distance_m / still_angle_deg over still_window_s (0: report at once). A base
  # still moving settle_timeout_s after the stop command is reported done anyway, with a warning.
  still_window_s: 0.1
  still_distance_m: 0.003
  still_angle_deg: 0.5
  settle_timeout_s: 3.0
  # After a bumper press stops a motion the base backs off this far (odometry) before the failure
  # is reported, so that the next motion starts clear of what it touched (0: report at once).
  bumper_back_off_m: 0.05

topics:
  action: /vln/action
  action_done: /vln/action_done
  odom: /odom
  # The mapper's map -> odom (pose correction).
  tf: /tf
  velocity: /mobile_base/commands/velocity
  # kobuki_msgs/BumperEvent and CliffEvent: a press or a cliff stops the base at once.
  bumper: /mobile_base/events/bumper
  cliff: /mobile_base/events/cliff
