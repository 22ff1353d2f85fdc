"""HECKohonen / EuclideanKohonen: distances, training semantics, mitosis, pruning, robustness."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import stats

import hecmap.model
from hecmap.model import EpochStats, EuclideanKohonen, HECKohonen, regularized_distances
from hecmap.nodes import Nodes


def whiteners(covs: np.ndarray, eps: float = 0.0) -> np.ndarray:
    """The nodes' whitening transforms of ``covs + eps I`` (means do not enter them)."""
    k, d = covs.shape[:2]
    return Nodes(np.zeros((k, d)), covs + eps * np.eye(d), np.zeros(k)).whiteners


finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


def spd(draw: st.DrawFn, k: int, d: int) -> np.ndarray:
    a = draw(arrays(np.float64, (k, d, d), elements=st.floats(-3, 3)))
    return np.einsum("kij,klj->kil", a, a) + 0.1 * np.eye(d)


@st.composite
def problems(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = draw(st.integers(1, 3))
    k = draw(st.integers(1, 4))
    n = draw(st.integers(1, 6))
    X = draw(arrays(np.float64, (n, d), elements=finite))
    means = draw(arrays(np.float64, (k, d), elements=finite))
    return X, means, spd(draw, k, d)


@settings(max_examples=60, deadline=None)
@given(problems())
def test_rho_one_is_squared_euclidean(p: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    X, means, covs = p
    D = regularized_distances(X, means, whiteners(covs), 1.0)
    expected = ((X[:, None, :] - means[None]) ** 2).sum(-1)
    assert np.allclose(D, expected, rtol=1e-10, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(problems(), st.floats(0.0, 1.0))
def test_rho_zero_is_mahalanobis_and_whitening_matches_inverse(
    p: tuple[np.ndarray, np.ndarray, np.ndarray], rho: float
) -> None:
    X, means, covs = p
    eps = 1e-3
    W = whiteners(covs, eps)
    d = X.shape[1]
    inv = np.linalg.inv(covs + eps * np.eye(d))
    assert np.allclose(np.einsum("kji,kjl->kil", W, W), inv, rtol=1e-8, atol=1e-10)
    diff = X[:, None, :] - means[None]
    maha = np.einsum("nki,kij,nkj->nk", diff, inv, diff)
    assert np.allclose(regularized_distances(X, means, W, 0.0), maha, rtol=1e-8, atol=1e-8)
    eucl = (diff**2).sum(-1)
    mixed = regularized_distances(X, means, W, rho, chunk=2)  # tiny chunks: same answer
    assert np.allclose(mixed, (1 - rho) * maha + rho * eucl, rtol=1e-8, atol=1e-8)


def two_clusters(n: int = 400, d: int = 2, gap: float = 12.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, d))
    b = rng.normal(size=(n, d))
    b[:, 0] += gap
    return np.concatenate([a, b])


def walls(n: int = 1500, seed: int = 0) -> np.ndarray:
    """Points along the walls of a 6 x 4 m room with 3 cm noise."""
    rng = np.random.default_rng(seed)
    t = rng.random(n)
    side = rng.integers(0, 4, n)
    P = np.where(
        (side == 0)[:, None],
        np.c_[6 * t, 0 * t],
        np.where(
            (side == 1)[:, None],
            np.c_[6 * t, 4 + 0 * t],
            np.where((side == 2)[:, None], np.c_[0 * t, 4 * t], np.c_[6 + 0 * t, 4 * t]),
        ),
    )
    return P + rng.normal(0, 0.03, P.shape)


def test_fast_winners_agree_with_exact_distances() -> None:
    X = walls(800, seed=1)
    m = HECKohonen(epochs=30, random_state=0).fit(X)
    exact = regularized_distances(X, m.means_, whiteners(m.covariances_), m.rho_)
    assert np.mean(m.predict(X) == exact.argmin(axis=1)) > 0.999
    diff = X[:, None, :] - m.means_[None]
    maha = np.einsum("nki,kij,nkj->nk", diff, np.linalg.inv(m.covariances_), diff)
    assert np.allclose(m.mahalanobis(X), maha)


def test_partial_fit_k_times_equals_fit_k_epochs() -> None:
    X = walls(1200, seed=2)
    k = 25
    a = HECKohonen(epochs=k, random_state=3, ks_min_points=60).fit(X)
    b = HECKohonen(random_state=3, ks_min_points=60)
    for _ in range(k):
        b.partial_fit(X.tolist())  # a fresh array each call: still the same data
    assert a.n_epochs_ == b.n_epochs_ == k
    assert a.means_.shape[0] > 4  # mitosis happened along the way
    np.testing.assert_array_equal(a.means_, b.means_)
    np.testing.assert_array_equal(a.covariances_, b.covariances_)
    np.testing.assert_array_equal(a.counts_, b.counts_)
    np.testing.assert_array_equal(a.retained_points_, b.retained_points_)


def test_iter_fit_yields_frozen_epoch_stats_and_rho_schedule() -> None:
    X = walls(600)
    m = HECKohonen(epochs=24, random_state=0, ks_min_points=50)
    seen = list(m.iter_fit(X))
    assert [s.epoch for s in seen] == list(range(1, 25))
    assert all(isinstance(s, EpochStats) for s in seen)
    rhos = [s.rho for s in seen]
    assert rhos[0] == 1.0 and rhos[1] == pytest.approx(0.95) and rhos[-1] == 0.0
    assert rhos[20] == 0.0 and all(a >= b for a, b in itertools.pairwise(rhos))
    s = seen[-1]
    assert s.means.shape == m.means_.shape and s.n_nodes == m.means_.shape[0]
    with pytest.raises(ValueError, match="read-only"):
        s.means[0, 0] = 1.0  # read-only snapshot
    with pytest.raises(AttributeError):
        s.epoch = 3  # type: ignore[misc]
    # Every division adds one node, every pruning removes one: the map's size is their balance.
    splits, pruned = sum(s.split for s in seen), sum(s.pruned for s in seen)
    assert splits > 0 and len(s.means) == 4 + splits - pruned
    assert [x.n_nodes for x in seen] == list(
        4 + np.cumsum([x.split for x in seen]) - np.cumsum([x.pruned for x in seen])
    )
    assert s.total_error == pytest.approx(float(s.node_error.sum()), rel=1e-9)
    assert m.history_[-1] is s


def test_node_over_two_separated_clusters_divides() -> None:
    X = two_clusters(300)
    m = HECKohonen(n_nodes=1, epochs=30, random_state=0).fit(X)
    assert m.means_.shape[0] >= 2
    lab = m.predict(X)
    # no node straddles the gap: each node's points come from one cluster
    left = X[:, 0] < 6
    for k in np.unique(lab):
        side = left[lab == k]
        assert side.all() or not side.any()


def test_compact_gaussian_node_splits_at_rate_near_alpha() -> None:
    """One node over one Gaussian: its first test rejects with probability ~alpha."""
    rng = np.random.default_rng(11)
    cov = np.array([[4.0, 1.0], [1.0, 0.5]])
    L = np.linalg.cholesky(cov)
    splits = {True: 0, False: 0}
    reps = 300
    for calibrated in (True, False):
        for i in range(reps):
            X = rng.standard_normal((150, 2)) @ L.T
            m = HECKohonen(n_nodes=1, epochs=1, ks_min_points=10, calibrated=calibrated,
                           random_state=i)  # fmt: skip
            m.fit(X)
            splits[calibrated] += m.history_[0].split
    assert 0.02 * reps <= splits[True] <= 0.09 * reps
    assert splits[False] <= 0.02 * reps  # the nominal test is far too conservative


def test_pruning_removes_only_dormant_nodes() -> None:
    X = two_clusters(300)
    m = HECKohonen(n_nodes=2, epochs=25, random_state=1, prune_below=1).fit(X)
    k0 = m.means_.shape[0]
    live_means = m.means_.copy()
    # add a node far from every point: it cannot win anything
    m.means_ = np.vstack([m.means_, [[500.0, 500.0]]])
    m.covariances_ = np.vstack([m.covariances_, np.eye(2)[None]])
    m.counts_ = np.append(m.counts_, 0)
    m.partial_fit(X)
    assert m.history_[-1].pruned == 1
    assert m.means_.shape[0] == k0
    assert np.abs(m.means_ - live_means).max() < 1e-6  # the live nodes were kept, unchanged
    assert (m.counts_ > 0).all()
    # with pruning off the dormant node stays
    m2 = HECKohonen(n_nodes=2, epochs=25, random_state=1, prune=False).fit(X)
    k2 = m2.means_.shape[0]
    m2.means_ = np.vstack([m2.means_, [[500.0, 500.0]]])
    m2.covariances_ = np.vstack([m2.covariances_, np.eye(2)[None]])
    m2.counts_ = np.append(m2.counts_, 0)
    m2.partial_fit(X)
    assert m2.means_.shape[0] == k2 + 1 and m2.history_[-1].pruned == 0


def test_no_pruning_during_the_neighbourhood() -> None:
    X = two_clusters(200)
    m = HECKohonen(n_nodes=12, epochs=16, random_state=0, mitosis=False)
    stats_ = list(m.iter_fit(X))
    assert all(s.pruned == 0 for s in stats_[:15])


def _all_finite(m: HECKohonen, X: np.ndarray) -> None:
    for arr in (m.means_, m.covariances_, m.score_samples(X), m.confidence(X), m.mahalanobis(X)):
        assert np.isfinite(arr).all()
    assert np.all(np.linalg.eigvalsh(m.covariances_) > 0)
    assert ((m.predict(X) >= 0) & (m.predict(X) < m.means_.shape[0])).all()
    assert all(np.isfinite(s.total_error) for s in m.history_)


@pytest.mark.parametrize(
    "X",
    [
        np.array([[1.0, 2.0]]),  # one point
        np.array([[1.0, 2.0], [1.0, 2.0 + 1e-9]]),  # two (near) duplicates
        np.tile([[3.0, -1.0]], (250, 1)),  # all duplicates
        np.c_[np.linspace(0, 10, 300), 2 * np.linspace(0, 10, 300)],  # exactly collinear
        np.r_[np.tile([[0.0, 0.0]], (200, 1)), np.tile([[5.0, 5.0]], (200, 1))],  # two stacks
        np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 0.0, 1.0]]),  # 3 points in 3-D
    ],
    ids=["one", "two", "dups", "collinear", "stacks", "few3d"],
)
def test_degenerate_inputs_never_nan(X: np.ndarray) -> None:
    m = HECKohonen(n_nodes=4, epochs=30, random_state=0, ks_min_points=10).fit(X)
    _all_finite(m, X)


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 40), st.integers(1, 3)), elements=finite))
def test_arbitrary_small_inputs_never_nan(X: np.ndarray) -> None:
    m = HECKohonen(n_nodes=3, epochs=22, random_state=0, ks_min_points=5).fit(X)
    _all_finite(m, X)


