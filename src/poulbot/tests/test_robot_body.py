"""The robot's body facts: one set shared by the simulators, the vision and the bridge; marker colours and layout
that the vision can tell apart and orient."""
import dataclasses

import numpy as np

from poulbot.robot import body
from poulbot.sim import diff_drive, mujoco_arena, scenario
from poulbot.vision.robot_markers import RobotMarkerDetector, rgb_to_hue_deg


def _hue_gap_deg(a, b):
    gap = np.abs(a - b) % 360.0
    return np.minimum(gap, 360.0 - gap)


def test_simulators_use_the_body_facts():
    assert diff_drive.DiffDriveLimits is body.DiffDriveLimits and scenario.MARKER_COLOUR_SETS is body.MARKER_COLOUR_SETS
    limits = body.DiffDriveLimits()
    assert (limits.max_linear_mps, limits.command_timeout_s) == (body.MAX_LINEAR_MPS, body.COMMAND_TIMEOUT_S)
    mjcf = mujoco_arena.build_mjcf(scenario.Scenario())
    assert f'size="{body.ROBOT_RADIUS_M} ' in mjcf  # the bumper
    assert mjcf.count("_ir") >= body.IR_SENSOR_COUNT and mjcf.count("_led") == body.LED_RING_COUNT * body.LEDS_PER_RING


def test_heights_are_ordered():
    # The markers sit on the top board; the tracker's shadow height is the highest point, the markers included.
    assert body.ROBOT_BODY_HEIGHT_M < body.MARKER_HEIGHT_M <= body.ROBOT_TOP_HEIGHT_M


def test_marker_colours_are_far_apart_in_hue():
    tolerance = dataclasses.fields(RobotMarkerDetector)  # a spot within this hue of a marker may be it
    tolerance_deg = next(f.default for f in tolerance if f.name == "hue_tolerance_deg")
    hues = rgb_to_hue_deg(np.array(body.MARKER_COLOUR_SETS).reshape(-1, 3)).reshape(-1, 3)
    for own in hues:  # a robot's three markers: no spot can be taken for two of them
        assert min(_hue_gap_deg(own[i], own[j]) for i in range(3) for j in range(i + 1, 3)) >= 2 * tolerance_deg
    # Saturated: colour subtraction (max - min of RGB) sets them apart from the white-yellow chicks.
    colours = np.array(body.MARKER_COLOUR_SETS).reshape(-1, 3)
    assert np.all(colours.max(axis=1) - colours.min(axis=1) >= 0.85)
    assert len({tuple(c) for c in colours}) == len(colours)  # each robot its own set


def test_marker_triangle_gives_the_heading():
    offsets = body.MARKER_OFFSETS_M
    sides = np.linalg.norm(offsets - np.roll(offsets, 1, axis=0), axis=1)
    assert len(np.unique(np.round(sides, 6))) == 2  # isosceles, not equilateral: the odd vertex is the front
    assert np.argmax(offsets[:, 0]) == 0 and np.all(np.linalg.norm(offsets, axis=1) < body.ROBOT_RADIUS_M)
    assert not offsets.flags.writeable
