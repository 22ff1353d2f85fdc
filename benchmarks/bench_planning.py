"""Planning on path polygons: replanning speed, exactness against peers, and a grid A* baseline.

Three questions (issue 4):

1. **Replanning after a confidence change** (path polygons at the new p, the obstacle
   preparation and the lazy visibility-graph A*): median wall time over random start/goal pairs
   and a sweep of confidences, for the bundled room's map (``HECKohonen`` fitted on
   ``load_log("room").points()``) and for a 500-node map (``HECKohonen(n_nodes=500,
   mitosis=False, prune=False)`` on the bundled floor's points). Robot radius 0.2 m.
2. **Exactness**: on random polygon sets (unions of random convex hulls in a 10 m box, holes
   filled, as the peers cannot take holes) the path length must equal the exact shortest path
   of an independent peer within 1e-6 relative: ``extremitypathfinder`` (with the 10 m box as
   boundary) and ``pyvisgraph`` (unbounded, on the first sets; it is pure Python and slow).
   Disagreements are classified by checking each path against the obstacles (eroded by 1e-7 m).
   Times include each planner's graph preparation (one query per polygon set).
3. **Grid baseline**: an 8-connected A* (octile heuristic, pure Python heap) on a 5 cm grid of
   the same polygons, a cell blocked when it meets an obstacle's interior, joined to the exact
   start and goal; the visibility path is never longer (the grid path is itself feasible).

Run: ``python -m benchmarks.bench_planning [--quick]``.
"""

from __future__ import annotations

import heapq
import math
import os
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from benchmarks._common import Table, main_for
from hecmap.contours import path_polygons
from hecmap.nodes import Nodes
from hecmap.planning import Obstacles, Planner, plan

ROBOT_RADIUS = 0.2
SIDE = 10.0


def _fit_map(env: str, **params: Any) -> tuple[Nodes, float]:
    """The map (``nodes_``) of ``HECKohonen(random_state=0, **params)`` fitted on a bundled log's
    points, and the seconds the fit took."""
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    t0 = time.perf_counter()
    m = HECKohonen(random_state=0, **params).fit(load_log(env).points())
    seconds = time.perf_counter() - t0
    return m.nodes_, seconds


