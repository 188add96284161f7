"""The animal tracker: one particle filter per animal predicts where it will be; the predictions seed a
variational Bayesian Gaussian mixture over the frame's foreground points; the mixture corrects the positions
and prunes the components that no data supports; the components go to the tracks by a Hungarian assignment on
their distance from the predictions; the corrections reweight the filters, or restart a filter whose sighting
is outside its cloud (DESIGN.md, after the paper's section V).

Sizes. What one animal looks like (its foreground weight, its body length and spread) is learnt from the
footage by an AnimalModel (animal_model.py), in whatever unit the points come in (m, or px uncalibrated), and
every size the tracker uses is a fraction or multiple of it: the mixture's prior and merge radius, the split and
birth thresholds, the gates, the particle filters' noise, the imputation grid. TrackerConfig holds those
fractions (`*_lengths`: in body lengths; `*_fraction`: of one animal's weight). `animal_length_m` and
`animal_weight` given (> 0) win over what is learnt. The robots' dimensions are the robot's, in metres.

Around that loop, the life of a track (`update`'s phases):
- fit: the mixture over the foreground (and, beside a robot, the masked part of each predicted animal, imputed
  as pseudo-foreground); a component holding more animals than the tracks that entered it (its weight against
  their own weights) gets extra seeds and the frame is fitted again, so a dense group splits again;
- assignment: components to tracks (Hungarian, within `max_jump_lengths`); the rest are births;
- hidden tracks: an animal hidden by a robot keeps its identity for `hidden_timeout_s`; its filter moves with
  the robot and is held in the robot's shadow; elsewhere an unseen animal coasts for `coast_timeout_s`, then is
  lost (kept in the record, no longer predicted);
- life cycle: tentative tracks are confirmed after `confirm_frames` frames; confidence is how much of its own
  usual foreground its component holds, decaying while it coasts;
- births: a new animal near an unseen track's last position is that animal (reacquired); with the number of
  animals known (`animals`), never more than that many tracks, and a lost track found again keeps its identity.
Manual corrections (move a track, swap two identities, delete one) apply from a given time on.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np

from poulbot.robot.body import ROBOT_RADIUS_M, ROBOT_TOP_HEIGHT_M
from poulbot.tracking.animal_model import AnimalModel, MotionModel
from poulbot.tracking.occlusion import RobotOcclusion
from poulbot.tracking.particle_filter import ParticleFilterBank
from poulbot.tracking.vbgmm import VBGMM


class TrackStatus(IntEnum):
    """A track's status; the values are poulbot_msgs/TrackedChick's STATUS_*."""
    TENTATIVE = 0
    CONFIRMED = 1
    COASTING = 2
    LOST = 3


TENTATIVE, CONFIRMED, COASTING, LOST = TrackStatus  # the names other code imports


class CorrectionAction(str, Enum):
    """A manual correction: move a track, swap two identities, delete a track."""
    MOVE = "move"
    SWAP = "swap"
    DELETE = "delete"


# The grid on which a masked animal's hidden part is imputed, in prior sigmas (+-3), and each node's share of the
# animal: the Gaussian's density times the node's cell (the shares sum to ~1).
_IMPUTE_GRID = np.stack(np.meshgrid(np.arange(-3, 4), np.arange(-3, 4)), axis=-1).reshape(-1, 2).astype(float)
_IMPUTE_DENSITY = np.exp(-0.5 * np.sum(_IMPUTE_GRID ** 2, axis=1)) / (2 * np.pi)


@dataclass
class TrackerConfig:
    # The animals. Sizes are in the unit the points come in (m, or px without a calibration).
    animals: int = 0  # how many animals are in view; 0 = unknown (births as they come)
    animal_length_m: float = 0.0  # one animal's body length if known (wins over the learnt one); 0 = learn it
    animal_weight: float = 0.0  # one animal's foreground weight (pixels) if known; 0 = learn it
    animal_memory_s: float = 30.0  # the animal model follows the last this long (animals grow, lights change)
    # The mixture's prior, relative to one animal: a little wider than its body, worth most of its pixels, so
    # that a component stays one animal in size whatever the data do (vbgmm.py explains the trade-off).
    # The prior is round: its weight (nu0) is `prior_strength` animals' weights times the animal's squared aspect
    # (minor / major variance), so that it binds a round animal and hardly binds a long thin one, whose pixels a
    # round component would take from its neighbours.
    prior_sigma_scale: float = 1.15  # the prior's spread, in the animal's sigmas (sqrt(major x minor))
    prior_strength: float = 2.0
    prune_fraction: float = 0.005  # a component holding less than this fraction of an animal is dropped
    merge_radius_lengths: float = 0.66  # components closer than this may be merged (duplicates on one animal)
    birth_distance_lengths: float = 0.66  # foreground farther than this from every prediction seeds a new animal
    birth_min_fraction: float = 0.3  # a new animal's component must hold this much of an animal's weight
    split_margin: float = 0.6  # a component holding its tracks' weight + (1 + this) animals' gets another seed
    confirm_frames: int = 3
    coast_timeout_s: float = 3.0
    hidden_timeout_s: float = 30.0  # while the prediction is under or beside a robot
    max_jump_lengths: float = 1.65  # a correction farther than this from the prediction is not that animal
    reacquire_distance_lengths: float = 2.2  # a new animal this close to an unseen track's last position is it
    # The particle filters' size-dependent noise (their alpha, the velocity's memory, is the bank's own, in 1/s):
    # the velocity kick follows the tracks' measured velocity diffusion times `motion_scale` (the filters must
    # cover the turns an average hides; 0 = not learnt), `filter_speed_lengths_per_s` (the stationary speed
    # spread) until it is measured; the sharpness of the weights (per body length), and a new filter's spread.
    motion_scale: float = 2.5
    filter_speed_lengths_per_s: float = 2.2
    filter_gamma_per_length: float = 27.0
    filter_initial_sigma_lengths: float = 0.11
    filter_initial_speed_lengths_per_s: float = 0.55
    # Where the camera is (x, y, z in the arena frame, m), so that an animal hidden by a robot is looked for in
    # the robot's shadow (None: not used), and the height of the animals' backs. The robot's size is the
    # robot's (poulbot.robot.body).
    camera_position_m: tuple[float, float, float] | None = None
    animal_height_m: float = 0.04
    hidden_margin_lengths: float = 0.88  # a prediction this close to a robot's body (or shadow) may be hidden
    # An animal unseen beside a robot follows it (imprinted chicks press close to the robot and stay in its
    # shadow as it moves), trailing it at `hidden_follow_fraction` of its velocity (measured on the simulator;
    # measure it on real chicks before changing it: bench output, DESIGN.md), with a little speed of its own
    # and, optionally, its motion relative to the robot before it was hidden, fading (0: not used).
    hidden_follow_robot: bool = True
    hidden_follow_fraction: float = 0.8
    hidden_speed_lengths_per_s: float = 0.11
    hidden_relative_window_s: float = 1.0
    hidden_relative_time_s: float = 0.0
    robot_velocity_time_s: float = 0.3  # the robots' velocities are smoothed over about this time
    # An animal pressed against a robot is partly under the robot's mask (needs camera_position_m): the masked
    # part of each animal predicted there is added as pseudo-foreground worth `impute_fraction` of an animal, so
    # that the mixture neither hands its visible sliver to a neighbour nor pulls its centre off the robot; a
    # component with less than `min_real_fraction` of an animal in real foreground is not a sighting.
    impute_masked: bool = True
    impute_fraction: float = 0.7
    min_real_fraction: float = 0.1
    impute_rounds: int = 3  # the first centred on the predictions, each further one on the components just fitted
    # Two animals cannot overlap: an unseen animal beside a robot keeps this far from every other track (0: not
    # applied); without it hidden tracks pile up and come out of the shadow swapped.
    hidden_spacing_lengths: float = 0.66
    resolve_crossings: bool = False  # exchange identities after a contact when the motion says so
    contact_distance_lengths: float = 0.44  # two tracks this close are in contact
    separate_distance_lengths: float = 0.66  # ... and apart again beyond this
    crossing_margin: float = 0.5  # the crossed assignment must fit the motion this much better
    max_contact_s: float = 1.0  # a longer contact is forgotten (the velocities before it no longer tell)
    confidence_time_s: float = 2.0  # confidence decays with this time constant while coasting

    @property
    def chick_sigma_m(self) -> float:
        """A prior spread for callers that build a VBGMM before any frame (the tracker resizes it from the
        animal model): from `animal_length_m` when given (a round animal), else a chick's 2 cm."""
        return self.animal_length_m / 4.0 * self.prior_sigma_scale if self.animal_length_m > 0 else 0.02


