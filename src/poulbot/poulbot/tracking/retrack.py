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

The tracker is the live one: built from the configuration the live tracker recorded in the bag
(`tracking/config`: its parameters, calibration and seed), or from `--settings FILE` (a tracker params file, e.g.
the X_tracker_config.yaml a re-tracking writes beside its table X.csv). When the bag holds the live tracks
(`tracking/chicks`), the frames the live tracker answered are replayed (`--all-frames`: every one); the ids of a
correction are the live tracks' at its time, matched to the re-tracker's over the 2 s before it (Hungarian
assignment), and the table written carries the live ids, so that a correction lands on the chick it was made
for. One that cannot be placed (its live track has no re-tracked twin) is reported with its time and ids and
applied nowhere (exit code 1); one naming an id the live tracks never had, or a time outside them, is refused
before anything is written (exit code 2). Without live tracks, the ids are the re-tracker's own.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from poulbot.tooling.progress import Progress
from poulbot.tooling.stamps import stamp_to_s
from poulbot.tracking.id_matching import TrackTable, match_whole, match_window, relabelling, stamp_key
from poulbot.tracking.tracker import LOST, ChickTracker, Correction, Track
from poulbot.tracking.tracker_configuration import (
    CONFIG_FIELDS,
    CONFIG_TOPIC,
    TrackerConfiguration,
    configuration_from_yaml,
)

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
class Pending:
    """A correction waiting for its frame: due at `due_s`, or on the first frame after it (`after`: a live
    correction the tracker applied between two frames); `recorded`: from the bag's events (its ids are the raw
    live tracks'), else from a file (its ids are the live tracks' with the file's earlier corrections)."""
    correction: Correction
    due_s: float
    after: bool = False
    recorded: bool = False

    def due(self, time_s: float) -> bool:
        return time_s > self.due_s if self.after else time_s >= self.due_s

    def describe(self) -> str:
        c = self.correction
        ids = f"{c.track_id} <-> {c.other_track_id}" if c.action == "swap" else f"{c.track_id}"
        return f"{'recorded ' if self.recorded else ''}{c.action} {ids} at {c.from_s:.3f} s"


def recorded_pending(message) -> Pending | None:
    """The correction an ExperimentEvent records, due where the live tracker applied it."""
    correction = correction_from_event(message)
    if correction is None:
        return None
    applied = {pair.key: pair.value for pair in message.data}.get("applied_after_s")
    if applied is not None:
        return Pending(correction, float(applied), after=True, recorded=True)
    return Pending(correction, correction.from_s, recorded=True)


@dataclass
class RetrackedFrame:
    time_s: float
    frame_number: int
    tracks: list[Track]


@dataclass
class RetrackResult:
    frames: list[RetrackedFrame]
    applied: list[Correction]  # every correction given, in time order
    refused: list[tuple[Correction, str]]  # those that could not be placed, each with its time, ids and why
    skipped: list[tuple[int, str]] = field(default_factory=list)  # (frame number, why): unusable frames
    configuration_source: str = ""  # where the tracker's configuration came from
    not_answered: int = 0  # foreground frames the live tracker gave no tracks for (not replayed)
    relabelled: dict[int, int] = field(default_factory=dict)  # re-tracked id -> the live id written
    live_id_agreement: float | None = None  # fraction of the live chick-frames re-tracked under the same id
    configuration: TrackerConfiguration | None = None  # the tracker's (None: given as a ChickTracker, or defaults)


