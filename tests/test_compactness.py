"""The KS compactness test: exact laws, calibrated critical values, vectorized groups."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special, stats

from hecmap import compactness as C


def test_beta_closed_form_matches_betainc() -> None:
    rng = np.random.default_rng(0)
    d2 = rng.random(200) * 20
    n = rng.integers(5, 400, 200).astype(float)
    u = np.clip(n * d2 / (n - 1) ** 2, 0, 1)
    assert np.allclose(C._null_cdf(d2, n, 2, "beta"), special.betainc(1.0, 0.5 * (n - 3), u))
    assert np.allclose(C._null_cdf(d2, n, 2, "chi2"), stats.chi2(2).cdf(d2))
    assert np.allclose(C._null_cdf(d2, n, 3, "chi2"), stats.chi2(3).cdf(d2))


def test_exact_beta_law_of_self_estimated_distances() -> None:
    """n·D²/(n-1)² with the sample mean and covariance is Beta(d/2, (n-d-1)/2)."""
    rng = np.random.default_rng(1)
    n, d = 30, 3
    u = []
    for _ in range(300):
        x = rng.standard_normal((n, d))
        diff = x - x.mean(0)
        cov = diff.T @ diff / (n - 1)
        d2 = np.einsum("ni,ij,nj->n", diff, np.linalg.inv(cov), diff)
        u.append(n * d2[0] / (n - 1) ** 2)  # one per sample: independent draws
    assert stats.kstest(u, stats.beta(d / 2, (n - d - 1) / 2).cdf).pvalue > 0.01


@pytest.mark.parametrize("n", [50, 100, 256])
def test_calibrated_values_are_about_079_of_nominal(n: int) -> None:
    ratio = C.critical_values(n, 2, 0.05) / C.critical_values(n, 2, 0.05, calibrated=False)
    assert 0.74 < float(ratio) < 0.86


def test_calibrated_rejection_rate_is_near_alpha_and_nominal_is_conservative() -> None:
    rng = np.random.default_rng(7)
    n, reps = 120, 600
    stat = C.null_ks_statistics(n, 2, reps, "beta", rng)
    cal = float(np.mean(stat > C.critical_values(n, 2, 0.05)))
    nom = float(np.mean(stat > C.critical_values(n, 2, 0.05, calibrated=False)))
    assert 0.025 < cal < 0.08
    assert nom < 0.015


def test_alpha_is_exposed_and_monotone() -> None:
    crit = [float(C.critical_values(100, 2, a)) for a in (0.01, 0.05, 0.2)]
    assert crit[0] > crit[1] > crit[2] > 0


def test_small_samples_are_never_rejected() -> None:
    assert np.isinf(C.critical_values([1, 2, 3], 2, 0.05)).all()
    res = C.ks_compactness(np.zeros((3, 2)))
    assert res.compact and res.statistic == 0.0


def test_two_clusters_are_not_compact_one_gaussian_is() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(150, 2))
    b = rng.normal(size=(150, 2)) + np.array([8.0, 0.0])
    two = np.concatenate([a, b])
    assert not C.ks_compactness(two).compact
    assert C.ks_compactness(rng.normal(size=(300, 2)) @ [[2, 0.5], [0, 0.3]]).compact


def test_grouped_equals_one_by_one() -> None:
    rng = np.random.default_rng(4)
    X = rng.normal(size=(500, 2)) * [3, 1]
    labels = rng.integers(0, 4, 500)
    X[labels == 2] += [20, 0]
    X[labels == 2][:50] += 5
    stat, crit = C.grouped_ks(X, labels, 5)
    for g in range(4):
        one = C.ks_compactness(X[labels == g])
        assert stat[g] == pytest.approx(one.statistic, rel=1e-9)
        assert crit[g] == pytest.approx(one.critical)
    assert stat[4] == 0.0 and np.isinf(crit[4])  # empty group


def test_degenerate_group_stays_finite_with_eps() -> None:
    x = np.c_[np.linspace(0, 1, 50), np.zeros(50)]  # collinear: singular covariance
    res = C.ks_compactness(x, eps=1e-6)
    assert np.isfinite(res.statistic)


def test_bad_options_raise_listing_valid_values() -> None:
    with pytest.raises(ValueError, match="'beta', 'chi2'"):
        C.critical_values(10, 2, law="normal")
    with pytest.raises(ValueError, match="alpha"):
        C.critical_values(10, 2, alpha=1.5)
    with pytest.raises(ValueError, match="non-empty"):
        C.ks_compactness(np.zeros((0, 2)))


def test_committed_table_matches_generator_layout() -> None:
    small = C.build_calibration((2,), reps=40, seed=1)
    table = C._table(2, "beta")
    assert small["beta_d2"].shape == table.shape == (C.N_GRID.size, C.ALPHA_GRID.size)
    assert np.isfinite(table[C.N_GRID >= 4]).all()
    # quantiles grow as alpha shrinks (columns are ordered by increasing alpha)
    assert (np.diff(table[C.N_GRID >= 4], axis=1) <= 1e-12).all()
