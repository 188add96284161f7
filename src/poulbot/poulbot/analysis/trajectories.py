"""A recording as per-animal trajectories: every chick track and every robot on one time base, with the manual
corrections applied, and the experiment's events; read from a bag, from `poulbot track`'s CSV, or from this
module's own CSV / Parquet export (which it writes for R and pandas users).

    from poulbot.analysis.trajectories import load_recording
    trajectories = load_recording("trial_03")          # a bag folder, a .csv or a .parquet
    trajectories.write_csv("trial_03.csv")             # long table: time_s, agent, id, x_m, y_m, heading_rad, class

Bags: chicks from `tracking/chicks`, robots from `vision/robots` (status OK only), events from
`experiment/events`, any namespace prefix. Manual corrections: the tracker applies a correction live from the
moment it is made, so the recorded `tracking/chicks` is already corrected from the correction's event stamp on;
a correction dated in the past (`from_s` before the event) left the frames from `from_s` to the event
uncorrected. Those frames are corrected here from the recorded TYPE_TRACK_CORRECTION events: a swap exchanges
the two ids, a delete drops the track, a move sets the track's position in its first frame (the filter's later
estimates cannot be redone without re-tracking). A bag with `vision/foreground` but no `tracking/chicks` is
re-tracked (`poulbot.tracking.retrack`, with the recorded corrections), which is exact for every action but slow;
`retrack=True` forces that path. When the bag holds the simulator's `sim/ground_truth`, each track gets the class
of the simulated chick nearest to it in most frames (the truth a classifier is scored against).
"""
from __future__ import annotations

import csv
import json
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from poulbot.chicks import CLASS_CODES_BY_NAME, CLASS_NAMES
from poulbot.tooling.stamps import stamp_to_s

EVENT_KINDS = {0: "info", 1: "session_start", 2: "session_end", 3: "trial_start", 4: "trial_end",
               5: "behavior_change", 6: "threshold_crossed", 7: "operator_note", 8: "track_correction",
               9: "pause", 10: "resume", 11: "link_lost", 12: "link_restored", 13: "safety_stop", 14: "warning",
               15: "error", 16: "call"}  # poulbot_msgs/ExperimentEvent TYPE_*
ROBOT_MAX_AGE_S = 0.5   # a robot detection older than this at a chick frame is not used (robot unknown there)
TRUTH_MAX_GAP_S = 0.25  # a ground-truth sample farther than this in time from a frame does not label it
LONG_COLUMNS = ("time_s", "agent", "id", "x_m", "y_m", "heading_rad", "class")


class RecordingError(ValueError):
    """A recording that cannot be read; the message names the file and what is wrong with it."""


@dataclass
class RecordedEvent:
    time_s: float
    kind: str                  # EVENT_KINDS value
    description: str = ""
    data: dict[str, str] = field(default_factory=dict)


