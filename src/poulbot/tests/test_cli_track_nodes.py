"""The settings.yaml that `poulbot track VIDEO` writes starts the live detector and tracker nodes: each node is
created (in this process, in a private rclpy context) with the file as its --params-file, refuses nothing, and
takes every value of its section (a name it does not declare, or a value out of its range, would stop it)."""
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy", reason="needs ROS 2 (source env.sh)")
detector_node = pytest.importorskip("poulbot_vision.detector_node", reason="needs the built poulbot_vision")
tracker_node = pytest.importorskip("poulbot_tracking.tracker_node", reason="needs the built poulbot_tracking")

from poulbot.tooling.cli import main  # noqa: E402
from poulbot.tooling.ros_params import static_parameter_names  # noqa: E402
from test_footage import dots_frames, write_video  # noqa: E402


def node_values(node_class, params_file: Path) -> dict:
    """The parameter values of a node created with `params_file`, in a context of its own."""
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, args=["--ros-args", "--params-file", str(params_file)],
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = node_class(context=context)
        try:
            return dict(node.params.values)
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


@pytest.fixture(scope="module")
def settings_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("track")
    video = write_video(folder / "dots.avi", dots_frames(20), fps=10.0)
    with pytest.raises(SystemExit) as exit_:
        main(["track", str(video), "--animals", "3", "-o", str(folder / "out")])
    assert exit_.value.code == 0
    return folder / "out" / "settings.yaml"


@pytest.mark.parametrize("section, module, node_class", [
    ("detector", "poulbot_vision.detector_node", detector_node.DetectorNode),
    ("tracker", "poulbot_tracking.tracker_node", tracker_node.TrackerNode),
])
def test_the_settings_file_starts_the_live_node_with_every_value(settings_file, section, module, node_class):
    settings = yaml.safe_load(settings_file.read_text())[section]["ros__parameters"]
    declared = static_parameter_names(module)
    assert declared is not None
    undeclared = sorted(set(settings) - declared)
    assert not undeclared, f"the {section} node does not declare {undeclared}"
    values = node_values(node_class, settings_file)
    for name, value in settings.items():
        assert values[name] == (pytest.approx(value) if isinstance(value, float) else value), name