def test_three_dimensional_clusters() -> None:
    X = two_clusters(300, d=3)
    m = HECKohonen(n_nodes=1, epochs=30, random_state=0).fit(X)
    assert m.means_.shape[1] == 3 and m.covariances_.shape[1:] == (3, 3)
    assert m.means_.shape[0] >= 2
    _all_finite(m, X)
    c = m.confidence(X)
    assert 0.35 < np.mean(c <= 0.5) < 0.65


def test_score_samples_is_the_count_weighted_mixture() -> None:
    X = walls(600)
    m = HECKohonen(epochs=30, random_state=0, ks_min_points=60).fit(X)
    w = m.counts_ / m.counts_.sum()
    dens = sum(
        wk * stats.multivariate_normal(mk, ck).pdf(X[:20])
        for wk, mk, ck in zip(w, m.means_, m.covariances_, strict=True)
        if wk > 0
    )
    assert np.allclose(m.score_samples(X[:20]), np.log(dens), rtol=1e-9)
    assert m.score(X) == pytest.approx(np.mean(m.score_samples(X)))


def test_confidence_is_calibrated_level_of_winner_distance() -> None:
    X = walls(600)
    m = HECKohonen(epochs=30, random_state=0, ks_min_points=60).fit(X)
    win = m.predict(X)
    d2 = m.mahalanobis(X)[np.arange(len(X)), win]
    c = m.confidence(X)
    assert ((c >= 0) & (c <= 1)).all()
    # inside the calibrated p-contour exactly when confidence <= p
    for p in (0.5, 0.9, 0.99):
        r = m.nodes_.radius(p)
        assert np.mean((c <= p) != (d2 <= r * r)) < 0.01  # the two interpolate the same table
    # without a calibration it is the chi-square level
    from hecmap.levels import attach_levels
    from hecmap.nodes import Nodes

    attach_levels(m, (Nodes(m.means_, m.covariances_, m.counts_),))
    assert np.allclose(m.confidence(X), stats.chi2(2).cdf(d2))


