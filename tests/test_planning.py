"""Reduced visibility graph planning: known cases, properties over random polygons, relaxation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from fakes import map_of
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

from hecmap.nodes import Nodes, chi2_radius
from hecmap.planning import (
    Obstacles,
    Plan,
    bounds_polygon,
    plan,
    plan_summary,
    shortest_path,
)

SQRT2 = math.sqrt(2.0)


def assert_clear(path: np.ndarray, polygons, tol: float = 1e-7) -> None:
    """The path never enters any obstacle's interior deeper than ``tol``."""
    if not polygons:
        return
    core = shapely.buffer(shapely.union_all(polygons), -tol)
    assert not LineString(path).intersects(core)


# --- known cases ------------------------------------------------------------------------------


def test_square_obstacle_known_length() -> None:
    sq = box(-1, -1, 1, 1)
    r = shortest_path([sq], (-2, 0), (2, 0))
    assert r.found and r.reason == ""
    assert r.length == pytest.approx(2 + 2 * SQRT2, rel=1e-12)
    np.testing.assert_allclose(r.path[0], (-2, 0))
    np.testing.assert_allclose(r.path[-1], (2, 0))
    assert len(r.path) == 4
    assert_clear(r.path, [sq])


def test_straight_line_when_nothing_is_in_the_way() -> None:
    r = shortest_path([box(5, 5, 6, 6)], (0, 0), (3, 1))
    assert r.found and len(r.path) == 2 and r.length == pytest.approx(math.hypot(3, 1))
    empty = shortest_path([], (0, 0), (1, 1))
    assert empty.found and empty.length == pytest.approx(SQRT2)


def test_start_and_goal_on_the_boundary() -> None:
    sq = box(-1, -1, 1, 1)
    r = shortest_path([sq], (-1, 0), (1, 0))  # mid-edge to mid-edge, opposite sides
    assert r.found and r.length == pytest.approx(4.0, rel=1e-12)
    r = shortest_path([sq], (-1, -1), (1, 1))  # corner to corner
    assert r.found and r.length == pytest.approx(4.0, rel=1e-12)
    r = shortest_path([sq], (-1, 0.5), (-1, -0.5))  # along one edge
    assert r.found and r.length == pytest.approx(1.0) and len(r.path) == 2
    # computed in floating point: a boundary point a hair inside still counts as free
    tri = Polygon([(0, 0), (3, 0.1), (1, 2)])
    on_edge = np.array([0, 0]) + (1 / 3) * (np.array([3, 0.1]) - np.array([0, 0]))
    r = shortest_path([tri], on_edge, (1, 3))
    assert r.found
    assert_clear(r.path, [tri])


def test_corridor_with_a_door() -> None:
    walls = [box(-0.1, -5, 0.1, 1), box(-0.1, 2, 0.1, 5)]  # door at 1 <= y <= 2
    r = shortest_path(walls, (-3, 0), (3, 0), bounds=(-4, -5, 4, 5))
    expected = 2 * math.hypot(2.9, 1.0) + 0.2
    assert r.found and r.length == pytest.approx(expected, rel=1e-12)
    assert_clear(r.path, walls)
    shut = [box(-0.1, -5, 0.1, 5)]
    r = shortest_path(shut, (-3, 0), (3, 0), bounds=(-4, -5, 4, 5))
    assert not r.found and r.length == math.inf and r.path.shape == (0, 2)
    assert "different free regions" in r.reason


def test_collinear_vertices_are_harmless() -> None:
    # A square with extra vertices in the middle of every edge, and a wall of collinear boxes.
    sq = Polygon([(-1, -1), (0, -1), (1, -1), (1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0)])
    r = shortest_path([sq], (-2, 0), (2, 0))
    assert r.length == pytest.approx(2 + 2 * SQRT2, rel=1e-12)
    row = [box(i, 0, i + 1, 1) for i in range(5)]  # touching boxes, merged
    r = shortest_path(row, (-1, 0.5), (6, 0.5))
    assert r.length == pytest.approx(2 * math.hypot(1, 0.5) + 5, rel=1e-12)
    r = shortest_path(row, (-1, 1), (6, 1))  # exactly along the collinear top edge
    assert r.length == pytest.approx(7.0, rel=1e-12) and len(r.path) == 2


def test_pinch_point_between_touching_polygons_is_passable() -> None:
    a = box(-2, -2, 0, 0)
    b = box(0, 0, 2, 2)
    r = shortest_path([a, b], (-1, 1), (1, -1))
    assert r.found and r.length == pytest.approx(2 * SQRT2, rel=1e-12)