@dataclass
class Trajectories:
    """Chicks and robots sampled at the tracking frames. Positions are arena metres, NaN where not tracked."""

    time_s: np.ndarray                      # (T,) frame stamps, increasing
    chick_ids: list[str]                    # (N,)
    chick_xy: np.ndarray                    # (T, N, 2)
    robot_ids: list[str] = field(default_factory=list)            # (M,)
    robot_xy: np.ndarray | None = None      # (T, M, 2)
    robot_heading: np.ndarray | None = None  # (T, M) rad
    events: list[RecordedEvent] = field(default_factory=list)
    chick_classes: dict[str, int] = field(default_factory=dict)    # known classes (simulator's truth, labels)
    source: str = ""
    corrections_applied: int = 0

    def __post_init__(self) -> None:
        self.time_s = np.asarray(self.time_s, dtype=float)
        t, n = len(self.time_s), len(self.chick_ids)
        self.chick_xy = np.asarray(self.chick_xy, dtype=float).reshape(t, n, 2)
        m = len(self.robot_ids)
        self.robot_xy = (np.full((t, m, 2), np.nan) if self.robot_xy is None
                         else np.asarray(self.robot_xy, dtype=float).reshape(t, m, 2))
        self.robot_heading = (np.full((t, m), np.nan) if self.robot_heading is None
                              else np.asarray(self.robot_heading, dtype=float).reshape(t, m))
        if t > 1 and np.any(np.diff(self.time_s) <= 0):
            raise RecordingError(f"{self.source or 'trajectories'}: frame times must increase")

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if len(self.time_s) > 1 else 0.0

    def robot(self, index: int = 0) -> np.ndarray:
        """(T, 2) positions of one robot (NaN when unknown or when there is none)."""
        if not self.robot_ids:
            return np.full((len(self.time_s), 2), np.nan)
        assert self.robot_xy is not None  # filled in by __post_init__
        return self.robot_xy[:, index]

    def session_span(self) -> tuple[float, float] | None:
        """(start, end) of the recorded experiment session: from the first session_start event to the first
        session_end after it (or the end of the recording); None when no session was recorded."""
        starts = [e.time_s for e in self.events if e.kind == "session_start"]
        if not starts or not len(self.time_s):
            return None
        ends = [e.time_s for e in self.events if e.kind == "session_end" and e.time_s >= starts[0]]
        return starts[0], (ends[0] if ends else float(self.time_s[-1]))

    def between(self, start_s: float, end_s: float) -> "Trajectories":
        """The frames and events from `start_s` to `end_s` (inclusive)."""
        keep = (self.time_s >= start_s) & (self.time_s <= end_s)
        assert self.robot_xy is not None and self.robot_heading is not None  # filled in by __post_init__
        return Trajectories(self.time_s[keep], list(self.chick_ids), self.chick_xy[keep], list(self.robot_ids),
                            self.robot_xy[keep], self.robot_heading[keep],
                            [e for e in self.events if start_s <= e.time_s <= end_s], dict(self.chick_classes),
                            self.source, self.corrections_applied)

    def experiment_name(self) -> str:
        for event in self.events:
            if event.kind == "session_start" and event.data.get("experiment"):
                return event.data["experiment"]
        return ""

    # ------------------------------------------------------------------ export
    def long_table(self) -> dict[str, np.ndarray]:
        """One row per animal per frame where it is tracked: the columns of LONG_COLUMNS."""
        parts = []
        assert self.robot_xy is not None  # filled in by __post_init__
        for agent, ids, xy, heading in (("chick", self.chick_ids, self.chick_xy, None),
                                        ("robot", self.robot_ids, self.robot_xy, self.robot_heading)):
            if not ids:
                continue
            tracked = np.all(np.isfinite(xy), axis=2)                      # (T, K)
            frame, index = np.nonzero(tracked)
            classes = np.array([CLASS_NAMES.get(self.chick_classes.get(i, 0), "") if agent == "chick" else ""
                                for i in ids], dtype=object)
            parts.append({"time_s": self.time_s[frame], "agent": np.full(len(frame), agent, dtype=object),
                          "id": np.array(ids, dtype=object)[index], "x_m": xy[frame, index, 0],
                          "y_m": xy[frame, index, 1],
                          "heading_rad": heading[frame, index] if heading is not None else np.full(len(frame), np.nan),
                          "class": classes[index]})
        if not parts:
            return {c: np.empty(0) for c in LONG_COLUMNS}
        table = {c: np.concatenate([p[c] for p in parts]) for c in LONG_COLUMNS}
        order = np.lexsort((table["id"].astype(str), table["agent"].astype(str), table["time_s"]))
        return {c: v[order] for c, v in table.items()}

    def write_csv(self, path: str | Path) -> Path:
        """The long table as CSV, and the events beside it as NAME.events.csv (time_s, kind, description,
        data as JSON)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = self.long_table()
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(LONG_COLUMNS)
            for row in zip(*(table[c] for c in LONG_COLUMNS)):
                writer.writerow([f"{row[0]:.6f}", row[1], row[2], f"{row[3]:.5f}", f"{row[4]:.5f}",
                                 "" if not np.isfinite(row[5]) else f"{row[5]:.5f}", row[6]])
        with _events_path(path, ".csv").open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["time_s", "kind", "description", "data"])
            for e in self.events:
                writer.writerow([f"{e.time_s:.6f}", e.kind, e.description, json.dumps(e.data, sort_keys=True)])
        return path

    def write_parquet(self, path: str | Path) -> Path:
        """The long table as Parquet (pandas.read_parquet, R arrow::read_parquet), events as NAME.events.parquet."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = self.long_table()
        columns = {c: (table[c].astype(str) if table[c].dtype == object else table[c].astype(float))
                   for c in LONG_COLUMNS}
        pq.write_table(pa.table(columns), path)
        pq.write_table(pa.table({"time_s": [e.time_s for e in self.events], "kind": [e.kind for e in self.events],
                                 "description": [e.description for e in self.events],
                                 "data": [json.dumps(e.data, sort_keys=True) for e in self.events]},
                                schema=pa.schema([("time_s", pa.float64()), ("kind", pa.string()),
                                                  ("description", pa.string()), ("data", pa.string())])),
                       _events_path(path, ".parquet"))
        return path


