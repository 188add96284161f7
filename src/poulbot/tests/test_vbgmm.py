"""The VB-GMM chick detector: against scikit-learn's BayesianGaussianMixture with the same priors (iteration by
iteration, and through its public API), against a direct transcription of PRML §10.2 (E step, M step and the full
lower bound with weights), weighted = replicated points, and the behaviour the tracker relies on, on chicks
rasterised like the foreground detector's output: two touching chicks stay two, one chick with several seeds ends
as one, seeds without data are pruned and `kept_` / `merged_into_` name the seeds, convergence, edge cases."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.special import digamma, gammaln
from sklearn import mixture as sklearn_mixture  # a project requirement (requirements.txt): the reference

from poulbot.tracking.vbgmm import VBGMM

PIXEL_M = 0.004  # full-resolution pixel on the floor under the simulated camera (1032 x 778 px over ~3.1 m)


def chicks(centres, angles=None, a=0.045, b=0.0275, pixel_m=PIXEL_M, bin_m=0.01, phase=(0.0013, 0.0029)):
    """Foreground of chicks seen from above, as the detector bins it: ellipses of semi-axes a x b (a 9 x 5.5 cm
    chick) rasterised on the camera's pixel grid, pixels counted in 1 cm floor bins. Returns (points, weights)."""
    centres = np.atleast_2d(np.asarray(centres, dtype=float))
    angles = np.zeros(len(centres)) if angles is None else np.broadcast_to(np.asarray(angles, float), len(centres))
    lo, hi = centres.min(axis=0) - 0.06, centres.max(axis=0) + 0.06
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], pixel_m) + phase[0], np.arange(lo[1], hi[1], pixel_m) + phase[1])
    pixels = np.column_stack([gx.ravel(), gy.ravel()])
    inside = np.zeros(len(pixels), dtype=bool)
    for (cx, cy), t in zip(centres, angles):
        dx, dy = pixels[:, 0] - cx, pixels[:, 1] - cy
        u, v = dx * np.cos(t) + dy * np.sin(t), -dx * np.sin(t) + dy * np.cos(t)
        inside |= (u / a) ** 2 + (v / b) ** 2 <= 1.0
    cells, counts = np.unique(np.floor(pixels[inside] / bin_m).astype(int), axis=0, return_counts=True)
    return (cells + 0.5) * bin_m, counts.astype(float)


def blobs(rng, centres, n, sigma=0.02):
    return np.vstack([c + sigma * rng.standard_normal((n, 2)) for c in np.asarray(centres, float)])


# --- Reference implementations --------------------------------------------------------------------------------
class SeededBGM(sklearn_mixture.BayesianGaussianMixture):
    """scikit-learn's VB mixture started from given responsibilities (`seed_resp`, through its initialisation
    hook) instead of k-means, so that both implementations start from the same point."""

    def _initialize_parameters(self, X, random_state, xp=None):
        self._initialize(X, self.seed_resp)


def seed_responsibilities(points, init_means, sigma):
    d2 = ((points[:, None, :] - np.asarray(init_means)[None]) ** 2).sum(axis=2)
    log_r = -0.5 * d2 / sigma ** 2
    r = np.exp(log_r - log_r.max(axis=1, keepdims=True))
    return r / r.sum(axis=1, keepdims=True)


def sklearn_like(model: VBGMM, n_components: int, mean_prior, **kwargs):
    """The scikit-learn parameterisation of `model`'s priors: weight_concentration_prior = alpha0,
    mean_precision_prior = beta0, degrees_of_freedom_prior = nu0, covariance_prior = W0^-1 (scikit-learn's
    covariance_prior is the inverse of the Wishart scale matrix: it adds it to N_k S_k, then divides by nu_k)."""
    return dict(n_components=n_components, covariance_type="full",
                weight_concentration_prior_type="dirichlet_distribution",
                weight_concentration_prior=model.alpha0, mean_precision_prior=model.beta0,
                mean_prior=np.asarray(mean_prior, float), degrees_of_freedom_prior=model.nu0,
                covariance_prior=model.chick_sigma_m ** 2 * model.nu0 * np.eye(2), reg_covar=0.0, **kwargs)


