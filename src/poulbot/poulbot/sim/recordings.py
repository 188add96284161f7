"""Simulated recordings for the analysis, which reads them as it reads real ones: from the kinematic arena
(`poulbot.sim.kinematic_arena`, the chicks' population model) with the behaviour core (`poulbot.behavior.runner`)
driving the robot, as the behaviour node would, from the experiments in poulbot_behavior/config/experiments/:

- `individual_series(seed, count)`: the paper's individual test (VI-A), one chick at a time in the arena with the
  robot random-walking, showing its pattern and calling (individual_test.yaml); `count` chicks whose classes
  follow the population's fractions (each class at least once), each its own recording;
- `group_test(seed, ...)`: the group test (VI-B, leadership_test.yaml), robot and chicks released in corner A,
  with the behaviour's events (waiting, fetching, resting) recorded;
- `write_bag(trajectories, folder)`: such a recording as a bag with the graph's topics and message types
  (tracking/chicks, vision/robots, experiment/events, sim/ground_truth), as `poulbot bag record` would write it.

Perception is ideal (the simulator's truth as the tracks, as `ground_truth_perception` publishes it).
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from poulbot.analysis.trajectories import EVENT_KINDS, RecordedEvent, Trajectories
from poulbot.chicks import AVOIDING, CLASS_CODES, IMPRINTED, NON_IMPRINTED
from poulbot.sim.kinematic_arena import ChickPopulation, KinematicArena
from poulbot.tooling.stamps import seconds_to_ns, split_ns
from poulbot.tracking.group_stats import group_statistics

FORCED_CLASS = {IMPRINTED: (1.0, 0.0), NON_IMPRINTED: (0.0, 0.0), AVOIDING: (0.0, 1.0)}  # (imprinted, avoiding)
RUNNER_EVENT_KINDS = {"safety_clear": "info"}  # runner kinds without an ExperimentEvent type of their own


def experiments_folder() -> Path:
    """poulbot_behavior's experiment files: in the source tree, else in the installed share folder."""
    here = Path(__file__).resolve().parents[4] / "poulbot_behavior" / "config" / "experiments"
    if here.is_dir():
        return here
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        installed = Path(prefix) / "share" / "poulbot_behavior" / "config" / "experiments"
        if prefix and installed.is_dir():
            return installed
    raise FileNotFoundError("poulbot_behavior/config/experiments not found (source tree or AMENT_PREFIX_PATH)")


def _runner(name: str, seed: int, **values):
    from poulbot.behavior.experiment import Experiment
    from poulbot.behavior.runner import ExperimentRunner

    experiment = Experiment.load(experiments_folder() / f"{name}.yaml")
    runner = ExperimentRunner(experiment, {**experiment.parameters, **values}, seed=seed)
    runner.start()
    return runner


def apply_decision(arena: KinematicArena, decision, dt_s: float) -> None:
    """What the behaviour node does with the runner's decision, on the kinematic arena: the robot's speeds, its
    calling and its pattern's intensity; then the arena steps dt_s."""
    arena.robot.command(decision.linear_mps, decision.angular_radps)
    for call in decision.calls:
        arena.robot_calling = call.play
    if decision.leds is not None:
        arena.robot_pattern_intensity = decision.leds.intensity
    arena.step(dt_s)


def _run(arena: KinematicArena, runner, duration_s: float, dt_s: float, start_s: float):
    """Closed loop at dt_s: observation from the arena, the runner's decision applied. Returns times, chick
    positions, robot poses and the events (times in recording time, from start_s)."""
    from poulbot.behavior.types import Observation

    steps = int(round(duration_s / dt_s))
    times = start_s + dt_s * np.arange(steps + 1)
    chicks = np.empty((steps + 1, arena.chick_count, 2))
    poses = np.empty((steps + 1, 3))
    chicks[0], poses[0] = arena.positions_m, arena.robot.pose
    events = []
    for k in range(steps):
        stats = group_statistics(arena.positions_m, arena.robot.pose[None, :2])
        decision = runner.step(Observation(
            time_s=times[k], pose=arena.robot.pose.copy(), pose_age_s=0.0, tracking_age_s=0.0,
            group_count=stats.count, group_centre_m=stats.centre_m, group_dispersion_m=stats.dispersion_m,
            robot_group_distance_m=float(stats.robot_group_distance_m[0]), chick_positions_m=arena.positions_m.copy()),
            dt_s)
        events += [RecordedEvent(float(times[k]), RUNNER_EVENT_KINDS.get(e.kind, e.kind), e.description, dict(e.data))
                   for e in decision.events]
        apply_decision(arena, decision, dt_s)
        chicks[k + 1], poses[k + 1] = arena.positions_m, arena.robot.pose
        if not runner.running:
            times, chicks, poses = times[:k + 2], chicks[:k + 2], poses[:k + 2]
            break
    return times, chicks, poses, events


