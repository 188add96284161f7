"""Reviewing a live recording: a bag's tracking/chicks and vision/robots (written here with the project's bag
writer) over the video the camera node records with its timestamps sidecar: each tracks message lands on the
frame of its stamp (one without a frame is left out and counted), the moments include the crossing and the robot
coming near a chick, corrections are in the bag's time on the live ids, and the file is the one the re-tracker
reads; a bag without tracks or a video without its sidecar is refused naming the problem."""
from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from poulbot.bag.typestore import BagTypestore
from poulbot.bag.writer import SplitBagWriter
from poulbot.review.bag_source import open_bag_recording
from poulbot.review.session import ReviewSession
from poulbot.review.source import ReviewSourceError
from poulbot.tracking.retrack import read_corrections
from poulbot.vision.video_recorder import VideoRecorder

START_NS = 1_700_000_000_000_000_000
PERIOD_NS = 100_000_000
FRAMES = 40
PX_PER_M = 100.0
AREA_M2 = np.pi * 0.025 ** 2  # a 5 cm disc


def chick_positions(k: int) -> dict[int, tuple[float, float]]:
    """Chicks 4 and 7 cross at frame 20 (x = 1.0 m); chick 9 stays at (0.3, 1.2) m."""
    return {4: (0.6 + 0.02 * k, 0.5), 7: (1.4 - 0.02 * k, 0.51), 9: (0.3, 1.2)}


def robot_position(k: int) -> tuple[float, float]:
    """The robot comes past chick 9 at frame 30."""
    return (0.3 + 0.01 * (k - 30), 1.22)


def qos() -> list[Qos]:
    zero = QosTime(0, 0)
    return [Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, zero, zero,
                QosLiveliness.AUTOMATIC, zero, False)]