def ln_wishart_b(W, nu):
    """ln B(W, nu), PRML (B.79), D = 2."""
    D = 2
    return (-0.5 * nu * np.linalg.slogdet(W)[1]
            - (0.5 * nu * D * np.log(2) + 0.25 * D * (D - 1) * np.log(np.pi)
               + sum(gammaln(0.5 * (nu + 1 - i)) for i in range(1, D + 1))))


def prml_e_step(X, w, q):
    """PRML (10.46), (10.49), (10.64)-(10.66), component by component."""
    D = 2
    alpha, beta, m, W, nu = q
    e_ln_pi = digamma(alpha) - digamma(alpha.sum())
    log_rho = np.empty((len(X), len(alpha)))
    for k in range(len(alpha)):
        e_ln_lam = sum(digamma(0.5 * (nu[k] + 1 - i)) for i in range(1, D + 1)) + D * np.log(2) \
            + np.linalg.slogdet(W[k])[1]
        d = X - m[k]
        quad = D / beta[k] + nu[k] * np.einsum("ni,ij,nj->n", d, W[k], d)
        log_rho[:, k] = e_ln_pi[k] + 0.5 * e_ln_lam - 0.5 * D * np.log(2 * np.pi) - 0.5 * quad
    r = np.exp(log_rho - log_rho.max(axis=1, keepdims=True))
    return r / r.sum(axis=1, keepdims=True)


def prml_m_step(X, w, r, prior):
    """PRML (10.51)-(10.53), (10.58), (10.60)-(10.63) with N_k = sum_n w_n r_nk etc."""
    alpha0, beta0, m0, W0, nu0 = prior
    wr = r * w[:, None]
    nk = wr.sum(axis=0)
    xbar = (wr.T @ X) / nk[:, None]
    K = r.shape[1]
    S = np.array([(wr[:, k, None] * (X - xbar[k])).T @ (X - xbar[k]) / nk[k] for k in range(K)])
    beta = beta0 + nk
    m = (beta0 * m0 + nk[:, None] * xbar) / beta[:, None]
    W = np.array([np.linalg.inv(np.linalg.inv(W0) + nk[k] * S[k]
                                + beta0 * nk[k] / (beta0 + nk[k]) * np.outer(xbar[k] - m0[k], xbar[k] - m0[k]))
                  for k in range(K)])
    return (alpha0 + nk, beta, m, W, nu0 + nk), (nk, xbar, S)


def prml_bound(X, w, r, q, stats, prior):
    """The full lower bound, PRML (10.70)-(10.77), term by term, with weighted points."""
    D = 2
    alpha0, beta0, m0, W0, nu0 = prior
    alpha, beta, m, W, nu = q
    nk, xbar, S = stats
    K = len(alpha)
    e_ln_pi = digamma(alpha) - digamma(alpha.sum())
    e_ln_lam = np.array([sum(digamma(0.5 * (nu[k] + 1 - i)) for i in range(1, D + 1)) + D * np.log(2)
                         + np.linalg.slogdet(W[k])[1] for k in range(K)])
    ln_c = lambda a: gammaln(a.sum()) - gammaln(a).sum()  # noqa: E731
    e_p_x = 0.5 * sum(nk[k] * (e_ln_lam[k] - D / beta[k] - nu[k] * np.trace(S[k] @ W[k])
                               - nu[k] * (xbar[k] - m[k]) @ W[k] @ (xbar[k] - m[k]) - D * np.log(2 * np.pi))
                      for k in range(K))
    e_p_z = nk @ e_ln_pi
    e_p_pi = ln_c(np.full(K, alpha0)) + (alpha0 - 1) * e_ln_pi.sum()
    e_p_mu_lam = (0.5 * sum(D * np.log(beta0 / (2 * np.pi)) + e_ln_lam[k] - D * beta0 / beta[k]
                            - beta0 * nu[k] * (m[k] - m0[k]) @ W[k] @ (m[k] - m0[k]) for k in range(K))
                  + K * ln_wishart_b(W0, nu0) + 0.5 * (nu0 - D - 1) * e_ln_lam.sum()
                  - 0.5 * sum(nu[k] * np.trace(np.linalg.inv(W0) @ W[k]) for k in range(K)))
    e_q_z = np.sum(w[:, None] * r * np.log(np.where(r > 0, r, 1.0)))
    e_q_pi = (alpha - 1) @ e_ln_pi + ln_c(alpha)
    entropy = [-ln_wishart_b(W[k], nu[k]) - 0.5 * (nu[k] - D - 1) * e_ln_lam[k] + 0.5 * nu[k] * D for k in range(K)]
    e_q_mu_lam = sum(0.5 * e_ln_lam[k] + 0.5 * D * np.log(beta[k] / (2 * np.pi)) - 0.5 * D - entropy[k]
                     for k in range(K))
    return e_p_x + e_p_z + e_p_pi + e_p_mu_lam - e_q_z - e_q_pi - e_q_mu_lam


