"""Which tracked chick made a call: the call's position likelihood under each track's position uncertainty.

For a call localised at z with covariance R, and tracks i at mu_i with covariance S_i, the likelihood that track
i called is the Gaussian density N(z; mu_i, S_i + R + Q), Q covering the chick's motion between the video frame
and the call (speed x age, isotropic) and the mouth-to-body-centre offset. A "none of them" hypothesis (an
untracked chick, a reflection, a false detection) has a uniform density over the floor weighted by
`clutter_probability`. Posterior probabilities are the normalised products with equal priors per track: the
most likely track is named only if its probability is at least `min_probability`."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NO_TRACK = 4294967295     # = poulbot_msgs/ChickCall NO_TRACK


@dataclass
class TrackEstimate:
    track_id: int
    position_m: np.ndarray      # (2,)
    covariance_m2: np.ndarray   # (2, 2)
    velocity_mps: np.ndarray | None = None
    age_s: float = 0.0          # how old the estimate is at the call's time


@dataclass
class Attribution:
    track_ids: list[int]        # candidates, most likely first
    probabilities: list[float]
    likely_track_id: int        # NO_TRACK if none is likely enough
    likely_probability: float


@dataclass
class CallFusion:
    arena_area_m2: float = 9.0
    clutter_probability: float = 0.05
    mouth_offset_m: float = 0.02      # the beak is ~2 cm from the body's centre the camera sees
    min_probability: float = 0.5
    max_candidates: int = 5

    def attribute(self, call_position_m, call_covariance_m2, tracks: list[TrackEstimate]) -> Attribution:
        z = np.asarray(call_position_m, float)[:2]
        if not tracks or not np.all(np.isfinite(z)):
            return Attribution([], [], NO_TRACK, 0.0)
        R = np.asarray(call_covariance_m2, float).reshape(2, 2)
        mu = np.array([t.position_m[:2] for t in tracks], float)
        S = np.array([np.asarray(t.covariance_m2, float).reshape(2, 2) for t in tracks])
        speed = np.array([np.linalg.norm(t.velocity_mps) if t.velocity_mps is not None else 0.0 for t in tracks])
        motion = (speed * np.array([t.age_s for t in tracks])) ** 2 + self.mouth_offset_m ** 2
        total = S + R[None] + motion[:, None, None] * np.eye(2)[None]
        diff = z[None] - mu
        inverse = np.linalg.inv(total)
        mahalanobis = np.einsum("ni,nij,nj->n", diff, inverse, diff)
        log_density = -0.5 * mahalanobis - 0.5 * np.log(np.linalg.det(2 * np.pi * total))
        n = len(tracks)
        log_prior = np.log((1 - self.clutter_probability) / n)
        log_terms = np.append(log_density + log_prior,
                              np.log(self.clutter_probability / self.arena_area_m2))
        log_terms -= log_terms.max()
        weights = np.exp(log_terms)
        posterior = weights[:-1] / weights.sum()
        order = np.argsort(-posterior)[:self.max_candidates]
        ids = [int(tracks[k].track_id) for k in order]
        probabilities = [float(posterior[k]) for k in order]
        best_ok = probabilities[0] >= self.min_probability
        return Attribution(ids, probabilities, ids[0] if best_ok else NO_TRACK, probabilities[0])
