"""Training through degenerate states keeps going with regularized values: no NaN, no exception.

Degenerate data a real log can produce: every point in one place (a robot parked facing a wall),
points on a line (a single straight wall: a singular covariance), far more initial nodes than
points (nodes that win nothing), two tight clusters far apart (most nodes start empty), duplicate
points, and a handful of points. Each is trained, then used the way the rest of hecmap uses a map
(predict, score, confidence, contours, planning, localization, save/load), and every number that
comes out must be finite. ``pyproject.toml`` turns RuntimeWarnings raised inside ``hecmap`` into
errors, so a silent 0/0 fails here too.

(The atomic-save fault tests, a kill -9 in the middle of a save and a failing write or rename,
live in ``test_io_mapfile.py``.)
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hecmap.model import EuclideanKohonen, HECKohonen

DEGENERATE: dict[str, Callable[[], np.ndarray]] = {
    "all points in one place": lambda: np.full((500, 2), 3.25),
    "one point repeated": lambda: np.array([[1.0, -2.0]] * 12),
    "points on a line (singular covariance)": lambda: np.column_stack(
        (np.linspace(0, 5, 800), np.full(800, 2.0))
    ),
    "a diagonal line": lambda: np.repeat(np.linspace(0, 4, 400)[:, None], 2, axis=1),
    "two tight clusters far apart (empty nodes)": lambda: np.vstack(
        (
            np.random.default_rng(1).normal(0, 1e-3, (300, 2)),
            np.random.default_rng(2).normal(1e3, 1e-3, (300, 2)),
        )
    ),
    "many duplicates and a few outliers": lambda: np.vstack(
        (np.zeros((900, 2)), np.random.default_rng(3).uniform(-5, 5, (6, 2)))
    ),
    "three points": lambda: np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
    "huge coordinates": lambda: np.random.default_rng(4).normal(1e7, 0.5, (400, 2)),
    "tiny spread": lambda: np.random.default_rng(5).normal(0.0, 1e-9, (400, 2)),
}


def _finite_model(model: HECKohonen, X: np.ndarray) -> None:
    for name in ("means_", "covariances_"):
        value = np.asarray(getattr(model, name))
        assert value.shape[0] >= 1, f"{name} is empty"
        assert np.isfinite(value).all(), f"{name} has non-finite values"
    covs = np.asarray(model.covariances_)
    eig = np.linalg.eigvalsh(covs + model.eps * np.eye(covs.shape[-1]))
    assert (eig > 0).all(), "a regularized covariance is not positive-definite"
    assert (np.asarray(model.counts_) >= 0).all()
    assert np.isfinite(model.score_samples(X)).all()
    assert np.isfinite(model.mahalanobis(X)).all()
    conf = model.confidence(X)
    assert np.isfinite(conf).all() and ((conf >= 0) & (conf <= 1)).all()
    labels = model.predict(X)
    assert ((labels >= 0) & (labels < len(model.means_))).all()


@pytest.mark.parametrize("case", sorted(DEGENERATE))
@pytest.mark.parametrize("estimator", [HECKohonen, EuclideanKohonen])
def test_training_survives_degenerate_data(case: str, estimator: type[HECKohonen]) -> None:
    X = DEGENERATE[case]()
    model = estimator(epochs=30, random_state=0)
    stats = list(model.iter_fit(X))
    assert len(stats) == 30
    for s in stats:
        assert np.isfinite(s.total_error), f"epoch {s.epoch}: total error {s.total_error}"
        assert np.isfinite(s.means).all() and np.isfinite(s.covariances).all()
    _finite_model(model, X)


@pytest.mark.parametrize("n_nodes", [1, 50, 400])
def test_more_nodes_than_points(n_nodes: int) -> None:
    X = np.random.default_rng(6).uniform(0, 1, (20, 2))
    model = HECKohonen(n_nodes=n_nodes, epochs=25, random_state=0).fit(X)
    _finite_model(model, X)


def test_three_dimensional_planar_data() -> None:
    g = np.random.default_rng(7)
    X = np.column_stack((g.uniform(0, 3, 600), g.uniform(0, 2, 600), np.zeros(600)))
    model = HECKohonen(epochs=30, random_state=0).fit(X)
    _finite_model(model, X)


def test_partial_fit_and_update_on_degenerate_batches() -> None:
    model = HECKohonen(epochs=20, random_state=0)
    model.partial_fit(np.full((50, 2), 1.0))
    model.partial_fit(np.random.default_rng(8).uniform(0, 4, (300, 2)))
    model.update(np.full((40, 2), -3.0))  # new data all in one place, away from the map
    model.update(np.column_stack((np.linspace(0, 1, 30), np.zeros(30))))
    _finite_model(model, np.random.default_rng(9).uniform(-4, 4, (200, 2)))


@pytest.mark.parametrize(
    "case", ["points on a line (singular covariance)", "all points in one place"]
)
def test_degenerate_map_is_usable_downstream(case: str, tmp_path: Path) -> None:
    """Contours, polygons, planning, localization and the map file on a degenerate map."""
    from hecmap.contours import ellipse_rings, path_polygons
    from hecmap.io.mapfile import load_map, save_map
    from hecmap.localize import localize
    from hecmap.planning import plan

    X = DEGENERATE[case]()
    model = HECKohonen(epochs=30, random_state=0).fit(X)
    rings = ellipse_rings(model, 0.9, 16)
    assert np.isfinite(rings).all()
    polygons = path_polygons(model, 0.9)
    assert all(p.is_valid for p in polygons)
    lo, hi = X.min(axis=0) - 2.0, X.max(axis=0) + 2.0
    result = plan(model, lo, hi, p=0.9)
    assert result.found
    assert np.isfinite(result.path).all() and np.isfinite(result.length)
    scan = X[:50] - X[:50].mean(axis=0)
    guess = np.array([*X[:50].mean(axis=0) + 0.1, 0.05])
    pose = localize(model, scan, guess).pose
    assert np.isfinite(pose).all()
    save_map(model, tmp_path / "degenerate.hecmap")
    again = load_map(tmp_path / "degenerate.hecmap")
    np.testing.assert_array_equal(again.means_, model.means_)
    _finite_model(again, X)
