# One discrete action (controller -> bridge on /vln/action), or its completion (bridge ->
# controller and mapper on /vln/action_done), numbered as the habitat-baselines policies.
uint8 STOP=0
uint8 MOVE_FORWARD=1
uint8 TURN_LEFT=2
uint8 TURN_RIGHT=3
std_msgs/Header header
uint8 action
uint32 step                 # the controller's step counter; the completion echoes it
float64 forward_m           # asked (action) or achieved (action_done) forward motion, metres
float64 turn_rad            # asked or achieved rotation, radians, positive = left
bool success                # action_done only: the motion finished within tolerance
string reason               # why it stopped (action) or failed (action_done); empty when fine
uint32 action_index         # the plan step (PointGoal.action_index) the action serves; echoed
