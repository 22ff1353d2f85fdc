"""Arc carving: sonar returns moved along their arcs to where the echo can have come from."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from fakes import scan_log
from shapely.geometry import box

from hecmap.arcs import (
    MIN_BEAM_WIDTH,
    arc_depths,
    arc_shifts,
    carved_log,
    carved_points,
    carved_scan,
    carves_by_default,
    fitted_on_carved,
    localize_window,
    record_returns,
    training_points,
)
from hecmap.explored import swept_area
from hecmap.floorplan import FloorPlan
from hecmap.io import load_log
from hecmap.io.floorplan import load_plan
from hecmap.log import points_log, scan_from_log
from hecmap.model import HECKohonen
from hecmap.simulate import simulate_log


def _wall_distances(plan: FloorPlan, pts: np.ndarray) -> np.ndarray:
    return np.asarray(shapely.distance(plan.free.boundary, shapely.points(pts)))


def test_a_wall_seen_obliquely_is_carved_onto_the_wall() -> None:
    # A 10 m x 3 m corridor driven along its axis: the ring's diagonal transducers see the long
    # walls obliquely, and their axis points lie ~0.2 m in front of the walls.
    plan = FloorPlan.from_polygons(box(0, 0, 10, 3), path=[(1, 1.5), (9, 1.5)])
    log = simulate_log(plan, seed=0)
    axis = _wall_distances(plan, log.points())
    carved = _wall_distances(plan, carved_points(log))
    oblique = axis > 0.05
    assert oblique.sum() > 0.5 * len(axis)
    assert np.median(axis[oblique]) > 0.15
    assert np.median(carved[oblique]) < 0.03  # within a few cm of the wall
    assert np.percentile(carved[oblique], 90) < 0.07
    assert np.median(carved) < np.median(axis) / 4


def test_the_bundled_room_returns_move_onto_its_walls() -> None:
    log = load_log("room")
    plan = load_plan("room")
    axis = _wall_distances(plan, log.points())
    carved = _wall_distances(plan, carved_points(log))
    assert np.median(carved) < 0.03 < 0.1 < np.median(axis)


def test_carving_keeps_each_range_and_stays_inside_the_cone() -> None:
    log = load_log("room")
    moved = carved_log(log)
    keep = log.valid()
    np.testing.assert_array_equal(moved.range, log.range)
    np.testing.assert_array_equal(moved.pose, log.pose)
    shift = moved.bearing - log.bearing
    assert np.all(np.abs(shift) <= 0.5 * log.beam_width + 1e-12)
    assert np.all(shift[~keep] == 0.0)  # no-return readings are not returns: untouched
    assert np.any(shift[keep] != 0.0)
    pts = carved_points(log)
    apex = log.pose[keep, :2] + log.offset[keep]  # the room's transducers: no mount offset
    if np.allclose(log.offset, 0.0):
        np.testing.assert_allclose(np.hypot(*(pts - apex).T), log.range[keep], rtol=1e-12)
    assert pts.shape == log.points().shape


def test_a_reading_nothing_else_saw_through_stays_on_its_axis() -> None:
    log = scan_log([2.0], [0.3])
    np.testing.assert_allclose(carved_points(log), log.points(), atol=1e-12)


def test_a_return_moves_away_from_the_part_of_its_arc_another_cone_saw_through() -> None:
    # Reading 0 (2 m) overlaps the cone of reading 1 (4 m) on its upper side: that side of its
    # arc was seen free by reading 1, so its echo came from the lower side.
    log = scan_log([2.0, 4.0], [0.0, 0.3])
    shift = carved_log(log).bearing - log.bearing
    assert shift[0] < -0.01
    assert shift[1] == 0.0  # its arc lies beyond everything the other cone saw


def test_arc_depths_are_signed_by_the_seen_space() -> None:
    log = scan_log([2.0], [0.0], beam_deg=30.0)
    seen = box(0.0, -5.0, 1.8, 5.0)  # stops short of the arc (2 cos 15° = 1.93 m)
    arcs, depth = arc_depths(log.pose, log.range, log.bearing, log.offset, log.beam_width, seen)
    assert arcs.shape == (1, 13, 2) and depth.shape == (1, 13)
    assert np.all(depth < 0.0)
    far = box(-5.0, -5.0, 5.0, 5.0)
    _, inside = arc_depths(log.pose, log.range, log.bearing, log.offset, log.beam_width, far)
    assert np.all(inside > 0.0)
    assert arc_shifts(log.pose, log.range, log.bearing, log.offset, log.beam_width, far)[0] == 0


def test_arc_depths_are_the_signed_distance_to_the_seen_spaces_edge() -> None:
    log = load_log("room")
    seen = swept_area(log)
    assert seen is not None
    k = log.valid()
    arcs, depth = arc_depths(
        log.pose[k], log.range[k], log.bearing[k], log.offset[k], log.beam_width, seen
    )
    flat = arcs.reshape(-1, 2)
    dist = shapely.distance(seen.boundary, shapely.points(flat))
    sign = np.where(shapely.contains_xy(seen, flat[:, 0], flat[:, 1]), 1.0, -1.0)
    np.testing.assert_allclose(depth.ravel(), sign * dist, atol=1e-12)


def test_logs_without_a_beam_width_are_not_carved() -> None:
    laser = scan_log([2.0, 3.0], [0.0, 0.1], beam_deg=0.0)
    np.testing.assert_array_equal(carved_points(laser), laser.points())
    pts = points_log([[1.0, 2.0], [3.0, 4.0]])
    assert carved_log(pts) is pts


def test_wide_beams_are_carved_by_default_and_narrow_ones_stay_on_the_axis() -> None:
    """The default map of a wide-beam log learns carved returns; a laser, a narrow beam or a
    point file keeps its returns on the axis; ``carve=False`` is the opt-out."""
    room = load_log("room")  # 25 degree cones
    assert carves_by_default(room)
    pts, carved = training_points(room)
    assert carved
    np.testing.assert_array_equal(pts, carved_points(room))
    assert not np.allclose(pts, room.points())
    pts, carved = training_points(room, carve=False)
    assert not carved
    np.testing.assert_array_equal(pts, room.points())
    # a laser (no width) and a beam narrower than the threshold: axis by default
    laser = scan_log([2.0, 3.0], [0.0, 0.1], beam_deg=0.0)
    narrow = scan_log([2.0, 3.0, 2.5], [0.0, 0.3, 0.6], beam_deg=2.0)
    assert narrow.beam_width < MIN_BEAM_WIDTH <= math.radians(25.0)
    for log in (laser, narrow, points_log([[1.0, 2.0], [3.0, 4.0]])):
        assert not carves_by_default(log)
        pts, carved = training_points(log)
        assert not carved
        np.testing.assert_array_equal(pts, log.points())
    # asked for explicitly, a narrow beam is carved; a laser or a point file has no arc
    assert training_points(narrow, carve=True)[1]
    assert not training_points(laser, carve=True)[1]
    model = HECKohonen(random_state=0, epochs=2).fit(room.points())
    assert not fitted_on_carved(model)
    assert fitted_on_carved(record_returns(model, True)) and model.returns_ == "carved"
    assert not fitted_on_carved(record_returns(model, False)) and model.returns_ == "axis"


def test_bad_parameters_are_refused() -> None:
    log = scan_log([2.0, 3.0], [0.0, 0.3])
    with pytest.raises(ValueError, match="odd"):
        carved_points(log, samples=4)
    with pytest.raises(ValueError, match="tolerance"):
        carved_points(log, tolerance=-0.1)
    with pytest.raises(ValueError, match="tolerance"):
        carved_points(log, tolerance=math.nan)
    with pytest.raises(ValueError, match="empty"):
        arc_depths(log.pose, log.range, log.bearing, log.offset, 0.4, shapely.Polygon())


def test_a_carved_scan_is_its_window_carved_against_its_own_fans() -> None:
    log = load_log("room")
    axis = scan_from_log(log, 10, 12)
    carved = scan_from_log(log, 10, 12, carve=True)
    assert carved.points.shape == axis.points.shape
    np.testing.assert_array_equal(carved.pose, axis.pose)
    ids = np.unique(log.scan)[10:22]
    window = log.subset((log.scan >= ids[0]) & (log.scan <= ids[-1]))
    np.testing.assert_allclose(carved.world_points(), carved_points(window), atol=1e-9)
    assert not np.allclose(carved.points, axis.points)


def test_an_explicit_seen_space_is_used() -> None:
    log = load_log("room")
    seen = swept_area(log)
    assert seen is not None
    np.testing.assert_array_equal(carved_points(log, seen), carved_points(log))


def test_a_carved_scan_placed_at_its_pose_is_carved_against_the_given_space() -> None:
    log = load_log("room")
    ids = np.unique(log.scan)
    window = log.subset((log.scan >= ids[30]) & (log.scan < ids[42]))
    own = carved_scan(window)
    np.testing.assert_allclose(own.points, scan_from_log(window, 0, 12, carve=True).points)
    seen = swept_area(log)
    assert seen is not None
    at = window.pose[0]  # the logged pose is the map frame here: the whole log's carving
    placed = carved_scan(window, seen, at)
    np.testing.assert_array_equal(placed.pose, window.pose[0])
    in_window = (log.scan >= ids[30]) & (log.scan < ids[42])
    whole = carved_points(log, seen)[in_window[log.valid()]]  # rows: the valid readings
    np.testing.assert_allclose(placed.world_points(), whole, atol=1e-9)
    moved = carved_scan(window, seen, at + np.array([0.3, -0.2, 0.1]))
    assert moved.points.shape == placed.points.shape


def test_localize_window_refines_a_carved_maps_pose_with_its_explored_space() -> None:
    from hecmap.explored import attach
    from hecmap.localize import localize
    from hecmap.model import HECKohonen

    log = load_log("room")
    ids = np.unique(log.scan)
    even = np.isin(log.scan, ids[::2])
    model = attach(
        HECKohonen(random_state=0).fit(carved_points(log.subset(even))), log.subset(even)
    )
    errors = []
    for s0 in (21, 61, 101, 141):
        window = log.subset(np.isin(log.scan, ids[s0 : s0 + 24 : 2]))
        truth = window.pose[0]
        guess = truth + np.array([0.3, -0.2, np.radians(6.0)])
        r = localize_window(model, window, guess)
        first = localize(model, carved_scan(window), guess)
        assert r.evaluations > first.evaluations  # two climbs
        errors.append(np.hypot(*(r.pose[:2] - truth[:2])))
    assert np.median(errors) < 0.05


@pytest.fixture(scope="module")
def room_run():
    """A new run of the room (another seed than the bundled log) with drifting odometry."""
    from benchmarks.bench_track import drifted, with_poses

    truth = simulate_log(load_plan("room"), seed=3)
    return with_poses(truth, drifted(truth.pose, seed=3)), truth.pose.copy()


def test_a_carved_map_tracks_a_drifting_run_with_carved_windows(room_run) -> None:
    from benchmarks.bench_track import ate
    from hecmap.arcs import fitted_on_carved
    from hecmap.model import HECKohonen
    from hecmap.tracking import Tracker

    run, truth = room_run
    model = HECKohonen(random_state=0).fit(carved_points(load_log("room")))
    assert not fitted_on_carved(model)  # no record: an axis map
    model.returns_ = "carved"  # what `hecmap train --carve` records
    tracker = Tracker(model, run, start=truth[0])
    assert tracker.carve and fitted_on_carved(model)
    r = tracker.result()
    xy, deg = ate(r, truth)
    assert xy < 0.15, f"tracked ATE {xy:.3f} m on the carved map"
    assert deg < 3.0 and r.matched_share >= 0.95
    w = r.windows[len(r.windows) // 2]
    assert w.points.shape == w.origins.shape == (w.novelty.size, 2) == (w.fresh.size, 2)
    # the window's returns are its readings carved at their in-window poses: same ranges from
    # the sensors, other bearings than the axis
    idx = np.arange(w.start, w.stop)[run.valid()[w.start : w.stop]]
    assert w.points.shape[0] == idx.size
    np.testing.assert_allclose(
        np.hypot(*(w.points - w.origins).T), run.range[idx], rtol=1e-9, atol=1e-9
    )
    axis = Tracker(model, run, start=truth[0], carve=False)
    a = axis.step()
    assert not axis.carve and a.points.shape == r.windows[0].points.shape
    assert not np.allclose(a.points, r.windows[0].points)


def test_an_axis_map_tracks_on_the_axis(room_run) -> None:
    from hecmap.log import reading_points
    from hecmap.model import HECKohonen
    from hecmap.tracking import Tracker

    run, truth = room_run
    model = HECKohonen(random_state=0, epochs=4).fit(load_log("room").points())
    tracker = Tracker(model, run, start=truth[0])
    assert not tracker.carve
    for w in (tracker.step(), tracker.step()):
        idx = np.arange(w.start, w.stop)[run.valid()[w.start : w.stop]]
        k = int(np.searchsorted(idx, w.ref))
        assert idx[k] == w.ref  # the reference reading is a return here
        # at the chosen pose, the reference reading's return is its axis point
        ref = reading_points(
            w.pose[None], run.range[[w.ref]], run.bearing[[w.ref]], run.offset[[w.ref]]
        )
        np.testing.assert_allclose(w.points[k], ref[0], atol=1e-9)


def test_recarving_on_the_maps_explored_space_climbs_twice_within_target(room_run) -> None:
    from benchmarks.bench_track import ate
    from hecmap.explored import attach
    from hecmap.model import HECKohonen
    from hecmap.tracking import Tracker

    run, truth = room_run
    log = load_log("room")
    model = attach(HECKohonen(random_state=0).fit(carved_points(log)), log)
    model.returns_ = "carved"
    once = Tracker(model, run, start=truth[0]).result()
    twice = Tracker(model, run, start=truth[0], recarve=True).result()
    xy, deg = ate(twice, truth)
    assert xy < 0.15 and deg < 3.0 and twice.matched_share >= 0.95
    assert xy <= ate(once, truth)[0] + 0.01  # no worse than the own-fan carving alone
    # the windows that kept the second climb carry its carving: other points than the first
    moved = [
        not np.allclose(a.points, b.points)
        for a, b in zip(once.windows, twice.windows, strict=True)
    ]
    assert any(moved)
    # the second carving is carved_at of the window's readings, placed at the climbed pose
    w = next(w for w, m in zip(twice.windows, moved, strict=True) if m)
    idx = np.arange(w.start, w.stop)[run.valid()[w.start : w.stop]]
    np.testing.assert_allclose(
        np.hypot(*(w.points - w.origins).T), run.range[idx], rtol=1e-9, atol=1e-9
    )


def test_recarve_leaves_axis_maps_and_maps_without_explored_space_alone(room_run) -> None:
    from hecmap.explored import attach
    from hecmap.model import HECKohonen
    from hecmap.tracking import Tracker

    run, truth = room_run
    log = load_log("room")
    axis = attach(HECKohonen(random_state=0, epochs=4).fit(log.points()), log)
    a = Tracker(axis, run, start=truth[0]).result()
    b = Tracker(axis, run, start=truth[0], recarve=True)
    assert not b.recarve  # an axis map: nothing to carve, the same poses
    np.testing.assert_array_equal(b.result().poses, a.poses)
    bare = HECKohonen(random_state=0, epochs=4).fit(carved_points(log))
    bare.returns_ = "carved"  # no explored space: the first climb only
    c = Tracker(bare, run, start=truth[0]).result()
    d = Tracker(bare, run, start=truth[0], recarve=True).result()
    np.testing.assert_array_equal(d.poses, c.poses)


def test_a_map_file_says_whether_its_returns_were_carved(tmp_path) -> None:
    from hecmap.arcs import fitted_on_carved
    from hecmap.io.mapfile import load_map, save_map
    from hecmap.model import HECKohonen

    model = HECKohonen(random_state=0, epochs=2, n_nodes=6).fit(load_log("room").points())
    save_map(model, tmp_path / "axis.map")
    assert not fitted_on_carved(load_map(tmp_path / "axis.map"))  # no record: axis
    # a file with train --carve's header note only (written before the model kept it)
    save_map(model, tmp_path / "note.map", extra={"returns": "carved"})
    assert fitted_on_carved(load_map(tmp_path / "note.map"))
    model.returns_ = "carved"  # the model's own record round-trips
    save_map(model, tmp_path / "carved.map")
    again = load_map(tmp_path / "carved.map")
    assert fitted_on_carved(again)
    save_map(again, tmp_path / "resaved.map")
    assert fitted_on_carved(load_map(tmp_path / "resaved.map"))
