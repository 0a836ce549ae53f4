# A bumper of the Kobuki base was pressed or released (one event per change of one bumper).
# Vendored from kobuki_msgs (yujinrobot/kobuki_msgs, BSD licence, see LICENSE) because Debian
# ships no kobuki_msgs; the fields and constants are unchanged so the MD5 sum matches the driver's.

# bumper
uint8 LEFT   = 0
uint8 CENTER = 1
uint8 RIGHT  = 2

# state
uint8 RELEASED = 0
uint8 PRESSED  = 1

uint8 bumper
uint8 state
