"""One particle filter per chick, all chicks in one vectorised bank (DESIGN.md "The science, as the paper
states it", Tracking; the paper's section V.B, after Vermaak & Blake).

Each chick c is a cloud of P particles s = (x, y, vx, vy) in the `arena` frame (m, m/s). Sampling-importance-
resampling with the paper's predictor, a Langevin (Ornstein-Uhlenbeck) velocity and a position that integrates
it:

    v_t = a v_{t-1} + b F,    x_t = x_{t-1} + dT v_t,    a = exp(-alpha dT),  b = beta sqrt(1 - a^2),
    F ~ N(0, I_2),

then the weights w = exp(-gamma |x - x_hat|) against the chick's position x_hat as corrected by the Gaussian
mixture, then systematic resampling. dT is the time between the frames' timestamps, so irregular frame
intervals (and dT = 0: no change) are handled: the velocity step is the exact discretisation of the OU process,
so two steps of dT/2 have the same velocity statistics as one step of dT.

Units. The paper quotes alpha = 0.05 and beta = 0.2 "as suggested in [23]" without units; it tracked in image
pixels at 10 fps. Read as pixels and frames (about 4 mm per pixel over the 3 m arena at 1032 x 778 px), beta =
0.2 px/frame would be a stationary speed spread of about 8 mm/s, far below a chick's 0.1-0.2 m/s, so that
reading cannot be what made the tracker work. Here they are SI: `alpha_per_s` in 1/s and `beta_mps` in m/s.
beta is the stationary standard deviation of each velocity component of the Langevin process (Var v -> beta^2
for any dT), so beta = 0.2 m/s spans a chick's typical speeds directly; 1/alpha = 20 s is the velocity's
correlation time, i.e. the predictor assumes a chick's velocity wanders slowly and lets the corrections do the
rest. At 10 fps that gives velocity kicks of b = 0.02 m/s and position kicks of dT b = 2 mm per frame. Both stay
constructor parameters with the paper's numbers as defaults.

gamma (`gamma_per_m`, 1/m) is not given in the paper. exp(-gamma r) is the likelihood of a particle at distance
r from the correction: its length scale 1/gamma sets how tightly the particles are pulled to the correction. As a
2-D density it has mean radius 2/gamma and per-axis standard deviation sqrt(3)/gamma, so the default 100/m
(1 cm scale, about 1.7 cm per axis) trusts the mixture's corrected mean to about a centimetre, a small fraction
of a chick's body (a ~2 cm Gaussian on the floor); a larger gamma trusts it more and shrinks the clouds more.

Inside the tracker the size-dependent ones follow its animal model (tracker.py): beta, gamma and the initial
spreads are set in body lengths, beta from the velocity diffusion the tracks show; the constructor's defaults
are a chick's in metres. alpha stays the bank's own (1/s).

Weights are computed in log space (no underflow however far the correction is) and every update resamples, so
the particles of every filter are always equally weighted: the estimate is a plain mean over the particles.
Filters not observed in a frame are neither reweighted nor resampled; they coast on the predictor, and their
clouds widen.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np

_POSITION = np.eye(4)[:, :2]  # s @ _POSITION: the (x, y) of states s (..., 4), as a contiguous array


def systematic_resample(weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Systematic resampling of each row of `weights` (K, P) (non-negative, each row with a positive sum;
    need not be normalised), with one uniform offset per row `u` (K,) in [0, 1). Returns (K, P) indices into
    each row, sorted: particle j of row k is drawn floor(P w_kj) or ceil(P w_kj) times (w normalised), and
    E[count] = P w_kj for u ~ U[0, 1). Zero-weight particles are never drawn."""
    weights = np.asarray(weights, dtype=float)
    n_rows, n = weights.shape
    return _systematic_flat(weights, u).reshape(n_rows, n) - n * np.arange(n_rows)[:, None]


def _systematic_flat(weights: np.ndarray, u: np.ndarray) -> np.ndarray:
    """`systematic_resample` as indices into the flattened (K * P) rows."""
    n_rows, n = weights.shape
    u = np.asarray(u, dtype=float).reshape(n_rows, 1)
    cumulative = np.cumsum(weights, axis=1)
    cumulative *= n / cumulative[:, -1:]
    # Pointers (u + i) / P, i = 0..P-1; particle j takes those in [C_{j-1}, C_j): ceil(P C_j - u) lie below C_j.
    # (C_j >= 0 and u < 1, so none is negative; only rounding can push one above P.)
    below = np.minimum(np.ceil(cumulative - u).astype(np.int64), n)
    below[:, -1] = n
    counts = below.copy()
    counts[:, 1:] -= below[:, :-1]
    return np.repeat(np.arange(n_rows * n), counts.ravel())