def write_bag(path: Path, extra_stamp_ns: int | None = None, with_chicks: bool = True) -> Path:
    store = BagTypestore()
    types = store.store.types
    for name in ("poulbot_msgs/msg/TrackedChickArray", "poulbot_msgs/msg/RobotDetectionArray"):
        store.ensure(name)
    t = {name.split("/")[-1]: types[name] for name in types}
    writer = SplitBagWriter(path, "mcap", typestore=store)
    chicks = writer.add_topic("/tracking/chicks", "poulbot_msgs/msg/TrackedChickArray", qos()) if with_chicks else None
    robots = writer.add_topic("/vision/robots", "poulbot_msgs/msg/RobotDetectionArray", qos())

    def pose(x, y):
        return t["PoseWithCovariance"](pose=t["Pose"](position=t["Point"](x=x, y=y, z=0.02),
                                                      orientation=t["Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
                                       covariance=np.zeros(36))

    def header(stamp_ns):
        return t["Header"](stamp=t["Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="arena")

    stamps = [START_NS + k * PERIOD_NS for k in range(FRAMES)] + ([extra_stamp_ns] if extra_stamp_ns else [])
    for k, stamp in enumerate(stamps):
        still = t["TwistWithCovariance"](twist=t["Twist"](linear=t["Vector3"](x=0.0, y=0.0, z=0.0),
                                                          angular=t["Vector3"](x=0.0, y=0.0, z=0.0)),
                                         covariance=np.zeros(36))
        tracked = [t["TrackedChick"](id=i, status=1, pose=pose(x, y), velocity=still, age_s=0.1 * k,
                                     time_since_seen_s=0.0, confidence=0.9, u_px=x * PX_PER_M, v_px=y * PX_PER_M,
                                     area_m2=AREA_M2, calling=False) for i, (x, y) in chick_positions(k).items()]
        message = t["TrackedChickArray"](header=header(stamp), frame_number=k, chicks=tracked)
        if chicks is not None:
            writer.write(chicks, stamp, bytes(store.store.serialize_cdr(message, message.__msgtype__)))
        x, y = robot_position(k)
        point = t["Point"](x=0.0, y=0.0, z=0.0)
        robot = t["RobotDetection"](robot_id="poulbot1", status=0, pose=pose(x, y), fit_residual_m=0.0,
                                    markers_seen=3, marker_visible=np.ones(3, dtype=bool),
                                    marker_positions=[point, point, point], u_px=x * PX_PER_M, v_px=y * PX_PER_M)
        detections = t["RobotDetectionArray"](header=header(stamp), frame_number=k, robots=[robot])
        writer.write(robots, stamp, bytes(store.store.serialize_cdr(detections, detections.__msgtype__)))
    writer.close()
    return path


def write_video(path: Path) -> Path:
    with VideoRecorder(path, codec="MJPG", fps=10.0) as recorder:
        for k in range(FRAMES):
            image = np.full((150, 200, 3), 60, np.uint8)
            for x, y in chick_positions(k).values():
                cv2.circle(image, (int(x * PX_PER_M), int(y * PX_PER_M)), 5, (220, 220, 220), -1)
            recorder.write(image, START_NS + k * PERIOD_NS)
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("live")
    # one tracks message between two frames: no frame has its stamp
    bag = write_bag(folder / "trial", extra_stamp_ns=START_NS + 5 * PERIOD_NS + PERIOD_NS // 2)
    return bag, write_video(folder / "trial.avi")


def test_the_live_tracks_are_shown_on_the_frames_of_their_stamps(recording, tmp_path):
    bag, video = recording
    source = open_bag_recording(bag, video, tmp_path / "review")
    assert source.left_out == 1 and source.footage.frame_count == FRAMES
    table = source.table
    assert table.ids() == [4, 7, 9] and sorted(set(table.frame)) == list(range(FRAMES))
    row = np.flatnonzero((table.frame == 12) & (table.track_id == 4))[0]
    assert table.time_s[row] == pytest.approx((START_NS + 12 * PERIOD_NS) / 1e9)
    assert (table.x_px[row], table.x_m[row], table.confidence[row]) == pytest.approx((84.0, 0.84, 0.9))
    assert source.body_length == pytest.approx(0.05)  # the disc of the tracks' area


def test_moments_include_the_crossing_and_the_robot_near_a_chick(recording, tmp_path):
    session = ReviewSession(open_bag_recording(*recording, tmp_path / "review"))
    moments = session.moments()
    assert [(m["ids"], m["frame"]) for m in moments if m["reason"] == "close"] == [([4, 7], 20)]
    assert [(m["ids"], m["frame"]) for m in moments if m["reason"] == "near robot"] == [([9], 30)]


def test_corrections_are_in_the_bags_time_on_the_live_ids(recording, tmp_path):
    session = ReviewSession(open_bag_recording(*recording, tmp_path / "review"))
    edit = session.add({"action": "swap", "frame": 20, "track_id": 4, "other_track_id": 7, "why": "crossing"})
    assert edit.from_s == pytest.approx((START_NS + 20 * PERIOD_NS) / 1e9)
    (swap,) = read_corrections(tmp_path / "review" / "corrections.yaml")
    assert (swap.action, swap.track_id, swap.other_track_id) == ("swap", 4, 7)
    assert swap.from_s == pytest.approx(edit.from_s, abs=1e-6)
    applied = session.apply()
    assert Path(applied["tracks_csv"]) == tmp_path / "review" / "tracks_corrected.csv"
    with pytest.raises(ValueError, match="needs the camera's calibration"):
        session.add({"action": "move", "frame": 5, "track_id": 9, "x_px": 10.0, "y_px": 10.0})


def test_what_cannot_be_reviewed_is_refused(recording, tmp_path):
    bag, video = recording
    lonely = tmp_path / "lonely.avi"
    lonely.write_bytes(video.read_bytes())
    with pytest.raises(ReviewSourceError, match="no timestamps to match it to the bag"):
        open_bag_recording(bag, lonely, tmp_path / "review")
    without = write_bag(tmp_path / "robots_only", with_chicks=False)
    with pytest.raises(ReviewSourceError, match="no tracking/chicks topic to review"):
        open_bag_recording(without, video, tmp_path / "review")


def test_the_cli_needs_the_video_of_a_bag(recording, capsys):
    from poulbot.tooling.cli import main

    bag, video = recording
    for arguments, message in (([bag], "is a bag: give the video the camera node recorded with it, --video FILE"),
                               ([bag.parent, "--video", video], "--video, --calibration and -o apply to a bag")):
        with pytest.raises(SystemExit) as exit_:
            main(["review", *map(str, arguments), "--no-browser"])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
