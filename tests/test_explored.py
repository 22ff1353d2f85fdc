"""Explored space: swept by the beams, carried by the map, kept by the planner."""

from __future__ import annotations

import json
import math
import struct
import warnings
import zlib
from functools import lru_cache

import numpy as np
import pytest
import shapely
from fakes import scan_log
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box

from hecmap.errors import MapFileError
from hecmap.explored import (
    CONE_FRACTION,
    UnexploredWarning,
    attach,
    explored_space,
    from_arrays,
    swept_area,
    to_arrays,
)
from hecmap.io import load_log
from hecmap.io.exports import polygons_geojson
from hecmap.io.mapfile import MAGIC, decode_map, encode_map, load_map, save_map
from hecmap.model import HECKohonen
from hecmap.nodes import Nodes
from hecmap.planning import plan


def _Explored(region: shapely.Geometry) -> Nodes:
    """A map with no nodes whose explored space is ``region``."""
    return Nodes(
        np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, dtype=np.int64), explored=region
    )


@lru_cache(maxsize=1)
def _room() -> HECKohonen:
    log = load_log("room")
    return attach(HECKohonen(random_state=0).fit(log.points()), log)


def test_a_sonar_reading_sweeps_its_cone_up_to_the_range() -> None:
    log = scan_log([2.0, 3.0], [0.0, math.pi / 2], beam_deg=30.0)
    area = swept_area(log, tolerance=1e-3)
    assert area is not None
    assert area.covers(Point(1.9, 0.0)) and area.covers(Point(0.0, 2.9))
    assert area.covers(Point(1.8 * math.cos(0.2), 1.8 * math.sin(0.2)))  # inside the cone
    assert not area.covers(Point(2.2, 0.0))  # beyond the range
    assert not area.covers(Point(1.5 * math.cos(0.3), 1.5 * math.sin(0.3)))  # outside the cone
    # The 3 m cone's outer quarters reach only the neighbour's 2 m; its central half all 3 m.
    beyond = (math.pi / 2 - 0.2, math.pi / 2 + 0.2)
    assert not any(area.covers(Point(2.5 * math.cos(a), 2.5 * math.sin(a))) for a in beyond)
    cone = math.radians(30)
    exact = (
        cone / 2 * 2.0**2
        + CONE_FRACTION * cone / 2 * 3.0**2
        + (1 - CONE_FRACTION) * cone / 2 * 2.0**2
    )
    assert 0.95 * exact < area.area <= exact


def _node(mean: tuple[float, float], sx: float, sy: float) -> Nodes:
    """One axis-aligned node (standard deviations sx along x, sy along y)."""
    return Nodes(np.array([mean]), np.array([np.diag([sx**2, sy**2])]), np.array([50]))


def test_a_fan_stops_at_a_wall_it_grazes_but_not_at_a_phantom_it_crosses_squarely() -> None:
    # A beam along +x from 0.5 m below a wall at y = 1 reports a far return (8 m): its central
    # half-cone's upper edge (6.25 degrees) crosses the wall from x = 4.6 m on, unseen.
    log = scan_log([8.0], [0.0], pose=(0.0, 0.5, 0.0), max_range=10.0)
    behind = Point(7.85, 1.25)  # beyond the wall, inside the uncut fan
    assert swept_area(log, tolerance=1e-3).covers(behind)
    wall = _node((5.0, 1.0), 1.0, 0.05)  # the wall's node, elongated along it
    cut = swept_area(log, tolerance=1e-3, surfaces=wall)
    assert cut is not None and not cut.covers(behind)
    assert cut.covers(Point(3.0, 0.6)) and cut.covers(Point(7.5, 0.5))  # the corridor stays
    # An arc across the beam (a phantom from corner echoes) is crossed squarely: a surface
    # there would have echoed, so the fan passes; a round node has no direction and stops it.
    beyond = Point(6.0, 0.5)
    across = swept_area(log, tolerance=1e-3, surfaces=_node((3.0, 0.5), 0.03, 0.3))
    assert across is not None and across.covers(beyond)
    blob = swept_area(log, tolerance=1e-3, surfaces=_node((3.0, 0.5), 0.1, 0.1))
    assert blob is not None and not blob.covers(beyond) and blob.covers(Point(2.0, 0.5))
    # A ray that ends inside the node (its own return) is not stopped.
    own = swept_area(scan_log([3.0], [0.0], max_range=10.0), 1e-3, _node((3.0, 0.0), 0.1, 0.1))
    assert own is not None and own.covers(Point(2.9, 0.0))


