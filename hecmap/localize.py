"""Place recognition: where is the robot, given a scan and a map? (paper §3.4, after ELDEN)

A *scan* is a handful of range points in the robot frame. A *pose* ``(x, y, theta)`` moves them into
the world; its *score* is how well the moved points fit the map. Localization climbs that score:

1. From a guess, try the six moves ``±step_xy`` in x and y and ``±step_theta`` in theta (one
   batched evaluation).
2. Take the best move if it improves the score; otherwise halve both steps.
3. Stop at a local maximum at the smallest steps (a :class:`Climb`; defaults: 1 ft and 1°, halved
   down to 1/8 ft and 1/8°, converted to metres and radians).

The score depends on the kind of map, through a small *scorer* built once per map by
:func:`make_scorer` (build it yourself and pass it instead of the map when you localize many scans):

* an HEC map (a :class:`~hecmap.nodes.Nodes` or a fitted model): the mean per scan point
  of the log of ``(1 - outlier) * sum_k exp(-D_k² / 2) / (sqrt(2 pi) sigma_k) + outlier / 5 m``,
  ``D_k`` the Mahalanobis distance to node ``k`` (covariance widened by ``spread``) and
  ``sigma_k`` its width across. Each node scores like a likelihood field scores the distance to a
  wall, so scores do not shrink as maps grow (the global search compares maps), and the outlier
  term bounds what one stray echo can cost. Node frames are the map's own axes; a climb keeps,
  per scan point, only the few nodes that can matter near the current pose (a *focus* cache,
  rebuilt as the pose moves away), and large maps use a KD-tree over the node means elsewhere.
* a :class:`~hecmap.grid.CertaintyGrid` (the ELDEN-style baseline): the scan is turned into its
  own evidence: occupied at each point, free along each beam from the sensor to just short of the
  point; the score is the correlation of that evidence with the map's log-odds (bilinear lookup of a
  lightly smoothed grid), per scan point.
* a :class:`PointMap` (raw map points): a likelihood field, a Gaussian of the distance from each
  scan point to its nearest map point (KD-tree), with the same outlier term as the HEC score.

Every scorer also says which scan points are *explained* at a pose (HEC: inside a node's
``EXPLAINED_P`` = 90 % confidence contour; grid: on or next to an occupied cell; points: within
``2 * spread`` of a map point), and the fraction explained is the result's ``confidence``.

:func:`global_localize` answers "where am I, and in which room?": it scores a coarse lattice of
poses over each map's bounds with a subset of the scan points against a blurred raster of the
map's score (:func:`coarse_scorer`), climbs from the best few, and reports the winner and how far
ahead of the runner-up it is.

Example::

    from hecmap.localize import Climb, global_localize, localize, make_scorer
    scorer = make_scorer(model)                    # once per map
    r = localize(scorer, scan, guess=(2.5, 2.0, 0.4))
    r.pose, r.score, r.confidence, r.moves         # the climbed pose and how sure it is
    fine = localize(scorer, scan, r.pose, climb=Climb(min_step_xy=0.01))
    g = global_localize({"room": m1, "floor": m2}, scan)
    g.map, g.pose, g.margin                        # which room, where, how far ahead

Following a robot along a whole run (a window of readings at a time, predicted from odometry and
corrected by this climb) is :func:`track` (it lives in :mod:`hecmap.tracking`, re-exported here).

"""

from __future__ import annotations

import dataclasses
import inspect
import math
import time
from collections.abc import Generator, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from hecmap.nodes import MapLike, Nodes, as_nodes
from hecmap.se2 import angle_diff, robot_to_world, wrap