def individual_test(chick_class: int, seed: int, duration_s: float = 45.0, dt_s: float = 0.2,
                    population: ChickPopulation | None = None, name: str = "", **values) -> Trajectories:
    """One chick of the given class alone with the random-walking robot, for `duration_s` (`values` override
    the experiment's parameters)."""
    base = population or ChickPopulation()
    imprinted, avoiding = FORCED_CLASS[chick_class]
    from dataclasses import replace

    rng = np.random.default_rng([seed, 7])
    release = tuple(rng.uniform(0.6, 2.4, 2))
    arena = KinematicArena(chick_count=1, seed=seed, release_point_m=release,
                           population=replace(base, imprinted_fraction=imprinted, avoiding_fraction=avoiding))
    arena.robot.pose = np.array([*rng.uniform(0.6, 2.4, 2), rng.uniform(-np.pi, np.pi)])
    runner = _runner("individual_test", seed, **{**values, "experiment_duration_s": duration_s + 1.0})
    times, chicks, poses, events = _run(arena, runner, duration_s, dt_s, 0.0)
    chick_id = "1"
    return Trajectories(times, [chick_id], chicks, ["poulbot1"], poses[:, None, :2], poses[:, None, 2], events,
                        {chick_id: int(arena.classes[0])}, name or f"individual_seed{seed}_{chick_class}")


def series_classes(seed: int, count: int, population: ChickPopulation | None = None) -> np.ndarray:
    """`count` classes in the population's proportions (each class at least once), in a random order."""
    p = population or ChickPopulation()
    fractions = np.array([p.class_fractions[c] for c in CLASS_CODES])
    counts = np.maximum(np.round(fractions * count).astype(int), 1)
    while counts.sum() > count:
        counts[np.argmax(counts)] -= 1
    while counts.sum() < count:
        counts[np.argmax(fractions)] += 1
    return np.random.default_rng(seed).permutation(np.repeat(np.array(CLASS_CODES), counts))


def individual_series(seed: int, count: int = 20, duration_s: float = 45.0, dt_s: float = 0.2,
                      population: ChickPopulation | None = None) -> list[Trajectories]:
    """A series of `count` individual tests (each chick its own seed within the series)."""
    return [individual_test(int(c), seed * 1000 + i, duration_s, dt_s, population, f"series{seed}_chick{i:02d}")
            for i, c in enumerate(series_classes(seed, count, population))]


def group_test(seed: int = 1, chick_count: int = 8, imprinted_fraction: float = 1.0, duration_s: float = 200.0,
               dt_s: float = 0.1, name: str = "", **values) -> Trajectories:
    """Robot and chicks released in corner A, the leadership test's behaviour in charge (`values` override its
    parameters), until its trials are done or `duration_s`."""
    population = ChickPopulation(imprinted_fraction=imprinted_fraction, avoiding_fraction=0.0)
    arena = KinematicArena(chick_count=chick_count, seed=seed, population=population)
    arena.robot.pose = np.array([0.3, 0.3, np.pi / 4])
    runner = _runner("leadership_test", seed, **values)
    times, chicks, poses, events = _run(arena, runner, duration_s, dt_s, 0.0)
    ids = [str(i + 1) for i in range(chick_count)]
    return Trajectories(times, ids, chicks, ["poulbot1"], poses[:, None, :2], poses[:, None, 2], events,
                        {i: int(c) for i, c in zip(ids, arena.classes)}, name or f"group_seed{seed}")


# ---------------------------------------------------------------------- bags
EVENT_TYPES = {kind: code for code, kind in EVENT_KINDS.items()}  # poulbot_msgs/ExperimentEvent TYPE_*


TOPIC_TYPES = {"tracking/chicks": "poulbot_msgs/msg/TrackedChickArray",
               "vision/robots": "poulbot_msgs/msg/RobotDetectionArray",
               "experiment/events": "poulbot_msgs/msg/ExperimentEvent",
               "sim/ground_truth": "poulbot_msgs/msg/GroundTruthAgentArray"}


def write_bag(trajectories: Trajectories, folder: str | Path, stamp_offset_s: float = 1.7e9,
              with_truth: bool = True) -> Path:
    """The recording as a bag (MCAP) with the graph's message types; stamps = recording time + offset."""
    from poulbot.bag.typestore import BagTypestore
    from poulbot.bag.writer import SplitBagWriter

    store = BagTypestore()
    for msgtype in TOPIC_TYPES.values():
        store.ensure(msgtype)
    make = _RecordingMessages(store.store.types, trajectories, stamp_offset_s)
    writer = SplitBagWriter(folder, typestore=store)
    records = {topic: writer.add_topic("/" + topic, msgtype, []) for topic, msgtype in TOPIC_TYPES.items()
               if with_truth or topic != "sim/ground_truth"}

    def write(topic, ns, message):
        writer.write(records[topic], ns, store.store.serialize_cdr(message, TOPIC_TYPES[topic]))

    pending = sorted(trajectories.events, key=lambda e: e.time_s)
    try:
        for k, t in enumerate(trajectories.time_s):
            while pending and pending[0].time_s <= t:
                event = pending.pop(0)
                h, ns = make.header(event.time_s)
                write("experiment/events", ns, make.event(h, event))
            h, ns = make.header(t)
            tracked = np.flatnonzero(np.all(np.isfinite(trajectories.chick_xy[k]), axis=1))
            write("tracking/chicks", ns, make.chicks(h, k, t, tracked))
            write("vision/robots", ns, make.robots(h, k))
            if with_truth:
                write("sim/ground_truth", ns, make.truth(h, k, tracked))
    finally:
        writer.close()
    return Path(folder)


