"""The closed-loop graph of the leadership tests, every link its own process: simulator (camera, robot, chicks)
-> detector -> tracker -> behaviour -> simulator, on the simulator's clock."""
from __future__ import annotations

from contextlib import ExitStack, contextmanager
from pathlib import Path

import yaml

from test.helpers.ros_testing import process

CAMERA = {"width_px": 1032, "height_px": 778, "rate_hz": 10, "height_m": 2.6, "fovy_deg": 64}


def write_scenario(folder: Path, name: str, seed: int, chick_classes: list[str], robot_xy=(0.3, 0.3),
                   release_xy=(0.45, 0.45), release_radius_m: float = 0.2) -> Path:
    """A one-robot scenario file with the given chicks, the robot heading for corner B."""
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"scenario": {
        "name": name, "seed": seed, "camera": CAMERA,
        "robots": [{"id": "poulbot1", "x_m": robot_xy[0], "y_m": robot_xy[1], "heading_rad": 0.785}],
        "chicks": {"classes": chick_classes, "release": {"x_m": release_xy[0], "y_m": release_xy[1],
                                                         "radius_m": release_radius_m}}}}))
    return path


@contextmanager
def closed_loop(folder: Path, scenario: str | Path, behavior_parameters: dict, real_time_factor: float = 2.0):
    """Start the four processes (logs in `folder`) and stop them all on exit. `behavior_parameters` go to the
    behaviour node as `-p name:=value` (the leadership test unless `experiment` says otherwise)."""
    from poulbot.sim.camera_model import CameraConfig
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(folder / "calibration.yaml", CameraConfig().geometry())
    sim_time = ["-p", "use_sim_time:=true"]
    parameters = {"experiment": "leadership_test", **behavior_parameters}
    commands = {
        "sim": ["poulbot", "run", "poulbot_sim", "mujoco_sim", "--ros-args", "-p", f"scenario:={scenario}", "-p",
                f"real_time_factor:={real_time_factor}"],
        "detector": ["poulbot", "run", "poulbot_vision", "detector", "--ros-args", "-p",
                     f"calibration_file:={calibration}", *sim_time],
        "tracker": ["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", "-p",
                    f"calibration_file:={calibration}", *sim_time],
        "behavior": ["poulbot", "run", "poulbot_behavior", "behavior", "--ros-args", *sim_time,
                     *[arg for name, value in parameters.items() for arg in ("-p", f"{name}:={value}")]],
    }
    with ExitStack() as stack:
        for name, command in commands.items():
            stack.enter_context(process(command, folder / f"{name}.log"))
        yield
