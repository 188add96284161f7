"""Simulator -> detector -> tracker as separate processes: tracks arrive for every chick with identities that
stay stable, and a manual correction is accepted and recorded as an experiment event."""
from __future__ import annotations

import math

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def test_tracks_arrive_with_stable_identities(tmp_path):
    from poulbot_msgs.msg import ExperimentEvent, GroundTruthAgentArray, GroupState, TrackedChick, TrackedChickArray
    from poulbot_msgs.srv import CorrectTrack

    from poulbot.sim.camera_model import CameraConfig
    from poulbot.tooling.qos import event_qos, state_qos
    from poulbot.vision.camera_info_yaml import write_calibration

    calibration = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    commands = {
        "sim": "poulbot run poulbot_sim mujoco_sim --ros-args -p scenario:=individual_test -p chick_count:=4 "
               "-p real_time_factor:=1.0".split(),
        "detector": ["poulbot", "run", "poulbot_vision", "detector", "--ros-args",
                     "-p", f"calibration_file:={calibration}"],
        "tracker": ["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args",
                    "-p", f"calibration_file:={calibration}"],
    }
    stamp = lambda m: m.header.stamp.sec * 10**9 + m.header.stamp.nanosec  # noqa: E731
    tracks, truths, groups, events = {}, {}, [], []
    with process(commands["sim"], tmp_path / "sim.log"), process(commands["detector"], tmp_path / "detector.log"), \
            process(commands["tracker"], tmp_path / "tracker.log"), ros_node("tracking_observer") as ros:
        ros.node.create_subscription(TrackedChickArray, "tracking/chicks", lambda m: tracks.setdefault(stamp(m), m),
                                     state_qos(depth=50))
        ros.node.create_subscription(GroundTruthAgentArray, "sim/ground_truth",
                                     lambda m: truths.setdefault(stamp(m), m), state_qos(depth=100))
        ros.node.create_subscription(GroupState, "tracking/group", groups.append, state_qos(depth=50))
        ros.node.create_subscription(ExperimentEvent, "experiment/events", events.append, event_qos())

        def confirmed_frames():
            return sum(1 for m in tracks.values()
                       if sum(c.status == TrackedChick.STATUS_CONFIRMED for c in m.chicks) == 4)

        ros.spin_until(lambda: confirmed_frames() >= 40, 90.0, f"40 frames with 4 confirmed tracks (logs {tmp_path})")
        client = ros.node.create_client(CorrectTrack, "tracking/correct")
        ros.spin_until(client.service_is_ready, 10.0, "the correction service")
        last = tracks[max(tracks)]
        ids = sorted(c.id for c in last.chicks if c.status == TrackedChick.STATUS_CONFIRMED)
        future = client.call_async(CorrectTrack.Request(action=CorrectTrack.Request.ACTION_SWAP, track_id=ids[0],
                                                        other_track_id=ids[1]))
        ros.spin_until(future.done, 10.0, "the correction's answer")
        assert future.result().success, future.result().message
        ros.spin_until(lambda: any(e.type == ExperimentEvent.TYPE_TRACK_CORRECTION for e in events), 10.0,
                       "the correction event")
        bad = client.call_async(CorrectTrack.Request(action=CorrectTrack.Request.ACTION_DELETE, track_id=9999))
        ros.spin_until(bad.done, 10.0, "the refusal")
        assert not bad.result().success and "no track 9999" in bad.result().message

    # Identities: each true chick stays with one track id over the frames where all four are confirmed.
    owner = {}
    changes = 0
    errors = []
    for key in sorted(set(tracks) & set(truths)):
        confirmed = [c for c in tracks[key].chicks if c.status == TrackedChick.STATUS_CONFIRMED]
        if len(confirmed) != 4:
            continue
        chicks = [a for a in truths[key].agents if a.kind == a.KIND_CHICK]
        for agent in chicks:
            nearest = min(confirmed, key=lambda c: math.hypot(c.pose.pose.position.x - agent.x_m,
                                                              c.pose.pose.position.y - agent.y_m))
            position = nearest.pose.pose.position
            errors.append(math.hypot(position.x - agent.x_m, position.y - agent.y_m))
            if agent.id in owner and owner[agent.id] != nearest.id:
                changes += 1
            owner[agent.id] = nearest.id
    # On every chick within the scoring gate (5 cm) nearly always; a track may lag a chick that bolts from the
    # robot (0.45 m/s) by a little more for a frame or two, never by a body length.
    assert np.mean(np.array(errors) < 0.05) >= 0.99 and max(errors) < 0.1, sorted(errors)[-10:]
    assert changes <= 2  # the manual swap above changes two owners once; nothing else may
    assert len(set(owner.values())) == 4
    assert groups and groups[-1].count == 4 and np.isfinite(groups[-1].dispersion_m)
