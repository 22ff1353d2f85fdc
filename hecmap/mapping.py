"""Mapping while tracking: the tracker's own returns, scored beside the map it follows.

A map built from one run covers only the places that run saw. A robot that leaves it has nothing
to match its windows against, and a climb there is pulled onto whatever mapped wall a shifted
pose happens to line up (a false match). The paper's answer is *updating*: what the robot sees
where its map is silent becomes map. Here that map is a point map of the returns the tracker
placed itself (:class:`LearnedPoints`): every window's returns that the map does not explain, at
the pose the tracker chose, thinned to one per ``cell`` so a robot standing still adds nothing.
The next windows are scored against both (:func:`with_points`): each scan point by whichever of
the two explains it better (the larger of the two log-likelihood fields, each a 1-D density of
the distance across a surface plus the same outlier floor, so the two are on one scale), and a
point counts as explained when either explains it. Out of the map this is scan-to-map odometry
(the window matched against what the last windows saw, from nearby viewpoints); back in the map
the map's own nodes take over again.

HEC maps (one level or coarse-to-fine: every stage gets the learned points, widened like the
stage's nodes) and point maps (the learned points simply join the map's points) take learned
points; a certainty grid scores free space along each beam, which a point map cannot answer,
so it raises ``ValueError``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from hecmap.localize import (
    GridScorer,
    HECScorer,
    PointMapScorer,
    PreparedScan,
    WholeFocus,
    WrappedFocus,
    WrapperScorer,
    robot_to_world,
)

__all__ = [
    "KNOWN_REACH",
    "LEARNED_SPREAD",
    "KnownSpace",
    "LearnedPoints",
    "UnionScorer",
    "surface_samples",
    "with_points",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: A point within this distance (m) of a surface the map models lies in *known* space: there the
#: map had a chance to explain it (see :class:`KnownSpace`). Wider reaches count the unmapped
#: rooms beside mapped ones as known (their shared walls are a metre away from most returns).
KNOWN_REACH = 0.3

#: The learned points' spread (m): at least this, or the stage's node widening when wider. Sonar
#: returns of one wall seen from two nearby poses land a few centimetres apart (the beam cone).
LEARNED_SPREAD = 0.1


class LearnedPoints:
    """The returns a tracker placed where its map did not explain them, thinned to one per
    ``cell`` (m) square: the first return that lands in a cell keeps it.

    ``points`` is ``(M, 2)`` in the world, in the order they were learned; :meth:`add` takes a
    window's world points and returns how many were new.
    """

    #: Cell indices are clipped to +-2**30 so that one int64 codes both (5 cm cells: 5e7 m).
    _OFF = 2**30

    def __init__(self, cell: float = 0.05) -> None:
        if not cell > 0:
            raise ValueError(f"cell must be > 0 m, got {cell!r}")
        self.cell = float(cell)
        self._codes = np.zeros(0, dtype=np.int64)  # the learned cells, sorted
        self._parts: list[FloatArray] = []
        self._points: FloatArray = np.zeros((0, 2))

    def __len__(self) -> int:
        return int(self.points.shape[0])

    @property
    def points(self) -> FloatArray:
        if self._parts:
            self._points = np.vstack([self._points, *self._parts])
            self._parts = []
        return self._points

    def add(self, world: npt.ArrayLike) -> int:
        """Learn the points of ``world (N, 2)`` whose cell holds none yet; how many were new."""
        pts = np.asarray(world, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if pts.shape[0] == 0:
            return 0
        cells = np.clip(np.floor(pts / self.cell), -self._OFF, self._OFF - 1).astype(np.int64)
        codes = (cells[:, 0] + self._OFF) * (2 * self._OFF) + (cells[:, 1] + self._OFF)
        _, first = np.unique(codes, return_index=True)
        idx = np.sort(first[~np.isin(codes[first], self._codes)])
        if idx.size == 0:
            return 0
        self._codes = np.union1d(self._codes, codes[idx])
        self._parts.append(pts[idx])
        return int(idx.size)


class UnionScorer(WrapperScorer):
    """A scorer of ``base`` (a :class:`~hecmap.localize.HECScorer` or any scorer that scores
    the scan's points alone) together with a point map of ``points``: each sample's field is the
    larger of the two, a point is explained when either explains it."""

    def __init__(self, base: Any, points: FloatArray, *, spread: float = LEARNED_SPREAD) -> None:
        self.base = base
        self.extra = PointMapScorer(points, spread=spread)
        self.kind = base.kind
        b, e = base.bounds, self.extra.bounds
        self.bounds = (min(b[0], e[0]), min(b[1], e[1]), max(b[2], e[2]), max(b[3], e[3]))
        s = getattr(base, "start_bounds", base.bounds)
        self.start_bounds = (min(s[0], e[0]), min(s[1], e[1]), max(s[2], e[2]), max(s[3], e[3]))

    def field(self, world: FloatArray) -> FloatArray:
        return np.maximum(self.base.field(world), self.extra.field(world))

    def explained(self, world: FloatArray) -> BoolArray:
        if world.shape[0] == 0:
            return np.zeros(0, dtype=bool)
        return np.asarray(self.base.explained(world) | self.extra.explained(world))

    def focus(self, scan: PreparedScan, pose: FloatArray, slack: float) -> Any:
        """The base scorer's focus cache (when it has one) with the learned points beside it."""
        make = getattr(self.base, "focus", None)
        if make is None:
            return WholeFocus(self, scan, pose, slack)
        return _UnionFocus(self, scan, make(scan, pose, slack))


class _UnionFocus(WrappedFocus):
    """The base's focus for the nodes, the KD-tree for the learned points."""

    def values(self, poses: FloatArray) -> FloatArray:
        """Per-sample fields ``(P, S)``: the larger of the nodes' and the learned points'."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        node = self.base.values(poses)  # (P, S)
        world = robot_to_world(self.scan.samples, poses).reshape(-1, 2)
        learned = self.scorer.extra.field(world).reshape(node.shape)
        return np.asarray(np.maximum(node, learned), dtype=np.float64)


def with_points(scorer: Any, points: npt.ArrayLike) -> Any:
    """``scorer`` (from :func:`~hecmap.localize.make_scorer`) with the learned ``points (M, 2)``
    scored beside it; ``scorer`` itself when there are none. A coarse-to-fine scorer gets them in
    every stage (spread: the stage's, at least :data:`LEARNED_SPREAD`); a point map's scorer
    becomes one over both sets of points. Raises ``ValueError`` for a certainty grid."""
    from hecmap.coarse_to_fine import StagedScorer

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return scorer
    if isinstance(scorer, StagedScorer):
        return StagedScorer(
            [
                (UnionScorer(sc, pts, spread=max(LEARNED_SPREAD, float(st.spread))), st)
                for sc, st in scorer.stages
            ]
        )
    if isinstance(scorer, PointMapScorer):
        return PointMapScorer(
            np.vstack((scorer.points, pts)), spread=scorer.spread, outlier=scorer.outlier
        )
    if isinstance(scorer, HECScorer):
        return UnionScorer(scorer, pts, spread=max(LEARNED_SPREAD, scorer.spread))
    raise ValueError(
        f"learned points need an HEC map or a point map to score beside; a "
        f"{type(scorer).__name__} scores free space along the beams (learn=False for it)"
    )


def surface_samples(scorer: Any) -> FloatArray:
    """Points ``(M, 2)`` on the surfaces a scorer's map models: each HEC node's mean and the
    points 1 and 2 standard deviations along its major axis (the finest stage of a
    coarse-to-fine scorer), a point map's points, a certainty grid's occupied cell centres, both
    parts of a :class:`UnionScorer`."""
    from hecmap.coarse_to_fine import StagedScorer

    if isinstance(scorer, StagedScorer):
        return surface_samples(scorer.stages[-1][0])
    if isinstance(scorer, UnionScorer):
        return np.vstack((surface_samples(scorer.base), scorer.extra.points))
    if isinstance(scorer, PointMapScorer):
        return np.asarray(scorer.points, dtype=np.float64)
    if isinstance(scorer, HECScorer):
        u = scorer._frames_explained[:, :2] / scorer._frames_explained[:, 2:3]  # sd along, (K, 2)
        t = np.array([-2.0, -1.0, 0.0, 1.0, 2.0])
        return (scorer.means[:, None, :] + t[None, :, None] * u[:, None, :]).reshape(-1, 2)
    if isinstance(scorer, GridScorer):
        rows, cols = np.nonzero(scorer._occupied[1:-1, 1:-1])
        centre = scorer.origin + scorer.resolution * (np.column_stack((cols, rows)) + 0.5)
        return np.asarray(centre, dtype=np.float64).reshape(-1, 2)
    raise ValueError(f"no surfaces known for a {type(scorer).__name__}")


class KnownSpace:
    """Where a map had a chance to explain a return: within ``reach`` m of a surface it models
    (:func:`surface_samples`), plus any ``points`` added later (the tracker's learned ones).

    A window whose returns, at the predicted pose, mostly fall outside known space is not one the
    map can contradict: its low confidence says the map is silent there, not that the robot is
    lost (see :mod:`hecmap.tracking`, the gate).
    """

    def __init__(self, scorer: Any, reach: float = KNOWN_REACH) -> None:
        if not reach > 0:
            raise ValueError(f"reach must be > 0 m, got {reach!r}")
        self.reach = float(reach)
        samples = surface_samples(scorer)
        self._tree = cKDTree(samples) if samples.shape[0] else None
        self._extra: cKDTree | None = None

    def add(self, points: npt.ArrayLike) -> None:
        """Known from now on: within ``reach`` of ``points (M, 2)`` too (replaces the last
        added set: pass all of them)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self._extra = cKDTree(pts) if pts.shape[0] else None

    def known(self, world: npt.ArrayLike) -> BoolArray:
        """Which of the world points ``(N, 2)`` lie in known space."""
        pts = np.asarray(world, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(pts.shape[0], dtype=bool)
        for tree in (self._tree, self._extra):
            if tree is not None and pts.shape[0]:
                d, _ = tree.query(pts, k=1, distance_upper_bound=self.reach)
                out |= np.isfinite(d)
        return out

    def share(self, world: npt.ArrayLike) -> float:
        """The share of ``world`` points in known space (0 for none)."""
        k = self.known(world)
        return float(k.mean()) if k.size else 0.0
