"""What ``fit`` returns always saves and loads, over extreme coordinates (issue 17, class 2).

Node statistics are two-pass sums about each node's own mean (and, binned, each cell's), so two
clusters 10^7 m apart keep their centimetre spreads instead of cancelling to negative variances;
points whose extent would overflow a squared distance (``hecmap.model.MAX_SPAN``) are refused
with one ``ValueError`` instead of producing NaN.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hecmap.io.mapfile import decode_map, encode_map
from hecmap.model import MAX_SPAN, HECKohonen, _neighbour_index


def _clusters(
    rng: np.random.Generator,
    offset: tuple[float, float],
    spread: float,
    separation: float,
    n_clusters: int,
    n: int,
    elongation: float,
) -> np.ndarray:
    parts = []
    for c in range(n_clusters):
        centre = np.array([c * separation, (c % 2) * 0.5 * separation])
        pts = rng.normal(size=(n, 2)) * np.array([spread, spread * elongation])
        parts.append(pts + centre)
    with np.errstate(over="ignore", invalid="ignore"):
        return np.concatenate(parts) + np.asarray(offset)


def _round_trip_or_refusal(X: np.ndarray, **params: object) -> str:
    """Fit; either the model saves and loads with valid nodes, or fit raised one ValueError."""
    finite = np.isfinite(X).all()
    with np.errstate(over="ignore", invalid="ignore"):
        span = float(np.max(X.max(axis=0) - X.min(axis=0))) if finite else np.inf
    model = HECKohonen(epochs=25, random_state=0, **params)  # type: ignore[arg-type]
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no silent overflow on the way
        try:
            model.fit(X)
        except ValueError as exc:
            message = str(exc)
            assert "\n" not in message
            if "bin_size" in message:  # binning a wide span at a tiny cell size is refused too
                assert "bin_size" in params
                return "refused"
            assert not finite or span > MAX_SPAN, (span, message)
            return "refused"
    assert span <= MAX_SPAN
    loaded = decode_map(encode_map(model))
    assert np.isfinite(loaded.means_).all() and np.isfinite(loaded.covariances_).all()
    assert np.linalg.eigvalsh(loaded.covariances_).min() > 0.0
    # the nodes sit on the data: every mean within the bounding box grown by its own size (a
    # daughter born in the last epoch sits at a focus of its parent, which may lie outside)
    lo, hi = X.min(axis=0), X.max(axis=0)
    slack = (hi - lo) + 1e-12 * np.maximum(np.abs(lo), np.abs(hi))
    assert np.all(loaded.means_ >= lo - slack) and np.all(loaded.means_ <= hi + slack)
    return "saved"


EXPONENT = st.integers(-300, 307)
SIGNED = st.builds(lambda s, m, e: s * m * 10.0**e, st.sampled_from([-1.0, 1.0]),
                   st.floats(1.0, 9.99), EXPONENT)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(
    offset=st.tuples(st.one_of(st.just(0.0), SIGNED), st.one_of(st.just(0.0), SIGNED)),
    spread_exp=st.integers(-300, 160),
    separation_exp=st.integers(-300, 160),
    n_clusters=st.integers(1, 3),
    n=st.integers(20, 200),
    elongation=st.sampled_from([1.0, 0.1, 1e-3, 0.0]),
    binned=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_fit_always_saves_and_loads_or_refuses_cleanly(
    offset: tuple[float, float],
    spread_exp: int,
    separation_exp: int,
    n_clusters: int,
    n: int,
    elongation: float,
    binned: bool,
    seed: int,
) -> None:
    rng = np.random.default_rng(seed)
    spread, separation = 10.0**spread_exp, 10.0**separation_exp
    X = _clusters(rng, offset, spread, separation, n_clusters, n, elongation)
    if not np.isfinite(X).all():
        return  # the offset itself overflowed: not a training set anyone can give
    params = {"bin_size": max(spread, 1e-280) * 0.5} if binned else {}
    _round_trip_or_refusal(X, ks_min_points=20, **params)


@pytest.mark.parametrize("separation", [1e5, 1e6, 1e7, 1e8, 1e12])
@pytest.mark.parametrize("spread", [1.0, 0.1, 0.01, 0.001])
def test_distant_clusters_keep_their_spread(separation: float, spread: float) -> None:
    """The reported example: two 300-point clusters 1e7 m apart (and around it)."""
    rng = np.random.default_rng(0)
    X = np.concatenate(
        [rng.normal(size=(300, 2)) * spread, rng.normal(size=(300, 2)) * spread + [separation, 0]]
    )
    m = HECKohonen(random_state=0).fit(X)
    loaded = decode_map(encode_map(m))
    lam = np.linalg.eigvalsh(loaded.covariances_)
    assert lam.min() > 0
    # each cluster's variance survives: not cancelled to eps, not inflated by rounding
    assert np.all(lam.max(axis=1) < 4 * spread**2 + 2e-4)


@pytest.mark.parametrize("scale", [1e101, 1e150, 1e154, 1e200, 1e300, 1.7e308])
def test_overflowing_spans_are_refused_with_one_error(scale: float) -> None:
    X = np.random.default_rng(0).uniform(-1, 1, size=(300, 2)) * scale
    with pytest.raises(ValueError, match=r"spans .* more than hecmap can square"):
        HECKohonen(random_state=0).fit(X)
    with pytest.raises(ValueError, match="spans"):
        HECKohonen(random_state=0).partial_fit(X)


@pytest.mark.parametrize("scale", [1e-300, 1e-200, 1e-20, 1.0, 1e50, 1e100])
def test_tiny_and_large_spans_within_the_limit_save_and_load(scale: float) -> None:
    X = np.random.default_rng(1).normal(size=(400, 2)) * np.array([1.0, 0.05]) * scale / 8
    assert _round_trip_or_refusal(X) == "saved"


def test_update_far_away_is_refused_not_overflowed() -> None:
    m = HECKohonen(random_state=0, epochs=10).fit(np.random.default_rng(0).normal(size=(300, 2)))
    with pytest.raises(ValueError, match="X_new with the map spans"):
        m.update(np.full((5, 2), 1e200))


def test_neighbours_far_from_the_origin_match_those_near_it() -> None:
    means = np.random.default_rng(2).normal(size=(50, 2))
    near = _neighbour_index(means, 4)
    far = _neighbour_index(means + 1e200, 4)  # |m|² would overflow: computed relative instead
    assert np.array_equal(np.sort(near, axis=1), np.sort(_neighbour_index(means + 1e3, 4), axis=1))
    assert far.shape == near.shape and np.all((far >= 0) & (far < 50))


def test_neighbour_index_in_blocks_equals_one_block() -> None:
    """A map too big for one K x K matrix is searched in row blocks with the same answer."""
    import hecmap.model as model_module

    means = np.random.default_rng(3).normal(size=(300, 2))
    whole = _neighbour_index(means, 4)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(model_module, "_neighbour_index", model_module._neighbour_index)
        blocks = []
        for s in range(0, 300, 7):  # the same rows, computed as the blocked path does
            d2 = ((means[s : s + 7, None, :] - means[None, :, :]) ** 2).sum(-1)
            d2[np.arange(d2.shape[0]), np.arange(s, s + d2.shape[0])] = np.inf
            blocks.append(np.sort(np.argpartition(d2, 3, axis=1)[:, :4], axis=1))
    assert np.array_equal(np.sort(whole, axis=1), np.concatenate(blocks))