def retrack(bag: str | Path, corrections: list[Correction] | None = None, use_recorded_corrections: bool = False,
            tracker: ChickTracker | None = None, configuration: TrackerConfiguration | None = None,
            all_frames: bool = False, match_distance_m: float | None = None, window_s: float = 2.0,
            progress: Progress | None = None) -> RetrackResult:
    """Run the tracker over the bag's foreground in time order, with the robot detections of each frame's
    stamp, and apply the corrections at their times.

    The tracker is `tracker`, else one built from `configuration`, else from the bag's `tracking/config` (the
    live tracker's), else a default one (said in `configuration_source`). When the bag holds the live tracks
    (`tracking/chicks`), only the frames the live tracker answered are replayed (`all_frames`: every one), each
    correction's ids are matched to the re-tracker's over the `window_s` before it (Hungarian, within
    `match_distance_m`, default one body length as the tracker learnt it), and the table written carries the
    live ids (Hungarian over every frame). `progress` (a bar: tooling.progress) is told the number of foreground
    messages, then each one read."""
    from poulbot.bag.reading import open_bag

    checked = open_bag(bag)  # a broken bag: a BagError saying what is wrong and what to do
    with checked as reader:
        recording = _read_recording(reader, checked.path)
        if configuration is not None:
            recording.configuration, recording.configuration_source = configuration, "the settings given"
        replay = _Replay(recording, tracker, corrections or [], use_recorded_corrections, all_frames,
                         match_distance_m, window_s)
        replay.check_file_corrections()
        replay.run(reader, progress)
    return replay.result()


@dataclass
class _Recording:
    foreground: list
    configs: list
    robots: list[tuple[float, np.ndarray]]  # (stamp, positions), by stamp
    live: TrackTable | None
    recorded: list[Pending]
    configuration: TrackerConfiguration | None
    configuration_source: str


def _read_recording(reader, path: Path) -> _Recording:
    """Everything but the foreground: the configuration, the robots, the live tracks and the recorded events."""
    from poulbot.bag.reading import connections_on

    foreground = connections_on(reader.connections, "vision/foreground")
    if not foreground:
        raise RetrackError(f"{path}: no vision/foreground topic, so nothing to re-track; it has "
                           f"{', '.join(sorted({c.topic for c in reader.connections}))} (record vision/foreground)")
    configs = connections_on(reader.connections, CONFIG_TOPIC)
    robots_c = connections_on(reader.connections, "vision/robots")
    chicks_c = connections_on(reader.connections, "tracking/chicks")
    events_c = connections_on(reader.connections, "experiment/events")
    configuration, source, robots, recorded = None, "", [], []
    live = TrackTable() if chicks_c else None
    for connection, _, raw in reader.messages(connections=configs + robots_c + chicks_c + events_c):
        message = reader.deserialize(raw, connection.msgtype)
        if connection in configs and configuration is None:
            configuration = configuration_from_yaml(message.data, f"{path}: {connection.topic}")
            source = f"the live tracker's, recorded on {connection.topic}"
        elif connection in robots_c:
            robots.append((stamp_s(message.header), robot_detection_positions(message)))
        elif connection in chicks_c and live is not None:
            live.add(stamp_s(message.header), {int(c.id): np.array([c.pose.pose.position.x, c.pose.pose.position.y])
                                               for c in message.chicks})
        elif connection in events_c:
            found = recorded_pending(message)
            if found is not None:
                recorded.append(found)
    robots.sort(key=lambda pair: pair[0])
    if live is not None and not live.frames:  # the topic without a message: no live tracks to match
        live = None
    if configuration is None:
        source = f"the defaults: {path} has no {CONFIG_TOPIC} (give the live run's settings with --settings)"
    return _Recording(foreground, configs, robots, live, recorded, configuration, source)


