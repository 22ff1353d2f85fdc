"""Shortest paths among a map's path polygons: reduced visibility graph, A*, confidence relaxation.

The robot plans as a point among C-space obstacles (:func:`hecmap.contours.path_polygons`: the
nodes' p-contour polygons grown by the robot radius and merged). A shortest path among polygonal
obstacles is a polyline whose inner vertices are obstacle vertices where the path wraps around
the obstacle, so only the *convex* vertices (obstacle interior angle < 180 degrees, i.e. reflex
seen from the free space; for a hole in a merged polygon that is a vertex where the hole's free
space bends inward) can be on it, and only along lines *tangent* to the obstacle at both ends (the
reduced, or "essential", visibility graph). A* with the Euclidean heuristic searches that graph
lazily: a vertex's visible neighbours are found when it is expanded, with one vectorised GEOS
call per expansion, and only for neighbours the new edge would improve, that keep the path taut
(bending around the obstacle it touches) and that could still beat the best path found.

Robustness (the documented tolerance ``atol``, default 1e-9 m): a segment is collision-free when
it does not meet the obstacles eroded by ``atol``. So a path may touch an obstacle's boundary
(run along an edge, through a vertex, through the pinch point of two touching polygons) and may
dip at most ``atol`` into it, but never crosses an obstacle's interior; a start or goal on a
boundary (or within ``atol`` inside it) is free; collinear vertices are simply not graph nodes
(they are not convex) while segments may run through them.

When no path exists at the requested confidence p (a start or goal inside an obstacle, or the two
in different free regions), :func:`plan` lowers p: contours are nested in p, so the obstacles
shrink monotonically as p falls and feasibility is monotone. The highest feasible p comes from
one closed-form threshold (:mod:`hecmap.relaxation`), snapped to the grid the reference bisection
(``relax="bisection"``: each step tests feasibility topologically on rebuilt polygons) would
reach, and the search runs once, at the result: the highest p within ``p_tol`` of the true
threshold that has a path, or, below ``p_floor``, no path and the reason. A :class:`Planner`
keeps, between queries on one map, everything that does not depend on the query.
"""

from __future__ import annotations

import functools
import heapq
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon, box

from hecmap.contours import Convention, ellipse_rings, merged_rings, ring_parts
from hecmap.explored import NO_EXPLORED_SPACE, UnexploredWarning, explored_space
from hecmap.nodes import MapLike, Nodes, as_nodes
from hecmap.relaxation import ShapeSet

#: Default geometric tolerance (metres): how far a path may dip into an obstacle's boundary.
ATOL = 1e-9
#: Sine of the angle below which a direction counts as lying along an edge (tangency tests).
_ANGLE_EPS = 1e-9

#: What ``bounds`` accepts: None, ``"map"``, a box (xmin, ymin, xmax, ymax), a Polygon, a ring.
Bounds: TypeAlias = (
    "str | tuple[float, float, float, float] | Polygon | MultiPolygon | npt.ArrayLike | None"
)


@dataclass(frozen=True)
class Plan:
    """The result of a planning query.

    Attributes
    ----------
    path
        (k, 2) waypoints from start to goal; (0, 2) when no path was found.
    length
        Euclidean length of ``path`` (metres); ``inf`` when none.
    confidence
        The confidence p whose polygons the path avoids (lower than ``requested`` if relaxed;
        NaN when planning among given polygons).
    relaxed
        True when p had to be lowered to find a path.
    found
        Whether a path exists (at ``confidence``).
    reason
        Empty for a plain success; otherwise why p was lowered or why there is no path.
    graph_nodes, graph_edges
        Size of the reduced visibility graph: start, goal and convex vertices; and the visible
        tangent edges the lazy search established (edges it never needed are not tested).
    seconds
        Wall time of the whole query, relaxation included.
    polygons
        The C-space obstacles at ``confidence`` (merged shapely Polygons; a property, merged on
        first access).
    requested
        The confidence asked for.
    expanded
        Vertices A* expanded (in the final search).
    explored
        Whether the path was kept inside the map's explored space.
    """

    path: npt.NDArray[np.float64]
    length: float
    confidence: float
    relaxed: bool
    found: bool
    reason: str
    graph_nodes: int
    graph_edges: int
    seconds: float
    _polygons: tuple[Polygon, ...] | Callable[[], tuple[Polygon, ...]] = field(
        repr=False, compare=False
    )
    requested: float = math.nan
    expanded: int = 0
    explored: bool = False

    @property
    def polygons(self) -> tuple[Polygon, ...]:
        """The C-space obstacles at ``confidence`` (merged shapely Polygons), merged when first
        asked for: the search itself does not need them merged."""
        value = self._polygons
        if callable(value):
            value = tuple(value())
            object.__setattr__(self, "_polygons", value)
        return value


def _as_point(xy: npt.ArrayLike, name: str) -> npt.NDArray[np.float64]:
    pt = np.asarray(xy, dtype=np.float64).ravel()
    if pt.shape[0] < 2 or not np.all(np.isfinite(pt[:2])):
        raise ValueError(f"{name} must be a finite (x, y), got {xy!r}")
    return pt[:2].copy()