class ParticleFilterBank:
    """K particle filters of P particles each, one per track. Configure in the constructor; the state is in
    `particles` (K, P, 4: x, y, vx, vy) and `ids` (K,), the track id of each row; `ess` (K,) is each filter's
    effective sample size at its last update (NaN before its first). `predict` and `update` replace
    `particles` with a new array rather than writing into it: read it after them, do not keep a reference.

    Per frame: `predict(dt_s)`, `estimate()` (the predictions), `update(corrected_m, observed)` with the
    corrections in row order, `estimate()` again. Manual corrections: `set_position`, `swap`, `remove`."""

    def __init__(self, n_particles: int = 200, alpha_per_s: float = 0.05, beta_mps: float = 0.2,
                 gamma_per_m: float = 300.0, initial_position_sigma_m: float = 0.01,
                 initial_speed_sigma_mps: float = 0.05, seed: int | None = 0):
        if int(n_particles) < 1:
            raise ValueError(f"n_particles must be at least 1, got {n_particles}")
        for name, value in (("alpha_per_s", alpha_per_s), ("beta_mps", beta_mps), ("gamma_per_m", gamma_per_m),
                            ("initial_position_sigma_m", initial_position_sigma_m),
                            ("initial_speed_sigma_mps", initial_speed_sigma_mps)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and non-negative, got {value}")
        self.n_particles = int(n_particles)
        self.alpha_per_s = float(alpha_per_s)
        self.beta_mps = float(beta_mps)
        self.gamma_per_m = float(gamma_per_m)
        self.initial_position_sigma_m = float(initial_position_sigma_m)
        self.initial_speed_sigma_mps = float(initial_speed_sigma_mps)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.particles: np.ndarray = np.zeros((0, self.n_particles, 4))
        self.ids = np.zeros(0, dtype=np.int64)
        self.ess = np.zeros(0)

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, track_id) -> bool:
        return bool(np.any(self.ids == int(track_id)))

    # -- tracks ------------------------------------------------------------------------------------------------
    def row(self, track_id: int) -> int:
        rows = np.flatnonzero(self.ids == int(track_id))
        if len(rows) == 0:
            raise KeyError(f"no filter for track {track_id}; tracks: {self.ids.tolist()}")
        return int(rows[0])

    def add(self, track_id: int, position_m, velocity_mps=(0.0, 0.0)) -> None:
        """A new filter (appended as the last row), its particles drawn around `position_m` and `velocity_mps`
        with the initial sigmas."""
        track_id = int(track_id)
        if track_id in self:
            raise ValueError(f"track {track_id} already has a filter")
        centre = np.concatenate([self._point(position_m, "position_m"), self._point(velocity_mps, "velocity_mps")])
        spread = np.array([self.initial_position_sigma_m] * 2 + [self.initial_speed_sigma_mps] * 2)
        cloud = centre + spread * self.rng.standard_normal((self.n_particles, 4))
        self.particles = np.concatenate([self.particles, cloud[None]], axis=0)
        self.ids = np.append(self.ids, track_id)
        self.ess = np.append(self.ess, np.nan)

    def remove(self, track_ids) -> None:
        """Drop the filters of `track_ids` (one id or several); the other rows keep their order."""
        wanted = np.atleast_1d(np.asarray(list(track_ids) if isinstance(track_ids, Iterable) else track_ids,
                                          dtype=np.int64))
        missing = np.setdiff1d(wanted, self.ids)
        if len(missing):
            raise KeyError(f"no filter for tracks {missing.tolist()}; tracks: {self.ids.tolist()}")
        keep = ~np.isin(self.ids, wanted)
        self.particles, self.ids, self.ess = self.particles[keep], self.ids[keep], self.ess[keep]

    def set_position(self, track_id: int, position_m) -> None:
        """Manual correction: the chick is at `position_m`. Its particles' positions are redrawn around it with
        the initial position sigma (the operator's word is taken as a fresh start); their velocities are kept."""
        position = self._point(position_m, "position_m")
        row = self.row(track_id)
        self.particles[row, :, :2] = position + self.initial_position_sigma_m * self.rng.standard_normal(
            (self.n_particles, 2))

    def swap(self, id_a: int, id_b: int) -> None:
        """Manual correction: exchange two identities. The filters' rows are exchanged (the `ids` array keeps its
        order), so track `id_a` continues with the cloud that was `id_b`'s, and the other way round."""
        rows = [self.row(id_a), self.row(id_b)]
        self.particles[rows] = self.particles[rows[::-1]]
        self.ess[rows] = self.ess[rows[::-1]]

    # -- the filter --------------------------------------------------------------------------------------------
    def coefficients(self, dt_s: float) -> tuple[float, float]:
        """The predictor's (a, b) for a step of `dt_s`."""
        a = float(np.exp(-self.alpha_per_s * dt_s))
        b = self.beta_mps * float(np.sqrt(-np.expm1(-2.0 * self.alpha_per_s * dt_s)))  # sqrt(1 - a^2), exact near 0
        return a, b

    def predict(self, dt_s: float) -> None:
        """Propagate every filter's particles by `dt_s` seconds (the time since the previous frame; 0 leaves
        them as they are)."""
        dt_s = float(dt_s)
        if not (np.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"dt_s must be finite and non-negative, got {dt_s}")
        if dt_s == 0.0 or len(self.ids) == 0:
            return
        a, b = self.coefficients(dt_s)
        # As matrices on the (K, P, 4) states (numpy's strided per-component ops are several times slower):
        # s' = s T^T + F G, T = [[I, dt a I], [0, a I]], G = b [dt I, I].
        transition_t = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [dt_s * a, 0.0, a, 0.0],
                                 [0.0, dt_s * a, 0.0, a]])  # T^T
        kick = np.array([[dt_s * b, 0.0, b, 0.0], [0.0, dt_s * b, 0.0, b]])
        noise = self.rng.standard_normal((len(self.ids), self.n_particles, 2))
        self.particles = np.matmul(self.particles, transition_t)
        self.particles += np.matmul(noise, kick)

    def update(self, corrected_m: np.ndarray, observed: np.ndarray | None = None) -> None:
        """Reweight the `observed` filters ((K,) bool, row order; all when None) by w = exp(-gamma |x - x_hat|)
        against `corrected_m` ((K, 2), row order; rows not observed are ignored and may be NaN), then resample
        them systematically. The other filters keep their particles."""
        n_rows = len(self.ids)
        corrected = np.asarray(corrected_m, dtype=float)
        if corrected.shape != (n_rows, 2):
            raise ValueError(f"corrected_m must be ({n_rows}, 2), got {corrected.shape}")
        observed = np.ones(n_rows, dtype=bool) if observed is None else np.asarray(observed, dtype=bool)
        if observed.shape != (n_rows,):
            raise ValueError(f"observed must be ({n_rows},), got {observed.shape}")
        rows = np.flatnonzero(observed)
        if len(rows) == 0:
            return
        target = corrected[rows]
        if not np.all(np.isfinite(target)):
            raise ValueError("corrected_m has non-finite rows among the observed filters")
        every = len(rows) == n_rows
        cloud = self.particles if every else self.particles[rows]  # (k, P, 4)
        offset = np.matmul(cloud, _POSITION) - target[:, None, :]  # (k, P, 2)
        log_w = -self.gamma_per_m * np.sqrt(np.einsum("kpi,kpi->kp", offset, offset))
        log_w -= log_w.max(axis=1, keepdims=True)
        w = np.exp(log_w)  # the best particle of each row has weight 1: sums are >= 1, no underflow
        self.ess[rows] = w.sum(axis=1) ** 2 / np.einsum("kp,kp->k", w, w)
        picks = _systematic_flat(w, self.rng.random(len(rows)))
        resampled = np.take(cloud.reshape(-1, 4), picks, axis=0).reshape(cloud.shape)
        if every:
            self.particles = resampled
        else:
            self.particles[rows] = resampled

    def estimate(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per filter (row order): mean position (K, 2), mean velocity (K, 2), position covariance (K, 2, 2)
        (population covariance over the equally weighted particles)."""
        mean = np.matmul(np.full(self.n_particles, 1.0 / self.n_particles), self.particles)  # (K, 4)
        offsets = np.matmul(self.particles, _POSITION) - mean[:, None, :2]
        covariance = np.matmul(offsets.transpose(0, 2, 1), offsets) / self.n_particles
        return mean[:, :2], mean[:, 2:], covariance

    def state_covariance(self) -> np.ndarray:
        """(K, 4, 4) covariance of (x, y, vx, vy) over each filter's particles."""
        offsets = self.particles - self.particles.mean(axis=1, keepdims=True)
        return np.matmul(offsets.transpose(0, 2, 1), offsets) / self.n_particles

    @staticmethod
    def _point(value, name: str) -> np.ndarray:
        point = np.asarray(value, dtype=float).reshape(-1)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"{name} must be two finite numbers, got {value!r}")
        return point