def _pairs(
    m: Nodes, count: int, seed: int, relax: bool = False
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Random far-apart start/goal pairs connected at p = 0.95 (so at every p of the sweep).

    With ``relax``: pairs that are *not* connected at 0.95 but are at 0.6 (relaxation needed).
    """
    lo, hi = m.means.min(axis=0), m.means.max(axis=0)
    strict = Obstacles(path_polygons(m, 0.95, ROBOT_RADIUS), merged=True)
    loose = Obstacles(path_polygons(m, 0.6, ROBOT_RADIUS), merged=True)
    rng = np.random.default_rng(seed)
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for _ in range(500 * count):
        s, g = rng.uniform(lo, hi, (2, 2))
        if np.linalg.norm(g - s) < 0.3 * np.linalg.norm(hi - lo):
            continue
        if relax:
            if strict.connected(s, g) or not loose.connected(s, g):
                continue
        elif not strict.connected(s, g):
            continue
        out.append((s, g))
        if len(out) == count:
            break
    return out


def _replan_rows(name: str, m: Nodes, pairs: list, sweep: tuple[float, ...]) -> list[Any]:
    totals, cpu, polys_t, prep_t, search_t = [], [], [], [], []
    relaxed = found = 0
    nodes = edges = 0
    for s, g in pairs:
        plan(m, s, g, sweep[0], ROBOT_RADIUS, explored=False)  # warm-up (maps without one)
        for p in sweep:
            t0, c0 = time.perf_counter(), time.process_time()
            r = plan(m, s, g, p, ROBOT_RADIUS, explored=False)
            totals.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            found += r.found
            relaxed += r.relaxed
            nodes, edges = max(nodes, r.graph_nodes), max(edges, r.graph_edges)
            # Stage split of the same work (not relaxed runs, whose time includes the bisection).
            t0 = time.perf_counter()
            polys = path_polygons(m, p, ROBOT_RADIUS)
            t1 = time.perf_counter()
            obs = Obstacles(polys, merged=True)
            t2 = time.perf_counter()
            obs.shortest_path(s, g)
            t3 = time.perf_counter()
            polys_t.append(t1 - t0)
            prep_t.append(t2 - t1)
            search_t.append(t3 - t2)
    ms = 1e3
    return [
        name,
        len(m.means),
        len(totals),
        f"{found}/{len(totals)}",
        relaxed,
        nodes,
        edges,
        statistics.median(polys_t) * ms,
        statistics.median(prep_t) * ms,
        statistics.median(search_t) * ms,
        statistics.median(totals) * ms,
        float(np.percentile(totals, 90)) * ms,
        statistics.median(cpu) * ms,
    ]


def replanning(quick: bool) -> Table:
    t = Table(
        "Replanning after a confidence change (robot radius 0.2 m)",
        [
            "map",
            "nodes",
            "queries",
            "found",
            "relaxed",
            "max graph nodes",
            "max edges found",
            "polygons ms",
            "prepare ms",
            "search ms",
            "median total ms",
            "p90 total ms",
            "median CPU ms",
        ],
    )
    sweep = (0.9, 0.85, 0.8, 0.95, 0.9, 0.7)
    room, room_fit = _fit_map("room")
    big, big_fit = _fit_map(
        "floor", n_nodes=500, mitosis=False, prune=False, epochs=20 if quick else 100
    )
    t.add(*_replan_rows("room", room, _pairs(room, 4 if quick else 20, 1), sweep))
    t.add(*_replan_rows("floor, 500 nodes", big, _pairs(big, 3 if quick else 12, 2), sweep))
    _MAPS["room"], _MAPS["floor, 500 nodes"] = room, big
    t.notes += [
        "total = plan(map, start, goal, p, robot_radius=0.2): path polygons at p (K node "
        "16-gons, circumscribed, grown, merged) + obstacle preparation + lazy A*; relaxed runs "
        "(if any) include the bisection. The stage columns time the same three steps apart.",
        f"confidence sweep {sweep} per start/goal pair; targets: room < 20 ms, 500 nodes < 300 ms.",
        f"map fits (not timed above): room {room_fit:.1f} s, 500-node floor {big_fit:.1f} s.",
        "The machine is shared (2 cores, other jobs running): wall times are upper bounds; the "
        "CPU column (process time of the same calls) is less disturbed by other jobs. The merge "
        "(shapely.union_all) dominates the polygon step.",
    ]
    return t


_MAPS: dict[str, Nodes] = {}


def relaxation(quick: bool) -> Table:
    """Time and outcome of plans that must lower the confidence (asked at p = 0.95)."""
    t = Table(
        "Confidence relaxation (asked p = 0.95, floor 0.5, tolerance 1e-3)",
        ["map", "queries", "found", "median p used", "median ms", "max ms"],
    )
    for name, m in _MAPS.items():
        pairs = _pairs(m, 3 if quick else 10, 3, relax=True)
        if not pairs:
            t.add(name, 0, "-", "-", "-", "-")
            continue
        times, ps, found = [], [], 0
        for s, g in pairs:
            t0 = time.perf_counter()
            r = plan(m, s, g, 0.95, ROBOT_RADIUS, p_floor=0.5, explored=False)
            times.append(time.perf_counter() - t0)
            found += r.found
            ps.append(r.confidence)
        t.add(
            name,
            len(pairs),
            found,
            statistics.median(ps),
            statistics.median(times) * 1e3,
            max(times) * 1e3,
        )
    t.notes.append(
        "pairs disconnected at p = 0.95 but connected at 0.6; each bisection step (about 9) "
        "rebuilds the polygons and tests connectivity topologically; the search runs at the "
        "first p and at the result only."
    )
    return t


# --- exactness against peers ---------------------------------------------------------------------


def random_polygons(rng: np.random.Generator, k: int) -> list[Polygon]:
    """Unions of k random convex hulls inside the box, holes filled (the peers need that)."""
    hulls = []
    for _ in range(k):
        c = rng.uniform(1.0, SIDE - 1.0, 2)
        hulls.append(shapely.convex_hull(shapely.multipoints(c + rng.normal(0, 0.8, (6, 2)))))
    merged = shapely.union_all(hulls).intersection(box(0.2, 0.2, SIDE - 0.2, SIDE - 0.2))
    filled = [
        Polygon(g.exterior)
        for g in shapely.get_parts(merged)
        if isinstance(g, Polygon) and g.area > 1e-6
    ]
    parts = shapely.get_parts(shapely.union_all(filled))
    return [g for g in parts if isinstance(g, Polygon)]


def _free_points(obs: Obstacles, rng: np.random.Generator, clearance: float) -> np.ndarray:
    """Two random points at least ``clearance`` from every obstacle and the box edge."""
    union = shapely.union_all(obs.polygons) if obs.polygons else Polygon()
    while True:
        pts = rng.uniform(clearance, SIDE - clearance, (2, 2))
        if union.is_empty or np.all(shapely.distance(union, shapely.points(pts)) > clearance):
            return pts


def _epf(polys: list[Polygon], s: np.ndarray, g: np.ndarray) -> tuple[Any, float, float]:
    import extremitypathfinder as epf

    t0 = time.perf_counter()
    env = epf.PolygonEnvironment()
    holes = [np.asarray(shapely.orient_polygons(p).exterior.coords)[-2::-1] for p in polys]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env.store([(0, 0), (SIDE, 0), (SIDE, SIDE), (0, SIDE)], holes)
        env.prepare()
        path, length = env.find_shortest_path(tuple(s), tuple(g))
    return path, (math.inf if length is None else float(length)), time.perf_counter() - t0


def _pyvisgraph(polys: list[Polygon], s: np.ndarray, g: np.ndarray) -> tuple[Any, float, float]:
    import pyvisgraph as vg

    t0 = time.perf_counter()
    graph = vg.VisGraph()
    rings = [[vg.Point(x, y) for x, y in np.asarray(p.exterior.coords)[:-1]] for p in polys]
    graph.build(rings, workers=1, status=False)
    path = graph.shortest_path(vg.Point(*s), vg.Point(*g))
    pts = np.array([(q.x, q.y) for q in path])
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))) if len(pts) > 1 else 0.0
    return pts, length, time.perf_counter() - t0


def _valid(path: Any, core: Any) -> bool:
    pts = np.asarray(path, dtype=float).reshape(-1, 2)
    return len(pts) >= 2 and not LineString(pts).intersects(core)


def peers(quick: bool) -> Table:
    n_sets = 30 if quick else 240
    n_pvg = 10 if quick else 60
    rng = np.random.default_rng(7)
    t = Table(
        "Path length against exact peers on random polygon sets",
        [
            "peer",
            "sets",
            "equal (1e-6 rel)",
            "peer invalid, ours valid",
            "ours invalid",
            "other",
            "ours median ms",
            "peer median ms",
        ],
    )
    stats: dict[str, dict[str, Any]] = {
        name: {"n": 0, "eq": 0, "peer_bad": 0, "ours_bad": 0, "other": 0, "t": [], "tp": []}
        for name in ("extremitypathfinder", "pyvisgraph")
    }
    examples: list[str] = []
    for i in range(n_sets):
        polys = random_polygons(rng, int(rng.integers(2, 10)))
        core = shapely.buffer(shapely.union_all(polys), -1e-7)
        obs_b = Obstacles(polys, bounds=(0, 0, SIDE, SIDE))
        s, g = _free_points(obs_b, rng, 0.05)
        t0 = time.perf_counter()
        ours_b = Obstacles(polys, bounds=(0, 0, SIDE, SIDE)).shortest_path(s, g)
        t_b = time.perf_counter() - t0
        runs = [("extremitypathfinder", ours_b, t_b, _epf)]
        if i < n_pvg:
            t0 = time.perf_counter()
            ours_u = Obstacles(polys).shortest_path(s, g)
            runs.append(("pyvisgraph", ours_u, time.perf_counter() - t0, _pyvisgraph))
        for name, ours, t_ours, peer in runs:
            st = stats[name]
            path, length, t_peer = peer(polys, s, g)
            st["n"] += 1
            st["t"].append(t_ours)
            st["tp"].append(t_peer)
            ours_ok = ours.found and _valid(ours.path, core)
            if math.isinf(length) and not ours.found:
                st["eq"] += 1
            elif ours.found and abs(ours.length - length) <= 1e-6 * length:
                st["eq"] += 1
            elif not ours_ok and ours.found:
                st["ours_bad"] += 1
            elif ours_ok and not _valid(path, core) and ours.length > length:
                st["peer_bad"] += 1
                if len(examples) < 3:
                    examples.append(
                        f"set {i}: {name} {length:.4f} m cuts an obstacle; ours {ours.length:.4f}"
                    )
            else:
                st["other"] += 1
                if len(examples) < 6:
                    examples.append(f"set {i}: {name} {length} vs ours {ours.length}")
    for name, st in stats.items():
        t.add(
            name,
            st["n"],
            st["eq"],
            st["peer_bad"],
            st["ours_bad"],
            st["other"],
            statistics.median(st["t"]) * 1e3,
            statistics.median(st["tp"]) * 1e3,
        )
    t.notes += [
        "one query per polygon set; both times include building the graph (ours: merge, "
        "erosion, convex vertices; the search is lazy), so they compare one-shot planning.",
        "a disagreement counts as 'peer invalid' when the peer's path enters an obstacle "
        "(eroded by 1e-7 m) while ours does not and ours is longer.",
        *examples,
    ]
    return t


# --- grid baseline -------------------------------------------------------------------------------


def grid_astar(
    polys: list[Polygon], s: np.ndarray, g: np.ndarray, res: float
) -> tuple[float, float]:
    """8-connected A* between cell centres on a ``res`` grid; returns (length, seconds).

    A cell is blocked when its square meets an obstacle's interior, so every grid move (within
    two free cells) is feasible and so is the whole path start -> centres -> goal.
    """
    t0 = time.perf_counter()
    n = round(SIDE / res)
    xs = (np.arange(n) + 0.5) * res
    cx, cy = np.meshgrid(xs, xs)  # row = y, col = x
    cells = shapely.box(cx - res / 2, cy - res / 2, cx + res / 2, cy + res / 2)
    core = shapely.buffer(shapely.union_all(polys), -1e-9)
    shapely.prepare(core)
    blocked = shapely.intersects(core, cells)
    si = (int(s[1] // res), int(s[0] // res))
    gi = (int(g[1] // res), int(g[0] // res))
    if blocked[si] or blocked[gi]:
        return math.inf, time.perf_counter() - t0
    free = ~blocked
    steps = [(dr, dc, math.hypot(dr, dc) * res) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]
    steps = [st for st in steps if st[2] > 0]
    sq2 = math.sqrt(2.0) - 2.0

    def h(r: int, c: int) -> float:
        dr, dc = abs(r - gi[0]), abs(c - gi[1])
        return res * (dr + dc + sq2 * min(dr, dc))

    best = {si: 0.0}
    heap = [(h(*si), 0.0, si)]
    done = set()
    length = math.inf
    while heap:
        _, cost, node = heapq.heappop(heap)
        if node in done:
            continue
        done.add(node)
        if node == gi:
            length = cost
            break
        r, c = node
        for dr, dc, w in steps:
            rr, cc = r + dr, c + dc
            if 0 <= rr < n and 0 <= cc < n and free[rr, cc]:
                nc = cost + w
                if nc < best.get((rr, cc), math.inf):
                    best[(rr, cc)] = nc
                    heapq.heappush(heap, (nc + h(rr, cc), nc, (rr, cc)))
    if math.isfinite(length):
        cs = np.array([xs[si[1]], xs[si[0]]])
        cg = np.array([xs[gi[1]], xs[gi[0]]])
        length += float(np.linalg.norm(s - cs) + np.linalg.norm(g - cg))
    return length, time.perf_counter() - t0


def grid(quick: bool) -> Table:
    n_sets = 8 if quick else 50
    res = 0.05
    rng = np.random.default_rng(11)
    ratios, t_vis, t_grid = [], [], []
    longer = unreachable_grid = both_none = 0
    for _ in range(n_sets):
        polys = random_polygons(rng, int(rng.integers(2, 10)))
        obs = Obstacles(polys, bounds=(0, 0, SIDE, SIDE))
        s, g = _free_points(obs, rng, 0.1)
        t0 = time.perf_counter()
        ours = Obstacles(polys, bounds=(0, 0, SIDE, SIDE)).shortest_path(s, g)
        t_vis.append(time.perf_counter() - t0)
        length, tg = grid_astar(polys, s, g, res)
        t_grid.append(tg)
        if not ours.found:
            both_none += not math.isfinite(length)
            longer += math.isfinite(length)  # grid found one where we did not: a failure
            continue
        if not math.isfinite(length):
            unreachable_grid += 1
            continue
        ratios.append(length / ours.length)
        longer += ours.length > length * (1 + 1e-9)
    t = Table(
        "Visibility graph vs 8-connected grid A* (5 cm) on the same polygons",
        [
            "sets",
            "visibility longer",
            "grid finds no path",
            "neither",
            "ratio grid/vis median",
            "ratio max",
            "visibility median ms",
            "grid median ms",
        ],
    )
    t.add(
        n_sets,
        longer,
        unreachable_grid,
        both_none,
        statistics.median(ratios) if ratios else math.nan,
        max(ratios) if ratios else math.nan,
        statistics.median(t_vis) * 1e3,
        statistics.median(t_grid) * 1e3,
    )
    t.notes += [
        "grid time includes rasterising the polygons (40,000 cells) and a pure-Python A*; "
        "visibility time includes building the obstacles.",
        "'grid finds no path': the free corridor is narrower than the grid can represent.",
    ]
    return t


# --- issue 13: every query, relaxed ones included; explored space against the floor plan -------


def _explored_map(env: str, carve: bool | None = None, **params: Any) -> Any:
    """``HECKohonen(random_state=0, **params)`` fitted on a bundled log as ``hecmap train``
    fits it, with its explored space from the same log (what it stores): by default on the
    returns carved on their arcs (a wide-beam log, :func:`hecmap.arcs.training_points`);
    ``carve`` True / False forces carved / axis returns (``--carve`` / ``--no-carve``)."""
    from hecmap.arcs import record_returns, training_points
    from hecmap.explored import attach
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    log = load_log(env)
    points, carved = training_points(log, carve)
    model = record_returns(HECKohonen(random_state=0, **params).fit(points), carved)
    return attach(model, log)


def _points_in(region: Any, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` uniform random points inside a shapely region."""
    x0, y0, x1, y1 = region.bounds
    shapely.prepare(region)
    out: list[np.ndarray] = []
    while sum(len(o) for o in out) < count:
        pts = rng.uniform((x0, y0), (x1, y1), (4 * count, 2))
        out.append(pts[shapely.contains_xy(region, pts[:, 0], pts[:, 1])])
    return np.vstack(out)[:count]


