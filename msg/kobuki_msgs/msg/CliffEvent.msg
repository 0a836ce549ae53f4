# A cliff sensor of the Kobuki base saw the floor disappear or come back (one event per change).
# Vendored from kobuki_msgs (yujinrobot/kobuki_msgs, BSD licence, see LICENSE) because Debian
# ships no kobuki_msgs; the fields and constants are unchanged so the MD5 sum matches the driver's.

# cliff sensor
uint8 LEFT   = 0
uint8 CENTER = 1
uint8 RIGHT  = 2

# cliff sensor state
uint8 FLOOR = 0
uint8 CLIFF = 1

uint8 sensor
uint8 state

# distance to floor when cliff was detected
uint16 bottom