@dataclass
class Track:
    track_id: int
    status: TrackStatus
    born_s: float
    last_seen_s: float
    frames_seen: int = 0
    position: np.ndarray = field(default_factory=lambda: np.zeros(2))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    covariance: np.ndarray = field(default_factory=lambda: np.eye(2) * 1e-4)
    weight: float = 0.0  # foreground weight of its component this frame (0 when unseen)
    area_m2: float = 0.0
    confidence: float = 0.0
    hidden: bool = False
    own_weight: float = 0.0  # this animal's usual foreground weight, learnt while it is alone in its component
    deleted: bool = False  # ended by a manual correction (never reacquired)


@dataclass
class Correction:
    action: str  # a CorrectionAction ("move", "swap", "delete")
    from_s: float
    track_id: int
    other_track_id: int = -1
    position: tuple[float, float] = (np.nan, np.nan)


@dataclass
class _Frame:
    """One frame's working state between `update`'s phases (rows: the active tracks in filter order)."""
    time_s: float
    dt_s: float
    robots: np.ndarray
    active: list
    predicted: np.ndarray
    # Per row, made by __post_init__:
    observed: np.ndarray = field(init=False)
    corrected: np.ndarray = field(init=False)
    component_weight: np.ndarray = field(init=False)
    component_cov: np.ndarray = field(init=False)
    alone: np.ndarray = field(init=False)  # the row's component holds no other track
    births: list = field(default_factory=list)  # (mean, weight, covariance)

    def __post_init__(self):
        k = len(self.active)
        self.observed = np.zeros(k, dtype=bool)
        self.corrected = self.predicted.copy()
        self.component_weight = np.zeros(k)
        self.component_cov = np.zeros((k, 2, 2))
        self.alone = np.zeros(k, dtype=bool)


class TrackerInputError(ValueError):
    """A frame the tracker refuses before it changes anything: the tracks stay as they were."""


def check_frame(time_s: float, last_time_s: float | None, points: np.ndarray, weights: np.ndarray,
                blobs: np.ndarray, robots: np.ndarray) -> None:
    """Raise TrackerInputError naming what is wrong with one frame's inputs (already shaped by `update`)."""
    if not np.isfinite(time_s):
        raise TrackerInputError(f"frame time {time_s!r} s is not a time")
    if last_time_s is not None and time_s < last_time_s:
        raise TrackerInputError(f"frame at {time_s:.3f} s is older than the last one ({last_time_s:.3f} s): frames "
                                f"must come in time order")
    if len(points) != len(weights):
        raise TrackerInputError(f"{len(points)} foreground points but {len(weights)} weights")
    for name, values in (("foreground points", points), ("blobs", blobs), ("robot positions", robots)):
        if not np.isfinite(values).all():
            raise TrackerInputError(f"{name} hold {int(np.count_nonzero(~np.isfinite(values)))} values that are not "
                                    f"finite numbers")
    if not (np.isfinite(weights).all() and (weights >= 0).all()):
        raise TrackerInputError("foreground weights must be finite and non-negative")


