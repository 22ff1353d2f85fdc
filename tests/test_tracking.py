"""Tracking a run through its map (hecmap.tracking), change detection (hecmap.changes), TUM."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fakes import drifting_room, look_alike_run
from shapely.geometry import Point

from benchmarks.bench_track import HEADING_PER_M, SCALE, ate, drifted, pose_rmse, with_poses
from hecmap import load_log, load_plan, se2
from hecmap.changes import ChangeDetector
from hecmap.grid import CertaintyGrid
from hecmap.io.tum import encode_tum, read_tum, write_tum
from hecmap.localize import PointMap, make_scorer
from hecmap.model import HECKohonen
from hecmap.nodes import Nodes
from hecmap.odometry import OdometryBias, OdometryCalibrator, debias, increments, integrate
from hecmap.simulate import changed_world, simulate_log
from hecmap.tracking import (
    Track,
    Tracker,
    default_window,
    iter_track,
    track,
    window_bounds,
    window_ranges,
)

TARGET_ATE = 0.15  # m, the target


@pytest.fixture(scope="module")
def room_run():
    """A new run of the room (another seed) and its drifting odometry (5 %, 2°/m, noise)."""
    run, truth = drifting_room()
    return run, truth.pose.copy()


@pytest.fixture(scope="module")
def floor_model() -> HECKohonen:
    return HECKohonen(random_state=0).fit(load_log("floor").points())


@pytest.fixture(scope="module")
def changed_run():
    """The changed floor (a table removed, a box added) run with drifting odometry."""
    world = changed_world()
    truth = world.new_log
    run = with_poses(truth, drifted(truth.pose, seed=1))
    return run, truth.pose.copy(), world.added[0], world.removed[0], truth.points()


def test_tracking_a_drifting_run_recovers_the_truth(room_model, room_run) -> None:
    run, truth = room_run
    r = track(room_model, run, start=truth[0])
    assert isinstance(r, Track) and len(r.windows) == window_bounds(run, r.window).size - 1
    xy, deg = ate(r, truth)
    ref = np.array([w.ref for w in r.windows])
    odo_xy, _ = pose_rmse(r.odometry, truth[ref])
    assert xy < TARGET_ATE, f"tracked ATE {xy:.3f} m"
    assert deg < 3.0
    assert odo_xy > 2 * xy, f"odometry ATE {odo_xy:.3f} m hardly worse than tracking {xy:.3f} m"
    assert r.matched_share == 1.0
    assert r.poses.shape == (len(r.windows), 3) and r.times.shape == (len(r.windows),)
    assert np.all(np.diff(r.times) >= 0)
    for w in r.windows:
        assert w.matched and w.reason == "" and w.confidence >= 0.3
        assert w.points.shape == w.origins.shape == (w.novelty.size, 2)


def test_the_window_holds_about_192_points_by_default(room_run) -> None:
    run, _ = room_run
    w = default_window(run)
    assert w == 12  # a 16-transducer ring returns ~16 points a reading
    bounds = window_bounds(run, w)
    assert bounds[0] == 0 and bounds[-1] == len(run) and np.all(np.diff(bounds) > 0)
    with pytest.raises(ValueError, match="window"):
        window_bounds(run, 0)


def test_overlapping_windows_count_each_reading_once(room_model, room_run) -> None:
    run, truth = room_run
    ranges = window_ranges(run, 12, stride=4)
    assert np.all(ranges[:, 2] - ranges[:, 1] > 0) and np.all(ranges[1:, 1] == ranges[:-1, 2])
    assert ranges[0, 0] == 0 and ranges[-1, 2] == len(run)
    r = track(room_model, run, start=truth[0], window=12, stride=4)
    assert len(r.windows) == ranges.shape[0] and r.matched_share == 1.0
    assert sum(int(w.fresh.sum()) for w in r.windows) == int(run.valid().sum())
    assert ate(r, truth)[0] < TARGET_ATE
    with pytest.raises(ValueError, match="stride"):
        window_ranges(run, 12, stride=0)


def test_predicted_pose_composes_the_odometry_increment(room_model, room_run) -> None:
    run, truth = room_run
    tracker = iter_track(room_model, run, start=truth[0], calibrate=False)
    first = next(tracker)
    second = next(tracker)
    odo = run.pose
    step = se2.between(odo[first.ref], odo[second.ref])
    assert np.allclose(second.predicted, se2.compose(first.pose, step))
    first_step = se2.between(odo[0], odo[first.ref])
    assert np.allclose(first.predicted, se2.compose(truth[0], first_step))


def test_a_window_without_points_is_flagged_not_fatal(room_model, room_run) -> None:
    run, truth = room_run
    bounds = window_bounds(run, 12)
    silent = (np.arange(len(run)) >= bounds[2]) & (np.arange(len(run)) < bounds[3])
    quiet = dataclasses.replace(run, range=np.where(silent, run.max_range, run.range))
    r = track(room_model, quiet, start=truth[0], window=12)
    w = r.windows[2]
    assert not w.matched and w.reason == "0 points, fewer than 8"
    assert np.allclose(w.pose, w.predicted) and math.isnan(w.score)
    assert w.points.shape == (0, 2)
    assert r.windows[3].matched  # the next window predicts from the kept pose and matches
    assert ate(r, truth)[0] < TARGET_ATE


def test_a_wrong_map_gives_low_confidence_windows_not_errors(room_model) -> None:
    far = simulate_log(load_plan("floor"), seed=1, spacing=0.2)
    r = track(room_model, far.subset(far.scan < 120), start=(40.0, 40.0, 0.0))
    assert r.windows and not r.matched.any()
    assert all(w.reason.startswith("confidence") for w in r.windows)
    assert all(np.allclose(w.pose, w.predicted) for w in r.windows)


def test_an_empty_log_tracks_to_nothing(room_model, room_run) -> None:
    run, _ = room_run
    r = track(room_model, run.subset(np.zeros(len(run), dtype=bool)), start=(1.0, 1.0, 0.0))
    assert r.windows == () and math.isnan(r.matched_share) and r.to_dict()["windows"] == []


def test_the_tracker_steps_one_window_at_a_time(room_model, room_run) -> None:
    run, truth = room_run
    tracker = Tracker(room_model, run, start=truth[0])
    assert tracker.n_windows > 3 and not tracker.done
    w0 = tracker.step()
    assert w0.index == 0 and len(tracker.windows) == 1
    assert np.allclose(tracker.pose, w0.pose) and tracker.map is room_model
    rest = list(tracker)
    assert tracker.done and len(rest) == tracker.n_windows - 1
    with pytest.raises(StopIteration):
        tracker.step()
    whole = track(room_model, run, start=truth[0])
    assert np.allclose(whole.poses, np.array([w0.pose] + [w.pose for w in rest]))
    d = whole.to_dict()
    assert d["window"] == whole.window and len(d["windows"]) == len(whole.windows)


@pytest.mark.parametrize("kind", ["grid", "points"])
def test_the_same_tracker_runs_on_the_baselines(kind, room_run) -> None:
    run, truth = room_run
    room = load_log("room")
    m = CertaintyGrid.from_log(room, resolution=0.05) if kind == "grid" else PointMap(room.points())
    r = track(m, run, start=truth[0])
    assert r.matched_share > 0.5
    assert ate(r, truth)[0] < 0.5
    assert make_scorer(m).kind == kind


def test_the_localize_module_re_exports_track() -> None:
    import hecmap.localize as loc
    import hecmap.tracking as tr

    assert loc.track is tr.track and loc.iter_track is tr.iter_track
    with pytest.raises(AttributeError):
        loc.no_such_name  # noqa: B018


def test_bad_arguments_are_named(room_model, room_run) -> None:
    run, _ = room_run
    with pytest.raises(ValueError, match="start"):
        Tracker(room_model, run, start=(0.0, math.nan, 0.0))
    with pytest.raises(ValueError, match="update=True"):
        Tracker(PointMap(np.ones((5, 2)) * np.arange(5)[:, None]), run, update=True)
    with pytest.raises(ValueError, match="SonarLog"):
        Tracker(room_model, np.zeros((4, 2)))  # type: ignore[arg-type]


# --- odometry calibration, the plausibility gate, re-localization ------------------------------


def test_debias_inverts_the_benchmarks_drift(room_run) -> None:
    _, truth = room_run
    odo = drifted(truth, seed=0, noise_xy=0.0, noise_heading_per_m=0.0, noise_turn=0.0)
    bias = OdometryBias(scale=SCALE, heading_per_m=HEADING_PER_M)
    back = integrate(debias(increments(odo), bias), truth[0])
    assert np.abs(back[:, :2] - truth[:, :2]).max() < 1e-9
    assert np.abs(se2.angle_diff(back[:, 2], truth[:, 2])).max() < 1e-9
    assert np.allclose(debias(increments(odo), OdometryBias()), increments(odo))
    with pytest.raises(ValueError, match="scale"):
        OdometryBias(scale=-1.0)


def test_the_calibrator_recovers_the_drift_from_true_segments(room_run) -> None:
    run, truth = room_run
    _, first = np.unique(run.scan, return_index=True)
    odo, true = run.pose[first], truth[first]
    cal = OdometryCalibrator()
    assert cal.bias == OdometryBias()
    for a in range(0, first.size - 12, 12):
        cal.add(odo[a : a + 13], se2.between(true[a], true[a + 12]))
    assert abs(cal.bias.scale - SCALE) < 0.01, cal.bias
    assert abs(cal.bias.heading_per_m - HEADING_PER_M) < math.radians(0.6), cal.bias
    sd = np.sqrt(np.diag(cal.covariance))  # the posterior: narrower than the prior ...
    assert np.all(sd < cal.prior / 2), sd
    err = np.abs([cal.bias.scale - SCALE, cal.bias.heading_per_m - HEADING_PER_M])
    assert np.all(err < 2 * sd), (err, sd)  # ... and honest about the error
    # one bad segment (a wrong match 3 m off) pulls the estimate only boundedly
    cal.add(odo[:13], se2.compose(se2.between(true[0], true[12]), [3.0, 0.0, 0.5]))
    assert abs(cal.bias.scale - SCALE) < 0.03 and abs(cal.bias.heading_per_m) < math.radians(4)


def test_tracking_learns_the_odometrys_bias(room_model, room_run) -> None:
    run, truth = room_run
    tracker = iter_track(room_model, run, start=truth[0])
    r = tracker.result()
    assert tracker.calibrator is not None
    bias = tracker.calibrator.bias
    assert 0.02 < bias.scale < 0.08 and math.radians(1) < bias.heading_per_m < math.radians(3)
    assert ate(r, truth)[0] < TARGET_ATE and all(w.trusted for w in r.windows)
    off = iter_track(room_model, run, start=truth[0], calibrate=False)
    off.result()
    assert off.calibrator is None


def test_a_jump_beyond_the_odometrys_bound_is_refused(room_model, room_run) -> None:
    """True odometry, a start 0.6 m off: the climb's 0.6 m correction is beyond what the error
    model allows for the first window's distance; with a margin no match can reach it is
    refused (kept at the prediction, flagged), without the gate accepted."""
    run, truth = room_run
    exact = with_poses(run, truth)
    start = se2.compose(truth[0], [0.6, 0.0, 0.0])
    r = track(room_model, exact, start=start, gate_margin=1.0, relocalize=None)
    w = r.windows[0]
    assert not w.matched and w.reason.startswith("implausible") and np.allclose(w.pose, w.predicted)
    free = track(room_model, exact, start=start, gate=None, relocalize=None)
    assert free.windows[0].matched
    with pytest.raises(ValueError, match="gate"):
        Tracker(room_model, run, gate=1.5)


def test_relocalization_finds_a_robot_started_2_m_off(room_model, room_run) -> None:
    run, truth = room_run
    start = se2.compose(truth[0], [2.0, 0.0, 0.0])
    ref = lambda r: truth[[w.ref for w in r.windows]]  # noqa: E731
    r = track(room_model, run, start=start)
    err = np.hypot(*(r.poses[:, :2] - ref(r)[:, :2]).T)
    assert r.windows[0].relocalized and r.windows[0].trusted
    assert err.max() < TARGET_ATE
    lost = track(room_model, run, start=start, relocalize=None)
    assert np.hypot(*(lost.poses[0, :2] - ref(lost)[0, :2])) > 1.0
    with pytest.raises(ValueError, match="relocalize"):
        Tracker(room_model, run, relocalize=0)


# --- change detection ------------------------------------------------------------------------


def test_changes_are_found_on_the_edited_floor(floor_model, changed_run) -> None:
    run, truth, added, removed, _ = changed_run
    r = track(floor_model, run, start=truth[0])
    assert ate(r, truth)[0] < TARGET_ATE
    adds = [c for c in r.changes if c.kind == "added" and added.distance(Point(*c.center)) < 0.5]
    rems = [c for c in r.changes if c.kind == "removed" and removed.distance(Point(*c.center)) < 1]
    assert len(adds) == 1 and len(adds[0].windows) >= 3 and adds[0].n_points >= 12
    assert len(rems) == 1 and len(rems[0].windows) >= 3
    # the removed nodes are the table's (bench_track counts the changes elsewhere)
    for k in rems[0].nodes:
        assert removed.distance(Point(*floor_model.nodes_.means[k])) < 0.5
    assert sum(np.count_nonzero(w.novelty) for w in r.windows) > adds[0].n_points


def test_an_unchanged_run_finds_no_change(floor_model) -> None:
    truth = simulate_log(load_plan("floor"), seed=5, spacing=0.2)
    run = with_poses(truth, drifted(truth.pose, seed=5))
    r = track(floor_model, run, start=truth.pose[0])
    assert r.changes == ()


def test_update_learns_the_added_obstacle_only(floor_model, changed_run) -> None:
    run, truth, added, removed, pts = changed_run  # pts: the returns at the true poses
    before = floor_model.nodes_.means.copy()
    r = track(floor_model, run, start=truth[0], update=True)
    assert np.array_equal(floor_model.nodes_.means, before)  # the caller's map is untouched
    assert r.model is not None and r.model is not floor_model and r.updates >= 1
    assert ate(r, truth)[0] < TARGET_ATE
    on_box = pts[[added.distance(Point(*q)) < 0.1 for q in pts]]
    assert on_box.shape[0] > 20
    old = np.mean(make_scorer(floor_model).explained(on_box))
    new = np.mean(make_scorer(r.model).explained(on_box))
    assert new > old and new >= 0.9, (old, new)  # the issue: its points explained at p = 0.9
    assert any(c.kind == "added" for c in r.changes)
    assert any(c.kind == "removed" for c in r.changes)  # updates do not hide the removal
    far_off = [min(added.distance(Point(*m)), removed.distance(Point(*m))) > 1.5 for m in before]
    moved = np.hypot(*(before[far_off, None] - r.model.nodes_.means[None]).transpose(2, 0, 1))
    assert moved.min(axis=1).max() < 0.05  # unchanged walls keep their nodes


def test_the_detector_judges_rays_through_a_node() -> None:
    # One thin wall node along y = 0 from x = -1 to 1; a sensor at (0, -2).
    nodes = Nodes(np.array([[0.0, 0.0]]), np.array([[[0.25, 0.0], [0.0, 0.0004]]]), np.array([50]))
    det = ChangeDetector(nodes, persist=2, min_passes=3)
    sensor = np.array([[0.0, -2.0]])
    through = np.array([[0.1, 2.0], [-0.2, 2.5], [0.3, 1.5]])  # beams ending beyond the wall
    for i in range(3):
        novel = det.observe(i, through, np.repeat(sensor, 3, axis=0))
        assert novel.all()  # returns 2 m behind a thin wall: far outside its contour
    assert det.removed_nodes().tolist() == [0]
    rem = [c for c in det.changes if c.kind == "removed"]
    assert len(rem) == 1 and rem[0].nodes == (0,) and rem[0].windows == (0, 1, 2)
    # a node that explains the returns is kept
    det2 = ChangeDetector(nodes, persist=2, min_passes=3)
    on_wall = np.array([[0.1, 0.0], [-0.2, 0.01], [0.3, -0.01]])
    for i in range(3):
        assert not det2.observe(i, on_wall, np.repeat(sensor, 3, axis=0)).any()
    assert det2.removed_nodes().size == 0 and det2.changes == ()


def test_novelty_must_persist_to_be_a_change() -> None:
    nodes = Nodes(np.array([[0.0, 0.0]]), np.array([np.eye(2) * 0.01]), np.array([50]))
    det = ChangeDetector(nodes, persist=3, min_points=12)
    blob = np.random.default_rng(0).normal([3.0, 3.0], 0.05, (8, 2))
    sensor = np.tile([3.0, 1.0], (8, 1))
    det.observe(0, blob, sensor)
    det.observe(1, blob + 0.01, sensor)
    assert det.changes == ()  # two windows: not yet
    det.observe(2, blob - 0.01, sensor)
    (c,) = det.changes
    assert c.kind == "added" and c.windows == (0, 1, 2) and c.n_points == 24
    assert np.hypot(*(c.center - [3.0, 3.0])) < 0.05 and np.all(c.size < 0.5)
    pts, wins = det.unlearned()
    assert pts.shape == (24, 2) and set(wins.tolist()) == {0, 1, 2}
    assert det.unlearned()[0].shape == (0, 2)  # handed over once


def test_a_change_learns_its_unexplained_points_not_only_its_novel_ones() -> None:
    # a long wall node along x (sigma 1 m x 0.1 m) and a small node beside it
    wall = np.diag([1.0, 0.01])
    nodes = Nodes(
        np.array([[0.0, 0.0], [3.0, -0.15]]), np.array([wall, np.eye(2) * 0.01]), np.array([50, 50])
    )
    det = ChangeDetector(nodes, persist=3, min_points=12)
    rng = np.random.default_rng(1)
    # the new box's face beyond the wall's end: novel (outside every 0.99 contour) ...
    novel = np.column_stack((rng.uniform(3.0, 3.2, 6), np.full(6, 0.2)))
    # ... and in the cell beside it, in the wall node's far tail: unexplained, not novel
    tail = np.column_stack((np.full(3, 2.8), np.full(3, 0.1)))
    assert math.hypot(2.8, 1.0) ** 2 > det._r2_hit
    # the small node's cell touches the cluster: mostly explained, so it stays out
    small = np.array([[2.95, -0.15], [3.0, -0.1], [3.05, -0.2], [3.2, -0.24]])
    pts = np.vstack((novel, tail, small))
    assert det.novelty(pts).tolist() == [True] * 6 + [False] * 7
    sensor = np.tile([3.0, 3.0], (pts.shape[0], 1))
    for i in range(3):
        det.observe(i, pts + 0.001 * i, sensor)
    (c,) = det.changes
    assert c.kind == "added" and c.n_points == 18  # the change is its novel points
    learned, wins = det.unlearned()
    assert learned.shape == (27, 2) and set(wins.tolist()) == {0, 1, 2}  # novel + tail
    assert np.all(learned[:, 1] > 0.0)  # none of the small node's cell
    # a straggler beside a learned change does not update the map again
    det.observe(3, np.array([[3.3, 0.1]]), np.array([[3.0, 3.0]]))
    assert det.unlearned()[0].shape == (0, 2)


# --- TUM trajectories ------------------------------------------------------------------------


def test_tum_round_trip(tmp_path) -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.05, 0.2, 30))
    poses = np.column_stack((rng.uniform(-5, 5, (30, 2)), rng.uniform(-math.pi, math.pi, 30)))
    path = write_tum(tmp_path / "run.txt", t, poses, comment="tracked by hecmap")
    lines = path.read_text().splitlines()
    assert lines[0] == "# t x y z qx qy qz qw" and lines[1] == "# tracked by hecmap"
    assert len(lines[2].split()) == 8
    t2, p2 = read_tum(path)
    assert np.allclose(t2, t, atol=1e-6) and np.allclose(p2[:, :2], poses[:, :2], atol=1e-6)
    assert np.allclose(se2.angle_diff(p2[:, 2], poses[:, 2]), 0.0, atol=1e-8)


def test_tum_errors_name_the_line(tmp_path) -> None:
    from hecmap.errors import LogFormatError

    bad = tmp_path / "bad.txt"
    bad.write_text("# t x y z qx qy qz qw\n0 1 2 0 0 0 0 1\n1 2 3 0 0 0\n")
    with pytest.raises(LogFormatError, match=r"bad.txt:3: expected 8 fields"):
        read_tum(bad)
    bad.write_text("0 1 2 0 0 0 0 0\n")
    with pytest.raises(LogFormatError, match="zero quaternion"):
        read_tum(bad)
    with pytest.raises(ValueError, match="NaN"):
        encode_tum([0.0], [[math.nan, 0.0, 0.0]])


# --- the Kalman update and its validation gate -------------------------------------------------


@pytest.mark.parametrize("shift", [(0.6, 0.0), (0.0, 0.6), (0.5, 0.3)])
def test_a_look_alike_window_is_gated_not_taken(room_model, shift) -> None:
    """One window's readings are those of the same path shifted by ``shift`` m: the room as seen
    from elsewhere, a match the map explains fully (a wrong but high-scoring match). The
    odometry says the robot cannot be there: the window keeps its prediction, flagged."""
    phantom, truth = look_alike_run(shift)
    k = 8
    errors = {}
    for fuse in (True, False):
        r = track(room_model, phantom, start=truth[0], window=12, fuse=fuse)
        w = r.windows[k]
        errors[fuse] = float(np.hypot(*(w.pose[:2] - truth[w.ref, :2])))
        if fuse:
            assert not w.matched and w.reason.startswith("implausible")
            assert np.allclose(w.pose, w.predicted)
            assert r.windows[k + 1].trusted and ate(r, truth)[0] < TARGET_ATE
    assert errors[True] < 0.1
    assert errors[False] > 0.4  # the tracker without the update took the look-alike


def test_fuse_weighs_a_match_by_the_covariances() -> None:
    from hecmap.tracking import fuse, propagate

    pred = np.array([1.0, 2.0, 0.3])
    meas = se2.compose(pred, [0.2, -0.1, 0.05])
    big, small = np.eye(3) * 1e6, np.eye(3) * 1e-6
    taken, cov, _ = fuse(pred, big, meas, small)  # a lost prediction: the match is taken
    assert np.allclose(taken, meas, atol=1e-5) and np.all(np.diag(cov) < 2e-6)
    kept, _, m2 = fuse(pred, small, meas, big)  # a sure prediction: the match barely moves it
    assert np.allclose(kept, pred, atol=1e-5) and m2 < 1e-6
    half, cov, m2 = fuse(pred, np.eye(3) * 0.01, meas, np.eye(3) * 0.01)
    assert np.allclose(se2.between(pred, half), [0.1, -0.05, 0.025])
    assert np.allclose(cov, np.eye(3) * 0.005) and math.isclose(m2, (0.04 + 0.01 + 0.0025) / 0.02)
    # propagation: a heading error at the start swings the end sideways by the step's length
    p = propagate(np.diag([0.0, 0.0, 0.01]), np.array([2.0, 0.0, 0.0]), np.zeros((3, 3)))
    assert math.isclose(p[1, 1], 4 * 0.01) and math.isclose(p[2, 2], 0.01)
    e = np.array([0.0, 0.0, 1e-4])  # the same by composing a small turn at the start
    step = np.array([2.0, 0.0, 0.0])
    end = se2.between(step, se2.compose(e, step)) / 1e-4  # the end's error, in its own frame
    assert np.allclose(np.outer(end, end) * 0.01, p, atol=1e-5)