def _events_path(path: Path, suffix: str) -> Path:
    return path.with_name(path.stem + ".events" + suffix)


# ---------------------------------------------------------------------- building from frames
def from_frames(times, frame_ids, frame_xy, robot_samples=None, events=(), chick_classes=None,
                source: str = "", corrections_applied: int = 0, recording_start_s: float | None = None) -> Trajectories:
    """Trajectories from per-frame track lists: `frame_ids[k]` (K,) ids and `frame_xy[k]` (K, 2) at `times[k]`;
    `robot_samples`: {robot_id: (times (S,), poses (S, 3))}, each robot taken at the latest sample not older than
    ROBOT_MAX_AGE_S at each frame. With `recording_start_s` (on the stamps' clock), the events before it are cut
    away (events_from)."""
    times = np.asarray(times, dtype=float)
    order = np.argsort(times, kind="stable")
    times = times[order]
    keep = np.concatenate([[True], np.diff(times) > 0])  # duplicated stamps: the first frame of each
    chosen = order[keep]
    times = times[keep]
    ids = sorted({str(i) for k in chosen for i in frame_ids[k]}, key=_natural_key)
    column = {i: c for c, i in enumerate(ids)}
    chick_xy = np.full((len(times), len(ids), 2), np.nan)
    for row, k in enumerate(chosen):
        if len(frame_ids[k]):
            cols = [column[str(i)] for i in frame_ids[k]]
            chick_xy[row, cols] = np.asarray(frame_xy[k], dtype=float).reshape(-1, 2)
    robot_ids = sorted(robot_samples or {}, key=_natural_key)
    robot_xy = np.full((len(times), len(robot_ids), 2), np.nan)
    robot_heading = np.full((len(times), len(robot_ids)), np.nan)
    for j, rid in enumerate(robot_ids):
        sample_t, poses = robot_samples[rid]
        sample_t, poses = np.asarray(sample_t, dtype=float), np.asarray(poses, dtype=float).reshape(-1, 3)
        if not len(sample_t):
            continue
        s = np.argsort(sample_t, kind="stable")
        sample_t, poses = sample_t[s], poses[s]
        latest = np.searchsorted(sample_t, times + 1e-6, side="right") - 1   # same-frame stamps match
        valid = (latest >= 0) & (times - sample_t[np.clip(latest, 0, None)] <= ROBOT_MAX_AGE_S)
        robot_xy[valid, j] = poses[latest[valid], :2]
        robot_heading[valid, j] = poses[latest[valid], 2]
    events = sorted(events, key=lambda e: e.time_s) if recording_start_s is None else \
        events_from(events, recording_start_s)
    return Trajectories(times, ids, chick_xy, robot_ids, robot_xy, robot_heading, events,
                        dict(chick_classes or {}), source, corrections_applied)


