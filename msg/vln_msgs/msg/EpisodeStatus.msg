# Progress of the current instruction (localizer -> user).
uint8 IDLE=0
uint8 RUNNING=1
uint8 SEARCHING=2
uint8 SUCCEEDED=3
uint8 FAILED=4
std_msgs/Header header
uint8 state
string instruction
uint32 action_index         # the macro-action being executed
uint32 num_actions
string action               # the current macro-action as JSON
uint32 step                 # controller steps so far
string reason               # failure reason, or a short description of what is happening