def state_of(model: VBGMM):
    """(alpha, beta, m, W, nu) of a fitted model, read back from its public results."""
    nk = model.nk_
    nu = model.nu0 + nk
    W = np.linalg.inv(model.covariances_ * nu[:, None, None])
    return model.alpha0 + nk, model.beta0 + nk, model.means_, W, nu


# --- Against scikit-learn and PRML -----------------------------------------------------------------------------
def test_matches_sklearn_iteration_by_iteration_from_the_same_start():
    rng = np.random.default_rng(0)
    centres = np.array([[0.5, 0.5], [0.6, 0.52], [0.9, 0.8]])
    X = blobs(rng, centres, 60)
    seeds = np.vstack([centres + 0.01 * rng.standard_normal(centres.shape), [[1.5, 1.5], [0.55, 0.5]]])
    ours = VBGMM(mean_prior=X.mean(axis=0), merge=False, prune_nk=0.0, tol=0.0, max_iter=40)
    ours.fit(X, np.ones(len(X)), seeds)
    ref = SeededBGM(**sklearn_like(ours, len(seeds), X.mean(axis=0), tol=0.0, max_iter=40))
    ref.seed_resp = seed_responsibilities(X, seeds, ours.chick_sigma_m)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning: tol = 0 never converges
        ref.fit(X)
    assert_array_equal(ours.kept_, np.arange(5))
    assert_allclose(ours.means_, ref.means_, rtol=0, atol=1e-12)
    assert_allclose(ours.covariances_, ref.covariances_, rtol=1e-9, atol=1e-14)
    assert_allclose(ours.weights_, ref.weights_, rtol=1e-9, atol=1e-15)
    assert_allclose(ours.nk_, ref.weight_concentration_ - ours.alpha0, rtol=1e-9, atol=1e-9)
    assert_allclose(ours.predict_proba(X), ref.predict_proba(X), rtol=0, atol=1e-9)
    # scikit-learn drops the bound's constants: the two bounds differ by one constant, iteration after iteration.
    offset = np.array(ours.lower_bounds_) - np.array(ref.lower_bounds_)
    assert len(offset) == 40
    assert np.ptp(offset) < 1e-8 * abs(ours.lower_bound_)
    assert np.all(np.diff(ours.lower_bounds_) > -1e-9 * abs(ours.lower_bound_))  # VB never lowers the bound
    # The same test on the change of the bound (ours per unit weight): they stop on the same iteration.
    ours_tol = VBGMM(mean_prior=X.mean(axis=0), merge=False, prune_nk=0.0, tol=1e-3 / len(X), max_iter=200)
    ours_tol.fit(X, np.ones(len(X)), seeds)
    ref_tol = SeededBGM(**sklearn_like(ours, len(seeds), X.mean(axis=0), tol=1e-3, max_iter=200))
    ref_tol.seed_resp = ref.seed_resp
    ref_tol.fit(X)
    assert ours_tol.converged_ and ref_tol.converged_
    assert ours_tol.n_iter_ == ref_tol.n_iter_