def _query_rows(name: str, m: Any, count: int, check: int, seed: int) -> list[Any]:
    from hecmap.explored import explored_space

    inside = explored_space(m).buffer(-ROBOT_RADIUS, join_style="mitre")
    pts = _points_in(inside, 2 * count, np.random.default_rng(seed)).reshape(count, 2, 2)
    t0, c0 = time.perf_counter(), time.process_time()
    planner = Planner(m, ROBOT_RADIUS)
    planner.plan(pts[0, 0], pts[0, 1], 0.9)  # the first query builds what the planner keeps
    prepare = (time.perf_counter() - t0, time.process_time() - c0)
    times, cpu, bisect, relaxed_t, cold = [], [], [], [], []
    found = relaxed = equal = leave = 0
    for k, (s, g) in enumerate(pts):
        t0, c0 = time.perf_counter(), time.process_time()
        r = planner.plan(s, g, 0.9)
        dt = time.perf_counter() - t0
        cpu.append(time.process_time() - c0)
        times.append(dt)
        found += r.found
        relaxed += r.relaxed
        if r.relaxed:
            relaxed_t.append(dt)
        if r.found and len(r.path) > 1 and not inside.buffer(1e-6).covers(LineString(r.path)):
            leave += 1
        if k < check:
            t0 = time.perf_counter()
            one = plan(m, s, g, 0.9, ROBOT_RADIUS)  # one-shot: nothing kept between queries
            cold.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = plan(m, s, g, 0.9, ROBOT_RADIUS, relax="bisection")
            bisect.append(time.perf_counter() - t0)
            same = all(
                ref.found == x.found
                and (
                    not x.found
                    or (
                        abs(ref.confidence - x.confidence) <= 1e-3
                        and abs(ref.length - x.length) <= 1e-6 * ref.length
                    )
                )
                for x in (r, one)
            )
            equal += same
    ms = 1e3
    return [
        name,
        len(m.means_),
        len(times),
        found,
        relaxed,
        statistics.median(times) * ms,
        float(np.percentile(times, 99)) * ms,
        statistics.median(relaxed_t) * ms if relaxed_t else math.nan,
        max(times) * ms,
        statistics.median(cpu) * ms,
        float(np.percentile(cpu, 99)) * ms,
        f"{prepare[0] * ms:.0f} / {prepare[1] * ms:.0f}",
        statistics.median(cold) * ms,
        f"{equal}/{min(check, count)}",
        statistics.median(bisect) * ms,
        leave,
    ]