__all__ = [
    "EXPLAINED_P",
    "FOOT",
    "OUTLIER_RANGE",
    "Climb",
    "ClimbStep",
    "GlobalResult",
    "GridScorer",
    "HECScorer",
    "LocalizeResult",
    "PointMap",
    "PointMapScorer",
    "Scorer",
    "as_scan_points",
    "coarse_scorer",
    "explained_share",
    "global_localize",
    "iter_localize",
    "localize",
    "make_scorer",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: A scan point is explained by an HEC map when it lies inside a node's contour of this confidence.
EXPLAINED_P = 0.9

#: The paper's unit of length, in metres: its climb steps are 1 ft and 1°.
FOOT = 0.3048
_LOG_2PI = math.log(2.0 * math.pi)


# --- scans and poses -----------------------------------------------------------------------------


def as_scan_points(scan: Any, *, min_points: int = 3) -> FloatArray:
    """The scan's robot-frame points as a float64 ``(N, 2)`` array, validated.

    ``scan`` is an ``(N, 2)`` array-like or an object with a ``points`` attribute (a
    :class:`hecmap.log.Scan`). Raises ``ValueError`` naming the fault when the points are not
    ``(N, 2)``, contain NaN or infinity, or are fewer than ``min_points`` (a pose has 3 degrees of
    freedom, so fewer points cannot fix it).
    """
    raw = getattr(scan, "points", scan)
    try:
        pts = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"scan points must be numbers, got {type(raw).__name__}: {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"scan points must have shape (N, 2), got {pts.shape}")
    if pts.shape[0] < min_points:
        raise ValueError(
            f"scan has {pts.shape[0]} points; localization needs at least {min_points}"
        )
    if not np.all(np.isfinite(pts)):
        bad = int(np.count_nonzero(~np.isfinite(pts).all(axis=1)))
        raise ValueError(f"scan has {bad} point(s) with NaN or infinite coordinates")
    return pts


def _as_pose(pose: Any, name: str = "guess") -> FloatArray:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be 3 finite numbers (x, y, theta), got {pose!r}")
    p = p.copy()
    p[2] = wrap(p[2])
    return p


# --- scorers -------------------------------------------------------------------------------------


@runtime_checkable
class Scorer(Protocol):
    """What the climber needs from a map: scores of poses, and which points a pose explains."""

    kind: str
    bounds: tuple[float, float, float, float]

    def prepare(self, points: FloatArray) -> PreparedScan:
        """The scan as weighted robot-frame samples this scorer evaluates."""
        ...

    def score(self, scan: PreparedScan, poses: FloatArray) -> FloatArray:
        """Scores ``(P,)`` of ``poses (P, 3)``; higher is better."""
        ...

    def explained(self, world: FloatArray) -> BoolArray:
        """Which world points ``(M, 2)`` the map accounts for (for the confidence)."""
        ...

    def field(self, world: FloatArray) -> FloatArray:
        """Per-point score ``(M,)`` of world points (what :func:`coarse_scorer` rasterizes)."""
        ...


@dataclass(frozen=True, eq=False)
class PreparedScan:
    """A scan ready for one scorer: the points, and the weighted samples that are scored.

    ``samples (S, 2)`` are robot-frame positions and ``weights (S,)`` their weights; the score of a
    pose is ``sum(weights * field(pose · samples))``. For the HEC and point-map scorers the samples
    are the points with weight ``1/N``; the grid scorer adds free-space samples along the beams.
    """

    points: FloatArray
    samples: FloatArray
    weights: FloatArray


class _FieldScorer:
    """Shared machinery: a scalar field over the world, summed at the moved samples."""

    kind = "field"
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def prepare(self, points: FloatArray) -> PreparedScan:
        n = points.shape[0]
        return PreparedScan(points, points, np.full(n, 1.0 / n))

    def field(self, world: FloatArray) -> FloatArray:  # pragma: no cover - abstract
        """Per-sample score ``(M,)`` of world points ``(M, 2)``."""
        raise NotImplementedError

    def score(self, scan: PreparedScan, poses: FloatArray) -> FloatArray:
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        world = robot_to_world(scan.samples, poses).reshape(-1, 2)
        values = self.field(world).reshape(poses.shape[0], -1)
        return np.asarray(values @ scan.weights, dtype=np.float64)

    def explained(self, world: FloatArray) -> BoolArray:  # pragma: no cover - abstract
        raise NotImplementedError


#: Outlier density of a stray echo: uniform along a beam of this length (metres). A fixed number,
#: not the map's area, so scores of one scan in maps of different sizes compare fairly.
OUTLIER_RANGE = 5.0

#: With a soft (log-sum-exp) score, nodes whose best case near a sample falls this many nats
#: below another node's worst case are left out of the focus cache: each one left out changes
#: that sample's score by less than e^-12 (6e-6) of its value.
_SOFT_MARGIN = 12.0


def _frame_q(dx: Any, dy: Any, ux: Any, uy: Any, inv1: Any, inv2: Any) -> Any:
    """Squared distances of offsets ``(dx, dy)`` from a node in its scoring frame, broadcasting.

    The frame is the node's major axis ``u = (ux, uy)`` and the inverse standard deviations
    along it and across it (``v``, ``u`` turned by +90°): the squared Mahalanobis distance
    ``((u·d) inv1)² + ((v·d) inv2)²`` under the frame's covariance.
    """
    along = (ux * dx + uy * dy) * inv1
    across = (ux * dy - uy * dx) * inv2
    return along * along + across * across


def _frames(
    major: FloatArray, variances: FloatArray, extra_var: float
) -> tuple[FloatArray, FloatArray]:
    """Each node's scoring frame ``(K, 4)``, ``(ux, uy, inv1, inv2)`` (see :func:`_frame_q`), and
    its standard deviation across ``(K,)``, from its major axis ``(K, 2)`` and its variances
    along and across it ``(K, 2)``, both widened by ``extra_var``."""
    s_along = np.sqrt(variances[:, 0] + extra_var)
    s_across = np.sqrt(variances[:, 1] + extra_var)
    frames = np.column_stack((major[:, 0], major[:, 1], 1.0 / s_along, 1.0 / s_across))
    return frames, s_across


class HECScorer(_FieldScorer):
    """Log-likelihood of scan points under an HEC map's nodes, with an outlier floor.

    Each node scores a point like a likelihood field scores its distance to a wall,
    ``exp(-q/2) / (sqrt(2 pi) sigma_across)``, whatever the node's length or share of the data, so
    one scan's scores in maps of different rooms compare fairly (the global search relies on it).
    The frames (each node's major axis and standard deviations) are the map's own
    (:attr:`~hecmap.nodes.Nodes.eigenvectors`, :attr:`~hecmap.nodes.Nodes.eigenvalues`).

    Parameters
    ----------
    map
        A 2-D map: a :class:`~hecmap.nodes.Nodes` or a fitted model. Nodes that won no point are
        left out (unless no node did).
    spread : float
        Standard deviation (m) added to every node along both axes before scoring. Sonar nodes on a
        wall are thin (a few cm across), and a scan is never placed exactly: widening them a little
        gives the climb a basin as wide as its first step. Default 0.1 m.
    outlier : float
        Fraction of scan points assumed to be stray echoes, spread uniformly along a beam of
        ``OUTLIER_RANGE`` m. Each point's likelihood is ``(1 - outlier) · node + outlier / 5``: a
        point far from every node costs a bounded amount instead of dominating the score.
        Default 0.1.
    neighbours : int
        With more than ``dense_limit`` nodes, only the ``neighbours`` nodes whose means are nearest
        each point are evaluated (a KD-tree over the means). Default 12.
    dense_limit : int
        Up to this many nodes every node is evaluated for every point. Default 48.
    soft : bool
        Score each point by the sum over nodes (default) rather than by its best node alone (the
        Kohonen winner's view, about half the cost). Where nodes overlap, at corners and along
        sonar arcs, the sum is smoother; in the benchmark it was right more often on every log.
    """

    kind = "hec"

    def __init__(
        self,
        map: MapLike,
        *,
        spread: float = 0.1,
        outlier: float = 0.1,
        neighbours: int = 12,
        dense_limit: int = 48,
        soft: bool = True,
    ) -> None:
        nodes = as_nodes(map)
        if nodes.dim != 2 or nodes.n_nodes == 0:
            raise ValueError(
                f"localization needs a 2-D map with K > 0 nodes; this one has means "
                f"{nodes.means.shape}"
            )
        if not 0.0 < outlier < 1.0:
            raise ValueError(f"outlier must be in (0, 1), got {outlier}")
        if spread < 0:
            raise ValueError(f"spread must be >= 0, got {spread}")
        won = nodes.counts > 0
        keep = won if won.any() else np.ones(nodes.n_nodes, dtype=bool)
        self.means = nodes.means[keep]
        self.spread = float(spread)
        self.outlier = float(outlier)
        self.soft = bool(soft)
        var = nodes.eigenvalues[keep]  # (K, 2): major, minor
        major = nodes.eigenvectors[keep, :, 0]  # (K, 2)
        self._frames, s_across = _frames(major, var, self.spread**2)
        # The node's log density on its axis: a 1-D density of the distance across the node.
        self._logc = -0.5 * _LOG_2PI - np.log(s_across)
        # Unwidened frames and the contour radius, for the confidence (points explained).
        self._frames_explained, _ = _frames(major, var, 0.0)
        self._r2_explained = float(nodes.radius(EXPLAINED_P)) ** 2
        # Largest inverse deviation: the whitened length of one metre, at most.
        self._sqrt_lam = np.maximum(self._frames[:, 2], self._frames[:, 3])
        sd = nodes.sigmas[keep, 0] + self.spread
        lo = (self.means - 2 * sd[:, None]).min(axis=0)
        hi = (self.means + 2 * sd[:, None]).max(axis=0)
        self.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        mlo, mhi = self.means.min(axis=0), self.means.max(axis=0)
        #: Where the robot can be: the box of the node means (the map's walls surround it).
        self.start_bounds = (float(mlo[0]), float(mlo[1]), float(mhi[0]), float(mhi[1]))
        self._log_out = math.log(self.outlier / OUTLIER_RANGE)
        self._log_in = math.log1p(-self.outlier)
        self._w_out, self._w_in = self.outlier / OUTLIER_RANGE, 1.0 - self.outlier
        n = self.means.shape[0]
        self._tree: cKDTree | None = None
        self._k = min(int(neighbours), n)
        if n > dense_limit:
            self._tree = cKDTree(self.means)
            # For the focus cache (see _near_pairs): nodes by their widened major sd.
            sd = 1.0 / np.minimum(self._frames[:, 2], self._frames[:, 3])
            cut = float(np.quantile(sd, 0.95))
            narrow = np.flatnonzero(sd <= cut)
            self._narrow = (narrow, np.flatnonzero(sd > cut), cut, cKDTree(self.means[narrow]))

    @property
    def n_nodes(self) -> int:
        return int(self.means.shape[0])

    def _quad(
        self, world: FloatArray, frames: FloatArray
    ) -> tuple[FloatArray, npt.NDArray[np.intp] | None]:
        """Squared frame distances ``(M, K')`` to the evaluated nodes, and their indices.

        Dense (all ``K`` nodes, indices ``None``) for small maps; otherwise the ``neighbours``
        nodes with the nearest means (indices ``(M, K')``).
        """
        if self._tree is None:
            dx = world[:, 0, None] - self.means[None, :, 0]
            dy = world[:, 1, None] - self.means[None, :, 1]
            return _frame_q(dx, dy, *frames.T), None
        _, idx = self._tree.query(world, k=self._k)
        idx = np.asarray(idx).reshape(world.shape[0], -1)
        m = self.means[idx]
        dx = world[:, 0, None] - m[..., 0]
        dy = world[:, 1, None] - m[..., 1]
        f = frames[idx]
        return _frame_q(dx, dy, *(f[..., i] for i in range(4))), idx

    def field(self, world: FloatArray) -> FloatArray:
        """Log-likelihood ``(M,)`` of world points under the mixture plus the outlier floor."""
        q, idx = self._quad(world, self._frames)
        logc = self._logc[None, :] if idx is None else self._logc[idx]
        ll = logc - 0.5 * q
        if self.soft:
            # Node densities are bounded (at most 1 / (sqrt(2 pi) * min sigma)): no overflow,
            # and the outlier term keeps the logarithm finite.
            return np.log(self._w_in * np.exp(ll).sum(axis=1) + self._w_out)
        return np.logaddexp(self._log_in + ll.max(axis=1), self._log_out)

    def focus(self, scan: PreparedScan, pose: FloatArray, slack: float) -> _Focus:
        """A cache for scoring ``scan`` at poses that move no sample more than ``slack`` m.

        For each sample it keeps only the nodes that can matter anywhere within ``slack`` of the
        sample's position at ``pose``: node ``j`` is dropped when even its best case there (its
        Mahalanobis distance shrunk by ``slack`` along the node's thinnest axis) falls below another
        node's worst case or below the outlier floor (by ``_SOFT_MARGIN`` nats when ``soft``).
        Scores through the cache equal :meth:`score` (to rounding; within a few 1e-6 relative
        when ``soft``) while evaluating a few nodes per point instead of all.
        """
        world = robot_to_world(scan.samples, pose)
        n, k = world.shape[0], self.means.shape[0]
        s_w = slack * self._sqrt_lam  # slack in each node's whitened units (K,)
        floor = self._log_out - self._log_in
        margin = _SOFT_MARGIN if self.soft else 1e-9
        if self._tree is None:
            rows, cols = np.divmod(np.arange(n * k), k)
        else:
            rows, cols = self._near_pairs(world, slack, floor - margin)
        order = np.argsort(rows, kind="stable")  # each sample's pairs in one run, in order
        rows, cols = rows[order], cols[order]
        dx = world[rows, 0] - self.means[cols, 0]
        dy = world[rows, 1] - self.means[cols, 1]
        r = np.sqrt(_frame_q(dx, dy, *self._frames[cols].T))
        upper = self._logc[cols] - 0.5 * np.maximum(r - s_w[cols], 0.0) ** 2
        lower = self._logc[cols] - 0.5 * (r + s_w[cols]) ** 2
        counts = np.bincount(rows, minlength=n)
        bar = np.full(n, floor)
        if rows.size:  # each sample's best worst case, at least the floor
            seen = counts > 0
            runs = (np.cumsum(counts) - counts)[seen]
            bar[seen] = np.maximum(floor, np.maximum.reduceat(lower, runs))
        keep = upper >= bar[rows] - margin
        rows, cols = rows[keep], cols[keep]
        # A sample no node can reach scores the floor: it gets the dummy node ``k``.
        lone = np.flatnonzero(np.bincount(rows, minlength=n) == 0)
        if lone.size:
            at = np.searchsorted(rows, lone)
            rows, cols = np.insert(rows, at, lone), np.insert(cols, at, k)
        starts = np.r_[0, np.flatnonzero(rows[1:] != rows[:-1]) + 1] if n else np.zeros(0, int)
        means = np.vstack((self.means, np.zeros(2)))[cols]
        frames = np.vstack((self._frames, [1.0, 0.0, 0.0, 0.0]))[cols]
        logc = np.append(self._logc, -1e300)[cols]  # the dummy node: never the best
        reach = float(np.hypot(scan.samples[:, 0], scan.samples[:, 1]).max())
        return _Focus(self, scan, pose.copy(), slack, reach, rows, starts, means, frames, logc)

    def _near_pairs(
        self, world: FloatArray, slack: float, bar: float
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """Pairs ``(sample, node)`` of ``world (S, 2)`` and the nodes that can score above
        ``bar`` anywhere within ``slack`` m of the sample: node ``j`` scores at most
        ``logc_j - z²/2`` at ``z`` of its (widened) standard deviations, and its ``z``-contour
        reaches at most ``z * sd_major_j`` m from its mean, so a sample farther than ``slack + z *
        sd_major_j`` cannot reach it. The few widest nodes (above the 95th percentile of
        ``sd_major``) pair with every sample; the others come from a KD-tree over their means."""
        z = math.sqrt(2.0 * max(float(self._logc.max()) - bar, 0.0))
        narrow, wide, cut, tree = self._narrow
        pairs = cKDTree(world).sparse_distance_matrix(tree, slack + z * cut, output_type="ndarray")
        n = world.shape[0]
        rows = np.concatenate((pairs["i"].astype(np.intp), np.repeat(np.arange(n), wide.size)))
        cols = np.concatenate((narrow[pairs["j"]], np.tile(wide, n))).astype(np.intp)
        return rows, cols

    def explained(self, world: FloatArray) -> BoolArray:
        """Points inside at least one node's ``EXPLAINED_P`` confidence contour (unwidened)."""
        if world.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        q, _ = self._quad(world, self._frames_explained)
        return np.asarray(q.min(axis=1) <= self._r2_explained)


class _Focus:
    """Per-sample node subsets of an :class:`HECScorer`, valid near one pose (see ``focus``).

    The kept (sample, node) pairs lie flat, each sample's in one run (``starts``): a pose's
    fields cost one term per pair and a reduction per run, not the widest sample's count for
    every sample."""

    def __init__(
        self,
        scorer: HECScorer,
        scan: PreparedScan,
        pose: FloatArray,
        slack: float,
        reach: float,
        rows: npt.NDArray[np.intp],
        starts: npt.NDArray[np.intp],
        means: FloatArray,
        frames: FloatArray,
        logc: FloatArray,
    ) -> None:
        self.scorer, self.scan, self.pose, self.slack, self.reach = scorer, scan, pose, slack, reach
        self._starts = starts
        self._px, self._py = scan.samples[rows, 0].copy(), scan.samples[rows, 1].copy()
        self._mx, self._my = means[:, 0].copy(), means[:, 1].copy()
        ux, uy, inv1, inv2 = (frames[:, i] for i in range(4))
        # The whitened offsets are linear in (dx, dy); the 1/2 of the exponent is folded in.
        h = math.sqrt(0.5)
        self._coef = (h * ux * inv1, h * uy * inv1, -h * uy * inv2, h * ux * inv2)
        self._logc = logc

    def covers(self, pose: FloatArray, step_xy: float, step_theta: float) -> bool:
        """Whether every move of ``pose`` by the steps keeps each sample within the slack."""
        shift = float(np.hypot(*(pose[:2] - self.pose[:2]))) + step_xy
        turn = abs(float(angle_diff(pose[2], self.pose[2]))) + step_theta
        return shift + self.reach * turn <= self.slack

    def score(self, poses: FloatArray) -> FloatArray:
        """Scores ``(P,)`` of poses near the focus pose (equal to the scorer's ``score``)."""
        return np.asarray(self.values(poses) @ self.scan.weights, dtype=np.float64)

    def values(self, poses: FloatArray) -> FloatArray:
        """Per-sample fields ``(P, S)`` of poses near the focus pose (``score`` sums them)."""
        s = self.scorer
        poses = np.atleast_2d(poses)
        c, sn = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
        px, py = self._px, self._py
        dx = c * px - sn * py
        dx += poses[:, 0, None] - self._mx  # (P, pairs)
        dy = sn * px + c * py
        dy += poses[:, 1, None] - self._my
        # In place, three (P, pairs) buffers: this is the climb's innermost loop.
        a1, b1, a2, b2 = self._coef
        z1 = np.multiply(a1, dx)
        tmp = np.multiply(b1, dy)
        z1 += tmp
        np.multiply(a2, dx, out=dx)
        np.multiply(b2, dy, out=tmp)
        dx += tmp  # dx now holds z2
        z1 *= z1
        dx *= dx
        z1 += dx
        ll = np.subtract(self._logc, z1, out=z1)
        if s.soft:
            np.exp(ll, out=ll)
            values = np.log(s._w_in * np.add.reduceat(ll, self._starts, axis=1) + s._w_out)
        else:
            best = np.maximum.reduceat(ll, self._starts, axis=1)
            values = np.logaddexp(s._log_in + best, s._log_out)
        return np.asarray(values, dtype=np.float64)


class WrapperScorer(_FieldScorer):
    """A scorer built on another, ``base``: the base prepares the scan and counts the nodes;
    the wrapper's own per-point :meth:`field` (and ``explained``) is what :meth:`score` sums."""

    base: Any

    @property
    def n_nodes(self) -> int:
        return int(getattr(self.base, "n_nodes", 0))

    def prepare(self, points: FloatArray) -> PreparedScan:
        scan: PreparedScan = self.base.prepare(points)
        return scan


class WholeFocus:
    """The focus cache of a scorer that has none: valid at every pose, scoring through the
    scorer's own ``score`` (what a wrapper scorer hands the climb over such a base)."""

    def __init__(self, scorer: Any, scan: PreparedScan, pose: FloatArray, slack: float) -> None:
        self.scorer, self.scan, self.pose, self.slack = scorer, scan, pose, slack

    def covers(self, pose: FloatArray, step_xy: float, step_theta: float) -> bool:
        return True

    def score(self, poses: FloatArray) -> FloatArray:
        return np.asarray(self.scorer.score(self.scan, poses), dtype=np.float64)


class WrappedFocus:
    """A wrapper scorer's focus cache over its base's (``base``, with per-sample ``values``):
    valid where the base's is; a subclass's :meth:`values` turns the base's fields into the
    wrapper's, and :meth:`score` weighs them."""

    def __init__(self, scorer: Any, scan: PreparedScan, base: Any) -> None:
        self.scorer, self.scan, self.base = scorer, scan, base
        self.pose, self.slack = base.pose, base.slack

    def covers(self, pose: FloatArray, step_xy: float, step_theta: float) -> bool:
        return bool(self.base.covers(pose, step_xy, step_theta))

    def values(self, poses: FloatArray) -> FloatArray:
        raise NotImplementedError

    def score(self, poses: FloatArray) -> FloatArray:
        return np.asarray(self.values(poses) @ self.scan.weights, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PointMap:
    """A raw point map: the world points a map was built from, scored through a KD-tree.

    The third localizer of the benchmark: the same climb against all the data rather than a
    compact model of it. ``points`` is ``(M, 2)`` in metres.
    """

    points: FloatArray

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
            raise ValueError(f"PointMap points must have shape (M, 2) with M > 0, got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("PointMap points contain NaN or infinite coordinates")
        object.__setattr__(self, "points", pts)

    @property
    def nbytes(self) -> int:
        return int(self.points.nbytes)


class PointMapScorer(_FieldScorer):
    """Likelihood field of a point map: a Gaussian of each point's nearest-map-point distance.

    ``log((1 - outlier) N(d; 0, spread) + outlier / OUTLIER_RANGE)`` per point, ``d`` from a
    KD-tree; a point is explained when ``d <= 2 * spread``.
    """

    kind = "points"

    def __init__(self, points: FloatArray, *, spread: float = 0.1, outlier: float = 0.1) -> None:
        pts = PointMap(points).points
        if spread <= 0:
            raise ValueError(f"spread must be > 0 for a point map, got {spread}")
        if not 0.0 < outlier < 1.0:
            raise ValueError(f"outlier must be in (0, 1), got {outlier}")
        self.points = pts
        self.spread = float(spread)
        self.outlier = float(outlier)
        self._tree = cKDTree(pts)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        self.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        self._log_out = math.log(outlier / OUTLIER_RANGE)
        self._log_in = math.log1p(-outlier) - 0.5 * _LOG_2PI - math.log(spread)

    def field(self, world: FloatArray) -> FloatArray:
        d, _ = self._tree.query(world, k=1)
        return np.logaddexp(self._log_in - 0.5 * (d / self.spread) ** 2, self._log_out)

    def explained(self, world: FloatArray) -> BoolArray:
        if world.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        d, _ = self._tree.query(world, k=1, distance_upper_bound=2 * self.spread)
        return np.asarray(np.isfinite(d))


class GridScorer(_FieldScorer):
    """ELDEN-style matching of a scan's evidence against a certainty grid's log-odds.

    Parameters
    ----------
    log_odds : (H, W)
        The map grid (row = y, column = x).
    origin : (2,)
        World xy of the lower-left corner of cell ``[0, 0]``.
    resolution : float
        Cell size in metres.
    spread : float
        Standard deviation (m) of a Gaussian blur of the log-odds before matching (0: none). A
        blur of about two cells gives the climb a basin wider than one cell. Default 0.1 m.
    free_space : bool
        Also score the scan's free space: samples every cell along each beam from the sensor (the
        robot origin) to ``2 * resolution`` short of the point, with negative weights summing to
        ``-free_weight`` per beam (a free sample gains where the map is empty and loses where the
        beam would cross a wall). ELDEN matched whole evidence grids; this is that match sampled
        along the scan's beams. Without it only the hits are looked up. Default True.
    free_weight : float
        Total weight of one beam's free samples relative to its hit. Long beams carry dozens of
        samples: weighting each like a hit lets the free space (large, featureless) swamp the
        walls. Default 1.
    clip : float
        Log-odds are clipped to ``±clip`` so one very certain cell cannot dominate. Default 4.
    """

    kind = "grid"

    def __init__(
        self,
        log_odds: npt.ArrayLike,
        origin: npt.ArrayLike,
        resolution: float,
        *,
        spread: float = 0.1,
        free_space: bool = True,
        free_weight: float = 0.5,
        clip: float = 4.0,
    ) -> None:
        from scipy import ndimage

        grid = np.asarray(log_odds, dtype=np.float64)
        if grid.ndim != 2 or grid.size == 0:
            raise ValueError(f"grid log-odds must be a non-empty (H, W) array, got {grid.shape}")
        if not resolution > 0:
            raise ValueError(f"grid resolution must be > 0, got {resolution}")
        grid = np.clip(np.nan_to_num(grid), -clip, clip)
        self.resolution = float(resolution)
        self.origin = np.asarray(origin, dtype=np.float64).reshape(2)
        self.free_space = bool(free_space)
        self.free_weight = float(free_weight)
        self.spread = float(spread)
        sigma_cells = self.spread / self.resolution
        smooth = ndimage.gaussian_filter(grid, sigma_cells) if sigma_cells > 0 else grid
        # One cell of zero (unknown) padding so bilinear lookups never index out of range.
        self._field = np.pad(smooth, 1)
        occupied = ndimage.maximum_filter(grid > 0, size=3)
        self._occupied = np.pad(occupied, 1)
        h, w = grid.shape
        rows, cols = np.nonzero(grid > 0)
        if rows.size:
            lo = self.origin + self.resolution * np.array([cols.min(), rows.min()])
            hi = self.origin + self.resolution * np.array([cols.max() + 1, rows.max() + 1])
        else:
            lo, hi = self.origin, self.origin + self.resolution * np.array([w, h])
        self.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))

    def prepare(self, points: FloatArray) -> PreparedScan:
        n = points.shape[0]
        if not self.free_space:
            return PreparedScan(points, points, np.full(n, 1.0 / n))
        r = np.hypot(points[:, 0], points[:, 1])
        step = self.resolution
        counts = np.maximum(np.floor((r - 2 * step) / step).astype(np.int64), 0)
        total = int(counts.sum())
        owner = np.repeat(np.arange(n), counts)
        first = np.cumsum(counts) - counts
        k = np.arange(total) - np.repeat(first, counts) + 1  # 1..count along each beam
        frac = (k * step) / np.maximum(r[owner], 1e-12)
        free = points[owner] * frac[:, None]
        samples = np.vstack((points, free))
        per_free = -self.free_weight / np.maximum(counts, 1)
        weights = np.concatenate((np.ones(n), per_free[owner])) / n
        return PreparedScan(points, samples, weights)

    def _cells(self, world: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Fractional (column, row) of world points in the padded grid, at cell centres."""
        u = (world[:, 0] - self.origin[0]) / self.resolution + 0.5
        v = (world[:, 1] - self.origin[1]) / self.resolution + 0.5
        h, w = self._field.shape
        return np.clip(u, 0.0, w - 1.000001), np.clip(v, 0.0, h - 1.000001)

    def field(self, world: FloatArray) -> FloatArray:
        """Bilinear lookup of the smoothed log-odds (0, "unknown", outside the grid)."""
        u, v = self._cells(world)
        i, j = np.floor(v).astype(np.intp), np.floor(u).astype(np.intp)
        fy, fx = v - i, u - j
        g = self._field
        top = g[i + 1, j] * (1 - fx) + g[i + 1, j + 1] * fx
        bottom = g[i, j] * (1 - fx) + g[i, j + 1] * fx
        return np.asarray(bottom * (1 - fy) + top * fy)

    def explained(self, world: FloatArray) -> BoolArray:
        """Points on, or one cell from, an occupied cell (log-odds > 0)."""
        u, v = self._cells(world)
        return np.asarray(self._occupied[np.round(v).astype(np.intp), np.round(u).astype(np.intp)])


def make_scorer(map: Any, **options: Any) -> Scorer:
    """The scorer for ``map``, with everything that does not depend on the scan precomputed.

    ``map`` may be an HEC map (a :class:`~hecmap.nodes.Nodes`, a tuple of levels, or a fitted
    model), a :class:`~hecmap.grid.CertaintyGrid`, a :class:`PointMap`, or a scorer already built
    (returned unchanged). ``options`` are the keyword options of that map's scorer
    (:class:`HECScorer`, :class:`GridScorer`, :class:`PointMapScorer`); an unknown name raises
    ``ValueError`` listing the valid ones.

    A fitted model (or a loaded map, or a tuple of levels) without options gets the
    coarse-to-fine scorer over its levels of detail (:class:`~hecmap.coarse_to_fine.StagedScorer`;
    ``stages=`` gives another plan); with :class:`HECScorer` options, one scorer of level
    ``level`` (an option, default 0). One level (a ``Nodes``) gets one :class:`HECScorer`.
    """
    from hecmap.grid import CertaintyGrid

    if isinstance(map, Scorer):
        if options:
            raise ValueError("options given with an already-built scorer; build a new one")
        return map
    staged = _leveled_scorer(map, options)
    if staged is not None:
        return staged
    cls: type[_FieldScorer]
    args: tuple[Any, ...]
    if isinstance(map, PointMap):
        cls, args = PointMapScorer, (map.points,)
    elif isinstance(map, CertaintyGrid):
        cls, args = GridScorer, (map.log_odds, map.origin, map.resolution)
    else:
        try:
            nodes = as_nodes(map)
        except ValueError as exc:
            raise ValueError(
                f"cannot localize against a {type(map).__name__}: {exc}; or give a "
                "CertaintyGrid, a PointMap, or a scorer from make_scorer"
            ) from None
        cls, args = HECScorer, (nodes,)
    valid = [
        p.name
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    unknown = [name for name in options if name not in valid]
    if unknown:
        raise ValueError(
            f"unknown option {unknown[0]!r} for {cls.__name__}; valid options are: "
            f"{', '.join(valid)}"
        )
    return cls(*args, **options)


def _leveled_scorer(map: Any, options: dict[str, Any]) -> Scorer | None:
    """The scorer of an HEC map with levels (a fitted model, a loaded map, a tuple of ``Nodes``):
    coarse-to-fine without options, else one level's :class:`HECScorer`. None for other maps
    (one ``Nodes`` is one level: a plain :class:`HECScorer`)."""
    from hecmap.coarse_to_fine import staged_scorer
    from hecmap.levels import as_levels

    leveled = hasattr(type(map), "levels_") and hasattr(map, "means_")
    leveled = leveled or (isinstance(map, tuple) and bool(map) and isinstance(map[0], Nodes))
    if not leveled:
        return None
    levels = as_levels(map)
    if not options or set(options) == {"stages"}:
        return staged_scorer(levels, *([options["stages"]] if options else []))
    level = int(options.pop("level", 0))
    if not -len(levels) <= level < len(levels):
        raise ValueError(f"level {level} out of range: this map has {len(levels)} level(s)")
    return make_scorer(levels[level], **options) if options else staged_scorer([levels[level]])


# --- the climb -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Climb:
    """How the hill climb moves: its first steps, its smallest steps, and a cap on moves.

    The defaults are the paper's: 1 ft (0.3048 m) and 1°, halved together whenever no move
    improves, down to 1/8 ft and 1/8°. Raises ``ValueError`` when a step is not a positive
    number or a smallest step exceeds its first step.

    Attributes
    ----------
    step_xy, step_theta : float
        First steps, metres and radians.
    min_step_xy, min_step_theta : float
        Smallest steps; the climb ends at a local maximum at these steps.
    max_moves : int
        Safety cap on accepted moves (the climb always ends; this bounds its time).
    """

    step_xy: float = FOOT
    step_theta: float = math.radians(1.0)
    min_step_xy: float = FOOT / 8
    min_step_theta: float = math.radians(0.125)
    max_moves: int = 10_000

    def __post_init__(self) -> None:
        steps = (self.step_xy, self.step_theta, self.min_step_xy, self.min_step_theta)
        if not all(isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in steps):
            raise ValueError(f"climb steps must be > 0, got {self}")
        if self.min_step_xy > self.step_xy or self.min_step_theta > self.step_theta:
            raise ValueError(f"the smallest steps must not exceed the initial steps, got {self}")
        if isinstance(self.max_moves, bool) or not isinstance(self.max_moves, int):
            raise ValueError(f"max_moves must be an int, got {self.max_moves!r}")


@dataclass(frozen=True)
class ClimbStep:
    """One accepted move of the climb (the first one yielded is the starting guess).

    ``pose (3,)`` and its ``score``; ``step_xy`` (m) and ``step_theta`` (rad) the step sizes when
    the move was taken; ``evaluations`` the number of poses scored so far.
    """

    pose: FloatArray
    score: float
    step_xy: float
    step_theta: float
    evaluations: int


@dataclass(frozen=True, eq=False)
class LocalizeResult:
    """The outcome of one climb.

    Attributes
    ----------
    pose : (3,)
        The final pose ``(x, y, theta)``, theta in ``[-pi, pi)``.
    score : float
        Its score (scorer-dependent units: mean log-likelihood per point for HEC and point maps,
        evidence correlation per point for grids).
    moves : int
        Accepted moves.
    evaluations : int
        Poses scored.
    seconds : float
        Wall time of the climb (excluding building the scorer when one was passed in).
    confidence : float
        Fraction of the scan's points the map explains at the final pose (see module docs).
    path : (moves + 1, 3)
        The starting guess and every accepted pose.
    converged : bool
        False when the climb stopped at ``max_moves`` before reaching a local maximum.
    kind : str
        The scorer's kind: ``"hec"``, ``"grid"`` or ``"points"``.
    """

    pose: FloatArray
    score: float
    moves: int
    evaluations: int
    seconds: float
    confidence: float
    path: FloatArray
    converged: bool = True
    kind: str = ""

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values."""
        return {
            "pose": [float(v) for v in self.pose],
            "score": float(self.score),
            "moves": self.moves,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "confidence": self.confidence,
            "converged": self.converged,
            "kind": self.kind,
        }


_MOVES = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64
)


def _climb(
    scorer: Scorer,
    scan: PreparedScan,
    guess: FloatArray,
    climb: Climb,
    slack: float = 6.0,
) -> Generator[ClimbStep, None, int]:
    """The climb itself: yields the guess, then each accepted move; returns all evaluations.

    ``slack`` sizes the focus cache: it covers ``slack / 2`` times the farthest a move can push a
    scan point, and is rebuilt when the pose leaves it or the steps have shrunk by ``slack``.
    """
    pose = guess.copy()
    make_focus = getattr(scorer, "focus", None)
    focus: _Focus | None = None

    def evaluate(poses: FloatArray, sx: float, st: float) -> FloatArray:
        nonlocal focus
        if make_focus is None:
            return scorer.score(scan, poses)
        need = sx + st * focus_reach  # how far one move can push a sample
        if focus is None or not focus.covers(pose, sx, st) or focus.slack > slack * need:
            focus = make_focus(scan, pose, 0.5 * slack * need)
        return focus.score(poses)

    focus_reach = float(np.hypot(scan.samples[:, 0], scan.samples[:, 1]).max())
    best = float(scorer.score(scan, pose[None])[0])
    evaluations = 1
    sx, st = float(climb.step_xy), float(climb.step_theta)
    min_xy, min_theta = float(climb.min_step_xy), float(climb.min_step_theta)
    yield ClimbStep(pose.copy(), best, sx, st, evaluations)
    moves = 0
    # A move must beat the current score by more than rounding so the climb cannot cycle.
    tol = 1e-12
    while moves < climb.max_moves:
        cands = pose[None, :] + _MOVES * np.array([sx, sx, st])
        scores = evaluate(cands, sx, st)
        evaluations += cands.shape[0]
        i = int(np.argmax(scores))
        if scores[i] > best + tol * max(1.0, abs(best)):
            pose = cands[i]
            pose[2] = wrap(pose[2])
            best = float(scores[i])
            moves += 1
            yield ClimbStep(pose.copy(), best, sx, st, evaluations)
            continue
        # Stop when the smallest steps have been tried (allowing for float halving error).
        if sx <= min_xy * (1 + 1e-9) and st <= min_theta * (1 + 1e-9):
            return evaluations
        sx, st = max(sx / 2, min_xy), max(st / 2, min_theta)
    return evaluations


def iter_localize(
    map: Any, scan: Any, guess: npt.ArrayLike, *, climb: Climb = Climb()
) -> Iterator[ClimbStep]:
    """Hill-climb the pose of ``scan`` in ``map`` from ``guess``, yielding each accepted move.

    The first step yielded is the guess itself; every later one is an accepted move, so the scores
    never decrease. Arguments as :func:`localize`; a generator for the inspector to animate.
    """
    scorer = make_scorer(map)
    yield from _staged_climb(scorer, as_scan_points(scan), _as_pose(guess), climb)


def _staged_climb(
    scorer: Any, pts: FloatArray, guess: FloatArray, climb: Climb
) -> Generator[ClimbStep, None, tuple[int, bool]]:
    """One climb per stage of a coarse-to-fine scorer (or one climb), each from where the last
    ended: yields the guess and every accepted move; returns ``(evaluations, capped)``, capped
    when a stage stopped at ``max_moves``."""
    pose, evaluations, capped = guess, 0, False
    for i, (stage_scorer, stage_climb) in enumerate(_stages(scorer, climb)):
        run = _climb(stage_scorer, stage_scorer.prepare(pts), pose, stage_climb)
        n = 0
        while True:
            try:
                step = next(run)
            except StopIteration as stop:
                evaluations += int(stop.value)
                break
            n += 1
            if i and n == 1:
                continue  # a later stage starts where the previous one ended
            pose = step.pose
            yield ClimbStep(step.pose, step.score, step.step_xy, step.step_theta,
                            evaluations + step.evaluations)  # fmt: skip
        capped = capped or n - 1 >= climb.max_moves
    return evaluations, capped


def _first_stage(scorer: Any) -> Any:
    """The scorer a coarse-to-fine plan starts with (the scorer itself for any other)."""
    return _stages(scorer, Climb())[0][0]


def _stages(scorer: Any, climb: Climb) -> list[tuple[Any, Climb]]:
    """The climbs to run: one per coarse-to-fine stage, its first steps the stage's (capped by
    ``climb``'s) and the rest ``climb``'s; or the scorer itself with ``climb``."""
    from hecmap.coarse_to_fine import StagedScorer

    if not isinstance(scorer, StagedScorer):
        return [(scorer, climb)]
    out = []
    for sc, st in scorer.stages:
        sx = max(min(st.step_xy, climb.step_xy), climb.min_step_xy)
        sth = max(min(st.step_theta, climb.step_theta), climb.min_step_theta)
        out.append((sc, dataclasses.replace(climb, step_xy=sx, step_theta=sth)))
    return out


def explained_share(scorer: Scorer, points: FloatArray, pose: FloatArray) -> float:
    """The share of robot-frame ``points`` the scorer's map explains at ``pose`` (a match's
    confidence); 0 for no points."""
    if points.shape[0] == 0:
        return 0.0
    return float(np.mean(scorer.explained(robot_to_world(points, pose))))


def localize(
    map: Any, scan: Any, guess: npt.ArrayLike, *, climb: Climb = Climb()
) -> LocalizeResult:
    """The pose of ``scan`` in ``map`` by hill climbing from ``guess`` (paper §3.4).

    Parameters
    ----------
    map
        An HEC map (a fitted model or loaded map: climbed coarse-to-fine over its levels of
        detail, :mod:`hecmap.coarse_to_fine`; or one level, a :class:`~hecmap.nodes.Nodes`,
        climbed once), a
        ``CertaintyGrid``, a :class:`PointMap`, or a scorer from :func:`make_scorer` (build once,
        localize many scans; scorer options go there).
    scan
        Robot-frame points ``(N, 2)`` or a ``Scan`` (its ``points``).
    guess : (3,)
        Starting pose ``(x, y, theta)`` in metres and radians.
    climb
        The climb's steps and move cap (:class:`Climb`; default: the paper's 1 ft and 1°,
        halved down to 1/8 ft and 1/8°).
    """
    t0 = time.perf_counter()
    scorer = make_scorer(map)
    pts = as_scan_points(scan)
    steps: list[ClimbStep] = []
    run = _staged_climb(scorer, pts, _as_pose(guess), climb)
    while True:
        try:
            steps.append(next(run))
        except StopIteration as stop:
            evaluations, capped = stop.value
            break
    last = steps[-1]
    confidence = explained_share(scorer, pts, last.pose)
    seconds = time.perf_counter() - t0
    return LocalizeResult(
        pose=last.pose,
        score=last.score,
        moves=len(steps) - 1,
        evaluations=evaluations,
        seconds=seconds,
        confidence=confidence,
        path=np.array([s.pose for s in steps]),
        converged=not capped,
        kind=scorer.kind,
    )


# --- global self-localization ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GlobalResult:
    """The outcome of a global search over one or several maps.

    Attributes
    ----------
    map : str
        Name of the winning map (``""`` when a single map was given without a name).
    result : LocalizeResult
        The winning climb (``pose``, ``score``, ``confidence`` are shortcuts to it).
    margin : float
        Winner's score minus the runner-up's (``inf`` when there is no runner-up). The runner-up is
        the best climb in another map, or in the same map ending more than ``distinct_xy`` /
        ``distinct_theta`` away from the winner (a genuinely different answer, not the same peak
        reached twice).
    runner_up_map, runner_up_pose, runner_up_score
        That runner-up (``""`` / NaN when there is none).
    runner_up_other_map : bool
        Whether the runner-up is in a different map (a different room) than the winner.
    candidates : int
        Starting poses scored coarsely, over all maps.
    climbs : int
        Climbs run.
    seconds : float
        Wall time, including building the scorers.
    per_map : dict[str, float]
        The best score reached in each map.
    """

    map: str
    result: LocalizeResult
    margin: float
    runner_up_map: str
    runner_up_pose: FloatArray
    runner_up_score: float
    runner_up_other_map: bool
    candidates: int
    climbs: int
    seconds: float
    per_map: dict[str, float] = field(default_factory=dict)

    @property
    def pose(self) -> FloatArray:
        return self.result.pose

    @property
    def score(self) -> float:
        return self.result.score

    @property
    def confidence(self) -> float:
        return self.result.confidence

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values."""
        climb = self.result.to_dict()
        climb["climb_seconds"] = climb.pop("seconds")
        return {
            "map": self.map,
            **climb,
            "margin": self.margin,
            "runner_up_map": self.runner_up_map,
            "runner_up_pose": [float(v) for v in self.runner_up_pose],
            "runner_up_score": self.runner_up_score,
            "runner_up_other_map": self.runner_up_other_map,
            "candidates": self.candidates,
            "climbs": self.climbs,
            "seconds": self.seconds,
            "per_map": dict(self.per_map),
        }


def _start_poses(
    bounds: tuple[float, float, float, float], grid_step: float, headings: int
) -> FloatArray:
    """A lattice of poses over ``bounds``: positions every ``grid_step`` m, ``headings`` angles."""
    xmin, ymin, xmax, ymax = bounds
    nx = max(1, math.floor((xmax - xmin) / grid_step) + 1)
    ny = max(1, math.floor((ymax - ymin) / grid_step) + 1)
    # Centre the lattice in the bounds.
    xs = xmin + (xmax - xmin - (nx - 1) * grid_step) / 2 + grid_step * np.arange(nx)
    ys = ymin + (ymax - ymin - (ny - 1) * grid_step) / 2 + grid_step * np.arange(ny)
    ts = -np.pi + (2 * np.pi / headings) * np.arange(headings)
    gx, gy, gt = np.meshgrid(xs, ys, ts, indexing="ij")
    return np.column_stack((gx.ravel(), gy.ravel(), gt.ravel()))


def _region_poses(
    around: FloatArray, radius_xy: float, radius_theta: float, grid_step: float, headings: int
) -> FloatArray:
    """A lattice of poses near ``around (3,)``: positions every ``grid_step`` m within
    ``radius_xy`` of it (a disc), ``headings`` angles evenly over ``±radius_theta`` of its
    heading (its own heading among them when ``headings`` is odd; just its own when
    ``radius_theta`` is 0)."""
    n = max(0, math.floor(radius_xy / grid_step))
    g = grid_step * np.arange(-n, n + 1)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    disc = gx**2 + gy**2 <= radius_xy**2 + 1e-12
    offsets = np.column_stack((gx[disc], gy[disc]))
    one = headings <= 1 or radius_theta <= 0
    turns = np.zeros(1) if one else np.linspace(-radius_theta, radius_theta, headings)
    xy = np.repeat(offsets + around[:2], turns.size, axis=0)
    theta = wrap(around[2] + np.tile(turns, offsets.shape[0]))
    return np.column_stack((xy, theta))


def coarse_scorer(scorer: Scorer, *, resolution: float = 0.1, blur: float = 0.2) -> GridScorer:
    """A cheap, smooth stand-in for ``scorer`` to rank many starting poses at once.

    The scorer's per-point field is sampled once on a grid of ``resolution`` m over its bounds
    (plus 1 m), shifted so that its floor is 0 (the value outside), blurred by ``blur`` m, and
    looked up bilinearly at the scan's points. Cached on the scorer (scorers are immutable).
    """
    from scipy import ndimage

    cache: dict[tuple[float, float], GridScorer] = scorer.__dict__.setdefault("_coarse", {})
    key = (float(resolution), float(blur))
    if key in cache:
        return cache[key]
    field_fn = getattr(scorer, "field", None)
    if field_fn is None:
        raise ValueError(f"{type(scorer).__name__} has no per-point field to coarsen")
    xmin, ymin, xmax, ymax = scorer.bounds
    origin = np.array([xmin - 1.0, ymin - 1.0])
    w = max(1, math.ceil((xmax - xmin + 2.0) / resolution))
    h = max(1, math.ceil((ymax - ymin + 2.0) / resolution))
    cx = origin[0] + resolution * (np.arange(w) + 0.5)
    cy = origin[1] + resolution * (np.arange(h) + 0.5)
    gx, gy = np.meshgrid(cx, cy)
    values = field_fn(np.column_stack((gx.ravel(), gy.ravel()))).reshape(h, w)
    values = values - values.min()
    if blur > 0:
        values = ndimage.gaussian_filter(values, blur / resolution)
    grid = GridScorer(values, origin, resolution, spread=0.0, free_space=False, clip=math.inf)
    cache[key] = grid
    return grid


def _nearest_scores(grid: GridScorer, points: FloatArray, poses: FloatArray) -> FloatArray:
    """Sums ``(P,)`` of a grid's field at ``points`` moved by each pose, nearest cell lookup.

    The ranking pass of the global search: many thousand poses, a blurred raster, so the nearest
    cell is as good as bilinear interpolation at a third of the cost. Chunked over poses.
    """
    g = grid._field
    h, w = g.shape
    flat = g.ravel()
    out = np.empty(poses.shape[0])
    chunk = max(1, 262_144 // max(1, points.shape[0]))
    for lo in range(0, poses.shape[0], chunk):
        world = robot_to_world(points, poses[lo : lo + chunk])
        u = np.floor((world[..., 0] - grid.origin[0]) / grid.resolution).astype(np.intp) + 1
        v = np.floor((world[..., 1] - grid.origin[1]) / grid.resolution).astype(np.intp) + 1
        np.clip(u, 0, w - 1, out=u)
        np.clip(v, 0, h - 1, out=v)
        out[lo : lo + chunk] = flat[v * w + u].sum(axis=1)
    return out


def global_localize(
    maps: Mapping[str, Any] | Any,
    scan: Any,
    *,
    grid_step: float = 0.5,
    headings: int = 16,
    climbs: int = 6,
    coarse_points: int = 96,
    coarse_resolution: float = 0.2,
    coarse_blur: float = 0.2,
    distinct_xy: float = 0.5,
    distinct_theta: float = math.radians(15.0),
    seed: int = 0,
    climb: Climb = Climb(),
    finish: int = 3,
    around: npt.ArrayLike | None = None,
    radius: tuple[float, float] = (2.0, math.radians(30.0)),
) -> GlobalResult:
    """Where is the robot, and in which map? Climbs from a coarse lattice of poses over each map.

    For each map: the lattice (positions every ``grid_step`` m over the map's bounds, ``headings``
    evenly spaced headings) is scored in one batch with at most ``coarse_points`` of the scan's
    points against the map's :func:`coarse_scorer` (its field sampled every
    ``coarse_resolution`` m and blurred by ``coarse_blur`` m, so a start a few decimetres and
    degrees from the truth still scores well); the ``climbs`` best starts, at least ``grid_step``
    apart, are climbed with all the points against the map itself (:func:`localize` with
    ``climb``). The best climb over all maps wins. With a coarse-to-fine map (an HEC map's
    default) every start climbs the plan's first, wide stage, and the ``finish`` best over all
    maps then climb every stage (their final scores decide the winner and the runner-up).

    ``maps`` is one map (or scorer) or a mapping ``name -> map``; for scorer options pass scorers
    from :func:`make_scorer`. Maps of different kinds give scores in different units; compare
    maps of one kind.

    With ``around`` (a pose ``(3,)``), the search is a *local* one: the lattice covers only the
    disc of ``radius[0]`` m about it and headings within ``radius[1]`` rad of its heading
    (``headings`` of them, evenly spread), the re-localization of a tracker that knows roughly
    where it is.
    """
    t0 = time.perf_counter()
    named: dict[str, Any] = dict(maps) if isinstance(maps, Mapping) else {"": maps}
    if not named:
        raise ValueError("global_localize needs at least one map")
    if not grid_step > 0 or headings < 1 or climbs < 1 or coarse_points < 3:
        raise ValueError("grid_step > 0, headings >= 1, climbs >= 1, coarse_points >= 3 needed")
    pts = as_scan_points(scan)
    near = None if around is None else _as_pose(around, "around")
    if near is not None and not (radius[0] >= 0 and radius[1] >= 0):
        raise ValueError(f"radius must be two numbers >= 0 (m, rad), got {radius!r}")
    rng = np.random.default_rng(seed)
    sub = (
        pts
        if pts.shape[0] <= coarse_points
        else pts[rng.choice(pts.shape[0], coarse_points, replace=False)]
    )
    results: list[tuple[str, LocalizeResult]] = []
    finishers: dict[str, Any] = {}
    n_candidates = 0
    for name, m in named.items():
        scorer = make_scorer(m)
        if near is None:
            bounds = getattr(scorer, "start_bounds", scorer.bounds)
            starts = _start_poses(bounds, grid_step, headings)
        else:
            starts = _region_poses(near, float(radius[0]), float(radius[1]), grid_step, headings)
        n_candidates += starts.shape[0]
        rough = coarse_scorer(scorer, resolution=coarse_resolution, blur=coarse_blur)
        coarse = _nearest_scores(rough, sub, starts)
        order = np.argsort(-coarse, kind="stable")
        chosen: list[FloatArray] = []
        for i in order:
            p = starts[i]
            if all(np.hypot(*(p[:2] - q[:2])) >= grid_step * 0.99 for q in chosen):
                chosen.append(p)
            if len(chosen) >= climbs:
                break
        first = _first_stage(scorer)
        for p in chosen:
            # coarse-to-fine maps: every start climbs the first (wide) stage only ...
            results.append((name, localize(first, pts, p, climb=climb)))
        finishers[name] = scorer
    results.sort(key=lambda nr: -nr[1].score)
    # ... and the best few finish the climb (scores of different stages do not compare)
    staged = {n for n, sc in finishers.items() if _first_stage(sc) is not sc}
    if staged:
        top = [(n, r) for n, r in results if n in staged][:finish]
        done = [(n, localize(finishers[n], pts, r.pose, climb=climb)) for n, r in top]
        done.sort(key=lambda nr: -nr[1].score)
        results = done + [nr for nr in results if nr[0] not in staged]
    best_name, best = results[0]
    runner: tuple[str, LocalizeResult] | None = None
    for name, r in results[1:]:
        far = np.hypot(*(r.pose[:2] - best.pose[:2])) > distinct_xy
        turned = abs(float(angle_diff(r.pose[2], best.pose[2]))) > distinct_theta
        if name != best_name or far or turned:
            runner = (name, r)
            break
    per_map: dict[str, float] = {}
    for name, r in results:
        per_map[name] = max(per_map.get(name, -math.inf), r.score)
    seconds = time.perf_counter() - t0
    if runner is None:
        return GlobalResult(
            best_name,
            best,
            math.inf,
            "",
            np.full(3, np.nan),
            math.nan,
            False,
            n_candidates,
            len(results),
            seconds,
            per_map,
        )
    return GlobalResult(
        map=best_name,
        result=best,
        margin=best.score - runner[1].score,
        runner_up_map=runner[0],
        runner_up_pose=runner[1].pose,
        runner_up_score=runner[1].score,
        runner_up_other_map=runner[0] != best_name,
        candidates=n_candidates,
        climbs=len(results),
        seconds=seconds,
        per_map=per_map,
    )


def __getattr__(name: str) -> Any:
    """``track``, ``iter_track`` and ``Tracker`` live in :mod:`hecmap.tracking` (which imports
    this module): they are looked up there on first use, so either module can be imported
    first."""
    if name in ("track", "iter_track", "Tracker"):
        from hecmap import tracking

        return getattr(tracking, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
