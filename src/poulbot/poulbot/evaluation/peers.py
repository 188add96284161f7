"""The obvious alternatives to our tracker, run on the same detector output for the accuracy tables:

- `BlobNearestNeighbourTracker`: one detection per connected blob (its centroid), linked frame to frame by a
  gated minimum-distance assignment, tracks kept a few frames when unmatched: the approach the paper rejected,
  since touching chicks make one blob.
- `StandaloneBayesianMixture`: scikit-learn's BayesianGaussianMixture on its own, as its users run it: N
  components on the foreground points, each frame's fit started from the previous frame's (`warm_start`), the
  covariance prior set to one animal's size; component k is track k.
- `SklearnMixture`: scikit-learn's BayesianGaussianMixture with our priors and seeded with our particle
  filters' predictions, as a drop-in for our VB-GMM inside the same ChickTracker (it takes no sample weights,
  so each foreground bin is repeated by its weight): our tracker with scikit-learn inside, not a peer.
- `trackpy_tracks`: trackpy's linker (`link` with a search range and memory) on the blob centroids.

`AnimalSize.from_sequence` estimates what the peers need to know of the animals from the clip itself (one
animal's weight and spread, from its isolated blobs), so that no peer is given a hand-set size.

Each returns, per frame, the ids and positions of the tracks it reports.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from poulbot.evaluation.sequences import Observation, Sequence

FrameTracks = tuple[np.ndarray, np.ndarray]  # ids (K,), positions (K, 2)


@dataclass
class BlobNearestNeighbourTracker:
    gate_m: float = 0.1  # a blob farther than this from a track's last position starts a new track
    memory_frames: int = 5  # frames a track survives unmatched
    min_pixels: float = 0.0  # blobs smaller than this are ignored
    positions_: dict[int, np.ndarray] = field(default_factory=dict)
    unmatched_: dict[int, int] = field(default_factory=dict)
    next_id_: int = 0

    def update(self, frame: Observation) -> FrameTracks:
        blobs = frame.blobs[frame.blobs[:, 2] >= self.min_pixels, :2]
        ids = list(self.positions_)
        matched_blobs: set[int] = set()
        reported = []
        if ids and len(blobs):
            last = np.array([self.positions_[i] for i in ids])
            distance = np.linalg.norm(last[:, None, :] - blobs[None, :, :], axis=2)
            rows, cols = linear_sum_assignment(np.where(distance <= self.gate_m, distance, 1e6))
            for row, col in zip(rows, cols):
                if distance[row, col] <= self.gate_m:
                    self.positions_[ids[row]] = blobs[col]
                    self.unmatched_[ids[row]] = 0
                    matched_blobs.add(int(col))
                    reported.append(ids[row])
        for track_id in ids:
            if track_id not in reported:
                self.unmatched_[track_id] += 1
                if self.unmatched_[track_id] > self.memory_frames:
                    del self.positions_[track_id], self.unmatched_[track_id]
        for col in range(len(blobs)):
            if col not in matched_blobs:
                self.positions_[self.next_id_] = blobs[col]
                self.unmatched_[self.next_id_] = 0
                reported.append(self.next_id_)
                self.next_id_ += 1
        return np.array(reported, dtype=int), np.array([self.positions_[i] for i in reported]).reshape(-1, 2)


@dataclass(frozen=True)
class AnimalSize:
    """One animal as the clip shows it: its foreground weight (full-resolution pixels), the variance of its
    foreground along one axis (m^2, the mean of the two principal variances) and its major-axis sigma (m)."""
    weight_px: float
    variance_m2: float
    major_sigma_m: float

    @property
    def body_length_m(self) -> float:
        return 4.0 * self.major_sigma_m  # +-2 sigmas along the body hold about all of it

    @classmethod
    def from_sequence(cls, sequence: Sequence, animals: int) -> "AnimalSize":
        """From the clip and N: one animal's weight is the median over the frames of the blobs' pixels over N
        (a clump counts as the animals it holds); the blobs within a factor 1.5 of it are lone animals, whose
        foreground points (within 3 major sigmas) give the spread, as medians. With no lone animal anywhere (a
        clump all along), the spread is that of a disc of one animal's area (A / 4 pi per axis)."""
        if animals < 1:
            raise ValueError(f"animals must be >= 1, got {animals}")
        totals = np.array([f.blobs[:, 2].sum() for f in sequence.observations if len(f.blobs)])
        if not len(totals):
            raise ValueError(f"{sequence.name}: no blob in any frame, so no animal to measure")
        weight = float(np.median(totals)) / animals
        variances, majors = [], []
        for frame in sequence.observations:
            for x, y, _, major, _ in frame.blobs[(frame.blobs[:, 2] >= weight / 1.5)
                                                      & (frame.blobs[:, 2] <= weight * 1.5)]:
                near = np.linalg.norm(frame.points - (x, y), axis=1) <= 3.0 * major
                if near.sum() >= 3:
                    covariance = np.cov(frame.points[near].T, aweights=frame.weights[near])
                    variances.append(0.5 * np.trace(covariance))
                    majors.append(major)
        if not variances:
            area = weight * _pixel_area(sequence)
            return cls(weight, area / (4 * np.pi), float(np.sqrt(area / (4 * np.pi))))
        return cls(weight, float(np.median(variances)), float(np.median(majors)))


