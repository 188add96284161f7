"""The marXbot with the PoulBot top board, as every layer sees it: its size, its drive limits, its markers.

The one place these facts are written; the simulators, the vision, the tracker, the behaviours and the real
robot's bridge import them from here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Size.
ROBOT_RADIUS_M = 0.085  # the bumper: about 17 cm across
ROBOT_BODY_HEIGHT_M = 0.16  # the body up to the top board
MARKER_HEIGHT_M = 0.165  # the colour markers' top surface above the floor
ROBOT_TOP_HEIGHT_M = 0.166  # the highest point the camera sees (markers included): the shadow it casts
# Distance between the two treels' contact lines (the simulators drive the body twist and have none); measure
# it on the robot and set the bridge's `wheel_base_m` if it differs.
WHEEL_BASE_M = 0.12

# Markers: front, rear-left, rear-right in base_link (an asymmetric triangle, which gives the heading), and the
# colour set of each robot in turn (RGB 0..1): saturated hues far from the chicks' white-yellow and from each
# other, so that colour subtraction separates them.
MARKER_OFFSETS_M = np.array([[0.045, 0.0], [-0.035, 0.035], [-0.035, -0.035]])
MARKER_OFFSETS_M.setflags(write=False)
MARKER_COLOUR_SETS: tuple[tuple[tuple[float, float, float], ...], ...] = (
    ((1.0, 0.0, 0.0), (0.0, 0.85, 0.0), (0.0, 0.2, 1.0)),
    ((1.0, 0.0, 1.0), (0.0, 0.9, 0.9), (1.0, 0.45, 0.0)),
    ((0.55, 0.0, 1.0), (0.6, 1.0, 0.0), (1.0, 0.0, 0.45)),
)

# Infrared rangefinders round the base (sensor 0 forward, counter-clockwise: poulbot_msgs/Proximity).
IR_SENSOR_COUNT = 24
IR_HEIGHT_M = 0.03
IR_RANGE_M = 0.25  # readings at or beyond this mean nothing in range

# LED rings round the top of the body (poulbot_msgs/LedPattern).
LED_RING_COUNT, LEDS_PER_RING = 3, 24

# Drive limits.
MAX_LINEAR_MPS = 0.3  # about 30 cm/s
MAX_ANGULAR_RADPS = 3.0
MAX_LINEAR_ACCEL_MPS2 = 0.5
MAX_ANGULAR_ACCEL_RADPS2 = 6.0
COMMAND_TIMEOUT_S = 0.5  # no command for this long: the robot stops


@dataclass
class DiffDriveLimits:
    """The drive limits of one robot (defaults: the marXbot's); a simulator or a bridge may narrow them."""

    max_linear_mps: float = MAX_LINEAR_MPS
    max_angular_radps: float = MAX_ANGULAR_RADPS
    max_linear_accel_mps2: float = MAX_LINEAR_ACCEL_MPS2
    max_angular_accel_radps2: float = MAX_ANGULAR_ACCEL_RADPS2
    command_timeout_s: float = COMMAND_TIMEOUT_S
