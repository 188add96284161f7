# Colours of the robot's LED rings: 3 rings of 24 RGB LEDs, listed ring after ring, LED 0 facing forward,
# counter-clockwise seen from above.

uint8 RING_COUNT = 3
uint8 LEDS_PER_RING = 24

std_msgs/Header header
string pattern_name              # e.g. "imprinting"; informative
std_msgs/ColorRGBA[72] colors    # r, g, b in 0..1; a is ignored
float32 intensity                # 0..1, scales every colour
float32 blink_period_s           # 0 = steady; otherwise on for half the period, off for the other half
float32[3] ring_blink_period_s   # per ring (0 = top), s; a ring's 0 = the blink_period_s above
float32[3] ring_rotation_rps     # per ring (0 = top), rev/s, + = counter-clockwise seen from above, 0 = still
