"""The offline re-tracker: run the tracker again over a recording's foreground and robot detections, applying
a list of manual corrections, and write the corrected tracks.

The recording is a bag (`poulbot bag record`) holding `vision/foreground` and `vision/robots` (any namespace
prefix); the corrections come from a YAML file, or from the bag's own `experiment/events` (the corrections
made live through `tracking/correct`), or both. Each correction applies from its time on, in the recording's
time (message header stamps), exactly as it would have live:

    corrections:
      - {action: swap, from_s: 1765550000.5, track_id: 3, other_track_id: 7}
      - {action: move, from_s: 1765550012.0, track_id: 2, x_m: 1.20, y_m: 0.85}
      - {action: delete, from_s: 1765550020.0, track_id: 9}

A track id in a correction is the id the re-tracker gives (the same as live when the tracker settings are).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from poulbot.tooling.stamps import stamp_to_s
from poulbot.tracking.tracker import LOST, ChickTracker, Correction, Track

ACTIONS = ("move", "swap", "delete")
TRACK_CORRECTION_EVENT = 8  # poulbot_msgs/ExperimentEvent TYPE_TRACK_CORRECTION
ROBOT_STATUS_OK = 0  # poulbot_msgs/RobotDetection STATUS_OK


class RetrackError(ValueError):
    pass


def foreground_arrays(message) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) points, (N,) weights and (B, 5) blobs (x, y, pixel count, major-axis sigma, angle) of a
    poulbot_msgs/Foreground: an rclpy message or one read from a bag (the same fields)."""
    points = np.column_stack([np.asarray(message.x_m, dtype=float), np.asarray(message.y_m, dtype=float)])
    weights = np.asarray(message.weight, dtype=float)
    blobs = []
    for blob in message.blobs:
        xx, xy, yy = blob.covariance_m2
        major = np.sqrt(max(0.5 * (xx + yy) + np.sqrt(max(0.25 * (xx - yy) ** 2 + xy * xy, 0.0)), 0.0))
        blobs.append((blob.x_m, blob.y_m, float(blob.pixel_count), major, blob.orientation_rad))
    return points, weights, np.array(blobs, dtype=float).reshape(-1, 5)


def robot_detection_positions(message) -> np.ndarray:
    """(M, 2) positions of the robots found in a poulbot_msgs/RobotDetectionArray."""
    if message is None:
        return np.zeros((0, 2))
    return np.array([(r.pose.pose.position.x, r.pose.pose.position.y) for r in message.robots
                     if r.status == ROBOT_STATUS_OK], dtype=float).reshape(-1, 2)


def stamp_s(header) -> float:
    return stamp_to_s(header.stamp)


def correction_from_mapping(entry: dict, where: str) -> Correction:
    """A Correction from a YAML entry or an event's key-values; a bad one is refused naming the field."""
    action = entry.get("action")
    if action not in ACTIONS:
        raise RetrackError(f"{where}: action {action!r} is not one of {', '.join(ACTIONS)}")
    try:
        from_s = float(entry["from_s"])
        track_id = int(entry["track_id"])
        other = int(entry.get("other_track_id", -1))
        position = (float(entry.get("x_m", "nan")), float(entry.get("y_m", "nan")))
    except KeyError as missing:
        raise RetrackError(f"{where}: no {missing.args[0]} (each correction needs action, from_s, track_id)") from None
    except (TypeError, ValueError) as error:
        raise RetrackError(f"{where}: {error}") from None
    if action == "swap" and other < 0:
        raise RetrackError(f"{where}: a swap needs other_track_id")
    if action == "move" and not np.all(np.isfinite(position)):
        raise RetrackError(f"{where}: a move needs x_m and y_m")
    return Correction(action, from_s, track_id, other, position)


