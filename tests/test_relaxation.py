"""The exact relaxation (one closed-form threshold) agrees with the reference bisection."""

from __future__ import annotations

import math
import warnings
from functools import lru_cache

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from hecmap.contours import path_polygons, ring_parts
from hecmap.nodes import Nodes
from hecmap.planning import Obstacles, Planner, plan
from hecmap.relaxation import ShapeSet

warnings.filterwarnings("ignore", message="this map has no explored space")


def _same(a, b) -> None:
    """The two plans agree: found, confidence within 1e-3, length within 1e-6 relative."""
    assert a.found == b.found, (a.reason, b.reason)
    if a.found:
        assert abs(a.confidence - b.confidence) <= 1e-3, (a.confidence, b.confidence)
        assert a.length == pytest.approx(b.length, rel=1e-6), (a.reason, b.reason)
        assert a.relaxed == b.relaxed


def _random_map(seed: int, k: int) -> Nodes:
    rng = np.random.default_rng(seed)
    means = rng.uniform(0.0, 6.0, (k, 2))
    angles = rng.uniform(0, math.pi, k)
    sig = rng.uniform(0.03, 0.5, (k, 2))
    rot = np.stack(
        [np.cos(angles), -np.sin(angles), np.sin(angles), np.cos(angles)], axis=1
    ).reshape(k, 2, 2)
    covs = rot @ (sig[:, :, None] ** 2 * np.eye(2)) @ rot.transpose(0, 2, 1)
    return Nodes(means, covs, np.full(k, 50))


@given(
    seed=st.integers(0, 10_000),
    k=st.integers(1, 30),
    xy=st.lists(st.floats(-0.5, 6.5), min_size=4, max_size=4),
    p=st.floats(0.55, 0.99),
    radius=st.sampled_from([0.0, 0.1, 0.25]),
    bounds=st.sampled_from([None, "map", (-0.5, -0.5, 6.5, 6.5)]),
)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_exact_relaxation_equals_bisection(seed, k, xy, p, radius, bounds) -> None:
    m = _random_map(seed, k)
    s, g = np.array(xy[:2]), np.array(xy[2:])
    args = dict(p=p, robot_radius=radius, bounds=bounds, explored=False)
    try:
        ref = plan(m, s, g, relax="bisection", **args)
    except ValueError as exc:  # bounds leave no room: both must refuse
        with pytest.raises(ValueError, match=str(exc)[:20]):
            plan(m, s, g, **args)
        return
    _same(plan(m, s, g, **args), ref)


@lru_cache(maxsize=1)
def _room():
    from hecmap.explored import attach
    from hecmap.io import load_log
    from hecmap.model import HECKohonen

    log = load_log("room")
    return attach(HECKohonen(random_state=0).fit(log.points()), log)


@given(xy=st.lists(st.floats(-0.5, 8.5), min_size=4, max_size=4), p=st.floats(0.6, 0.97))
@settings(max_examples=60, deadline=None)
def test_exact_relaxation_equals_bisection_on_the_room(xy, p) -> None:
    """The bundled room's map, inside its explored space and without it."""
    m = _room()
    s, g = np.array(xy[:2]), np.array(xy[2:])
    for explored in (True, False):
        args = dict(p=p, robot_radius=0.2, explored=explored)
        _same(plan(m, s, g, **args), plan(m, s, g, relax="bisection", **args))


def test_touching_radius_is_where_two_polygons_stop_touching() -> None:
    m = _random_map(5, 12)
    nodes = m
    shape, grow = ring_parts(nodes, 16, "circumscribed", 0.15)
    shapes = ShapeSet(nodes.means, shape, grow)
    pairs = shapes._pairs(3.0)
    tau, w = shapes.touching_radii(pairs)
    assert len(pairs) > 0
    for (i, j), t in zip(pairs.tolist(), tau.tolist(), strict=True):
        if not 0.05 < t < 3.0:
            continue

        def poly(k: int, r: float) -> shapely.Polygon:
            return shapely.Polygon(nodes.means[k] + r * shape[k] + grow[k])

        assert poly(i, t + 1e-6).intersects(poly(j, t + 1e-6))
        assert not poly(i, t - 1e-6).intersects(poly(j, t - 1e-6))
    hold = (shapes.element_radii(pairs[:, 0], w) <= np.maximum(tau, 0) + 1e-9) & (
        shapes.element_radii(pairs[:, 1], w) <= np.maximum(tau, 0) + 1e-9
    )
    assert hold.mean() > 0.9  # the touching points (ties between parallel edges excepted)


