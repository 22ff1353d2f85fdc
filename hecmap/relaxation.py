"""The highest confidence at which a start and a goal are connected, computed once, exactly.

Planning at confidence p avoids the nodes' grown contour polygons. In the whitened radius
``r = radius(p)`` (:meth:`hecmap.nodes.Nodes.radius`, increasing in p) node k's circumscribed
polygon is ``P_k(r) = m_k + r Q_k (+) G_k``: a fixed shape ``Q_k`` scaled by r, Minkowski-plus
the robot-radius growth ``G_k``, two convex polygons with the same edge normals
(:func:`hecmap.contours.ring_parts`). Polygons are nested in r, so connectivity is monotone and
the answer is one threshold ``r*``: start and goal are connected for ``r < r*`` only. It is the
smallest of three kinds of event, each in closed form:

* **a point leaves its nodes**: x is inside ``P_k(r)`` iff ``r >= max_j (n_j.(x - m_k) - g_j)/q_j``
  over the polygon's edges (outward normal ``n_j``, supports ``q_j`` of Q and ``g_j`` of G);
* **two obstacles stop touching**: ``P_i(r)`` meets ``P_j(r)`` iff ``h_i(v) + h_j(-v) >= 0`` for
  every edge normal v of either (separating axes), and support functions of Minkowski sums
  add (``h_P(v) = v.m + r h_Q(v) + h_G(v)``), so the touching radius ``tau_ij`` is a maximum of
  ratios; the edges of the region the robot must stay in (bounds, explored space) take part as
  segments (a segment is a polygon that does not scale with r);
* **the obstacles close a barrier between start and goal**: by the nerve theorem the union of
  convex obstacles has the cycles of its intersection graph, and a cycle separates start from
  goal iff it crosses the segment start-goal an odd number of times (Alexander duality, mod 2).
  Realise edge (i, j) as the polyline ``c_i -> w_ij -> c_j`` (a point inside each obstacle and
  the touching point, which stays in both for every larger r) and label it with the parity of
  its crossings with the segment; adding edges in increasing ``tau``, the first edge that closes
  an odd cycle is the barrier's radius. The edges that close cycles, and the cycles they close,
  do not depend on start and goal: Kruskal's spanning forest (in increasing ``tau``) is built once
  per map, and an edge outside it closes the cycle made of it and the forest path between its
  ends (all of smaller ``tau``). A query only labels the edges: the forest path's parity is the
  xor of its ends' parities to their root, a prefix sum over an Euler tour of the forest.

The labels do not depend on the chosen witnesses: two realisations of an edge differ by a loop
inside ``P_i u P_j``, which is contractible and holds neither start nor goal (for r below their
leaving radii), so it crosses the segment an even number of times. Obstacles are eroded by the
planner's ``atol`` (so touching at a point leaves a passage, as in the search). Cost, once per
map (and again for a higher p): one vectorised pass over the pairs whose bounding boxes overlap,
Kruskal and the tour; per query: the points' radii and a few vectorised passes over the edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPolygon, Polygon

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class Threshold:
    """Where connectivity between a start and a goal ends, as a whitened contour radius.

    Attributes
    ----------
    radius
        ``r*``: connected for every radius below it (``inf``: at every radius; ``-inf``: never).
    start_radius, goal_radius
        The radius from which the start (goal) lies inside a node polygon (``inf``: never).
    start_node, goal_node
        The node that covers the start (goal) first as r grows (-1: none).
    barrier_radius
        The radius from which the obstacles (with the region's edges) separate start from goal.
    barrier_pair, barrier_point
        The two elements whose touching closes that barrier (node indices; region edges count
        from ``K``) and where they touch ((-1, -1) and NaN when there is no barrier).
    """

    radius: float
    start_radius: float
    goal_radius: float
    start_node: int
    goal_node: int
    barrier_radius: float
    barrier_pair: tuple[int, int] = (-1, -1)
    barrier_point: tuple[float, float] = (math.nan, math.nan)


class ShapeSet:
    """Node polygons ``m + r shape (+) grow`` and region edges, prepared for threshold queries.

    Parameters
    ----------
    means
        (K, 2) node centres.
    shape, grow
        (K, n, 2) ring parts from :func:`hecmap.contours.ring_parts` (circumscribed, or any
        convention with no growth: both must share their edge normals).
    region
        The region the robot stays in (already eroded by the robot radius), or None.
    atol
        Erosion of every node polygon (metres), as in :class:`hecmap.planning.Obstacles`.
    """

    def __init__(
        self,
        means: npt.ArrayLike,
        shape: FloatArray,
        grow: FloatArray,
        region: Polygon | MultiPolygon | None = None,
        atol: float = 0.0,
    ) -> None:
        m = np.asarray(means, dtype=np.float64).reshape(-1, 2)
        k, n = shape.shape[0], shape.shape[1]
        edge = np.roll(shape, -1, axis=1) - shape
        edge /= np.maximum(np.linalg.norm(edge, axis=-1, keepdims=True), 1e-300)
        normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)  # outward (rings are CCW)
        prev = np.roll(normal, 1, axis=1)
        mitre = (normal + prev) / (1.0 + np.sum(normal * prev, axis=-1, keepdims=True))
        grow = grow - atol * mitre  # the atol-eroded polygon
        #: Per node: edge normals (K, n, 2), supports of the shape and growth on them (K, n).
        self.normals = normal
        self.q = np.einsum("knd,knd->kn", normal, shape)
        self.g = np.einsum("knd,knd->kn", normal, grow)
        self.n_nodes = k
        seg_a, seg_b, ring_of = _region_edges(region)
        s = len(seg_a)
        # Elements: nodes, then region segments (vertices padded to n by repetition).
        c = np.vstack([m, seg_a])
        v = np.concatenate([shape, np.zeros((s, n, 2))])
        u_seg = np.zeros((s, n, 2))
        u_seg[:, n // 2 :] = (seg_b - seg_a)[:, None, :]
        u = np.concatenate([grow, u_seg])
        d = seg_b - seg_a
        perp = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        perp = np.stack([perp[:, 1], -perp[:, 0]], axis=1)
        nrm_seg = np.repeat(perp[:, None, :], n, axis=1)
        nrm_seg[:, n // 2 :] *= -1.0
        self._c, self._v, self._u = c, v, u
        # Whitened frames s A (K, 2, 2) of the rings: vertex j = s A (cos, sin)(2 pi j / n).
        th = 2.0 * math.pi / n
        col1 = (shape[:, 1] - math.cos(th) * shape[:, 0]) / math.sin(th)
        self._frame = np.stack([shape[:, 0], col1], axis=2)
        self._nrm = np.concatenate([normal, nrm_seg])
        self._seg_a, self._seg_b = seg_a, seg_b
        # Consecutive edges of one ring touch at their shared vertex, at every radius.
        first = np.r_[0, np.flatnonzero(np.diff(ring_of)) + 1] if s else np.zeros(0, int)
        self._ring_first = first.astype(np.int64)
        self._ring_of = (np.cumsum(np.r_[0, np.diff(ring_of) != 0]) if s else first).astype(
            np.int64
        )
        # Bounding boxes: centre + r * half-size of the shape, plus the growth's box.
        lo_v, hi_v = v.min(axis=1), v.max(axis=1)
        lo_u, hi_u = u.min(axis=1), u.max(axis=1)
        self._box = (c, lo_v, hi_v, lo_u, hi_u)
        self._graph: _Graph | None = None
        #: Touching points found again by an overlap in the last threshold query (ties).
        self.fallbacks = 0

    # -- points ----------------------------------------------------------------------------------
    def point_radii(self, x: npt.ArrayLike) -> FloatArray:
        """Radius from which point x lies inside each node polygon, (K,) (``-inf``: always)."""
        pt = np.asarray(x, dtype=np.float64)[:2]
        if self.n_nodes == 0:
            return np.zeros(0)
        h = np.einsum("knd,kd->kn", self.normals, pt - self._c[: self.n_nodes]) - self.g
        return np.max(h / self.q, axis=1)

    # -- pairs -----------------------------------------------------------------------------------
    def _pairs(self, r: float) -> IntArray:
        """Element pairs (P, 2) whose bounding boxes overlap at radius r (i < j, not seg-seg)."""
        c, lo_v, hi_v, lo_u, hi_u = self._box
        lo = c + r * lo_v + lo_u
        hi = c + r * hi_v + hi_u
        boxes = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
        tree = shapely.STRtree(boxes)
        i, j = tree.query(boxes, predicate="intersects")
        keep = (i < j) & (i < self.n_nodes)
        return np.stack([i[keep], j[keep]], axis=1)

    def _support(self, idx: IntArray, dirs: FloatArray) -> tuple[FloatArray, ...]:
        """Supports of elements idx (P,) in directions (P, D, 2), and their extreme vertices.

        Returns ``h_shape, h_grow`` (P, D) and the extreme vertices of each part (P, D, 2). A
        node's ring is a regular polygon in its whitened frame, so its extreme vertex in
        direction v is the one nearest in angle to ``A^T v``; both parts share that vertex (the
        same edge normals); a segment's extreme point is one of its ends.
        """
        p, dn = dirs.shape[0], dirs.shape[1]
        hv = np.zeros((p, dn))
        hu = np.zeros((p, dn))
        pv = np.zeros((p, dn, 2))
        pu = np.zeros((p, dn, 2))
        node = idx < self.n_nodes
        if np.any(node):
            k = idx[node]
            dv = dirs[node]
            wt = np.einsum("pij,pdi->pdj", self._frame[k], dv)
            n = self._v.shape[1]
            j = np.rint(np.arctan2(wt[..., 1], wt[..., 0]) * (n / (2.0 * math.pi))).astype(np.int64)
            j %= n
            vv = np.take_along_axis(self._v[k], j[..., None], axis=1)
            uu = np.take_along_axis(self._u[k], j[..., None], axis=1)
            pv[node], pu[node] = vv, uu
            hv[node] = np.einsum("pdx,pdx->pd", dv, vv)
            hu[node] = np.einsum("pdx,pdx->pd", dv, uu)
        seg = ~node
        if np.any(seg):
            e = idx[seg] - self.n_nodes
            span = (self._seg_b[e] - self._seg_a[e])[:, None, :]
            dot = np.einsum("pdx,pdx->pd", dirs[seg], np.broadcast_to(span, dirs[seg].shape))
            far = dot > 0.0
            hu[seg] = np.where(far, dot, 0.0)
            pu[seg] = np.where(far[..., None], span, 0.0)
        return hv, hu, pv, pu

    def _own(self, idx: IntArray) -> tuple[FloatArray, ...]:
        """:meth:`_support` of elements on their own edge normals (vertex j starts edge j; for
        a segment, the start on the first normals and the end on the flipped ones)."""
        v, u = self._v[idx], self._u[idx]
        hv = np.einsum("pnx,pnx->pn", self._nrm[idx], v)
        hu = np.einsum("pnx,pnx->pn", self._nrm[idx], u)
        return hv, hu, v, u

    def touching_radii(self, pairs: IntArray) -> tuple[FloatArray, FloatArray]:
        """Radius from which each pair (P, 2) of elements meets, and a point both hold then.

        The point is the touching point (the other element's extreme point along the separating
        axis). Pairs that already meet at r = 0 (grown polygons overlapping: a negative radius)
        get the touching point of their growth parts scaled about the centres instead, which
        lies in both at r = 0.
        """
        i, j = pairs[:, 0], pairs[:, 1]
        dirs = np.concatenate([self._nrm[i], -self._nrm[j]], axis=1)  # (P, 2n, 2)
        half = self._nrm.shape[1]
        # On its own edge normals an element's supports are known; compute the other halves.
        hvi, hui, pvi, pui = _join(self._own(i), self._support(i, dirs[:, half:]))
        hvj, huj, pvj, puj = _join(self._support(j, -dirs[:, :half]), self._own(j))
        off = -np.einsum("pdx,px->pd", dirs, self._c[i] - self._c[j])
        tau, best = _max_ratio(off - hui - huj, hvi + hvj)
        rows = np.arange(len(pairs))
        own_i = best < dirs.shape[1] // 2  # an edge of i separates: j's extreme vertex touches
        c = np.where(own_i[:, None], self._c[j], self._c[i])
        pv = np.where(own_i[:, None], pvj[rows, best], pvi[rows, best])
        pu = np.where(own_i[:, None], puj[rows, best], pui[rows, best])
        t = np.where(np.isfinite(tau), tau, 0.0)
        w = c + t[:, None] * pv + pu
        neg = tau < 0.0
        if np.any(neg):
            lam, bn = _max_ratio(off[neg], hui[neg] + huj[neg])
            rn = rows[neg]
            on = bn < dirs.shape[1] // 2
            pu_n = np.where(on[:, None], puj[rn, bn], pui[rn, bn])
            lam = np.where(np.isfinite(lam), lam, 0.0)
            w[neg] = np.where(on[:, None], self._c[j[neg]], self._c[i[neg]]) + lam[:, None] * pu_n
        return tau, w

    def element_radii(self, idx: IntArray, x: FloatArray) -> FloatArray:
        """Radius from which point x[p] lies in element idx[p] (segments: 0 on the segment)."""
        out = np.full(len(idx), math.inf)
        node = idx < self.n_nodes
        k = idx[node]
        h = np.einsum("pnd,pd->pn", self.normals[k], x[node] - self._c[k]) - self.g[k]
        out[node] = np.max(h / self.q[k], axis=1)
        seg = ~node
        if np.any(seg):
            a = self._seg_a[idx[seg] - self.n_nodes]
            b = self._seg_b[idx[seg] - self.n_nodes]
            d = b - a
            t = np.clip(
                np.sum((x[seg] - a) * d, axis=1) / np.maximum(np.sum(d * d, 1), 1e-300), 0, 1
            )
            dist = np.linalg.norm(a + t[:, None] * d - x[seg], axis=1)
            out[seg] = np.where(dist <= 1e-9 * (1.0 + np.abs(a).max()), -math.inf, math.inf)
        return out

    def centres(self, idx: IntArray) -> FloatArray:
        """A point inside each element at every radius: node centres, segment starts."""
        return self._c[idx]

    # -- the threshold ---------------------------------------------------------------------------
    def threshold(self, start: npt.ArrayLike, goal: npt.ArrayLike, r_max: float) -> Threshold:
        """The radius ``r*`` below which start and goal are connected (searched up to r_max).

        Start and goal must lie inside the region (the caller checks). ``r*`` is capped at
        ``inf`` when nothing separates them up to ``r_max``; values above ``r_max`` are reported
        as ``inf`` for the barrier (only what happens below ``r_max`` is examined).
        """
        s = np.asarray(start, dtype=np.float64)[:2]
        g = np.asarray(goal, dtype=np.float64)[:2]
        rs, rg = self.point_radii(s), self.point_radii(g)
        ks = int(np.argmin(rs)) if len(rs) else -1
        kg = int(np.argmin(rg)) if len(rg) else -1
        t_s = float(rs[ks]) if ks >= 0 else math.inf
        t_g = float(rg[kg]) if kg >= 0 else math.inf
        cap = min(t_s, t_g, r_max)
        barrier, pair, point = (
            self._barrier(s, g, cap) if cap > -math.inf else (math.inf, (-1, -1), (math.nan,) * 2)
        )
        return Threshold(min(t_s, t_g, barrier), t_s, t_g, ks, kg, barrier, pair, point)

    def _barrier(
        self, s: FloatArray, g: FloatArray, cap: float
    ) -> tuple[float, tuple[int, int], tuple[float, float]]:
        graph = self._graph_to(cap)
        pairs, tau, w = graph.pairs, graph.tau, graph.w
        used = tau < cap
        # A touching point that is not in both (ties between parallel edges): take a point of
        # the two polygons' overlap halfway between the touching radius and the cap instead.
        redo = np.flatnonzero(graph.fallback & used)
        self.fallbacks = len(redo)
        if len(redo):
            w = w.copy()
            for e in redo.tolist():
                at = max(float(tau[e]), 0.0)
                w[e] = self._overlap_point(pairs[e], 0.5 * (at + min(cap, at + 1.0)))
        # Each edge's label: does its realisation (segment e of a region ring; c_i -> w -> c_j
        # for a touching pair) cross the segment start-goal? A cycle's parity is the sum of its
        # labels; for an edge outside the forest that is its label plus the forest paths of its
        # ends to their root, and every forest path is a prefix sum over the Euler tour.
        n_ring = graph.n_ring
        label = np.empty(len(tau), dtype=bool)
        label[:n_ring] = _crossings(self._seg_a, self._seg_b, s, g)
        pc = pairs[n_ring:]
        label[n_ring:] = _crossings(self.centres(pc[:, 0]), w[n_ring:], s, g)
        label[n_ring:] ^= _crossings(w[n_ring:], self.centres(pc[:, 1]), s, g)
        tree = graph.tree_edges
        child = graph.tree_child
        lab = label[tree].astype(np.int64)
        n_el = len(graph.tin)
        flips = np.bincount(graph.tin[child], weights=lab, minlength=n_el + 1)
        flips += np.bincount(graph.tout[child], weights=lab, minlength=n_el + 1)
        to_root = (np.cumsum(flips).astype(np.int64) % 2)[graph.tin]
        loops = graph.loop_edges[used[graph.loop_edges]]
        i, j = pairs[loops, 0], pairs[loops, 1]
        odd = np.flatnonzero(label[loops] ^ (to_root[i] != to_root[j]))
        if len(odd) == 0:
            return math.inf, (-1, -1), (math.nan, math.nan)
        k = int(loops[odd[0]])  # loop edges are in increasing tau: the first odd one
        if k < n_ring:  # start and goal in different parts of the region
            e = int(pairs[k, 0])
            return -math.inf, (e, e), tuple(self._seg_a[e - self.n_nodes].tolist())
        a, b = pairs[k].tolist()
        return float(tau[k]), (a, b), (float(w[k, 0]), float(w[k, 1]))

    def _graph_to(self, cap: float) -> _Graph:
        """The touching graph of every pair that meets below ``cap`` (built once and kept:
        it does not depend on start and goal; rebuilt only for a larger radius)."""
        r = cap if math.isfinite(cap) else 1e6
        if self._graph is None or self._graph.radius < r:
            self._graph = self._build_graph(max(r, 0.0))
        return self._graph

    def _build_graph(self, r: float) -> _Graph:
        pairs = self._pairs(r)
        tau, w = self.touching_radii(pairs) if len(pairs) else (np.zeros(0), np.zeros((0, 2)))
        use = tau < r
        pairs, tau, w = pairs[use], tau[use], w[use]
        slack = 1e-9 * (1.0 + np.abs(w).max(axis=1, initial=0.0)) if len(w) else np.zeros(0)
        at = np.maximum(tau, 0.0)
        fallback = np.zeros(len(pairs), dtype=bool)
        if len(pairs):
            fallback = self.element_radii(pairs[:, 0], w) > at + slack
            fallback |= self.element_radii(pairs[:, 1], w) > at + slack
        order = np.argsort(tau, kind="stable")
        pairs, tau, w, fallback = pairs[order], tau[order], w[order], fallback[order]
        # The region's rings: segment e touches the next one of its ring at every radius (the
        # edge realised along segment e itself).
        n_seg = len(self._seg_a)
        seg = np.arange(n_seg)
        if n_seg:
            last = np.r_[self._ring_first[1:], n_seg] - 1
            nxt = np.where(np.isin(seg, last), self._ring_first[self._ring_of], seg + 1)
        else:
            nxt = seg
        ring = np.stack([seg, nxt], axis=1) + self.n_nodes
        all_pairs = np.vstack([ring, pairs]).astype(np.int64)
        n_el = self.n_nodes + n_seg
        tree, loops = _spanning_forest(all_pairs, n_el)
        tin, tout, child = _euler_tour(all_pairs, tree, n_el)
        return _Graph(
            radius=r,
            pairs=all_pairs,
            tau=np.r_[np.full(n_seg, -math.inf), tau],
            w=np.vstack([self._seg_b, w]) if n_seg else w,
            fallback=np.r_[np.zeros(n_seg, dtype=bool), fallback],
            n_ring=n_seg,
            tree_edges=tree,
            tree_child=child,
            loop_edges=loops,
            tin=tin,
            tout=tout,
        )

    def _overlap_point(self, pair: IntArray, r: float) -> FloatArray:
        polys = [shapely.convex_hull(self._polygon(int(e), r)) for e in pair]
        inter = polys[0].intersection(polys[1])
        if inter.is_empty:
            raise RuntimeError(f"elements {pair.tolist()} should overlap at radius {r}")
        return np.asarray(inter.representative_point().coords[0], dtype=np.float64)

    def _polygon(self, e: int, r: float) -> Polygon:
        if e >= self.n_nodes:
            a, b = self._seg_a[e - self.n_nodes], self._seg_b[e - self.n_nodes]
            return shapely.LineString([a, b])
        return shapely.multipoints(self._c[e] + r * self._v[e] + self._u[e])


def _join(a: tuple[FloatArray, ...], b: tuple[FloatArray, ...]) -> tuple[FloatArray, ...]:
    """Concatenate support tuples along the direction axis."""
    return tuple(np.concatenate([x, y], axis=1) for x, y in zip(a, b, strict=True))


def _max_ratio(num: FloatArray, den: FloatArray) -> tuple[FloatArray, IntArray]:
    """Row-wise maximum of ``num / den`` (den > 0; den <= 0 counts as +-inf by num's sign)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(den > 0.0, num / den, np.where(num > 0.0, np.inf, -np.inf))
    best = np.argmax(ratio, axis=1)
    return ratio[np.arange(len(ratio)), best], best


def _region_edges(region: Polygon | MultiPolygon | None) -> tuple[FloatArray, FloatArray, IntArray]:
    """The boundary segments of a region (starts, ends, ring id), rings without closing repeats."""
    if region is None or region.is_empty:
        z = np.zeros((0, 2))
        return z, z, np.zeros(0, dtype=np.int64)
    rings = shapely.get_rings(np.asarray(shapely.get_parts(region), dtype=object))
    coords, ring_id = shapely.get_coordinates(rings, return_index=True)
    inner = ~np.r_[ring_id[1:] != ring_id[:-1], True][:-1]  # not a ring's closing vertex
    a, b, rid = coords[:-1][inner], coords[1:][inner], ring_id[:-1][inner]
    keep = np.any(a != b, axis=1)
    return a[keep], b[keep], rid[keep]


def _side(x: FloatArray, s: FloatArray, g: FloatArray) -> npt.NDArray[np.bool_]:
    """Which side of the line s-g each point is on (points on it count as the positive side)."""
    d = g - s
    return d[0] * (x[:, 1] - s[1]) - d[1] * (x[:, 0] - s[0]) >= 0.0


def _crossings(a: FloatArray, b: FloatArray, s: FloatArray, g: FloatArray) -> npt.NDArray[np.bool_]:
    """Whether each segment a[i]-b[i] crosses the segment s-g (with the side convention above)."""
    sa, sb = _side(a, s, g), _side(b, s, g)
    diff = sa != sb
    d = g - s
    e = b - a
    den = d[0] * e[:, 1] - d[1] * e[:, 0]
    # A start and goal a denormal apart overflow t: +-inf is outside (0, 1), as it should be.
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = ((a[:, 0] - s[0]) * e[:, 1] - (a[:, 1] - s[1]) * e[:, 0]) / den
    return diff & (t > 0.0) & (t < 1.0)


@dataclass(frozen=True)
class _Graph:
    """The touching graph up to a radius, in increasing touching radius, and its spanning forest.

    ``pairs (E, 2)`` element pairs (first the ``n_ring`` region-ring edges, then touching pairs
    in increasing ``tau``), ``w (E, 2)`` their witness points (``fallback``: not in both, found
    again per query), ``tree_edges``/``loop_edges`` the edges Kruskal's algorithm keeps / finds
    closing a cycle (both in order), ``tin``/``tout`` each element's Euler-tour interval and
    ``tree_child`` the deeper end of each tree edge.
    """

    radius: float
    pairs: IntArray
    tau: FloatArray
    w: FloatArray
    fallback: npt.NDArray[np.bool_]
    n_ring: int
    tree_edges: IntArray
    tree_child: IntArray
    loop_edges: IntArray
    tin: IntArray
    tout: IntArray


def _spanning_forest(pairs: IntArray, n: int) -> tuple[IntArray, IntArray]:
    """Kruskal on edges already in order: the indices of the edges that join two trees, and
    of those that close a cycle (a union-find with path halving)."""
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    tree: list[int] = []
    loops: list[int] = []
    for e, (i, j) in enumerate(zip(pairs[:, 0].tolist(), pairs[:, 1].tolist(), strict=True)):
        ri, rj = find(i), find(j)
        if ri == rj:
            loops.append(e)
        else:
            parent[ri] = rj
            tree.append(e)
    return np.asarray(tree, dtype=np.int64), np.asarray(loops, dtype=np.int64)


def _euler_tour(pairs: IntArray, tree: IntArray, n: int) -> tuple[IntArray, IntArray, IntArray]:
    """Each element's interval ``[tin, tout)`` in a depth-first order of the forest (a subtree
    is a contiguous run) and the child end of each tree edge."""
    ends = pairs[tree]
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(ends.tolist()):
        adj[i].append((j, k))
        adj[j].append((i, k))
    tin = np.full(n, -1, dtype=np.int64)
    tout = np.zeros(n, dtype=np.int64)
    child = np.zeros(len(tree), dtype=np.int64)
    clock = 0
    for root in range(n):
        if tin[root] >= 0:
            continue
        tin[root] = clock
        clock += 1
        stack = [(root, iter(adj[root]))]
        while stack:
            v, it = stack[-1]
            for u, k in it:
                if tin[u] < 0:
                    tin[u] = clock
                    clock += 1
                    child[k] = u
                    stack.append((u, iter(adj[u])))
                    break
            else:
                tout[v] = clock
                stack.pop()
    return tin, tout, child