def test_retained_points_and_update_learn_new_region_without_forgetting() -> None:
    A = walls(1500, seed=0)
    m = HECKohonen(random_state=0, ks_min_points=60, retained_per_node=24).fit(A)
    assert m.retained_points_.shape[1] == 2
    assert m.retained_labels_.shape == (m.retained_points_.shape[0],)
    per = np.bincount(m.retained_labels_, minlength=m.means_.shape[0])
    assert per.max() <= 2 * 24 + 10 and per.sum() > 0
    before_a = m.score(A)
    rng = np.random.default_rng(5)
    B = np.c_[rng.uniform(10, 14, 600), rng.normal(2, 0.03, 600)]  # a new wall far away
    k0 = m.means_.shape[0]
    before_b = m.score(B)
    m.update(B)
    assert m.means_.shape[0] > k0  # nodes grew into the new region
    assert before_b < -100 < -2 < m.score(B)  # and model it
    assert m.score(A) > before_a - 0.5  # without forgetting the old map
    assert m.n_epochs_ == 100 + m.update_epochs


def test_euclidean_baseline_is_fixed_rho_no_mitosis_isotropic() -> None:
    X = walls(800)
    e = EuclideanKohonen(n_nodes=40, epochs=30, random_state=0)
    hist = list(e.iter_fit(X))
    assert all(h.rho == 1.0 and h.split == 0 for h in hist)
    assert e.means_.shape[0] == 40
    off = e.covariances_ - np.eye(2) * e.covariances_[:, :1, :1]
    assert np.abs(off).max() < 1e-12  # isotropic
    d2 = ((X[:, None] - e.means_[None]) ** 2).sum(-1)
    assert np.mean(e.predict(X) == d2.argmin(1)) > 0.999
    assert "mitosis" not in e.get_params()


