"""The chick tracker: one particle filter per chick predicts where it will be; the predictions seed a
variational Bayesian Gaussian mixture over the frame's foreground points; the mixture corrects the positions
and prunes the components that no data supports; the components go to the tracks by a Hungarian assignment on
their distance from the predictions; the corrections reweight the filters, or restart a filter whose sighting
is outside its cloud (DESIGN.md, after the paper's section V).

Around that loop, the life of a track:
- birth: foreground far from every prediction (a chick enters the view, or the first frame) seeds a new
  component; a component that survives starts a tentative track, confirmed after `confirm_frames` frames;
- a component holding more than one chick's weight gets extra seeds and the frame is fitted again, so a
  dense group can split again;
- a chick pressed against a robot is partly under the detector's robot mask: the masked part of its predicted
  body is imputed (added as pseudo-foreground), and a component there splits at the weight chicks show there;
- a chick hidden by the robot (its prediction near a robot, its component pruned) keeps its identity for
  `hidden_timeout_s`; its filter moves with the robot (chicks pressed against it follow it) and is held in
  the robot's shadow; elsewhere an unseen chick coasts for `coast_timeout_s`, then is lost (kept in the
  record, no longer predicted);
- a confidence per track: how much of a chick's usual foreground its component holds, decaying while it
  coasts.
Manual corrections (move a track, swap two identities, delete one) apply from a given time on.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from poulbot.tracking.occlusion import RobotOcclusion
from poulbot.tracking.particle_filter import ParticleFilterBank
from poulbot.tracking.vbgmm import VBGMM

TENTATIVE, CONFIRMED, COASTING, LOST = 0, 1, 2, 3  # poulbot_msgs/TrackedChick STATUS_*

# The grid on which a masked chick's hidden part is imputed, for a 2 cm prior sigma (scaled with it), and each
# node's share of the chick: the Gaussian's density times the node's cell (the shares sum to ~1).
_IMPUTE_GRID = np.stack(np.meshgrid(np.arange(-3, 4) * 0.02, np.arange(-3, 4) * 0.02), axis=-1).reshape(-1, 2)
_IMPUTE_DENSITY = np.exp(-0.5 * np.sum(_IMPUTE_GRID ** 2, axis=1) / 0.02 ** 2) / (2 * np.pi * 0.02 ** 2) * 0.02 ** 2


@dataclass
class TrackerConfig:
    chick_sigma_m: float = 0.02  # a chick's spread as a Gaussian on the floor (its prior)
    birth_distance_m: float = 0.06  # foreground farther than this from every prediction seeds a new chick
    birth_min_fraction: float = 0.3  # a new chick's component must hold this much of a usual chick's weight
    split_margin: float = 0.6  # a blob holding (predicted chicks + this) chicks' weight gets another seed
    confirm_frames: int = 3
    coast_timeout_s: float = 3.0
    hidden_timeout_s: float = 30.0  # while the prediction is under or beside a robot
    robot_radius_m: float = 0.085
    hidden_margin_m: float = 0.08  # a prediction this close to a robot's body (or its shadow) may be hidden by it
    max_jump_m: float = 0.15  # a correction farther than this from the prediction is not taken as this chick
    reacquire_distance_m: float = 0.2  # a new chick this close to an unseen track's last position is that chick
    # Where the camera is (x, y, z in the arena frame), so that a chick hidden by a robot is looked for in the
    # robot's shadow (None: not used); the heights of a chick's back and of the robot's top.
    camera_position_m: tuple[float, float, float] | None = None
    chick_height_m: float = 0.04
    robot_height_m: float = 0.166
    # A chick unseen beside a robot follows it: imprinted chicks press close to the robot and stay in its shadow
    # as it moves (on the simulator, over 3-10 s hidden, the robot's displacement since the chick vanished
    # predicts the chick's within a median 3.6 cm; the chick's own last velocity, 29 cm). Its particles take
    # `hidden_follow_fraction` of the robot's velocity: a chick beside a moving robot trails it (on the simulator,
    # the chicks in view within 16.5 cm of a robot moving faster than 3 cm/s keep a mean 0.86, median 0.89 of its
    # velocity along it), and as the robot draws ahead its body pushes the lagging particles round the bumper, as
    # it pushes the chick. With 10 chicks, 40 development minutes x 3 filter seeds: 128 switches at 1.0, 117 at
    # 0.9, 110 at 0.85, 112 at 0.8, 136 at 0.75; on 40 held-out minutes x 3: 140 at 1.0, 119 at 0.85, 109 at 0.8;
    # on 40 fresh minutes (seeds 81-120, not used for any choice) x 3: 103 at 0.8. Below 0.8 it soon gets worse:
    # measure it on real chicks the same way (their velocity projected on the robot's, over its speed squared)
    # rather than guess low. The particles get `hidden_speed_sigma_mps` of their own speed, plus the chick's
    # motion relative to the robot over the last `hidden_relative_window_s` it was seen, fading with time
    # constant `hidden_relative_time_s` (0: not used): chicks lag or close in on the robot for a while after it
    # hides them (at 1-2 s hidden, the robot's displacement alone misses by a median 2.1 cm, with the relative
    # motion fading over 1 s, 1.3 cm).
    # Off by default: with 10 chicks, 2.5 s gave 247 switches against 264 over 40 development minutes x 6 filter
    # seeds, but 150 against 140 over 40 held-out minutes x 3 (5 s: 181 against 128 on development minutes).
    hidden_follow_robot: bool = True
    hidden_follow_fraction: float = 0.8
    hidden_speed_sigma_mps: float = 0.01
    hidden_relative_window_s: float = 1.0
    hidden_relative_time_s: float = 0.0
    robot_velocity_time_s: float = 0.3  # the robots' velocities are smoothed over about this time
    # A chick pressed against a robot is partly under the robot's mask (needs camera_position_m): the masked part
    # of each chick predicted there is added to the frame as pseudo-foreground, worth `impute_fraction` of a
    # whole chick's weight spread over its prior Gaussian, so that the mixture neither hands the visible sliver to
    # a neighbour (nor merges the two) nor pulls its centre off the robot. A component with less than
    # `min_real_fraction` of a chick's weight in real foreground is not a sighting (a chick wholly hidden).
    impute_masked: bool = True
    impute_fraction: float = 0.7
    min_real_fraction: float = 0.1
    # Rounds of imputation: the first centres the masked part on the predictions, each further one on the
    # components just fitted, and fits again (see `update`).
    impute_rounds: int = 3
    # Two chicks cannot overlap: an unseen chick beside a robot keeps this far from every other track (a
    # chick's width; 0: not applied). Without it, hidden tracks pile onto one another or onto a visible mate,
    # and come out of the shadow swapped.
    hidden_spacing_m: float = 0.06
    resolve_crossings: bool = False  # exchange identities after a contact when the motion says so (see below)
    contact_distance_m: float = 0.04  # two tracks this close are in contact
    separate_distance_m: float = 0.06  # ... and apart again beyond this
    crossing_margin: float = 0.5  # the crossed assignment must fit the motion this much better
    max_contact_s: float = 1.0  # a longer contact is forgotten (the velocities before it no longer tell)
    confidence_time_s: float = 2.0  # confidence decays with this time constant while coasting


@dataclass
class Track:
    track_id: int
    status: int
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


@dataclass
class Correction:
    action: str  # "move", "swap", "delete"
    from_s: float
    track_id: int
    other_track_id: int = -1
    position: tuple[float, float] = (np.nan, np.nan)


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
    robots' positions and returns the tracks; `correct` applies a manual correction."""

    def __init__(self, config: TrackerConfig | None = None, mixture: VBGMM | None = None,
                 filters: ParticleFilterBank | None = None):
        # `is None`, not `or`: an empty filter bank has len 0, so it is falsy.
        self.config = config if config is not None else TrackerConfig()
        self.mixture = mixture if mixture is not None else VBGMM(chick_sigma_m=self.config.chick_sigma_m)
        self.filters = filters if filters is not None else ParticleFilterBank()
        self.tracks: dict[int, Track] = {}  # every track ever made, lost ones included
        self.next_id = 0
        self.time_s: float | None = None
        self.typical_weight: float | None = None  # a lone chick's foreground weight, learnt as it goes
        self.corrections: list[Correction] = []
        self.refused_corrections: list[tuple[Correction, str]] = []
        self._previous_state: dict[int, tuple] = {}
        self._contacts: dict[tuple[int, int], tuple] = {}
        self.crossings_resolved = 0
        self._robots: np.ndarray = np.zeros((0, 2))  # the robots' positions and smoothed velocities last frame
        self._robot_velocities: np.ndarray = np.zeros((0, 2))
        # Per track, (time, position relative to the nearest robot) while seen, over `hidden_relative_window_s`.
        self._relative: dict[int, deque] = {}
        self._occlusion = None
        if self.config.camera_position_m is not None:
            # The detector masks 1 mm beyond the robot's radius.
            self._occlusion = RobotOcclusion(tuple(self.config.camera_position_m), self.config.robot_radius_m + 0.001,
                                             self.config.robot_height_m, self.config.chick_height_m)

    # -- helpers ---------------------------------------------------------------------------------------------
    def active(self) -> list[Track]:
        """Tracks with a filter, in the filter bank's row order."""
        return [self.tracks[int(i)] for i in self.filters.ids]

    def _near_robot(self, positions: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """(K,) which `positions` are within `hidden_margin_m` of a robot's body or, the camera's position
        known, of its shadow (which reaches ~10 cm past the body on the side away from the camera)."""
        if len(robots) == 0 or len(positions) == 0:
            return np.zeros(len(positions), dtype=bool)
        distance = np.linalg.norm(positions[:, None, :] - robots[None, :, :], axis=2)
        near = np.any(distance < self.config.robot_radius_m + self.config.hidden_margin_m, axis=1)
        if self._occlusion is not None:
            _, _, top, top_radius = self._occlusion.discs(robots)
            to_top = np.linalg.norm(positions[:, None, :] - top[None, :, :], axis=2) - top_radius[None, :]
            near |= np.any(to_top < self.config.hidden_margin_m, axis=1)
        return near

    def _birth_seeds(self, predicted: np.ndarray, blobs: np.ndarray) -> np.ndarray:
        """(B, 2) extra initial means: the centre of each blob with no prediction in it (a chick comes into
        view, or the first frame)."""
        if len(blobs) == 0:
            return np.zeros((0, 2))
        if len(predicted) == 0:
            return blobs[:, :2].copy()
        radius = np.maximum(2.0 * blobs[:, 3], self.config.birth_distance_m)
        distance = np.linalg.norm(blobs[:, None, :2] - predicted[None, :, :], axis=2)
        return blobs[~np.any(distance < radius[:, None], axis=1), :2].copy()

    def _into_robot_shadows(self, rows: np.ndarray, robots: np.ndarray) -> None:
        """Negative information: an unseen chick beside a robot is where the robot hides the floor from the
        camera. That is the robot's top disc projected from the camera onto the chicks' height (a disc a
        little bigger than the robot, pushed away from the camera), less the robot's own body, which the chick
        cannot be in. The filters' particles that fall outside it are moved to its nearest point."""
        if len(rows) == 0:
            return
        cfg = self.config
        cloud = self.filters.particles[rows, :, :2]  # (h, P, 2)
        nearest = np.linalg.norm(cloud.mean(axis=1)[:, None, :] - robots[None, :, :], axis=2).argmin(axis=1)
        robot = robots[nearest][:, None, :]  # (h, 1, 2)
        _, _, shadow, shadow_radius = self._occlusion.discs(robots[nearest])  # the top rings
        shadow, shadow_radius = shadow[:, None, :], shadow_radius[:, None, None]
        body = cfg.robot_radius_m + 1.5 * cfg.chick_sigma_m  # a chick's centre keeps this far from the robot's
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
        """The clouds of the unseen chicks `rows` move out of overlap with every other track: each by the
        missing part of `hidden_spacing_m`, along the line between the two clouds' means. Two unseen tracks
        share the move; a seen one stays where its sighting put it."""
        gap = self.config.hidden_spacing_m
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
            same = distance[np.arange(len(robots)), nearest] < self.config.robot_radius_m
            keep = float(np.exp(-dt_s / max(self.config.robot_velocity_time_s, 1e-9)))
            measured = (robots - self._robots[nearest]) / dt_s
            velocities[same] = keep * self._robot_velocities[nearest[same]] + (1.0 - keep) * measured[same]
        self._robots, self._robot_velocities = robots.copy(), velocities
        return velocities

    def _follow_robots(self, rows: np.ndarray, robots: np.ndarray, velocities: np.ndarray) -> None:
        """The particles of the unseen chicks `rows` beside a robot take `hidden_follow_fraction` of the nearest
        robot's velocity, plus the chick's fading velocity relative to the robot (`_relative_velocity`), each
        with a little of its own (`hidden_speed_sigma_mps`), for the next prediction."""
        cloud = self.filters.particles[rows]
        nearest = np.linalg.norm(cloud[:, :, :2].mean(axis=1)[:, None, :] - robots[None, :, :], axis=2).argmin(axis=1)
        own = self.config.hidden_speed_sigma_mps * self.filters.rng.standard_normal(cloud[:, :, 2:].shape)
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
        """Pseudo-foreground (points (N, 2), weights (N,)) for the parts of the chicks predicted beside a robot
        that its mask hides: a 7 x 7 grid at 2 cm (+-3 prior sigmas) around each prediction, the hidden nodes
        weighted by the chick's prior Gaussian."""
        cfg = self.config
        # Beyond this no part of a chick can be under the mask.
        reach = cfg.robot_radius_m * 1.3 + 3.0 * cfg.chick_sigma_m
        near = np.linalg.norm(predicted[:, None, :] - robots[None, :, :], axis=2).min(axis=1) < reach
        if not near.any():
            return np.zeros((0, 2)), np.zeros(0)
        points = self._chick_nodes(predicted[near])
        hidden = self._occlusion.hidden(points, robots)
        weights = cfg.impute_fraction * self.typical_weight * np.broadcast_to(_IMPUTE_DENSITY, hidden.shape)
        return points[hidden], weights[hidden]

    def _owners(self, predicted: np.ndarray, real: np.ndarray) -> np.ndarray:
        """For each kept component (`real`: which of them are sightings), the row of the track it corrects
        (-1: none). Each track takes at most one component and each component at most one track, the pairs
        chosen to minimise the total distance from the predictions (Hungarian method), within `max_jump_m`.
        Not simply the track whose prediction seeded the component: a component grown from a split seed can
        end on a chick whose own track's component slid off it, and is then that track's sighting, not a
        newcomer's."""
        cfg = self.config
        owner = np.full(len(self.mixture.kept_), -1)
        if len(predicted) == 0 or len(owner) == 0:
            return owner
        from scipy.optimize import linear_sum_assignment

        distance = np.linalg.norm(predicted[:, None, :] - self.mixture.means_[None, :, :], axis=2)
        allowed = (distance <= cfg.max_jump_m) & real[None, :]
        rows, cols = linear_sum_assignment(np.where(allowed, distance, 1e6))
        chosen = allowed[rows, cols]
        owner[cols[chosen]] = rows[chosen]
        return owner

    def _masked_fraction(self, centres: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """(K,) the fraction of a chick (its prior Gaussian) at each of `centres` (K, 2) that a robot's mask hides."""
        if self._occlusion is None or len(robots) == 0 or len(centres) == 0:
            return np.zeros(len(centres))
        return self._occlusion.hidden(self._chick_nodes(centres), robots) @ _IMPUTE_DENSITY

    def _chick_nodes(self, centres: np.ndarray) -> np.ndarray:
        """(K, 49, 2) the imputation grid around each of `centres` (K, 2), scaled to the prior's sigma."""
        return centres[:, None, :] + _IMPUTE_GRID[None] * (self.config.chick_sigma_m / 0.02)

    def _split_seeds(self, robots: np.ndarray) -> np.ndarray:
        """(S, 2) extra initial means where the last fit holds more than one chick in one component: chicks
        touch but do not pile up (seen from above), so a component's weight counts its chicks; each whole
        chick's weight beyond the first (less `split_margin`) is one more seed, along the component's long
        axis, so a dense group splits again. Beside a robot a chick weighs less, by the part of it the robot
        masks that is not imputed."""
        typical = self.typical_weight
        if typical is None or len(self.mixture.nk_) == 0:
            return np.zeros((0, 2))
        cfg = self.config
        unseen = 1.0 - (cfg.impute_fraction if cfg.impute_masked else 0.0)
        typical = typical * (1.0 - unseen * self._masked_fraction(self.mixture.means_, robots))
        extra = np.floor(self.mixture.nk_ / typical - self.config.split_margin).astype(int)
        seeds = []
        for j in np.flatnonzero(extra > 0):  # one iteration per heavy component (a few at most)
            values, vectors = np.linalg.eigh(self.mixture.covariances_[j])
            axis = vectors[:, -1] * max(np.sqrt(values[-1]), self.config.chick_sigma_m)
            for k in range(int(extra[j])):
                seeds.append(self.mixture.means_[j] + (k // 2 + 1) * (axis if k % 2 == 0 else -axis))
        return np.array(seeds, dtype=float).reshape(-1, 2)

    # -- the frame loop --------------------------------------------------------------------------------------
    def update(self, time_s: float, points: np.ndarray, weights: np.ndarray, blobs: np.ndarray | None = None,
               robot_positions: np.ndarray | None = None) -> list[Track]:
        """`points` (N, 2) foreground bin centres and their `weights` (N,); `blobs` (B, 5): x, y, weight,
        major-axis sigma, major-axis angle; `robot_positions` (M, 2). Returns every track not deleted."""
        cfg = self.config
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        weights = np.asarray(weights, dtype=float).reshape(-1)
        blobs = np.zeros((0, 5)) if blobs is None else np.asarray(blobs, dtype=float).reshape(-1, 5)
        robots = np.zeros((0, 2)) if robot_positions is None else np.asarray(robot_positions, float).reshape(-1, 2)
        check_frame(time_s, self.time_s, points, weights, blobs, robots)
        dt_s = 0.0 if self.time_s is None else time_s - self.time_s
        self.time_s = time_s
        self._apply_due_corrections()

        self.filters.predict(dt_s)
        active = self.active()
        predicted, _, _ = self.filters.estimate()
        predicted = predicted.reshape(-1, 2)
        seeds = np.vstack([predicted, self._birth_seeds(predicted, blobs)])
        observed = np.zeros(len(active), dtype=bool)
        corrected = predicted.copy()
        component_weight = np.zeros(len(active))
        component_cov = np.zeros((len(active), 2, 2))
        births = []
        real_points, real_weights = points, weights
        if cfg.impute_masked and self._occlusion is not None and len(robots) and len(active) and self.typical_weight:
            extra_points, extra_weights = self._masked_parts(predicted, robots)
            points, weights = np.vstack([points, extra_points]), np.concatenate([weights, extra_weights])
        if len(points) and len(seeds):
            self.mixture.fit(points, weights, seeds)
            split = self._split_seeds(robots)
            if len(split):  # fit again with the extra seeds (only in frames where a component holds several)
                self.mixture.fit(points, weights, np.vstack([seeds, split]))
            origin = np.asarray(self.mixture.kept_)
            if len(points) != len(real_points):
                # The imputation was centred on the predictions; re-centre it on the components' means and fit
                # again, so that a sighting is where the visible part and the hidden part of one chick agree
                # (the EM fixed point for a chick partly under the mask), not pulled back to the prediction.
                for _ in range(cfg.impute_rounds - 1):
                    if not len(origin):
                        break
                    extra_points, extra_weights = self._masked_parts(self.mixture.means_, robots)
                    points = np.vstack([real_points, extra_points])
                    weights = np.concatenate([real_weights, extra_weights])
                    centres = self.mixture.means_.copy()
                    self.mixture.fit(points, weights, centres)
                    origin = origin[np.asarray(self.mixture.kept_)]
            real_nk = self.mixture.nk_
            if len(points) != len(real_points) and len(self.mixture.kept_):
                real_nk = (self.mixture.predict_proba(real_points) * real_weights[:, None]).sum(axis=0) \
                    if len(real_points) else np.zeros(len(self.mixture.kept_))
            real = real_nk >= cfg.min_real_fraction * (self.typical_weight or 0.0)
            owner = self._owners(predicted, real)
            for j, seed in enumerate(origin):
                mean, nk = self.mixture.means_[j], float(self.mixture.nk_[j])
                if not real[j]:
                    continue
                row = owner[j]
                if row >= 0:
                    observed[row] = True
                    corrected[row] = mean
                    component_weight[row] = nk
                    component_cov[row] = self.mixture.covariances_[j]
                elif seed >= len(active) and (self.typical_weight is None
                                              or nk >= cfg.birth_min_fraction * self.typical_weight):
                    births.append((mean, nk, self.mixture.covariances_[j]))

        # A sighting beyond birth distance of the prediction is outside the filter's cloud, where reweighting
        # would keep only its edge: the filter restarts there (as for a chick reacquired below).
        for row in np.flatnonzero(observed & (np.linalg.norm(corrected - predicted, axis=1) > cfg.birth_distance_m)):
            self.filters.set_position(active[row].track_id, corrected[row])
        births = self._reacquire(births, active, observed, corrected, component_weight, component_cov)
        if observed.any():
            self.filters.update(corrected, observed)
        robot_velocities = self._track_robots(robots, dt_s)
        self._remember_relative(active, observed, corrected, robots)
        if len(robots):
            beside = np.flatnonzero(~observed & self._near_robot(predicted, robots))
            if cfg.hidden_follow_robot and len(beside):
                self._follow_robots(beside, robots, robot_velocities)
            if self._occlusion is not None:
                self._into_robot_shadows(beside, robots)
            if cfg.hidden_spacing_m > 0 and len(beside):
                self._keep_apart(beside, observed)
        estimate, velocity, covariance = self.filters.estimate()
        hidden = self._near_robot(estimate.reshape(-1, 2), robots)
        lone = []
        gone = []
        for row, track in enumerate(active):
            track.position, track.velocity, track.covariance = estimate[row], velocity[row], covariance[row]
            track.hidden = bool(hidden[row]) and not observed[row]
            if observed[row]:
                track.last_seen_s = time_s
                track.frames_seen += 1
                track.weight = component_weight[row]
                track.area_m2 = float(4 * np.pi * np.sqrt(max(np.linalg.det(component_cov[row]), 0.0)))
                if track.status == TENTATIVE and track.frames_seen >= cfg.confirm_frames:
                    track.status = CONFIRMED
                elif track.status == COASTING:
                    track.status = CONFIRMED
                if track.status == CONFIRMED:
                    lone.append(track.weight)
                typical = self.typical_weight or track.weight
                track.confidence = float(min(1.0, track.weight / max(typical, 1e-9)))
            else:
                track.weight = 0.0
                unseen_s = time_s - track.last_seen_s
                if track.status == TENTATIVE:
                    gone.append(track.track_id)  # a birth that did not last: noise, not a chick
                    continue
                track.status = COASTING
                track.confidence *= float(np.exp(-dt_s / cfg.confidence_time_s))
                if unseen_s > (cfg.hidden_timeout_s if track.hidden else cfg.coast_timeout_s):
                    track.status = LOST
                    gone.append(track.track_id)
        if lone:
            # The usual weight of one chick: the median over confirmed tracks, smoothed over frames.
            median = float(np.median(lone))
            self.typical_weight = median if self.typical_weight is None else 0.9 * self.typical_weight + 0.1 * median
        for track_id in gone:
            self._relative.pop(track_id, None)
            if self.tracks[track_id].status == TENTATIVE:
                del self.tracks[track_id]
        self.filters.remove([t for t in gone])
        for mean, nk, cov in births:
            track = Track(self.next_id, TENTATIVE, born_s=time_s, last_seen_s=time_s, frames_seen=1,
                          position=mean.copy(), weight=nk, covariance=cov, confidence=0.5)
            self.tracks[track.track_id] = track
            self.filters.add(track.track_id, mean)
            self.next_id += 1
        if cfg.resolve_crossings:
            self._resolve_crossings(self.active(), time_s)
        return [t for t in self.tracks.values()]

    def _reacquire(self, births, active, observed, corrected, component_weight, component_cov) -> list:
        """A chick that reappears (from behind the robot, out of a clump) near the prediction of a coasting
        track is that track's chick, not a new one: births within `reacquire_distance_m` of unseen confirmed
        tracks are given to them (nearest first, one each), their filters restarted there. Returns the births
        left."""
        unseen = [row for row, track in enumerate(active) if not observed[row] and track.status != TENTATIVE]
        if not births or not unseen:
            return births
        from scipy.optimize import linear_sum_assignment

        means = np.array([b[0] for b in births])
        last = np.array([active[row].position for row in unseen])
        distance = np.linalg.norm(last[:, None, :] - means[None, :, :], axis=2)
        reach = self.config.reacquire_distance_m
        rows, cols = linear_sum_assignment(np.where(distance <= reach, distance, 1e6))
        taken = set()
        for r, c in zip(rows, cols):
            if distance[r, c] <= reach:
                row = unseen[r]
                observed[row], corrected[row] = True, means[c]
                component_weight[row], component_cov[row] = births[c][1], births[c][2]
                self.filters.set_position(active[row].track_id, means[c])
                taken.add(int(c))
        return [b for i, b in enumerate(births) if i not in taken]

    # -- manual corrections ----------------------------------------------------------------------------------
    def correct(self, correction: Correction) -> None:
        """Apply now if `from_s` is not in the future, else when the tracker reaches it."""
        if correction.action not in ("move", "swap", "delete"):
            raise ValueError(f"correction action {correction.action!r} is not one of move, swap, delete")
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
                     "weight", "area_m2", "confidence", "hidden"):
            a, b = getattr(track, name), getattr(other, name)
            setattr(track, name, b)
            setattr(other, name, a)

    def _resolve_crossings(self, active: list[Track], time_s: float) -> None:
        """Two animals that touch make one blob, and the mixture may hand their identities over as they part.
        When two tracks come within `contact_distance_m`, their positions and velocities of the frame before
        are kept; when they are `separate_distance_m` apart again, each is extrapolated from those at constant
        velocity, and if the crossed assignment fits that motion better (by `crossing_margin`), the
        identities are exchanged. Only pairs; a contact lasting over `max_contact_s` is forgotten."""
        cfg = self.config
        confirmed = [t for t in active if t.status in (CONFIRMED, COASTING)]
        positions = {t.track_id: t.position.copy() for t in confirmed}
        before = self._previous_state
        self._previous_state = {t.track_id: (t.position.copy(), t.velocity.copy(), time_s) for t in confirmed}
        for pair in list(self._contacts):
            a, b = pair
            if a not in positions or b not in positions or time_s - self._contacts[pair][2] > cfg.max_contact_s:
                del self._contacts[pair]
                continue
            if np.linalg.norm(positions[a] - positions[b]) < cfg.separate_distance_m:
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
                if np.linalg.norm(positions[a] - positions[b]) < cfg.contact_distance_m:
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
                track.status = LOST
                if c.track_id in set(int(i) for i in self.filters.ids):
                    self.filters.remove([c.track_id])
                self._relative.pop(c.track_id, None)