@given(
    xy=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4)), min_size=1, max_size=6),
    sig=st.lists(st.tuples(st.floats(0.02, 0.8), st.floats(0.02, 0.8)), min_size=6, max_size=6),
    ranges=st.lists(st.floats(0.3, 5.5), min_size=8, max_size=8),
)
@settings(max_examples=40, deadline=None)
def test_stopping_fans_only_ever_takes_space_away(xy, sig, ranges) -> None:
    log = scan_log(ranges, np.linspace(0.0, 2 * math.pi, 8, endpoint=False), beam_deg=30.0)
    k = len(xy)
    nodes = Nodes(
        np.array(xy, dtype=float),
        np.array([np.diag([a * a, b * b]) for a, b in sig[:k]]),
        np.full(k, 20),
    )
    uncut = swept_area(log, tolerance=1e-3)
    cut = swept_area(log, tolerance=1e-3, surfaces=nodes)
    assert uncut is not None
    if cut is not None:
        assert cut.difference(uncut.buffer(2e-3)).area < 1e-9


def test_no_return_readings_and_point_logs_explore_nothing() -> None:
    assert swept_area(scan_log([6.0, 7.0], [0.0, 1.0], max_range=6.0)) is None
    log = scan_log([1.0, 1.0, 1.0], [0.0, 0.01, 0.02], beam_deg=0.0)  # a laser: rays tile a fan
    fan = swept_area(log, tolerance=1e-4)
    assert fan is not None and fan.covers(Point(0.9 * math.cos(0.01), 0.9 * math.sin(0.01)))


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(0.3, 5.0), min_size=2, max_size=400),
    st.floats(0.2, 2.0),
    st.floats(-math.pi, math.pi),
    st.integers(0, 3),
)
def test_a_laser_scan_sweeps_the_union_of_its_rays(
    ranges: list[float], spacing_deg: float, heading: float, gaps: int
) -> None:
    """One fan per run of rays that tile each other (past a full turn, and with gaps where
    rays are missing) covers exactly what the rays' sectors cover one by one."""
    from hecmap.explored import _beam_widths, sectors

    n = len(ranges)
    bearing = np.radians(spacing_deg) * (np.arange(n) - n / 2)
    keep = np.ones(n, dtype=bool)
    keep[np.linspace(0, n - 1, gaps + 2).astype(int)[1:-1]] = False  # missing rays
    bearing = np.mod(bearing[keep] + math.pi, 2 * math.pi) - math.pi
    log = scan_log(np.asarray(ranges)[keep], bearing, pose=(1.0, -2.0, heading), beam_deg=0.0)
    fan = swept_area(log, tolerance=1e-6)
    width = _beam_widths(log)
    if not np.any(width > 0):  # a lone ray has no spacing, so no width
        assert fan is None
        return
    rays = shapely.polygons(sectors(log.pose, log.range, log.bearing, log.offset, width)[width > 0])
    one_by_one = shapely.union_all(rays[shapely.is_valid(rays)])
    assert fan is not None and fan.is_valid
    assert fan.symmetric_difference(one_by_one).area < 1e-6 * max(one_by_one.area, 1.0)


def test_the_room_log_explores_the_room() -> None:
    from hecmap.io.floorplan import load_plan

    space = _room().explored_
    free = load_plan("room").free
    assert space.area > 0.9 * free.area
    assert free.difference(space).area < 0.03 * free.area  # the sensor saw (almost) all of it
    assert len(shapely.get_coordinates(space)) < 1000  # compact


