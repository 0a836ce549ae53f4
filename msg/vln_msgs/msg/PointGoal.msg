# The current waypoint (localizer -> controller), re-expressed from the current pose every step.
std_msgs/Header header           # frame_id: the map frame the target is given in
float64 rho_m                    # distance from the robot, metres
float64 phi_rad                  # bearing from the robot, radians; positive = to the LEFT
geometry_msgs/Point target       # the target in header.frame_id
float64 target_yaw_rad           # heading to reach at the target (turns, face); NaN when free
bool heading_only                # true for turns and face: rotate in place, do not drive
uint32 action_index              # index of the macro-action in the plan
uint32 step                      # controller step counter of the episode