class ChickTracker:
    """Configure with a TrackerConfig and the estimators; `update` takes one frame's foreground and the
    robots' positions and returns the tracks; `correct` applies a manual correction. The animal model is
    `animal` (learnt from the frames unless the config gives the sizes)."""

    def __init__(self, config: TrackerConfig | None = None, mixture: VBGMM | None = None,
                 filters: ParticleFilterBank | None = None):
        # `is None`, not `or`: an empty filter bank has len 0, so it is falsy.
        self.config = cfg = config if config is not None else TrackerConfig()
        if cfg.animals < 0:
            raise ValueError(f"animals must be 0 (unknown) or a count, got {cfg.animals}")
        self.mixture = mixture if mixture is not None else VBGMM(chick_sigma_m=cfg.chick_sigma_m)
        self.filters = filters if filters is not None else ParticleFilterBank()
        self.animal = AnimalModel(cfg.animals, weight=cfg.animal_weight, length=cfg.animal_length_m,
                                  memory_s=cfg.animal_memory_s)
        self.motion = MotionModel(memory_s=cfg.animal_memory_s)
        self.length_m = 0.0  # one animal's body length and prior spread, as the tracker uses them this frame
        self.sigma_m = 0.0
        self.tracks: dict[int, Track] = {}  # every track ever made, lost ones included
        self.next_id = 0
        self.time_s: float | None = None
        self.corrections: list[Correction] = []
        self.refused_corrections: list[tuple[Correction, str]] = []
        self._previous_state: dict[int, tuple] = {}
        self._contacts: dict[tuple[int, int], tuple] = {}
        self.crossings_resolved = 0
        self._robots: np.ndarray = np.zeros((0, 2))  # the robots' positions and smoothed velocities last frame
        self._robot_velocities: np.ndarray = np.zeros((0, 2))
        # Per track, (time, position relative to the nearest robot) while seen, over `hidden_relative_window_s`.
        self._relative: dict[int, deque] = {}
        self._occlusion: RobotOcclusion | None = None
        if cfg.camera_position_m is not None:
            # The detector masks 1 mm beyond the robot's radius.
            x, y, z = cfg.camera_position_m
            self._occlusion = RobotOcclusion((x, y, z), ROBOT_RADIUS_M + 0.001,
                                             ROBOT_TOP_HEIGHT_M, cfg.animal_height_m)
        if self.animal.ready:
            self._resize()

    @property
    def typical_weight(self) -> float | None:
        """One animal's foreground weight (the animal model's)."""
        return self.animal.weight_

    @property
    def _weight(self) -> float:
        """One animal's foreground weight, in the phases that run once the animal model has one."""
        weight = self.animal.weight_
        if weight is None:
            raise RuntimeError("the tracker needs one animal's weight here: the animal model has none yet")
        return weight

    def retune(self) -> None:
        """After the config changed (a node's parameters): the animal model takes the given sizes, the number
        of animals and its memory, and every size is set again from it."""
        cfg, animal = self.config, self.animal
        animal.animals, animal.memory_s = int(cfg.animals), float(cfg.animal_memory_s)
        animal.given_weight, animal.given_length = float(cfg.animal_weight), float(cfg.animal_length_m)
        if animal.given_weight:
            animal.weight_ = animal.given_weight
        if animal.ready:
            self._resize()

    # -- sizes -----------------------------------------------------------------------------------------------
    def _learn(self, time_s: float, points: np.ndarray, weights: np.ndarray, blobs: np.ndarray) -> None:
        """The animal model takes the frame; every size the tracker uses follows it."""
        if self.animal.update(time_s, points, weights, blobs) and self.animal.ready:
            self._resize()

    def _resize(self) -> None:
        """Set the sizes from the animal model: the tracker's own, the mixture's prior, the filters' noise."""
        cfg, animal = self.config, self.animal
        length, sigma, major, minor = animal.length_, animal.sigma_, animal.major_sigma_, animal.minor_sigma_
        if length is None or sigma is None or major is None or minor is None:
            raise RuntimeError("the tracker's sizes follow the animal model once it is ready")
        self.length_m = length
        self.sigma_m = sigma * cfg.prior_sigma_scale
        weight, aspect = self._weight, (minor / major) ** 2
        if hasattr(self.mixture, "resize"):
            self.mixture.resize(self.sigma_m, nu0=max(cfg.prior_strength * aspect * weight, 1.01),
                                prune_nk=cfg.prune_fraction * weight,
                                merge_radius_m=cfg.merge_radius_lengths * self.length_m)
        bank, length = self.filters, self.length_m
        self._set_filter_speed()
        bank.gamma_per_m = cfg.filter_gamma_per_length / length
        bank.initial_position_sigma_m = cfg.filter_initial_sigma_lengths * length
        bank.initial_speed_sigma_mps = cfg.filter_initial_speed_lengths_per_s * length

    def _set_filter_speed(self) -> None:
        """The filters' speed spread beta: from the measured velocity diffusion q once known (for the
        Ornstein-Uhlenbeck predictor the kick variance per frame is beta^2 (1 - a^2) ~ 2 alpha beta^2 dt, so
        beta = sqrt(motion_scale q / (2 alpha))), else `filter_speed_lengths_per_s`."""
        cfg, bank = self.config, self.filters
        speed = cfg.filter_speed_lengths_per_s
        if cfg.motion_scale > 0 and self.motion.diffusion_ is not None:
            speed = float(np.sqrt(cfg.motion_scale * self.motion.diffusion_ / (2.0 * max(bank.alpha_per_s, 1e-3))))
        bank.beta_mps = speed * self.length_m

    def _learn_motion(self, frame: _Frame) -> None:
        """The confirmed tracks seen this frame feed the motion model (every few frames the filters follow)."""
        rows = [row for row in np.flatnonzero(frame.observed) if frame.active[row].status == CONFIRMED]
        if not rows or not self.length_m:
            return
        self.motion.update(frame.time_s, [frame.active[row].track_id for row in rows], frame.corrected[rows],
                           self.length_m)
        self._set_filter_speed()

    # -- helpers ---------------------------------------------------------------------------------------------
    def active(self) -> list[Track]:
        """Tracks with a filter, in the filter bank's row order."""
        return [self.tracks[int(i)] for i in self.filters.ids]

    def _near_robot(self, positions: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """(K,) which `positions` are within `hidden_margin_lengths` of a robot's body or, the camera's position
        known, of its shadow (which reaches ~10 cm past the body on the side away from the camera)."""
        if len(robots) == 0 or len(positions) == 0:
            return np.zeros(len(positions), dtype=bool)
        margin = self.config.hidden_margin_lengths * self.length_m
        distance = np.linalg.norm(positions[:, None, :] - robots[None, :, :], axis=2)
        near = np.any(distance < ROBOT_RADIUS_M + margin, axis=1)
        if self._occlusion is not None:
            _, _, top, top_radius = self._occlusion.discs(robots)
            to_top = np.linalg.norm(positions[:, None, :] - top[None, :, :], axis=2) - top_radius[None, :]
            near |= np.any(to_top < margin, axis=1)
        return near

    def _birth_seeds(self, predicted: np.ndarray, blobs: np.ndarray) -> np.ndarray:
        """(B, 2) extra initial means: the centre of each blob with no prediction in it (an animal comes into
        view, or the first frame)."""
        if len(blobs) == 0:
            return np.zeros((0, 2))
        if len(predicted) == 0:
            return blobs[:, :2].copy()
        radius = np.maximum(2.0 * blobs[:, 3], self.config.birth_distance_lengths * self.length_m)
        distance = np.linalg.norm(blobs[:, None, :2] - predicted[None, :, :], axis=2)
        return blobs[~np.any(distance < radius[:, None], axis=1), :2].copy()

    def _into_robot_shadows(self, rows: np.ndarray, robots: np.ndarray) -> None:
        """Negative information: an unseen animal beside a robot is where the robot hides the floor from the
        camera. That is the robot's top disc projected from the camera onto the animals' height (a disc a
        little bigger than the robot, pushed away from the camera), less the robot's own body, which the animal
        cannot be in. The filters' particles that fall outside it are moved to its nearest point."""
        if len(rows) == 0:
            return
        cloud = self.filters.particles[rows, :, :2]  # (h, P, 2)
        nearest = np.linalg.norm(cloud.mean(axis=1)[:, None, :] - robots[None, :, :], axis=2).argmin(axis=1)
        robot = robots[nearest][:, None, :]  # (h, 1, 2)
        assert self._occlusion is not None  # called only with the camera's position
        _, _, shadow, shadow_radius = self._occlusion.discs(robots[nearest])  # the top rings
        shadow, shadow_radius = shadow[:, None, :], shadow_radius[:, None, None]
        body = ROBOT_RADIUS_M + 1.5 * self.sigma_m  # an animal's centre keeps this far from the robot's
        for _ in range(2):  # out of the body, then into the shadow (twice: each step may undo the other a little)
            offset = cloud - robot
            distance = np.linalg.norm(offset, axis=2, keepdims=True)
            cloud = np.where(distance < body, robot + offset * (body / np.maximum(distance, 1e-9)), cloud)
            offset = cloud - shadow
            distance = np.linalg.norm(offset, axis=2, keepdims=True)
            cloud = np.where(distance > shadow_radius, shadow + offset * (shadow_radius / np.maximum(distance, 1e-9)),
                             cloud)
        self.filters.particles[rows, :, :2] = cloud

    def _keep_apart(self, rows: np.ndarray, observed: np.ndarray) -> None:
        """The clouds of the unseen animals `rows` move out of overlap with every other track: each by the
        missing part of `hidden_spacing_lengths`, along the line between the two clouds' means. Two unseen
        tracks share the move; a seen one stays where its sighting put it."""
        gap = self.config.hidden_spacing_lengths * self.length_m
        means = self.filters.particles[:, :, :2].mean(axis=1)  # (T, 2)
        offset = means[rows][:, None, :] - means[None, :, :]  # (h, T, 2)
        distance = np.linalg.norm(offset, axis=2)
        distance[np.arange(len(rows)), rows] = np.inf
        overlap = np.clip(gap - distance, 0.0, None)
        share = np.where(observed[None, :], 1.0, 0.5)
        direction = offset / np.maximum(distance, 1e-9)[:, :, None]
        shift = (direction * (overlap * share)[:, :, None]).sum(axis=1)
        self.filters.particles[rows, :, :2] += shift[:, None, :]

    def _track_robots(self, robots: np.ndarray, dt_s: float) -> np.ndarray:
        """(M, 2) each robot's velocity, smoothed over `robot_velocity_time_s`: its displacement from the nearest
        robot of the previous frame (within a robot's radius; else 0, a robot just found)."""
        velocities = np.zeros((len(robots), 2))
        if len(robots) and len(self._robots) and dt_s > 0:
            distance = np.linalg.norm(robots[:, None, :] - self._robots[None, :, :], axis=2)
            nearest = distance.argmin(axis=1)
            same = distance[np.arange(len(robots)), nearest] < ROBOT_RADIUS_M
            keep = float(np.exp(-dt_s / max(self.config.robot_velocity_time_s, 1e-9)))
            measured = (robots - self._robots[nearest]) / dt_s
            velocities[same] = keep * self._robot_velocities[nearest[same]] + (1.0 - keep) * measured[same]
        self._robots, self._robot_velocities = robots.copy(), velocities
        return velocities

    def _follow_robots(self, rows: np.ndarray, robots: np.ndarray, velocities: np.ndarray) -> None:
        """The particles of the unseen chicks `rows` beside a robot take `hidden_follow_fraction` of the nearest
        robot's velocity, plus the chick's fading velocity relative to the robot (`_relative_velocity`), each
        with a little of its own (`hidden_speed_lengths_per_s`), for the next prediction."""
        cloud = self.filters.particles[rows]
        nearest = np.linalg.norm(cloud[:, :, :2].mean(axis=1)[:, None, :] - robots[None, :, :], axis=2).argmin(axis=1)
        own_speed = self.config.hidden_speed_lengths_per_s * self.length_m
        own = own_speed * self.filters.rng.standard_normal(cloud[:, :, 2:].shape)
        cloud[:, :, 2:] = (self.config.hidden_follow_fraction * velocities[nearest]
                           + self._relative_velocity(rows))[:, None, :] + own
        self.filters.particles[rows] = cloud

    def _relative_velocity(self, rows: np.ndarray) -> np.ndarray:
        """(h, 2) the unseen chicks' (`rows`) velocities relative to their robot over the window they were last
        seen in, times exp(-unseen time / `hidden_relative_time_s`); 0 without half a window's history."""
        cfg = self.config
        relative = np.zeros((len(rows), 2))
        if cfg.hidden_relative_time_s <= 0:
            return relative
        for i, track_id in enumerate(self.filters.ids[rows]):  # one per hidden chick (a few at most)
            history = self._relative.get(int(track_id))
            if not history or history[-1][0] - history[0][0] < 0.5 * cfg.hidden_relative_window_s:
                continue
            (first_s, first), (last_s, last) = history[0], history[-1]
            fade = np.exp(-(self.time_s - last_s) / cfg.hidden_relative_time_s)
            relative[i] = (last - first) / (last_s - first_s) * fade
        return relative

    def _remember_relative(self, active: list[Track], observed: np.ndarray, corrected: np.ndarray,
                           robots: np.ndarray) -> None:
        """Each seen track's position relative to its nearest robot, kept over `hidden_relative_window_s`; no
        robot, no history. Not kept while the option is off (`hidden_relative_time_s` 0): switched on live, a
        track has its history a window later."""
        if self.config.hidden_relative_time_s <= 0:
            self._relative.clear()
            return
        window = self.config.hidden_relative_window_s
        for row in np.flatnonzero(observed):
            history = self._relative.setdefault(active[row].track_id, deque())
            if not len(robots):
                history.clear()
                continue
            robot = robots[np.linalg.norm(robots - corrected[row], axis=1).argmin()]
            history.append((self.time_s, corrected[row] - robot))
            while self.time_s - history[0][0] > window:
                history.popleft()

    def _masked_parts(self, predicted: np.ndarray, robots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pseudo-foreground (points (N, 2), weights (N,)) for the parts of the animals predicted beside a robot
        that its mask hides: a 7 x 7 grid (+-3 prior sigmas) around each prediction, the hidden nodes weighted
        by the animal's prior Gaussian."""
        cfg = self.config
        reach = ROBOT_RADIUS_M * 1.3 + 3.0 * self.sigma_m  # beyond this no part of an animal is under the mask
        near = np.linalg.norm(predicted[:, None, :] - robots[None, :, :], axis=2).min(axis=1) < reach
        if not near.any():
            return np.zeros((0, 2)), np.zeros(0)
        points = self._animal_nodes(predicted[near])
        assert self._occlusion is not None  # called only with the camera's position
        hidden = self._occlusion.hidden(points, robots)
        weights = cfg.impute_fraction * self._weight * np.broadcast_to(_IMPUTE_DENSITY, hidden.shape)
        return points[hidden], weights[hidden]

    def _owners(self, predicted: np.ndarray, real: np.ndarray) -> np.ndarray:
        """For each kept component (`real`: which of them are sightings), the row of the track it corrects
        (-1: none). Each track takes at most one component and each component at most one track, the pairs
        chosen to minimise the total distance from the predictions (Hungarian method), within
        `max_jump_lengths`. Not simply the track whose prediction seeded the component: a component grown from
        a split seed can end on an animal whose own track's component slid off it, and is then that track's
        sighting, not a newcomer's."""
        owner = np.full(len(self.mixture.kept_), -1)
        if len(predicted) == 0 or len(owner) == 0:
            return owner
        from scipy.optimize import linear_sum_assignment

        distance = np.linalg.norm(predicted[:, None, :] - self.mixture.means_[None, :, :], axis=2)
        allowed = (distance <= self.config.max_jump_lengths * self.length_m) & real[None, :]
        rows, cols = linear_sum_assignment(np.where(allowed, distance, 1e6))
        chosen = allowed[rows, cols]
        owner[cols[chosen]] = rows[chosen]
        return owner

    def _masked_fraction(self, centres: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """(K,) the fraction of an animal (its prior Gaussian) at each of `centres` (K, 2) a robot's mask hides."""
        if self._occlusion is None or len(robots) == 0 or len(centres) == 0:
            return np.zeros(len(centres))
        return self._occlusion.hidden(self._animal_nodes(centres), robots) @ _IMPUTE_DENSITY

    def _animal_nodes(self, centres: np.ndarray) -> np.ndarray:
        """(K, 49, 2) the imputation grid around each of `centres` (K, 2), in prior sigmas."""
        return centres[:, None, :] + _IMPUTE_GRID[None] * self.sigma_m

    # -- splits ----------------------------------------------------------------------------------------------
    def _component_members(self, active: list[Track]) -> tuple[np.ndarray, np.ndarray]:
        """Per component of the last fit: how many tracks' predictions (the first seeds) ended in it, and the
        sum of those tracks' own weights (one animal's weight for a track that has none yet)."""
        kept, into = np.asarray(self.mixture.kept_), np.asarray(self.mixture.merged_into_)[:len(active)]
        members, weight = np.zeros(len(kept)), np.zeros(len(kept))
        inside = into >= 0
        if inside.any():
            column = np.searchsorted(kept, into[inside])
            own = np.array([t.own_weight or self.typical_weight for t in active])[inside]
            np.add.at(members, column, 1.0)
            np.add.at(weight, column, own)
        return members, weight

    def _extra_animals(self, frame: _Frame) -> np.ndarray:
        """(K',) how many more animals than its tracks each component of the last fit holds: its weight beyond
        its tracks' own weights (one animal's for a component no track entered), in animals, less
        `split_margin` (so unequal animals are not split for their size); with the number of animals known and
        some without a track, those go to the components with the most weight unexplained (at least half an
        animal each). Beside a robot an animal weighs less, by the part of it the robot
        masks that is not imputed."""
        cfg, typical = self.config, self._weight
        unseen = 1.0 - (cfg.impute_fraction if cfg.impute_masked else 0.0)
        shown = 1.0 - unseen * self._masked_fraction(self.mixture.means_, frame.robots)
        members, member_weight = self._component_members(frame.active)
        known = np.where(members > 0, member_weight, typical) * shown
        surplus = (self.mixture.nk_ - known) / (typical * shown)  # unexplained weight, in animals
        extra = np.maximum(np.floor(surplus + 1.0 - cfg.split_margin), 0.0)
        if cfg.animals and len(frame.active) < cfg.animals:  # animals without a track yet (a clump at start)
            accounted = len(frame.active) + int(np.count_nonzero(members == 0)) + int(extra.sum())
            while accounted < cfg.animals:
                j = int(np.argmax(surplus - extra))
                if surplus[j] - extra[j] < 0.5:
                    break
                extra[j] += 1
                accounted += 1
        return extra.astype(int)

    def _split_seeds(self, frame: _Frame, points: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """(S, 2) extra initial means where a component of the last fit holds more animals than its tracks
        (`_extra_animals`): animals touch but do not pile up (seen from above), so a component's weight counts
        them. One more: along the component's long axis; several (a clump): the centres of a weighted k-means of
        its points into all its animals, less those nearest its present seeds."""
        if self.typical_weight is None or len(self.mixture.nk_) == 0:
            return np.zeros((0, 2))
        extra = self._extra_animals(frame)
        seeds = []
        responsibility = None
        for j in np.flatnonzero(extra > 0):  # one iteration per heavy component (a few at most)
            if extra[j] == 1:
                values, vectors = np.linalg.eigh(self.mixture.covariances_[j])
                axis = vectors[:, -1] * max(np.sqrt(values[-1]), self.sigma_m)
                seeds.append(self.mixture.means_[j] + axis)
                continue
            if responsibility is None:
                responsibility = self.mixture.predict_proba(points).argmax(axis=1)
            seeds += list(self._clump_seeds(int(j), int(extra[j]), points[responsibility == j],
                                            weights[responsibility == j]))
        return np.array(seeds, dtype=float).reshape(-1, 2)

    def _clump_seeds(self, component: int, extra: int, points: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """(extra, 2) seeds for the animals of one clump beyond the seeds already in it."""
        from scipy.optimize import linear_sum_assignment
        from sklearn.cluster import KMeans

        kept = np.asarray(self.mixture.kept_)
        present = np.flatnonzero(np.asarray(self.mixture.merged_into_) == kept[component])
        count = min(len(present) + extra, len(points))
        if count <= len(present):
            return np.zeros((0, 2))
        centres = KMeans(n_clusters=count, n_init=1, random_state=0).fit(points, sample_weight=weights).cluster_centers_
        seeds = self._last_seeds[present]
        rows, cols = linear_sum_assignment(np.linalg.norm(seeds[:, None, :] - centres[None, :, :], axis=2))
        return np.delete(centres, cols, axis=0)

    # -- the frame loop --------------------------------------------------------------------------------------
    def update(self, time_s: float, points: np.ndarray, weights: np.ndarray, blobs: np.ndarray | None = None,
               robot_positions: np.ndarray | None = None) -> list[Track]:
        """`points` (N, 2) foreground bin centres and their `weights` (N,); `blobs` (B, 5): x, y, weight,
        major-axis sigma, major-axis angle (what the animal model learns from: until it has seen blobs, or
        the config gives the sizes, nothing is fitted and the tracks coast); `robot_positions` (M, 2). Returns
        every track not deleted."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        weights = np.asarray(weights, dtype=float).reshape(-1)
        blobs = np.zeros((0, 5)) if blobs is None else np.asarray(blobs, dtype=float).reshape(-1, 5)
        robots = np.zeros((0, 2)) if robot_positions is None else np.asarray(robot_positions, float).reshape(-1, 2)
        check_frame(time_s, self.time_s, points, weights, blobs, robots)
        dt_s = 0.0 if self.time_s is None else time_s - self.time_s
        self.time_s = time_s
        self._apply_due_corrections()
        self._learn(time_s, points, weights, blobs)

        self.filters.predict(dt_s)
        predicted = self.filters.estimate()[0].reshape(-1, 2)
        frame = _Frame(time_s, dt_s, robots, self.active(), predicted)
        if self.animal.ready:
            fitted = self._fit(frame, points, weights, blobs)
            if fitted is not None:
                self._assign(frame, *fitted)
        self._correct_filters(frame)
        self._learn_motion(frame)
        self._hidden_tracks(frame)
        self._end_tracks(self._life_cycle(frame))
        self._give_births(frame)
        if self.config.resolve_crossings:
            self._resolve_crossings(self.active(), time_s)
        return list(self.tracks.values())

    def _fit(self, frame: _Frame, points: np.ndarray, weights: np.ndarray,
             blobs: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Phase 1, the fit: the mixture over the foreground from the predictions and a seed per blob no
        prediction is in; components that hold more animals than their tracks get extra seeds and the frame is
        fitted again; beside a robot the masked part of each predicted animal is imputed (`_impute`). Returns,
        per kept component, the index of its seed (< number of tracks: a track's prediction) and whether it
        holds enough real foreground to be a sighting; None when there is nothing to fit."""
        cfg, predicted = self.config, frame.predicted
        seeds = np.vstack([predicted, self._birth_seeds(predicted, blobs)])
        real_points, real_weights = points, weights
        imputing = bool(cfg.impute_masked and self._occlusion is not None and len(frame.robots) and len(frame.active))
        if imputing:
            extra_points, extra_weights = self._masked_parts(predicted, frame.robots)
            imputing = len(extra_points) > 0  # (no animal predicted under a mask: no rounds to make)
            points, weights = np.vstack([points, extra_points]), np.concatenate([weights, extra_weights])
        if not (len(points) and len(seeds)):
            return None
        self._last_seeds = seeds
        self.mixture.fit(points, weights, seeds)
        members, _ = self._component_members(frame.active)
        into = np.asarray(self.mixture.merged_into_)[:len(frame.active)]
        inside = into >= 0
        frame.alone[inside] = members[np.searchsorted(np.asarray(self.mixture.kept_), into[inside])] == 1
        split = self._split_seeds(frame, points, weights)
        if len(split):  # fit again with the extra seeds (only in frames where a component holds several)
            self.mixture.fit(points, weights, np.vstack([seeds, split]))
            frame.alone[:] = False
        origin = np.asarray(self.mixture.kept_)
        if imputing:
            origin = self._impute(frame, real_points, real_weights, origin)
            real_nk = (self.mixture.predict_proba(real_points) * real_weights[:, None]).sum(axis=0) \
                if len(real_points) and len(origin) else np.zeros(len(origin))
        else:
            real_nk = self.mixture.nk_
        return origin, real_nk >= cfg.min_real_fraction * self._weight

    def _impute(self, frame: _Frame, real_points: np.ndarray, real_weights: np.ndarray,
                origin: np.ndarray) -> np.ndarray:
        """The imputation was centred on the predictions; re-centre it on the components' means and fit again
        (`impute_rounds` - 1 times), so that a sighting is where the visible part and the hidden part of one
        animal agree (the EM fixed point for an animal partly under the mask), not pulled back to the
        prediction. Returns the seed index of each kept component."""
        for _ in range(self.config.impute_rounds - 1):
            if not len(origin):
                break
            extra_points, extra_weights = self._masked_parts(self.mixture.means_, frame.robots)
            points = np.vstack([real_points, extra_points])
            weights = np.concatenate([real_weights, extra_weights])
            self.mixture.fit(points, weights, self.mixture.means_.copy())
            origin = origin[np.asarray(self.mixture.kept_)]
        return origin

    def _assign(self, frame: _Frame, origin: np.ndarray, real: np.ndarray) -> None:
        """Phase 2, the assignment: each real component to the track it corrects (`_owners`); a component no
        track takes, grown from a blob's or a split's seed and holding enough of an animal, is a birth."""
        cfg, mixture = self.config, self.mixture
        owner = self._owners(frame.predicted, real)
        for j, seed in enumerate(origin):
            if not real[j]:
                continue
            row, nk = owner[j], float(mixture.nk_[j])
            if row >= 0:
                frame.observed[row] = True
                frame.corrected[row] = mixture.means_[j]
                frame.component_weight[row] = nk
                frame.component_cov[row] = mixture.covariances_[j]
            elif seed >= len(frame.active) and nk >= cfg.birth_min_fraction * self._weight:
                frame.births.append((mixture.means_[j], nk, mixture.covariances_[j]))

    def _correct_filters(self, frame: _Frame) -> None:
        """The sightings reweight the filters. A sighting beyond birth distance of the prediction is outside
        the filter's cloud, where reweighting would keep only its edge: the filter restarts there (as for an
        animal reacquired, `_reacquire`)."""
        jump = np.linalg.norm(frame.corrected - frame.predicted, axis=1)
        for row in np.flatnonzero(frame.observed & (jump > self.config.birth_distance_lengths * self.length_m)):
            self.filters.set_position(frame.active[row].track_id, frame.corrected[row])
        self._reacquire(frame)
        if frame.observed.any():
            self.filters.update(frame.corrected, frame.observed)

    def _hidden_tracks(self, frame: _Frame) -> None:
        """Phase 3, the hidden tracks: an unseen animal beside a robot moves with it, is held in its shadow
        and kept apart from the other tracks."""
        cfg, robots = self.config, frame.robots
        robot_velocities = self._track_robots(robots, frame.dt_s)
        self._remember_relative(frame.active, frame.observed, frame.corrected, robots)
        if not len(robots):
            return
        beside = np.flatnonzero(~frame.observed & self._near_robot(frame.predicted, robots))
        if cfg.hidden_follow_robot and len(beside):
            self._follow_robots(beside, robots, robot_velocities)
        if self._occlusion is not None:
            self._into_robot_shadows(beside, robots)
        if cfg.hidden_spacing_lengths > 0 and len(beside):
            self._keep_apart(beside, frame.observed)

    def _life_cycle(self, frame: _Frame) -> list[int]:
        """Phase 4, the life cycle: each track takes its filter's estimate; a seen one is confirmed after
        `confirm_frames`, learns its own weight while alone in its component, and its confidence is how much of
        that weight it holds; an unseen one coasts, its confidence decaying, and is lost after its timeout (a
        tentative one at once). Returns the ids of the tracks that end."""
        cfg = self.config
        estimate, velocity, covariance = self.filters.estimate()
        hidden = self._near_robot(estimate.reshape(-1, 2), frame.robots)
        gone = []
        for row, track in enumerate(frame.active):
            track.position, track.velocity, track.covariance = estimate[row], velocity[row], covariance[row]
            track.hidden = bool(hidden[row]) and not frame.observed[row]
            if frame.observed[row]:
                self._seen(track, frame, row)
                continue
            track.weight = 0.0
            if track.status == TENTATIVE:
                gone.append(track.track_id)  # a birth that did not last: noise, not an animal
                continue
            track.status = COASTING
            track.confidence *= float(np.exp(-frame.dt_s / cfg.confidence_time_s))
            if frame.time_s - track.last_seen_s > (cfg.hidden_timeout_s if track.hidden else cfg.coast_timeout_s):
                track.status = LOST
                gone.append(track.track_id)
        return gone

    def _seen(self, track: Track, frame: _Frame, row: int) -> None:
        """A track its component corrected this frame."""
        track.last_seen_s = frame.time_s
        track.frames_seen += 1
        track.weight = float(frame.component_weight[row])
        track.area_m2 = float(4 * np.pi * np.sqrt(max(np.linalg.det(frame.component_cov[row]), 0.0)))
        if track.status == COASTING or (track.status == TENTATIVE and track.frames_seen >= self.config.confirm_frames):
            track.status = CONFIRMED
        if frame.alone[row]:  # its own weight, smoothed over ~10 frames
            track.own_weight = track.weight if not track.own_weight else 0.9 * track.own_weight + 0.1 * track.weight
        usual = track.own_weight or self.typical_weight or track.weight
        track.confidence = float(min(1.0, track.weight / max(usual, 1e-9)))

    def _end_tracks(self, gone: list[int]) -> None:
        """Lost tracks leave the filter bank (kept in the record); tentative ones that did not last are
        forgotten."""
        for track_id in gone:
            self._relative.pop(track_id, None)
            if self.tracks[track_id].status == TENTATIVE:
                del self.tracks[track_id]
        self.filters.remove(gone)

    def _give_births(self, frame: _Frame) -> None:
        """Phase 5, the births: each new animal starts a tentative track. With the number of animals known,
        only as many as are missing (the heaviest first), and a lost track takes a new animal back (the
        nearest first) before any new identity is made."""
        births, animals = frame.births, self.config.animals
        if animals:
            room = animals - len(self.filters)
            births = sorted(births, key=lambda birth: -birth[1])[:max(room, 0)]
            births = self._revive(births)
        for mean, nk, cov in births:
            track = Track(self.next_id, TENTATIVE, born_s=frame.time_s, last_seen_s=frame.time_s, frames_seen=1,
                          position=mean.copy(), weight=nk, covariance=cov, confidence=0.5)
            self.tracks[track.track_id] = track
            self.filters.add(track.track_id, mean)
            self.next_id += 1

    def _revive(self, births: list) -> list:
        """Lost tracks (not deleted by hand) take the new animals nearest their last positions, one each, and
        are confirmed again at once (the animal was known); returns the births left."""
        lost = [t for t in self.tracks.values() if t.status == LOST and not t.deleted]
        if not births or not lost:
            return births
        from scipy.optimize import linear_sum_assignment

        means = np.array([b[0] for b in births])
        last = np.array([t.position for t in lost])
        rows, cols = linear_sum_assignment(np.linalg.norm(last[:, None, :] - means[None, :, :], axis=2))
        for r, c in zip(rows, cols):
            track, (mean, nk, cov) = lost[r], births[c]
            track.status, track.last_seen_s, track.position, track.weight = CONFIRMED, self.time_s, mean.copy(), nk
            track.covariance, track.velocity, track.confidence = cov, np.zeros(2), 0.5
            self.filters.add(track.track_id, mean)
        return [b for i, b in enumerate(births) if i not in set(cols.tolist())]

    def _reacquire(self, frame: _Frame) -> None:
        """An animal that reappears (from behind the robot, out of a clump) near the prediction of a coasting
        track is that track's animal, not a new one: births within `reacquire_distance_lengths` of unseen
        confirmed tracks (at any distance when the number of animals is known and every one has a track) are
        given to them (nearest first, one each), their filters restarted there."""
        unseen = [row for row, track in enumerate(frame.active)
                  if not frame.observed[row] and track.status != TENTATIVE]
        if not frame.births or not unseen:
            return
        from scipy.optimize import linear_sum_assignment

        means = np.array([b[0] for b in frame.births])
        last = np.array([frame.active[row].position for row in unseen])
        distance = np.linalg.norm(last[:, None, :] - means[None, :, :], axis=2)
        full = self.config.animals and len(frame.active) >= self.config.animals
        reach = np.inf if full else self.config.reacquire_distance_lengths * self.length_m
        rows, cols = linear_sum_assignment(np.where(distance <= reach, distance, 1e12))
        taken = set()
        for r, c in zip(rows, cols):
            if distance[r, c] <= reach:
                row = unseen[r]
                frame.observed[row], frame.corrected[row] = True, means[c]
                frame.component_weight[row], frame.component_cov[row] = frame.births[c][1], frame.births[c][2]
                self.filters.set_position(frame.active[row].track_id, means[c])
                taken.add(int(c))
        frame.births = [b for i, b in enumerate(frame.births) if i not in taken]

    # -- manual corrections ----------------------------------------------------------------------------------
    def correct(self, correction: Correction) -> None:
        """Apply now if `from_s` is not in the future, else when the tracker reaches it."""
        if correction.action not in {a.value for a in CorrectionAction}:
            raise ValueError(f"correction action {correction.action!r} is not one of move, swap, delete")
        correction.action = CorrectionAction(correction.action)
        if not np.isfinite(correction.from_s):
            raise ValueError(f"correction time {correction.from_s!r} s is not a time")
        if correction.action == "move" and not np.isfinite(np.asarray(correction.position, dtype=float)).all():
            raise ValueError(f"move to {correction.position}: the position must be finite, in metres")
        for track_id in (correction.track_id, correction.other_track_id) if correction.action == "swap" else (
                correction.track_id,):
            if track_id not in self.tracks:
                raise KeyError(f"no track {track_id}; known: {sorted(self.tracks)}")
        self.corrections.append(correction)
        self._apply_due_corrections()

    def _swap_identities(self, id_a: int, id_b: int) -> None:
        """The identities follow the animals: the two tracks exchange everything but their ids."""
        track, other = self.tracks[id_a], self.tracks[id_b]
        if id_a in self.filters and id_b in self.filters:
            self.filters.swap(id_a, id_b)
        history_a, history_b = self._relative.pop(id_a, None), self._relative.pop(id_b, None)
        for track_id, history in ((id_a, history_b), (id_b, history_a)):
            if history is not None:
                self._relative[track_id] = history
        for name in ("status", "born_s", "last_seen_s", "frames_seen", "position", "velocity", "covariance",
                     "weight", "area_m2", "confidence", "hidden", "own_weight"):
            a, b = getattr(track, name), getattr(other, name)
            setattr(track, name, b)
            setattr(other, name, a)

    def _resolve_crossings(self, active: list[Track], time_s: float) -> None:
        """Two animals that touch make one blob, and the mixture may hand their identities over as they part.
        When two tracks come within `contact_distance_lengths`, their positions and velocities of the frame
        before are kept; when they are `separate_distance_lengths` apart again, each is extrapolated from those
        at constant velocity, and if the crossed assignment fits that motion better (by `crossing_margin`), the
        identities are exchanged. Only pairs; a contact lasting over `max_contact_s` is forgotten."""
        cfg = self.config
        contact, separate = cfg.contact_distance_lengths * self.length_m, cfg.separate_distance_lengths * self.length_m
        confirmed = [t for t in active if t.status in (CONFIRMED, COASTING)]
        positions = {t.track_id: t.position.copy() for t in confirmed}
        before = self._previous_state
        self._previous_state = {t.track_id: (t.position.copy(), t.velocity.copy(), time_s) for t in confirmed}
        for pair in list(self._contacts):
            a, b = pair
            if a not in positions or b not in positions or time_s - self._contacts[pair][2] > cfg.max_contact_s:
                del self._contacts[pair]
                continue
            if np.linalg.norm(positions[a] - positions[b]) < separate:
                continue
            (pa, va), (pb, vb), t0 = self._contacts.pop(pair)
            expect_a, expect_b = pa + va * (time_s - t0), pb + vb * (time_s - t0)
            keep = np.linalg.norm(positions[a] - expect_a) + np.linalg.norm(positions[b] - expect_b)
            crossed = np.linalg.norm(positions[a] - expect_b) + np.linalg.norm(positions[b] - expect_a)
            if crossed < cfg.crossing_margin * keep:
                self._swap_identities(a, b)
                self.crossings_resolved += 1
        in_contact = {i for pair in self._contacts for i in pair}
        ids = sorted(positions)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                if a in in_contact or b in in_contact or a not in before or b not in before:
                    continue
                if np.linalg.norm(positions[a] - positions[b]) < contact:
                    (pa, va, t0), (pb, vb, _) = before[a], before[b]
                    self._contacts[(a, b)] = ((pa, va), (pb, vb), t0)
                    in_contact |= {a, b}

    def _apply_due_corrections(self) -> None:
        now = self.time_s if self.time_s is not None else -np.inf
        due = [c for c in self.corrections if c.from_s <= now]
        self.corrections = [c for c in self.corrections if c.from_s > now]
        for c in due:
            unknown = [i for i in ((c.track_id, c.other_track_id) if c.action == "swap" else (c.track_id,))
                       if i not in self.tracks]
            if unknown:  # only offline, where corrections are queued before their tracks exist
                self.refused_corrections.append((c, f"no track {unknown[0]} at {now:.3f} s"))
                continue
            track = self.tracks[c.track_id]
            if c.action == "move":
                if c.track_id in set(int(i) for i in self.filters.ids):
                    self.filters.set_position(c.track_id, np.asarray(c.position, dtype=float))
                self._relative.pop(c.track_id, None)  # a jump, not the chick's motion
                track.position = np.asarray(c.position, dtype=float)
            elif c.action == "swap":
                self._swap_identities(c.track_id, c.other_track_id)
            else:
                track.status, track.deleted = LOST, True
                if c.track_id in set(int(i) for i in self.filters.ids):
                    self.filters.remove([c.track_id])
                self._relative.pop(c.track_id, None)