def queries(quick: bool) -> Table:
    t = Table(
        "Every query at p = 0.9, radius 0.2 m, in the explored space (relaxed ones included)",
        [
            "map",
            "nodes",
            "queries",
            "found",
            "relaxed",
            "median ms",
            "p99 ms",
            "relaxed median ms",
            "max ms",
            "median CPU ms",
            "p99 CPU ms",
            "first query ms (wall / CPU)",
            "one-shot plan() median ms",
            "equal to bisection",
            "bisection median ms",
            "leave explored",
        ],
    )
    room = _explored_map("room")
    big = _explored_map(
        "floor", n_nodes=500, mitosis=False, prune=False, epochs=20 if quick else 100
    )
    t.add(*_query_rows("room", room, 200, 60 if quick else 200, 21))
    t.add(*_query_rows("floor, 500 nodes", big, 40 if quick else 200, 15 if quick else 200, 22))
    t.notes += [
        "start and goal uniform in the map's explored space eroded by the robot radius; "
        "Planner(map, 0.2).plan(s, g, 0.9), one planner per map as the inspector keeps it (its "
        "first query, which builds the touching graph and the region, is timed apart and also "
        "counted in the columns): the exact relaxation (one closed-form threshold, one search "
        "among the unmerged node polygons). 'one-shot': plan(map, s, g, 0.9, 0.2), nothing kept. "
        "'equal': the planner's and the one-shot answer both have the same found, p within 1e-3 "
        "and length within 1e-6 relative as relax='bisection' (the reference, ~9 polygon "
        "rebuilds and merges).",
        "targets: room median < 5 ms, p99 < 20 ms; 500 nodes median < 50 ms, p99 < 150 ms. "
        f"Shared 2-core machine (load average {os.getloadavg()[0]:.1f} at the end): wall "
        "times are upper bounds, the CPU columns (process time of the same calls) less so.",
    ]
    return t