@pytest.mark.parametrize("n_per_blob", [30, 150])
def test_finds_the_same_clusters_as_sklearn_with_the_same_priors(n_per_blob):
    """scikit-learn from its own k-means start with 5 components, ours from 5 seeds (3 near the blobs, 1 far,
    1 between two blobs): the same 3 effective components at the same places."""
    rng = np.random.default_rng(n_per_blob)
    centres = np.array([[0.5, 0.5], [0.62, 0.5], [0.9, 0.8]])
    X = blobs(rng, centres, n_per_blob)
    ours = VBGMM(mean_prior=X.mean(axis=0))
    ours.fit(X, np.ones(len(X)), np.vstack([centres + 0.01, [[1.5, 1.5], [0.52, 0.53]]]))
    ref = sklearn_mixture.BayesianGaussianMixture(**sklearn_like(ours, 5, X.mean(axis=0), tol=1e-8, max_iter=2000,
                                                                 random_state=0))
    ref.fit(X)
    ref_nk = ref.weight_concentration_ - ours.alpha0
    effective = ref_nk > 1.0
    assert effective.sum() == 3 == len(ours.kept_)
    assert_array_equal(ours.kept_, [0, 1, 2])
    ref_means = ref.means_[effective][np.argsort(ref.means_[effective][:, 0])]
    assert np.abs(ours.means_ - ref_means).max() < 1e-4  # 0.1 mm
    assert_allclose(np.sort(ours.nk_), np.sort(ref_nk[effective]), rtol=1e-3)
    # Posterior means: each blob's mean pulled towards the common prior mean by beta0 / (beta0 + N_k).
    blob_means = X.reshape(3, n_per_blob, 2).mean(axis=1)
    expected = (ours.beta0 * X.mean(axis=0) + n_per_blob * blob_means) / (ours.beta0 + n_per_blob)
    assert np.abs(ours.means_ - expected).max() < 0.001


def test_each_step_and_the_bound_match_prml_on_weighted_points():
    """E step, M step and the full lower bound (all constants) against a direct transcription of PRML §10.2,
    on weighted points with a weight scale, per-component prior means (the seeds), and a starved component."""
    points, weights = chicks([[1.0, 1.0], [1.05, 1.01], [1.3, 1.0]], [0.2, 1.0, 2.0])
    seeds = np.array([[1.0, 1.01], [1.06, 1.0], [1.28, 1.02], [1.6, 1.0]])
    scale = 0.37
    kwargs = dict(nu0=20.0, beta0=0.5, alpha0=0.01, weight_scale=scale, merge=False, prune_nk=0.0, tol=0.0)
    x, w = points, weights * scale
    m = VBGMM(**kwargs)
    prior = (m.alpha0, m.beta0, seeds, np.eye(2) / (m.nu0 * m.chick_sigma_m ** 2), m.nu0)

    # Initial M step from the seeds' responsibilities under the prior covariance.
    start = VBGMM(max_iter=0, **kwargs).fit(points, weights, seeds)
    q0, _ = prml_m_step(x, w, seed_responsibilities(x, seeds, m.chick_sigma_m), prior)
    assert_allclose(start.means_, q0[2], atol=1e-12)
    assert_allclose(state_of(start)[3], q0[3], rtol=1e-9, atol=1e-9)
    assert not start.converged_ and start.n_iter_ == 0

    for n in (1, 2, 5):
        before = VBGMM(max_iter=n - 1, **kwargs).fit(points, weights, seeds)
        after = VBGMM(max_iter=n, **kwargs).fit(points, weights, seeds)
        r = prml_e_step(x, w, state_of(before))
        q, stats = prml_m_step(x, w, r, prior)
        assert_allclose(after.means_, q[2], atol=1e-12)
        assert_allclose(after.covariances_, np.linalg.inv(q[3] * q[4][:, None, None]), rtol=1e-9, atol=1e-15)
        assert_allclose(after.nk_, stats[0], rtol=1e-9, atol=1e-12)
        assert_allclose(after.weights_, q[0] / q[0].sum(), rtol=1e-9)
        assert after.lower_bound_ == pytest.approx(prml_bound(x, w, r, q, stats, prior), rel=1e-10)
        assert_allclose(before.predict_proba(points), r, atol=1e-10)
    assert after.nk_[3] < 1e-6  # the seed far from the chicks is starved


def test_weighted_points_equal_replicated_points():
    rng = np.random.default_rng(4)
    points, _ = chicks([[0.8, 0.8], [0.86, 0.8], [1.0, 0.9]], [0.0, 1.2, 0.4])
    counts = rng.integers(1, 6, len(points))
    seeds = np.array([[0.8, 0.81], [0.85, 0.79], [1.01, 0.9], [1.3, 0.9]])
    weighted = VBGMM().fit(points, counts.astype(float), seeds)
    replicated = VBGMM().fit(np.repeat(points, counts, axis=0), np.ones(counts.sum()), seeds)
    assert_array_equal(weighted.kept_, replicated.kept_)
    assert weighted.n_iter_ == replicated.n_iter_
    assert_allclose(weighted.means_, replicated.means_, rtol=0, atol=1e-12)
    assert_allclose(weighted.covariances_, replicated.covariances_, rtol=1e-9)
    assert_allclose(weighted.nk_, replicated.nk_, rtol=1e-9)
    assert weighted.lower_bound_ == pytest.approx(replicated.lower_bound_, rel=1e-10)
    # weight_scale multiplies the weights, and nothing else.
    scaled = VBGMM(weight_scale=0.5).fit(points, counts.astype(float), seeds)
    halved = VBGMM().fit(points, 0.5 * counts, seeds)
    assert_allclose(scaled.means_, halved.means_, atol=1e-12)
    assert scaled.lower_bound_ == pytest.approx(halved.lower_bound_, rel=1e-12)
    assert not np.allclose(scaled.nk_.sum(), weighted.nk_.sum())