def bounds_polygon(
    bounds: Bounds, polygons: Sequence[Polygon] = ()
) -> Polygon | MultiPolygon | None:
    """The region the robot must stay in, as a (Multi)Polygon (None: unbounded).

    ``bounds`` is None, ``"map"`` (the bounding box of ``polygons``), ``(xmin, ymin, xmax, ymax)``,
    a shapely Polygon or MultiPolygon, or an (n, 2) ring of vertices.
    """
    if bounds is None:
        return None
    if isinstance(bounds, str):
        if bounds != "map":
            raise ValueError(f"unknown bounds {bounds!r}; valid: None, 'map', a box or a polygon")
        if not polygons:
            raise ValueError("bounds='map' needs a map with at least one polygon")
        return box(*shapely.total_bounds(np.asarray(polygons, dtype=object)))
    poly: Polygon | MultiPolygon
    if isinstance(bounds, Polygon | MultiPolygon):
        poly = bounds
    else:
        arr = np.asarray(bounds, dtype=np.float64)
        if arr.shape == (4,):
            if not (arr[0] < arr[2] and arr[1] < arr[3]):
                raise ValueError(f"bounds box needs xmin < xmax and ymin < ymax, got {arr}")
            poly = box(*arr)
        elif arr.ndim == 2 and arr.shape[1] == 2 and len(arr) >= 3:
            poly = Polygon(arr)
        else:
            raise ValueError(f"bounds must be a box (4,) or a ring (n, 2), got shape {arr.shape}")
    if poly.is_empty or not poly.is_valid or poly.area <= 0.0:
        raise ValueError("bounds polygon must be a valid polygon with positive area")
    return poly


