"""Change detection: what a tracked run sees that its map does not, and what it no longer sees.

A tracker (:mod:`hecmap.tracking`) places each window of readings in the map; this module judges
the placed points against the map's nodes, window after window, and keeps the evidence.

*Added* (something new in the world). A point is *novel* when it lies outside every node's
calibrated contour at a high confidence (:data:`NOVELTY_P` = 0.99; the whitened distance of
:meth:`hecmap.nodes.Nodes.radius`): even a node's far tail would not produce it. One novel point
is nothing (a sonar echo off a corner, a residual pose error); novelty that comes back *at the
same place* in several windows is a change. The evidence is binned on a fixed lattice of
``cell`` metres: a cell is a candidate when novel points are at least ``min_share`` of all the
tracked points that fell in it (a wall the map explains, seen with some stray echoes beside it,
stays unchanged); 8-connected candidate cells form a cluster, and a cluster whose novel points
came from at least ``persist`` distinct windows and number at least ``min_points`` is reported as
an ``"added"`` :class:`Change` (centre, extent, the windows that saw it).

*Removed* (something gone). A return at range ``r`` says the beam found nothing nearer: the
segment from the sensor to ``margin`` metres short of the point crossed free space. A node whose
*core* (its calibrated contour at :data:`~hecmap.confidence.CORE_P` = 0.5) such segments cross
again and again,
while it explains hardly any of the points (``hits``: points inside its 0.9 contour, the
:data:`~hecmap.localize.EXPLAINED_P` of localization), has lost its support: at least
``min_passes`` crossings, from at least ``persist`` windows, and ``hits <= hit_share * passes``.
Such nodes, grouped where their 2-sigma boxes touch, are reported as a ``"removed"`` change
naming them (indices into the map's nodes).

Rays and nodes are tested in one batch per window (numpy, rays x nodes, chunked); the cell
evidence is a sparse table of the cells the run touched. Nothing here knows about poses: the
caller gives world points and the sensor positions they were measured from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap.confidence import CORE_P, EXTENT_P
from hecmap.nodes import Nodes

__all__ = [
    "CELL",
    "CORE_P",
    "NOVELTY_P",
    "Change",
    "ChangeDetector",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: A point outside every node's contour at this confidence is novel (the map cannot explain it).
NOVELTY_P = EXTENT_P
#: Side of the evidence lattice (m): about a sonar return's placement error after tracking.
CELL = 0.25

# Rays x nodes per batch in the removal test (three float64 arrays of this many pairs x 2).
_CHUNK = 400_000


@dataclass(frozen=True, eq=False)
class Change:
    """One detected change of the world.

    Attributes
    ----------
    kind : str
        ``"added"`` (novel points persisting at one place) or ``"removed"`` (nodes the beams see
        through).
    center : (2,)
        Where (m): the mean of the cluster's novel points, or of the removed nodes' means.
    size : (2,)
        Extent in x and y (m): of the novel points, or of the removed nodes' 2-sigma boxes.
    windows : tuple of int
        The windows that saw it (novel points there, or beams through the nodes).
    n_points : int
        Novel points in the cluster (``"added"``), beams through the nodes (``"removed"``).
    nodes : tuple of int
        The removed nodes (indices into the map's nodes); empty for ``"added"``.
    """

    kind: str
    center: FloatArray
    size: FloatArray
    windows: tuple[int, ...]
    n_points: int
    nodes: tuple[int, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values."""
        return {
            "kind": self.kind,
            "center": [float(v) for v in self.center],
            "size": [float(v) for v in self.size],
            "windows": list(self.windows),
            "n_points": int(self.n_points),
            "nodes": list(self.nodes),
        }


class _Cells:
    """Per-cell counts on a fixed lattice of ``cell`` metres, kept sparse.

    A cell is named by its integer lattice coordinates ``floor(xy / cell)`` (clipped to
    ``±2**30``), packed into one int64 code; the codes of the cells seen so far are kept sorted,
    with their counts beside them, so memory follows the cells the run touched, not the extent
    of its bounding box (a stray point a kilometre away costs one cell).
    """

    _OFF = 2**30

    def __init__(self, cell: float) -> None:
        self.cell = float(cell)
        self.codes = np.zeros(0, dtype=np.int64)
        self.n_all = np.zeros(0, dtype=np.int64)
        self.n_novel = np.zeros(0, dtype=np.int64)
        self.n_unexplained = np.zeros(0, dtype=np.int64)
        self.learned = np.zeros(0, dtype=bool)

    def keys(self, world: FloatArray) -> IntArray:
        """Lattice coordinates ``(M, 2)`` of world points."""
        k = np.floor(np.clip(world / self.cell, -self._OFF, self._OFF - 1))
        return np.asarray(k, dtype=np.int64)

    def code(self, keys: IntArray) -> IntArray:
        return np.asarray((keys[:, 0] + self._OFF) * (2 * self._OFF) + (keys[:, 1] + self._OFF))

    def index(self, keys: IntArray) -> IntArray:
        """Positions of known cells ``keys`` in the sorted tables."""
        return np.asarray(np.searchsorted(self.codes, self.code(keys)), dtype=np.int64)

    def add(self, keys: IntArray, novel: BoolArray, unexplained: BoolArray) -> BoolArray:
        """Count points (and their novel and unexplained ones) in their cells; returns which
        points counted (those of learned cells do not)."""
        c = self.code(keys)
        fresh = np.setdiff1d(c, self.codes)
        if fresh.size:
            codes = np.concatenate((self.codes, fresh))
            order = np.argsort(codes, kind="stable")
            self.codes = codes[order]
            for name in ("n_all", "n_novel", "n_unexplained", "learned"):
                old = getattr(self, name)
                grown = np.concatenate((old, np.zeros(fresh.size, old.dtype)))
                setattr(self, name, grown[order])
        idx = np.searchsorted(self.codes, c)
        counted = ~self.learned[idx]
        np.add.at(self.n_all, idx[counted], 1)
        np.add.at(self.n_novel, idx[counted & novel], 1)
        np.add.at(self.n_unexplained, idx[counted & unexplained], 1)
        return np.asarray(counted)

    def components(self, candidate: BoolArray) -> tuple[IntArray, int]:
        """Label ``(cells,)`` of each cell's 8-connected component of ``candidate`` cells
        (-1 for the others), and the number of components."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        labels = np.full(self.codes.size, -1, dtype=np.int64)
        cand = np.flatnonzero(candidate)
        if cand.size == 0:
            return labels, 0
        ck = self.codes[cand]  # sorted
        kx, ky = ck // (2 * self._OFF) - self._OFF, ck % (2 * self._OFF) - self._OFF
        rows, cols = [np.arange(cand.size)], [np.arange(cand.size)]
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            nc = self.code(np.column_stack((kx + dx, ky + dy)))
            j = np.minimum(np.searchsorted(ck, nc), ck.size - 1)
            hit = ck[j] == nc
            rows.append(np.flatnonzero(hit))
            cols.append(j[hit])
        r, c = np.concatenate(rows), np.concatenate(cols)
        graph = coo_matrix((np.ones(r.size), (r, c)), shape=(cand.size, cand.size))
        count, group = connected_components(graph, directed=False)
        labels[cand] = group
        return labels, int(count)


class ChangeDetector:
    """The evidence of change over a tracked run (see the module docstring for the rules).

    Parameters
    ----------
    nodes
        The map's nodes (a :class:`~hecmap.nodes.Nodes`; nodes that won no point take no part),
        or None for a map without nodes (a grid, a point map): then the caller says which points
        are novel, and only ``"added"`` changes are found.
    p : float
        Novelty contour (default :data:`NOVELTY_P`).
    core_p : float
        The core a beam must cross to count against a node (default :data:`CORE_P`).
    explained_p : float
        A node explains a point inside this contour of it (default 0.9, as localization).
    cell : float
        Side of the evidence lattice, m (default :data:`CELL`).
    persist : int
        Distinct windows a change must be seen in (default 3: a robot driving past an obstacle
        sees it in several consecutive windows; one or two windows of novelty are a bad match).
    min_share : float
        Share of a cell's tracked points that must be novel for it to be a candidate (default 0.5).
    min_points : int
        Novel points an added cluster needs (default 12, about one sonar ring's returns).
    margin : float
        Beams count as free up to this far short of their return (m, default 0.3: the sonar's
        range noise and the tracker's placement error, so a beam ending on a node does not cross
        its core).
    min_passes : int
        Crossings a node needs before it can be removed (default 8).
    hit_share : float
        A node is removed only while it explains at most this share of its crossings
        (default 0.1).
    """

    def __init__(
        self,
        nodes: Nodes | None,
        *,
        p: float = NOVELTY_P,
        core_p: float = CORE_P,
        explained_p: float = 0.9,
        cell: float = CELL,
        persist: int = 3,
        min_share: float = 0.5,
        min_points: int = 12,
        margin: float = 0.3,
        min_passes: int = 8,
        hit_share: float = 0.1,
    ) -> None:
        for name, value in (("p", p), ("core_p", core_p), ("explained_p", explained_p)):
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {value}")
        if not (cell > 0 and math.isfinite(cell)):
            raise ValueError(f"cell must be a positive number of metres, got {cell}")
        if persist < 1 or min_points < 1 or min_passes < 1:
            raise ValueError("persist, min_points and min_passes must be >= 1")
        if not 0.0 <= min_share <= 1.0 or not 0.0 <= hit_share <= 1.0:
            raise ValueError("min_share and hit_share must be in [0, 1]")
        if margin < 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.p, self.core_p, self.explained_p = float(p), float(core_p), float(explained_p)
        self.persist, self.min_share, self.min_points = int(persist), float(min_share), min_points
        self.margin, self.min_passes, self.hit_share = float(margin), min_passes, float(hit_share)
        self._cells = _Cells(cell)
        # every unexplained point (outside every node's explained_p contour), and which of
        # them are novel: novel points decide where a change is, unexplained ones are learned
        self._kept_pts: list[FloatArray] = []
        self._kept_keys: list[IntArray] = []
        self._kept_win: list[IntArray] = []
        self._kept_novel: list[BoolArray] = []
        self._handed = np.zeros(0, dtype=bool)
        self._settled: tuple[Change, ...] = ()
        self._cache: tuple[Change, ...] | None = None
        self.bind(nodes)

    # -- the map --------------------------------------------------------------------------------

    def bind(self, nodes: Nodes | None, pruned: npt.ArrayLike = ()) -> None:
        """Judge the coming windows against ``nodes`` (a new map after an update): the removal
        evidence starts afresh (node indices change), the novelty evidence is kept. The
        removals naming any of the ``pruned`` nodes (indices into the previous nodes: the ones
        the update removed) stay reported, naming the nodes of the map they were found in."""
        gone = {int(k) for k in np.asarray(pruned, dtype=np.int64).reshape(-1)}
        if hasattr(self, "_passes") and gone:
            kept = tuple(c for c in self._removed() if gone.intersection(c.nodes))
            self._settled = self._settled + kept
        self.nodes = nodes
        if nodes is not None and (nodes.dim != 2 or nodes.n_nodes == 0):
            shape = nodes.means.shape
            raise ValueError(f"change detection needs a 2-D map with nodes, got means {shape}")
        if nodes is not None:
            live = nodes.counts > 0
            self._ids = np.flatnonzero(live if live.any() else np.ones(nodes.n_nodes, dtype=bool))
            self._means = nodes.means[self._ids]
            self._whiteners = nodes.whiteners[self._ids]
            self._sigma = nodes.sigmas[self._ids, 0]
            self._r2_novel = float(nodes.radius(self.p, calibrated=True)) ** 2
            self._r2_core = float(nodes.radius(self.core_p, calibrated=True)) ** 2
            self._r2_hit = float(nodes.radius(self.explained_p, calibrated=True)) ** 2
            k = self._ids.size
        else:
            self._ids = np.zeros(0, dtype=np.int64)
            k = 0
        self._passes = np.zeros(k, dtype=np.int64)
        self._hits = np.zeros(k, dtype=np.int64)
        self._pass_windows = np.zeros(k, dtype=np.int64)
        self._last_pass = np.full(k, -1, dtype=np.int64)
        self._pass_log: list[tuple[int, IntArray]] = []
        self._cache = None

    def _near(self, lo: FloatArray, hi: FloatArray) -> npt.NDArray[np.intp]:
        """Live nodes (indices into the live arrays) whose 4-sigma box meets the box
        ``[lo, hi]``: the only ones a window's points and beams can come near."""
        r = 4.0 * self._sigma[:, None]
        meets = np.all((self._means - r <= hi) & (self._means + r >= lo), axis=1)
        return np.flatnonzero(meets)

    def _whitened(self, world: FloatArray, near: npt.NDArray[np.intp]) -> FloatArray:
        """Squared whitened distances ``(M, K')`` of world points to the live nodes ``near``."""
        w, m = self._whiteners[near], self._means[near]
        dx = world[:, 0, None] - m[None, :, 0]
        dy = world[:, 1, None] - m[None, :, 1]
        y0 = w[:, 0, 0] * dx + w[:, 0, 1] * dy
        y1 = w[:, 1, 0] * dx + w[:, 1, 1] * dy
        return np.asarray(y0 * y0 + y1 * y1)

    def novelty(self, world: FloatArray) -> BoolArray:
        """Which world points ``(M, 2)`` lie outside every node's ``p`` contour (all False
        without nodes)."""
        world = np.asarray(world, dtype=np.float64).reshape(-1, 2)
        if self.nodes is None or world.shape[0] == 0:
            return np.zeros(world.shape[0], dtype=bool)
        near = self._near(world.min(axis=0), world.max(axis=0))
        return self.nodes.subset(self._ids[near]).outside(world, self.p)

    # -- one window -----------------------------------------------------------------------------

    def observe(
        self,
        window: int,
        world: FloatArray,
        origins: FloatArray,
        novel: BoolArray | None = None,
    ) -> BoolArray:
        """Add one tracked window's evidence; returns which of its points are novel.

        ``world (M, 2)``: the window's points placed in the map; ``origins (M, 2)``: where each
        was measured from (the transducer, in the world); ``novel``: which points are novel when
        the detector has no nodes (else computed here, and this argument must be None).
        """
        world = np.asarray(world, dtype=np.float64).reshape(-1, 2)
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
        if origins.shape != world.shape:
            raise ValueError(f"origins {origins.shape} do not match the points {world.shape}")
        m = world.shape[0]
        if self.nodes is not None and m:
            both = np.vstack((world, origins))
            near = self._near(both.min(axis=0), both.max(axis=0))
            if near.size:
                q = self._whitened(world, near)
                nearest = q.argmin(axis=1)
                q_min = q[np.arange(m), nearest]
                flags = q_min > self._r2_novel
                unexplained = q_min > self._r2_hit
                # every node whose contour holds a point explains it (overlapping nodes at a
                # corner or a door jamb share their points)
                self._hits[near] += (q <= self._r2_hit).sum(axis=0)
                self._count_passes(window, origins, world, near)
            else:
                flags = unexplained = np.ones(m, dtype=bool)
        elif novel is not None:
            flags = unexplained = np.asarray(novel, dtype=bool).reshape(m)
        else:
            flags = unexplained = np.zeros(m, dtype=bool)
        if m:
            keys = self._cells.keys(world)
            # A learned cell keeps its verdict: the map there is the updated map's business.
            unexplained = unexplained | flags
            new = unexplained & self._cells.add(keys, flags, unexplained)
            if new.any():
                self._kept_pts.append(world[new])
                self._kept_keys.append(keys[new])
                self._kept_win.append(np.full(int(new.sum()), window, dtype=np.int64))
                self._kept_novel.append(flags[new])
        self._cache = None
        return flags

    def _count_passes(
        self, window: int, origins: FloatArray, world: FloatArray, near: npt.NDArray[np.intp]
    ) -> None:
        """Beams (sensor to ``margin`` short of the return) crossing the cores of the nodes
        ``near``: per beam and node, the closest point of the segment in whitened space."""
        d = world - origins
        length = np.hypot(d[:, 0], d[:, 1])
        long = length > self.margin + 1e-9
        if not long.any():
            return
        s = origins[long]
        v = d[long] * ((length[long] - self.margin) / length[long])[:, None]
        w, m = self._whiteners[near], self._means[near]
        k = near.size
        crossed = np.zeros(k, dtype=np.int64)
        step = max(1, _CHUNK // max(k, 1))
        for lo in range(0, s.shape[0], step):
            dx = s[lo : lo + step, 0, None] - m[None, :, 0]
            dy = s[lo : lo + step, 1, None] - m[None, :, 1]
            a0 = w[:, 0, 0] * dx + w[:, 0, 1] * dy  # the segment's start, whitened (R, K)
            a1 = w[:, 1, 0] * dx + w[:, 1, 1] * dy
            vx, vy = v[lo : lo + step, 0, None], v[lo : lo + step, 1, None]
            v0 = w[:, 0, 0] * vx + w[:, 0, 1] * vy  # its direction, whitened (R, K)
            v1 = w[:, 1, 0] * vx + w[:, 1, 1] * vy
            vv = np.maximum(v0 * v0 + v1 * v1, 1e-300)
            t = np.clip(-(a0 * v0 + a1 * v1) / vv, 0.0, 1.0)
            c0, c1 = a0 + t * v0, a1 + t * v1
            crossed += (c0 * c0 + c1 * c1 <= self._r2_core).sum(axis=0)
        hit = crossed > 0
        if hit.any():
            ids = near[hit]
            self._passes[ids] += crossed[hit]
            fresh = self._last_pass[ids] != window
            self._pass_windows[ids[fresh]] += 1
            self._last_pass[ids] = window
            self._pass_log.append((window, ids))

    # -- the verdict ----------------------------------------------------------------------------

    @property
    def changes(self) -> tuple[Change, ...]:
        """The changes the evidence so far supports: added clusters, then removed node groups."""
        if self._cache is None:
            self._cache = self._added() + self._settled + self._removed()
        return self._cache

    def _added_labels(self) -> tuple[IntArray, int]:
        """Each cell's candidate component (-1: not a candidate) and the number of them."""
        cells = self._cells
        candidate = (cells.n_novel > 0) & (cells.n_novel >= self.min_share * cells.n_all)
        return cells.components(candidate)

    def _unexplained(self) -> tuple[FloatArray, IntArray, IntArray, BoolArray]:
        """The kept points, their cells, their windows and which of them are novel."""
        if not self._kept_pts:
            z = np.zeros(0, dtype=np.int64)
            return np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64), z, z.astype(bool)
        return (
            np.concatenate(self._kept_pts),
            np.concatenate(self._kept_keys),
            np.concatenate(self._kept_win),
            np.concatenate(self._kept_novel),
        )

    def _novel(self) -> tuple[FloatArray, IntArray, IntArray]:
        pts, keys, win, novel = self._unexplained()
        return pts[novel], keys[novel], win[novel]

    def _cluster_members(
        self, novel: tuple[FloatArray, IntArray, IntArray] | None = None
    ) -> list[npt.NDArray[np.intp]]:
        """Per qualifying added cluster, the indices of its novel points (in arrival order,
        among :meth:`_novel`'s, which ``novel`` is when the caller has them already)."""
        pts, keys, win = self._novel() if novel is None else novel
        if pts.shape[0] == 0:
            return []
        labels, count = self._added_labels()
        lab = labels[self._cells.index(keys)]
        order = np.argsort(lab, kind="stable")
        bounds = np.searchsorted(lab[order], np.arange(0, count + 1))
        out = []
        for c in range(count):
            sel = order[bounds[c] : bounds[c + 1]]
            if sel.size < self.min_points or np.unique(win[sel]).size < self.persist:
                continue
            out.append(np.sort(sel))
        return out

    def _added(self) -> tuple[Change, ...]:
        novel = self._novel()
        all_pts, _, all_win = novel
        out = []
        for sel in self._cluster_members(novel):
            pts, win = all_pts[sel], all_win[sel]
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            windows = tuple(int(w) for w in np.unique(win))
            out.append(Change("added", pts.mean(axis=0), hi - lo, windows, int(pts.shape[0])))
        return tuple(out)

    def _gone(self) -> BoolArray:
        """Which live nodes lost their support (crossed often, from enough windows, unused)."""
        return np.asarray(
            (self._passes >= self.min_passes)
            & (self._pass_windows >= self.persist)
            & (self._hits <= self.hit_share * self._passes)
        )

    def removed_nodes(self, before: int | None = None) -> IntArray:
        """Indices (into the bound map's nodes) of the nodes that lost their support (with
        ``before``: only those no beam of a window from ``before`` on crossed)."""
        gone = self._gone()
        if before is not None:
            gone &= self._last_pass < before
        return np.asarray(self._ids[gone], dtype=np.int64)

    def _removed(self) -> tuple[Change, ...]:
        from scipy.sparse.csgraph import connected_components

        if self.nodes is None:
            return ()
        local = np.flatnonzero(self._gone())
        if local.size == 0:
            return ()
        m, r = self._means[local], 2.0 * self._sigma[local]
        lo, hi = m - r[:, None], m + r[:, None]
        touch = np.all(
            (lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2
        )
        count, group = connected_components(touch, directed=False)
        out = []
        for g in range(count):
            members = local[group == g]
            sel = group == g
            windows = sorted({w for w, hit in self._pass_log if np.isin(members, hit).any()})
            out.append(
                Change(
                    "removed",
                    m[sel].mean(axis=0),
                    hi[sel].max(axis=0) - lo[sel].min(axis=0),
                    tuple(windows),
                    int(self._passes[members].sum()),
                    tuple(int(i) for i in self._ids[members]),
                )
            )
        return tuple(out)

    # -- learning the changes -------------------------------------------------------------------

    def unlearned(self, before: int | None = None) -> tuple[FloatArray, IntArray]:
        """Points of the added clusters not handed over yet, and the windows that saw them; each
        point is handed over once (to :meth:`hecmap.model.HECKohonen.update`).

        A cluster's novel points say where the change is; what is learned there is every point
        the map does not explain (outside every node's ``explained_p`` contour) in the cluster's
        cells, and in the cells touching them where such points are at least ``min_share`` of
        the cell's (the test a candidate cell passes with novel points): the face of a new box
        that lies in a wall node's far tail is not novel, yet the box is not modelled without
        it, while the wall beside it, explained, stays out. A cluster hands over its points when
        at least ``min_points`` of them are new (the evidence a new cluster needs): a learned
        change does not update the map again for every straggler.

        ``before``: only clusters no window from ``before`` on added novelty to (the robot has
        moved on: the change is seen whole); None: every cluster.
        """
        pts, keys, win, is_novel = self._unexplained()
        novel = (pts[is_novel], keys[is_novel], win[is_novel])
        members = self._cluster_members(novel)
        _, nkeys, nwin = novel
        if before is not None:
            members = [sel for sel in members if nwin[sel].max() < before]
        if self._handed.size < pts.shape[0]:
            pad = pts.shape[0] - self._handed.size
            self._handed = np.concatenate((self._handed, np.zeros(pad, dtype=bool)))
        cells, codes = self._cells, self._cells.code(keys)
        out: list[npt.NDArray[np.intp]] = []
        for sel in members:
            taken = self._learned_cells(np.unique(nkeys[sel], axis=0))
            fresh = np.flatnonzero(np.isin(codes, taken) & ~self._handed)
            if fresh.size >= self.min_points:
                self._handed[fresh] = True
                cells.learned[np.searchsorted(cells.codes, taken)] = True
                out.append(fresh)
        fresh = np.concatenate(out) if out else np.zeros(0, dtype=np.intp)
        return pts[fresh], win[fresh]

    def _learned_cells(self, core: IntArray) -> IntArray:
        """Codes of the cells a cluster of cells ``core`` (lattice keys) learns: its own, and
        those touching it where most tracked points are unexplained (and not learned yet)."""
        cells = self._cells
        steps = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)
        around = np.unique((core[:, None, :] + steps[None]).reshape(-1, 2), axis=0)
        code = cells.code(around)
        j = np.minimum(np.searchsorted(cells.codes, code), cells.codes.size - 1)
        j = j[cells.codes[j] == code]
        unexplained = cells.n_unexplained[j] >= self.min_share * cells.n_all[j]
        return np.union1d(cells.code(core), cells.codes[j[unexplained & ~cells.learned[j]]])
