"""Tests of the sonar simulator and the bundled environments it made."""

from __future__ import annotations

import math
import shlex
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from shapely.geometry import LineString, Point, Polygon, box

from hecmap import cli, se2
from hecmap.floorplan import FloorPlan
from hecmap.io import load_log
from hecmap.io.floorplan import load_plan, plan_from_geojson, plan_to_geojson
from hecmap.log import Scan
from hecmap.simulate import path_poses, ring_ranges, simulate_log, simulate_scan

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = ("room", "floor")


def _box_plan(w: float = 10.0, h: float = 4.0, path: list[list[float]] | None = None) -> FloorPlan:
    return FloorPlan.from_polygons(box(0, 0, w, h), path=path or [[1.0, h / 2], [w - 1.0, h / 2]])


def _axis_hit(plan: FloorPlan, origin: np.ndarray, angle: float, far: float = 100.0) -> float:
    """Distance along one ray to the first wall, by shapely (independent of the numpy caster)."""
    ray = LineString([origin, origin + far * np.array([math.cos(angle), math.sin(angle)])])
    hit = ray.intersection(plan.walls)
    if hit.is_empty:
        return math.inf
    return float(Point(origin).distance(hit))


def _sensor_origins(log) -> tuple[np.ndarray, np.ndarray]:
    return se2.apply(log.pose, log.offset), log.pose[:, 2] + log.bearing


# --- ray casting ---------------------------------------------------------------------------------


def test_ring_ranges_single_wall_and_specular_cutoff() -> None:
    wall = np.array([[2.0, -50.0, 2.0, 50.0]])  # x = 2
    origins = np.zeros((3, 2))
    angles = np.radians([0.0, 60.0, 80.0])
    kw = {"beam_width": 0.0, "max_range": 20.0}
    r = ring_ranges(wall, origins, angles, critical_angle=math.radians(70), **kw)
    np.testing.assert_allclose(r[:2], [2.0, 2.0 / math.cos(math.radians(60))])
    assert r[2] == 20.0  # 80 deg incidence > 70 deg critical: specular, no return
    # Within range only: a wall 30 m away is "no return".
    far = ring_ranges(
        wall + np.array([28.0, 0, 28, 0]), origins[:1], angles[:1], critical_angle=1.5, **kw
    )
    assert far[0] == 20.0
    # The cone returns the nearest surface inside it: aimed 10 deg off the normal, a 25-degree
    # cone contains the normal, so the range is the perpendicular distance.
    cone = ring_ranges(
        wall,
        origins[:1],
        np.radians([10.0]),
        beam_width=math.radians(25),
        max_range=20.0,
        critical_angle=1.2,
        rays_per_beam=101,
    )
    assert cone[0] == pytest.approx(2.0, abs=1e-3)


@settings(max_examples=40, deadline=None)
@given(x=st.floats(0.3, 9.7), y=st.floats(0.3, 3.7), angle=st.floats(-math.pi, math.pi))
def test_axis_ray_matches_shapely(x: float, y: float, angle: float) -> None:
    plan = FloorPlan.from_polygons(box(0, 0, 10, 4), [box(4, 1.5, 5, 2.5)])
    if not plan.free.contains(Point(x, y)):
        return
    got = ring_ranges(
        plan.segments(),
        np.array([[x, y]]),
        np.array([angle]),
        beam_width=0.0,
        max_range=1e9,
        critical_angle=math.pi / 2,
    )[0]
    assert got == pytest.approx(_axis_hit(plan, np.array([x, y]), angle), abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    w=st.floats(2.0, 12.0),
    h=st.floats(2.0, 12.0),
    fx=st.floats(0.05, 0.95),
    fy=st.floats(0.05, 0.95),
    angle=st.floats(-math.pi, math.pi),
    width=st.floats(0.0, 40.0),
)
def test_cone_range_between_nearest_wall_and_axis_hit(
    w: float, h: float, fx: float, fy: float, angle: float, width: float
) -> None:
    plan = FloorPlan.from_polygons(box(0, 0, w, h), [box(0.4 * w, 0.4 * h, 0.6 * w, 0.6 * h)])
    origin = np.array([fx * w, fy * h])
    if not plan.free.contains(Point(origin)):
        return
    got = ring_ranges(
        plan.segments(),
        origin[None],
        np.array([angle]),
        beam_width=math.radians(width),
        max_range=1e6,
        critical_angle=math.pi / 2,
        rays_per_beam=15,
    )[0]
    assert got >= plan.walls.distance(Point(origin)) - 1e-9
    assert got <= _axis_hit(plan, origin, angle) + 1e-9


