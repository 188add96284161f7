"""Score our tracker and its peers on the same sequence (sequences.py, real_clips.py) with the same metric
(scoring.py): every tracker sees the same detector output, frame by frame, and reports ids and positions per
frame. `standard_trackers` configures them alike from given settings (the simulator's tables);
`clip_trackers` configures them from a clip's own statistics and the number of animals only (real clips)."""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from poulbot.evaluation.peers import (
    AnimalSize,
    BlobNearestNeighbourTracker,
    FrameTracks,
    SklearnMixture,
    StandaloneBayesianMixture,
    trackpy_tracks,
)
from poulbot.evaluation.scoring import TrackingEvaluation, TrackingScore
from poulbot.evaluation.sequences import Sequence, TruthFrame
from poulbot.tracking.tracker import COASTING, CONFIRMED, ChickTracker, TrackerConfig

TrackerRun = Callable[[Sequence], list[FrameTracks]]

# The settings of each kind of sequence, for `standard_trackers` (ours and the mixture peer share the tracker,
# priors and filters; the two linkers share the gate and memory).
# Chicks: the tracker node's defaults (the paper's alpha and beta), with the simulated camera's position (the
# node reads it from its calibration file), so that a chick the robot hides is looked for in its shadow.
CHICK_SETTINGS = dict(config=dict(camera_position_m=(1.5, 1.5, 2.6)), mixture_options={}, filter_options={},
                      link_gate_m=0.1, memory_frames=5)
def chick_tracker_tracks(sequence: Sequence, config: TrackerConfig | None = None, mixture=None,
                         filters=None) -> list[FrameTracks]:
    """Our ChickTracker over the sequence; it reports its confirmed and coasting tracks (tentative ones are not
    yet chicks, lost ones are no longer)."""
    tracker = ChickTracker(config, mixture=mixture, filters=filters)
    out = []
    for frame in sequence.observations:
        tracks = [t for t in tracker.update(frame.time_s, frame.points, frame.weights, frame.blobs, frame.robots)
                  if t.status in (CONFIRMED, COASTING)]
        out.append((np.array([t.track_id for t in tracks], dtype=int),
                    np.array([t.position for t in tracks], dtype=float).reshape(-1, 2)))
    return out


OURS = "ours (VB-GMM + particle filters)"
STANDALONE_BGM = "scikit-learn BGM on its own, warm-started"
IN_TRACKER_BGM = "ours with scikit-learn's BGM inside"
NEAREST_NEIGHBOUR = "blobs + nearest-neighbour linking"
TRACKPY = "trackpy link on blobs"


def ours_config(animals: int | None = None, **options) -> tuple[TrackerConfig, bool]:
    """TrackerConfig(animals=N, **options) when TrackerConfig has an `animals` field (else without it), and
    whether it had one."""
    knows_animals = "animals" in {f.name for f in dataclasses.fields(TrackerConfig)}
    if knows_animals and animals is not None:
        options["animals"] = animals
    return TrackerConfig(**options), knows_animals


def clip_trackers(sequence: Sequence, animals: int, with_sklearn: bool = True,
                  size: AnimalSize | None = None) -> dict[str, TrackerRun]:
    """Ours with TrackerConfig(animals=N) and nothing else set, and the peers configured from the clip's own
    statistics (`AnimalSize`) and N: the linkers ignore blobs under a quarter of an animal's weight and link
    within one body length for 5 frames; the standalone mixture has N components and the animal's spread.
    (Ours with scikit-learn inside is left out: its priors would not follow the animal the tracker learns.)"""
    size = size or AnimalSize.from_sequence(sequence, animals)
    config, _ = ours_config(animals)
    min_pixels = 0.25 * size.weight_px
    gate_m = size.body_length_m

    def nearest_neighbour(s):
        linker = BlobNearestNeighbourTracker(gate_m=gate_m, memory_frames=5, min_pixels=min_pixels)
        return [linker.update(frame) for frame in s.observations]

    def standalone(s):
        peer = StandaloneBayesianMixture(animals, size)
        return [peer.update(frame) for frame in s.observations]

    chosen: dict[str, TrackerRun] = {OURS: lambda s: chick_tracker_tracks(s, config),
                                     NEAREST_NEIGHBOUR: nearest_neighbour,
                                     TRACKPY: lambda s: trackpy_tracks(s.observations, gate_m, 5, min_pixels)}
    if with_sklearn:
        chosen[STANDALONE_BGM] = standalone
    return chosen


def settings_trackers(settings: dict) -> dict[str, TrackerRun]:
    """`standard_trackers` from one of the settings above."""
    options = dict(settings)
    return standard_trackers(TrackerConfig(**options.pop("config")), **options)


