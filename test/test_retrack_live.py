"""Re-tracking reproduces the live run: the tracker node tracks four chicks (two following the robot, two not)
from a peer's foreground over DDS, `poulbot bag record` records its input, its output and its configuration
(tracking/config), and an operator swaps two identities live through tracking/correct. Offline, `retrack` on the
bag gives the live ids on every chick-frame, and the swap lands on the two chicks it named (checked against the
peer's ground truth): an imprinted chick is never exchanged with a non-imprinted one. With a foreground message
dropped from the bag (the inputs differ), the ids are matched to the live tracks before the swap is placed, and
the same holds."""
from __future__ import annotations

import re

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph

FRAMES = 120
SWAP_AT_FRAME = 70
PERIOD_S = 0.1


def world(frames: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """(frames, 4, 2) chick positions and (frames, 2) robot positions: the robot drives a slow arc, chicks 0 and
    1 (imprinted) trail it, chicks 2 and 3 wander on their own side of the arena; all at least 0.15 m apart."""
    t = np.arange(frames) * PERIOD_S
    robot = np.column_stack([1.0 + 0.5 * np.cos(0.05 * t), 1.0 + 0.5 * np.sin(0.05 * t)])
    chicks = np.empty((frames, 4, 2))
    chicks[:, 0] = robot + [0.15, 0.0]
    chicks[:, 1] = robot + [0.0, 0.18]
    for k, centre in ((2, (2.2, 0.6)), (3, (2.2, 1.6))):
        steps = np.cumsum(rng.normal(0.0, 0.004, (frames, 2)), axis=0)
        chicks[:, k] = np.asarray(centre) + steps
    return chicks, robot


def foreground_message(chick_xy: np.ndarray, rng, stamp, frame: int):
    from poulbot_msgs.msg import Foreground, ForegroundBlob

    points = np.vstack([c + rng.normal(0.0, 0.01, (40, 2)) for c in chick_xy])
    message = Foreground(frame_number=frame, feature_height_m=0.04, bin_size_m=0.01)
    message.header.stamp, message.header.frame_id = stamp, "arena"
    message.x_m = [float(v) for v in points[:, 0]]
    message.y_m = [float(v) for v in points[:, 1]]
    message.weight = [6.0] * len(points)
    message.foreground_pixel_count = 6 * len(points)
    message.blobs = [ForegroundBlob(x_m=float(x), y_m=float(y), pixel_count=240,
                                    covariance_m2=[1.0e-4, 0.0, 1.0e-4]) for x, y in chick_xy]
    return message


def robots_message(robot_xy: np.ndarray, stamp, frame: int):
    from poulbot_msgs.msg import RobotDetection, RobotDetectionArray

    detection = RobotDetection(robot_id="poulbot1", status=RobotDetection.STATUS_OK)
    detection.pose.pose.position.x, detection.pose.pose.position.y = float(robot_xy[0]), float(robot_xy[1])
    message = RobotDetectionArray(frame_number=frame, robots=[detection])
    message.header.stamp, message.header.frame_id = stamp, "arena"
    return message


def chick_of(track_xy: np.ndarray, truth_xy: np.ndarray) -> int:
    return int(np.argmin(np.linalg.norm(truth_xy - track_xy, axis=1)))


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """The bag of a live run with one swap, the live tracks per frame {id: chick}, the truth by stamp, and the
    swap's two live ids."""
    from poulbot_msgs.msg import TrackedChick, TrackedChickArray
    from poulbot_msgs.srv import CorrectTrack

    from poulbot.tooling.qos import sensor_qos, state_qos
    from poulbot.tooling.stamps import stamp_to_s

    folder = tmp_path_factory.mktemp("live_run")
    rng = np.random.default_rng(7)
    chicks, robot = world(FRAMES, rng)
    bag = folder / "bag"
    topics = ["vision/foreground", "vision/robots", "tracking/chicks", "tracking/config", "experiment/events"]
    truth, live = {}, {}
    with process(["poulbot", "run", "poulbot_tracking", "tracker", "--ros-args", "-p", "animals:=4"],
                 folder / "tracker.log"), \
            process(["poulbot", "bag", "record", "-o", str(bag), *topics], folder / "record.log"), \
            ros_node("retrack_live_peer") as ros:
        fg_pub = ros.node.create_publisher(type(foreground_message(chicks[0], rng, None, 0)), "vision/foreground",
                                           sensor_qos(depth=10))
        robot_pub = ros.node.create_publisher(type(robots_message(robot[0], None, 0)), "vision/robots", sensor_qos())
        answers: list[TrackedChickArray] = []
        ros.node.create_subscription(TrackedChickArray, "tracking/chicks", answers.append, state_qos(depth=200))
        correct = ros.node.create_client(CorrectTrack, "tracking/correct")
        ros.spin_until(lambda: fg_pub.get_subscription_count() >= 2 and ros.node.count_publishers(
            "tracking/chicks") > 0 and bag.exists(), 60.0, f"the tracker and the recorder (logs in {folder})")
        ros.spin_until(lambda: ros.node.count_subscribers("tracking/chicks") >= 2, 30.0, "the recorder subscribing")
        swapped = None
        for frame in range(FRAMES):
            stamp = ros.node.get_clock().now().to_msg()
            truth[round(stamp_to_s(stamp) * 1e6)] = chicks[frame]
            detections, foreground = robots_message(robot[frame], stamp, frame), foreground_message(
                chicks[frame], rng, stamp, frame)
            answer = None
            for _ in range(10):  # best effort: a message sent as the tracker's reader is still matching is lost
                robot_pub.publish(detections)
                fg_pub.publish(foreground)
                try:
                    answer = ros.spin_until(lambda: next((m for m in answers if m.frame_number == frame), None),
                                            3.0, f"the tracker's answer to frame {frame}")
                    break
                except TimeoutError:
                    continue
            assert answer is not None, f"no answer to frame {frame} (logs in {folder})"
            if frame == SWAP_AT_FRAME:  # the operator swaps the tracks on chicks 0 (imprinted) and 2 (not)
                on = {chick_of(np.array([c.pose.pose.position.x, c.pose.pose.position.y]), chicks[frame]): c.id
                      for c in answer.chicks if c.status == TrackedChick.STATUS_CONFIRMED}
                swapped = (on[0], on[2])
                ros.spin_until(correct.service_is_ready, 20.0, "tracking/correct")
                future = correct.call_async(CorrectTrack.Request(action=CorrectTrack.Request.ACTION_SWAP,
                                                                 track_id=swapped[0], other_track_id=swapped[1]))
                response = ros.spin_until(lambda: future.result() if future.done() else None, 20.0, "the swap")
                assert response.success, response.message
        for message in answers:
            live[round(stamp_to_s(message.header.stamp) * 1e6)] = {
                c.id: np.array([c.pose.pose.position.x, c.pose.pose.position.y]) for c in message.chicks}

        def recorded(topic):
            counts = re.findall(rf"/{topic} (\d+) msgs", (folder / "record.log").read_text())
            return int(counts[-1]) if counts else 0

        ros.spin_until(lambda: recorded("tracking/chicks") >= FRAMES and recorded("experiment/events") >= 1, 30.0,
                       f"the recorder counting every frame (log {folder / 'record.log'})")
    return bag, live, truth, swapped


def owners(frames, truth) -> dict[int, dict[int, int]]:
    """Per frame key, {track id: the chick (truth index) it is on}."""
    return {round(f.time_s * 1e6): {t.track_id: chick_of(np.asarray(t.position), truth[round(f.time_s * 1e6)])
                                    for t in f.tracks} for f in frames}


def live_owners(live, truth) -> dict[int, dict[int, int]]:
    return {key: {i: chick_of(xy, truth[key]) for i, xy in tracks.items()} for key, tracks in live.items()}


def check_the_swap(ours: dict[int, dict[int, int]], swapped, truth_keys):
    """Before the swap's frame (the swap is from that frame on), the two ids sit on chicks 0 and 2; from it on,
    exchanged: the imprinted chick 0 and the non-imprinted chick 2 traded names, and the other imprinted chick
    (1) kept its own."""
    keys = sorted(truth_keys)
    before, at, after = ours[keys[SWAP_AT_FRAME - 1]], ours[keys[SWAP_AT_FRAME]], ours[keys[-1]]
    a, b = swapped
    assert (before[a], before[b]) == (0, 2)
    assert (at[a], at[b]) == (2, 0) and (after[a], after[b]) == (2, 0)
    others = [i for i in after if i not in swapped]
    assert sorted(after[i] for i in others) == [1, 3]


def test_retracking_the_bag_gives_the_live_ids_and_the_swap_lands_on_its_chicks(live_run):
    from poulbot.tracking.retrack import retrack

    bag, live, truth, swapped = live_run
    result = retrack(bag, use_recorded_corrections=True)
    assert result.configuration_source.startswith("the live tracker's")
    assert result.configuration.parameters["animals"] == 4
    assert not result.refused and len({round(f.time_s * 1e6) for f in result.frames}) == FRAMES
    ours, theirs = owners(result.frames, truth), live_owners(live, truth)
    same = sum(ours[k].get(i) == chick for k in theirs for i, chick in theirs[k].items())
    total = sum(len(v) for v in theirs.values())
    print(f"\nre-tracked {len(result.frames)} frames: {same} of {total} live chick-frames under the same id "
          f"({result.live_id_agreement:.4f}); live swap {swapped}")
    assert same / total >= 0.99 and result.live_id_agreement >= 0.99
    check_the_swap(ours, swapped, truth)


def test_the_per_chick_features_of_the_retracking_are_the_live_ones(live_run):
    from poulbot.analysis.features import recording_features
    from poulbot.analysis.trajectories import load_recording

    bag = live_run[0]
    live, again = (recording_features(load_recording(bag, retrack=flag)) for flag in (False, True))
    assert live.chick_id == again.chick_id and len(live.chick_id) == 4
    for name in ("d_m", "v_m", "delta_m_rad"):
        print(f"{name}: live {np.round(live.values[name], 4)}, re-tracked {np.round(again.values[name], 4)}")
        np.testing.assert_allclose(again.values[name], live.values[name], rtol=0, atol=1e-6)


def test_without_its_recorded_swap_the_retracking_keeps_the_chicks_named_as_before(live_run):
    from poulbot.tracking.retrack import retrack

    bag, live, truth, swapped = live_run
    result = retrack(bag)
    ours = owners(result.frames, truth)
    keys = sorted(truth)
    a, b = swapped
    assert (ours[keys[-1]][a], ours[keys[-1]][b]) == (0, 2)  # the live ids of before the swap, on their chicks


def drop_message(bag, out, topic: str, index: int):
    """A copy of `bag` without the `index`-th message on `topic`."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    with Reader(bag) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest,
                                                   offered_qos_profiles=c.ext.offered_qos_profiles)
                       for c in reader.connections}
        seen = 0
        for connection, stamp_ns, raw in reader.messages():
            if connection.topic.endswith(topic):
                seen += 1
                if seen == index + 1:
                    continue
            writer.write(connections[connection.id], stamp_ns, raw)


def test_with_a_message_dropped_the_ids_are_matched_before_the_swap_is_placed(live_run, tmp_path):
    from poulbot.tracking.retrack import retrack

    bag, live, truth, swapped = live_run
    dropped = tmp_path / "dropped"
    drop_message(bag, dropped, "vision/foreground", SWAP_AT_FRAME - 20)
    result = retrack(dropped, use_recorded_corrections=True)
    assert len({round(f.time_s * 1e6) for f in result.frames}) == FRAMES - 1 and not result.refused
    print(f"\none frame dropped: live-id agreement {result.live_id_agreement:.4f}, relabelled {result.relabelled}")
    assert result.live_id_agreement >= 0.99
    check_the_swap(owners(result.frames, truth), swapped, truth)