# --- simulated logs ------------------------------------------------------------------------------


def test_simulation_is_deterministic_per_seed() -> None:
    plan = load_plan("room")
    a, b = simulate_log(plan, seed=3), simulate_log(plan, seed=3)
    for name in ("time", "scan", "transducer", "pose", "range", "bearing", "offset"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    c = simulate_log(plan, seed=4)
    assert not np.array_equal(a.range, c.range)
    assert a.kind == "sonar" and a.source == "room" and a.max_range == 6.0
    assert a.beam_width == pytest.approx(math.radians(25.0))
    assert set(np.unique(a.transducer)) == set(range(16))
    np.testing.assert_allclose(np.unique(a.bearing), np.radians(22.5) * np.arange(16))


def test_ranges_between_nearest_wall_and_axis_hit() -> None:
    """Nearest surface inside the cone: never nearer than the nearest wall, never beyond the axis
    hit (no specular misses here, so the axis hit always returns)."""
    plan = load_plan("room")
    noise = (0.01, 0.01)
    log = simulate_log(plan, critical_angle_deg=90.0, noise=noise, dropout=0.0, seed=1)
    origins, axes = _sensor_origins(log)
    ok = log.valid()
    tol = 4 * (noise[0] + noise[1] * log.range) + 1e-3
    idx = np.flatnonzero(ok)[::7]
    nearest = np.array([plan.walls.distance(Point(o)) for o in origins[idx]])
    axis = np.array([_axis_hit(plan, origins[i], axes[i]) for i in idx])
    assert np.all(log.range[idx] >= nearest - tol[idx])
    assert np.all(log.range[idx] <= axis + tol[idx])
    # The wide cone matters: many readings are clearly shorter than the axis hit (the arcs).
    assert np.mean(log.range[idx] < axis - 0.1) > 0.2


def test_perpendicular_beams_lie_on_walls() -> None:
    plan = _box_plan()
    noise = (0.01, 0.01)
    log = simulate_log(plan, noise=noise, dropout=0.0, seed=2)
    side = np.isin(log.transducer, (4, 12)) & log.valid()  # +-90 deg: normal to the long walls
    pts = log.points(side)
    assert len(pts) > 100
    err = np.minimum(np.abs(pts[:, 1]), np.abs(pts[:, 1] - 4.0))
    assert np.all(err < 4 * (noise[0] + noise[1] * 2.0) + 1e-3)
    assert np.median(err) < 0.02
    # No point anywhere is plotted far beyond a wall.
    allp = log.points()
    outside = np.array([plan.free.distance(Point(p)) for p in allp[::5]])
    assert np.all(outside < 0.2)


def test_specular_grazing_beams_give_max_range() -> None:
    plan = _box_plan(40.0, 2.0, [[5.0, 1.0], [35.0, 1.0]])  # a long corridor
    kw = {
        "noise": (0.0, 0.0),
        "dropout": 0.0,
        "beam_width_deg": 10.0,
        "max_range": 6.0,
        "heading_jitter_deg": 0.0,
    }
    log = simulate_log(plan, critical_angle_deg=60.0, **kw)
    # 22.5 deg off the heading the side wall is met at 62.5-72.5 deg incidence: reflected away.
    oblique = np.isin(log.transducer, (1, 7, 9, 15))
    assert np.all(log.range[oblique] == 6.0)
    side = np.isin(log.transducer, (4, 12))
    np.testing.assert_allclose(log.range[side], 0.8, atol=1e-3)
    # A rougher surface (larger critical angle) returns them.
    rough = simulate_log(plan, critical_angle_deg=80.0, **kw)
    assert np.all(rough.range[oblique] < 6.0)


def test_noise_grows_with_range_and_dropout() -> None:
    plan = _box_plan(10.0, 4.0, [[5.0, 2.0], [5.0, 2.0 + 1e-6]])
    wp = np.array([[1.0, 2.0], [9.0, 2.0]])
    clean = simulate_log(plan, wp, noise=(0.0, 0.0), dropout=0.0, spacing=0.05)
    noisy = simulate_log(plan, wp, noise=(0.0, 0.02), dropout=0.0, spacing=0.05, seed=5)
    both = clean.valid() & noisy.valid()
    err = noisy.range[both] - clean.range[both]
    near, far = clean.range[both] < 1.5, clean.range[both] > 3.0
    assert np.std(err[far]) > 2 * np.std(err[near])
    dropped = simulate_log(plan, wp, dropout=0.3, spacing=0.05, seed=5)
    frac = 1 - dropped.valid().sum() / clean.valid().sum()
    assert 0.25 < frac < 0.35


def test_poses_follow_the_path_and_turn_in_place() -> None:
    wp = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]])
    poses = path_poses(wp, spacing=0.25, turn_step=math.radians(30))
    assert np.allclose(poses[0], [0, 0, 0]) and np.allclose(poses[-1], [2, 1, math.pi / 2])
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.all(step <= 0.25 + 1e-12)
    turning = step == 0
    assert turning.sum() == 3  # 90 deg corner in 30 deg steps, in place at (2, 0)
    assert np.allclose(poses[1:][turning, :2], [2.0, 0.0])
    assert np.all(np.abs(np.diff(poses[:, 2])) <= math.radians(30) + 1e-12)
    with pytest.raises(ValueError, match="spacing"):
        path_poses(wp, spacing=0.0)
    with pytest.raises(ValueError, match="K >= 2"):
        path_poses(wp[:1])