def test_holes_in_merged_polygons() -> None:
    ring = box(-3, -3, 3, 3).difference(box(-2, -2, 2, 2))  # a hole of free space inside
    pillar = box(-0.5, -0.5, 0.5, 0.5)
    inside = shortest_path([ring, pillar], (-1.5, 0), (1.5, 0))
    assert inside.found
    assert inside.length == pytest.approx(2 * math.hypot(1, 0.5) + 1, rel=1e-12)
    assert_clear(inside.path, [ring, pillar])
    # A vertex of the hole is concave from outside: a path inside must bend at hole corners.
    ell = Polygon(
        [(0, 0), (6, 0), (6, 6), (0, 6)], [[(1, 1), (5, 1), (5, 2), (2, 2), (2, 5), (1, 5)]]
    )
    r = shortest_path([ell], (4.5, 1.5), (1.5, 4.5))
    assert r.found
    assert r.length == pytest.approx(2 * math.hypot(0.5, 2.5), rel=1e-12)  # bends at (2, 2)
    np.testing.assert_allclose(r.path[1], (2, 2))
    out = shortest_path([ring], (0, 0), (5, 0))
    assert not out.found


def test_bounds_box_and_polygon() -> None:
    obstacle = box(-1, -2, 1, 1)
    free = shortest_path([obstacle], (-2, 0), (2, 0))
    assert free.length == pytest.approx(2 * SQRT2 + 2)  # over the top
    low = shortest_path([obstacle], (-2, 0), (2, 0), bounds=(-3, -2.5, 3, 0.5))
    assert low.length == pytest.approx(2 * math.hypot(1, 2) + 2)  # the top is out of bounds
    assert len(low.polygons) == 1 and low.polygons[0].equals(obstacle)  # bounds not included
    assert_clear(low.path, [obstacle])
    ell = [(0, 0), (4, 0), (4, 1), (1, 1), (1, 4), (0, 4)]
    r = shortest_path([], (3.5, 0.5), (0.5, 3.5), bounds=ell)
    assert r.length == pytest.approx(2 * math.hypot(2.5, 0.5), rel=1e-12)
    np.testing.assert_allclose(r.path[1], (1, 1))
    outside = shortest_path([], (5, 5), (0.5, 0.5), bounds=ell)
    assert not outside.found and "outside the bounds" in outside.reason
    far = shortest_path([], (0.5, 0.5), (500, 5), bounds=ell)  # beyond the padded outside
    assert not far.found and far.reason == "goal (500.000, 5.000) is outside the bounds"
    assert bounds_polygon("map", [box(0, 0, 1, 1), box(2, 3, 4, 5)]).bounds == (0, 0, 4, 5)
    with pytest.raises(ValueError, match="bounds"):
        bounds_polygon((1, 1, 0, 0))
    with pytest.raises(ValueError, match="bounds"):
        bounds_polygon("room")


def test_start_inside_an_obstacle_is_reported() -> None:
    r = shortest_path([box(-1, -1, 1, 1)], (0, 0), (3, 0))
    assert not r.found and "start (0.000, 0.000) is inside an obstacle" in r.reason
    r = shortest_path([box(-1, -1, 1, 1)], (3, 0), (0.5, 0.5))
    assert not r.found and r.reason.startswith("goal")


def test_segments_may_touch_but_not_cross_an_obstacle() -> None:
    def collides(a: object, b: object, polygons: list[Polygon]) -> list[bool]:
        seg = np.stack(np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float)), axis=-2)
        return Obstacles(polygons).collides_segments(seg.reshape(-1, 2, 2)).tolist()

    sq = [box(-1, -1, 1, 1)]
    assert collides((-2, 0), (2, 0), sq) == [True]
    assert collides((-2, 1), (2, 1), sq) == [False]  # along the top edge
    assert collides((-2, 2), (2, -2), [box(0, 0, 1, 1), box(-1, -1, 0, 0)]) == [False]
    assert collides((-1, -1), (1, 1), sq) == [True]  # a diagonal through the interior
    assert collides((-2, 0), (-1, 0), sq) == [False]  # ends on the boundary
    a = np.array([[-2.0, 0.0], [-2.0, 1.0], [-2.0, 3.0]])
    b = np.array([[2.0, 0.0], [2.0, 1.0], [2.0, -3.0]])
    assert collides(a, b, sq) == [True, False, True]
    assert collides((-2, 0), (2, 0), []) == [False]


# --- properties over random polygon sets -------------------------------------------------------


