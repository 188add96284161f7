"""The tracker node refuses frames it cannot use before they touch a track, counts them in /diagnostics, and
goes on: a frame with NaN points, one with more points than weights, one stamped an hour ahead, and one older
than the last, between good frames of two still chicks, leave the two tracks where they were."""
from __future__ import annotations

import numpy as np
import pytest

from test.helpers.ros_testing import process, ros_node

pytestmark = pytest.mark.graph


def chick_bins(centre_m, rng, count=40):
    """A chick's foreground: bins around its centre, a pixel count each."""
    return np.asarray(centre_m) + rng.normal(0.0, 0.012, (count, 2)), np.full(count, 6.0)


def test_bad_frames_are_refused_counted_and_the_tracks_go_on(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from poulbot_msgs.msg import Foreground, ForegroundBlob, TrackedChick, TrackedChickArray

    from poulbot.tooling.qos import sensor_qos, state_qos

    rng = np.random.default_rng(4)
    centres = ((1.0, 1.0), (2.0, 1.5))
    received, diagnostics = [], []
    with process(["poulbot", "run", "poulbot_tracking", "tracker"], tmp_path / "tracker.log"), \
            ros_node("tracker_refusal_peer") as ros:
        publisher = ros.node.create_publisher(Foreground, "vision/foreground", sensor_qos(depth=10))
        ros.node.create_subscription(TrackedChickArray, "tracking/chicks", received.append, state_qos(depth=100))
        ros.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, state_qos())
        ros.spin_until(lambda: publisher.get_subscription_count() > 0 and ros.node.count_publishers(
            "tracking/chicks") > 0, 30.0, f"the tracker (log {tmp_path / 'tracker.log'})")
        frame = [0]

        def send(points=None, weights=None, ahead_s=0.0, stamp_s=None):
            if points is None:
                parts = [chick_bins(c, rng) for c in centres]
                points, weights = np.vstack([p for p, _ in parts]), np.concatenate([w for _, w in parts])
            message = Foreground(frame_number=frame[0], feature_height_m=0.04, bin_size_m=0.01)
            now_ns = ros.node.get_clock().now().nanoseconds
            stamp_ns = int(stamp_s * 1e9) if stamp_s is not None else now_ns + int(ahead_s * 1e9)
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
            message.x_m = [float(v) for v in points[:, 0]]
            message.y_m = [float(v) for v in points[:, 1]]
            message.weight = [float(v) for v in weights]
            # Blobs: where new tracks are born (the detector's connected regions, one per chick here).
            message.blobs = [ForegroundBlob(x_m=float(x), y_m=float(y), pixel_count=240,
                                            covariance_m2=[1.5e-4, 0.0, 1.5e-4]) for x, y in centres]
            frame[0] += 1
            publisher.publish(message)
            return stamp_ns * 1e-9

        def confirmed(message):
            return sorted((c.id, round(c.pose.pose.position.x, 1), round(c.pose.pose.position.y, 1))
                          for c in message.chicks if c.status == TrackedChick.STATUS_CONFIRMED)

        def answer_to(frame_number):
            return ros.spin_until(lambda: next((m for m in received if m.frame_number == frame_number), None),
                                  10.0, f"the tracks of frame {frame_number}")

        # Discovery: good frames until the tracker's answers reach us, then eight more, each answered.
        for _ in range(100):
            send()
            try:
                ros.spin_until(lambda: received, 0.3, "an answer")
                break
            except TimeoutError:
                continue
        for _ in range(8):
            send()
            answer_to(frame[0] - 1)
        before = confirmed(received[-1])
        assert [(x, y) for _, x, y in before] == [(1.0, 1.0), (2.0, 1.5)], before

        bad_first = frame[0]
        nan_points = np.array([[np.nan, 1.0]] * 5)
        send(nan_points, np.ones(5))
        send(np.array([[1.0, 1.0]] * 5), np.ones(3))
        send(ahead_s=3600.0)
        last_good = send()
        answer_to(frame[0] - 1)
        send(stamp_s=last_good - 5.0)
        for _ in range(3):
            send()
        after = confirmed(answer_to(frame[0] - 1))
        assert after == before
        answered = {m.frame_number for m in received}
        refused = {bad_first, bad_first + 1, bad_first + 2, bad_first + 4}
        assert not answered & refused, "a refused frame was answered with tracks"

        def counted():
            counts = {kv.key: int(kv.value) for d in diagnostics for s in d.status if s.name.endswith("tracker: inputs")
                      for kv in s.values}
            return counts if sum(counts.values()) >= 4 else None

        counts = ros.spin_until(counted, 10.0, "the refusals in /diagnostics")
        assert counts == {"unusable foreground": 3, "foreground stamped in the future": 1}, counts
    log = (tmp_path / "tracker.log").read_text()
    assert "Traceback" not in log and "stamped 3599." in log and "values that are not finite" in log