def events_from(events, start_s: float) -> list[RecordedEvent]:
    """The events from the recording's start on, in time order. A recorder started in the middle of an
    experiment gets the session's earlier events too (the events topic is transient local): the sessions,
    trials and corrections before its start are cut away; only the behaviour's state in force at the start
    (its last behavior_change before it) is kept, moved to the start, so that the first episode is known."""
    ordered = sorted(events, key=lambda e: e.time_s)
    kept = [e for e in ordered if e.time_s >= start_s]
    states = [e for e in ordered if e.time_s < start_s and e.kind == "behavior_change" and e.data.get("to")]
    return ([replace(states[-1], time_s=start_s)] if states else []) + kept


def _natural_key(text: str):
    return (0, int(text), "") if str(text).isdigit() else (1, 0, str(text))


def apply_correction_events(times: np.ndarray, frame_ids: list[np.ndarray], frame_xy: list[np.ndarray],
                            events: list[RecordedEvent]) -> int:
    """Correct, in place, the frames a live correction could not reach (from its `from_s` to its event stamp,
    see the module's docstring); deletes drop the track from `from_s` on. Returns how many corrections were
    used."""
    used = 0
    corrections = sorted((e for e in events if e.kind == "track_correction"), key=lambda e: e.time_s)
    for event in corrections:
        try:
            action, from_s = event.data["action"], float(event.data["from_s"])
            track, other = int(event.data["track_id"]), int(event.data.get("other_track_id", -1))
        except (KeyError, ValueError):
            continue  # not a correction this module understands: counted as not used
        late = (times >= from_s) & (times < event.time_s)
        if action == "swap":
            for k in np.flatnonzero(late):
                ids = frame_ids[k]
                a, b = ids == track, ids == other
                ids[a], ids[b] = other, track
        elif action == "delete":
            for k in np.flatnonzero(times >= from_s):
                keep = frame_ids[k] != track
                frame_ids[k], frame_xy[k] = frame_ids[k][keep], frame_xy[k][keep]
        elif action == "move":
            try:
                position = (float(event.data["x_m"]), float(event.data["y_m"]))
            except (KeyError, ValueError):
                continue
            for k in np.flatnonzero(late):
                hit = frame_ids[k] == track
                if np.any(hit):
                    frame_xy[k][hit] = position
                    break
        else:
            continue
        used += 1
    return used


