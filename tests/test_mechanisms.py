"""The paper's mechanisms, each pinned against a hand computation or a brute-force loop.

Every test here sets a map state by hand, runs one (or a few) epochs of :class:`HECKohonen`, and
compares what came out with a reference written below as plain loops over the points (never the
library's own vectorized code): the regularized distance and its rho schedule, winner assignment,
neighbour pooling and its shrinking beta, the KS compactness test, where mitosis puts the daughters
and along which axis, the daughters' maturity, the pruning bound and its maturity guard, and the
retained points.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scipy import stats

from hecmap.compactness import critical_values, grouped_ks
from hecmap.model import HECKohonen, _neighbour_index, _pool

EPS = 1e-4  # the model's default covariance regularizer


# --- brute-force references: plain loops, written for reading, not speed --------------------


def brute_distances(X: np.ndarray, means: np.ndarray, covs: np.ndarray, rho: float) -> np.ndarray:
    """``D[i, k] = (1 - rho)·(x_i - m_k)ᵀ C_k⁻¹ (x_i - m_k) + rho·|x_i - m_k|²``, one pair at a
    time."""
    out = np.empty((len(X), len(means)))
    for k in range(len(means)):
        inv = np.linalg.inv(covs[k])
        for i in range(len(X)):
            diff = X[i] - means[k]
            out[i, k] = (1.0 - rho) * float(diff @ inv @ diff) + rho * float(diff @ diff)
    return out


def weighted_stats(points: list[np.ndarray], weights: list[float], eps: float) -> tuple:
    """Total weight, mean and covariance (``+ eps·I``) of weighted points, by a plain loop."""
    total = sum(weights)
    mean = sum(w * p for p, w in zip(points, weights, strict=True)) / total
    scatter = sum(w * np.outer(p - mean, p - mean) for p, w in zip(points, weights, strict=True))
    return total, mean, scatter / total + eps * np.eye(len(mean))


def brute_neighbours(means: np.ndarray, k_nb: int) -> list[set[int]]:
    """The ``k_nb`` nearest other nodes of each node (Euclidean distance between means)."""
    out = []
    for k in range(len(means)):
        others = sorted(
            (float(np.sum((means[j] - means[k]) ** 2)), j) for j in range(len(means)) if j != k
        )
        out.append({j for _, j in others[:k_nb]})
    return out


def brute_ks(points: np.ndarray, law: str, eps: float = 0.0) -> float:
    """KS statistic of one node's points against the law of its squared Mahalanobis distances
    (mean and unbiased covariance from the same points), by ``scipy.stats.kstest``."""
    n, d = points.shape
    mean = points.mean(axis=0)
    cov = np.cov(points.T, ddof=1).reshape(d, d) + eps * np.eye(d)
    inv = np.linalg.inv(cov)
    diff = points - mean
    d2 = np.einsum("ni,ij,nj->n", diff, inv, diff)
    if law == "chi2":
        return float(stats.kstest(d2, stats.chi2(d).cdf, method="asymp").statistic)
    u = n * d2 / (n - 1) ** 2
    return float(stats.kstest(u, stats.beta(d / 2, (n - d - 1) / 2).cdf, method="asymp").statistic)


def foci(points: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's daughters of a node holding ``points``: ``m ± r·sqrt(λ1 - λ2)·e1`` from the
    points' mean and (biased, maximum-likelihood) covariance; also returns ``e1``."""
    mean = points.mean(axis=0)
    lam, vec = np.linalg.eigh(np.cov(points.T, bias=True))
    off = r * math.sqrt(lam[-1] - lam[-2]) * vec[:, -1]
    return mean + off, mean - off, vec[:, -1]


# --- running the model from a state set by hand ------------------------------------------------