def test_the_floor_explored_space_stays_out_of_its_walls() -> None:
    """Beams along the corridor graze its walls and report its far end: stopped at the wall
    nodes, the explored space (eroded by a 0.2 m robot) no longer runs through the walls."""
    from hecmap.io.floorplan import load_plan

    log = load_log("floor")
    model = attach(HECKohonen(random_state=0).fit(log.points()), log)
    free = load_plan("floor").free
    inner = model.explored_.buffer(-0.2, join_style="mitre")
    assert inner.difference(free.buffer(0.05)).area < 0.15  # 0.79 m2 with uncut fans
    assert free.buffer(-0.25).difference(inner).area < 0.01 * free.area  # still all seen


def test_explored_space_round_trips_through_the_map_file(tmp_path) -> None:
    model = _room()
    out = save_map(model, tmp_path / "room.map")
    back = load_map(out)
    assert back.explored_.equals_exact(model.explored_, 1e-12)
    assert explored_space(back) is back.explored_


def test_a_version_1_file_loads_without_explored_space(tmp_path) -> None:
    model = HECKohonen(random_state=0, epochs=3).fit(load_log("room").points())
    data = encode_map(model)
    body = zlib.decompress(data[len(MAGIC) :])
    (n,) = struct.unpack("<I", body[:4])
    head = json.loads(body[4 : 4 + n])
    head["version"] = 1
    raw = json.dumps(head).encode()
    v1 = MAGIC + zlib.compress(struct.pack("<I", len(raw)) + raw + body[4 + n :])
    back = decode_map(v1)
    assert back.explored_ is None
    with pytest.warns(UnexploredWarning, match="no explored space"):
        r = plan(back, (1.0, 1.0), (6.0, 4.0), robot_radius=0.2)
    assert not r.explored


def test_a_broken_explored_section_names_the_field(tmp_path) -> None:
    model = _room()
    arrays = to_arrays(model.explored_)
    with pytest.raises(ValueError, match="offsets"):
        from_arrays(arrays["explored_coords_"], arrays["explored_rings_"][:-1], [0, 1])
    clone = HECKohonen(random_state=0, epochs=3).fit(load_log("room").points())
    clone.explored_ = model.explored_
    data = encode_map(clone)
    body = bytearray(zlib.decompress(data[len(MAGIC) :]))
    (n,) = struct.unpack("<I", body[:4])
    head = json.loads(body[4 : 4 + n])
    entry = next(a for a in head["arrays"] if a["name"] == "explored_coords_")
    start = 4 + n + entry["offset"]
    body[start : start + 8] = struct.pack("<d", math.nan)
    with pytest.raises(MapFileError, match="explored"):
        decode_map(MAGIC + zlib.compress(bytes(body)))


def test_update_grows_the_explored_space() -> None:
    model = HECKohonen(random_state=0, epochs=3).fit(load_log("room").points())
    first = scan_log([1.0] * 4, [0.0, 1.6, 3.1, 4.7], pose=(2.0, 2.0, 0.0))
    model.update(first.points(), explored=first)
    area = model.explored_.area
    more = scan_log([1.0] * 4, [0.0, 1.6, 3.1, 4.7], pose=(5.0, 3.0, 0.0))
    model.update(more.points(), explored=more)
    assert model.explored_.area == pytest.approx(2 * area, rel=1e-6)
    assert model.explored_.covers(Point(5.5, 3.0))