# ---------------------------------------------------------------------- readers
def load_recording(path: str | Path, retrack: bool = False, progress: bool = False) -> Trajectories:
    """A bag folder, a CSV (this module's export or `poulbot track`'s) or a Parquet export; `progress`: a
    progress bar over a bag's messages (long recordings)."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file or folder")
    if path.is_dir():
        return load_bag(path, retrack=retrack, progress=progress)
    if path.suffix == ".csv":
        return load_csv(path)
    if path.suffix == ".parquet":
        return load_parquet(path)
    raise RecordingError(f"{path}: not a recording (expected a bag folder, a .csv or a .parquet)")


def _yaw(orientation) -> float:
    return float(2.0 * np.arctan2(orientation.z, orientation.w))


def _stamp(header) -> float:
    return stamp_to_s(header.stamp)


def _matching(connections, suffix: str):
    return [c for c in connections if c.topic == "/" + suffix or c.topic.endswith("/" + suffix)]


@dataclass
class _BagContents:
    """What load_bag gathers from a bag's messages, in the order read."""

    recording_start_s: float | None = None             # the bag's first receive time, on the stamps' clock
    times: list = field(default_factory=list)          # tracked frames: stamp, ids, (K, 2) positions
    frame_ids: list = field(default_factory=list)
    frame_xy: list = field(default_factory=list)
    events: list = field(default_factory=list)
    robots: dict = field(default_factory=dict)         # robot id -> (stamps, (x, y, yaw) poses)
    truth_t: list = field(default_factory=list)        # simulator's chicks: stamp, (K, 2) positions, classes
    truth_xy: list = field(default_factory=list)
    truth_class: list = field(default_factory=list)

    def add(self, what: str, message, received_ns: int, bag_start_ns: int) -> None:
        """One message of the topic `what` (chicks, robots, events or truth), received at `received_ns`. The first
        live message (not an event: those may be held over from before) maps the bag's start onto the stamps'
        clock: its stamp less the time from the bag's start to its reception."""
        if self.recording_start_s is None and what != "events":
            self.recording_start_s = _stamp(message.header) - (received_ns - bag_start_ns) / 1e9
        if what == "chicks":
            self.times.append(_stamp(message.header))
            self.frame_ids.append(np.array([c.id for c in message.chicks], dtype=np.int64))
            self.frame_xy.append(np.array([(c.pose.pose.position.x, c.pose.pose.position.y)
                                           for c in message.chicks], dtype=float).reshape(-1, 2))
        elif what == "robots":
            for r in message.robots:
                if r.status == 0:  # STATUS_OK: a partial detection has no pose
                    entry = self.robots.setdefault(r.robot_id, ([], []))
                    entry[0].append(_stamp(message.header))
                    entry[1].append((r.pose.pose.position.x, r.pose.pose.position.y,
                                     _yaw(r.pose.pose.orientation)))
        elif what == "events":
            self.events.append(RecordedEvent(_stamp(message.header), EVENT_KINDS.get(message.type, "info"),
                                             message.description, {kv.key: kv.value for kv in message.data}))
        else:
            chick_agents = [a for a in message.agents if a.kind == 0]
            self.truth_t.append(_stamp(message.header))
            self.truth_xy.append(np.array([(a.x_m, a.y_m) for a in chick_agents], dtype=float).reshape(-1, 2))
            self.truth_class.append(np.array([a.behavioral_class for a in chick_agents], dtype=int))


def load_bag(path: str | Path, retrack: bool = False, progress: bool = False) -> Trajectories:
    """A bag's trajectories: its recorded tracks with their correction events applied, or (`retrack`, or no
    tracks recorded) the tracker run again on its foreground; classes from the simulator's truth if recorded."""
    from poulbot.bag.writer import BagError

    path = Path(path)
    contents, use_tracks = _read_bag(path, retrack, progress)
    times, frame_ids, frame_xy = contents.times, contents.frame_ids, contents.frame_xy
    if use_tracks:
        used = apply_correction_events(np.asarray(times), frame_ids, frame_xy, contents.events)
    else:
        from poulbot.tracking.retrack import RetrackError
        from poulbot.tracking.retrack import retrack as run_retrack

        try:
            result = run_retrack(path, use_recorded_corrections=True)
        except (RetrackError, BagError) as error:
            raise RecordingError(f"{path}: {error}") from None
        times = [f.time_s for f in result.frames]
        frame_ids = [np.array([t.track_id for t in f.tracks], dtype=np.int64) for f in result.frames]
        frame_xy = [np.array([t.position for t in f.tracks], dtype=float).reshape(-1, 2) for f in result.frames]
        used = len(result.applied) - len(result.refused)
    if not times:
        raise RecordingError(f"{path}: no tracked frame in the bag")
    samples = {rid: (np.array(t), np.array(p)) for rid, (t, p) in contents.robots.items()}
    classes = _classes_from_truth(np.asarray(times), frame_ids, frame_xy, contents.truth_t, contents.truth_xy,
                                  contents.truth_class)
    start = contents.recording_start_s if contents.recording_start_s is not None else float(times[0])
    return from_frames(times, frame_ids, frame_xy, samples, contents.events, classes, str(path), used, start)