def test_exact_poses_by_default_and_odometry_drift() -> None:
    plan = load_plan("room")
    exact = simulate_log(plan)
    line = LineString(plan.path)
    assert max(line.distance(Point(p)) for p in exact.pose[::50, :2]) < 1e-5
    drift = simulate_log(plan, odometry_drift=0.02)
    np.testing.assert_array_equal(drift.range, exact.range)  # same world, same sensing
    np.testing.assert_allclose(drift.pose[0], exact.pose[0])
    gap = np.hypot(*(drift.pose[:, :2] - exact.pose[:, :2]).T)
    assert gap[-1] > 0.01 and gap[-1] > gap[len(gap) // 10]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beam_width_deg": -1.0}, "beam_width_deg"),
        ({"max_range": math.inf}, "max_range"),
        ({"critical_angle_deg": 120.0}, "critical_angle_deg"),
        ({"noise": (-0.1, 0.0)}, "noise"),
        ({"dropout": 2.0}, "dropout"),
        ({"transducers": 0}, "transducers"),
        ({"odometry_drift": -1.0}, "odometry_drift"),
    ],
)
def test_bad_simulation_parameters(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        simulate_log(_box_plan(), **kwargs)


def test_plan_without_path_needs_waypoints() -> None:
    plan = FloorPlan.from_polygons(box(0, 0, 4, 4))
    with pytest.raises(ValueError, match="no robot path"):
        simulate_log(plan)
    assert len(simulate_log(plan, [[1, 1], [3, 3]])) > 0


# --- scans ---------------------------------------------------------------------------------------


def test_scan_at_a_pose() -> None:
    plan = load_plan("room")
    pose = np.array([4.5, 2.0, 0.3])
    scan = simulate_scan(plan, pose, turns=4, noise=(0.0, 0.0), dropout=0.0)
    assert isinstance(scan, Scan)
    np.testing.assert_array_equal(scan.pose, pose)
    assert 50 <= len(scan) <= 64  # 4 ring readings of 16
    world = scan.world_points()
    assert all(plan.free.buffer(0.01).contains(Point(p)) for p in world)
    # Robot frame: rotating the robot by 90 deg (4 transducer steps) sees the same world points.
    turned = simulate_scan(
        plan, pose + np.array([0, 0, math.pi / 2]), noise=(0.0, 0.0), dropout=0.0
    )
    d, _ = cKDTree(turned.world_points()).query(world)
    assert len(turned) == len(scan) and np.all(d < 2e-3)
    # The scan's points are what the ring reads there: the first ring reading equals a log's.
    log = simulate_log(
        plan,
        [pose[:2], pose[:2] + 0.5 * np.array([np.cos(0.3), np.sin(0.3)])],
        noise=(0.0, 0.0),
        dropout=0.0,
        spacing=1.0,
        heading_jitter_deg=0.0,
    )
    first = log.points(log.scan == 0)
    d, _ = cKDTree(world).query(first)
    assert np.all(d < 1e-9)
    with pytest.raises(ValueError, match="pose"):
        simulate_scan(plan, [1.0, 2.0])


def test_scan_points_in_robot_frame_face_the_near_wall() -> None:
    plan = _box_plan(10.0, 4.0)
    scan = simulate_scan(plan, [9.0, 2.0, 0.0], noise=(0.0, 0.0), dropout=0.0)
    ahead = scan.points[np.abs(scan.points[:, 1]) < 0.05]
    assert np.any(np.abs(ahead[:, 0] - 1.0) < 2e-3)  # the wall 1 m ahead, on the x axis
    assert np.all(ahead[:, 0] > 0)  # the wall behind is 9 m away: beyond the 6 m max range


# --- bundled data and the CLI --------------------------------------------------------------------


def _recipe(name: str) -> list[str]:
    text = (ROOT / "static_data" / name / "RECIPE.md").read_text()
    (line,) = [ln for ln in text.splitlines() if ln.startswith("hecmap simulate ")]
    return shlex.split(line)[1:]


@pytest.mark.parametrize("name", BUNDLED)
def test_recipe_regenerates_bundled_log_byte_for_byte(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = _recipe(name)
    out = argv.index("--out") + 1
    assert argv[out] == f"static_data/{name}/sonar.log"
    monkeypatch.chdir(ROOT)
    argv[out] = str(tmp_path / "sonar.log")
    assert cli.main(argv) == 0
    assert "valid points" in capsys.readouterr().out
    committed = (ROOT / "static_data" / name / "sonar.log").read_bytes()
    assert (tmp_path / "sonar.log").read_bytes() == committed


def test_bundled_logs_sizes_and_counts() -> None:
    total = sum(p.stat().st_size for p in (ROOT / "static_data").rglob("*") if p.is_file())
    assert total < 2_000_000
    room = load_log("room")
    assert 2500 <= len(room.points()) <= 3500
    floor = load_log("floor")
    x0, y0 = floor.points().min(axis=0)
    x1, y1 = floor.points().max(axis=0)
    assert x1 - x0 == pytest.approx(20.0, abs=0.5) and y1 - y0 == pytest.approx(15.0, abs=0.5)


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_log_covers_every_wall(name: str) -> None:
    """Every wall segment longer than 0.5 m has sonar points near it (so a map can learn it)."""
    plan, log = load_plan(name), load_log(name)
    tree = cKDTree(log.points())
    for x0, y0, x1, y1 in plan.segments():
        length = math.hypot(x1 - x0, y1 - y0)
        if length < 0.5:
            continue
        t = np.linspace(0.1, 0.9, 5)[:, None]
        probes = np.array([x0, y0]) + t * np.array([x1 - x0, y1 - y0])
        d, _ = tree.query(probes)
        assert np.median(d) < 0.35, f"wall {(x0, y0, x1, y1)} poorly covered"


def test_cli_simulate_help_and_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--help"])
    assert "hecmap simulate static_data/room/plan.geojson" in capsys.readouterr().out
    out = str(tmp_path / "x.log")
    assert cli.main(["simulate", "room", "--spacing", "-1", "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hecmap: error:") and "spacing" in err and err.count("\n") == 1
    assert cli.main(["simulate", "nowhere", "--out", out]) == 2
    assert "bundled" in capsys.readouterr().err
    assert cli.main(["simulate", "room", "--noise", "0.1", "--out", out]) == 2
    assert not Path(out).exists()


def test_cli_simulate_custom_ring(tmp_path: Path) -> None:
    out = tmp_path / "r.log"
    args = [
        "simulate",
        "room",
        "--transducers",
        "8",
        "--beam-width",
        "30",
        "--max-range",
        "4",
        "--spacing",
        "0.5",
        "--seed",
        "7",
        "--out",
        str(out),
    ]
    assert cli.main(args) == 0
    log = load_log(out)
    assert set(np.unique(log.transducer)) == set(range(8))
    assert log.max_range == 4.0 and log.beam_width == pytest.approx(math.radians(30))
    assert np.all(log.range <= 4.0)


def test_simulate_many_polygons_plan() -> None:
    """Outlines may be several polygons (a MultiPolygon of free space)."""
    plan = FloorPlan.from_polygons(
        Polygon([(0, 0), (3, 0), (3, 3), (0, 3)]).union(box(5, 0, 8, 3)), path=[[1, 1], [2, 2]]
    )
    assert plan.free.geom_type == "MultiPolygon"
    again = plan_from_geojson(plan_to_geojson(plan))
    assert again.free.area == pytest.approx(18.0)
    assert len(simulate_log(again).points()) > 0


def test_robot_must_stay_in_free_space() -> None:
    plan = FloorPlan.from_polygons(box(0, 0, 8, 6), [box(3, 2, 4, 3)], name="t")
    with pytest.raises(ValueError, match=r"pose \(3.5, 2.5\) is not in the free space"):
        simulate_scan(plan, [3.5, 2.5, 0.0])
    with pytest.raises(ValueError, match=r"path leg 0 .* leaves the free space"):
        simulate_log(plan, [[1.0, 2.5], [7.0, 2.5]])
    with pytest.raises(ValueError, match="free space"):
        simulate_scan(plan, [9.0, 1.0, 0.0])
