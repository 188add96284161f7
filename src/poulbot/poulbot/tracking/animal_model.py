"""What one animal looks like to the detector, learnt from the footage: its foreground weight and its shape.

Every size the tracker uses (the mixture's prior, split and merge thresholds, gates, particle noise) is a
fraction or multiple of this model, so the same settings track chicks in metres and fish in pixels.

Estimate, from the blobs the detector reports (each frame's connected foreground):
- weight: the first estimate, with the number of animals N known, is the first frame's total blob weight / N,
  so a group that starts in one clump is weighed right from the first frame; with N unknown, the mode of the
  first frame's blob weights, each blob counted by its weight (specks of debris do not outvote the animals).
  Then each blob's weight divided by the number of animals it holds at the current estimate (at least one), the
  median of those over the last `memory_s` seconds: a clump of k animals counts as k animals of its weight / k,
  and animals hidden for a while (behind a robot) do not bias it as a total / N would. Blobs under a fraction of
  an animal are left out (wings, debris). Without N, a group that starts in one clump is weighed as one animal
  and stays so (the animals that leave it look like debris beside it): give N for such footage.
- shape: the weighted covariance of the foreground points nearest each blob judged single (its weight within
  `single_range` of one animal's), the median of their eigenvalues over the window: `major_sigma`,
  `minor_sigma`. Derived: `length` = 4 major sigmas (a uniform ellipse of semi-axis a has sigma a / 2) and
  `sigma` = sqrt(major * minor), the isotropic spread of one animal.
  Until a lone animal is seen (N known, a group in one clump), its shape is a disc of the area its weight
  covers (the points are bins on a grid holding pixels: their spacing and fullest bins give a pixel's area).
The window forgets: an animal that grows from day to day is followed. Never from the first track alone.

Given sizes win: `weight` > 0 fixes the weight, `length` > 0 fixes the body length (the minor sigma then keeps
the learnt aspect, or is taken equal to the major one until something is learnt); 0 means learn.
"""
from __future__ import annotations

from collections import deque

import numpy as np

# Blob weights are binned in ln-weight steps of this width for the mode (one animal varies by ~10 % in weight
# from frame to frame as it bends and its edge pixels come and go).
_LOG_BIN = 0.1


