"""Map quality metrics: held-out likelihood, contour calibration, occupancy IoU, map bytes."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import shapely
from scipy.stats import multivariate_normal

from hecmap.io.mapfile import save_map
from hecmap.metrics import (
    contour_calibration,
    contour_mask,
    heldout_loglik,
    holdout_split,
    map_bytes,
    occupancy_iou,
    wall_mask,
)
from hecmap.model import HECKohonen
from hecmap.nodes import Nodes


@dataclass
class FakePlan:
    walls: np.ndarray  # (M, 4)

    def segments(self) -> np.ndarray:
        return self.walls

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        xy = self.walls.reshape(-1, 2)
        return (*xy.min(axis=0), *xy.max(axis=0))


def _two_gaussians() -> Nodes:
    return Nodes(
        means=np.array([[0.0, 0.0], [10.0, 0.0]]),
        covariances=np.array([[[1.0, 0.3], [0.3, 0.5]], [[0.2, 0.0], [0.0, 2.0]]]),
        counts=np.array([3, 1]),
    )


def _sample(m: Nodes, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = m.counts / m.counts.sum()
    k = rng.choice(len(w), size=n, p=w)
    out = np.empty((n, 2))
    for j in range(len(w)):
        sel = k == j
        out[sel] = rng.multivariate_normal(m.means[j], m.covariances[j], size=int(sel.sum()))
    return out


def test_holdout_split_is_seeded_disjoint_and_complete() -> None:
    X = np.arange(200.0).reshape(100, 2)
    train, test = holdout_split(X, 0.1, seed=3)
    assert train.shape == (90, 2) and test.shape == (10, 2)
    assert sorted(np.concatenate([train, test])[:, 0].tolist()) == X[:, 0].tolist()
    again = holdout_split(X, 0.1, seed=3)
    assert np.array_equal(again[1], test)
    assert not np.array_equal(holdout_split(X, 0.1, seed=4)[1], test)
    assert holdout_split(X, 0.0)[1].shape == (0, 2)
    assert holdout_split(X[:3], 0.01)[1].shape == (1, 2)
    with pytest.raises(ValueError, match="holdout"):
        holdout_split(X, 1.0)


def test_heldout_loglik_of_nodes_is_the_mixture_density() -> None:
    m = _two_gaussians()
    X = _sample(m, 500)
    w = m.counts / m.counts.sum()
    dens = sum(w[k] * multivariate_normal(m.means[k], m.covariances[k]).pdf(X) for k in range(2))
    assert heldout_loglik(m, X) == pytest.approx(np.mean(np.log(dens)), rel=1e-10)


def test_heldout_loglik_uses_the_models_own_mixture() -> None:
    X = _sample(_two_gaussians(), 600)
    model = HECKohonen(n_nodes=2, epochs=20, random_state=0).fit(X)
    assert heldout_loglik(model, X[:100]) == pytest.approx(model.score(X[:100]))
    nodes = Nodes(model.means_, model.covariances_, model.counts_)
    assert heldout_loglik(nodes, X[:100]) == pytest.approx(model.score(X[:100]), rel=1e-9)


def test_contour_calibration_of_true_gaussians_is_p() -> None:
    m = _two_gaussians()
    cal = contour_calibration(m, _sample(m, 20000, seed=1), ps=(0.5, 0.9, 0.95))
    assert set(cal) == {0.5, 0.9, 0.95}
    for p, frac in cal.items():
        assert abs(frac - p) < 0.015


def test_contour_calibration_detects_overconfidence() -> None:
    m = _two_gaussians()
    X = _sample(m, 5000)
    shrunk = Nodes(m.means, m.covariances * 0.25, m.counts)
    assert contour_calibration(shrunk, X, ps=(0.9,))[0.9] < 0.6
    with pytest.raises(ValueError, match="levels"):
        contour_calibration(m, X, ps=(1.0,))
    with pytest.raises(ValueError, match="shape"):
        contour_calibration(m, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN"):
        heldout_loglik(m, np.full((2, 2), np.nan))


def test_wall_mask_matches_shapely_distance() -> None:
    rng = np.random.default_rng(0)
    seg = rng.uniform(0, 5, size=(7, 4))
    pts = rng.uniform(-1, 6, size=(3000, 2))
    lines = shapely.MultiLineString([s.reshape(2, 2) for s in seg])
    expect = shapely.distance(shapely.points(pts), lines) <= 0.15
    assert np.array_equal(wall_mask(seg, pts, 0.3), expect)


def test_contour_mask_matches_brute_force() -> None:
    m = _two_gaussians()
    rng = np.random.default_rng(2)
    pts = rng.uniform(-5, 15, size=(5000, 2))
    inv = np.linalg.inv(m.covariances)
    d = pts[:, None, :] - m.means[None]
    md2 = np.einsum("nki,kij,nkj->nk", d, inv, d)
    assert np.array_equal(contour_mask(m, pts, 0.9), np.any(md2 <= -2 * np.log(0.1), axis=1))
    dormant = Nodes(m.means, m.covariances, np.array([0, 1]))
    assert not np.any(contour_mask(dormant, m.means[:1], 0.9))


def test_occupancy_iou_rewards_nodes_on_the_walls() -> None:
    walls = np.array([[0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0]])
    plan = FakePlan(walls)
    # thin ellipses along each wall: 2.146-sigma half-widths 2 m and 2.146*0.045 ~ 0.1 m
    on = Nodes(
        means=np.array([[2.0, 0.0], [4.0, 1.5]]),
        covariances=np.array(
            [np.diag([(2 / 2.146) ** 2, 0.045**2]), np.diag([0.045**2, (1.5 / 2.146) ** 2])]
        ),
        counts=np.array([5, 5]),
    )
    iou = occupancy_iou(on, plan, p=0.9, resolution=0.02)
    assert iou > 0.6
    off = Nodes(on.means + np.array([-1.0, 1.0]), on.covariances, on.counts)
    assert occupancy_iou(off, plan, p=0.9, resolution=0.02) < 0.1 * iou
    fat = Nodes(on.means, on.covariances * 9.0, on.counts)
    assert occupancy_iou(fat, plan, p=0.9, resolution=0.02) < iou
    with pytest.raises(ValueError, match="2-D"):
        occupancy_iou(Nodes(np.zeros((1, 3)), np.eye(3)[None], np.ones(1)), plan)


def test_map_bytes_is_the_saved_file_size(tmp_path: Path) -> None:
    X = _sample(_two_gaussians(), 400)
    model = HECKohonen(n_nodes=2, epochs=10, random_state=0).fit(X)
    path = save_map(model, tmp_path / "m.hecmap")
    assert map_bytes(model) == path.stat().st_size
    assert map_bytes(model, retained=False) < map_bytes(model)
