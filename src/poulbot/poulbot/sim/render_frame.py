"""Render one frame of a scenario to a PNG, with no ROS: `poulbot sim render SCENARIO -o frame.png`.

The robots drive at the given speed for the given sim time (default: stand still), so that a frame later in
a run can be looked at; the file is what `camera/image_raw` would carry (BGR written as PNG). The scenario's
preset (easy, lab, hard: poulbot.sim.presets) applies, or the one in $POULBOT_SIM_PRESET."""
from __future__ import annotations

import argparse
from pathlib import Path


def render_frame(scenario_path: str | Path, output: str | Path, time_s: float = 0.0, linear_mps: float = 0.0,
                 angular_radps: float = 0.0, preset: str | None = None) -> Path:
    """The frame at `time_s` written to `output`; `preset` (easy, lab, hard) as in load_scenario (default: the
    scenario's, or $POULBOT_SIM_PRESET)."""
    import cv2

    from poulbot.sim.mujoco_arena import MujocoArena
    from poulbot.sim.scenario import load_scenario

    arena = MujocoArena(load_scenario(scenario_path, preset))
    try:
        frames = int(round(time_s * arena.scenario.camera.rate_hz))
        for _ in range(frames):
            for robot_id in arena.robots:
                arena.set_command(robot_id, linear_mps, angular_radps)
            arena.step_frame()
        image = arena.render()
    finally:
        arena.close()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(output), image):
        raise OSError(f"could not write {output}")
    return output


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario YAML (e.g. poulbot_sim/config/scenarios/group_test.yaml)")
    parser.add_argument("-o", "--output", default="frame.png", help="PNG to write (default: frame.png)")
    parser.add_argument("--time", type=float, default=0.0, metavar="S", help="sim time before the frame")
    parser.add_argument("--linear", type=float, default=0.0, metavar="M_PER_S", help="robots' forward speed")
    parser.add_argument("--angular", type=float, default=0.0, metavar="RAD_PER_S", help="robots' turn rate")
    from poulbot.sim.presets import PRESETS

    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help="simulator preset (default: the scenario's, or $POULBOT_SIM_PRESET)")