class _RecordingMessages:
    """The graph's messages for the frames of one recording, from a bag typestore's types `T`: ideal perception
    (every tracked chick seen, robots from their recorded poses)."""

    def __init__(self, T, trajectories: Trajectories, stamp_offset_s: float):
        self.T, self.trajectories, self.stamp_offset_s = T, trajectories, stamp_offset_s
        self.classes = [trajectories.chick_classes.get(i, 0) for i in trajectories.chick_ids]
        vector = T["geometry_msgs/msg/Vector3"]
        self.zero_twist = T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](linear=vector(x=0.0, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0)),
            covariance=np.zeros(36))

    def header(self, t: float):
        """The header stamped at recording time `t` plus the offset, and that stamp in nanoseconds."""
        T, ns = self.T, seconds_to_ns(t + self.stamp_offset_s)
        sec, nanosec = split_ns(ns)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec),
                                        frame_id="arena"), ns

    def pose(self, x, y, yaw=0.0):
        T = self.T
        return T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](
                                                 x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))),
            covariance=np.zeros(36))

    def event(self, h, event: RecordedEvent):
        T = self.T
        return T["poulbot_msgs/msg/ExperimentEvent"](
            header=h, type=EVENT_TYPES.get(event.kind, 0), source="/simulate_series", session_id="",
            experiment="", trial=0, robot_id="poulbot1", description=event.description,
            data=[T["diagnostic_msgs/msg/KeyValue"](key=str(a), value=str(b)) for a, b in event.data.items()])

    def chicks(self, h, k: int, t: float, tracked: np.ndarray):
        """Frame `k`'s tracks: the `tracked` chicks, confirmed, where they are."""
        T, tr = self.T, self.trajectories
        chicks = [T["poulbot_msgs/msg/TrackedChick"](
            id=int(tr.chick_ids[j]), status=1, pose=self.pose(*tr.chick_xy[k, j]),
            velocity=self.zero_twist, age_s=float(t), time_since_seen_s=0.0, confidence=1.0, u_px=float("nan"),
            v_px=float("nan"), area_m2=0.003, calling=False) for j in tracked]
        return T["poulbot_msgs/msg/TrackedChickArray"](header=h, frame_number=k, chicks=chicks)

    def robots(self, h, k: int):
        """Frame `k`'s robot detections: found where the pose is known, not found elsewhere."""
        T, tr = self.T, self.trajectories
        assert tr.robot_xy is not None and tr.robot_heading is not None  # Trajectories fills them in
        point = T["geometry_msgs/msg/Point"]
        robots = []
        for j, rid in enumerate(tr.robot_ids):
            x, y = tr.robot_xy[k, j]
            known = bool(np.isfinite(x) and np.isfinite(y))
            robots.append(T["poulbot_msgs/msg/RobotDetection"](
                robot_id=rid, status=0 if known else 2,
                pose=self.pose(x if known else 0.0, y if known else 0.0, float(np.nan_to_num(tr.robot_heading[k, j]))),
                fit_residual_m=0.0, markers_seen=3 if known else 0, marker_visible=np.array([known] * 3),
                marker_positions=[point(x=0.0, y=0.0, z=0.0)] * 3, u_px=0.0, v_px=0.0))
        return T["poulbot_msgs/msg/RobotDetectionArray"](header=h, frame_number=k, robots=robots)

    def truth(self, h, k: int, tracked: np.ndarray):
        """Frame `k`'s ground truth: the `tracked` chicks with their classes."""
        T, tr = self.T, self.trajectories
        agents = [T["poulbot_msgs/msg/GroundTruthAgent"](
            name=f"chick_{j:02d}", id=j, kind=0, behavioral_class=int(self.classes[j]),
            x_m=float(tr.chick_xy[k, j, 0]), y_m=float(tr.chick_xy[k, j, 1]),
            heading_rad=0.0, vx_mps=0.0, vy_mps=0.0, activity="", visible=True, calling=False)
            for j in tracked]
        return T["poulbot_msgs/msg/GroundTruthAgentArray"](header=h, step=k, agents=agents)