def _read_bag(path: Path, retrack: bool, progress: bool) -> tuple[_BagContents, bool]:
    """The bag's messages that load_bag uses, and whether to use its recorded tracks (else retrack); every
    failure to read it as a RecordingError saying what to do."""
    from tqdm import tqdm

    from poulbot.bag.reading import open_bag
    from poulbot.bag.writer import BagError

    try:
        checked = open_bag(path)  # a broken bag: a BagError saying what is wrong and what to do
    except BagError as error:
        raise RecordingError(str(error)) from None
    contents = _BagContents()
    try:
        with checked as reader:
            chosen, topic_of, use_tracks = _bag_topics(path, reader.connections, retrack)
            bar = tqdm(total=sum(c.msgcount for c in chosen), unit="msg", leave=False, disable=not progress,
                       desc=path.name[-24:])
            for connection, received_ns, raw in reader.messages(connections=chosen):
                bar.update(1)
                contents.add(topic_of[connection.id], reader.deserialize(raw, connection.msgtype), received_ns,
                             reader.start_time)
            bar.close()
    except RecordingError:
        raise
    except BagError as error:
        raise RecordingError(str(error)) from None
    except Exception as error:  # rosbags' and mcap's many errors for a damaged file all mean the same here
        raise RecordingError(f"{path}: cannot read the bag ({type(error).__name__}: {error}); if its recorder "
                             f"was killed, `poulbot bag reindex {path}` recovers what it wrote") from None
    return contents, use_tracks


def _bag_topics(path: Path, connections, retrack: bool) -> tuple[list, dict, bool]:
    """The connections to read, each one's topic kind by id, and whether the recorded tracks are used."""
    chicks = _matching(connections, "tracking/chicks")
    foreground = _matching(connections, "vision/foreground")
    wanted = {"chicks": chicks, "robots": _matching(connections, "vision/robots"),
              "events": _matching(connections, "experiment/events"),
              "truth": _matching(connections, "sim/ground_truth")}
    if not chicks and not foreground:
        raise RecordingError(f"{path}: neither tracking/chicks nor vision/foreground; the bag has "
                             f"{', '.join(sorted({c.topic for c in connections})) or 'no topic'}")
    use_tracks = bool(chicks) and not retrack
    if not use_tracks:
        wanted["chicks"] = []
    topic_of = {c.id: name for name, cs in wanted.items() for c in cs}
    return [c for cs in wanted.values() for c in cs], topic_of, use_tracks


def _classes_from_truth(times, frame_ids, frame_xy, truth_t, truth_xy, truth_class) -> dict[str, int]:
    """Each track's class: that of the simulated chick nearest to it, by majority over the frames."""
    if not truth_t:
        return {}
    truth_t = np.asarray(truth_t)
    order = np.argsort(truth_t)
    votes: dict[str, Counter] = {}
    nearest = np.searchsorted(truth_t[order], times)
    for k, t in enumerate(times):
        candidates = [order[j] for j in (nearest[k] - 1, nearest[k]) if 0 <= j < len(order)]
        if not candidates or not len(frame_ids[k]):
            continue
        best = min(candidates, key=lambda j: abs(truth_t[j] - t))
        if abs(truth_t[best] - t) > TRUTH_MAX_GAP_S or not len(truth_xy[best]):
            continue
        distance = np.linalg.norm(frame_xy[k][:, None, :] - truth_xy[best][None, :, :], axis=2)
        for track, cls in zip(frame_ids[k], truth_class[best][np.argmin(distance, axis=1)]):
            votes.setdefault(str(track), Counter())[int(cls)] += 1
    return {track: counter.most_common(1)[0][0] for track, counter in votes.items()}


def _read_table(path: Path):
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    try:
        if path.suffix == ".parquet":
            table = pq.read_table(path)
        else:
            table = pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(
            column_types={"id": pa.string(), "agent": pa.string(), "class": pa.string(), "track_id": pa.string()},
            strings_can_be_null=False))
        _ = table.column_names  # decoded here: a binary file fails now, not later
    except (pa.ArrowInvalid, pa.ArrowTypeError, OSError, UnicodeDecodeError) as error:
        raise RecordingError(f"{path}: not a readable table ({error})") from None
    return table