def _narrow_parts(free: Any, width: float) -> list[Any]:
    """Passages of the plan narrower than ``width`` (doorways among them): the free space a
    morphological closing of the walls by width/2 fills (mitred, so corners stay square)."""
    walls = box(*free.bounds).buffer(1.0, join_style="mitre").difference(free)
    closed = walls.buffer(width / 2, join_style="mitre").buffer(-width / 2, join_style="mitre")
    gaps = shapely.get_parts(free.intersection(closed).buffer(-0.02))
    return [g for g in gaps if g.area > 0.02]


#: Why a floor-plan pair gets no path, in the order they are tested (the first that applies).
WHY = (
    "start/goal outside the explored space",
    "start/goal inside a node at every p >= p_floor",
    "explored space splits them (no corridor)",
    "nodes close a passage the plan has open",
    "nodes close the way elsewhere",
)


def _why_no_path(
    r: Any, s: np.ndarray, g: np.ndarray, inner: Any, shapes: Any, r_floor: float, doors: list
) -> tuple[str, str]:
    """The class of a failed ground-truth query (one of :data:`WHY`) and a detail: the node
    pair (or node and explored-space edge) whose touching closes the way at the floor, and where."""
    if "outside the explored" in r.reason:
        return WHY[0], ""
    if "is inside node" in r.reason.split("either:")[-1]:
        return WHY[1], ""
    if inner is not None and not any(
        part.covers(Point(s)) and part.covers(Point(g)) for part in shapely.get_parts(inner)
    ):
        return WHY[2], ""
    th = shapes.threshold(s, g, r_floor)
    pt = Point(th.barrier_point)
    i, j = th.barrier_pair
    k = shapes.n_nodes
    pair = f"node {i} meets " + (f"node {j}" if j < k else "the explored space's edge")
    near = min(doors, key=lambda d: d.distance(pt)) if doors else None
    if near is not None and near.distance(pt) < 0.5:
        c = near.centroid
        return WHY[3], f"passage at ({c.x:.1f}, {c.y:.1f}): {pair} at ({pt.x:.2f}, {pt.y:.2f})"
    return WHY[4], f"at ({pt.x:.1f}, {pt.y:.1f}): {pair}"