def standard_trackers(config: TrackerConfig | None = None, mixture_options: dict | None = None,
                      filter_options: dict | None = None, link_gate_m: float = 0.1, memory_frames: int = 5,
                      min_blob_pixels: float = 0.0) -> dict[str, TrackerRun]:
    """Ours and the three peers, configured alike: the same priors (`mixture_options` for VBGMM, beside the
    animal's size from `config`) and particle filters (`filter_options` for ParticleFilterBank) for both
    mixtures, the same linking distance and memory for both blob linkers."""
    from poulbot.tracking.particle_filter import ParticleFilterBank
    from poulbot.tracking.vbgmm import VBGMM

    config = config or TrackerConfig()
    mixture_options, filter_options = dict(mixture_options or {}), dict(filter_options or {})

    def prior():
        return VBGMM(chick_sigma_m=config.chick_sigma_m, **mixture_options)

    def ours(sequence):
        return chick_tracker_tracks(sequence, config, prior(), ParticleFilterBank(**filter_options))

    def sklearn_seeded(sequence):
        return chick_tracker_tracks(sequence, config, SklearnMixture(prior()), ParticleFilterBank(**filter_options))

    def nearest_neighbour(sequence):
        linker = BlobNearestNeighbourTracker(gate_m=link_gate_m, memory_frames=memory_frames,
                                             min_pixels=min_blob_pixels)
        return [linker.update(frame) for frame in sequence.observations]

    def trackpy(sequence):
        return trackpy_tracks(sequence.observations, link_gate_m, memory_frames, min_blob_pixels)

    return {OURS: ours, NEAREST_NEIGHBOUR: nearest_neighbour, IN_TRACKER_BGM: sklearn_seeded, TRACKPY: trackpy}


def without_ignored(truth: TruthFrame, ids: np.ndarray, positions: np.ndarray, gate_m: float):
    """Drop the tracks inside an ignore region that are farther than the gate from every truth object."""
    if len(truth.ignore_radii) == 0 or len(ids) == 0:
        return ids, positions
    to_region = np.linalg.norm(positions[:, None, :] - truth.ignore_centres[None, :, :], axis=2)
    inside = np.any(to_region <= truth.ignore_radii[None, :], axis=1)
    if len(truth.ids):
        inside &= np.linalg.norm(positions[:, None, :] - truth.positions[None, :, :], axis=2).min(axis=1) > gate_m
    return ids[~inside], positions[~inside]


def visible_only(truth: TruthFrame, radius_m: float) -> TruthFrame:
    """The frame's truth without the objects the camera cannot see (behind a robot): those become ignore
    regions of `radius_m`, so a track that coasts near one is neither right nor wrong."""
    hidden = ~truth.visible
    if not hidden.any():
        return truth
    return TruthFrame(truth.ids[~hidden], truth.positions[~hidden], truth.visible[~hidden],
                      np.vstack([truth.ignore_centres, truth.positions[hidden]]),
                      np.concatenate([truth.ignore_radii, np.full(int(hidden.sum()), radius_m)]))


def score(sequence: Sequence, tracks: list[FrameTracks], visible: bool = False, ignore: bool = True) -> TrackingScore:
    """MOTA, IDF1 and switches over the sequence; `visible`: scored on the objects in view only (see
    `visible_only`, within three gates of a hidden object), identities still counted across the frames where
    objects were hidden; `ignore` False: plainly, every truth object and every track, the ignore regions left
    aside (a track where the reference says nothing is a false positive)."""
    return _evaluation(sequence, tracks, visible, ignore).score()


def _evaluation(sequence: Sequence, tracks: list[FrameTracks], visible: bool = False,
                ignore: bool = True) -> TrackingEvaluation:
    if len(tracks) != len(sequence.truth):
        raise ValueError(f"{len(tracks)} frames of tracks for {len(sequence.truth)} frames of truth")
    evaluation = TrackingEvaluation(gate_m=sequence.gate_m)
    for truth, (ids, positions) in zip(sequence.truth, tracks):
        if visible:
            truth = visible_only(truth, 3.0 * sequence.gate_m)
        ids, positions = np.asarray(ids), np.asarray(positions).reshape(-1, 2)
        if ignore:
            ids, positions = without_ignored(truth, ids, positions, sequence.gate_m)
        evaluation.add(truth.ids, truth.positions, ids, positions)
    return evaluation


SWITCH_CONTEXTS = ("hidden by a robot", "out of hiding", "beside a robot", "beside a mate", "elsewhere")