def test_sklearn_conventions() -> None:
    m = HECKohonen(alpha=0.01, random_state=4)
    assert not any(k.endswith("_") for k in vars(m))  # __init__ only stores parameters
    params = m.get_params()
    assert params["alpha"] == 0.01 and params["epochs"] == 100
    assert m.set_params(epochs=5) is m and m.epochs == 5
    clone = HECKohonen(**m.get_params())
    X = walls(400)
    np.testing.assert_array_equal(clone.fit(X).means_, m.fit(X).means_)
    with pytest.raises(ValueError, match=r"valid parameters are:.*alpha"):
        m.set_params(alfa=0.1)
    with pytest.raises(ValueError, match="'beta', 'chi2'"):
        HECKohonen(law="gauss").fit(X)
    with pytest.raises(ValueError, match="not fitted"):
        HECKohonen().predict(X)
    assert "alpha=0.01" in repr(HECKohonen(alpha=0.01))


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.zeros(5), "2-D"),
        (np.zeros((2, 3, 2)), "2-D"),
        (np.zeros((0, 2)), "empty"),
        (np.array([[0.0, np.nan]]), "NaN"),
        (np.array([[np.inf, 0.0]]), "NaN or infinite"),
        ([["a", "b"]], "numeric"),
    ],
)
def test_invalid_X_raises_clear_value_error(bad: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        HECKohonen(epochs=2).fit(bad)  # type: ignore[arg-type]


def test_wrong_feature_count_after_fit() -> None:
    m = HECKohonen(epochs=3, random_state=0).fit(walls(100))
    for method in (m.predict, m.score_samples, m.confidence, m.mahalanobis, m.partial_fit):
        with pytest.raises(ValueError, match=r"3 features.*fitted with 2"):
            method(np.zeros((4, 3)))


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"eps": 0.0}, "eps must be a float in (0, 1e+100], got 0.0"),
        ({"eps": float("inf")}, "eps must be a float in (0, 1e+100], got inf"),
        ({"alpha": 1.0}, "alpha must be a float in (0, 1), got 1.0"),
        ({"rho_min": 2.0}, "rho_min must be a float in [0, 1], got 2.0"),
        ({"n_nodes": 0}, "n_nodes must be an int >= 1, got 0"),
        ({"n_nodes": 2.5}, "n_nodes must be an int >= 1, got 2.5"),
        ({"epochs": 0}, "epochs must be an int >= 1, got 0"),
        ({"max_nodes": 0}, "max_nodes must be an int >= 1, got 0"),
        ({"learning_rate": 0.0}, "learning_rate must be a float in (0, 1], got 0.0"),
        ({"mitosis": "yes"}, "mitosis must be True or False, got 'yes'"),
        ({"law": "gauss"}, "law must be one of 'beta', 'chi2', got 'gauss'"),
        ({"bin_size": float("nan")}, "bin_size must be None or a float > 0, got nan"),
        (
            {"random_state": -1},
            "random_state must be None, an int >= 0 or a numpy Generator, got -1",
        ),
        ({"prune_below": True}, "prune_below must be an int >= 1, got True"),
    ],
)
def test_bad_hyper_parameters_name_the_parameter_and_value(kw: dict, needle: str) -> None:
    message = f"HECKohonen: {needle}"  # one line, shown to users as is
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        HECKohonen(**kw).validate()
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        HECKohonen(**kw).fit(walls(50))  # fit checks the same table