# --- What the tracker relies on ---------------------------------------------------------------------------------
TOUCHING = {  # two chicks 5 cm apart: body axes (rad) relative to the line between them, semi-axes (m), bounds on
    # the error of the means (m) and on the relative difference of the two N_k
    "side by side": ((np.pi / 2, np.pi / 2), 0.045, 0.0275, 0.003, 0.05),  # touching
    "round": ((0.0, 0.0), 0.025, 0.025, 0.003, 0.05),  # chick-sized discs, touching
    # Overlapping bodies (one over the other's side or tail): which pixels are whose is ambiguous, and the Gaussian
    # components sit a few mm off the bodies' centres.
    "crossed": ((np.pi / 4, -np.pi / 4), 0.045, 0.0275, 0.006, 0.2),
    "end to end": ((0.0, 0.0), 0.045, 0.0275, 0.01, 0.2),
    "T": ((0.0, np.pi / 2), 0.045, 0.0275, 0.01, 0.2),
}


@pytest.mark.parametrize("layout", TOUCHING)
def test_two_touching_chicks_stay_two_components(layout):
    rng = np.random.default_rng(len(layout))
    centres = np.array([[1.0, 1.0], [1.05, 1.0]])
    angles, a, b, max_error_m, nk_rtol = TOUCHING[layout]
    points, weights = chicks(centres, angles, a=a, b=b)
    for _ in range(5):
        seeds = centres + rng.normal(0.0, 0.01, centres.shape)
        model = VBGMM().fit(points, weights, seeds)
        assert_array_equal(model.kept_, [0, 1])
        assert_array_equal(model.merged_into_, [0, 1])
        assert np.hypot(*(model.means_ - centres).T).max() < max_error_m
        assert_allclose(model.nk_, [weights.sum() / 2] * 2, rtol=nk_rtol)
        assert model.converged_


@pytest.mark.parametrize("n_seeds", [2, 3, 4])
def test_one_chick_with_several_seeds_ends_as_one_component(n_seeds):
    rng = np.random.default_rng(n_seeds)
    for trial in range(6):
        centre = np.array([1.0, 1.0]) + rng.uniform(-0.005, 0.005, 2)
        points, weights = chicks(centre, rng.uniform(0, np.pi), phase=rng.uniform(0, PIXEL_M, 2))
        seeds = centre + rng.normal(0.0, 0.015, (n_seeds, 2))
        model = VBGMM().fit(points, weights, seeds)
        assert len(model.kept_) == 1
        (survivor,) = model.kept_
        assert model.merged_into_[survivor] == survivor
        assert set(model.merged_into_) <= {survivor, -1}  # the others merged into it, or starved and pruned
        assert (model.merged_into_ == survivor).sum() >= 2  # at least one merge: pruning alone is too slow
        assert np.hypot(*(model.means_[0] - centre)) < 0.003
        assert model.nk_[0] == pytest.approx(weights.sum())
        assert model.converged_


def test_plain_vb_keeps_a_duplicate_seed_on_a_well_observed_chick():
    """Why the merge test exists: without it the two halves of a chick (N_k ~ 120 each) are a fixed point of VB,
    although one component has the higher bound."""
    centre = np.array([1.0, 1.0])
    points, weights = chicks(centre, 0.3)
    seeds = centre + np.array([[-0.01, 0.0], [0.012, 0.005]])
    plain = VBGMM(merge=False, max_iter=1000).fit(points, weights, seeds)
    assert len(plain.kept_) == 2 and min(plain.nk_) > 100
    one = VBGMM(merge=False).fit(points, weights, seeds[:1])
    merged = VBGMM().fit(points, weights, seeds)
    assert len(merged.kept_) == 1
    assert merged.lower_bound_ > plain.lower_bound_ + 5 and one.lower_bound_ > plain.lower_bound_ + 5
    # With few effective observations per chick the Dirichlet prior prunes the duplicate by itself.
    few = VBGMM(merge=False, weight_scale=0.1, nu0=15.0, prune_nk=0.1).fit(points, weights, seeds)
    assert len(few.kept_) == 1