def switch_contexts(sequence: Sequence, tracks: list[FrameTracks], recent_s: float = 3.0, robot_m: float = 0.25,
                    mate_m: float = 0.08) -> dict[str, int]:
    """Where the identity switches happen (as `score` counts them), the first that applies to the animal that
    changes track: hidden by a robot at that frame; out of hiding for less than `recent_s`; within `robot_m`
    of a robot's centre; within `mate_m` of another animal; elsewhere. It says which part of a tracker to
    work on."""
    events = _evaluation(sequence, tracks).accumulator.mot_events
    counts = dict.fromkeys(SWITCH_CONTEXTS, 0)
    times = np.array([frame.time_s for frame in sequence.observations])
    last_hidden: dict[int, float] = {}
    switches = events[events.Type == "SWITCH"]
    by_frame: dict[int, list[int]] = {}
    for (frame, _), row in switches.iterrows():
        by_frame.setdefault(int(frame), []).append(int(row.OId))
    for frame, truth in enumerate(sequence.truth):
        for object_id in truth.ids[~truth.visible]:
            last_hidden[int(object_id)] = times[frame]
        for object_id in by_frame.get(frame, []):
            k = int(np.flatnonzero(truth.ids == object_id)[0])
            robots = sequence.observations[frame].robots
            to_robot = np.linalg.norm(robots - truth.positions[k], axis=1).min() if len(robots) else np.inf
            mates = np.delete(truth.positions, k, axis=0)
            to_mate = np.linalg.norm(mates - truth.positions[k], axis=1).min() if len(mates) else np.inf
            if not truth.visible[k]:
                context = "hidden by a robot"
            elif times[frame] - last_hidden.get(object_id, -np.inf) < recent_s:
                context = "out of hiding"
            elif to_robot < robot_m:
                context = "beside a robot"
            elif to_mate < mate_m:
                context = "beside a mate"
            else:
                context = "elsewhere"
            counts[context] += 1
    return counts


def pooled(runs: list[tuple[Sequence, list[FrameTracks]]]) -> tuple[Sequence, list[FrameTracks]]:
    """Several independent runs (sequence, tracks) as one sequence and its tracks, to score them together: the
    frames one after the other, each run's truth and track ids moved into a range of their own, so that no
    identity links two runs (MOTA, IDF1 and switches over all of them, as over one long run); the runs' clocks
    are shifted to follow each other a frame apart, so the duration is the runs' total."""
    if not runs:
        raise ValueError("no runs to pool")
    observations, truth, tracks = [], [], []
    span = 1 + max(max([int(f.ids.max()) for f in s.truth if len(f.ids)] + [int(np.max(i)) for i, _ in t if len(i)]
                       + [0]) for s, t in runs)
    time_offset = 0.0
    for run, (sequence, run_tracks) in enumerate(runs):
        if len(run_tracks) != len(sequence.truth):
            raise ValueError(f"run {run}: {len(run_tracks)} frames of tracks for {len(sequence.truth)} of truth")
        start = sequence.observations[0].time_s if sequence.observations else 0.0
        for frame in sequence.observations:
            observations.append(dataclasses.replace(frame, time_s=frame.time_s - start + time_offset))
        truth += [dataclasses.replace(frame, ids=frame.ids + run * span) for frame in sequence.truth]
        tracks += [(np.asarray(ids, dtype=int) + run * span, positions) for ids, positions in run_tracks]
        times = [frame.time_s for frame in sequence.observations]
        step = float(np.median(np.diff(times))) if len(times) > 1 else 0.0  # the next run starts a frame later
        time_offset = observations[-1].time_s + step if observations else time_offset
    gates = {s.gate_m for s, _ in runs}
    if len(gates) != 1:
        raise ValueError(f"runs scored with different gates {sorted(gates)} cannot be pooled")
    name = f"{runs[0][0].name}, {len(runs)} runs" if len(runs) > 1 else runs[0][0].name
    return Sequence(name, observations, truth, gates.pop()), tracks


def compare(sequence: Sequence, trackers: dict[str, TrackerRun]) -> dict[str, tuple[TrackingScore, TrackingScore]]:
    """Per tracker: (score on every object, score on the objects in view)."""
    out = {}
    for name, run in trackers.items():
        tracks = run(sequence)
        out[name] = (score(sequence, tracks), score(sequence, tracks, visible=True))
    return out


def switches_per_chick_per_10_min(result: TrackingScore, chicks: int, duration_s: float) -> float:
    return result.id_switches / max(chicks, 1) / max(duration_s, 1e-9) * 600.0


def format_table(title: str, results: dict[str, tuple[TrackingScore, TrackingScore]], chicks: int | None = None,
                 duration_s: float | None = None) -> str:
    lines = [title, f"  {'tracker':36s} {'MOTA':>7s} {'IDF1':>7s} {'ID sw':>6s} {'misses':>7s} {'false +':>8s}"
             f" | {'in view: MOTA':>13s} {'IDF1':>6s} {'ID sw':>6s}" + ("  sw/chick/10min" if chicks else "")]
    for name, (every, in_view) in results.items():
        line = (f"  {name:36s} {every.mota:7.3f} {every.idf1:7.3f} {every.id_switches:6d} {every.misses:7d} "
                f"{every.false_positives:8d} | {in_view.mota:13.3f} {in_view.idf1:6.3f} {in_view.id_switches:6d}")
        if chicks:
            line += f"  {switches_per_chick_per_10_min(every, chicks, duration_s or 0.0):14.2f}"
        lines.append(line)
    return "\n".join(lines)
