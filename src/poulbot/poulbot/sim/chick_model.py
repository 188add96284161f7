"""Behavioural model of domestic chicks (Gallus gallus domesticus) a few days old, in the 3 x 3 m arena.

The three classes of the founding paper (Gribovskiy et al., "Towards mixed societies of chickens and robots",
IROS 2010, section VI; /work/shared/reference/): imprinted chicks follow the robot; non-imprinted chicks stay where
they were released, pay no attention to the robot and sometimes sleep; avoiding chicks run along the walls as if
keeping as far from the robot as they can. In a group every chick is also drawn to its mates, so that the robot's
leadership competes with the group's cohesion (ibid., VI-B).

`ChickModel.update` turns what the chicks perceive (their own positions and velocities, the robots' positions,
velocities, calls and imprinting-pattern intensity) into a *desired* velocity per chick; the simulator decides how
a body reaches it (a first-order lag in `kinematic_arena`, a controller on a MuJoCo body in `mujoco_arena`).
Everything is vectorised over chicks and robots; all randomness comes from one generator seeded at construction,
so the same seed and the same inputs give the same outputs.

How a chick's desired velocity is built (the sum of the terms below, capped at the chick's own top speed):
- class drive: imprinted: towards the most salient robot (nearest, weighted by its call and pattern), at a speed
  rising with the distance beyond the comfort distance, backing off when closer, matching the robot's velocity
  when near it; with no robot, explore around the centre of its nearby mates. Non-imprinted: walk to
  exploration targets drawn within the exploration radius of the release point, rest in between; step aside from
  a robot that comes closer than its comfort distance. Avoiding: a one-step look-ahead picks, among 16 headings
  and standing still, the one that keeps it farthest from every robot while staying in a lane along the walls;
  it runs faster the closer the robot (full speed inside its flight distance).
- cohesion: towards mates, weighted by proximity (a mate at `social_range_m` counts 1/e as much as one at 0 m),
  but not within the personal distance: chicks gather, they do not pile.
- repulsion: chick-chick inside `personal_distance_m` (about one body across), chick-robot within a bumper's
  reach, and soft walls (a push inwards near them, braking when heading for them, nothing outwards once
  touching): nobody walks through a mate, climbs on a robot or leaves the arena.
- small heading noise (Ornstein-Uhlenbeck), so that trajectories are not ruler-straight.
Sleep: a resting chick falls asleep at a per-class rate when undisturbed; a bout lasts a drawn time unless a
robot disturbs it. While asleep the desired velocity is zero.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple, Union

import numpy as np

from poulbot.arena import Arena
from poulbot.chicks import AVOIDING, CLASS_CODES, CLASS_NAMES, IMPRINTED, NON_IMPRINTED  # noqa: F401  (re-exported)
from poulbot.robot.body import ROBOT_RADIUS_M

ACTIVITIES = ("following", "exploring", "sleeping", "fleeing", "grouping", "resting")
_FOLLOWING, _EXPLORING, _SLEEPING, _FLEEING, _GROUPING, _RESTING = range(len(ACTIVITIES))


class PerClass(NamedTuple):
    """One value per behavioural class. A plain float in a `ChickPopulation` field means the same for all."""

    imprinted: float
    non_imprinted: float
    avoiding: float


ClassValue = Union[float, PerClass, tuple]


def _by_class(value: ClassValue) -> np.ndarray:
    """A (4,) array indexed by class code (index 0 unused) from a scalar or a 3-sequence."""
    if np.ndim(value) == 0:
        return np.full(4, value, dtype=float)
    values = np.asarray(value, dtype=float)
    if values.shape != (3,):
        raise ValueError(f"a per-class value needs 3 entries (imprinted, non-imprinted, avoiding), got {value!r}")
    return np.concatenate([[np.nan], values])


@dataclass
class ChickPopulation:
    """Distribution of the chicks' classes and individual parameters.

    Per-class fields hold the class means (imprinted, non-imprinted, avoiding); each `*_spread` field is the
    relative spread between individuals (the sigma of a log-normal factor of mean 1, clipped at 2 sigma), a float
    or a `PerClass`. Values are for chicks a few days old. Where a number is an estimate rather than a measurement
    it says so: tune it against tracked data (the paper's Fig. 7 plots the d_m / v_m clusters that the three
    classes should reproduce).
    """

    # --- Classes. The paper sorts chicks into the three classes but gives no proportions; these defaults
    # (a majority imprinted, a minority avoiding) are an estimate. Non-imprinted = the rest.
    imprinted_fraction: float = 0.6
    avoiding_fraction: float = 0.15

    # --- Population-wide constants.
    # Ceiling on any chick's speed (m/s). By Froude-number scaling (walk-run transition near Fr = v^2/(g h) ~ 0.5)
    # a hip height of ~5 cm gives ~0.5 m/s; chicks can run from hatching (Muir, Gosline & Steeves 1996,
    # J. Physiol. 493:589, "they can innately run as well as an adult") but do not sustain sprints in the arena.
    max_speed_mps: float = 0.5
    # Body radius (m): a chick of 35-50 g (hatch weight ~2/3 of a ~60 g egg) is about 8-10 cm long and
    # 5-6 cm across, so ~3 cm as a disc seen from the overhead camera.
    body_radius_m: float = 0.03
    # Robot body radius (m) as the chicks must respect it.
    robot_radius_m: float = ROBOT_RADIUS_M
    # Centre-to-centre distance (m) below which two chicks push apart: a little less than one body across
    # (6 cm): chicks of a settled group touch and huddle, which the tracker must cope with.
    personal_distance_m: float = 0.055
    # Proximity weighting of mates (m) in cohesion: chicks respond most to their near neighbours.
    social_range_m: float = 0.5
    # Fraction of the robot's velocity an imprinted chick near it adds to its own (smooth trailing, not a
    # stop-and-go chase). Estimate.
    follow_velocity_matching: float = 0.8
    # Heading noise (rad, stationary sigma of an Ornstein-Uhlenbeck angle with a 2 s correlation time): chicks
    # weave, they do not walk ruler-straight. Estimate.
    heading_noise_rad: float = 0.35

    # --- Per class: means, then individual spread.
    # Cruising speed (m/s) when heading somewhere. The paper's robot random-walks at 8 cm/s, "a speed comfortable
    # for chicks", so an imprinted chick cruises somewhat faster to catch up (12 cm/s); non-imprinted chicks
    # "mainly stay on the spot" (slow steps, 4 cm/s); avoiding chicks "run along the walls", 18 cm/s.
    # The last two are estimates.
    preferred_speed_mps: ClassValue = PerClass(0.12, 0.04, 0.18)
    preferred_speed_spread: ClassValue = 0.25
    # Individual top speed (m/s), clipped at max_speed_mps (and the cruising speed kept below top / 1.25): a
    # distressed imprinted chick catches up with the robot's 0.3 m/s maximum only just; a frightened one bolts
    # fastest; a non-imprinted one rarely hurries. Estimates.
    top_speed_mps: ClassValue = PerClass(0.35, 0.25, 0.45)
    top_speed_spread: ClassValue = 0.15
    # Distance to a robot's centre (m) that shapes the response to it. Imprinted: the following distance it
    # settles at, a few cm from the bumper (the closest ones touch it): imprinted chicks press close to the
    # imprinting object without climbing on it, and so get hidden behind it as the overhead camera sees it.
    # Non-imprinted: closer than this the robot makes it step aside. Avoiding: flight distance, inside which it
    # runs at full speed. Estimates (the paper reports the mean chick-robot distance d_m per class only
    # graphically).
    comfort_distance_m: ClassValue = PerClass(0.15, 0.25, 0.8)
    comfort_distance_spread: ClassValue = 0.15  # the closest followers stop at the bumper
    # Weight of the pull towards mates, as a fraction of the chick's cruising speed. Chicks isolated from their
    # companions give distress calls and seek them (social reinstatement); in groups even imprinted chicks are
    # held back by mates that do not follow (paper VI-B). Less than 1 for imprinted chicks, so the robot still
    # leads; weak for avoiders (fear outweighs reinstatement; cf. Jones 1983, Behav. Processes 8:309, on the
    # open-field compromise between rejoining mates and hiding). Estimates.
    cohesion_gain: ClassValue = PerClass(0.5, 0.3, 0.15)
    cohesion_gain_spread: ClassValue = 0.3
    # Preference for the lane along the walls (dimensionless; at 1, a metre out of the lane weighs as much as 3 m
    # closer to a robot in the avoiders' look-ahead, and a spring pulls them back into the lane). Thigmotaxis is a
    # classic open-field sign of fear in chicks (Jones 1977, Behav. Processes 2:163); only avoiders have it here.
    wall_affinity: ClassValue = PerClass(0.0, 0.0, 1.0)
    wall_affinity_spread: ClassValue = 0.2
    # Radius (m) of the disc in which exploration targets are drawn: around the release point for non-imprinted
    # chicks ("mainly staying on the spot where they were released"; 20 cm is about two body lengths), around
    # the centre of its nearby mates for an imprinted chick with no robot in the arena (the group explores
    # together). Avoiders: unused (they patrol the walls).
    exploration_radius_m: ClassValue = PerClass(0.3, 0.2, 0.0)
    exploration_radius_spread: ClassValue = 0.25
    # Mean time (s) between two exploration targets (exponential): short bouts of walking and pecking separated
    # by pauses. Estimate.
    exploration_interval_s: ClassValue = PerClass(8.0, 15.0, 20.0)
    exploration_interval_spread: ClassValue = 0.3
    # Rate (1/s) of falling asleep while resting and undisturbed. Chicks in their first week sleep a large part of
    # the day in many short episodes, often with one eye open (e.g. Mascetti & Vallortigara 2001, Curr. Biol.
    # 11:971; "Effects of sleep deprivation on sleep in 5- and 8-day post-hatching domestic chicks", Behaviour,
    # doi:10.1163/156853909X421296). The paper names sleeping as a trait of the non-imprinted class: an imprinted
    # chick follows its moving, calling "mother" (it may doze by it when it stops, rarely here; it wakes when the
    # robot moves off or calls: chicks imprinted on a robot give distress calls when separated from it, Jolly et al.
    # 2016, Bioinspir. Biomim. 11:016007, in quail), and an avoider stays vigilant while a robot is in the arena.
    # The rates are estimates.
    sleep_probability_per_s: ClassValue = PerClass(0.002, 0.01, 0.0)
    sleep_probability_spread: ClassValue = 0.5
    # Mean duration (s) of one sleep bout (each bout log-normal around the chick's mean with sigma 0.5): daytime
    # episodes last from seconds to a few minutes. Estimate.
    sleep_bout_s: ClassValue = PerClass(30.0, 45.0, 20.0)
    sleep_bout_spread: ClassValue = 0.5
    # Increase of the response to a robot while its speaker plays a call (relative; 0.8 = 1.8 x). Adding a sound
    # to a visual imprinting object strengthens approach and following (van Kampen & Bolhuis 1991, Behaviour
    # 117:303; the review "An evaluation of auditory learning in filial imprinting"), and the paper's robot calls
    # to be accepted. Imprinted chicks approach faster; avoiders flee faster (a louder, more conspicuous object);
    # non-imprinted ignore it ("not paying attention to the robot"). Estimates.
    call_boost: ClassValue = PerClass(0.8, 0.0, 0.3)
    # Increase of the response at full intensity of the LED imprinting pattern (scaled by the intensity 0..1):
    # the pattern module exists "to improve and control the efficiency of filial imprinting" (paper III-A).
    # Estimates, as are their spread.
    pattern_boost: ClassValue = PerClass(0.5, 0.0, 0.3)
    boost_spread: ClassValue = 0.3

    # --- Calibrated behaviour (the `lab` and `hard` presets, poulbot.sim.presets; issue 24): all off by default,
    # so that the default population stays the simulator it was. Drawn from a generator of their own, so that
    # turning them on leaves every other draw as it was.
    # Strength of each imprinted chick's attachment to the robot (a log-normal factor of mean 1 on its approach
    # drive, clipped at 2 sigma). Imprinting is graded, not all-or-none: the strength of following varies widely
    # between chicks exposed alike (Bateson 1966, Biol. Rev. 41:177; Bolhuis 1991, Biol. Rev. 66:303), so weakly
    # imprinted chicks sit between the paper's classes (its Fig. 7 clusters overlap). Spread 0 = all alike.
    imprinting_strength_spread: float = 0.0
    # Intermittent locomotion: a chick walks in bouts and stops between them (to peck, look about, preen), as
    # most small animals do (Kramer & McLaughlin 2001, Am. Zool. 41:137, "The behavioral ecology of intermittent
    # locomotion"); mean bout and pause durations (s, exponential). 0 = no pauses. Per class; estimates of
    # seconds-long bouts, the scale of the paper's "time intervals when their speed was above a threshold".
    move_bout_s: ClassValue = 0.0
    pause_s: ClassValue = 0.0
    # Isolation distress: a chick with no mate (nor, if imprinted, its robot) within `isolation_distance_m` is
    # distressed: chicks separated from companions call and run about seeking them (social reinstatement:
    # Suarez & Gallup 1983, Anim. Learn. Behav. 11:119; distress calls rise with isolation: Marx, Leppelt &
    # Ellendorff 2001, Appl. Anim. Behav. Sci. 75:61). A distressed chick does not pause, and walks faster by
    # this fraction (0 = no distress). Per class: avoiders' fear already sets their pace. Estimates.
    isolation_distance_m: float = 0.6
    distress_speed_gain: ClassValue = 0.0
    # Freezing on release: placed in a novel open field a young chick first freezes, then moves and calls (the
    # open-field test: Gallup & Suarez 1980, Anim. Behav. 28:368), over seconds to minutes. Mean of each chick's
    # (exponential) freezing time after the start (s); 0 = none. Estimates. Behind the paper's Fig. 8 remark
    # "after some initial time the group demonstrates a stable following behaviour".
    freeze_s: ClassValue = 0.0
    # Share (0..1) of the freezing time common to the whole group (the rest each chick's own): chicks of a group
    # tend to stay still and set off together. An ASSUMPTION (no measured value); 0 = independent chicks.
    freeze_synchrony: float = 0.0
    # Mean time (s) a sleeping chick takes to wake when a robot disturbs it (moves off, calls, comes close);
    # 0 = at once. Chicks of the first week sleep deeply in many short episodes and with both eyes shut part of
    # the time (Mascetti & Vallortigara 2001, above): some are left behind when the group moves. Estimates.
    wake_latency_s: ClassValue = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.imprinted_fraction <= 1.0 and 0.0 <= self.avoiding_fraction <= 1.0
                and self.imprinted_fraction + self.avoiding_fraction <= 1.0 + 1e-12):
            raise ValueError("imprinted_fraction and avoiding_fraction must be in [0, 1] and sum to at most 1")
        if not 0.0 <= self.freeze_synchrony <= 1.0:
            raise ValueError(f"freeze_synchrony must be in [0, 1], got {self.freeze_synchrony!r}")
        if self.max_speed_mps <= 0 or self.body_radius_m <= 0:
            raise ValueError("max_speed_mps and body_radius_m must be positive")
        for f in fields(self):
            if f.type == "ClassValue":
                values = _by_class(getattr(self, f.name))[1:]
                if np.any(values < 0) or not np.all(np.isfinite(values)):
                    raise ValueError(f"{f.name} must be finite and non-negative, got {getattr(self, f.name)!r}")

    @property
    def class_fractions(self) -> dict[int, float]:
        return {IMPRINTED: self.imprinted_fraction, AVOIDING: self.avoiding_fraction,
                NON_IMPRINTED: max(0.0, 1.0 - self.imprinted_fraction - self.avoiding_fraction)}


@dataclass
class RobotCues:
    """What the chicks perceive of the robots at this instant (M robots, M may be 0)."""

    positions_m: np.ndarray        # (M, 2) arena frame
    velocities_mps: np.ndarray     # (M, 2)
    calling: np.ndarray            # (M,) bool: the robot's speaker is playing a call now
    pattern_intensity: np.ndarray  # (M,) float 0..1: the imprinting LED pattern's intensity (0 = LEDs off)

    def __post_init__(self) -> None:
        self.positions_m = np.asarray(self.positions_m, dtype=float).reshape(-1, 2)
        m = len(self.positions_m)
        self.velocities_mps = np.asarray(self.velocities_mps, dtype=float).reshape(m, 2)
        self.calling = np.asarray(self.calling, dtype=bool).reshape(m)
        self.pattern_intensity = np.clip(np.asarray(self.pattern_intensity, dtype=float).reshape(m), 0.0, 1.0)

    @classmethod
    def none(cls) -> RobotCues:
        """No robot in the arena."""
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0))

    @classmethod
    def single(cls, position_m, velocity_mps=(0.0, 0.0), calling: bool = False,
               pattern_intensity: float = 0.0) -> RobotCues:
        return cls(np.reshape(position_m, (1, 2)), np.reshape(velocity_mps, (1, 2)), np.array([calling]),
                   np.array([pattern_intensity]))

    def __len__(self) -> int:
        return len(self.positions_m)


# Internal constants of the model's geometry (not individual traits).
_APPROACH_RAMP_M = 0.15     # an imprinted chick reaches cruising speed this far beyond its comfort distance
_DISTRESS_RAMP_M = 1.0      # ...and twice its cruising speed (x salience) this far beyond it: separation distress
_TARGET_REACHED_M = 0.03    # an exploration target closer than this is reached
_TARGET_SLOWDOWN_M = 0.1    # chicks slow down over the last 10 cm to a target
_WALL_LANE_M = 0.05         # avoiders run with their centre this far from the wall (a 2 cm gap to the body)
_ROBOT_CLEARANCE_M = 0.015  # a chick closer than this to a robot's body is pushed off (full speed at contact)
_STILL_MPS = 0.02           # a robot slower than this is "still"
_LOOKAHEAD_DIRECTIONS = 16  # avoiders' candidate headings (plus standing still)
_NOISE_TIME_S = 2.0         # correlation time of the heading noise
_SAFE_DISTANCES = 2.5       # avoiders care less about distance from a robot beyond this many flight distances
_FAR_MATE_WEIGHT = 0.1      # in cohesion a mate however far counts at least this much: the group as a whole calls
_WALL_BRAKING_PER_S = 2.0   # speed towards a wall <= this x the gap left (damping >= 0.7 for lags <= 0.25 s)
_CROWD_WEIGHT = 0.2         # look-ahead cost of a mate at the probed spot
_LANE_WEIGHT = 3.0          # look-ahead cost of a metre out of the wall lane, per unit of wall affinity
_LANE_SPRING_PER_S = 5.0    # avoiders' pull back into the lane, per metre off it and unit of wall affinity


def _unit(vectors: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(vectors, axis=-1)
    return vectors / np.maximum(norm, eps)[..., None], norm


def _cap(vectors: np.ndarray, limits: np.ndarray) -> np.ndarray:
    speed = np.linalg.norm(vectors, axis=-1)
    return vectors * np.minimum(1.0, limits / np.maximum(speed, 1e-12))[..., None]


class _Step(NamedTuple):
    """One update's inputs, shaped, with its random numbers."""

    dt: float
    pos: np.ndarray            # (N, 2) chick positions
    vel: np.ndarray            # (N, 2) chick velocities
    robots: RobotCues
    m: int                     # robots in the arena
    imp: np.ndarray            # (N,) bool, one mask per class
    non: np.ndarray
    avo: np.ndarray
    uniform: np.ndarray        # (N, 4) in [0, 1)
    normal: np.ndarray         # (N, 4) standard normal