def model_at(X: np.ndarray, means: Any, covs: Any, t: int, **params: Any) -> HECKohonen:
    """A model whose nodes are ``means``/``covs`` (all mature), about to run its epoch ``t``
    (0-based: the first epoch of a fit is ``t = 0``) on ``X``: set attribute by attribute, as a
    map file restores one, so ``partial_fit(X)`` continues it."""
    means = np.array(means, dtype=float)
    model = HECKohonen(n_nodes=len(means), random_state=0, **params)
    model.means_ = means
    model.covariances_ = np.array(covs, dtype=float)
    model.counts_ = np.zeros(len(means), dtype=np.int64)
    model.n_epochs_ = t
    model.n_features_in_ = means.shape[1]
    return model


def box_points(n: int = 2000, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform([0.0, 0.0], [4.0, 3.0], (n, 2))


#: Four nodes of very different shapes over the box: their winners move with rho.
NODES = np.array([[1.0, 1.0], [3.0, 1.0], [2.0, 2.2], [0.8, 2.5]])
COVS = np.array(
    [
        [[0.5, 0.3], [0.3, 0.3]],
        [[0.05, 0.0], [0.0, 0.8]],
        [[1.2, -0.2], [-0.2, 0.1]],
        [[0.2, 0.0], [0.0, 0.2]],
    ]
)


def plain_epoch(X: np.ndarray, means: np.ndarray, covs: np.ndarray, rho: float, eps: float):
    """Expected counts, means and covariances after one epoch without neighbours: each node
    moves to the mean and covariance (+ eps·I) of the points it won; a node that won nothing
    stays."""
    win = brute_distances(X, means, covs, rho).argmin(axis=1)
    counts = np.zeros(len(means), dtype=np.int64)
    new_means, new_covs = means.copy(), covs.copy()
    for k in range(len(means)):
        pts = [x for x, w in zip(X, win, strict=True) if w == k]
        counts[k] = len(pts)
        if pts:
            _, new_means[k], new_covs[k] = weighted_stats(pts, [1.0] * len(pts), eps)
    return win, counts, new_means, new_covs


# --- regularized distance, its rho schedule, winner assignment --------------------------------


def schedule(t: int, step: float = 0.05, floor: float = 0.0) -> float:
    """The paper's rho: 1 at the first epoch, down by ``step`` per epoch to ``floor``."""
    return max(floor, 1.0 - step * t)


@pytest.mark.parametrize(
    ("t", "params"),
    [
        (0, {}),  # rho = 1: the first epoch is a plain (Euclidean) Kohonen step
        (1, {}),
        (7, {}),
        (13, {}),
        (19, {}),
        (20, {}),  # rho = 0: pure Mahalanobis
        (31, {}),
        (4, {"rho_step": 0.1, "rho_min": 0.3}),
        (12, {"rho_step": 0.1, "rho_min": 0.3}),
    ],
)
def test_winners_follow_the_regularized_distance_and_rho_schedule(t: int, params: dict) -> None:
    X = box_points()
    rho = schedule(t, params.get("rho_step", 0.05), params.get("rho_min", 0.0))
    win, counts, means, covs = plain_epoch(X, NODES, COVS, rho, EPS)
    # The data is sensitive: one epoch more or less of the schedule changes some winners.
    for other in (t - 1, t + 1):
        rho_o = schedule(max(other, 0), params.get("rho_step", 0.05), params.get("rho_min", 0.0))
        if rho_o != rho:
            assert (brute_distances(X, NODES, COVS, rho_o).argmin(1) != win).sum() >= 1
    model = model_at(X, NODES, COVS, t, neighbours=0, mitosis=False, prune=False, **params)
    model.partial_fit(X)
    stats_ = model.history_[-1]
    assert stats_.rho == pytest.approx(rho, abs=1e-12)
    np.testing.assert_array_equal(model.counts_, counts)
    np.testing.assert_allclose(model.means_, means, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.covariances_, covs, rtol=0, atol=1e-10)
    # The per-node error is the summed regularized distance of each node's points.
    D = brute_distances(X, NODES, COVS, rho)
    err = [sum(D[i, k] for i in range(len(X)) if win[i] == k) for k in range(len(NODES))]
    np.testing.assert_allclose(stats_.node_error, err, rtol=1e-7, atol=1e-9)
    # predict() scores with the last epoch's rho: it agrees with the same brute-force argmin.
    D_after = brute_distances(X, model.means_, model.covariances_, rho)
    np.testing.assert_array_equal(model.predict(X), D_after.argmin(axis=1))


def test_a_fit_starts_at_rho_one_and_reaches_zero_after_twenty_epochs() -> None:
    X = box_points(400)
    model = HECKohonen(epochs=25, random_state=1, mitosis=False, prune=False).fit(X)
    rhos = [s.rho for s in model.history_]
    assert rhos == pytest.approx([schedule(t) for t in range(25)], abs=1e-12)
    # And the first epoch really used rho = 1: replay it from the initial nodes by hand.
    start = HECKohonen(random_state=1)
    start._initialize(X)  # the nodes a fit starts from
    _, counts, _, _ = plain_epoch(X, start.means_, start.covariances_, 1.0, EPS)
    first = model.history_[0]
    # (the neighbourhood is on in epoch 0, so only the counts, which it does not pool, compare)
    np.testing.assert_array_equal(first.counts, counts)


# --- neighbours and their shrinking beta -------------------------------------------------------


def test_neighbour_index_is_the_nearest_other_nodes() -> None:
    rng = np.random.default_rng(3)
    means = rng.uniform(-5, 5, (12, 2))
    for k_nb in (1, 4, 11, 20):
        nb = _neighbour_index(means, k_nb)
        assert nb.shape == (12, min(k_nb, 11))
        expected = brute_neighbours(means, k_nb)
        assert [set(row.tolist()) for row in nb] == expected


def test_pool_is_the_weighted_union_of_the_points() -> None:
    """Node j's pooled statistics: its own points at weight 1, plus the points of every node k
    that counts j among its neighbours at weight beta."""
    rng = np.random.default_rng(5)
    k, d, beta = 5, 2, 0.3
    groups = [
        rng.normal(rng.uniform(-3, 3, d), rng.uniform(0.2, 1.0), (n, d)) for n in (30, 12, 1, 45, 0)
    ]
    nb = np.array([[1, 2], [0, 3], [3, 4], [2, 0], [0, 1]])
    cnt = np.array([len(g) for g in groups], dtype=float)
    mean = np.array([g.mean(0) if len(g) else np.zeros(d) for g in groups])
    scatter = np.array(
        [(g - g.mean(0)).T @ (g - g.mean(0)) if len(g) else np.zeros((d, d)) for g in groups]
    )
    tot, new_mean, new_scatter = _pool(cnt, mean, scatter, nb, beta)
    for j in range(k):
        pts = list(groups[j])
        wts = [1.0] * len(groups[j])
        for src in range(k):
            if j in nb[src]:
                pts += list(groups[src])
                wts += [beta] * len(groups[src])
        if not pts:
            assert tot[j] == 0.0
            continue
        total, m, cov = weighted_stats(pts, wts, 0.0)
        assert tot[j] == pytest.approx(total)
        np.testing.assert_allclose(new_mean[j], m, atol=1e-12)
        np.testing.assert_allclose(new_scatter[j] / tot[j], cov, atol=1e-12)


def beta_schedule(t: int, rate: float = 0.5, epochs: int = 16) -> float:
    """The paper's neighbourhood: ``rate`` at epoch 0, shrinking linearly to none at ``epochs``."""
    return rate * max(0.0, 1.0 - t / epochs)


@pytest.mark.parametrize(
    ("t", "params"),
    [
        (0, {}),
        (4, {}),
        (8, {}),
        (15, {}),
        (16, {}),  # the neighbourhood is gone
        (5, {"neighbour_rate": 0.8, "neighbourhood_epochs": 10}),
        (3, {"neighbours": 2}),
    ],
)
def test_neighbours_move_at_beta_of_the_winners_step(t: int, params: dict) -> None:
    rng = np.random.default_rng(8)
    X = box_points(900, seed=2)
    means = rng.uniform([0.3, 0.3], [3.7, 2.7], (7, 2))
    covs = np.array([np.diag(rng.uniform(0.05, 0.6, 2)) for _ in range(7)])
    rho = schedule(t)
    beta = beta_schedule(
        t, params.get("neighbour_rate", 0.5), params.get("neighbourhood_epochs", 16)
    )
    win = brute_distances(X, means, covs, rho).argmin(axis=1)
    nb = brute_neighbours(means, params.get("neighbours", 4))  # from the means before the epoch
    expected_means, expected_covs = means.copy(), covs.copy()
    for j in range(len(means)):
        pts = [x for x, w in zip(X, win, strict=True) if w == j]
        wts = [1.0] * len(pts)
        for k in range(len(means)):
            if j in nb[k]:
                extra = [x for x, w in zip(X, win, strict=True) if w == k]
                pts += extra
                wts += [beta] * len(extra)
        if pts and sum(wts) > 0:
            _, expected_means[j], expected_covs[j] = weighted_stats(pts, wts, EPS)
    model = model_at(X, means, covs, t, mitosis=False, prune=False, **params)
    model.partial_fit(X)
    np.testing.assert_array_equal(model.counts_, np.bincount(win, minlength=len(means)))
    np.testing.assert_allclose(model.means_, expected_means, rtol=0, atol=1e-10)
    np.testing.assert_allclose(model.covariances_, expected_covs, rtol=0, atol=1e-10)
    if beta > 0:  # the pooling really moved the nodes away from their own points' statistics
        _, _, own_means, _ = plain_epoch(X, means, covs, rho, EPS)
        assert np.abs(own_means - expected_means).max() > 1e-3


# --- KS compactness ----------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["beta", "chi2"])
@pytest.mark.parametrize("d", [1, 2, 3])
def test_ks_statistic_is_scipys_kstest_of_the_distance_law(d: int, law: str) -> None:
    rng = np.random.default_rng(10 + d)
    groups = [
        rng.standard_normal((60, d)),  # Gaussian
        rng.uniform(-1, 1, (150, d)),  # uniform: not Gaussian
        rng.standard_t(3, (90, d)) * [1.0, 0.2, 3.0][:d],  # heavy tails, anisotropic
        np.r_[rng.normal(-3, 0.5, (40, d)), rng.normal(3, 0.5, (40, d))],  # two clusters
    ]
    X = np.concatenate(groups)
    labels = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
    stat, crit = grouped_ks(X, labels, len(groups), law=law, eps=1e-6)
    for g, pts in enumerate(groups):
        assert stat[g] == pytest.approx(brute_ks(pts, law, eps=1e-6), rel=1e-7, abs=1e-12)
    assert np.all(np.isfinite(crit))


def test_calibrated_critical_value_is_the_simulated_null_quantile() -> None:
    """The calibrated 5 % critical value at n = 100, d = 2 against a plain simulation of Gaussian
    nodes tested by scipy's kstest (800 replicates: the quantile is known to a few percent)."""
    rng = np.random.default_rng(12)
    n = 100
    null = [
        brute_ks(rng.standard_normal((n, 2)) @ [[1.0, 0.4], [0.0, 0.5]], "beta") for _ in range(800)
    ]
    q95 = float(np.quantile(null, 0.95))
    assert float(critical_values(n, 2, 0.05)) == pytest.approx(q95, rel=0.08)
    q70 = float(np.quantile(null, 0.70))
    assert float(critical_values(n, 2, 0.30)) == pytest.approx(q70, rel=0.06)


def test_a_node_divides_exactly_when_its_ks_statistic_exceeds_the_critical_value() -> None:
    """One node over samples that are more or less Gaussian: it divides in its epoch exactly when
    the brute-force KS statistic of its points beats the calibrated critical value."""
    rng = np.random.default_rng(14)
    decisions = []
    for i in range(36):
        n = 120 + 10 * i
        X = rng.standard_normal((n, 2)) * [1.0, 0.3]
        if i % 3 == 1:
            X[:, 0] = rng.standard_t(4, n)  # heavier tails
        elif i % 3 == 2:
            X[:, 0] += np.where(rng.random(n) < 0.5, -1.0, 1.0)  # a broad two-hump node
        model = model_at(
            X,
            [X.mean(0)],
            [np.cov(X.T, bias=True) + EPS * np.eye(2)],
            25,
            alpha=0.3,
            ks_min_points=10,
            ks_max_points=10_000,
        )
        model.partial_fit(X)
        splits = model.history_[-1].split
        expected = brute_ks(X, "beta", eps=EPS) > float(critical_values(n, 2, 0.3))
        assert splits == int(expected), (i, n)
        decisions.append(expected)
    assert 5 <= sum(decisions) <= 31  # both outcomes were exercised


# --- mitosis: position, axis, the daughters' points -------------------------------------------


def rotated_bar(n: int, length: float, width: float, angle: float, seed: int) -> np.ndarray:
    """Points uniform in a ``length`` x ``width`` rectangle rotated by ``angle`` about (1, -2)."""
    rng = np.random.default_rng(seed)
    local = rng.uniform([-length / 2, -width / 2], [length / 2, width / 2], (n, 2))
    c, s = math.cos(angle), math.sin(angle)
    return local @ np.array([[c, s], [-s, c]]) + [1.0, -2.0]


@pytest.mark.parametrize(("angle", "r"), [(0.6, 1.0), (2.2, 1.0), (0.6, 0.6), (-1.0, 1.5)])
def test_daughters_sit_at_the_foci_along_the_major_axis(angle: float, r: float) -> None:
    """A rotated, wide uniform bar (not Gaussian, so it divides): its daughters are at
    m ± r·sqrt(λ1 - λ2)·e1 of the parent's updated statistics, with the parent's covariance
    shrunk along e1 by the focal offset (major variance max(λ1 - c², λ2), c = r·sqrt(λ1 - λ2))."""
    X = rotated_bar(800, 4.0, 1.2, angle, seed=int(10 * r))
    model = model_at(X, [X.mean(0) + 0.3], [np.eye(2)], 30, split_radius=r)
    model.partial_fit(X)
    s = model.history_[-1]
    assert s.split == 1 and s.n_nodes == 2 and sorted(s.born.tolist()) == [0, 1]
    a, b, e1 = foci(X, r)
    got = model.means_[np.argsort(model.means_ @ e1)[::-1]]  # the one further along e1 first
    np.testing.assert_allclose(got, [a, b], rtol=0, atol=1e-9)
    # The daughters' covariance: the parent's, with its major variance cut to max(λ1 - c², λ2).
    lam, vec = np.linalg.eigh(np.cov(X.T, bias=True))
    major = max(lam[1] - r * r * (lam[1] - lam[0]), lam[0])
    expected = major * np.outer(vec[:, 1], vec[:, 1]) + lam[0] * np.outer(vec[:, 0], vec[:, 0])
    for k in range(2):
        np.testing.assert_allclose(model.covariances_[k], expected + EPS * np.eye(2), atol=1e-9)


def test_a_symmetric_elongated_node_gives_each_daughter_half_its_points() -> None:
    """The issue's case: σx = 2, σy = 0.05 (uniform along x, so the node is not compact). The
    parent's points go to the nearer daughter, i.e. by the side of the parent's mean, not of a
    daughter's new mean (which gave one daughter 16 % and the other 84 %)."""
    rng = np.random.default_rng(21)
    n = 3000
    X = np.c_[rng.uniform(-2 * math.sqrt(3), 2 * math.sqrt(3), n), rng.normal(0, 0.05, n)]
    model = model_at(X, [[0.1, 0.0]], [np.diag([4.0, 0.0025])], 30, retained_per_node=400)
    model.partial_fit(X)
    s = model.history_[-1]
    assert s.split == 1
    a, b = model.means_
    share = s.counts[s.born] / n
    assert s.counts[s.born].sum() == n
    assert np.all(np.abs(share - 0.5) < 0.04), share
    # Each point's label is its nearer daughter (brute force); the retained points say so too.
    near = np.array([0 if np.sum((x - a) ** 2) <= np.sum((x - b) ** 2) else 1 for x in X])
    assert abs(near.mean() - 0.5) < 0.04
    kept = model.retained_points_
    nearer = [0 if np.sum((x - a) ** 2) <= np.sum((x - b) ** 2) else 1 for x in kept]
    np.testing.assert_array_equal(model.retained_labels_, nearer)
    per = np.bincount(model.retained_labels_, minlength=2)
    assert per.min() > 300  # about retained_per_node each, not 16 % / 84 %


# --- the daughters' maturity -------------------------------------------------------------------


def maturity_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A wide uniform rectangle P (600 points, it divides) under a Gaussian blob Q (3000 points)
    whose lower tail some daughters of P would win if they could compete for every point."""
    rng = np.random.default_rng(30)
    P = np.c_[rng.uniform(-2, 2, 600), rng.uniform(-0.6, 0.6, 600)]
    Q = rng.normal([1.1, 2.0], 0.6, (3000, 2))
    Q = Q[np.abs(Q[:, 1]) > 0.8]  # keep the rectangle's strip to P alone
    X = np.concatenate([P, Q])
    means = np.array([P.mean(0), Q.mean(0)])
    covs = np.array([np.cov(P.T, bias=True), np.cov(Q.T, bias=True)]) + EPS * np.eye(2)
    return X, means, covs


def test_daughters_compete_only_for_their_parents_points_until_mature() -> None:
    X, means, covs = maturity_scene()
    maturity = 5
    # alpha so small that the Gaussian blob is never divided; the rectangle still is.
    model = model_at(
        X, means, covs, 30, alpha=1e-3, maturity=maturity, prune=False, ks_min_points=350
    )  # the daughters are too small to be tested
    parent_pts = np.flatnonzero(brute_distances(X, means, covs, 0.0).argmin(axis=1) == 0)
    assert len(parent_pts) >= 600  # P's node wins P (and a few points of Q's tail)
    model.partial_fit(X)
    s = model.history_[-1]
    assert s.split == 1 and sorted(s.born.tolist()) == [0, 2]
    daughters = [0, 2]
    locked = np.zeros(len(X), dtype=bool)
    locked[parent_pts] = True
    stolen = lost = 0
    for age in range(1, maturity + 2):
        before = model.history_[-1]
        D = brute_distances(X, before.means, before.covariances, 0.0)
        free = D.argmin(axis=1)
        if age <= maturity:  # immature: locked points pick a daughter, no other point may
            expected = D.copy()
            expected[np.ix_(locked, [1])] = np.inf
            expected[np.ix_(~locked, daughters)] = np.inf
            expected = expected.argmin(axis=1)
            stolen += int(np.sum(np.isin(free[~locked], daughters)))
            lost += int(np.sum(free[locked] == 1))
        else:
            expected = free
        model.partial_fit(X)
        got = model.history_[-1]
        if age <= maturity:
            assert got.split == 0, age  # immature daughters are not tested
        np.testing.assert_array_equal(got.counts, np.bincount(expected, minlength=3), str(age))
        if age <= maturity:
            assert got.counts[daughters].sum() == len(parent_pts)
    # the scene is sensitive: unlocked, the daughters would have taken some of Q's points
    assert stolen > 0 or lost > 0


def test_daughters_are_not_pruned_before_they_mature() -> None:
    """Daughters holding fewer than prune_below points survive their ``maturity`` epochs and are
    pruned at the first epoch after."""
    X, means, covs = maturity_scene()
    maturity = 4
    model = model_at(
        X, means, covs, 30, alpha=1e-3, maturity=maturity, prune_below=400, ks_min_points=350
    )  # the daughters are too small to be tested
    model.partial_fit(X)
    assert model.history_[-1].split == 1 and model.history_[-1].pruned == 0
    assert np.all(model.counts_[model.history_[-1].born] < 400)
    for _ in range(maturity):
        model.partial_fit(X)
        assert model.history_[-1].pruned == 0 and model.means_.shape[0] == 3
    model.partial_fit(X)  # mature now: both daughters are dormant
    assert model.history_[-1].pruned == 2 and model.means_.shape[0] == 1


# --- pruning and its bound ---------------------------------------------------------------------


def clusters_of(sizes: list[int], seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tight clusters 10 m apart, of the given sizes, and a node on each."""
    rng = np.random.default_rng(seed)
    centres = np.array([[10.0 * i, 5.0 * (i % 2)] for i in range(len(sizes))])
    X = np.concatenate([rng.normal(c, 0.05, (n, 2)) for c, n in zip(centres, sizes, strict=True)])
    covs = np.tile(0.0025 * np.eye(2), (len(sizes), 1, 1))
    return X, centres, covs


@pytest.mark.parametrize("prune_below", [1, 2, 10, 37])
def test_pruning_removes_exactly_the_nodes_below_the_bound(prune_below: int) -> None:
    sizes = [300, prune_below - 1, prune_below, 250, prune_below + 1, 0]
    X, centres, covs = clusters_of(sizes)
    model = model_at(X, centres, covs, 30, prune_below=prune_below, mitosis=False)
    model.partial_fit(X)
    kept = [k for k, n in enumerate(sizes) if n >= prune_below]
    assert model.history_[-1].pruned == len(sizes) - len(kept)
    np.testing.assert_array_equal(model.counts_, [sizes[k] for k in kept])
    centroid = [X[sum(sizes[:k]) : sum(sizes[: k + 1])].mean(0) for k in kept]
    np.testing.assert_allclose(model.means_, centroid, atol=1e-12)


def test_pruning_waits_for_the_neighbourhood_to_end() -> None:
    X, centres, covs = clusters_of([300, 0, 250])
    for t, pruned in ((0, 0), (14, 0), (15, 1), (40, 1)):
        model = model_at(X, centres, covs, t, mitosis=False, neighbours=0)
        model.partial_fit(X)
        assert model.history_[-1].pruned == pruned, t


def test_pruning_never_empties_the_map() -> None:
    X, centres, covs = clusters_of([3, 2])
    model = model_at(X, centres, covs, 30, mitosis=False, prune_below=10)
    model.partial_fit(X)
    assert model.means_.shape[0] == 1


# --- retained points ---------------------------------------------------------------------------


def test_retained_points_are_a_seeded_subsample_of_each_nodes_points() -> None:
    X, _, _ = clusters_of([500, 20, 900, 64])
    r = 40

    def fit(seed: int) -> HECKohonen:
        return HECKohonen(
            n_nodes=4, epochs=30, random_state=seed, retained_per_node=r, mitosis=False
        ).fit(X)

    a, b, c = fit(7), fit(7), fit(8)
    np.testing.assert_array_equal(a.retained_points_, b.retained_points_)  # seeded
    assert not np.array_equal(a.retained_points_, c.retained_points_)  # not fixed either
    # Real training points, labelled with their node (brute force at the final state).
    rows = {tuple(x) for x in X}
    assert all(tuple(p) in rows for p in a.retained_points_)
    D = brute_distances(a.retained_points_, a.means_, a.covariances_, a.rho_)
    np.testing.assert_array_equal(a.retained_labels_, D.argmin(axis=1))
    # About r per node; a node with fewer than r points keeps them all.
    per = np.bincount(a.retained_labels_, minlength=a.means_.shape[0])
    for k, n in enumerate(a.counts_):
        if n <= r:
            assert per[k] == n
        else:
            assert abs(per[k] - r) <= 4 * math.sqrt(r), (k, n, per[k])
    # The subsample of a node whose points do not change is the same epoch after epoch.
    before = a.retained_points_.copy()
    a.partial_fit(X)
    np.testing.assert_array_equal(a.retained_points_, before)