def test_a_weak_prior_splits_a_chick_and_the_chick_sized_prior_does_not():
    """The priors are the size of a chick on purpose: with nu0 = D + 1 the data shape the components freely and two
    seeds split one chick's elongated blob (plain VB), with the default they do not (merge on)."""
    centre = np.array([1.0, 1.0])
    points, weights = chicks(centre, 0.3)
    seeds = centre + np.array([[-0.02, -0.006], [0.02, 0.006]])  # at both ends of the body
    weak = VBGMM(nu0=3.0, merge=False).fit(points, weights, seeds)
    assert len(weak.kept_) == 2
    assert np.all(np.linalg.eigvalsh(weak.covariances_)[:, 0] < 0.6 * 0.02 ** 2)  # narrower than a chick
    assert len(VBGMM().fit(points, weights, seeds).kept_) == 1


def test_pruning_keeps_the_seeds_that_have_chicks():
    """5 seeds on 3 chicks: seed 1 far from any chick, seed 3 a duplicate of seed 0's chick."""
    centres = np.array([[0.5, 0.5], [0.9, 0.6], [0.7, 1.0]])
    points, weights = chicks(centres, [0.3, 1.5, 2.5])
    seeds = np.array([centres[0] + [0.004, -0.003], [1.5, 1.5], centres[1] + [-0.005, 0.004],
                      centres[0] + [0.02, 0.015], centres[2] + [0.003, 0.006]])
    model = VBGMM().fit(points, weights, seeds)
    assert_array_equal(model.kept_, [0, 2, 4])
    assert_array_equal(model.merged_into_, [0, -1, 2, 0, 4])
    assert np.hypot(*(model.means_ - centres).T).max() < 0.003
    assert_allclose(model.weights_, [1 / 3] * 3, rtol=0.05)
    assert model.weights_.sum() == pytest.approx(1.0)
    # Plain VB with a sparse Dirichlet prunes the far seed too; the duplicate needs the merge.
    plain = VBGMM(merge=False).fit(points, weights, seeds)
    assert 1 not in plain.kept_


@pytest.mark.parametrize("distance_m", [0.12, 0.3, 2.0])
def test_a_seed_with_no_data_near_it_is_pruned(distance_m):
    centre = np.array([1.0, 1.0])
    points, weights = chicks(centre, 0.7)
    model = VBGMM().fit(points, weights, [centre + [0.005, 0.0], centre + [distance_m / np.sqrt(2)] * 2])
    assert_array_equal(model.kept_, [0])
    assert_array_equal(model.merged_into_, [0, -1])
    assert model.nk_[0] == pytest.approx(weights.sum())
    assert np.hypot(*(model.means_[0] - centre)) < 0.003


def test_convergence_flag_and_iteration_count():
    centres = np.array([[1.0, 1.0], [1.06, 1.02], [1.3, 1.1]])
    points, weights = chicks(centres, [0.0, 2.0, 1.0])
    seeds = centres + 0.01
    model = VBGMM().fit(points, weights, seeds)
    assert model.converged_ and 1 < model.n_iter_ < model.max_iter
    assert len(model.lower_bounds_) == model.n_iter_
    assert model.lower_bound_ == model.lower_bounds_[-1]
    change = abs(model.lower_bounds_[-1] - model.lower_bounds_[-2])
    assert change < model.tol * weights.sum()
    assert np.all(np.diff(model.lower_bounds_) > -1e-9 * abs(model.lower_bound_))
    tighter = VBGMM(tol=1e-8).fit(points, weights, seeds)
    assert tighter.converged_ and tighter.n_iter_ > model.n_iter_
    assert np.abs(tighter.means_ - model.means_).max() < 0.001
    capped = VBGMM(max_iter=2).fit(points, weights, seeds)
    assert not capped.converged_ and capped.n_iter_ == 2 and len(capped.lower_bounds_) == 2
    # Predictions of the filters that are already right: a few iterations.
    assert VBGMM().fit(points, weights, model.means_).n_iter_ <= model.n_iter_