def read_corrections(path: str | Path) -> list[Correction]:
    from poulbot.yaml_files import read_yaml

    document = read_yaml(path, RetrackError, "corrections") or {}
    entries = document.get("corrections") if isinstance(document, dict) else None
    if not isinstance(entries, list):
        raise RetrackError(f"{path}: expected a top-level 'corrections:' list (see `poulbot track --help`)")
    return [correction_from_mapping(entry if isinstance(entry, dict) else {}, f"{path}: corrections[{i}]")
            for i, entry in enumerate(entries)]


def correction_from_event(message) -> Correction | None:
    """The correction an ExperimentEvent records (the tracker node's TYPE_TRACK_CORRECTION), else None."""
    if message.type != TRACK_CORRECTION_EVENT:
        return None
    values = {pair.key: pair.value for pair in message.data}
    return correction_from_mapping(values, f"event '{message.description}'")


@dataclass
class RetrackedFrame:
    time_s: float
    frame_number: int
    tracks: list[Track]


@dataclass
class RetrackResult:
    frames: list[RetrackedFrame]
    applied: list[Correction]  # every correction given, in time order
    refused: list[tuple[Correction, str]]  # those that named a track that did not exist at their time
    skipped: list[tuple[int, str]] = field(default_factory=list)  # (frame number, why): unusable frames


def retrack(bag: str | Path, corrections: list[Correction] | None = None, use_recorded_corrections: bool = False,
            tracker: ChickTracker | None = None) -> RetrackResult:
    """Run `tracker` (a default ChickTracker when None) over the bag's foreground in time order, with the
    latest robot detections before each frame; apply the corrections at their times."""
    import copy

    from poulbot.bag.reading import connections_on, open_bag

    checked = open_bag(bag)  # a broken bag: a BagError saying what is wrong and what to do
    path = checked.path
    tracker = tracker if tracker is not None else ChickTracker()
    applied = list(corrections or [])
    with checked as reader:
        foreground = connections_on(reader.connections, "vision/foreground")
        if not foreground:
            raise RetrackError(f"{path}: no vision/foreground topic; it has "
                               f"{', '.join(sorted({c.topic for c in reader.connections}))}")
        robots = connections_on(reader.connections, "vision/robots")
        events = connections_on(reader.connections, "experiment/events") if use_recorded_corrections else []
        if use_recorded_corrections:
            for connection, _, raw in reader.messages(connections=events):
                found = correction_from_event(reader.deserialize(raw, connection.msgtype))
                if found is not None:
                    applied.append(found)
        applied.sort(key=lambda c: c.from_s)
        tracker.corrections.extend(applied)  # checked against the tracks when due
        frames, skipped = [], []
        latest_robots = None
        for connection, _, raw in reader.messages(connections=foreground + robots):
            message = reader.deserialize(raw, connection.msgtype)
            if connection in robots:
                latest_robots = message
                continue
            try:
                points, weights, blobs = foreground_arrays(message)
                tracks = tracker.update(stamp_s(message.header), points, weights, blobs,
                                        robot_detection_positions(latest_robots))
            except ValueError as error:  # TrackerInputError, or x_m and y_m of different lengths: the tracks stay
                skipped.append((int(message.frame_number), str(error)))
                continue
            frames.append(RetrackedFrame(stamp_s(message.header), int(message.frame_number),
                                         [copy.copy(t) for t in tracks if t.status != LOST]))
    return RetrackResult(frames, applied, list(tracker.refused_corrections), skipped)


def write_tracks_csv(frames: list[RetrackedFrame], path: str | Path) -> Path:
    """One row per track per frame: time_s, frame, track_id, status, x_m, y_m, vx_mps, vy_mps, confidence."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["time_s", "frame", "track_id", "status", "x_m", "y_m", "vx_mps", "vy_mps", "confidence"])
        for frame in frames:
            for t in frame.tracks:
                writer.writerow([f"{frame.time_s:.6f}", frame.frame_number, t.track_id, t.status,
                                 f"{t.position[0]:.5f}", f"{t.position[1]:.5f}", f"{t.velocity[0]:.5f}",
                                 f"{t.velocity[1]:.5f}", f"{t.confidence:.3f}"])
    return path