def test_one_constraints_table_covers_every_parameter_and_the_defaults_pass() -> None:
    table = HECKohonen._parameter_constraints
    assert list(table) == HECKohonen._param_names()
    defaults = HECKohonen().get_params()
    assert defaults["n_nodes"] == 4 and defaults["epochs"] == 100  # what the app and CLI read
    assert HECKohonen().validate().get_params() == defaults
    assert EuclideanKohonen().validate().get_params()["n_nodes"] == 64
    ok = {"n_nodes": np.int64(7), "alpha": np.float32(0.1), "prune": np.True_, "bin_size": 0.01}
    assert HECKohonen(**ok).validate().n_nodes == 7  # numpy scalars are numbers too
    rng = np.random.default_rng(0)
    assert HECKohonen(random_state=rng).validate().random_state is rng


def test_parameters_after_n_nodes_are_keyword_only() -> None:
    with pytest.raises(TypeError):
        HECKohonen(4, 100)  # type: ignore[misc]
    with pytest.raises(TypeError):
        EuclideanKohonen(16, 30)  # type: ignore[misc]
    assert HECKohonen(6, epochs=3).n_nodes == 6
    with pytest.raises(ValueError, match=r"invalid parameter 'nodes'.*valid parameters are: n_"):
        HECKohonen().set_params(nodes=3)  # how a caller passes a dict of options through


def test_learning_rate_moves_nodes_that_fraction_of_the_batch_step() -> None:
    X = two_clusters(200)
    kw = {"n_nodes": 3, "mitosis": False, "neighbours": 0, "prune": False, "random_state": 2}
    full = HECKohonen(**kw, learning_rate=1.0).partial_fit(X)
    half = HECKohonen(**kw, learning_rate=0.25).partial_fit(X)
    start = HECKohonen(**kw)
    start._initialize(X)
    won = full.counts_ > 0
    assert won.sum() >= 2
    np.testing.assert_allclose(
        half.means_[won], start.means_[won] + 0.25 * (full.means_[won] - start.means_[won])
    )
    np.testing.assert_allclose(
        half.covariances_[won],
        start.covariances_[won] + 0.25 * (full.covariances_[won] - start.covariances_[won]),
    )
    np.testing.assert_array_equal(half.counts_, full.counts_)  # same first assignment
    slow = HECKohonen(**kw, learning_rate=0.25, epochs=60).fit(X)
    fast = HECKohonen(**kw, epochs=60).fit(X)
    assert abs(slow.score(X) - fast.score(X)) < 0.05  # both reach the same kind of map


