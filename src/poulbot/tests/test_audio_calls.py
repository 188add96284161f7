"""The sound vocabulary: call codes as the ChickCall message has them, and the microphone ring on the walls."""
import re
from pathlib import Path

import numpy as np
import pytest

from poulbot.arena import Arena
from poulbot.audio import calls, simulation


def test_call_codes_are_those_of_the_chick_call_message():
    msg = Path(__file__).resolve().parents[3] / "poulbot_msgs" / "msg" / "ChickCall.msg"
    codes = {name: int(v) for name, v in re.findall(r"uint8 TYPE_(\w+) = (\d+)", msg.read_text())}
    assert codes == {name.upper(): code for code, name in calls.CALL_TYPE_NAMES.items()}
    assert (calls.DISTRESS, calls.PLEASURE) == (codes["DISTRESS"], codes["PLEASURE"])
    assert simulation.SPEED_OF_SOUND_MPS == calls.SPEED_OF_SOUND_MPS  # the simulation hears as the localiser does


@pytest.mark.parametrize("count", [3, 4, 8, 12])
def test_microphone_ring_lies_on_the_walls_evenly(count):
    arena, inset = Arena(), 0.02
    ring = calls.microphone_ring(count, arena, height_m=0.3, inset_m=inset)
    assert ring.shape == (count, 3) and np.all(ring[:, 2] == 0.3)
    xy = ring[:, :2]
    on_wall = np.isclose(np.minimum(xy, arena.size_m - xy).min(axis=1), inset)
    assert on_wall.all()
    along = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), ord=1, axis=1)  # walls are axis-aligned
    if count % 4 == 0:  # whole corners: equal steps along the perimeter
        assert np.allclose(along, 4 * (arena.size_m - 2 * inset) / count)


def test_microphone_ring_refuses_too_few():
    with pytest.raises(ValueError, match="at least 3 microphones"):
        calls.microphone_ring(2)