class Obstacles:
    """Merged obstacles prepared for planning queries (build once, query many times).

    Parameters
    ----------
    polygons
        Obstacle polygons (may overlap; they are merged). Polygons with holes are fine.
    merged
        Promise that ``polygons`` are already disjoint (as :func:`path_polygons` returns them),
        which skips the merge when there are no bounds.
    bounds
        Optional region to stay in (see :func:`bounds_polygon`): its outside becomes an obstacle.
    atol
        Geometric tolerance in metres (see the module notes).

    Attributes
    ----------
    polygons
        The merged obstacles, oriented with the obstacle on the left of every ring.
    vertices, prev, next
        (V, 2) convex vertices (candidate graph nodes) and their ring neighbours.
    """

    def __init__(
        self,
        polygons: Sequence[Polygon],
        bounds: Bounds = None,
        atol: float = ATOL,
        merged: bool = False,
    ) -> None:
        if not (math.isfinite(atol) and atol >= 0.0):
            raise ValueError(f"atol must be finite and >= 0, got {atol!r}")
        polys = [g for g in polygons if not g.is_empty]
        self.atol = float(atol)
        self.bounds = bounds_polygon(bounds, polys)
        if not merged and len(polys) > 1:
            polys = _parts(shapely.union_all(np.asarray(polys, dtype=object)))
        #: The merged obstacles (without the outside of the bounds), as shapely Polygons.
        self.polygons: list[Polygon] = _parts(shapely.orient_polygons(MultiPolygon(polys)))
        self._inside_bounds = self.bounds.buffer(self.atol) if self.bounds is not None else None
        if self.bounds is not None:
            xmin, ymin, xmax, ymax = self.bounds.bounds
            pad = max(xmax - xmin, ymax - ymin, 1.0)
            outer = box(xmin - pad, ymin - pad, xmax + pad, ymax + pad)
            geoms = np.asarray([*polys, outer.difference(self.bounds)], dtype=object)
            merged_geom = shapely.orient_polygons(shapely.union_all(geoms))
        else:
            merged_geom = MultiPolygon(self.polygons)
        #: Everything the robot must avoid (obstacles and the outside of the bounds), oriented
        #: with exteriors counter-clockwise and holes clockwise: the obstacle is on the left.
        self.union = merged_geom
        self._rings = _parts(merged_geom)
        self._eroded = (
            shapely.buffer(merged_geom, -self.atol, join_style="mitre") if atol else merged_geom
        )
        shapely.prepare(self._eroded)
        self.vertices, self.prev, self.next = _convex_vertices(self._rings)

    # -- predicates ------------------------------------------------------------------------------
    def collides_segments(self, seg: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """Whether each segment ``seg[i] = (a, b)`` of an (N, 2, 2) array enters an obstacle's
        interior (by more than atol): touching a boundary, running along an edge or through a
        vertex is no collision."""
        if self._eroded.is_empty:
            return np.zeros(len(seg), dtype=bool)
        return np.asarray(shapely.intersects(self._eroded, shapely.linestrings(seg)))

    def blocked(self, xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Whether each point (2,) or (N, 2) lies inside an obstacle by more than atol."""
        pts = np.asarray(xy, dtype=np.float64)
        if self._eroded.is_empty:
            return np.zeros(pts.shape[:-1], dtype=bool)
        return np.asarray(shapely.intersects(self._eroded, shapely.points(pts)))

    def connected(self, a: npt.ArrayLike, b: npt.ArrayLike) -> bool:
        """Whether points a and b lie in the same free region (a quick topological test).

        Done on the free space around the eroded obstacles, so it agrees with the search: two
        polygons that only touch at a point leave a passage. Points inside an obstacle are not
        connected to anything.
        """
        pa, pb = _as_point(a, "a"), _as_point(b, "b")
        if self.blocked(np.stack([pa, pb])).any():
            return False
        if self._eroded.is_empty:
            return True
        x0, y0, x1, y1 = shapely.total_bounds(np.array([self._eroded, Point(pa), Point(pb)]))
        pad = 1.0 + max(x1 - x0, y1 - y0)
        free = box(x0 - pad, y0 - pad, x1 + pad, y1 + pad).difference(self._eroded)
        parts = shapely.get_parts(free)
        near_a = shapely.dwithin(parts, Point(pa), self.atol)
        near_b = shapely.dwithin(parts, Point(pb), self.atol)
        return bool(np.any(near_a & near_b))

    # -- search ----------------------------------------------------------------------------------
    def shortest_path(
        self, start: npt.ArrayLike, goal: npt.ArrayLike, *, connected: bool = False
    ) -> Plan:
        """The exact shortest collision-free path from start to goal (``Plan``, confidence NaN).

        ``connected``: the caller knows start and goal share a free region (the closed-form
        threshold of :mod:`hecmap.relaxation`), so the topological pre-test is skipped.
        """
        t0 = time.perf_counter()
        s = _as_point(start, "start")
        g = _as_point(goal, "goal")
        polys = tuple(self.polygons)
        nodes = len(self.vertices) + 2
        blocked = self.blocked(np.stack([s, g]))
        problems = []
        for name, pt, bad in (("start", s, blocked[0]), ("goal", g, blocked[1])):
            if self._inside_bounds is not None and not self._inside_bounds.covers(Point(pt)):
                problems.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is outside the bounds")
            elif bad:
                problems.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is inside an obstacle")
        if problems:
            return _no_path("; ".join(problems), polys, nodes, 0, t0)
        if not connected and not self.connected(s, g):
            return _no_path("start and goal are in different free regions", polys, nodes, 0, t0)
        path, n_edges, expanded = _astar(self, s, g)
        if path is None:
            return _no_path("start and goal are not connected", polys, nodes, n_edges, t0, expanded)
        length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        return Plan(
            path=path,
            length=length,
            confidence=math.nan,
            relaxed=False,
            found=True,
            reason="",
            graph_nodes=nodes,
            graph_edges=n_edges,
            seconds=time.perf_counter() - t0,
            _polygons=polys,
            expanded=expanded,
        )


def _no_path(
    reason: str,
    polys: tuple[Polygon, ...] | Callable[[], tuple[Polygon, ...]],
    nodes: int,
    edges: int,
    t0: float,
    expanded: int = 0,
) -> Plan:
    return Plan(
        path=np.zeros((0, 2)),
        length=math.inf,
        confidence=math.nan,
        relaxed=False,
        found=False,
        reason=reason,
        graph_nodes=nodes,
        graph_edges=edges,
        seconds=time.perf_counter() - t0,
        _polygons=polys,
        expanded=expanded,
    )


def _parts(geom: Any) -> list[Polygon]:
    return [g for g in shapely.get_parts(geom) if isinstance(g, Polygon) and not g.is_empty]


def _ring_arrays(polygons: Sequence[Polygon]) -> tuple[np.ndarray, np.ndarray]:
    """Ring vertices without the closing repeat, (P, 2), and each vertex's ring id (P,)."""
    if not polygons:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    rings = shapely.get_rings(np.asarray(polygons, dtype=object))
    coords, ring_id = shapely.get_coordinates(rings, return_index=True)
    last = np.r_[ring_id[1:] != ring_id[:-1], True]  # closing coordinate of each ring
    return coords[~last], ring_id[~last]


def _neighbours(coords: np.ndarray, ring_id: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the previous and next vertex of each vertex within its ring."""
    n = len(coords)
    idx = np.arange(n)
    starts = np.r_[0, np.flatnonzero(ring_id[1:] != ring_id[:-1]) + 1]
    ends = np.r_[starts[1:], n] - 1
    first = np.repeat(starts, ends - starts + 1)
    last = np.repeat(ends, ends - starts + 1)
    prev = np.where(idx == first, last, idx - 1)
    nxt = np.where(idx == last, first, idx + 1)
    return prev, nxt


def _convex_vertices(polygons: Sequence[Polygon]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convex vertices (obstacle on the left, strict left turn) with their ring neighbours."""
    coords, ring_id = _ring_arrays(polygons)
    if len(coords) == 0:
        z = np.zeros((0, 2))
        return z, z, z
    prev, nxt = _neighbours(coords, ring_id)
    e_in = coords - coords[prev]
    e_out = coords[nxt] - coords
    turn = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    keep = turn > 0.0
    return coords[keep], coords[prev[keep]], coords[nxt[keep]]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-300)[:, None]


def _tangent(s_prev: np.ndarray, s_next: np.ndarray) -> npt.NDArray[np.bool_]:
    """Whether a line is tangent to the obstacle at a vertex, from the sines of the angles
    between the line and the vertex's two ring neighbours.

    Tangent means the neighbours do not lie strictly on opposite sides of the line (up to
    ``_ANGLE_EPS``). Only tangent lines can be on a shortest path.
    """
    return ~(
        ((s_prev < -_ANGLE_EPS) & (s_next > _ANGLE_EPS))
        | ((s_prev > _ANGLE_EPS) & (s_next < -_ANGLE_EPS))
    )


def _astar(
    obs: Obstacles, start: np.ndarray, goal: np.ndarray
) -> tuple[npt.NDArray[np.float64] | None, int, int]:
    """Lazy A* over the reduced visibility graph; returns (path or None, edges found, expanded).

    Node 0 is the start, node 1 the goal, nodes 2.. the convex vertices. Expanding node u tests,
    in one vectorised call, the segments to every open node v that is tangent at both ends, taut
    at u (the path bends around u's obstacle, given u's final parent), whose cost would improve
    (g[u] + |uv| < g[v]) and that could still beat the best path to the goal found so far. The
    angle tests work on the segments' components (sines times length), u's first.
    """
    pts = np.vstack([start, goal, obs.vertices])
    # Unit vectors to each vertex's ring neighbours (zero for start and goal: no tangency test).
    zero = np.zeros((2, 2))
    to_prev = np.vstack([zero, _unit(obs.prev - obs.vertices)])
    to_next = np.vstack([zero, _unit(obs.next - obs.vertices)])
    ax, ay = to_prev[:, 0].copy(), to_prev[:, 1].copy()
    bx, by = to_next[:, 0].copy(), to_next[:, 1].copy()
    is_vertex = np.r_[False, False, np.ones(len(obs.vertices), dtype=bool)]
    px, py = pts[:, 0].copy(), pts[:, 1].copy()
    n = len(pts)
    h = np.hypot(px - goal[0], py - goal[1])
    g = np.full(n, np.inf)
    g[0] = 0.0
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    heap: list[tuple[float, int]] = [(float(h[0]), 0)]
    edges = 0
    expanded = 0
    while heap:
        _, u = heapq.heappop(heap)
        if closed[u]:
            continue
        closed[u] = True
        if u == 1:
            break
        expanded += 1
        # Only edges that improve v, and (once the goal is reached) could still beat that path.
        dx = px - px[u]
        dy = py - py[u]
        dist = np.hypot(dx, dy)
        reach = g[u] + dist
        ok = reach < g
        ok &= ~closed
        if g[1] < np.inf:
            ok &= reach + h < g[1]
        cand = np.flatnonzero(ok)
        if is_vertex[u] and len(cand):
            # Tangent at u: its ring neighbours not strictly on opposite sides of the line.
            cx, cy, tol = dx[cand], dy[cand], _ANGLE_EPS * dist[cand]
            sp, sn = cx * ay[u] - cy * ax[u], cx * by[u] - cy * bx[u]
            keep = ~(((sp < -tol) & (sn > tol)) | ((sp > tol) & (sn < -tol)))
            w = parent[u]
            if w >= 0:
                # Taut: a shortest path bends around u's obstacle, so it turns towards the side
                # the obstacle lies on (seen along the incoming edge), or goes straight on.
                din = _unit((pts[u] - pts[w])[None])[0]
                side = _cross(din, to_prev[u]) + _cross(din, to_next[u])
                if abs(side) > _ANGLE_EPS:
                    keep &= np.sign(side) * (din[0] * cy - din[1] * cx) >= -tol
            cand = cand[keep]
        if len(cand) == 0:
            continue
        # Tangent at v.
        cx, cy, tol = dx[cand], dy[cand], _ANGLE_EPS * dist[cand]
        sp = cx * ay[cand] - cy * ax[cand]
        sn = cx * by[cand] - cy * bx[cand]
        cand = cand[~(((sp < -tol) & (sn > tol)) | ((sp > tol) & (sn < -tol)))]
        if len(cand) == 0:
            continue
        seg = np.empty((len(cand), 2, 2))
        seg[:, 0] = pts[u]
        seg[:, 1] = pts[cand]
        free = ~obs.collides_segments(seg)
        cand = cand[free]
        edges += len(cand)
        g[cand] = reach[cand]
        parent[cand] = u
        for v, f in zip(cand.tolist(), (g[cand] + h[cand]).tolist(), strict=True):
            heapq.heappush(heap, (f, v))
    if not closed[1]:
        return None, edges, expanded
    order = [1]
    while order[-1] != 0:
        order.append(int(parent[order[-1]]))
    return pts[order[::-1]].copy(), edges, expanded


# --- planning among polygons ---------------------------------------------------------------------


def shortest_path(
    polygons: Sequence[Polygon] | Obstacles,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    bounds: Bounds = None,
    atol: float = ATOL,
) -> Plan:
    """The exact shortest path among given obstacle polygons (no confidence, no relaxation)."""
    obs = polygons if isinstance(polygons, Obstacles) else Obstacles(polygons, bounds, atol)
    return obs.shortest_path(start, goal)


# --- planning on a map --------------------------------------------------------------------------


def _blocking_nodes(
    nodes: Nodes,
    point: np.ndarray,
    p: float,
    robot_radius: float,
    convention: Convention,
    n: int,
    atol: float,
) -> list[tuple[int, float]]:
    """Nodes whose C-space polygon at p contains ``point``, each with the p below which it is free.

    The reference method: bisection on the node's own polygon (to 1e-6), exact for any polygon
    convention; :class:`hecmap.relaxation.ShapeSet` gives the same in closed form.
    """
    if nodes.n_nodes == 0:
        return []
    polys = shapely.polygons(ellipse_rings(nodes, p, n, convention, robot_radius))
    eroded = shapely.buffer(polys, -atol, join_style="mitre") if atol else polys
    inside = np.flatnonzero(shapely.intersects(eroded, Point(point)))
    out = []
    for k in inside.tolist():
        node = nodes.subset([k])
        lo, hi = 0.0, p
        for _ in range(40):
            if hi - lo <= 1e-6:
                break
            mid = 0.5 * (lo + hi)
            poly = Polygon(ellipse_rings(node, mid, n, convention, robot_radius)[0])
            if atol:
                poly = shapely.buffer(poly, -atol, join_style="mitre")
            if poly.intersects(Point(point)):
                hi = mid
            else:
                lo = mid
        out.append((k, lo))
    return out


#: How :func:`plan` finds the highest confidence with a path.
RELAX_METHODS: tuple[str, ...] = ("exact", "bisection")
#: Confidences whose obstacles a :class:`Planner` keeps (a slider's recent positions, the
#: relaxed confidences of recent queries).
KEEP_OBSTACLES = 16


def plan(
    model: MapLike,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    p: float = 0.9,
    robot_radius: float = 0.0,
    bounds: Bounds = None,
    p_floor: float = 0.5,
    *,
    convention: Convention = "circumscribed",
    n: int = 16,
    p_tol: float = 1e-3,
    atol: float = ATOL,
    polygons: Sequence[Polygon] | None = None,
    explored: bool = True,
    relax: str = "exact",
) -> Plan:
    """Plan the shortest path on a map at confidence p, relaxing p if needed.

    One query; for many on the same map (an inspector, a benchmark) build a :class:`Planner`
    once and call its :meth:`Planner.plan`, which keeps what does not depend on the query.

    Parameters
    ----------
    model
        A 2-D map: a :class:`~hecmap.nodes.Nodes` or a fitted model (anything
        :func:`~hecmap.nodes.as_nodes` takes).
    start, goal
        (x, y) in metres.
    p
        Requested confidence: obstacles are the nodes' p-contour polygons.
    robot_radius
        Obstacles are grown by this (metres) so the robot plans as a point.
    bounds
        Region the robot (its whole body) stays in: None, ``"map"`` (the obstacles' bounding box
        at p), a box ``(xmin, ymin, xmax, ymax)``, a Polygon or an (n, 2) ring. With a robot
        radius the region is eroded by it (it may split into parts).
    p_floor
        Lowest confidence relaxation may reach (0.5: below that a "contour" no longer covers
        most of a node's evidence).
    convention, n
        Polygon convention and vertices per node (see :mod:`hecmap.contours`).
    p_tol
        Relaxation tolerance: the returned p is feasible and p + p_tol is not.
    atol
        Geometric tolerance (metres), see the module notes.
    polygons
        ``path_polygons(model, p, robot_radius, convention, n)`` if the caller already has them
        (an inspector that draws them on every slider move), to save computing them again.
    explored
        Stay inside the map's explored space (:func:`hecmap.explored.explored_space`), as the
        robot's whole body, like ``bounds`` (default). A start or goal outside it gets no path
        and says so. ``False``, or a map without one, treats everything the nodes leave free as
        free (the plan's ``explored`` field says which happened).
    relax
        ``"exact"`` (default): the highest feasible confidence from one closed-form threshold
        (:mod:`hecmap.relaxation`), then a single search. ``"bisection"``: the reference, which
        rebuilds and merges the polygons at each of ~9 bisection steps (also used for the
        inscribed convention with a robot radius, whose polygons the closed form does not
        cover). Both return the same p:
        the highest point of the bisection's grid ``p_floor + i (p - p_floor) / 2^k`` (spacing
        <= p_tol) that has a path.
    """
    planner = Planner(
        model, robot_radius, bounds, convention=convention, n=n, atol=atol, explored=explored
    )
    return planner._query(start, goal, p, p_floor, p_tol, polygons, relax, stacklevel=4)


class Planner:
    """A map prepared for planning queries: :func:`plan`'s arguments that are not the query.

    Keeps, between queries, what only the map, the robot radius, the bounds and the explored
    space decide: the nodes' ring parts, the allowed region (eroded by the robot radius), the
    closed-form touching graph of :mod:`hecmap.relaxation` and the obstacles of the last
    :data:`KEEP_OBSTACLES` confidences. A query is then the threshold (a few vectorised passes
    over the touching pairs) and one search. The map must not change while a planner holds it
    (build a new one for a new map). Maps far from (0, 0) are planned in a local frame (see
    :data:`FRAME_STEP`); results come back in world coordinates.
    """

    def __init__(
        self,
        model: MapLike,
        robot_radius: float = 0.0,
        bounds: Bounds = None,
        *,
        convention: Convention = "circumscribed",
        n: int = 16,
        atol: float = ATOL,
        explored: bool = True,
    ) -> None:
        nodes = as_nodes(model)
        self.origin = _frame_origin(nodes)
        if self.origin is not None:  # far from (0, 0): GEOS needs small numbers
            nodes, bounds = _to_local(nodes, bounds, self.origin)
        self.nodes = nodes
        self.robot_radius = robot_radius
        self.bounds = bounds
        self.convention: Convention = convention
        self.n = n
        self.atol = atol
        self.explored = explored
        self._parts: tuple[np.ndarray, np.ndarray] | None = None
        self._merged: dict[float, list[Polygon]] = {}
        self._regions: dict[float | None, Polygon | MultiPolygon | None] = {}
        self._shapes: dict[int, tuple[Any, ShapeSet]] = {}
        self._obstacles: dict[tuple[float, int], Obstacles] = {}
        self._inner: Any = None

    # -- the query ---------------------------------------------------------------------------
    def plan(
        self,
        start: npt.ArrayLike,
        goal: npt.ArrayLike,
        p: float = 0.9,
        p_floor: float = 0.5,
        *,
        p_tol: float = 1e-3,
        polygons: Sequence[Polygon] | None = None,
        relax: str = "exact",
    ) -> Plan:
        """Plan start -> goal at confidence p (see :func:`plan` for every argument)."""
        return self._query(start, goal, p, p_floor, p_tol, polygons, relax, stacklevel=4)

    def _query(
        self,
        start: npt.ArrayLike,
        goal: npt.ArrayLike,
        p: float,
        p_floor: float,
        p_tol: float,
        polygons: Sequence[Polygon] | None,
        relax: str,
        stacklevel: int,
    ) -> Plan:
        origin = self.origin
        if origin is None:
            return self._plan_local(start, goal, p, p_floor, p_tol, polygons, relax, stacklevel)
        s, g = _as_point(start, "start"), _as_point(goal, "goal")
        if polygons is not None:
            polygons = [_shift(poly, -origin) for poly in polygons]
        res = self._plan_local(
            s - origin, g - origin, p, p_floor, p_tol, polygons, relax, stacklevel
        )
        # The reasons name the start and goal: in the world's coordinates, as the caller gave them.
        reason = res.reason
        for world in (s, g):
            here = world - origin
            reason = reason.replace(
                f"({here[0]:.3f}, {here[1]:.3f})", f"({world[0]:.3f}, {world[1]:.3f})"
            )
        local = res

        def world_polygons() -> tuple[Polygon, ...]:
            return tuple(_shift(poly, origin) for poly in local.polygons)

        return replace(res, path=res.path + origin, _polygons=world_polygons, reason=reason)

    def _plan_local(
        self,
        start: npt.ArrayLike,
        goal: npt.ArrayLike,
        p: float,
        p_floor: float,
        p_tol: float,
        polygons: Sequence[Polygon] | None,
        relax: str,
        stacklevel: int,
    ) -> Plan:
        t0 = time.perf_counter()
        s = _as_point(start, "start")
        g = _as_point(goal, "goal")
        nodes, robot_radius, atol = self.nodes, self.robot_radius, self.atol
        _check_robot_radius(nodes, robot_radius, s, g, self.bounds)
        if not (0.0 < p < 1.0):
            raise ValueError(f"confidence p must lie in (0, 1), got {p!r}")
        if not (0.0 < p_floor <= p):
            raise ValueError(f"p_floor must lie in (0, p], got {p_floor!r} with p={p!r}")
        if not (p_tol > 0.0):
            raise ValueError(f"p_tol must be > 0, got {p_tol!r}")
        if relax not in RELAX_METHODS:
            raise ValueError(f"unknown relax {relax!r}; valid: {', '.join(RELAX_METHODS)}")
        if nodes.dim != 2:
            raise ValueError(f"planning needs a 2-D map (means (K, 2)), got {nodes.means.shape}")
        if not (math.isfinite(atol) and atol >= 0.0):
            raise ValueError(f"atol must be finite and >= 0, got {atol!r}")
        if polygons is not None:
            self._merged[p] = list(polygons)
        region, confined = self._region(p)
        if not confined and self.explored:
            warnings.warn(NO_EXPLORED_SPACE, UnexploredWarning, stacklevel=stacklevel)

        def finish(res: Plan, q: float, relaxed: bool, reason: str) -> Plan:
            seconds = time.perf_counter() - t0
            return replace(
                res,
                confidence=q,
                relaxed=relaxed,
                reason=reason,
                seconds=seconds,
                requested=p,
                explored=confined,
            )

        def merged_at(q: float) -> Any:
            return lambda: tuple(self._merged_at(q))

        if region is not None:
            outside = self._outside(region, s, g)
            if outside:  # no confidence helps: say so at once
                return finish(_no_path(outside, merged_at(p), 0, 0, t0), p, False, outside)

        def obstacles(q: float) -> Obstacles:
            return self._obstacles_at(q, region)

        exact = relax == "exact" and (self.convention == "circumscribed" or robot_radius == 0.0)
        if not exact:
            return _plan_by_bisection(
                nodes, s, g, p, p_floor, p_tol, robot_radius, self.convention, self.n, atol,
                obstacles, finish,
            )  # fmt: skip
        shapes = self._shape_set(region)
        r_req, r_floor = (float(r) for r in nodes.radius(np.array([p, p_floor])))
        th = shapes.threshold(s, g, r_req)
        if r_req < th.radius:
            first = obstacles(p).shortest_path(s, g, connected=True)
            if first.found:
                return finish(first, p, False, "")
            # Topology and search disagree (a passage narrower than atol): step down and search.
            return _step_down(obstacles, s, g, p, p_floor, p_tol, first.reason, finish)
        why = _explain_exact(shapes, nodes, s, g, r_req)
        if not (r_floor < th.radius):
            # No search: the threshold already proves there is no path down to the floor.
            floor = _no_path("", merged_at(p_floor), 0, 0, t0)
            why_floor = _explain_exact(shapes, nodes, s, g, r_floor)
            return finish(
                floor,
                p_floor,
                p_floor < p,
                f"no path at p={p:g}: {why}; none down to the floor p={p_floor:g} either: "
                f"{why_floor}",
            )
        # The point of the bisection's grid that the bisection itself would reach (feasible iff
        # below the threshold, which radius's monotonicity turns into p < confidence(r*)).
        p_star = float(nodes.confidence(th.radius))
        lo, hi = p_floor, p
        while hi - lo > p_tol:
            mid = 0.5 * (lo + hi)
            if mid < p_star:
                lo = mid
            else:
                hi = mid
        best = obstacles(lo).shortest_path(s, g, connected=True)
        return _step_down(obstacles, s, g, lo, p_floor, p_tol, why, finish, requested=p, first=best)

    # -- what the planner keeps ----------------------------------------------------------------
    def _ring_parts(self) -> tuple[np.ndarray, np.ndarray]:
        if self._parts is None:
            self._parts = ring_parts(self.nodes, self.n, self.convention, self.robot_radius)
        return self._parts

    def _merged_at(self, q: float) -> list[Polygon]:
        """The merged path polygons at q (what the bisection searches and a Plan shows)."""
        if q not in self._merged:
            shape, grow = self._ring_parts()
            r = float(self.nodes.radius(q))
            if len(self._merged) >= 4 * KEEP_OBSTACLES:
                self._merged.pop(next(iter(self._merged)))
            self._merged[q] = merged_rings(self.nodes.means[:, None, :] + r * shape + grow)
        return self._merged[q]

    def _region(self, p: float) -> tuple[Polygon | MultiPolygon | None, bool]:
        """The region the robot's centre stays in (bounds and explored space, eroded by the
        robot radius), and whether the explored space is part of it."""
        key = p if isinstance(self.bounds, str) else None  # bounds="map" follow the polygons
        space = explored_space(self.nodes) if self.explored else None
        if key not in self._regions:
            region = bounds_polygon(self.bounds, self._merged_at(p) if key is not None else ())
            if space is not None:
                region = space if region is None else region.intersection(space)
            if region is not None and self.robot_radius > 0.0:
                # The robot's body stays inside: its centre keeps robot_radius from the boundary
                # (a mitred erosion, which is on the safe side at the region's inner corners).
                region = _eroded(region, float(self.robot_radius))
            if region is not None and (region.is_empty or region.area <= 0.0):
                raise ValueError(
                    f"the bounds{' and explored space' if space is not None else ''} leave no "
                    f"room for a robot of radius {self.robot_radius:g} m"
                )
            self._regions[key] = region
        return self._regions[key], space is not None

    def _outside(self, region: Polygon | MultiPolygon, s: np.ndarray, g: np.ndarray) -> str:
        """Say which of start and goal lie outside the explored space or the bounds (the
        robot's body must fit inside: both are eroded by its radius)."""
        space = explored_space(self.nodes) if self.explored else None
        if space is not None and self._inner is None:
            r = float(self.robot_radius)
            self._inner = _eroded(space, r) if r > 0 else space
        out = []
        for name, pt in (("start", s), ("goal", g)):
            here = Point(pt)
            if space is not None and not shapely.dwithin(self._inner, here, self.atol):
                out.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is outside the explored space")
            elif not shapely.dwithin(region, here, self.atol):
                out.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is outside the bounds")
        return "; ".join(out)

    def _shape_set(self, region: Polygon | MultiPolygon | None) -> ShapeSet:
        key = id(region)
        if key not in self._shapes:
            shape, grow = self._ring_parts()
            self._shapes[key] = (region, ShapeSet(self.nodes.means, shape, grow, region, self.atol))
        return self._shapes[key][1]

    def _obstacles_at(self, q: float, region: Polygon | MultiPolygon | None) -> Obstacles:
        """The merged obstacles at q inside the region (the last KEEP_OBSTACLES kept)."""
        key = (q, id(region))
        if key in self._obstacles:
            self._obstacles[key] = self._obstacles.pop(key)  # most recently used last
        else:
            if len(self._obstacles) >= KEEP_OBSTACLES:
                self._obstacles.pop(next(iter(self._obstacles)))
            self._obstacles[key] = Obstacles(self._merged_at(q), region, self.atol, merged=True)
        return self._obstacles[key]


@functools.lru_cache(maxsize=16)
def _eroded(region: Polygon | MultiPolygon, radius: float) -> Polygon | MultiPolygon:
    """``region`` eroded by ``radius`` (mitred) and prepared, memoised: a map's explored space is
    eroded by the same robot radius on every query (one-shot :func:`plan` calls share it)."""
    out = region.buffer(-radius, join_style="mitre")
    shapely.prepare(out)
    return out


def _step_down(
    obstacles: Any,
    s: np.ndarray,
    g: np.ndarray,
    q: float,
    p_floor: float,
    p_tol: float,
    why: str,
    finish: Any,
    requested: float | None = None,
    first: Plan | None = None,
) -> Plan:
    """The relaxed plan at q (``first``: its search, if done), or, when the search finds none
    there (topology said yes, a passage narrower than atol said no), lower p by p_tol until it
    does."""
    top = q if requested is None else requested
    best = first if first is not None else obstacles(q).shortest_path(s, g)
    while not best.found and q > p_floor:
        q = max(p_floor, q - p_tol)
        best = obstacles(q).shortest_path(s, g)
    if not best.found:
        return finish(best, q, q < top, f"no path at p={top:g}: {why}; none down to {q:g}")
    return finish(
        best,
        q,
        q < top,
        f"no path at p={top:g}: {why}; relaxed to p={q:.4f} (the highest with a path, "
        f"within {p_tol:g})",
    )


def _plan_by_bisection(
    nodes: Nodes,
    s: np.ndarray,
    g: np.ndarray,
    p: float,
    p_floor: float,
    p_tol: float,
    robot_radius: float,
    convention: Convention,
    n: int,
    atol: float,
    obstacles: Any,
    finish: Any,
) -> Plan:
    """The reference relaxation: bisect p on the topological test, rebuilding the polygons."""
    first = obstacles(p).shortest_path(s, g)
    if first.found:
        return finish(first, p, False, "")
    why = _explain(nodes, s, g, p, robot_radius, convention, n, atol, first.reason)
    # Bisect on the cheap topological test (same free space as the search); search only once.
    floor_obs = obstacles(p_floor) if p_floor < p else None
    if floor_obs is None or not floor_obs.connected(s, g):
        floor = floor_obs.shortest_path(s, g) if floor_obs is not None else first
        why_floor = _explain(nodes, s, g, p_floor, robot_radius, convention, n, atol, floor.reason)
        return finish(
            floor,
            p_floor,
            p_floor < p,
            f"no path at p={p:g}: {why}; none down to the floor p={p_floor:g} either: {why_floor}",
        )
    lo, hi, best_obs = p_floor, p, floor_obs
    while hi - lo > p_tol:
        mid = 0.5 * (lo + hi)
        obs = obstacles(mid)
        if obs.connected(s, g):
            lo, best_obs = mid, obs
        else:
            hi = mid
    best = best_obs.shortest_path(s, g)
    return _step_down(obstacles, s, g, lo, p_floor, p_tol, why, finish, requested=p, first=best)


#: Maps centred farther than this from (0, 0) are planned in a local frame (metres; a power of two
#: so that subtracting a multiple of it is exact).
FRAME_STEP = 1024.0


def _frame_origin(model: MapLike) -> npt.NDArray[np.float64] | None:
    """The local frame's origin for a map: its centre rounded to :data:`FRAME_STEP`, or None
    when that is (0, 0) (a map near the origin is planned exactly as given)."""
    means = as_nodes(model).means
    if means.ndim != 2 or means.shape[1] != 2 or len(means) == 0:
        return None  # plan() itself reports what is wrong
    lo, hi = means.min(axis=0), means.max(axis=0)
    origin = np.round((lo + 0.5 * (hi - lo)) / FRAME_STEP) * FRAME_STEP
    return origin if origin.any() else None


def _shift(geom: Any, by: npt.NDArray[np.float64]) -> Any:
    return shapely.transform(geom, lambda xy: xy + by)


def _to_local(
    nodes: Nodes, bounds: Bounds, origin: npt.NDArray[np.float64]
) -> tuple[Nodes, Bounds]:
    """The map and the bounds moved by ``-origin`` (a :class:`Planner`'s local frame).

    Shapely/GEOS work to a fixed relative precision: at 5e7 m a centimetre-scale buffer or union
    is below it and fails with a TopologyException, while the same map at the origin is fine.
    """
    local = Nodes(
        nodes.means - origin,
        nodes.covariances,
        nodes.counts,
        parents=nodes.parents,
        calibration=nodes.calibration,
        explored=None if nodes.explored is None else _shift(nodes.explored, -origin),
    )
    if isinstance(bounds, Polygon | MultiPolygon):
        bounds = _shift(bounds, -origin)
    elif bounds is not None and not isinstance(bounds, str):
        arr = np.asarray(bounds, dtype=np.float64)
        if arr.shape == (4,):
            bounds = arr - np.tile(origin, 2)
        elif arr.ndim == 2 and arr.shape[1] == 2:
            bounds = arr - origin
    return local, bounds


def max_robot_radius(model: MapLike) -> float:
    """The largest robot radius worth planning for on ``model``: the size of the map (the
    diagonal of its nodes' bounding box plus six standard deviations of its widest node, at
    least 1 m). A larger robot fits nowhere, and its polygons would overflow the geometry."""
    nodes = as_nodes(model)
    if len(nodes.means) == 0:
        return 1.0
    diagonal = float(np.hypot(*(nodes.means.max(axis=0) - nodes.means.min(axis=0))[:2]))
    widest = float(np.sqrt(np.max(np.trace(nodes.covariances, axis1=1, axis2=2))))
    return max(1.0, diagonal + 6.0 * widest)


def _check_robot_radius(
    model: MapLike, robot_radius: float, s: np.ndarray, g: np.ndarray, bounds: Bounds
) -> None:
    """Refuse a radius beyond the size of the scene: the map, the query and the bounds."""
    sizes = [max_robot_radius(model), float(np.hypot(*(g - s)))]
    if isinstance(bounds, Polygon | MultiPolygon):
        sizes.append(float(np.hypot(*np.subtract(bounds.bounds[2:], bounds.bounds[:2]))))
    elif bounds is not None and not isinstance(bounds, str):
        arr = np.asarray(bounds, dtype=np.float64).reshape(-1, 2)
        if np.isfinite(arr).all():
            sizes.append(float(np.hypot(*(arr.max(axis=0) - arr.min(axis=0)))))
    limit = max(sizes)
    if not (math.isfinite(robot_radius) and 0.0 <= robot_radius <= limit):
        raise ValueError(
            f"robot_radius must be between 0 and the size of the map and query ({limit:.4g} m), "
            f"got {robot_radius:g}"
        )


def _explain(
    nodes: Nodes,
    s: np.ndarray,
    g: np.ndarray,
    p: float,
    robot_radius: float,
    convention: Convention,
    n: int,
    atol: float,
    fallback: str,
) -> str:
    """Say why there is no path at p, naming the nodes that cover the start or goal."""
    parts = []
    for name, pt in (("start", s), ("goal", g)):
        blocking = _blocking_nodes(nodes, pt, p, robot_radius, convention, n, atol)
        if blocking:
            desc = ", ".join(f"node {k} (free below p={q:.4f})" for k, q in blocking)
            parts.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is inside {desc}")
    if parts:
        return "; ".join(parts)
    return fallback


def _explain_exact(shapes: ShapeSet, nodes: Nodes, s: np.ndarray, g: np.ndarray, r: float) -> str:
    """:func:`_explain` from the closed-form radii (at whitened radius r): the covering nodes,
    or else the barrier between start and goal."""
    parts = []
    for name, pt in (("start", s), ("goal", g)):
        radii = shapes.point_radii(pt)
        inside = np.flatnonzero(radii <= r)
        if len(inside):
            free = nodes.confidence(radii[inside])
            desc = ", ".join(
                f"node {k} (free below p={q:.4f})"
                for k, q in zip(inside.tolist(), np.atleast_1d(free).tolist(), strict=True)
            )
            parts.append(f"{name} ({pt[0]:.3f}, {pt[1]:.3f}) is inside {desc}")
    if parts:
        return "; ".join(parts)
    return "start and goal are in different free regions"


def plan_summary(result: Plan) -> dict[str, Any]:
    """A JSON-ready dict of a Plan (without the polygons)."""
    return {
        "found": result.found,
        "path": result.path.tolist(),
        "length": result.length if math.isfinite(result.length) else None,
        "confidence": None if math.isnan(result.confidence) else result.confidence,
        "requested": None if math.isnan(result.requested) else result.requested,
        "relaxed": result.relaxed,
        "reason": result.reason,
        "graph_nodes": result.graph_nodes,
        "graph_edges": result.graph_edges,
        "expanded": result.expanded,
        "seconds": result.seconds,
        "explored": result.explored,
    }
