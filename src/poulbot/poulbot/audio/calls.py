"""The sound vocabulary shared by the simulation, the detector, the localiser and the real capture: call types,
the speed of sound, and the microphone ring round the arena."""
from __future__ import annotations

import numpy as np

from poulbot.arena import Arena

SPEED_OF_SOUND_MPS = 343.0   # dry air at 20 C; a brooding arena at 30 C has 349 m/s (give both sides the same)
UNKNOWN_CALL, DISTRESS, PLEASURE = 0, 1, 2    # = poulbot_msgs/ChickCall TYPE_UNKNOWN, TYPE_DISTRESS, TYPE_PLEASURE
CALL_TYPE_NAMES = {UNKNOWN_CALL: "unknown", DISTRESS: "distress", PLEASURE: "pleasure"}


def microphone_ring(count: int = 8, arena: Arena | None = None, height_m: float = 0.3,
                    inset_m: float = 0.02) -> np.ndarray:
    """(count, 3) microphone positions spread evenly along the arena's walls, starting at corner A: with 8,
    the four corners and the four mid-walls; with 4, the corners. `inset_m` from the walls, at `height_m`."""
    arena = arena or Arena()
    if count < 3:
        raise ValueError("localisation on the floor needs at least 3 microphones")
    side = arena.size_m - 2 * inset_m
    along = np.arange(count) * 4.0 * side / count
    points = []
    for s in along:
        wall, t = divmod(s, side)
        wall = int(wall) % 4
        xy = [(t, 0.0), (side, t), (side - t, side), (0.0, side - t)][wall]
        points.append((xy[0] + inset_m, xy[1] + inset_m, height_m))
    return np.array(points)
