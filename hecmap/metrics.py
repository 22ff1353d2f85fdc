"""How good is a map? Held-out likelihood, contour calibration, occupancy IoU and size.

Every function takes a map: a :class:`~hecmap.nodes.Nodes` or anything
:func:`~hecmap.nodes.as_nodes` turns into one (a fitted ``HECKohonen`` / ``EuclideanKohonen``).
The nodes are read as Gaussians with their stored covariances, which (as the models store them)
already include the ``eps`` regularizer, weighted by their counts; a node's p-contour is the set
of points within the nodes' ``radius(p)`` in its whitened frame.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap.grid import CertaintyGrid
from hecmap.model import _check_X
from hecmap.nodes import MapLike, as_nodes

__all__ = [
    "DEFAULT_WALL_THICKNESS",
    "contour_calibration",
    "contour_mask",
    "grid_iou",
    "heldout_loglik",
    "holdout_split",
    "map_bytes",
    "occupancy_iou",
    "wall_mask",
]

FloatArray = npt.NDArray[np.float64]

#: Thickness (m) given to the floor plan's wall lines when rasterised as ground truth: the lines
#: are buffered by 10 cm either side, two cells of a 5 cm grid, about the sonar's range noise.
DEFAULT_WALL_THICKNESS = 0.2


def holdout_split(
    X: npt.ArrayLike, fraction: float = 0.1, seed: int | None = 0
) -> tuple[FloatArray, FloatArray]:
    """Split points (N, d) into ``(train, heldout)`` with a seeded random permutation.

    ``fraction`` of the points (rounded, at least one when ``0 < fraction`` and N > 1) are held
    out; ``fraction = 0`` holds out nothing.
    """
    arr = np.asarray(X, dtype=np.float64)
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"holdout fraction must be in [0, 1), got {fraction!r}")
    n = arr.shape[0]
    n_out = round(fraction * n)
    if fraction > 0.0 and n > 1:
        n_out = min(max(n_out, 1), n - 1)
    order = np.random.default_rng(seed).permutation(n)
    return arr[np.sort(order[n_out:])], arr[np.sort(order[:n_out])]


def heldout_loglik(model: MapLike, X: npt.ArrayLike) -> float:
    """Mean log-likelihood per point of ``X`` (N, d) under the map read as a Gaussian mixture.

    The nodes are Gaussians ``N(m_k, C_k)`` weighted by their counts (nodes with no points get
    none): :meth:`hecmap.nodes.Nodes.log_density`. Higher is better; compare maps on the same
    held-out points only.
    """
    nodes = as_nodes(model)
    pts = _check_X(X, nodes.dim)
    return float(np.mean(nodes.log_density(pts)))


def contour_calibration(
    model: MapLike, X: npt.ArrayLike, ps: Iterable[float] = (0.5, 0.9, 0.95)
) -> dict[float, float]:
    """Fraction of the points of ``X`` (N, d) inside the ``p``-contour of their winning node.

    The winner of a point is its nearest node in Mahalanobis distance (a fitted HEC map's own
    winner, rho being 0 at the end of training), and node k's ``p``-contour is
    ``{x : |W_k (x - m_k)| <= radius(p)}``. A calibrated map gives about ``p`` for held-out
    points. Returns ``{p: fraction}``.
    """
    nodes = as_nodes(model)
    pts = _check_X(X, nodes.dim)
    levels = [float(p) for p in ps]
    for p in levels:
        if not 0.0 < p < 1.0:
            raise ValueError(f"contour levels must be in (0, 1), got {p!r}")
    own = nodes.mahalanobis(pts).min(axis=1)
    return {p: float(np.mean(own <= nodes.radius(p) ** 2)) for p in levels}


def _lattice(
    bounds: tuple[float, float, float, float], resolution: float
) -> tuple[FloatArray, tuple[int, int]]:
    """Cell centres (H*W, 2), row-major with rows along y, of a grid over ``bounds``."""
    xmin, ymin, xmax, ymax = bounds
    w = max(1, int(np.ceil((xmax - xmin) / resolution)))
    h = max(1, int(np.ceil((ymax - ymin) / resolution)))
    xs = xmin + (np.arange(w) + 0.5) * resolution
    ys = ymin + (np.arange(h) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack((gx.ravel(), gy.ravel())), (h, w)


def wall_mask(
    segments: FloatArray, centres: FloatArray, thickness: float = DEFAULT_WALL_THICKNESS
) -> npt.NDArray[np.bool_]:
    """Which ``centres`` (N, 2) lie within ``thickness / 2`` of a segment (M, 4) ``x0 y0 x1 y1``."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    out = np.zeros(centres.shape[0], dtype=bool)
    if seg.shape[0] == 0:
        return out
    a = seg[:, :2]
    ab = seg[:, 2:] - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    half2 = (thickness / 2.0) ** 2
    chunk = max(1, 2_000_000 // seg.shape[0])
    for lo in range(0, centres.shape[0], chunk):
        c = centres[lo : lo + chunk]
        ap = c[:, None, :] - a[None, :, :]
        t = np.clip(np.einsum("nmi,mi->nm", ap, ab) / len2, 0.0, 1.0)
        closest = ap - t[:, :, None] * ab[None, :, :]
        out[lo : lo + chunk] = np.any(np.einsum("nmi,nmi->nm", closest, closest) <= half2, axis=1)
    return out


def contour_mask(model: MapLike, centres: FloatArray, p: float = 0.9) -> npt.NDArray[np.bool_]:
    """Which 2-D ``centres`` (N, 2) lie inside the ``p``-contour of any node with points.

    Each node is tested only on the centres inside its contour's bounding box, so the cost
    grows with the area the ellipses cover, not with nodes times cells.
    """
    nodes = as_nodes(model)
    if nodes.dim != 2:
        raise ValueError(f"occupancy needs a 2-D map, got d = {nodes.dim}")
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    r2 = float(nodes.radius(p)) ** 2
    means, W = nodes.means, nodes.whiteners
    half = np.sqrt(r2 * np.diagonal(nodes.covariances, axis1=1, axis2=2))  # box half sides (K, 2)
    order = np.argsort(centres[:, 0], kind="stable")
    xs = centres[order, 0]
    inside = np.zeros(centres.shape[0], dtype=bool)
    for k in np.flatnonzero(nodes.counts > 0):
        lo, hi = np.searchsorted(xs, [means[k, 0] - half[k, 0], means[k, 0] + half[k, 0]])
        idx = order[lo:hi]
        idx = idx[np.abs(centres[idx, 1] - means[k, 1]) <= half[k, 1]]
        y = (centres[idx] - means[k]) @ W[k].T
        inside[idx[np.einsum("ni,ni->n", y, y) <= r2]] = True
    return inside


def _wall_truth(
    plan: Any, resolution: float, wall_thickness: float
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Cell centres (N, 2) over the plan's bounds padded by the wall thickness, and which of
    them are wall (:func:`wall_mask`): the ground truth both IoUs are scored against."""
    xmin, ymin, xmax, ymax = plan.bounds
    pad = wall_thickness
    centres, _ = _lattice((xmin - pad, ymin - pad, xmax + pad, ymax + pad), resolution)
    return centres, wall_mask(plan.segments(), centres, wall_thickness)


def _iou(a: npt.NDArray[np.bool_], b: npt.NDArray[np.bool_]) -> float:
    union = int(np.count_nonzero(a | b))
    return float(np.count_nonzero(a & b) / union) if union else 1.0


def occupancy_iou(
    model: MapLike,
    plan: Any,
    p: float = 0.9,
    resolution: float = 0.05,
    wall_thickness: float = DEFAULT_WALL_THICKNESS,
) -> float:
    """IoU of the union of the map's ``p``-contour ellipses with the plan's walls.

    Both are rasterised on one grid of ``resolution`` over the plan's bounds (padded by the wall
    thickness): a cell is *map-occupied* if its centre is inside some node's ``p``-contour, and
    *wall* if its centre is within ``wall_thickness / 2`` of a wall line
    (:data:`DEFAULT_WALL_THICKNESS` = 0.2 m). ``plan`` is a :class:`hecmap.floorplan.FloorPlan`.
    """
    if not np.isfinite(resolution) or resolution <= 0:
        raise ValueError(f"resolution must be positive, got {resolution!r}")
    centres, truth = _wall_truth(plan, resolution, wall_thickness)
    return _iou(contour_mask(model, centres, p), truth)


def grid_iou(
    grid: CertaintyGrid,
    plan: Any,
    p: float = 0.5,
    wall_thickness: float = DEFAULT_WALL_THICKNESS,
) -> float:
    """IoU of a certainty grid's occupied cells (probability > ``p``) with the plan's walls.

    Both are read on a lattice of the grid's resolution over the plan's bounds (padded by the
    wall thickness), so walls the grid does not cover count as missed — the baseline for
    :func:`occupancy_iou`.
    """
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    centres, truth = _wall_truth(plan, grid.resolution, wall_thickness)
    occupied = grid.lookup(centres) > np.log(p / (1.0 - p))
    return _iou(occupied, truth)


def map_bytes(model: Any, *, retained: bool = True) -> int:
    """Bytes of the map file :func:`hecmap.io.mapfile.save_map` writes for ``model`` (a fitted
    model: the file stores its parameters and retained points too)."""
    from hecmap.io.mapfile import encode_map

    return len(encode_map(model, retained=retained))