def test_update_stops_the_new_fans_at_the_maps_grazing_surfaces() -> None:
    log = load_log("room")
    ids = np.unique(log.scan)
    first = log.subset(log.scan < ids[len(ids) // 2])
    second = log.subset(log.scan >= ids[len(ids) // 2])
    model = attach(HECKohonen(random_state=0).fit(first.points()), first)
    before = model.explored_
    model.update(second.points(), explored=second)
    want = swept_area(second, surfaces=model)
    uncut = swept_area(second)
    assert want is not None and uncut is not None
    grown = model.explored_.buffer(0.03)  # the union is simplified by 2 cm
    assert want.difference(grown).area < 1e-6  # the stopped fans are grown in ...
    assert uncut.difference(grown).area > 0.05  # ... not the uncut ones (grazing rays stopped)
    assert before.difference(grown).area < 1e-6


def test_planning_refuses_a_goal_outside_the_explored_space() -> None:
    m = _Explored(box(0, 0, 4, 4))
    r = plan(m, (1, 1), (6, 1), robot_radius=0.2)
    assert not r.found and r.reason == "goal (6.000, 1.000) is outside the explored space"
    near_edge = plan(m, (0.1, 1), (2, 2), robot_radius=0.2)  # the body would stick out
    assert not near_edge.found and "start (0.100, 1.000) is outside the explored space" in (
        near_edge.reason
    )
    ok = plan(m, (1, 1), (3, 3), robot_radius=0.2)
    assert ok.found and ok.explored
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnexploredWarning)
        assert plan(m, (1, 1), (6, 1), robot_radius=0.2, explored=False).found


def test_an_l_shaped_explored_space_bends_the_path() -> None:
    m = _Explored(shapely.Polygon([(0, 0), (6, 0), (6, 2), (2, 2), (2, 6), (0, 6)]))
    r = plan(m, (5, 1), (1, 5), robot_radius=0.5)
    assert r.found
    np.testing.assert_allclose(r.path[1], (1.5, 1.5))  # the inner corner, eroded by 0.5 m
    assert r.length == pytest.approx(2 * math.hypot(3.5, 0.5), rel=1e-12)


@given(xy=st.lists(st.floats(0.0, 8.5), min_size=4, max_size=4), p=st.floats(0.6, 0.97))
@settings(max_examples=40, deadline=None)
def test_paths_and_relaxed_paths_stay_inside_the_explored_space(xy, p) -> None:
    model = _room()
    r = plan(model, xy[:2], xy[2:], p=p, robot_radius=0.2)
    inside = model.explored_.buffer(-0.2 + 1e-6, join_style="mitre").buffer(1e-6)
    if r.found:
        assert inside.covers(LineString(r.path) if len(r.path) > 1 else Point(r.path[0]))
    elif "outside the explored space" not in r.reason:
        assert inside.covers(Point(xy[:2])) and inside.covers(Point(xy[2:]))


def test_geojson_carries_the_explored_space() -> None:
    model = _room()
    doc = polygons_geojson([], None, explored=model.explored_)
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["explored"]
    assert shapely.geometry.shape(doc["features"][0]["geometry"]).area == pytest.approx(
        model.explored_.area
    )


@pytest.mark.parametrize("env", ["room", "floor"])
def test_default_maps_plan_inside_the_floor_plan(env: str) -> None:
    """Issue 13's ground truth on a small sample: the default map of a bundled sonar log (its
    returns carved on their arcs, as ``hecmap train``; the explored space it stores) finds a
    path for at least 80 % of floor-plan pairs, and none leaves the plan's free space."""
    from shapely.geometry import LineString

    from benchmarks.bench_planning import ROBOT_RADIUS, floor_plan_pairs
    from hecmap.arcs import fitted_on_carved, record_returns, training_points
    from hecmap.io.floorplan import load_plan
    from hecmap.planning import Planner

    log = load_log(env)
    points, carved = training_points(log)
    assert carved  # the default for a 25 degree sonar log
    model = attach(record_returns(HECKohonen(random_state=0).fit(points), carved), log)
    assert fitted_on_carved(model)
    margin = load_plan(env).free.buffer(0.05)
    planner = Planner(model, ROBOT_RADIUS)
    pairs = floor_plan_pairs(env, 40)
    paths = [r.path for r in (planner.plan(s, g, 0.9) for s, g in pairs) if r.found]
    leaving = [p for p in paths if not margin.covers(LineString(p))]
    assert not leaving, f"{len(leaving)} of {len(paths)} paths leave the {env}'s floor plan"
    assert len(paths) >= 0.8 * len(pairs), f"{len(paths)} of {len(pairs)} pairs with a path"