def blob_moments(points: np.ndarray, weights: np.ndarray, centres: np.ndarray,
                 reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weight (B,) and covariance (B, 2, 2) of the points nearest each blob centre (B, 2) within `reach` (B,)."""
    count = len(centres)
    if count == 0 or len(points) == 0:
        return np.zeros(count), np.zeros((count, 2, 2))
    d2 = np.sum((points[:, None, :] - centres[None, :, :]) ** 2, axis=2)
    nearest = d2.argmin(axis=1)
    w = np.where(d2[np.arange(len(points)), nearest] <= reach[nearest] ** 2, weights, 0.0)
    total = np.bincount(nearest, w, count)
    safe = np.maximum(total, 1e-12)
    mean = np.column_stack([np.bincount(nearest, w * points[:, i], count) for i in range(2)]) / safe[:, None]
    offset = points - mean[nearest]
    cov = np.empty((count, 2, 2))
    cov[:, 0, 0] = np.bincount(nearest, w * offset[:, 0] ** 2, count) / safe
    cov[:, 1, 1] = np.bincount(nearest, w * offset[:, 1] ** 2, count) / safe
    cov[:, 0, 1] = cov[:, 1, 0] = np.bincount(nearest, w * offset[:, 0] * offset[:, 1], count) / safe
    return total, cov


class AnimalModel:
    """One animal's foreground `weight_`, `major_sigma_`, `minor_sigma_` (camera units: m or px), learnt from the
    blobs by `update`; `ready` once both weight and shape are known (see the module doc)."""

    def __init__(self, animals: int = 0, weight: float = 0.0, length: float = 0.0, memory_s: float = 30.0,
                 single_range: tuple[float, float] = (0.7, 1.4), noise_fraction: float = 0.25,
                 shape_every: int = 3):
        if animals < 0 or weight < 0 or length < 0 or not memory_s > 0:
            raise ValueError(f"animals ({animals}), weight ({weight}) and length ({length}) must be >= 0 and "
                             f"memory_s ({memory_s}) > 0")
        self.animals = int(animals)
        self.given_weight = float(weight)
        self.given_length = float(length)
        self.memory_s = float(memory_s)
        self.single_range = (float(single_range[0]), float(single_range[1]))
        self.noise_fraction = float(noise_fraction)  # blobs below this fraction of an animal are not animals
        self.shape_every = int(shape_every)  # frames between measurements once the model is ready
        self._weights: deque = deque()  # (time, weight sample)
        self._shapes: deque = deque()  # (time, major variance, minor variance)
        self._frames = 0
        self.weight_: float | None = self.given_weight or None
        self._major_var: float | None = None
        self._minor_var: float | None = None

    # -- results -----------------------------------------------------------------------------------------------
    @property
    def ready(self) -> bool:
        return self.weight_ is not None and self.major_sigma_ is not None

    @property
    def major_sigma_(self) -> float | None:
        if self.given_length:
            return self.given_length / 4.0
        return None if self._major_var is None else float(np.sqrt(self._major_var))

    @property
    def minor_sigma_(self) -> float | None:
        major = self.major_sigma_
        if major is None:
            return None
        if self._major_var is None or self._minor_var is None:  # learnt together
            return major  # a given length, nothing learnt yet: taken round
        return major * float(np.sqrt(self._minor_var / self._major_var))

    @property
    def length_(self) -> float | None:
        """Body length: four major-axis sigmas."""
        major = self.major_sigma_
        return None if major is None else 4.0 * major

    @property
    def sigma_(self) -> float | None:
        """The isotropic spread of one animal, sqrt(major sigma x minor sigma)."""
        major, minor = self.major_sigma_, self.minor_sigma_
        return None if major is None or minor is None else float(np.sqrt(major * minor))

    def animals_in(self, weight) -> np.ndarray:
        """How many animals' weight `weight` holds (not rounded)."""
        return np.asarray(weight, dtype=float) / (self.weight_ or np.inf)

    # -- learning ----------------------------------------------------------------------------------------------
    def update(self, time_s: float, points: np.ndarray, weights: np.ndarray, blobs: np.ndarray) -> bool:
        """Take one frame's blobs (B, 5: x, y, weight, major sigma, angle) and foreground points; returns whether
        the model changed. A blob weighs what the foreground points nearest it weigh (what the mixture sees:
        the detector's blob may be an opened, smaller mask). Every frame until the model is ready, then every
        `shape_every` frames."""
        self._frames += 1
        if len(blobs) == 0 or (self.ready and self._frames % self.shape_every):
            return False
        before = (self.weight_, self._major_var, self._minor_var)
        # The points of one blob lie within a few of its major sigmas; its neighbours' points go to them.
        total, cov = blob_moments(points, weights, blobs[:, :2], 3.0 * blobs[:, 3] + 1e-12)
        seen = total > 0
        if not seen.any():
            return False
        total, cov = total[seen], cov[seen]
        if not self.given_weight:
            self._learn_weight(time_s, total)
        if self.weight_ is not None:
            self._learn_shape(time_s, total, cov)
        if self._major_var is None and self.weight_ is not None and self.animals:
            self._shape_from_area(points, weights)
        return (self.weight_, self._major_var, self._minor_var) != before

    def _learn_weight(self, time_s: float, blob_weights: np.ndarray) -> None:
        if self.weight_ is None:  # the first frame
            samples = np.array([blob_weights.sum() / self.animals if self.animals else _log_mode(blob_weights, True)])
        else:
            blob_weights = blob_weights[blob_weights >= self.noise_fraction * self.weight_]
            samples = blob_weights / np.maximum(1.0, np.round(blob_weights / self.weight_))
        if not len(samples):
            return
        self._weights.append((time_s, samples))
        _forget(self._weights, time_s - self.memory_s)
        self.weight_ = float(np.median(np.concatenate([s for _, s in self._weights])))

    def _learn_shape(self, time_s: float, blob_weights: np.ndarray, cov: np.ndarray) -> None:
        low, high = self.single_range
        ratio = blob_weights / self.weight_
        cov = cov[(ratio >= low) & (ratio <= high)]
        if not len(cov):
            return
        for minor, major in np.linalg.eigvalsh(cov):  # ascending: minor, major
            self._shapes.append((time_s, major, minor))
        _forget(self._shapes, time_s - self.memory_s)
        shapes = np.array([(a, b) for _, a, b in self._shapes])
        self._major_var, self._minor_var = (float(v) for v in np.median(shapes, axis=0))


    def _shape_from_area(self, points: np.ndarray, weights: np.ndarray) -> None:
        """No lone animal seen yet (a group in one clump): one animal taken round, of the area its weight covers.
        The points are bins on a grid (their spacing, the median step between distinct coordinates) holding
        pixels (a full bin holds its area over one pixel's: the 95th percentile of the bins' weights)."""
        if self.weight_ is None:  # called once the weight is known
            return
        steps = []
        for axis in range(2):
            values = np.unique(points[:, axis])
            gaps = np.diff(values)
            if not len(gaps):
                return
            steps.append(float(np.median(gaps)))
        pixel_area = steps[0] * steps[1] / max(float(np.percentile(weights, 95)), 1e-12)
        self._major_var = self._minor_var = self.weight_ * pixel_area / (4.0 * np.pi)  # a disc: var = r^2 / 4


def _forget(samples: deque, before_s: float) -> None:
    """Drop the samples older than `before_s`, keeping the newest one whatever its age."""
    while len(samples) > 1 and samples[0][0] < before_s:
        samples.popleft()


def _log_mode(samples: np.ndarray, by_weight: bool) -> float:
    """The mode of `samples` (> 0) on a log scale, each counted once or (`by_weight`) by its value: the fullest
    `_LOG_BIN`-wide bin, smoothed over its neighbours, refined to the median of the samples in and beside it
    (ties: the lighter)."""
    logs = np.log(np.maximum(samples, 1e-12))
    if len(logs) == 1 or np.ptp(logs) < _LOG_BIN:
        return float(np.median(samples))
    edges = np.arange(logs.min(), logs.max() + _LOG_BIN, _LOG_BIN)
    counts, edges = np.histogram(logs, bins=edges, weights=samples if by_weight else None)
    smooth = np.convolve(counts, [1.0, 2.0, 1.0], mode="same")
    best = int(np.argmax(smooth))
    inside = (logs >= edges[max(best - 1, 0)]) & (logs <= edges[min(best + 2, len(edges) - 1)])
    return float(np.exp(np.median(logs[inside])))


class MotionModel:
    """How unpredictably the animals move: the velocity diffusion `diffusion_` (per axis, in body lengths^2 /
    s^3) over the last `memory_s` seconds, from the change of each track's velocity between consecutive
    sightings. The sightings' own jitter (white, of variance s^2) adds 6 s^2 / dt^2 to the variance of that
    change and -4 s^2 / dt^2 to its covariance with the next one, while a velocity that diffuses adds q dt to the
    variance alone: so q dt = var + 1.5 cov, and smooth motion measured with jitter gives ~0, not the jitter.
    The largest tenth of the changes is left out (a filter restarted on a far sighting is a jump, not motion).
    The particle filters' velocity kick per frame follows sqrt(q dt): darting fish need many times a chick's.
    Ready after `min_samples` samples."""

    def __init__(self, memory_s: float = 30.0, min_samples: int = 50, every: int = 10):
        self.memory_s = float(memory_s)
        self.min_samples = int(min_samples)
        self.every = int(every)  # updates between estimates once ready
        self._updates = 0
        # The tracks seen last frame: (time, ids, positions, velocities, velocity changes; NaN: none yet).
        self._last: tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray] = (
            -np.inf, np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
        self._samples: deque = deque()  # (time, (n, 2): squared change and change x previous change, / dt)
        self._count = 0
        self.diffusion_: float | None = None

    def update(self, time_s: float, ids, positions: np.ndarray, length: float) -> None:
        """The tracks seen this frame: their ids and positions (K, 2), in a unit of which `length` is one body.
        A track not seen in the frame before starts again (its gap is not one interval)."""
        ids = np.asarray(ids, dtype=np.int64)
        positions = np.asarray(positions, dtype=float) / length
        velocities, changes = np.full(positions.shape, np.nan), np.full(positions.shape, np.nan)
        last_time, last_ids, last_positions, last_velocities, last_changes = self._last
        if len(last_ids) and time_s > last_time:
            order = np.argsort(last_ids)
            at = np.minimum(np.searchsorted(last_ids[order], ids), len(order) - 1)
            found = last_ids[order][at] == ids
            rows = order[at[found]]
            dt = time_s - last_time
            velocities[found] = (positions[found] - last_positions[rows]) / dt
            changes[found] = velocities[found] - last_velocities[rows]
            pairs = np.column_stack([np.mean(changes[found] ** 2, axis=1),
                                     np.mean(changes[found] * last_changes[rows], axis=1)]) / dt
            pairs = pairs[~np.isnan(pairs).any(axis=1)]
            if len(pairs):
                self._samples.append((time_s, pairs))
                self._count += len(pairs)
        self._last = (time_s, ids, positions, velocities, changes)
        while len(self._samples) > 1 and self._samples[0][0] < time_s - self.memory_s:
            self._count -= len(self._samples.popleft()[1])
        self._updates += 1
        if self._count >= self.min_samples and (self.diffusion_ is None or self._updates % self.every == 0):
            pairs = np.vstack([s for _, s in self._samples])
            pairs = pairs[pairs[:, 0] <= np.percentile(pairs[:, 0], 90)]
            # Below its 90th percentile a chi2(2) / 2 keeps 0.744 of its mean: the trimmed means are scaled back.
            self.diffusion_ = max(float(pairs[:, 0].mean() + 1.5 * pairs[:, 1].mean()) / 0.744, 0.0)
