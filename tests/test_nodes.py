"""The map value type: one eigen-decomposition, its frames, the mixture density, as_nodes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.stats import multivariate_normal

from hecmap.model import HECKohonen
from hecmap.nodes import VARIANCE_FLOOR, Nodes, as_nodes, principal_axes


@st.composite
def stacks(draw: st.DrawFn) -> np.ndarray:
    """Stacks (K, d, d) of arbitrary square matrices, d from 1 to 4."""
    k, d = draw(st.integers(1, 5)), draw(st.integers(1, 4))
    return draw(arrays(np.float64, (k, d, d), elements=st.floats(-3, 3)))


@settings(max_examples=60, deadline=None)
@given(stacks())
def test_principal_axes_are_the_descending_floored_proper_eigenbasis(a: np.ndarray) -> None:
    cov = np.einsum("kij,klj->kil", a, a)  # symmetric, positive semi-definite
    lam, phi = principal_axes(cov)
    k, d = lam.shape
    assert np.all(np.diff(lam, axis=1) <= 0)  # major first
    assert np.all(lam >= VARIANCE_FLOOR)
    np.testing.assert_allclose(np.linalg.det(phi), 1.0, atol=1e-9)  # proper rotations
    eye = np.tile(np.eye(d), (k, 1, 1))
    np.testing.assert_allclose(np.einsum("kji,kjl->kil", phi, phi), eye, atol=1e-9)
    rebuilt = np.einsum("kij,kj,klj->kil", phi, lam, phi)  # up to the floor
    np.testing.assert_allclose(rebuilt, cov, atol=1e-9 * max(1.0, float(np.abs(cov).max())))


def test_frames_agree_with_the_covariances() -> None:
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 2, 2))
    nodes = Nodes(rng.normal(size=(6, 2)), a @ np.swapaxes(a, 1, 2) + 0.01 * np.eye(2), np.ones(6))
    np.testing.assert_allclose(nodes.axes @ np.swapaxes(nodes.axes, 1, 2), nodes.covariances)
    np.testing.assert_allclose(
        np.swapaxes(nodes.whiteners, 1, 2) @ nodes.whiteners, np.linalg.inv(nodes.covariances)
    )
    np.testing.assert_allclose(nodes.log_det, np.log(np.linalg.det(nodes.covariances)))
    X = rng.normal(size=(50, 2))
    diff = X[:, None] - nodes.means[None]
    maha = np.einsum("nki,kij,nkj->nk", diff, np.linalg.inv(nodes.covariances), diff)
    np.testing.assert_allclose(nodes.mahalanobis(X, chunk=7), maha)
    assert nodes.subset([1, 4]).n_nodes == 2


def test_nearest_and_outside_are_the_closest_contour_in_any_dimension() -> None:
    rng = np.random.default_rng(3)
    for d in (1, 2, 3):
        means = rng.normal(size=(6, d)) * 4
        a = rng.normal(size=(6, d, d))
        nodes = Nodes(means, np.einsum("kij,klj->kil", a, a) + 0.1 * np.eye(d), np.ones(6))
        X = rng.normal(size=(200, d)) * 5
        table = nodes.mahalanobis(X)
        index, d2 = nodes.nearest(X, chunk=7)  # chunked: the same as the whole table
        np.testing.assert_array_equal(index, table.argmin(axis=1))
        np.testing.assert_allclose(d2, table.min(axis=1))
        r = nodes.radius(0.9)
        np.testing.assert_array_equal(nodes.outside(X, 0.9), table.min(axis=1) > r * r)
        assert not nodes.outside(means, 0.5).any()  # a node's mean is inside its own contour
    empty = Nodes(np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0))
    assert empty.outside(np.ones((3, 2)), 0.9).all()


def test_degenerate_nodes_get_the_one_floor() -> None:
    nodes = Nodes([[0.0, 0.0], [1.0, 1.0]], [[[1.0, 0.0], [0.0, 0.0]], np.zeros((2, 2))], [3, 1])
    assert nodes.eigenvalues[0, 1] == VARIANCE_FLOOR and nodes.eigenvalues[1, 0] == VARIANCE_FLOOR
    assert np.isfinite(nodes.whiteners).all() and np.isfinite(nodes.log_det).all()


def test_log_density_is_the_count_weighted_mixture() -> None:
    means = np.array([[0.0, 0.0], [3.0, 1.0], [9.0, 9.0]])
    covs = np.array([[[1.0, 0.3], [0.3, 0.5]], [[0.2, 0.0], [0.0, 2.0]], np.eye(2)])
    nodes = Nodes(means, covs, [3, 1, 0])  # the third node won nothing: no weight
    X = np.random.default_rng(1).normal(size=(40, 2)) * 3
    dens = 0.75 * multivariate_normal(means[0], covs[0]).pdf(X)
    dens += 0.25 * multivariate_normal(means[1], covs[1]).pdf(X)
    np.testing.assert_allclose(nodes.log_density(X, chunk=3), np.log(dens), rtol=1e-10)
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        nodes.log_density(np.zeros((3, 3)))


def test_as_nodes_takes_a_nodes_or_a_fitted_model_only() -> None:
    nodes = Nodes(np.zeros((1, 2)), np.eye(2)[None], [5])
    assert as_nodes(nodes) is nodes
    model = HECKohonen(epochs=3, random_state=0)
    with pytest.raises(ValueError, match="not fitted yet"):
        as_nodes(model)
    model.fit(np.random.default_rng(0).normal(size=(200, 2)))
    assert as_nodes(model) is model.nodes_
    with pytest.raises(ValueError, match="expected a map"):
        as_nodes({"means_": np.zeros((1, 2))})
    with pytest.raises(ValueError, match="covariances"):
        Nodes(np.zeros((2, 2)), np.zeros((3, 2, 2)), [1, 1])