def random_obstacles(seed: int, k: int) -> list[Polygon]:
    rng = np.random.default_rng(seed)
    hulls = []
    for _ in range(k):
        c = rng.uniform(1, 9, 2)
        hulls.append(shapely.convex_hull(shapely.multipoints(c + rng.normal(0, 0.8, (6, 2)))))
    merged = shapely.union_all(hulls).intersection(box(0.2, 0.2, 9.8, 9.8))
    return [g for g in shapely.get_parts(merged) if isinstance(g, Polygon) and g.area > 1e-6]


def free_pair(obs: Obstacles, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed + 1)
    pts = rng.uniform(0, 10, (64, 2))
    ok = pts[~obs.blocked(pts)]
    assume(len(ok) >= 2)
    return ok[0], ok[1]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.integers(1, 9))
def test_paths_avoid_obstacles_and_are_no_shorter_than_a_line(seed: int, k: int) -> None:
    polys = random_obstacles(seed, k)
    obs = Obstacles(polys, bounds=(0, 0, 10, 10))
    s, g = free_pair(obs, seed)
    r = obs.shortest_path(s, g)
    if not r.found:
        assert not obs.connected(s, g) or "not connected" in r.reason
        return
    np.testing.assert_allclose(r.path[0], s)
    np.testing.assert_allclose(r.path[-1], g)
    assert r.length >= np.linalg.norm(g - s) - 1e-12
    assert_clear(r.path, polys)
    assert LineString(r.path).within(box(0, 0, 10, 10).buffer(1e-9))
    # Every inner waypoint is a convex obstacle vertex.
    if len(r.path) > 2:
        d = np.min(np.linalg.norm(r.path[1:-1, None, :] - obs.vertices[None], axis=2), axis=1)
        assert np.all(d == 0.0)


# The comparison with extremitypathfinder lives in ``benchmarks/bench_planning.py`` (``peers``:
# 30 random polygon sets with --quick, 240 in full, every disagreement classified): that peer
# pins numpy < 2, so it is in the bench extra only, and a test that cannot run where the suite
# runs would only ever skip.


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.integers(1, 6))
def test_agrees_with_pyvisgraph(seed: int, k: int) -> None:
    """An exact peer, pure Python (in the test extra, so this runs wherever the tests do)."""
    import pyvisgraph as vg

    polys = [Polygon(p.exterior) for p in random_obstacles(seed, k)]  # the peer takes no holes
    merged = shapely.union_all(polys)
    polys = [g for g in shapely.get_parts(merged) if isinstance(g, Polygon)]
    obs = Obstacles(polys)  # pyvisgraph plans in the unbounded plane
    s, g = free_pair(obs, seed)
    ours = obs.shortest_path(s, g)
    assert ours.found  # nothing encloses a free point in the unbounded plane
    assert_clear(ours.path, polys)
    graph = vg.VisGraph()
    graph.build(
        [[vg.Point(x, y) for x, y in np.asarray(p.exterior.coords)[:-1]] for p in polys],
        workers=1,
        status=False,
    )
    peer = np.array([(q.x, q.y) for q in graph.shortest_path(vg.Point(*s), vg.Point(*g))])
    peer_len = float(np.sum(np.linalg.norm(np.diff(peer, axis=0), axis=1)))
    if abs(ours.length - peer_len) > 1e-6 * peer_len:
        # Tolerated disagreements are the peer's faults, as in the benchmark's peer table.
        peer_cuts = LineString(peer).intersects(shapely.buffer(merged, -1e-7))
        assert peer_cuts or ours.length < peer_len, (ours.length, peer_len)


# --- planning on a map, confidence relaxation --------------------------------------------------


def gap_map() -> tuple[Nodes, float]:
    """Two nodes at (0, +-2) closing a door in the box |y| <= 2; blocked for p >= p_star."""
    m = map_of([[0, 2], [0, -2]], [np.diag([0.5, 1.0])] * 2)
    r_star = 2.0 * math.cos(math.pi / 16)  # circumscribed 16-gon vertex at r / cos(pi / 16)
    return m, 1.0 - math.exp(-(r_star**2) / 2.0)


def test_plan_on_a_map_at_the_requested_confidence() -> None:
    m = map_of([[0, 0]], [np.eye(2)])
    r = plan(m, (-5, 0), (5, 0), p=0.9)
    assert isinstance(r, Plan) and r.found and not r.relaxed and r.reason == ""
    assert r.confidence == 0.9 and r.requested == 0.9
    assert 10.0 < r.length < 10.0 + 2 * chi2_radius(0.9)
    assert r.graph_nodes > 2 and r.graph_edges > 0 and r.seconds > 0
    assert_clear(r.path, list(r.polygons))
    wide = plan(m, (-5, 0), (5, 0), p=0.9, robot_radius=0.5)
    assert wide.length > r.length
    from hecmap.contours import path_polygons

    given_polys = plan(m, (-5, 0), (5, 0), p=0.9, polygons=path_polygons(m, 0.9))
    assert given_polys.length == r.length
    summary = plan_summary(r)
    assert summary["found"] and summary["length"] == pytest.approx(r.length)