def test_fitting_is_translation_equivariant():
    centres = np.array([[0.3, 0.4], [0.35, 0.41]])
    points, weights = chicks(centres, [1.0, 0.2])
    seeds = centres + [[0.01, 0.0], [0.0, -0.01]]
    shift = np.array([2.1, 1.7])
    a = VBGMM().fit(points, weights, seeds)
    b = VBGMM().fit(points + shift, weights, seeds + shift)
    assert_allclose(b.means_, a.means_ + shift, atol=1e-9)
    assert_allclose(b.covariances_, a.covariances_, rtol=1e-6)
    assert b.lower_bound_ == pytest.approx(a.lower_bound_, rel=1e-9)


def test_one_model_refitted_on_problems_of_other_sizes_gives_the_fresh_results():
    # The E step's work arrays are kept between fits and reshaped: a small fit after a large one, and a large one
    # after a small one, must give what a new model gives.
    rng = np.random.default_rng(5)
    problems = []
    for count in (12, 3, 20, 1):
        centres = rng.uniform(0.2, 1.5, (count, 2))
        points, weights = chicks(centres, rng.uniform(0, np.pi, count))
        problems.append((points, weights, centres + rng.normal(0, 0.01, centres.shape)))
    reused = VBGMM()
    for points, weights, seeds in problems + problems[::-1]:
        reused.fit(points, weights, seeds)
        fresh = VBGMM().fit(points, weights, seeds)
        assert_array_equal(reused.kept_, fresh.kept_)
        assert_allclose(reused.means_, fresh.means_, rtol=0, atol=1e-12)
        assert reused.lower_bound_ == fresh.lower_bound_


def test_predict_proba():
    centres = np.array([[1.0, 1.0], [1.2, 1.0]])
    points, weights = chicks(centres)
    model = VBGMM().fit(points, weights, centres)
    proba = model.predict_proba(np.vstack([centres, [[1.1, 1.0]]]))
    assert proba.shape == (3, 2)
    assert_allclose(proba.sum(axis=1), 1.0)
    assert proba[0, 0] > 0.999 and proba[1, 1] > 0.999
    assert proba[2, 0] == pytest.approx(0.5, abs=0.1)
    far = model.predict_proba([[3.0, 3.0]])  # ln rho ~ -10^4 for every component: normalised in log space
    assert np.all(np.isfinite(far)) and far.sum() == pytest.approx(1.0) and far[0, 1] > 0.999
    with pytest.raises(RuntimeError):
        VBGMM().predict_proba(centres)


def test_points_far_from_every_seed_keep_the_arithmetic_finite():
    """A stray point 2 m from every seed underflows exp(ln rho) for all components; it still belongs to the
    nearest one (a mixture explains every point, hence the module's advice to gate clutter), and everything stays
    finite."""
    centre = np.array([0.5, 0.5])
    points, weights = chicks(centre)
    points, weights = np.vstack([points, [[2.5, 2.5]]]), np.append(weights, 0.5)
    model = VBGMM().fit(points, weights, [centre, centre + [0.3, 0.0]])
    assert np.all(np.isfinite(model.means_)) and np.isfinite(model.lower_bound_)
    assert model.nk_.sum() == pytest.approx(weights.sum())


# --- Edge cases -------------------------------------------------------------------------------------------------
def assert_empty(model, k):
    assert model.means_.shape == (0, 2) and model.covariances_.shape == (0, 2, 2)
    assert model.weights_.shape == model.nk_.shape == model.kept_.shape == (0,)
    assert_array_equal(model.merged_into_, [-1] * k)
    assert model.converged_ and model.n_iter_ == 0 and model.lower_bound_ == 0.0
    assert model.predict_proba([[1.0, 1.0], [2.0, 2.0]]).shape == (2, 0)