class _Replay:
    """One re-tracking: the tracker, the corrections waiting for their frames, the tables being matched."""

    def __init__(self, recording: _Recording, tracker: ChickTracker | None, corrections: list[Correction],
                 use_recorded: bool, all_frames: bool, match_distance_m: float | None, window_s: float):
        self.recording = recording
        if tracker is None:
            tracker = recording.configuration.build_tracker() if recording.configuration else ChickTracker()
        self.tracker = tracker
        self.all_frames, self.match_distance_m, self.window_s = all_frames, match_distance_m, window_s
        self.live = recording.live
        self.target = self.live.copy() if self.live is not None else None  # live + the file's corrections
        recorded = recorded_or_undone(recording, use_recorded, self.target)
        self.pending = sorted([Pending(c, c.from_s) for c in corrections] + recorded,
                              key=lambda p: (p.due_s, p.after))
        self.applied = sorted([p.correction for p in self.pending], key=lambda c: c.from_s)
        self.table = TrackTable()
        self.frames: list[RetrackedFrame] = []
        self.refused: list[tuple[Correction, str]] = []
        self.placed: list[Pending] = []
        self.skipped: list[tuple[int, str]] = []
        self.not_answered = 0
        self.last_file_change_s = -np.inf
        self.stamps = np.array([t for t, _ in recording.robots])

    def check_file_corrections(self) -> None:
        """A file's correction naming a time outside the recording or an id the live tracks never had is
        refused before anything is re-tracked (RetrackError naming it)."""
        if self.live is None or not self.live.frames:
            return
        first_s, last_s = min(self.live.frames) * 1e-6, max(self.live.frames) * 1e-6
        known = self.live.ids()
        for p in (p for p in self.pending if not p.recorded):
            c = p.correction
            if not first_s - 1e-6 <= c.from_s <= last_s + 1e-6:
                raise RetrackError(f"correction {p.describe()}: the time is outside the recording's live tracks "
                                   f"({first_s:.3f} to {last_s:.3f} s)")
            for track_id in (c.track_id, c.other_track_id) if c.action == "swap" else (c.track_id,):
                if track_id not in known:
                    raise RetrackError(f"correction {p.describe()}: no track {track_id} in the recording's live "
                                       f"tracks (ids {sorted(known)})")

    def robots_at(self, time_s: float) -> np.ndarray:
        """The detections of this frame's stamp (the detector publishes them before the foreground), else the
        latest before it."""
        index = int(np.searchsorted(self.stamps, time_s + 1e-7, side="right")) - 1
        return self.recording.robots[index][1] if index >= 0 else np.zeros((0, 2))

    def run(self, reader, progress: Progress | None = None) -> None:
        import copy

        configs = self.recording.configs
        if progress is not None:
            progress.set_total(sum(int(getattr(c, "msgcount", 0) or 0) for c in self.recording.foreground))
        first_config = True
        replayed: dict[int, int] = {}  # per frame key, the copies replayed (as many as the live tracker answered)
        for connection, _, raw in reader.messages(connections=self.recording.foreground + configs):
            message = reader.deserialize(raw, connection.msgtype)
            if connection in configs:
                if not first_config:
                    retune(self.tracker, configuration_from_yaml(message.data, connection.topic))
                first_config = False
                continue
            if progress is not None:
                progress.update()
            time_s = stamp_s(message.header)
            key = stamp_key(time_s)
            if self.live is not None and not self.all_frames:
                if replayed.get(key, 0) >= self.live.answers.get(key, 0):  # the live tracker never took this copy
                    self.not_answered += 1
                    continue
                replayed[key] = replayed.get(key, 0) + 1
            self.place_due(time_s)
            try:
                points, weights, blobs = foreground_arrays(message)
                tracks = self.tracker.update(time_s, points, weights, blobs, self.robots_at(time_s))
            except ValueError as error:  # TrackerInputError, or x_m and y_m of different lengths: the tracks stay
                self.skipped.append((int(message.frame_number), str(error)))
                continue
            kept = [copy.copy(t) for t in tracks if t.status != LOST]
            self.frames.append(RetrackedFrame(time_s, int(message.frame_number), kept))
            self.table.add(time_s, {t.track_id: np.asarray(t.position, dtype=float) for t in kept})
        for p in self.pending:
            self.refused.append((p.correction, f"{p.describe()}: after the last frame re-tracked"))

    def match_distance(self) -> float:
        if self.match_distance_m is not None:
            return self.match_distance_m
        return self.tracker.length_m if self.tracker.length_m > 0 else self.tracker.config.animal_length_m

    def place_due(self, time_s: float) -> None:
        while self.pending and self.pending[0].due(time_s):
            self.place(self.pending.pop(0), time_s)

    def place(self, p: Pending, time_s: float) -> None:
        """Translate the correction's ids into the re-tracker's and apply it now (before this frame); one that
        cannot be placed is refused saying why, and nothing else is changed."""
        c = p.correction
        named = [c.track_id, c.other_track_id] if c.action == "swap" else [c.track_id]
        if self.tracker.time_s is None:
            self.refused.append((c, f"{p.describe()}: before the first frame re-tracked"))
            return
        ours = dict(zip(named, named))
        if self.live is not None and self.target is not None:
            reference = self.live if p.recorded else self.target
            start_s = max(time_s - self.window_s, self.last_file_change_s if p.recorded else -np.inf)
            distance = self.match_distance()
            matched = match_window(self.table, reference, start_s, time_s, distance)
            missing = [i for i in named if i not in matched]
            if missing:
                self.refused.append((c, f"{p.describe()}: live track {missing[0]} matches no re-tracked track in "
                                        f"the {time_s - start_s:.2f} s before (within {distance:.3g}); not applied"))
                return
            ours = {i: matched[i] for i in named}
        placed = Correction(c.action, self.tracker.time_s, ours[c.track_id], ours.get(c.other_track_id, -1),
                            c.position)
        try:
            self.tracker.correct(placed)
        except (KeyError, ValueError) as error:
            self.refused.append((c, f"{p.describe()}: {error.args[0] if error.args else error}"))
            return
        self.placed.append(p)
        if not p.recorded and self.target is not None:
            self.target.apply(c.action, c.from_s, c.track_id, c.other_track_id)
            self.last_file_change_s = time_s

    def result(self) -> RetrackResult:
        result = RetrackResult(self.frames, self.applied, self.refused, self.skipped,
                               self.recording.configuration_source, self.not_answered,
                               configuration=self.recording.configuration)
        if self.target is not None and self.frames:
            distance = self.match_distance()
            matched = match_whole(self.table, self.target, distance)
            result.relabelled = relabelling(self.table.ids(), matched, self.target.ids())
            for frame in self.frames:
                for track in frame.tracks:
                    track.track_id = result.relabelled[track.track_id]
            self.fix_late_swaps()
            result.live_id_agreement = id_agreement(self.frames, self.target, distance)
        return result

    def fix_late_swaps(self) -> None:
        """A live swap made for a time already past was applied by the tracker at once: the frames between its
        time and then still carry the exchanged ids, in the live tracks as in this replay; both are fixed (as
        `poulbot analyze` fixes the live tracks), on the live ids the table now carries."""
        for p in self.placed:
            c = p.correction
            if not (p.recorded and p.after and c.action == "swap" and c.from_s <= p.due_s):
                continue
            if self.target is not None:
                late = self.target.copy()
                late.apply("swap", c.from_s, c.track_id, c.other_track_id)
                late.apply("swap", p.due_s + 1e-6, c.track_id, c.other_track_id)
                self.target = late
            for frame in self.frames:
                if c.from_s <= frame.time_s <= p.due_s:
                    for track in frame.tracks:
                        if track.track_id in (c.track_id, c.other_track_id):
                            track.track_id = c.other_track_id if track.track_id == c.track_id else c.track_id