def test_relaxation_returns_the_highest_feasible_p_within_tolerance() -> None:
    m, p_star = gap_map()
    assert 0.85 < p_star < 0.86
    r = plan(m, (-2, 0), (2, 0), p=0.9, bounds=(-3, -2, 3, 2), p_floor=0.5, p_tol=1e-3)
    assert r.found and r.relaxed
    assert p_star - 1e-3 <= r.confidence < p_star
    assert "relaxed to p=" in r.reason and "different free regions" in r.reason
    assert r.length == pytest.approx(4.0, rel=1e-9)  # straight through the door
    fine = plan(m, (-2, 0), (2, 0), p=0.9, bounds=(-3, -2, 3, 2), p_tol=1e-5)
    assert p_star - 1e-5 <= fine.confidence < p_star
    # Below p_star no relaxation is needed.
    ok = plan(m, (-2, 0), (2, 0), p=0.8, bounds=(-3, -2, 3, 2))
    assert ok.found and not ok.relaxed and ok.confidence == 0.8


def test_no_path_above_the_floor_says_why() -> None:
    m, _ = gap_map()
    r = plan(m, (-2, 0), (2, 0), p=0.95, bounds=(-3, -2, 3, 2), p_floor=0.9)
    assert not r.found and r.path.shape == (0, 2) and math.isinf(r.length)
    assert "floor p=0.9" in r.reason


def test_start_inside_a_node_names_it_and_its_free_confidence() -> None:
    m = map_of([[10, 10], [0, 0]], [np.eye(2), np.eye(2)])
    r = plan(m, (0, 0.5), (5, 0), p=0.9)
    # The circumscribed polygon's boundary passes (0, 0.5) when r(p) / cos(pi/16) = 0.5.
    r_free = 0.5 * math.cos(math.pi / 16)
    p_free = 1 - math.exp(-(r_free**2) / 2)
    assert not r.found
    assert "start (0.000, 0.500) is inside node 1 (free below p=" in r.reason
    q = float(r.reason.split("free below p=")[1].split(")")[0])
    assert q == pytest.approx(p_free, abs=2e-4)
    low = plan(m, (0, 0.5), (5, 0), p=0.9, p_floor=0.05)
    assert low.found and low.relaxed and p_free - 1e-3 <= low.confidence < p_free
    assert "inside node 1" in low.reason


def test_plan_validates_its_inputs() -> None:
    m = map_of([[0, 0]], [np.eye(2)])
    with pytest.raises(ValueError, match="confidence"):
        plan(m, (0, 5), (5, 0), p=1.0)
    with pytest.raises(ValueError, match="p_floor"):
        plan(m, (0, 5), (5, 0), p=0.6, p_floor=0.7)
    with pytest.raises(ValueError, match="start"):
        plan(m, (math.nan, 5), (5, 0))
    with pytest.raises(ValueError, match="2-D"):
        plan(
            Nodes(np.zeros((1, 3)), np.eye(3)[None], np.ones(1)),
            (0, 5),
            (5, 0),
        )


# --- CLI on a bundled environment's map --------------------------------------------------------


@pytest.fixture(scope="module")
def room_map(tmp_path_factory):
    """The bundled room's map (fitted once) and two free, connected points on it."""
    from hecmap.io import load_log
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    points = load_log("room").points()
    model = HECKohonen(random_state=0).fit(points)
    path = tmp_path_factory.mktemp("maps") / "room.map"
    save_map(model, path, source="room")
    from hecmap.contours import path_polygons

    obs = Obstacles(path_polygons(model, 0.9), merged=True)
    rng = np.random.default_rng(0)
    lo, hi = points.min(axis=0), points.max(axis=0)
    for _ in range(5000):
        s, g = rng.uniform(lo, hi, (2, 2))
        if np.linalg.norm(s - g) > 2.0 and obs.connected(s, g):
            return path, model, s, g
    raise AssertionError("no free pair found on the room map")