def test_no_points_no_weight_or_no_seeds_give_an_empty_result():
    seeds = [[1.0, 1.0], [1.5, 1.5]]
    assert_empty(VBGMM().fit(np.zeros((0, 2)), np.zeros(0), seeds), 2)
    assert_empty(VBGMM().fit([], [], seeds), 2)
    points, weights = chicks([1.0, 1.0])
    assert_empty(VBGMM().fit(points, np.zeros_like(weights), seeds), 2)
    assert_empty(VBGMM().fit(points, weights, np.zeros((0, 2))), 0)
    assert_empty(VBGMM(prune_nk=1.0).fit([[1.0, 1.0]], [0.5], seeds), 2)  # less than prune_nk in all


def test_zero_weight_points_are_ignored():
    points, weights = chicks([[1.0, 1.0], [1.05, 1.0]])
    seeds = np.array([[1.0, 1.0], [1.05, 1.0]])
    extra = np.array([[0.2, 0.3], [1.02, 1.0], [2.9, 2.9]])
    a = VBGMM().fit(points, weights, seeds)
    b = VBGMM().fit(np.vstack([points, extra]), np.concatenate([weights, np.zeros(3)]), seeds)
    assert_allclose(b.means_, a.means_, atol=1e-12)
    assert b.lower_bound_ == pytest.approx(a.lower_bound_, rel=1e-12)


def test_one_point_goes_to_the_nearest_seed():
    model = VBGMM().fit([[1.0, 1.0]], [5.0], [[1.3, 1.0], [1.0, 1.01], [0.5, 0.5]])
    assert_array_equal(model.kept_, [1])
    assert_array_equal(model.merged_into_, [-1, 1, -1])
    # Posterior mean (beta0 m0 + N x) / (beta0 + N); covariance close to the prior's.
    assert_allclose(model.means_[0], [1.0, (1.0 * 1.01 + 5.0 * 1.0) / 6.0], atol=1e-12)
    assert_allclose(model.covariances_[0], np.eye(2) * 0.02 ** 2, rtol=0.05)


@pytest.mark.parametrize("points, weights, seeds", [
    (np.zeros((3, 3)), np.ones(3), [[0.0, 0.0]]),
    (np.zeros((3, 2)), np.ones(2), [[0.0, 0.0]]),
    (np.zeros((3, 2)), [1.0, -1.0, 1.0], [[0.0, 0.0]]),
    (np.zeros((3, 2)), [1.0, np.nan, 1.0], [[0.0, 0.0]]),
    ([[0.0, np.inf]], [1.0], [[0.0, 0.0]]),
    (np.zeros((3, 2)), np.ones(3), [[0.0, np.nan]]),
    (np.zeros((3, 2)), np.ones(3), [0.0, 0.0, 0.0]),
])
def test_invalid_input_is_refused(points, weights, seeds):
    with pytest.raises(ValueError):
        VBGMM().fit(points, weights, seeds)


@pytest.mark.parametrize("kwargs", [dict(chick_sigma_m=0.0), dict(nu0=1.0), dict(beta0=0.0), dict(alpha0=-1.0),
                                    dict(weight_scale=0.0), dict(prune_nk=-1.0), dict(tol=-1.0), dict(max_iter=-1),
                                    dict(mean_prior=[np.nan, 0.0])])
def test_invalid_configuration_is_refused(kwargs):
    with pytest.raises(ValueError):
        VBGMM(**kwargs)


def test_a_resized_prior_fits_the_same_scene_in_another_unit_alike():
    """The tracker resizes the prior to the animal it learns: ten chicks in metres and the same chicks in pixels
    (x 200) with the prior resized alike give the same components, scaled. (Speed: test/bench/tracking.py.)"""
    rng = np.random.default_rng(9)
    centres = np.array([[x, y] for x in (1.0, 1.07, 1.14, 1.21, 1.28) for y in (1.0, 1.08)])
    centres += rng.uniform(-0.005, 0.005, centres.shape)
    points, weights = chicks(centres, rng.uniform(0, np.pi, len(centres)))
    seeds = centres + rng.normal(0, 0.01, centres.shape)
    metres = VBGMM().fit(points, weights, seeds)
    pixels = VBGMM()
    pixels.resize(0.02 * 200, merge_radius_m=0.06 * 200)
    pixels.fit(points * 200, weights, seeds * 200)
    assert len(metres.kept_) == len(pixels.kept_) == 10
    np.testing.assert_allclose(pixels.means_, metres.means_ * 200, atol=1e-6)
    np.testing.assert_allclose(pixels.covariances_, metres.covariances_ * 200 ** 2, rtol=1e-6)
