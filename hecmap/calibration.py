"""Calibrated contours: the whitened radius inside which a node holds a fraction p of its returns.

A Gaussian's p-contour has the chi-square radius ``sqrt(chi2.ppf(p, d))``. Sonar clusters are not
Gaussian (an arc smeared over a 25° cone is flatter than a bell), so on real logs the chi-square
0.5-contour holds only 40-45 % of the returns and the 0.99-contour more than 99 %. A
:class:`Calibration` replaces that radius by the empirical one, measured on the training points:

* each point's distance is its squared Mahalanobis distance to the nearest node of the level
  (``min_k D²_k``: a point is inside the level's p-contours when it is inside any of them, which
  is how the map is drawn and used); its own node's distance is taken *leave-one-out*, as if the
  node had been fitted without the point (``D²_loo = n D² / (n - 1 - D²)`` for a node of ``n``
  points, Sherman-Morrison on the mean and covariance), because a node fitted to a point holds it
  more tightly than it holds a new return: without it the finest levels hold 3-7 % too few
  held-out points;
* the radius for p is the p-quantile of those distances, stored on a fixed grid of p
  (:data:`GRID`), its square interpolated linearly in between (so it is increasing and
  :meth:`Calibration.level` is its exact inverse) and beyond the grid the chi-square tail.

One calibration per level holds up on held-out scans within about 0.02 (per node overfits small
nodes; one for the whole map cannot follow the levels' different shapes): see
``benchmarks/bench_levels.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

__all__ = ["GRID", "Calibration", "blend", "calibrate", "loo_distances"]

FloatArray = npt.NDArray[np.float64]

#: The confidences at which a calibration stores its radius (0.01 ... 0.99 by 0.01, then 0.995,
#: 0.999): fine enough that interpolating r² linearly in p between them is exact to 1e-3.
GRID: FloatArray = np.concatenate([np.round(np.arange(1, 100) / 100.0, 2), [0.995, 0.999]])
GRID.setflags(write=False)


def _check_p(p: Any) -> FloatArray:
    arr = np.asarray(p, dtype=np.float64)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr >= 1.0):
        raise ValueError(f"confidence p must lie in [0, 1), got {p!r}")
    return arr


@dataclass(frozen=True, eq=False)
class Calibration:
    """Whitened contour radii measured at the confidences ``p (M,)``: ``radii (M,)``.

    ``dim`` is the space's dimension (for the chi-square shape between and beyond the grid).
    Raises ``ValueError`` naming the field when the arrays disagree, are not finite, or the radii
    are not positive and non-decreasing in p.
    """

    p: FloatArray
    radii: FloatArray
    dim: int = 2

    def __post_init__(self) -> None:
        p = np.array(self.p, dtype=np.float64, copy=True).reshape(-1)
        r = np.array(self.radii, dtype=np.float64, copy=True).reshape(-1)
        if p.size < 1 or r.shape != p.shape:
            raise ValueError(f"calibration p {p.shape} and radii {r.shape} must match, M >= 1")
        if not (np.all(np.isfinite(p)) and np.all((p > 0) & (p < 1)) and np.all(np.diff(p) > 0)):
            raise ValueError("calibration p must be increasing and inside (0, 1)")
        if not (np.all(np.isfinite(r)) and np.all(r > 0) and np.all(np.diff(r) >= 0)):
            raise ValueError("calibration radii must be finite, > 0 and non-decreasing in p")
        if int(self.dim) < 1:
            raise ValueError(f"calibration dim must be >= 1, got {self.dim!r}")
        p.setflags(write=False)
        r.setflags(write=False)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "radii", r)
        object.__setattr__(self, "dim", int(self.dim))

    def _knots(self) -> tuple[FloatArray, FloatArray, float]:
        """The piecewise law shared by :meth:`radius` and :meth:`level`, so each is the exact
        inverse of the other: r² linear in p between the grid's confidences (from 0 at p = 0),
        and beyond the last one the chi-square tail scaled to meet it there."""
        p = np.concatenate([[0.0], self.p])
        r2 = np.concatenate([[0.0], self.radii**2])
        return p, r2, float(r2[-1] / chi2.ppf(self.p[-1], self.dim))

    def radius(self, p: float | npt.ArrayLike) -> Any:
        """The calibrated whitened radius of the p-contour (scalar in, scalar out)."""
        arr = _check_p(p)
        grid, r2, scale = self._knots()
        tail = scale * chi2.ppf(np.maximum(arr, self.p[-1]), self.dim)
        r = np.sqrt(np.where(arr <= self.p[-1], np.interp(arr, grid, r2), tail))
        return float(r) if r.ndim == 0 else r

    def level(self, d2: npt.ArrayLike) -> FloatArray:
        """The confidence p whose calibrated contour passes at squared whitened distance ``d2``
        (the inverse of :meth:`radius`; 0 at the mean, toward 1 far away)."""
        d2 = np.maximum(np.asarray(d2, dtype=np.float64), 0.0)
        grid, r2, scale = self._knots()
        inside = np.interp(d2, r2, grid)
        tail = chi2.cdf(d2 / scale, self.dim)
        return np.asarray(np.where(d2 <= r2[-1], inside, np.maximum(tail, self.p[-1])))


#: Nodes (nearest by mean) a point's distance to "any other node" is taken over: the nearest
#: contour is among them for all but pathological maps, and the cost stays linear in points.
NEAREST_NODES = 16


def loo_distances(nodes: Any, X: FloatArray, labels: npt.NDArray[np.intp]) -> FloatArray:
    """Each point's squared distance ``(N,)`` to the nearest node, its own node's leave-one-out.

    ``labels (N,)`` is each point's own node; the other candidates are the
    :data:`NEAREST_NODES` nodes with the nearest means. A point that alone makes its node
    (``D² >= n - 1``) is infinitely far from the node without it.
    """
    from scipy.spatial import cKDTree

    n = np.bincount(labels, minlength=nodes.n_nodes).astype(np.float64)[labels]
    diff = X - nodes.means[labels]
    y = np.einsum("nij,nj->ni", nodes.whiteners[labels], diff)
    own = np.einsum("ni,ni->n", y, y)
    with np.errstate(divide="ignore", invalid="ignore"):
        loo = np.where(own < n - 1.0, n * own / (n - 1.0 - own), np.inf)
    k = min(NEAREST_NODES, nodes.n_nodes)
    _, idx = cKDTree(nodes.means).query(X, k=k)
    idx = np.asarray(idx).reshape(X.shape[0], -1)
    diff = X[:, None, :] - nodes.means[idx]
    y = np.einsum("nkij,nkj->nki", nodes.whiteners[idx], diff)
    others = np.where(idx == labels[:, None], np.inf, np.einsum("nki,nki->nk", y, y))
    return np.asarray(np.minimum(loo, others.min(axis=1)))


def calibrate(nodes: Any, X: npt.ArrayLike, labels: npt.ArrayLike) -> Calibration:
    """The calibration of ``nodes`` (a :class:`hecmap.nodes.Nodes`) from its training points.

    ``X (N, d)`` are the points the nodes were fitted on and ``labels (N,)`` the node each one
    belongs to. Raises ``ValueError`` when there are no points.
    """
    pts = np.asarray(X, dtype=np.float64)
    lab = np.asarray(labels, dtype=np.intp)
    if pts.ndim != 2 or pts.shape[0] == 0 or lab.shape != (pts.shape[0],):
        raise ValueError(f"calibration needs points (N, d), N > 0, and labels (N,): {pts.shape}")
    q = loo_distances(nodes, pts, lab)
    finite = q[np.isfinite(q)]
    if finite.size == 0:
        finite = np.asarray(chi2.ppf(GRID, nodes.dim))
    # Quantiles of all points (a lone point's infinite distance counts as beyond every radius).
    r2 = np.quantile(np.where(np.isfinite(q), q, finite.max()), GRID)
    r = np.maximum.accumulate(np.sqrt(np.maximum(r2, 1e-12)))
    return Calibration(GRID, r, nodes.dim)


def blend(calibrations: list[Calibration], weights: npt.ArrayLike) -> Calibration:
    """One calibration for points of which a share ``weights[i]`` follows ``calibrations[i]``.

    The share inside squared radius ``r²`` is the weighted mean of each one's
    :meth:`Calibration.level`; that mixture is piecewise linear in ``r²`` between their knots, so
    inverting it on the grid there is exact. An update uses it: nodes it did not change keep the
    calibration measured on all their training points, the rest are measured on the new data.
    """
    w = np.asarray(weights, dtype=np.float64)
    if len(calibrations) != w.size or not np.all(w >= 0) or not w.sum() > 0:
        raise ValueError("blend needs one non-negative weight per calibration, not all zero")
    w = w / w.sum()
    dim = calibrations[0].dim
    tail = 1.0 - np.geomspace(1e-3, 1e-6, 16)
    knots = [c.radius(np.concatenate([c.p, tail])) ** 2 for c in calibrations]
    d2 = np.unique(np.concatenate(knots))
    share = sum(wi * c.level(d2) for wi, c in zip(w, calibrations, strict=True))
    share = np.maximum.accumulate(np.asarray(share, dtype=np.float64))
    r = np.sqrt(np.interp(GRID, share, d2))
    return Calibration(GRID.copy(), np.maximum.accumulate(np.maximum(r, 1e-6)), dim)
