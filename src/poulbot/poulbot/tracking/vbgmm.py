"""Variational Bayesian Gaussian mixture over weighted 2-D points (Bishop, PRML §10.2): the chick detector.

Model (the paper's section V-A, PRML (10.37)-(10.40)). K Gaussians on the floor plane with conjugate priors

    pi ~ Dir(alpha0, ..., alpha0),   mu_k | Lambda_k ~ N(m0_k, (beta0 Lambda_k)^-1),   Lambda_k ~ Wishart(W0, nu0),

and the mean-field posterior q(Z) q(pi) prod_k q(mu_k, Lambda_k), updated by the standard E and M steps (PRML
(10.46)-(10.66)). The paper's E step writes psi and calls it the gamma function: it is the digamma function.

Weighted points. The input is a frame's foreground binned on the floor (`poulbot.vision.foreground`): (N, 2) bin
centres in metres and (N,) weights >= 0, the full-resolution foreground pixels in each 1 cm bin. A point of weight
w counts as w identical observations: N_k = sum_n w_n r_nk, N_k xbar_k = sum_n w_n r_nk x_n, and so on for every
statistic and for the lower bound, so integer weights give exactly the fit of the replicated points (tested).

`weight_scale` (default 1.0) multiplies the weights first. It is the number of independent observations that one
unit of weight (one pixel) is worth, so it sets how strongly the data override the priors, which are pseudo-counts
in the same unit: beta0 observations of the mean at m0, nu0 observations of an animal-sized spread. It also sets
how decisive the evidence is: the lower-bound gap between explanations grows with N_k (at N_k ~ 20 the merge test
merges touching animals; the Dirichlet prior alone then prunes duplicates, so use merge=False there). `nu0`,
`beta0` and `prune_nk` are counts in the scaled unit; scale them with it.

Priors, set to the size of one animal (DESIGN.md), not to the spread of the data. The constructor's defaults
are a simulated chick's in metres (about 210 px each); the tracker calls `resize` with its learnt animal model
(tracker.py), so that the same code fits fish in pixels:
  - chick_sigma_m: the animal's spread as an isotropic Gaussian (a uniform ellipse of semi-axes a, b has
    standard deviations a/2 and b/2). W0 = (chick_sigma_m^2 I)^-1 / nu0, so the prior's expected precision nu0 W0
    is (chick_sigma_m^2 I)^-1. (Its expected covariance, E[Lambda^-1] = W0^-1 / (nu0 - 3), is nu0 / (nu0 - 3)
    times larger; like scikit-learn, `covariances_` reports E[Lambda]^-1.)
  - nu0: worth most of one animal's pixels. The posterior spread is E[Lambda_k]^-1 = (nu0 chick_sigma^2 I +
    N_k S_k + ...) / (nu0 + N_k), so a component stays near an animal in size and shape whatever the data do. Too
    weak, and one elongated component explains two touching animals about as well as two do (the merge test then
    merges them), or two seeds split one animal into two narrow halves; too strong, and round components
    misassign the pixels where two animals touch (and a long thin animal's round prior takes its neighbours'
    pixels: the tracker weakens it by the animal's aspect). The default (nu0 150, about three quarters of a
    simulated chick) was chosen on pairs of touching simulated chicks (the figures: git log of this file).
  - beta0 = 1: the mean is a priori within ~chick_sigma_m / sqrt(beta0) of the particle filter's prediction m0_k,
    worth one pixel against an animal's hundreds: a starved component stays where the tracker predicted it, and a
    fed one moves from the data's mean by (m0 - xbar) / (1 + N_k).
  - alpha0 = 1e-3: a sparse Dirichlet. A component whose N_k falls towards 0 gets E[ln pi_k] ~ -1 / (alpha0 + N_k)
    and loses its last points at once; each component costs about ln(1 / alpha0) ~ 7 nats in the bound.
  - mean_prior: None puts each component's m0 at its own initial mean (the prediction); a (2,) vector gives every
    component that m0 (scikit-learn's `mean_prior`; the tests use it to compare with scikit-learn).

Algorithm. `fit(points, weights, init_means)` starts from the responsibilities of the K given means with the prior
covariance, r_nk ∝ N(x_n | init_means_k, chick_sigma_m^2 I), makes an M step, then repeats E + M steps (one
iteration, scikit-learn's order), computing the full lower bound (all constants included) after each M step:
  - convergence when the bound changes by less than tol x (total scaled weight), i.e. tol nats per pixel (the
    default 1e-5 leaves the means well under a millimetre from their fully converged values for chicks);
  - pruning: after every M step a component with N_k < prune_nk (1 pixel) is removed; the convergence test is
    skipped on that iteration (the bounds of the two models are not comparable);
  - merging (`merge`, on by default; not in the paper). Plain VB does not remove a duplicate seed on a
    well-observed animal: the Dirichlet drift that starves one of two equal components is ~1/N per iteration, and
    two components splitting an animal's non-Gaussian blob in halves is a stable fixed point (scikit-learn does
    the same). So once the bound changes by less than merge_tol per pixel (and at most every 4 iterations, and
    always at convergence) the pairs of components closer than `merge_radius_m` (default 3 chick_sigma_m) are
    scored: merging i and j gives q(z) = r_i + r_j and the optimal q(pi, mu, Lambda) for it (its statistics are
    sums), a valid lower bound of the merged model, and the change in the bound is computed in closed form
    (per-component terms, Dirichlet terms, minus the entropy of q(z) lost). The best pair is merged if it raises
    the bound; the survivor is the component with the larger N_k, keeping its seed's prior. A merge can be
    premature when both seeds sit on one of two touching animals and one has not yet moved to the other: a lower
    merge_tol waits longer, at the price of more iterations for real duplicates.
Every step is vectorised over points and components: ln rho is linear in [x^2, xy, y^2, x, y, 1], so the E step
is one (K, 6) x (6, N) product and the statistics one (6, N) x (N, K) product; 2 x 2 inverses and determinants are
in closed form. The points are centred on their weighted mean first.

Results (scikit-learn names): `means_` (K', 2) m, `covariances_` (K', 2, 2) = E[Lambda_k]^-1 = W_k^-1 / nu_k,
`weights_` (K',) = E[pi_k] = alpha_k / sum(alpha), `nk_` (K',) scaled weight, `kept_` (K',) indices into
`init_means` of the surviving components (increasing), `merged_into_` (K,) for each initial mean the index of the
seed whose component now holds it (itself if kept, another kept index if merged, -1 if pruned), `n_iter_`,
`converged_`, `lower_bound_` and its history `lower_bounds_`. `predict_proba(points)` (M, K') gives the
responsibilities of the kept components.

Edge cases. Points of zero weight are ignored. With no points, all weights zero, no initial means, or a total
scaled weight below prune_nk, nothing is explained: K' = 0 (empty arrays, `merged_into_` all -1, `converged_`
True, `n_iter_` 0, `lower_bound_` 0.0, the log evidence of no data), and `predict_proba` returns (M, 0). A single
point is taken by the nearest component (the others are pruned), with about the prior's covariance. There is no
background component: every point is explained by some chick, so clutter far from every chick drags the nearest
component (half a pixel 2.8 m away moves a chick's mean by 6 mm and widens it to 10 cm): gate the points by
distance to the predictions, or mask clutter, before fitting. max_iter = 0
returns the state after the initial M step (`converged_` False, `lower_bound_` -inf). Negative or non-finite
weights, non-finite points or means, and wrong shapes raise ValueError; `predict_proba` before `fit`, RuntimeError.

Speed: mostly numpy's per-call overhead, so the cost grows slowly with the group. Two things keep the
per-element cost low for large groups: exp is evaluated only for the (point, component) pairs within e^35 of the
point's best, and the (K, N) work arrays are reused between iterations and fits (a fresh large array costs more
in page faults than the arithmetic on it). Figures: test/bench/tracking.py.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import digamma, gammaln

_D = 2
_LN_2PI = math.log(2.0 * math.pi)
_LN_PI = math.log(math.pi)
_LN_2 = math.log(2.0)
_MERGE_RADIUS_SIGMAS = 3.0  # merges are tried between components whose means are closer than this many chick sigmas
_MERGE_TEST_EVERY = 4  # iterations between merge tests before convergence (one is always made at convergence)
_RHO_RANGE = 35.0  # responsibilities below e^-35 of a point's largest are 0 (see _e_step_stats)


def _ln_wishart_norm(ln_det_w, nu):
    """ln B(W, nu) of PRML (B.79) for D = 2."""
    return -0.5 * nu * ln_det_w - nu * _LN_2 - 0.5 * _LN_PI - gammaln(0.5 * nu) - gammaln(0.5 * (nu - 1.0))


class VBGMM:
    """Variational Bayesian Gaussian mixture over weighted 2-D points, seeded with given means (see module doc)."""

    # Set by resize() and the fits, declared for the type checker.
    nu0: float
    _coef: np.ndarray  # (6, K) coefficients of each component's log responsibility
    _buffers: tuple[np.ndarray, np.ndarray] | None = None  # scratch arrays of _work

    def __init__(self, chick_sigma_m: float = 0.02, nu0: float = 150.0, beta0: float = 1.0, alpha0: float = 1e-3,
                 weight_scale: float = 1.0, mean_prior=None, prune_nk: float = 1.0, merge: bool = True,
                 merge_tol: float = 1e-3, tol: float = 1e-5, max_iter: int = 100, merge_radius_m: float | None = None):
        if not chick_sigma_m > 0:
            raise ValueError(f"chick_sigma_m must be positive, got {chick_sigma_m}")
        if not nu0 > _D - 1:
            raise ValueError(f"nu0 must exceed D - 1 = {_D - 1} (Wishart), got {nu0}")
        if not (beta0 > 0 and alpha0 > 0 and weight_scale > 0):
            raise ValueError("beta0, alpha0 and weight_scale must be positive")
        if not (prune_nk >= 0 and tol >= 0 and merge_tol >= 0 and max_iter >= 0):
            raise ValueError("prune_nk, tol, merge_tol and max_iter must be non-negative")
        self.beta0 = float(beta0)
        self.alpha0 = float(alpha0)
        self.weight_scale = float(weight_scale)
        self.mean_prior = None if mean_prior is None else np.asarray(mean_prior, dtype=float).reshape(_D)
        if self.mean_prior is not None and not np.all(np.isfinite(self.mean_prior)):
            raise ValueError("mean_prior must be finite")
        self.prune_nk = float(prune_nk)
        self.merge = bool(merge)
        self.merge_tol = float(merge_tol)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self._gammaln_alpha0 = float(gammaln(self.alpha0))
        self.resize(chick_sigma_m, nu0, self.prune_nk, merge_radius_m)

    def resize(self, chick_sigma_m: float, nu0: float | None = None, prune_nk: float | None = None,
               merge_radius_m: float | None = None) -> None:
        """Set the prior to an animal's size: its spread `chick_sigma_m`, and optionally its strength `nu0`, the
        pruning count and the merge radius (default: `_MERGE_RADIUS_SIGMAS` spreads); the tracker calls it as
        its animal model learns."""
        nu0 = self.nu0 if nu0 is None else float(nu0)
        if not (np.isfinite(chick_sigma_m) and chick_sigma_m > 0):
            raise ValueError(f"chick_sigma_m must be positive, got {chick_sigma_m}")
        if not nu0 > _D - 1:
            raise ValueError(f"nu0 must exceed D - 1 = {_D - 1} (Wishart), got {nu0}")
        self.chick_sigma_m, self.nu0 = float(chick_sigma_m), nu0
        if prune_nk is not None:
            self.prune_nk = float(prune_nk)
        self.merge_radius_m = (_MERGE_RADIUS_SIGMAS * self.chick_sigma_m if merge_radius_m is None
                               else float(merge_radius_m))
        # Constants of the prior: W0^-1 = w0_inv I, ln B(W0, nu0).
        self._w0_inv = self.nu0 * self.chick_sigma_m ** 2
        ln_b0 = float(_ln_wishart_norm(-_D * math.log(self._w0_inv), self.nu0))
        # ln B(W0, nu0) + 2 ln 2 + ln pi + ln beta0: the constant of _component_bound.
        self._bound_c0 = ln_b0 + 2.0 * _LN_2 + _LN_PI + math.log(self.beta0)

    @property
    def covariance_prior(self) -> np.ndarray:
        """W0^-1 = nu0 chick_sigma_m^2 I: scikit-learn's `covariance_prior` for the same prior."""
        return self._w0_inv * np.eye(_D)

    # --- Public API -------------------------------------------------------------------------------------------
    def fit(self, points, weights, init_means) -> "VBGMM":
        """Fit to `points` (N, 2) m with `weights` (N,) >= 0, from `init_means` (K, 2) m; returns self."""
        x, w, m_init = self._check_inputs(points, weights, init_means)
        k = len(m_init)
        self.lower_bounds_ = []
        self._kept = np.arange(k)
        self._into = np.arange(k)  # seed -> seed whose component took it over in a merge (itself otherwise)
        if len(x) == 0 or k == 0:
            return self._set_empty(0)
        self._origin = origin = (w @ x) / w.sum()
        m_init = (m_init - origin).T  # (2, K), like every per-component array here
        self._set_prior_means(m_init.copy() if self.mean_prior is None
                              else np.repeat((self.mean_prior - origin)[:, None], k, axis=1))
        feats = _features(x - origin)
        total = float(w.sum())

        # Initial responsibilities: the seeds with the prior (chick) covariance and equal weights; then an M step.
        s2 = self.chick_sigma_m ** 2
        coef = np.empty((6, k))
        coef[0] = coef[2] = -0.5 / s2
        coef[1] = 0.0
        coef[3:5] = m_init / s2
        coef[5] = -0.5 * (m_init[0] ** 2 + m_init[1] ** 2) / s2
        self._set_stats(self._e_step_stats(feats, w, coef)[0])
        self._prune()
        if len(self._kept) == 0:  # total scaled weight below prune_nk
            return self._set_empty(0)

        previous = -np.inf
        converged = False
        n_iter = 0
        next_merge_test = 0
        for n_iter in range(1, self.max_iter + 1):
            stats, log_rho, log_s, e_qz = self._e_step_stats(feats, w, self._coef)
            self._set_stats(stats)
            bound = self._bound(e_qz)
            self.lower_bounds_.append(bound)
            if self._prune():
                if len(self._kept) == 0:  # every component starved below prune_nk
                    return self._set_empty(n_iter)
                previous = -np.inf  # the bound of the smaller model is not comparable
                continue
            change = abs(bound - previous)
            settled = change < self.tol * total
            if self.merge and len(self._kept) > 1 and change < self.merge_tol * total \
                    and (settled or n_iter >= next_merge_test):
                next_merge_test = n_iter + _MERGE_TEST_EVERY
                if self._try_merge(w, log_rho, log_s):
                    previous = -np.inf
                    continue
            if settled:
                converged = True
                break
            previous = bound
        self.n_iter_ = n_iter
        self.converged_ = converged
        self.lower_bound_ = float(self.lower_bounds_[-1]) if self.lower_bounds_ else -np.inf
        self._publish()
        return self

    def predict_proba(self, points) -> np.ndarray:
        """Responsibilities (M, K') of the kept components for `points` (M, 2) m under the fitted posterior."""
        if not hasattr(self, "kept_"):
            raise RuntimeError("VBGMM.predict_proba called before fit")
        x = np.asarray(points, dtype=float).reshape(-1, _D)
        if len(self.kept_) == 0:
            return np.zeros((len(x), 0))
        log_rho = self._coef.T @ _features(x - self._origin)
        e = _exp_in_range(log_rho - log_rho.max(axis=0))
        return (e / e.sum(axis=0)).T

    # --- Input ------------------------------------------------------------------------------------------------
    def _check_inputs(self, points, weights, init_means):
        x = np.asarray(points, dtype=float)
        w = np.asarray(weights, dtype=float)
        m = np.asarray(init_means, dtype=float)
        if x.size == 0:
            x = x.reshape(0, _D)
        if m.size == 0:
            m = m.reshape(0, _D)
        if x.ndim != 2 or x.shape[1] != _D:
            raise ValueError(f"points must be (N, 2), got shape {x.shape}")
        if w.shape != (len(x),):
            raise ValueError(f"weights must be ({len(x)},), got shape {w.shape}")
        if m.ndim != 2 or m.shape[1] != _D:
            raise ValueError(f"init_means must be (K, 2), got shape {m.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(m))):
            raise ValueError("points and init_means must be finite")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError("weights must be finite and non-negative")
        used = w > 0
        if not np.all(used):
            x, w = x[used], w[used]
        return x, w * self.weight_scale, m

    # --- Steps (per-component arrays are (., K): one row per quantity) ----------------------------------------
    def _work(self, k: int, n: int):
        """Two (k, n) float arrays and a (k, n) bool array, reused from fit to fit (grown when too small): a fresh
        large array costs more in page faults than the arithmetic on it."""
        size = k * n
        if self._buffers is None or self._buffers[1].size < size:
            self._buffers = (np.empty((2, size)), np.empty(size, dtype=bool))
        floats, flags = self._buffers
        return floats[0, :size].reshape(k, n), floats[1, :size].reshape(k, n), flags[:size].reshape(k, n)

    def _e_step_stats(self, feats, w, coef):
        """E step (PRML (10.46), (10.49)) and the weighted statistics of its responsibilities.

        ln rho_nk is quadratic in x_n, so ln rho = coef^T feats with feats = [x^2, xy, y^2, x, y, 1] (6, N); the
        statistics sum_n w_n r_nk feats_n (6, K) are the second moments, N_k xbar_k and N_k. Arrays are (K, N) so
        that the reductions over components run along contiguous rows. Also returns ln rho - max_k ln rho (K, N) (a
        view of a work array: valid until the next E step), ln of its exp's sum over k (N,), so that ln r is their
        difference, and E[ln q(Z)] = sum_n w_n sum_k r_nk ln r_nk."""
        log_r, e, inside = self._work(coef.shape[1], feats.shape[1])
        np.matmul(coef.T, feats, out=log_r)
        # Each point's terms below e^-_RHO_RANGE of its largest (relative 6e-16, under the double's epsilon) are
        # taken as 0 without calling exp: most pairs are of points far from a component, and exp is the costly
        # element-wise call. Subtracting the largest also keeps the per-point sum >= 1 (no zero sum).
        top = np.maximum.reduce(log_r, axis=0)
        np.subtract(log_r, top, out=log_r)
        _exp_in_range(log_r, out=e, inside=inside)
        s = np.add.reduce(e, axis=0)
        log_s = np.log(s)
        e *= w / s  # w_n r_nk
        stats = feats @ e.T
        e_qz = float(np.vdot(stats, coef) - w @ (top + log_s))
        return stats, log_r, log_s, e_qz

    def _set_prior_means(self, m0):
        """m0 (2, K), and the prior's part of W^-1 in (10.62) below: W0^-1 + beta0 m0 m0^T as rows (a, b, c)."""
        self._m0 = m0
        self._b0m0 = self.beta0 * m0
        wi0 = np.empty((3, m0.shape[1]))
        wi0[0] = self._w0_inv + self._b0m0[0] * m0[0]
        wi0[1] = self._b0m0[0] * m0[1]
        wi0[2] = self._w0_inv + self._b0m0[1] * m0[1]
        self._wi0 = wi0

    def _posterior(self, stats, b0m0, wi0):
        """q(mu, Lambda) from the weighted statistics, PRML (10.60)-(10.63), vectorised over columns: N_k, beta_k,
        nu_k, m_k (2, K), W_k^-1 = W0^-1 + sum_n w r x x^T + beta0 m0 m0^T - beta m m^T (an equivalent form of
        (10.62)) as rows (a, b, c) of [[a, b], [b, c]], and |W_k^-1|."""
        nk = stats[5]
        beta = self.beta0 + nk
        m = (b0m0 + stats[3:5]) / beta
        wi = wi0 + stats[0:3] - (beta * m)[_ROW_A] * m[_ROW_B]
        return nk, beta, self.nu0 + nk, m, wi, wi[0] * wi[2] - wi[1] * wi[1]

    def _set_stats(self, stats):
        """M step: the posterior from the statistics, and the E-step coefficients of PRML (10.64)-(10.66)."""
        self._stats = stats
        nk, beta, nu, m, wi, det_wi = self._post = self._posterior(stats, self._b0m0, self._wi0)
        self._alpha = alpha = self.alpha0 + nk
        self._alpha_sum = alpha_sum = float(alpha.sum())
        # E ln|Lambda| = psi(nu/2) + psi((nu-1)/2) + D ln 2 + ln|W| = 2 psi(nu - 1) - ln|W^-1| (duplication formula)
        self._ln_det_wi = ln_det_wi = np.log(det_wi)
        e_ln_lam = 2.0 * digamma(nu - 1.0) - ln_det_wi
        e_ln_pi = digamma(alpha) - digamma(alpha_sum)
        # ln rho = E ln pi + E ln|Lambda| / 2 - D/2 ln 2pi - D / (2 beta) - 1/2 (x - m)^T E[Lambda] (x - m), with
        # E[Lambda] = nu W = nu / |W^-1| [[c, -b], [-b, a]]: coefficients of x^2, xy, y^2, x, y, 1.
        coef = np.empty((6, len(nk)))
        coef[0:3] = wi[::-1] * ((nu / det_wi) * _QUAD_SIGNS)
        coef[3] = -2.0 * coef[0] * m[0] - coef[1] * m[1]
        coef[4] = -coef[1] * m[0] - 2.0 * coef[2] * m[1]
        coef[5] = e_ln_pi + 0.5 * e_ln_lam - 1.0 / beta - _LN_2PI - 0.5 * (coef[3] * m[0] + coef[4] * m[1])
        self._coef = coef

    def _component_bound(self, nk, beta, nu, ln_det_wi):
        """E[ln p(X_k | mu, Lambda)] + E[ln p(mu, Lambda)] - E[ln q(mu, Lambda)] per component at the optimal q
        (PRML (10.71), (10.74), (10.77) with (B.79), (B.82)), which reduces to
        ln B(W0, nu0) - ln B(W_k, nu_k) + D/2 ln(beta0 / beta_k) - N_k D/2 ln 2pi
        = c0 + ln Gamma(nu_k - 1) - nu_k/2 ln|W_k^-1| - ln beta_k - N_k ln 2pi (D = 2)."""
        return self._bound_c0 + gammaln(nu - 1.0) - 0.5 * nu * ln_det_wi - np.log(beta) - nk * _LN_2PI

    def _dirichlet_bound(self, k, alpha_sum, gammaln_alpha_sum):
        """E[ln p(Z|pi)] + E[ln p(pi)] - E[ln q(pi)] (PRML (10.72), (10.73), (10.76)) at alpha_k = alpha0 + N_k,
        which reduces to ln C(alpha0, ..., alpha0) - ln C(alpha)."""
        return math.lgamma(k * self.alpha0) - k * self._gammaln_alpha0 - math.lgamma(alpha_sum) + gammaln_alpha_sum

    def _bound(self, e_qz: float) -> float:
        """The evidence lower bound (PRML (10.70)) of the weighted data, all constants included."""
        nk, beta, nu = self._post[:3]
        # Kept for the merge test, which is made on the state the bound was computed for.
        self._ln_g_alpha = gammaln(self._alpha)
        self._g = self._component_bound(nk, beta, nu, self._ln_det_wi)
        return float(self._dirichlet_bound(len(nk), self._alpha_sum, self._ln_g_alpha.sum()) + self._g.sum() - e_qz)

    def _try_merge(self, w, log_rho, log_s) -> bool:
        """Merge the pair of components whose merger raises the lower bound most, if any does (see module doc)."""
        nk, m = self._post[0], self._post[3]
        k = len(nk)
        i, j = _pairs(k)
        near = (m[0, i] - m[0, j]) ** 2 + (m[1, i] - m[1, j]) ** 2 < self.merge_radius_m ** 2
        if not near.any():
            return False
        i, j = i[near], j[near]
        big = np.where(nk[i] >= nk[j], i, j)  # the merged component keeps the prior (the seed) of the larger one
        stats = self._stats
        nk_m, beta_m, nu_m, _, _, det_wi_m = self._posterior(stats[:, i] + stats[:, j], self._b0m0[:, big],
                                                              self._wi0[:, big])
        g, ln_g_alpha = self._g, self._ln_g_alpha
        gain = self._component_bound(nk_m, beta_m, nu_m, np.log(det_wi_m)) - g[i] - g[j]
        a_sum = self._alpha_sum
        gain += (self._dirichlet_bound(k - 1, a_sum - self.alpha0,
                                       gammaln(self.alpha0 + nk_m) - ln_g_alpha[i] - ln_g_alpha[j])
                 - self._dirichlet_bound(k, a_sum, 0.0))
        # The entropy of q(z) lost in the merger can only lower the gain: only pairs that gain without it are tried.
        hopeful = gain > 0
        if not np.any(hopeful):
            return False
        i, j, big, gain = i[hopeful], j[hopeful], big[hopeful], gain[hopeful]
        # Entropy of q(z) lost: sum_n w_n [s ln s - r_i ln r_i - r_j ln r_j], s = r_i + r_j.
        lri, lrj = log_rho[i] - log_s, log_rho[j] - log_s
        ri, rj = _exp_in_range(lri), _exp_in_range(lrj)
        s = ri + rj
        gain -= (s * np.log(np.maximum(s, 1e-300)) - ri * lri - rj * lrj) @ w
        best = int(np.argmax(gain))
        if not gain[best] > 0:
            return False
        into, gone = int(big[best]), int(i[best] + j[best] - big[best])
        stats = stats.copy()
        stats[:, into] += stats[:, gone]
        keep = np.ones(k, dtype=bool)
        keep[gone] = False
        self._into[self._into == self._kept[gone]] = self._kept[into]
        self._drop(keep, stats)
        return True

    def _prune(self) -> bool:
        """Remove the components with N_k < prune_nk; the others' q(mu, Lambda) are unchanged."""
        nk = self._post[0]
        if nk.min() >= self.prune_nk:
            return False
        self._drop(nk >= self.prune_nk, self._stats)
        return True

    def _drop(self, keep, stats):
        self._kept = self._kept[keep]
        self._set_prior_means(self._m0[:, keep])
        self._set_stats(stats[:, keep])

    # --- Results ----------------------------------------------------------------------------------------------
    def _publish(self):
        nk, _, nu, m, wi = self._post[:5]
        cov = np.empty((len(nu), _D, _D))
        cov[:, 0, 0] = wi[0] / nu
        cov[:, 0, 1] = cov[:, 1, 0] = wi[1] / nu
        cov[:, 1, 1] = wi[2] / nu
        self.means_ = m.T + self._origin
        self.covariances_ = cov
        self.weights_ = self._alpha / self._alpha.sum()
        self.nk_ = nk.copy()
        self.kept_ = self._kept.copy()
        present = np.zeros(len(self._into), dtype=bool)  # which seeds are kept (np.isin sorts: slower here)
        present[self._kept] = True
        self.merged_into_ = np.where(present[self._into], self._into, -1)

    def _set_empty(self, n_iter: int) -> "VBGMM":
        self._origin = np.zeros(_D)
        self._coef = np.zeros((6, 0))
        self.means_ = np.zeros((0, _D))
        self.covariances_ = np.zeros((0, _D, _D))
        self.weights_ = np.zeros(0)
        self.nk_ = np.zeros(0)
        self.kept_ = np.zeros(0, dtype=np.intp)
        self.merged_into_ = np.full(len(self._into), -1, dtype=np.intp)
        self.n_iter_ = n_iter
        self.converged_ = True
        self.lower_bound_ = 0.0
        return self


_QUAD_SIGNS = np.array([[-0.5], [1.0], [-0.5]])  # coef of x^2, xy, y^2 from nu/|W^-1| * (c, b, a)
_ROW_A, _ROW_B = np.array([0, 0, 1]), np.array([0, 1, 1])  # m m^T as rows (xx, xy, yy) = m[_ROW_A] * m[_ROW_B]


_PAIRS: dict = {}


def _pairs(k: int):
    """Index arrays (i, j), i < j, of the pairs of k components (cached)."""
    if k not in _PAIRS:
        _PAIRS[k] = np.triu_indices(k, 1)
    return _PAIRS[k]


def _exp_in_range(log_values: np.ndarray, out: np.ndarray | None = None,
                  inside: np.ndarray | None = None) -> np.ndarray:
    """exp of values <= 0, with 0 for those below -_RHO_RANGE (not evaluated), into `out` if given (`inside`: a
    bool work array of the same shape for the mask)."""
    e = np.zeros_like(log_values) if out is None else out
    if out is not None:
        e.fill(0.0)
    np.exp(log_values, out=e, where=np.greater(log_values, -_RHO_RANGE, out=inside))
    return e


def _features(x: np.ndarray) -> np.ndarray:
    """(6, N): [x^2, xy, y^2, x, y, 1] per point; ln rho and the sufficient statistics are linear in these."""
    f = np.empty((6, len(x)))
    f[0] = x[:, 0] * x[:, 0]
    f[1] = x[:, 0] * x[:, 1]
    f[2] = x[:, 1] * x[:, 1]
    f[3:5] = x.T
    f[5] = 1.0
    return f