class _Perception(NamedTuple):
    """What the chicks see of the robots in one update; with no robot, infinite distances and nothing else."""

    d_near: np.ndarray                       # (N,) distance to the nearest robot
    d_chosen: np.ndarray                     # (N,) distance to the robot it would follow
    direction: np.ndarray | None = None      # (N, M, 2) unit vectors chick -> robot
    distance: np.ndarray | None = None       # (N, M)
    dir_chosen: np.ndarray | None = None     # (N, 2) towards the robot it would follow
    s_chosen: np.ndarray | None = None       # (N,) that robot's salience
    v_chosen: np.ndarray | None = None       # (N, 2) its velocity
    still_chosen: np.ndarray | None = None   # (N,) bool: it stands still
    calling_chosen: np.ndarray | None = None  # (N,) bool: it calls
    s_near: np.ndarray | None = None         # (N,) the nearest robot's salience


class ChickModel:
    """The chicks' behaviour: `update` returns every chick's desired velocity and advances its internal states."""

    def __init__(self, count: int, population: ChickPopulation | None = None, arena: Arena | None = None,
                 seed: int = 0, release_m=(0.4, 0.4), release_radius_m: float = 0.15,
                 classes: np.ndarray | None = None):
        if count < 0:
            raise ValueError("count must be >= 0")
        self.count = n = int(count)
        self.population = p = population if population is not None else ChickPopulation()
        self.arena = arena if arena is not None else Arena()
        self.rng = np.random.default_rng(seed)
        self.release_m = np.asarray(release_m, dtype=float).reshape(2)
        self.release_radius_m = float(release_radius_m)

        drawn = self._draw_classes()
        if classes is None:
            self.classes = drawn
        else:
            given = np.asarray(classes)
            if given.shape != (n,) or not np.all(np.isin(given, CLASS_CODES)):
                raise ValueError(f"classes must be {n} codes among {CLASS_CODES}, got {classes!r}")
            self.classes = given.astype(int).copy()
        self.home_m = self._release_positions()

        c = self.classes

        def draw(mean: ClassValue, spread: ClassValue) -> np.ndarray:
            z = np.clip(self.rng.standard_normal(n), -2.0, 2.0)
            s = _by_class(spread)[c]
            return _by_class(mean)[c] * np.exp(s * z - 0.5 * s * s)

        # Per-chick parameters, (N,) each. Drawn in a fixed order: the same seed gives the same individuals.
        self.max_speed_mps = np.minimum(draw(p.top_speed_mps, p.top_speed_spread), p.max_speed_mps)
        self.preferred_speed_mps = np.minimum(draw(p.preferred_speed_mps, p.preferred_speed_spread),
                                              self.max_speed_mps / 1.25)
        self.comfort_distance_m = np.maximum(draw(p.comfort_distance_m, p.comfort_distance_spread),
                                             p.robot_radius_m + p.body_radius_m + 0.005)
        self.cohesion_gain = draw(p.cohesion_gain, p.cohesion_gain_spread)
        self.wall_affinity = draw(p.wall_affinity, p.wall_affinity_spread)
        self.exploration_radius_m = draw(p.exploration_radius_m, p.exploration_radius_spread)
        self.exploration_interval_s = np.maximum(draw(p.exploration_interval_s, p.exploration_interval_spread), 0.5)
        self.sleep_probability_per_s = draw(p.sleep_probability_per_s, p.sleep_probability_spread)
        self.sleep_bout_s = np.maximum(draw(p.sleep_bout_s, p.sleep_bout_spread), 1.0)
        self.call_boost = draw(p.call_boost, p.boost_spread)
        self.pattern_boost = draw(p.pattern_boost, p.boost_spread)
        self.handedness = np.where(self.rng.random(n) < 0.5, -1.0, 1.0)  # avoiders' way round the walls

        # Internal states.
        self.sleeping = np.zeros(n, dtype=bool)
        self.sleep_left_s = np.zeros(n)
        self.target_m = self.home_m.copy()
        self._target_reached = np.ones(n, dtype=bool)
        self.target_left_s = self.exploration_interval_s * self.rng.exponential(1.0, n)
        self.time_s = 0.0
        self._asleep_before = np.zeros(n, dtype=bool)
        self._resting = np.zeros(n, dtype=bool)
        self._heading_noise = self.rng.standard_normal(n) * p.heading_noise_rad
        self._drift = self.rng.standard_normal((n, 2))
        self._activity = np.array([0, _FOLLOWING, _EXPLORING, _FLEEING])[c]  # by class until the first update
        self._start_calibrated_behaviour(seed)

    def _start_calibrated_behaviour(self, seed) -> None:
        """Imprinting strength, walking bouts and pauses, distress (ChickPopulation's calibrated fields): their
        own generator, so that the draws above are the same whether they are on or off."""
        n, p, c = self.count, self.population, self.classes
        self._bout_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(24,)))
        s = p.imprinting_strength_spread
        self.imprinting_strength = np.exp(s * np.clip(self._bout_rng.standard_normal(n), -2.0, 2.0) - 0.5 * s * s)
        self.move_bout_s = _by_class(p.move_bout_s)[c] if n else np.zeros(0)
        self.pause_s = _by_class(p.pause_s)[c] if n else np.zeros(0)
        self.distress_speed_gain = _by_class(p.distress_speed_gain)[c] if n else np.zeros(0)
        share = self.pause_s / np.maximum(self.move_bout_s + self.pause_s, 1e-12)
        self.paused = self._bout_rng.random(n) < share
        self._bout_left_s = np.where(self.paused, self.pause_s, self.move_bout_s) * self._bout_rng.exponential(1.0, n)
        self.distressed = np.zeros(n, dtype=bool)
        shared = p.freeze_synchrony * self._bout_rng.exponential(1.0)
        self.freeze_until_s = ((_by_class(p.freeze_s)[c] if n else np.zeros(0))
                               * (shared + (1.0 - p.freeze_synchrony) * self._bout_rng.exponential(1.0, n)))
        self.wake_latency_s = _by_class(p.wake_latency_s)[c] if n else np.zeros(0)
        self._calibrated = bool(np.any(self.pause_s > 0) or np.any(self.distress_speed_gain > 0)
                                or np.any(self.freeze_until_s > 0))

    # ------------------------------------------------------------------ construction helpers
    def _draw_classes(self) -> np.ndarray:
        """Class counts within 1 of count x fraction (systematic sampling), in a random order."""
        n, fractions = self.count, self.population.class_fractions
        shares = np.array([fractions[k] for k in CLASS_CODES])
        cumulative = np.concatenate([[0.0], np.cumsum(shares / shares.sum())])
        edges = np.floor(cumulative * n + self.rng.random()).astype(int)
        edges[0], edges[-1] = 0, n  # whatever the float rounding
        counts = np.diff(np.clip(edges, 0, n))
        classes = np.repeat(np.array(CLASS_CODES), counts)
        return self.rng.permutation(classes).astype(int)

    def _release_positions(self) -> np.ndarray:
        """A sunflower (Vogel spiral) layout around the release point, randomly turned and jittered, spread wider
        than `release_radius_m` when needed to keep chicks a body across apart, and moved away from the walls as
        much as needed (as far as the arena allows) for the whole disc to fit inside."""
        n, p = self.count, self.population
        spacing = max(2.0 * p.body_radius_m, 0.05)
        radius = max(self.release_radius_m, 1.25 * spacing * np.sqrt(n / np.pi))
        k = np.arange(n) + 0.5
        angle = k * np.pi * (3.0 - np.sqrt(5.0)) + self.rng.uniform(0.0, 2.0 * np.pi)
        rho = radius * np.sqrt(k / max(n, 1))
        points = np.column_stack([rho * np.cos(angle), rho * np.sin(angle)])
        points += self.rng.uniform(-0.05, 0.05, (n, 2)) * spacing
        margin = p.body_radius_m + 0.02
        centre = np.clip(self.release_m, margin + radius, self.arena.size_m - margin - radius) \
            if self.arena.size_m > 2 * (margin + radius) else np.full(2, self.arena.size_m / 2)
        return self.arena.clip(centre + points[self.rng.permutation(n)], margin)

    def initial_positions(self) -> np.ndarray:
        """(N, 2) release positions, inside the arena, >= ~5 cm apart where the release point allows it."""
        return self.home_m.copy()

    # ------------------------------------------------------------------ the model
    def update(self, dt_s: float, positions_m: np.ndarray, velocities_mps: np.ndarray,
               robots: RobotCues) -> np.ndarray:
        """Desired velocity (N, 2) of every chick for the next dt_s; advances internal states (sleep bouts,
        exploration targets, heading noise)."""
        step = self._step_inputs(dt_s, positions_m, velocities_mps, robots)
        self._advance_noise(step)
        seen = self._perceive(step)
        self._update_sleep(step, seen)
        explorer, to_target, target_distance = self._update_targets(step)
        drive, moving, explore, urgency = self._class_drives(step, seen, explorer, to_target, target_distance)
        cohesion, repulsion = self._mates(step)
        if self._calibrated:  # (else the sum as it always was, to the last bit)
            active = self._update_bouts(step, seen, urgency)
            drive, cohesion = self._paced(drive, active), self._paced(cohesion, active)
            moving &= active
        if step.m:
            moving |= self._keep_off_robots(step, seen, repulsion)
        desired = self._desired(step, drive + cohesion + repulsion)
        self._record_activities(step, moving, urgency, cohesion, explore)
        self.time_s += step.dt
        return desired

    def _step_inputs(self, dt_s: float, positions_m, velocities_mps, robots: RobotCues | None) -> _Step:
        """The step's inputs checked and shaped, and its random numbers: a fixed count whatever the state, so
        that the streams are reproducible."""
        dt = float(dt_s)
        if not dt >= 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s!r}")
        n, c = self.count, self.classes
        pos = np.asarray(positions_m, dtype=float).reshape(n, 2)
        vel = np.asarray(velocities_mps, dtype=float).reshape(n, 2)
        if robots is None:
            robots = RobotCues.none()
        return _Step(dt, pos, vel, robots, len(robots.positions_m), c == IMPRINTED, c == NON_IMPRINTED,
                     c == AVOIDING, self.rng.random((n, 4)), self.rng.standard_normal((n, 4)))

    def _advance_noise(self, step: _Step) -> None:
        """Heading noise and drift: exact Ornstein-Uhlenbeck steps."""
        a = np.exp(-step.dt / _NOISE_TIME_S)
        b = np.sqrt(max(0.0, 1.0 - a * a))
        self._heading_noise = a * self._heading_noise + b * self.population.heading_noise_rad * step.normal[:, 0]
        self._drift = a * self._drift + b * step.normal[:, 1:3]

    def _perceive(self, step: _Step) -> _Perception:
        """Each chick's view of the robots: the nearest one, and the one it would follow (near and conspicuous:
        its call and pattern raise its salience)."""
        n, robots = self.count, step.robots
        if not step.m:
            return _Perception(np.full(n, np.inf), np.full(n, np.inf))
        offset = robots.positions_m[None, :, :] - step.pos[:, None, :]                # (N, M, 2) chick -> robot
        direction, distance = _unit(offset)
        # A chick exactly on a robot's centre still needs a way out: a fixed direction per chick.
        spread = 2.0 * np.pi * ((0.618034 * np.arange(n)) % 1.0)
        direction = np.where((distance > 1e-9)[..., None], direction,
                             np.stack([np.cos(spread), np.sin(spread)], axis=1)[:, None, :])
        salience = (1.0 + self.call_boost[:, None] * robots.calling[None, :]
                    + self.pattern_boost[:, None] * robots.pattern_intensity[None, :])  # (N, M)
        rows = np.arange(n)
        nearest = np.argmin(distance, axis=1)
        chosen = np.argmin(distance / salience, axis=1)
        v_chosen = robots.velocities_mps[chosen]
        return _Perception(distance[rows, nearest], distance[rows, chosen], direction, distance,
                           direction[rows, chosen], salience[rows, chosen], v_chosen,
                           np.linalg.norm(v_chosen, axis=1) < _STILL_MPS, robots.calling[chosen],
                           salience[rows, nearest])

    def _update_sleep(self, step: _Step, seen: _Perception) -> None:
        """Sleep bouts: wake the chicks whose bout is over or whom a robot disturbs, and put resting chicks to
        sleep at their rate where nothing disturbs them."""
        imp, non, avo, comfort = step.imp, step.non, step.avo, self.comfort_distance_m
        self.sleep_left_s -= step.dt
        new_sleepers = self.sleeping & ~self._asleep_before           # put to sleep from outside: give a bout
        bout = self.sleep_bout_s * np.exp(0.5 * np.clip(step.normal[:, 3], -2.0, 2.0) - 0.125)
        self.sleep_left_s[new_sleepers] = bout[new_sleepers]
        woken = self.sleeping & (self.sleep_left_s <= 0.0)
        if step.m:
            assert seen.still_chosen is not None and seen.calling_chosen is not None  # robots seen: all set
            disturbed = ((non & (seen.d_near < comfort))
                         | (imp & ((seen.d_chosen > 2.0 * comfort) | ~seen.still_chosen | seen.calling_chosen)) | avo)
            woken |= self.sleeping & self._roused(disturbed, step.dt)
            may_sleep = (non & (seen.d_near >= comfort)) | (imp & (seen.d_chosen <= 2.0 * comfort)
                                                            & seen.still_chosen & ~seen.calling_chosen)
        else:
            may_sleep = np.ones(self.count, dtype=bool)
        self.sleeping &= ~woken
        onset = (~self.sleeping & may_sleep & self._resting
                 & (step.uniform[:, 0] < -np.expm1(-self.sleep_probability_per_s * step.dt)))
        self.sleeping |= onset
        self.sleep_left_s[onset] = bout[onset]

    def _roused(self, disturbed: np.ndarray, dt_s: float) -> np.ndarray:
        """Which of the `disturbed` sleepers wake in this step: all of them, or at the rate 1 / wake latency."""
        if not np.any(self.wake_latency_s > 0):
            return disturbed
        chance = -np.expm1(-dt_s / np.maximum(self.wake_latency_s, 1e-9))
        return disturbed & (self._bout_rng.random(self.count) < chance)

    def _update_targets(self, step: _Step) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exploration targets, renewed at each chick's interval: which chicks explore (N,), the unit direction
        (N, 2) and the distance (N,) to their targets."""
        p, pos, imp, non, uniform = self.population, step.pos, step.imp, step.non, step.uniform
        self.target_left_s -= step.dt
        explorer = non | (imp & (step.m == 0))
        if step.m:
            self.target_left_s[imp] = 0.0    # following: a fresh target as soon as the robots are gone
            self.target_m[imp] = pos[imp]
        renew = explorer & (self.target_left_s <= 0.0)
        # Non-imprinted chicks explore around their release point; imprinted ones with no robot around the
        # centre of their nearby mates (themselves included): the group explores together.
        centre = pos
        if self.count > 1 and step.m == 0 and np.any(imp):
            near_weight = np.exp(-np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2) / p.social_range_m)
            centre = near_weight @ pos / near_weight.sum(axis=1, keepdims=True)
        centre = np.where(non[:, None], self.home_m, centre)
        rho = self.exploration_radius_m * np.sqrt(uniform[:, 1])
        theta = 2.0 * np.pi * uniform[:, 2]
        fresh = self.arena.clip(centre + rho[:, None] * np.column_stack([np.cos(theta), np.sin(theta)]),
                                p.body_radius_m + 0.05)
        self.target_m[renew] = fresh[renew]
        self.target_left_s[renew] = (self.exploration_interval_s * -np.log1p(-uniform[:, 3]))[renew]
        to_target, target_distance = _unit(self.target_m - pos)
        # Once there, the chick stays put until its next target, though mates or a robot may nudge it around; if
        # they push it out of the slow-down disc, it walks back.
        self._target_reached = ((self._target_reached & ~renew & (target_distance < _TARGET_SLOWDOWN_M))
                                | (target_distance < _TARGET_REACHED_M))
        return explorer, to_target, target_distance

    def _class_drives(self, step: _Step, seen: _Perception, explorer: np.ndarray, to_target: np.ndarray,
                      target_distance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Each chick's drive by class, turned by its heading noise (N, 2); whether it moves (N,); the exploring
        part of the drive (N, 2); the avoiders' urgency (N,)."""
        n, v_pref, v_top = self.count, self.preferred_speed_mps, self.max_speed_mps
        drive = np.zeros((n, 2))
        moving = np.zeros(n, dtype=bool)
        walking = explorer & ~self._target_reached
        explore = (v_pref * np.clip(target_distance / _TARGET_SLOWDOWN_M, 0.3, 1.0) * walking)[:, None] * to_target
        drive[explorer] = explore[explorer]
        moving |= walking
        if step.m:
            follow, following = self._follow_drive(seen)
            drive[step.imp] = follow[step.imp]
            moving |= step.imp & following
        urgency = np.zeros(n)
        if np.any(step.avo):
            idx = np.flatnonzero(step.avo)
            heading, urg, go, lane = self._avoider_heading(idx, step.pos, step.vel, step.robots.positions_m)
            urgency[idx] = urg
            s_flee = seen.s_near[idx] if step.m and seen.s_near is not None else np.ones(len(idx))
            speed = (v_pref[idx] * s_flee + (v_top[idx] - v_pref[idx]) * urg) if step.m else 0.5 * v_pref[idx]
            drive[idx] = heading * (speed * go)[:, None]
            moving[idx] = go
        cos, sin = np.cos(self._heading_noise), np.sin(self._heading_noise)
        drive = np.column_stack([cos * drive[:, 0] - sin * drive[:, 1], sin * drive[:, 0] + cos * drive[:, 1]])
        drive += 0.1 * v_pref[:, None] * self._drift
        if np.any(step.avo):
            drive[idx] += lane
        return drive, moving, explore, urgency

    def _update_bouts(self, step: _Step, seen: _Perception, urgency: np.ndarray) -> np.ndarray:
        """Freezing after release, walking bouts and pauses, and isolation distress: which chicks walk now (N,).
        Advances `paused` and `distressed`. A distressed chick does not pause, nor does an avoider with a robot
        inside its flight distance (which does not freeze either)."""
        n, radius = self.count, self.population.isolation_distance_m
        if n > 1:
            gaps = np.linalg.norm(step.pos[:, None, :] - step.pos[None, :, :], axis=2) + np.diag(np.full(n, np.inf))
            nearest_mate = gaps.min(axis=1)
        else:
            nearest_mate = np.full(n, np.inf)
        companion = np.where(step.imp, np.minimum(nearest_mate, seen.d_chosen), nearest_mate)
        self.distressed = (companion > radius) & (self.distress_speed_gain > 0) & ~self.sleeping
        self._bout_left_s -= step.dt
        switch = (self._bout_left_s <= 0.0) & (self.pause_s > 0)
        self.paused[switch] = ~self.paused[switch]
        fresh = np.where(self.paused, self.pause_s, self.move_bout_s) * self._bout_rng.exponential(1.0, n)
        self._bout_left_s[switch] = fresh[switch]
        frozen = self.time_s < self.freeze_until_s
        return ((~self.paused | self.distressed) & ~frozen) | (urgency > 0)

    def _paced(self, velocity: np.ndarray, active: np.ndarray) -> np.ndarray:
        """A drive (N, 2) stopped during a pause and quickened by distress."""
        return velocity * (active * (1.0 + self.distress_speed_gain * self.distressed))[:, None]

    def _follow_drive(self, seen: _Perception) -> tuple[np.ndarray, np.ndarray]:
        """The imprinted drive (N, 2), and whether it moves the chick (N,): approach to the comfort distance,
        faster when far (distress) and when the robot calls or shows its pattern; back off when closer; trail
        the robot's own velocity when near it."""
        assert seen.dir_chosen is not None and seen.v_chosen is not None and seen.still_chosen is not None  # robots
        v_pref, comfort = self.preferred_speed_mps, self.comfort_distance_m
        gap = seen.d_chosen - comfort
        # (twice as steep inside the comfort distance: mates beyond the robot must not squeeze it onto it)
        strength = v_pref * seen.s_chosen * self.imprinting_strength
        approach = strength * (np.clip(gap / _APPROACH_RAMP_M, 0.0, 1.0)
                               + np.clip(2.0 * gap / _APPROACH_RAMP_M, -1.0, 0.0)
                               + np.clip(gap / _DISTRESS_RAMP_M, 0.0, 1.0))
        near = np.clip(2.0 - seen.d_chosen / comfort, 0.0, 1.0)
        follow = (approach[:, None] * seen.dir_chosen
                  + self.population.follow_velocity_matching * near[:, None] * seen.v_chosen)
        return follow, (np.abs(approach) > 0.25 * v_pref) | ~seen.still_chosen

    def _mates(self, step: _Step) -> tuple[np.ndarray, np.ndarray]:
        """Cohesion towards mates, weighted by proximity but not within the personal distance, and repulsion
        inside it (N, 2) each."""
        n, p, pos = self.count, self.population, step.pos
        cohesion = np.zeros((n, 2))
        repulsion = np.zeros((n, 2))
        if n > 1:
            diff = pos[None, :, :] - pos[:, None, :]                                    # (N, N, 2) i -> j
            dist = np.linalg.norm(diff, axis=2)
            ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
            # Coincident chicks: a fixed, antisymmetric direction per pair, so they still part.
            tie = 2.0 * np.pi * ((0.618034 * np.minimum(ii, jj) + 0.414214 * np.maximum(ii, jj)) % 1.0)
            fallback = np.sign(jj - ii)[..., None] * np.stack([np.cos(tie), np.sin(tie)], axis=2)
            unit = np.where((dist > 1e-9)[..., None], diff / np.maximum(dist, 1e-9)[..., None], fallback)
            off_diagonal = ii != jj
            weight = (np.exp(-dist / p.social_range_m) + _FAR_MATE_WEIGHT) * off_diagonal
            pull = np.clip((dist - p.personal_distance_m) / 0.2, 0.0, 1.0) * weight
            cohesion = (pull[..., None] * unit).sum(axis=1) / np.maximum(weight.sum(axis=1), 1e-12)[:, None]
            cohesion *= (self.cohesion_gain * self.preferred_speed_mps)[:, None]
            if p.personal_distance_m > 0:
                push = np.clip(2.0 * (p.personal_distance_m - dist) / p.personal_distance_m, 0.0, 1.0)
                repulsion = -((push * off_diagonal)[..., None] * unit).sum(axis=1) * self.max_speed_mps[:, None]
        return cohesion, repulsion

    def _keep_off_robots(self, step: _Step, seen: _Perception, repulsion: np.ndarray) -> np.ndarray:
        """Nobody climbs on a robot; non-imprinted chicks step aside from one closer than their comfort
        distance. Subtracts both pushes from `repulsion` in place; returns which chicks step aside (N,)."""
        assert seen.distance is not None and seen.direction is not None  # called with robots only
        p, v_top, comfort = self.population, self.max_speed_mps, self.comfort_distance_m
        contact = p.robot_radius_m + p.body_radius_m
        bump = np.clip((contact + _ROBOT_CLEARANCE_M - seen.distance) / _ROBOT_CLEARANCE_M, 0.0, 1.0)
        repulsion -= (bump[..., None] * seen.direction).sum(axis=1) * v_top[:, None]
        aside = (np.clip((comfort[:, None] - seen.distance) / (comfort[:, None] - contact), 0.0, 1.0)
                 * step.non[:, None])
        repulsion -= (aside[..., None] * seen.direction).sum(axis=1) * v_top[:, None]
        return step.non & (aside.max(axis=1) > 0)

    def _desired(self, step: _Step, wanted: np.ndarray) -> np.ndarray:
        """The wanted velocity (N, 2) with the soft walls added, capped at each chick's top speed, zero asleep.

        Soft walls: pushed inwards inside the lane; towards a wall, no faster than _WALL_BRAKING_PER_S times the
        gap left to the body (a chick slows down before a wall, whatever its velocity lag), never outwards once
        it touches, and back inwards if it is found beyond."""
        v_top = self.max_speed_mps
        low, high = step.pos, self.arena.size_m - step.pos                               # (N, 2) each
        margin, radius = _WALL_LANE_M, self.population.body_radius_m
        wall = (np.clip((margin - low) / (margin - radius), 0.0, 1.0)
                - np.clip((margin - high) / (margin - radius), 0.0, 1.0)) * v_top[:, None]
        desired = wanted + wall
        desired = np.clip(desired, -_WALL_BRAKING_PER_S * (low - radius), _WALL_BRAKING_PER_S * (high - radius))
        desired = _cap(desired, v_top)
        desired[self.sleeping] = 0.0
        return desired

    def _record_activities(self, step: _Step, moving: np.ndarray, urgency: np.ndarray, cohesion: np.ndarray,
                           explore: np.ndarray) -> None:
        """What each chick is doing (for `activities`), and which ones rest (they may fall asleep next)."""
        imp, non, avo, v_pref = step.imp, step.non, step.avo, self.preferred_speed_mps
        activity = np.full(self.count, _RESTING)
        social = np.linalg.norm(cohesion, axis=1) > np.maximum(np.linalg.norm(explore, axis=1), 0.3 * v_pref)
        if step.m:
            activity[imp & moving] = _FOLLOWING
            activity[avo & (moving | (urgency > 0))] = _FLEEING
        else:
            activity[(imp | avo) & moving] = _EXPLORING
            activity[imp & social] = _GROUPING
        activity[non & moving] = _EXPLORING
        activity[non & ~moving & social] = _GROUPING
        self._activity = activity
        self._resting = ~moving & ~social
        self._asleep_before = self.sleeping.copy()

    def _avoider_heading(self, idx: np.ndarray, pos: np.ndarray, vel: np.ndarray, rpos: np.ndarray):
        """For the avoiders `idx`: unit heading (A, 2), urgency 0..1 (A,), whether to move at all (A,) and a
        lane-keeping velocity (A, 2).

        A one-step look-ahead over 16 headings and standing still: farther from the nearest robot is better, out
        of the wall lane is worse (weighted by wall affinity), beyond the walls is excluded, a spot crowded with
        mates is worse, and keeping the current heading is slightly better (no dithering). With no robot, the
        chick patrols the walls slowly in its own direction of travel (its handedness)."""
        p, size, m = self.population, self.arena.size_m, len(rpos)
        here = pos[idx]
        angles = 2.0 * np.pi * np.arange(_LOOKAHEAD_DIRECTIONS) / _LOOKAHEAD_DIRECTIONS
        headings = np.vstack([np.zeros((1, 2)), np.column_stack([np.cos(angles), np.sin(angles)])])  # (K+1, 2)
        if m:
            d_near = np.linalg.norm(rpos[None, :, :] - here[:, None, :], axis=2).min(axis=1)
            flight = self.comfort_distance_m[idx]
            urgency = np.clip(1.0 - (d_near - p.robot_radius_m - p.body_radius_m) / flight, 0.0, 1.0)
        else:
            urgency = np.zeros(len(idx))
        reach = 0.12 + 0.2 * urgency
        probe = here[:, None, :] + reach[:, None, None] * headings[None, :, :]          # (A, K+1, 2)
        wall_distance = np.minimum(probe, size - probe).min(axis=2)
        score = -_LANE_WEIGHT * self.wall_affinity[idx, None] * np.maximum(wall_distance - _WALL_LANE_M, 0.0)
        score -= 20.0 * np.maximum(p.body_radius_m - wall_distance, 0.0)
        if m:
            # Distance from the nearest robot, saturating beyond _SAFE_DISTANCES flight distances: far away, more
            # distance matters less and the lane and the crowding decide; near, every centimetre counts.
            scale = _SAFE_DISTANCES * self.comfort_distance_m[idx, None]
            away = np.linalg.norm(probe[:, :, None, :] - rpos[None, None, :, :], axis=3).min(axis=2)
            score += scale * -np.expm1(-away / scale)
        crowd = np.exp(-(np.linalg.norm(probe[:, :, None, :] - pos[None, None, :, :], axis=3) / 0.08) ** 2)
        crowd = crowd.sum(axis=2) - np.exp(-(reach[:, None] * np.linalg.norm(headings, axis=1) / 0.08) ** 2)
        score -= _CROWD_WEIGHT * crowd
        if m:
            current, speed = _unit(vel[idx])
            score += 0.05 * (headings[None, :, :] @ current[:, :, None])[:, :, 0] * (speed > 0.02)[:, None]
        else:
            # Patrol: the sum of the walls' tangents (inward normal turned by the handedness), weighted by
            # nearness; at a corner the way out is the one not blocked.
            low, high = here, size - here
            normals = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
            near = np.exp(-np.column_stack([low[:, 0], low[:, 1], high[:, 0], high[:, 1]]) / 0.2)   # (A, 4)
            tangents = np.stack([-normals[:, 1], normals[:, 0]], axis=1)                               # (4, 2)
            patrol = _unit((near @ tangents) * self.handedness[idx, None])[0]
            score += 0.05 * (headings[None, :, :] @ patrol[:, :, None])[:, :, 0]
        best = np.argmax(score, axis=1)
        go = (best > 0) & (score[np.arange(len(idx)), best] - score[:, 0] > 0.01)
        # Lane keeping: a spring towards the lane of the nearest wall (within 30 cm of it), so that the heading
        # noise and the 22.5 degree headings do not make the chick drift off the wall.
        to_walls = np.column_stack([here[:, 0], here[:, 1], size - here[:, 0], size - here[:, 1]])
        nearest = np.argmin(to_walls, axis=1)
        gap = to_walls[np.arange(len(idx)), nearest] - _WALL_LANE_M
        inward = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])[nearest]
        lane = -(_LANE_SPRING_PER_S * self.wall_affinity[idx] * gap * (gap < 0.25))[:, None] * inward
        return headings[best], urgency, go, lane

    # ------------------------------------------------------------------ reporting
    def activities(self) -> list[str]:
        """Per chick: "following", "exploring", "sleeping", "fleeing", "grouping" or "resting"."""
        return np.array(ACTIVITIES)[np.where(self.sleeping, _SLEEPING, self._activity)].tolist()