def test_nodes_is_the_map_and_follows_the_arrays() -> None:
    X = walls(400)
    m = HECKohonen(epochs=10, random_state=0)
    with pytest.raises(AttributeError):
        m.nodes_  # noqa: B018
    m.fit(X)
    nodes = m.nodes_
    assert isinstance(nodes, Nodes) and m.nodes_ is nodes  # built once
    np.testing.assert_array_equal(nodes.means, m.means_)
    np.testing.assert_array_equal(nodes.covariances, m.covariances_)
    np.testing.assert_array_equal(nodes.counts, m.counts_)
    assert m.history_[-1].nodes.n_nodes == nodes.n_nodes
    # the map file reader restores a model attribute by attribute: nodes_ follows
    m.means_ = m.means_ + 1.0
    assert m.nodes_ is not nodes
    np.testing.assert_allclose(m.nodes_.means, nodes.means + 1.0)
    m.partial_fit(X)  # training replaces the arrays each epoch
    assert m.nodes_.n_nodes == m.means_.shape[0]
    np.testing.assert_array_equal(m.nodes_.means, m.means_)


def test_the_class_docstring_example_runs() -> None:
    import doctest

    result = doctest.testmod(hecmap.model, raise_on_error=False)
    assert result.attempted >= 5 and result.failed == 0


def test_max_nodes_caps_the_map() -> None:
    X = walls(3000, seed=4)
    m = HECKohonen(random_state=0, ks_min_points=20, max_nodes=12, epochs=40).fit(X)
    assert m.means_.shape[0] <= 12


def test_bin_size_compression_keeps_exact_statistics() -> None:
    X = walls(2000, seed=6)
    exact = HECKohonen(random_state=0, ks_min_points=80, epochs=40).fit(X)
    tiny = HECKohonen(random_state=0, ks_min_points=80, epochs=40, bin_size=1e-7).fit(X)
    assert tiny.means_.shape == exact.means_.shape  # one point per cell: the same training
    assert np.allclose(tiny.means_, exact.means_, atol=1e-9)
    coarse = HECKohonen(random_state=0, ks_min_points=80, epochs=40, bin_size=0.02).fit(X)
    assert coarse._data is not None and coarse._data.X.shape[0] < X.shape[0]
    # the node statistics are exact sums over the raw points of the cells each node won
    lab = coarse.predict(coarse._data.X)[coarse._data.cell]
    checked = 0
    for k in np.unique(lab):
        pts = X[lab == k]
        if pts.shape[0] == coarse.counts_[k]:  # the node's points did not move since its update
            assert np.allclose(coarse.means_[k], pts.mean(0), atol=1e-9)
            checked += 1
    assert checked >= coarse.means_.shape[0] // 2
    assert abs(coarse.score(X) - exact.score(X)) < 0.3
    assert coarse.retained_points_.shape[0] > 0
    assert np.isin(coarse.retained_points_.view("f8,f8"), X.view("f8,f8")).all()  # raw points


def test_fixed_point_skip_is_exact() -> None:
    X = two_clusters(300)
    m = HECKohonen(n_nodes=2, epochs=40, random_state=0, mitosis=False).fit(X)
    conv = [h.converged for h in m.history_]
    assert any(conv) and not any(conv[:17])  # never during the neighbourhood
    means, covs, counts = m.means_.copy(), m.covariances_.copy(), m.counts_.copy()
    m._still = None  # force a real recomputation of one more epoch
    m.partial_fit(X)
    assert not m.history_[-1].converged
    np.testing.assert_array_equal(m.means_, means)
    np.testing.assert_array_equal(m.covariances_, covs)
    np.testing.assert_array_equal(m.counts_, counts)
