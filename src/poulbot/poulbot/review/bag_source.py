"""A live recording to review: a bag's `tracking/chicks` (the identities the tracker gave live, with their image
positions u_px, v_px, metres and confidence) and `vision/robots`, over the video the camera node recorded with
its timestamps sidecar (`poulbot.vision.video_recorder`: run.avi + run.timestamps.csv). Each tracks message is
shown on the video frame of the same stamp; messages without one (a frame the recorder dropped) are left out
and counted.

Corrections are in the bag's time (header stamps, as `poulbot track BAG --corrections` reads them) and on the
live ids. One animal's body length comes from the tracks themselves (the disc of their median area_m2), or is
given. A move needs the camera's calibration (pixel -> metres); without one it is refused."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from poulbot.review.source import FrameReader, ReviewSource, ReviewSourceError
from poulbot.review.tracks import ARRAYS, TracksTable
from poulbot.tooling.stamps import stamp_to_ns, stamp_to_s

STATUS_NAMES = ("tentative", "confirmed", "coasting", "lost")  # poulbot_msgs/TrackedChick STATUS_*
ROBOT_STATUS_OK = 0
ROBOT_MAX_AGE_S = 0.5  # a robot detection older than this at a frame is not used there
COLUMNS = ("frame", "time_s", "id", "x_px", "y_px", "x_m", "y_m", "status", "confidence")


def is_bag(path: Path) -> bool:
    return path.suffix.lower() in (".mcap", ".db3") or (path.is_dir() and (path / "metadata.yaml").is_file())


def read_bag(bag: Path) -> tuple[list, list]:
    """(tracks messages, robot detections (stamp_s, (R, 2) metres)) of a bag, in recording order."""
    from poulbot.bag.reading import connections_on, open_bag

    checked = open_bag(bag)
    chicks_messages, robots = [], []
    with checked as reader:
        chicks = connections_on(reader.connections, "tracking/chicks")
        if not chicks:
            raise ReviewSourceError(f"{bag}: no tracking/chicks topic to review; it has "
                                    f"{', '.join(sorted({c.topic for c in reader.connections})) or 'no topic'}")
        detections = connections_on(reader.connections, "vision/robots")
        for connection, _, raw in reader.messages(connections=chicks + detections):
            message = reader.deserialize(raw, connection.msgtype)
            if connection in chicks:
                chicks_messages.append(message)
                continue
            seen = [(r.pose.pose.position.x, r.pose.pose.position.y) for r in message.robots
                    if r.status == ROBOT_STATUS_OK]
            robots.append((stamp_to_s(message.header.stamp), np.array(seen, dtype=float).reshape(-1, 2)))
    return chicks_messages, robots


def tracks_table(messages: list, video_stamps_ns: np.ndarray) -> tuple[TracksTable, int]:
    """The table of the tracks messages whose stamp is a video frame's (frame = its index), and how many were
    left out."""
    index_of = {int(s): k for k, s in enumerate(video_stamps_ns)}
    rows, left_out = [], 0
    for message in messages:
        stamp = message.header.stamp
        frame = index_of.get(stamp_to_ns(stamp))
        if frame is None:
            left_out += 1
            continue
        time_s = stamp_to_s(stamp)
        rows += [(frame, time_s, int(c.id), c.u_px, c.v_px, c.pose.pose.position.x, c.pose.pose.position.y,
                  STATUS_NAMES[min(int(c.status), 3)], float(c.confidence)) for c in message.chicks]
    columns: list[tuple] = list(zip(*rows)) if rows else [() for _ in COLUMNS]
    kinds = (int, float, int, float, float, float, float, str, float)
    arrays: dict[str, Any] = {name: np.array(values, dtype=kind)
                              for name, values, kind in zip(ARRAYS, columns, kinds)}  # ARRAYS: COLUMNS' fields
    return TracksTable(**arrays, columns=COLUMNS), left_out


def robots_by_frame(table: TracksTable, detections: list) -> dict[int, np.ndarray]:
    """Per frame of the table, the robots seen at most ROBOT_MAX_AGE_S before it."""
    if not detections:
        return {}
    times = np.array([t for t, _ in detections])
    found = {}
    for frame, time_s in table.frame_times().items():
        k = int(np.searchsorted(times, time_s, side="right")) - 1
        if k >= 0 and time_s - times[k] <= ROBOT_MAX_AGE_S and len(detections[k][1]):
            found[frame] = detections[k][1]
    return found


def body_length_from_areas(messages: list) -> float:
    areas = np.array([c.area_m2 for m in messages for c in m.chicks if c.area_m2 > 0])
    if not len(areas):
        raise ReviewSourceError("the tracks have no area (area_m2): give one animal's length with --body-length M")
    return float(2.0 * np.sqrt(np.median(areas) / np.pi))


def open_bag_recording(bag: str | Path, video: str | Path, output: str | Path, calibration: str | Path | None = None,
                       body_length: float | None = None) -> ReviewSource:
    from poulbot.vision.footage import open_footage
    from poulbot.vision.sidecar import SidecarError, read_sidecar, sidecar_path

    bag, video = Path(bag), Path(video)
    footage = open_footage(video)
    try:
        sidecar = read_sidecar(sidecar_path(video))
    except (OSError, SidecarError) as error:
        raise ReviewSourceError(f"{video}: no timestamps to match it to the bag ({error}): give the video the camera "
                                f"node recorded, beside its {sidecar_path(video).name}") from None
    messages, detections = read_bag(bag)
    table, left_out = tracks_table(messages, sidecar.stamp_ns[:footage.frame_count])
    if len(table) == 0:
        raise ReviewSourceError(f"{bag}: none of its {len(messages)} tracks messages has the stamp of a frame of "
                                f"{video}: give the video recorded with this bag")
    geometry = None
    heights = [c.pose.pose.position.z for m in messages for c in m.chicks]
    height = float(np.median(heights)) if heights else 0.0  # the tracked feature's height (pose z)
    if calibration is not None:
        from poulbot.vision.camera_info_yaml import read_calibration

        geometry, _ = read_calibration(calibration)
        if geometry is None:
            raise ReviewSourceError(f"{calibration}: no arena_to_camera pose: give the camera's calibration")
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    length = float(body_length) if body_length else body_length_from_areas(messages)
    source = ReviewSource(output, table, footage, FrameReader(footage), length, "m", geometry, height)
    source.robots = robots_by_frame(table, detections)
    source.left_out = left_out
    source.bag = bag
    return source