def floor_plan_pairs(env: str, count: int, seed: int = 13) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` random start/goal pairs in a bundled plan's free space at least 0.25 m from any
    wall, that the free space connects for a robot of :data:`ROBOT_RADIUS` (issue 13)."""
    from hecmap.io.floorplan import load_plan

    free = load_plan(env).free
    clear = free.buffer(-0.25)
    robot = free.buffer(-ROBOT_RADIUS)
    parts = [g for g in shapely.get_parts(robot) if g.area > 0]
    rng = np.random.default_rng(seed)
    pairs: list[tuple[np.ndarray, np.ndarray]] = []
    while len(pairs) < count:
        s, g = _points_in(clear, 2, rng)
        if any(p.covers(Point(s)) and p.covers(Point(g)) for p in parts):
            pairs.append((s, g))
    return pairs


def _ground_truth_rows(
    env: str,
    count: int,
    carve: bool | None = None,
    floor_rows: list[list[Any]] | None = None,
    full: bool = True,
) -> tuple[list[list[Any]], list[str]]:
    """The rows and notes of :func:`ground_truth` for one environment (the default map, as
    ``hecmap train``: carved returns; ``carve`` True / False forces them); the relaxation-floor
    rows go to ``floor_rows`` (default the
    :func:`floors` table's). Without ``full`` only the stored explored space (stopped fans) is
    planned in, with no diagnostic and no relaxation floors."""
    from hecmap.contours import ring_parts
    from hecmap.explored import explored_space, swept_area
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan
    from hecmap.relaxation import ShapeSet

    m = _explored_map(env, carve)
    stopped = m.explored_
    uncut = swept_area(load_log(env))  # fans not stopped at grazing walls (the inspector's)
    free = load_plan(env).free
    clear = free.buffer(-0.25)
    pairs = floor_plan_pairs(env, count)
    margin = free.buffer(0.05)
    doors = _narrow_parts(free, 1.2)
    walls = free.boundary
    nodes = m.nodes_
    r_floor = float(nodes.radius(0.5))
    shape, grow = ring_parts(nodes, 16, "circumscribed", ROBOT_RADIUS)
    bare = ShapeSet(nodes.means, *ring_parts(nodes, 16, "circumscribed", 0.0), None, 1e-9)
    rows, notes = [], []
    spaces = (("stopped fans", stopped), ("uncut fans", uncut), ("no", None))
    for label, space in spaces if full else spaces[:1]:
        m.explored_ = space
        inner = (
            None if space is None else explored_space(m).buffer(-ROBOT_RADIUS, join_style="mitre")
        )
        shapes = ShapeSet(nodes.means, shape, grow, inner, 1e-9)
        found = leave = 0
        why: dict[str, int] = {}
        detail: dict[str, int] = {}
        covered: list[float] = []  # wall distance of the start/goal a node covers
        bare_free = 0
        planner = Planner(m, ROBOT_RADIUS, explored=space is not None)
        for s, g in pairs:
            r = planner.plan(s, g, 0.9)
            if r.found:
                found += 1
                leave += not margin.covers(LineString(r.path))
                continue
            key, more = _why_no_path(r, s, g, inner, shapes, r_floor, doors)
            why[key] = why.get(key, 0) + 1
            if more:
                detail[more] = detail.get(more, 0) + 1
            if key == WHY[1]:
                for x in (s, g):
                    if shapes.point_radii(x).min() <= r_floor:
                        covered.append(float(walls.distance(Point(x))))
                        bare_free += bool(bare.point_radii(x).min() > r_floor)
        rows.append(
            [
                env,
                label,
                len(pairs),
                found,
                f"{100 * found / len(pairs):.0f} %",
                leave,
                *(why.get(k, 0) for k in WHY),
            ]
        )
        tag = f"{env}, explored {label}"
        if covered:
            c = np.asarray(covered)
            notes.append(
                f"{tag}: the {len(c)} covered starts/goals lie {c.min():.2f}-{c.max():.2f} m "
                f"(median {np.median(c):.2f}) from the plan's walls, {np.mean(c < 0.5):.0%} "
                f"within 0.5 m; {bare_free} of them are outside every node's ungrown p = 0.5 "
                "contour (covered only by the 0.2 m growth)"
            )
        for k, v in sorted(detail.items(), key=lambda kv: -kv[1])[:4]:
            notes.append(f"{tag}: {v}x {k}")
        if space is not None:
            eroded = space.buffer(-ROBOT_RADIUS, join_style="mitre")
            notes.append(
                f"{tag}: eroded explored space outside the plan's free space (+5 cm) "
                f"{eroded.difference(margin).area:.3f} m2 (leaks through walls); free space "
                f"0.25 m from walls not in it {clear.difference(eroded).area:.3f} m2 of "
                f"{clear.area:.1f} (too tight)"
            )
    m.explored_ = stopped
    if not full:
        return rows, notes
    notes.append(_unbiased_note(env, m, free, pairs, margin))
    planner = Planner(m, ROBOT_RADIUS)
    for p_floor in FLOORS:
        found = leave = below = 0
        for s, g in pairs:
            r = planner.plan(s, g, 0.9, p_floor)
            if r.found:
                found += 1
                leave += not margin.covers(LineString(r.path))
                below += r.confidence < 0.5
        (_FLOOR_ROWS if floor_rows is None else floor_rows).append(
            [env, p_floor, len(pairs), found, f"{100 * found / len(pairs):.0f} %", below, leave]
        )
    return rows, notes


def _unbiased_note(env: str, m: Any, free: Any, pairs: list, margin: Any) -> str:
    """A diagnostic, not a planner option: the same pairs with every node mean that lies in
    the free space within 0.3 m of a wall moved onto the wall (the sonar's bias, returns in
    front of the surface, taken out with the plan's help): what a fit without that bias could
    reach."""
    from hecmap.nodes import Nodes

    n = m.nodes_
    pts = shapely.points(n.means)
    onto = shapely.get_coordinates(shapely.shortest_line(free.boundary, pts))[0::2]
    near = (np.hypot(*(onto - n.means).T) < 0.3) & shapely.contains_xy(free, *n.means.T)
    means = np.where(near[:, None], onto, n.means)
    moved = Nodes(means, n.covariances, n.counts, calibration=n.calibration, explored=m.explored_)
    planner = Planner(moved, ROBOT_RADIUS)
    found = leave = 0
    for s, g in pairs:
        r = planner.plan(s, g, 0.9)
        if r.found:
            found += 1
            leave += not margin.covers(LineString(r.path))
    return (
        f"{env}, diagnostic: the {int(near.sum())} node means within 0.3 m in front of a wall "
        f"moved onto it (stopped fans, p_floor 0.5): {found} pairs with a path "
        f"({100 * found / len(pairs):.0f} %), {leave} leaving the plan"
    )


#: Relaxation floors the ground-truth pairs are also planned with (0.5 is plan()'s default).
FLOORS = (0.5, 0.3, 0.2, 0.1)
_FLOOR_ROWS: list[list[Any]] = []


def floors(quick: bool) -> Table:
    """The ground-truth pairs (explored space on) with lower relaxation floors: what a lower
    floor would buy in found paths, and what it costs in paths through the plan's walls."""
    t = Table(
        "Floor-plan pairs against the relaxation floor (p = 0.9, radius 0.2 m, explored space on)",
        [
            "env",
            "p_floor",
            "pairs",
            "found",
            "pairs with a path",
            "relaxed below 0.5",
            "leave the plan's free space (+5 cm)",
        ],
    )
    for row in _FLOOR_ROWS:
        t.add(*row)
    t.notes.append(
        "same pairs and maps as the table above; plan(..., p_floor=...) with each floor. "
        "Lower floors free starts and goals that a wall node's grown contour covers, and open "
        "gaps between wall nodes; with the fans stopped at grazing walls no path then crosses "
        "a wall (with uncut fans the floor's paths crossed the y = 8.5 m wall: 5 at 0.2)."
    )
    return t


def ground_truth(quick: bool) -> Table:
    t = Table(
        "Paths against the floor plan (p = 0.9, radius 0.2 m, p_floor 0.5, default maps)",
        [
            "env",
            "explored",
            "pairs",
            "found",
            "pairs with a path",
            "leave the plan's free space (+5 cm)",
            *(f"no path: {k}" for k in WHY),
        ],
    )
    for env in ("room", "floor"):
        rows, notes = _ground_truth_rows(env, 300)
        for row in rows:
            t.add(*row)
        t.notes += notes
    t.notes += [
        "pairs: uniform in the plan's free space at least 0.25 m from any wall, that the plan's "
        "free space connects for a 0.2 m robot; the map is HECKohonen(random_state=0) on the "
        "bundled log's returns carved on their arcs (the default for a sonar log, as `hecmap "
        "train`: hecmap.arcs.training_points; bench_arcs has the axis rows). Explored "
        "'stopped fans': attach(model, log), the sonar fans' rays stopped at the nodes they "
        "graze (what `hecmap train` stores, and the inspector once a map is trained); 'uncut "
        "fans': swept_area(log) without the map (the inspector's until training ends); "
        "'no': explored=False. Targets: no path leaves the free space, >= 80 % of pairs get a "
        "path.",
        "no-path classes, the first that applies: the planner's reason names a start/goal "
        "outside the explored space (eroded by the robot radius); or inside a node's grown "
        "contour down to the floor p = 0.5; both inside the eroded explored space but in "
        "different parts of it; else the closed-form barrier at the floor (the two elements "
        "whose touching closes it, matched to the plan's passages narrower than 1.2 m).",
    ]
    return t


def run(quick: bool, data: Path) -> list[Table]:
    return [
        queries(quick),
        ground_truth(quick),
        floors(quick),
        replanning(quick),
        relaxation(quick),
        peers(quick),
        grid(quick),
    ]


if __name__ == "__main__":
    main_for(run)