def _pixel_area(sequence: Sequence) -> float:
    """The floor area of one full-resolution pixel: a full bin's area (the bins' spacing squared) over its
    weight in pixels (the largest weight of a frame's bins: a bin inside an animal is full)."""
    for frame in sequence.observations:
        spacing = np.diff(np.unique(np.round(frame.points[:, 0], 9)))
        if len(spacing):
            return float(spacing.min()) ** 2 / max(float(frame.weights.max()), 1.0)
    return 1.0


class StandaloneBayesianMixture:
    """scikit-learn's BayesianGaussianMixture as a tracker on its own: `animals` components fitted to each
    frame's foreground points (the points within 3 major sigmas of a blob of at least `min_blob_fraction` of an
    animal's weight; each repeated by its weight, since it takes no sample weights), with `warm_start` so that
    each fit starts from the previous frame's means, covariances and weights (the first from k-means). The
    priors say what is known: N animals all in view (a Dirichlet-distribution weight prior whose concentration
    is one animal's weight, so that no component is switched off) of one animal's spread (the Wishart prior's
    mean, `covariance_prior` / `degrees_of_freedom_prior`, is the animal's variance x I, weighted as one
    animal's pixels); the mean prior is scikit-learn's default. Component k is track k; a component holding under
    `min_blob_fraction` of an animal's weight is not reported that frame."""

    def __init__(self, animals: int, size: AnimalSize, min_blob_fraction: float = 0.25, max_iter: int = 100,
                 random_state: int = 0):
        from sklearn.mixture import BayesianGaussianMixture

        self.animals, self.size, self.min_blob_fraction = animals, size, min_blob_fraction
        self.mixture_ = BayesianGaussianMixture(
            n_components=animals, covariance_type="full", weight_concentration_prior_type="dirichlet_distribution",
            weight_concentration_prior=size.weight_px, degrees_of_freedom_prior=size.weight_px,
            covariance_prior=size.weight_px * size.variance_m2 * np.eye(2),
            max_iter=max_iter, random_state=random_state, warm_start=True, init_params="kmeans")
        self.fitted_ = False

    def update(self, frame: Observation) -> FrameTracks:
        import warnings

        from sklearn.exceptions import ConvergenceWarning

        min_pixels = self.min_blob_fraction * self.size.weight_px
        blobs = frame.blobs[frame.blobs[:, 2] >= min_pixels]
        if len(blobs) and len(frame.points):
            near = (np.linalg.norm(frame.points[:, None, :] - blobs[None, :, :2], axis=2)
                    <= 3.0 * blobs[None, :, 3]).any(axis=1)
        else:
            near = np.zeros(len(frame.points), dtype=bool)
        repeats = np.maximum(np.round(frame.weights[near]).astype(int), 1)
        data = np.repeat(frame.points[near], repeats, axis=0)
        if len(data) < max(self.animals, 2):  # nothing to fit: nothing seen, the state kept for the next frame
            return np.zeros(0, dtype=int), np.zeros((0, 2))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.mixture_.fit(data)
        shown = np.flatnonzero(self.mixture_.weights_ * repeats.sum() >= min_pixels)
        return shown.astype(int), self.mixture_.means_[shown].copy()


def standalone_mixture_tracks(sequence: Sequence, animals: int, size: AnimalSize | None = None) -> list[FrameTracks]:
    """`StandaloneBayesianMixture` over the sequence, configured from the clip (`AnimalSize`) and N."""
    peer = StandaloneBayesianMixture(animals, size or AnimalSize.from_sequence(sequence, animals))
    return [peer.update(frame) for frame in sequence.observations]


def _seeded_bayesian_mixture(seeds: np.ndarray, sigma_m: float, **options):
    """scikit-learn's BayesianGaussianMixture, its initial responsibilities taken from `seeds` (a Gaussian of
    the animal's size around each) instead of k-means or random draws: it has no `means_init`."""
    from sklearn.mixture import BayesianGaussianMixture

    class SeededBayesianGaussianMixture(BayesianGaussianMixture):
        def _initialize_parameters(self, X, random_state, xp=None):
            d2 = ((X[:, None, :] - seeds[None, :, :]) ** 2).sum(axis=2)
            log_resp = -0.5 * d2 / sigma_m ** 2
            resp = np.exp(log_resp - log_resp.max(axis=1, keepdims=True))
            self._initialize(X, resp / resp.sum(axis=1, keepdims=True))

    return SeededBayesianGaussianMixture(n_components=len(seeds), **options)