def test_point_radius_matches_the_polygons() -> None:
    m = _random_map(9, 8)
    nodes = m
    shape, grow = ring_parts(nodes, 16, "circumscribed", 0.2)
    shapes = ShapeSet(nodes.means, shape, grow)
    x = nodes.means[0] + np.array([0.3, -0.2])
    radii = shapes.point_radii(x)
    for k, r in enumerate(radii.tolist()):
        if r <= 0.01:
            continue
        inside = shapely.Polygon(nodes.means[k] + (r + 1e-7) * shape[k] + grow[k])
        outside = shapely.Polygon(nodes.means[k] + (r - 1e-7) * shape[k] + grow[k])
        assert inside.intersects(shapely.Point(x)) and not outside.intersects(shapely.Point(x))


def test_a_ring_of_nodes_is_a_barrier_until_it_opens() -> None:
    """Eight nodes in a ring around the start: the goal outside is reachable only once the
    ring's gaps open, at the pair radius the closed form predicts."""
    angles = np.linspace(0, 2 * math.pi, 8, endpoint=False)
    means = 1.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    covs = np.repeat((0.15**2 * np.eye(2))[None], 8, axis=0)
    m = Nodes(means, covs, np.full(len(means), 50))
    r = plan(m, (0, 0), (3, 0), p=0.95, robot_radius=0.1, explored=False)
    ref = plan(m, (0, 0), (3, 0), p=0.95, robot_radius=0.1, explored=False, relax="bisection")
    assert r.relaxed and r.found and "different free regions" in r.reason
    _same(r, ref)
    obs = Obstacles(path_polygons(m, r.confidence + 2e-3, 0.1), merged=True)
    assert not obs.connected((0, 0), (3, 0))  # just above the answer the ring is closed


def test_confidence_inverts_radius() -> None:
    nodes = Nodes(np.zeros((1, 2)), np.eye(2)[None], np.ones(1))
    p = np.array([0.01, 0.5, 0.9, 0.999])
    np.testing.assert_allclose(nodes.confidence(nodes.radius(p)), p, rtol=1e-12)
    assert nodes.confidence(0.0) == 0.0


@given(
    seed=st.integers(0, 10_000),
    queries=st.lists(
        st.tuples(st.lists(st.floats(-0.5, 6.5), min_size=4, max_size=4), st.floats(0.55, 0.99)),
        min_size=2,
        max_size=6,
    ),
    radius=st.sampled_from([0.0, 0.1, 0.25]),
)
@example(  # a start and goal a denormal apart (the crossing test overflowed)
    seed=0,
    queries=[([0.0, 0.0, 0.0, 0.0], 0.75), ([0.0, 0.0, 0.0, 1.1125369292536007e-308], 0.75)],
    radius=0.0,
)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_a_planner_answers_a_sequence_of_queries_like_one_shot_plans(seed, queries, radius):
    """What a Planner keeps between queries (the touching graph, rebuilt for a higher p; the
    obstacles of recent confidences) never changes an answer: each equals plan() and the
    bisection."""
    m = _random_map(seed, 12)
    planner = Planner(m, radius, (-0.5, -0.5, 6.5, 6.5), explored=False)
    for xy, p in queries:
        s, g = np.array(xy[:2]), np.array(xy[2:])
        args = dict(p=p, robot_radius=radius, bounds=(-0.5, -0.5, 6.5, 6.5), explored=False)
        got = planner.plan(s, g, p)
        _same(got, plan(m, s, g, **args))
        _same(got, plan(m, s, g, relax="bisection", **args))


def test_a_planner_on_the_room_keeps_the_explored_space_and_the_polygons() -> None:
    m = _room()
    planner = Planner(m, 0.2)
    first = planner.plan((1.2, 1.2), (6.6, 4.9), 0.9)
    again = planner.plan((1.2, 1.2), (6.6, 4.9), 0.9)
    assert first.found and first.explored and again.length == first.length
    merged = path_polygons(m, first.confidence, 0.2)
    assert len(first.polygons) == len(merged)  # merged on demand, as path_polygons merges
    assert sum(p.area for p in first.polygons) == pytest.approx(sum(p.area for p in merged))