def recorded_or_undone(recording: _Recording, use_recorded: bool, target: TrackTable | None) -> list[Pending]:
    """The recorded corrections to apply, when asked; else the live swaps are undone in the table the output is
    matched to (this re-tracking does not make them)."""
    if use_recorded:
        return list(recording.recorded)
    for p in recording.recorded:
        if target is not None and p.correction.action == "swap":
            target.apply("swap", p.due_s + (1e-6 if p.after else 0.0), p.correction.track_id,
                         p.correction.other_track_id)
    return []


def retune(tracker: ChickTracker, configuration: TrackerConfiguration) -> None:
    """A live retune, as the node applies it: TrackerConfig's fields and the filters' alpha."""
    for name in CONFIG_FIELDS:
        if name in configuration.parameters:
            setattr(tracker.config, name, configuration.parameters[name])
    if "alpha_per_s" in configuration.parameters:
        tracker.filters.alpha_per_s = configuration.parameters["alpha_per_s"]
    tracker.retune()


def id_agreement(frames: list[RetrackedFrame], reference: TrackTable, max_distance_m: float) -> float | None:
    """The fraction of the reference's chick-frames (in the frames re-tracked) that the re-tracked table has
    under the same id, within `max_distance_m`."""
    same = total = 0
    for frame in frames:
        theirs = reference.frames.get(stamp_key(frame.time_s), {})
        ours = {t.track_id: np.asarray(t.position, dtype=float) for t in frame.tracks}
        total += len(theirs)
        same += sum(1 for i, xy in theirs.items() if i in ours and np.linalg.norm(ours[i] - xy) <= max_distance_m)
    return same / total if total else None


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
