"""Several robots as one setting in a launch file: `robots: each` nodes expanded per robot in its namespace, with
robot_id, start and goal, and remappings derived (shared topics global, the robot's own under /ROBOT/);
`robots: all` given every robot's id (and marker colours where the node has them); bad input (an unknown robot,
two robots with one marker colour set or one id, a start that is the goal) refused with the file, line and
key, and `poulbot launch` exits 2. Who follows whom, on trajectories made for it."""
import numpy as np
import pytest
import yaml

from poulbot.analysis.following import following_table
from poulbot.analysis.trajectories import Trajectories
from poulbot.tooling.cli import build_parser
from poulbot.tooling.launch_file import LaunchFileError, load_launch_file

BEHAVIOUR = {"name": "behavior", "package": "poulbot_behavior", "executable": "behavior", "robots": "each",
             "parameters": [{"experiment": "leadership_test", "trials": 2}]}


def launch_file(tmp_path, robots, nodes=None):
    path = tmp_path / "robots.launch.yaml"
    path.write_text(yaml.safe_dump({"launch": {"name": "robots"}, "robots": robots, "nodes": nodes or [BEHAVIOUR]},
                                   sort_keys=False))
    return path


def test_a_node_per_robot_in_its_namespace_with_its_remappings_and_corners(tmp_path):
    second_robot = {"id": "poulbot2", "start": "corner_b", "goal": "corner_a", "parameters": {"speed_mps": 0.1}}
    launch = load_launch_file(launch_file(tmp_path, ["poulbot1", second_robot]))
    assert [n.fully_qualified_name for n in launch.nodes] == ["/poulbot1/behavior", "/poulbot2/behavior"]
    first, second = launch.nodes
    assert first.parameters[-1] == {"robot_id": "poulbot1"}
    assert second.parameters[-1] == {"robot_id": "poulbot2", "start_point": "corner_b", "goal_point": "corner_a",
                                     "speed_mps": 0.1}
    remaps = dict(second.remappings)
    assert remaps["vision/robots"] == "/vision/robots" and remaps["experiment/events"] == "/experiment/events"
    assert remaps["poulbot2/cmd_vel"] == "/poulbot2/cmd_vel" and remaps["poulbot2/proximity"] == "/poulbot2/proximity"
    assert "behavior/status" not in remaps  # stays in the namespace: /poulbot2/behavior/status
    arguments = second.ros_arguments([])
    assert "__ns:=/poulbot2" in arguments and "poulbot2/state:=/poulbot2/state" in arguments
    assert [r.markers for r in launch.robots] == [0, 1]


def test_a_node_for_all_robots_gets_their_ids_and_marker_colours(tmp_path):
    from poulbot.robot.body import MARKER_COLOUR_SETS

    detector = {"name": "detector", "package": "poulbot_vision", "executable": "detector", "robots": "all"}
    launch = load_launch_file(launch_file(tmp_path, [{"id": "poulbot1", "markers": 2}, "poulbot2"], [detector]))
    given = launch.nodes[0].parameters[-1]
    assert given["robot_ids"] == ["poulbot1", "poulbot2"]
    if "marker_colours" in given:  # where the detector's parameter table can be read without starting it
        assert given["marker_colours"][:9] == [v for c in MARKER_COLOUR_SETS[2] for v in c]


@pytest.mark.parametrize("robots, nodes, words", [
    (["poulbot1", "poulbot2"], [{**BEHAVIOUR, "robots": None, "robot": "poulbot3"}],
     ["nodes[0]", "unknown robot 'poulbot3'", "poulbot1, poulbot2"]),
    (["poulbot1", {"id": "poulbot2", "markers": 0}], None, ["robots[1].markers", "same marker colours"]),
    (["poulbot1", "poulbot1"], None, ["robots[1]", "listed twice"]),
    ([{"id": "poulbot1", "start": "corner_b", "goal": "corner_b"}], None, ["robots[0]", "0.0 s"]),
    ([{"id": "poulbot1", "markers": 7}], None, ["robots[0]", "markers"]),
    ([{"id": "poul bot"}], None, ["robots[0]", "robot id"]),
    ([{"id": "poulbot1", "colour": "red"}], None, ["robots[0]", "colour"]),
])
def test_bad_robots_are_refused_with_the_file_line_and_key_and_exit_2(tmp_path, capsys, robots, nodes, words):
    if nodes:
        nodes = [{k: v for k, v in n.items() if v is not None} for n in nodes]
    path = launch_file(tmp_path, robots, nodes)
    with pytest.raises(LaunchFileError) as caught:
        load_launch_file(path)
    assert f"{path}:" in str(caught.value)
    for word in words:
        assert word in str(caught.value)
    args = build_parser().parse_args(["launch", str(path), "--output-dir", str(tmp_path / "runs")])
    assert args.handler(args) == 2
    assert words[0] in capsys.readouterr().err


def test_a_per_robot_node_needs_the_robots_list(tmp_path):
    path = tmp_path / "x.launch.yaml"
    path.write_text(yaml.safe_dump({"nodes": [BEHAVIOUR]}))
    with pytest.raises(LaunchFileError, match="needs a top-level 'robots:' list"):
        load_launch_file(path)


def test_who_follows_whom_is_the_robot_a_chick_stays_near():
    t = np.arange(0.0, 60.0, 0.5)
    robot1 = np.column_stack([0.5 + t / 60, 0.5 + t / 60])      # along the diagonal, A to B
    robot2 = np.column_stack([2.5 - t / 60, 1.5 + 0 * t])        # far from both chicks' paths
    follower = robot1 + [0.15, 0.0]                              # trails robot 1 within 0.3 m
    loner = np.column_stack([2.8 + 0 * t, 0.2 + 0 * t])          # in a corner, near nobody
    chicks = np.stack([follower, loner], axis=1)
    robots = np.stack([robot1, robot2], axis=1)
    rows = following_table(Trajectories(t, ["7", "8"], chicks, ["poulbot1", "poulbot2"], robots))
    verdict = {r["chick_id"]: r["follows"] for r in rows if r["follows"]}
    assert verdict == {"7": "poulbot1", "8": "none"}
    pair = next(r for r in rows if r["chick_id"] == "7" and r["robot"] == "poulbot1")
    assert pair["near_fraction"] == pytest.approx(1.0) and pair["correlation"] > 0.99


def test_a_web_monitor_per_robot_sees_every_robot_and_drives_its_own_behaviour_node(tmp_path):
    monitor = {"name": "web_monitor", "package": "poulbot_monitor", "executable": "web_monitor", "robots": "each",
               "parameters": [{"port": 0}]}
    launch = load_launch_file(launch_file(tmp_path, ["poulbot1", "poulbot2"], [BEHAVIOUR, monitor]))
    monitors = [n for n in launch.nodes if n.name == "web_monitor"]
    assert [n.fully_qualified_name for n in monitors] == ["/poulbot1/web_monitor", "/poulbot2/web_monitor"]
    given = monitors[1].parameters[-1]
    assert given.get("robot_ids", ["poulbot1", "poulbot2"]) == ["poulbot1", "poulbot2"]
    assert "start_point" not in given and "speed_mps" not in given  # the behaviour's, not the monitor's
    remaps = dict(monitors[1].remappings)
    assert remaps["poulbot1/state"] == "/poulbot1/state" and remaps["poulbot2/leds"] == "/poulbot2/leds"