class SklearnMixture:
    """The VBGMM interface (`fit(points, weights, init_means)`, then `means_`, `covariances_`, `nk_`,
    `kept_`, `merged_into_`, `predict_proba`) over scikit-learn's BayesianGaussianMixture, with the same priors as
    a given VBGMM."""

    def __init__(self, like, prune_nk: float = 1.0, max_iter: int = 100):
        self.chick_sigma_m = like.chick_sigma_m
        self.alpha0, self.beta0, self.nu0 = like.alpha0, like.beta0, like.nu0
        self.covariance_prior = like.covariance_prior
        self.prune_nk = prune_nk
        self.max_iter = max_iter

    def fit(self, points, weights, init_means) -> "SklearnMixture":
        import warnings

        from sklearn.exceptions import ConvergenceWarning

        points = np.asarray(points, dtype=float).reshape(-1, 2)
        init_means = np.asarray(init_means, dtype=float).reshape(-1, 2)
        repeats = np.maximum(np.round(np.asarray(weights, dtype=float)).astype(int), 1)
        data = np.repeat(points, repeats, axis=0)
        self._peer = None
        if len(init_means) == 0 or len(data) < 2:
            self.means_, self.covariances_ = np.zeros((0, 2)), np.zeros((0, 2, 2))
            self.nk_, self.kept_ = np.zeros(0), np.zeros(0, dtype=int)
            self.merged_into_ = np.full(len(init_means), -1, dtype=int)
            return self
        peer = _seeded_bayesian_mixture(
            init_means, self.chick_sigma_m, covariance_type="full",
            weight_concentration_prior_type="dirichlet_distribution", weight_concentration_prior=self.alpha0,
            mean_precision_prior=self.beta0, mean_prior=data.mean(axis=0), degrees_of_freedom_prior=self.nu0,
            covariance_prior=self.covariance_prior, max_iter=self.max_iter, random_state=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            peer.fit(data)
        nk = peer.weights_ * len(data)
        keep = np.nonzero(nk > self.prune_nk)[0]
        self.means_, self.covariances_, self.nk_ = peer.means_[keep], peer.covariances_[keep], nk[keep]
        self.kept_ = keep
        # Component k starts at seed k and none merges: each seed is held by itself if kept (VBGMM's convention).
        self.merged_into_ = np.where(np.isin(np.arange(len(init_means)), keep), np.arange(len(init_means)), -1)
        self._peer = peer
        return self

    def predict_proba(self, points) -> np.ndarray:
        """(M, K') responsibilities of the kept components for `points` (M, 2)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        if self._peer is None or len(self.kept_) == 0:
            return np.zeros((len(points), 0))
        proba = self._peer.predict_proba(points)[:, self.kept_]
        return proba / np.maximum(proba.sum(axis=1, keepdims=True), 1e-300)


def trackpy_tracks(observations: list[Observation], search_range_m: float = 0.1, memory_frames: int = 5,
                   min_pixels: float = 0.0) -> list[FrameTracks]:
    """trackpy's `link` over every frame's blob centroids (offline, as trackpy is used)."""
    import logging
    import warnings

    import pandas
    import trackpy

    trackpy.quiet()
    logging.getLogger("trackpy").setLevel(logging.WARNING)
    rows: list[tuple[int, float, float]] = []
    for index, frame in enumerate(observations):
        blobs = frame.blobs[frame.blobs[:, 2] >= min_pixels]
        rows.extend((index, x, y) for x, y in blobs[:, :2])
    features = pandas.DataFrame(rows, columns=["frame", "x", "y"])
    if features.empty:
        return [(np.zeros(0, dtype=int), np.zeros((0, 2))) for _ in observations]
    with warnings.catch_warnings():  # trackpy 0.7 uses pandas options that pandas 3 deprecates
        warnings.simplefilter("ignore")
        linked = trackpy.link(features, search_range=search_range_m, memory=memory_frames, pos_columns=["x", "y"])
    out: list[FrameTracks] = []
    by_frame = {int(k): g for k, g in linked.groupby("frame")}
    for index in range(len(observations)):
        group = by_frame.get(index)
        if group is None:
            out.append((np.zeros(0, dtype=int), np.zeros((0, 2))))
        else:
            out.append((group["particle"].to_numpy(dtype=int), group[["x", "y"]].to_numpy(dtype=float)))
    return out
