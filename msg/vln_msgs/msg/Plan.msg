# A validated plan for one instruction (parser -> localizer).
std_msgs/Header header
string instruction      # the instruction text as received
string backend          # which parser answered: rules or openai
MacroAction[] actions