def test_cli_plan_json_and_geojson(room_map, tmp_path, capsys) -> None:
    import json

    from hecmap.cli import main

    path, model, s, g = room_map
    out = tmp_path / "plan.geojson"
    argv = ["plan", str(path), f"--start={s[0]},{s[1]}", f"--goal={g[0]},{g[1]}"]
    assert main([*argv, "--json", "--geojson", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    direct = plan(model, s, g, p=0.9)
    assert res["found"] and res["confidence"] == 0.9 and not res["relaxed"]
    assert res["length"] == pytest.approx(direct.length, rel=1e-12)
    assert res["length"] >= np.linalg.norm(g - s)
    np.testing.assert_allclose(res["path"], direct.path)
    doc = json.loads(out.read_text())
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("path") == 1 and kinds.count("obstacle") == len(direct.polygons)
    # The text form prints the length and one waypoint per line.
    assert main([*argv, "--confidence", "0.9"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith(f"length {direct.length:.3f} m at confidence 0.9")
    assert len(lines) == 1 + len(direct.path)


def test_cli_plan_user_errors(room_map, capsys) -> None:
    from hecmap.cli import main

    path, _, s, g = room_map
    good = [f"--start={s[0]},{s[1]}", f"--goal={g[0]},{g[1]}"]
    assert main(["plan", str(path), "--start", "1", "--goal", "2,2"]) == 2
    assert "--start needs 2" in capsys.readouterr().err
    assert main(["plan", str(path), *good, "--confidence", "1.5"]) == 2
    assert "--confidence must be in (0, 1)" in capsys.readouterr().err
    assert main(["plan", str(path) + ".missing", *good]) == 2
    assert "hecmap: error:" in capsys.readouterr().err
    # Start deep inside a node: no path, exit status 1, the node named.
    k = int(np.argmax(room_map[1].counts_))
    m = room_map[1].means_[k]
    assert main(["plan", str(path), f"--start={m[0]},{m[1]}", good[1]]) == 1
    assert "is inside node" in capsys.readouterr().out


def brute_force_length(polys: list[Polygon], s: np.ndarray, g: np.ndarray) -> float:
    """Dijkstra on the full visibility graph of all ring vertices, edges checked one by one."""
    from scipy.sparse.csgraph import dijkstra

    if np.array_equal(s, g):
        return 0.0
    union = shapely.union_all(polys)
    core = shapely.buffer(union, -1e-9)
    rings = shapely.get_rings(shapely.get_parts(union))
    verts = np.unique(shapely.get_coordinates(rings), axis=0)
    pts = np.vstack([s, g, verts])
    n = len(pts)
    w = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            d = float(np.linalg.norm(pts[i] - pts[j]))
            if d == 0.0 or not LineString([pts[i], pts[j]]).intersects(core):
                w[i, j] = w[j, i] = max(d, 1e-300)
    return float(dijkstra(w, indices=0)[1])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(st.integers(0, 7), st.integers(0, 7), st.integers(1, 3), st.integers(1, 3)),
        min_size=1,
        max_size=6,
    ),
    st.tuples(st.integers(0, 16), st.integers(0, 16), st.integers(0, 16), st.integers(0, 16)),
)
def test_degenerate_grid_boxes_match_brute_force(boxes, ends) -> None:
    """Touching boxes, collinear edges, start/goal on vertices and edges (half-integer points)."""
    polys = [box(x, y, x + w, y + h) for x, y, w, h in boxes]
    s = np.array(ends[:2], dtype=float) / 2
    g = np.array(ends[2:], dtype=float) / 2
    obs = Obstacles(polys)
    assume(not obs.blocked(np.stack([s, g])).any())
    r = obs.shortest_path(s, g)
    expected = brute_force_length(polys, s, g)
    if math.isinf(expected):
        assert not r.found
        return
    assert r.found, r.reason
    assert r.length == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert_clear(r.path, polys, tol=1e-8)


def test_bounds_keep_the_robot_body_inside() -> None:
    empty = map_of(np.zeros((0, 2)), np.zeros((0, 2, 2)))
    ell = [(0, 0), (6, 0), (6, 2), (2, 2), (2, 6), (0, 6)]
    r = plan(empty, (5, 1), (1, 5), robot_radius=0.5, bounds=ell)
    assert r.found
    np.testing.assert_allclose(r.path[1], (1.5, 1.5))  # the inner corner, eroded by 0.5 m
    assert r.length == pytest.approx(2 * math.hypot(3.5, 0.5), rel=1e-12)
    near_wall = plan(empty, (0.2, 1), (5, 1), robot_radius=0.5, bounds=ell)
    assert not near_wall.found and "outside the bounds" in near_wall.reason
    with pytest.raises(ValueError, match="no room for a robot"):
        plan(empty, (1, 1), (5, 1), robot_radius=3.0, bounds=ell)