def load_csv(path: str | Path) -> Trajectories:
    """This module's CSV export (with its NAME.events.csv if present) or `poulbot track`'s tracks.csv."""
    path = Path(path)
    return _from_table(path, _read_table(path), _events_path(path, ".csv"))


def load_parquet(path: str | Path) -> Trajectories:
    path = Path(path)
    return _from_table(path, _read_table(path), _events_path(path, ".parquet"))


def _from_table(path: Path, table, events_path: Path) -> Trajectories:
    names = set(table.column_names)
    columns = {n: table.column(n).to_pylist() for n in table.column_names}
    if {"time_s", "track_id", "x_m", "y_m"} <= names:      # poulbot track's export: chicks only
        rows = [("chick", str(i), "") for i in columns["track_id"]]  # no class
        headings = [np.nan] * len(rows)
    elif set(LONG_COLUMNS[:5]) <= names:
        rows = list(zip(columns["agent"], (str(i) for i in columns["id"]),
                        columns.get("class", [""] * len(columns["id"]))))
        headings = columns.get("heading_rad", [np.nan] * len(rows))
    else:
        raise RecordingError(f"{path}: columns {', '.join(table.column_names)}: expected this analysis' export "
                             f"({', '.join(LONG_COLUMNS)}) or `poulbot track`'s "
                             f"(time_s, frame, track_id, x_m, y_m, ...)")
    try:
        t = np.asarray(columns["time_s"], dtype=float)
        xy = np.column_stack([np.asarray(columns["x_m"], dtype=float), np.asarray(columns["y_m"], dtype=float)])
        heading = np.array([np.nan if h is None else float(h) for h in headings], dtype=float)
    except (TypeError, ValueError) as error:
        raise RecordingError(f"{path}: a time or position is not a number ({error})") from None
    if not len(t):
        raise RecordingError(f"{path}: no rows")
    agents = np.array([r[0] for r in rows], dtype=object)
    ids = np.array([r[1] for r in rows], dtype=object)
    unknown = set(agents) - {"chick", "robot"}
    if unknown:
        raise RecordingError(f"{path}: agent {sorted(unknown)[0]!r}: expected chick or robot")
    chick = agents == "chick"
    frame_times, inverse = np.unique(t, return_inverse=True)  # a frame with only the robot is still a frame
    frame_ids: list[list[str]] = [[] for _ in frame_times]
    frame_xy: list[list[np.ndarray]] = [[] for _ in frame_times]
    for row, k in zip(np.flatnonzero(chick), inverse[chick]):
        frame_ids[k].append(ids[row])
        frame_xy[k].append(xy[row])
    robot_samples = {}
    for rid in sorted(set(ids[~chick])):
        rows_r = np.flatnonzero(~chick & (ids == rid))
        robot_samples[rid] = (t[rows_r], np.column_stack([xy[rows_r], heading[rows_r]]))
    classes = {ids[i]: CLASS_CODES_BY_NAME[c] for i, (_a, _id, c) in enumerate(rows)
               if chick[i] and c in CLASS_CODES_BY_NAME}
    events = _read_events(events_path) if events_path.exists() else []
    return from_frames(frame_times, [np.array(f, dtype=object) for f in frame_ids],
                       [np.array(f, dtype=float).reshape(-1, 2) for f in frame_xy], robot_samples, events, classes,
                       str(path))


def _read_events(path: Path) -> list[RecordedEvent]:
    table = _read_table(path)
    columns = {n: table.column(n).to_pylist() for n in table.column_names}
    try:
        return [RecordedEvent(float(t), str(k), str(d or ""), json.loads(data) if data else {})
                for t, k, d, data in zip(columns["time_s"], columns["kind"], columns["description"],
                                         columns["data"])]
    except (KeyError, ValueError) as error:
        raise RecordingError(f"{path}: not an events table ({error})") from None
