"""The match covariance: what a window's scan constrains (hecmap.tracking.match_covariance)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fakes import look_alike_run

from hecmap import se2
from hecmap.localize import PointMap, make_scorer
from hecmap.model import HECKohonen
from hecmap.tracking import DISTINCT_CAP, match_covariance

FLOOR = np.array([0.1, 0.1, math.radians(5.0)])  # the calibrator's default match error


def _walls(segments: list[tuple[float, float, float, float]], spacing: float = 0.02) -> np.ndarray:
    """Points every ``spacing`` m along wall segments ``(x0, y0, x1, y1)``."""
    out = []
    for x0, y0, x1, y1 in segments:
        n = max(2, int(math.hypot(x1 - x0, y1 - y0) / spacing))
        t = np.linspace(0.0, 1.0, n)
        out.append(np.column_stack((x0 + t * (x1 - x0), y0 + t * (y1 - y0))))
    return np.vstack(out)


CORRIDOR = [(-15.0, -1.0, 15.0, -1.0), (-15.0, 1.0, 15.0, 1.0)]  # 30 m long, 2 m wide, along x
BOX = [(-2.0, -1.5, 2.0, -1.5), (2.0, -1.5, 2.0, 1.5), (2.0, 1.5, -2.0, 1.5)]
BOX += [(-2.0, 1.5, -2.0, -1.5)]  # a closed 4 x 3 m room


def _scan(world: np.ndarray, pose: np.ndarray, reach: float, rng: Any) -> np.ndarray:
    """The wall points within ``reach`` of ``pose``, subsampled and noisy, in its robot frame."""
    near = world[np.hypot(*(world - pose[:2]).T) < reach][::5]
    return se2.world_to_robot(near + rng.normal(0.0, 0.01, near.shape), pose)


def _sd_in(cov: np.ndarray, theta: float) -> float:
    """Standard deviation of the robot-frame translation along world heading ``theta``."""
    u = np.array([math.cos(theta), math.sin(theta)])
    return float(math.sqrt(u @ cov[:2, :2] @ u))


@pytest.fixture(scope="module")
def corridor_maps():
    world = _walls(CORRIDOR)
    return world, {"points": PointMap(world), "hec": HECKohonen(random_state=0).fit(world)}


@pytest.mark.parametrize("kind", ["points", "hec"])
@pytest.mark.parametrize("heading", [0.0, 0.7])
def test_a_corridor_window_is_long_along_the_corridor_short_across(
    corridor_maps, kind, heading
) -> None:
    world, maps = corridor_maps
    rng = np.random.default_rng(1)
    pose = np.array([2.0, 0.1, heading])
    local = _scan(world, pose, 3.0, rng)
    cov = match_covariance(make_scorer(maps[kind]), local, pose, FLOOR)
    # in the robot frame: the corridor runs at -heading
    along, across = _sd_in(cov, -heading), _sd_in(cov, math.pi / 2 - heading)
    # (a point map's field ripples along its points: some information along, not none)
    assert along > 3 * across, (along, across)
    assert across < 1.5 * FLOOR[0]
    assert math.sqrt(cov[2, 2]) < 3 * FLOOR[2]  # two parallel walls fix the heading
    # never more than the floor claims, in any direction
    white = cov / np.outer(FLOOR, FLOOR)
    assert np.linalg.eigvalsh(white).min() >= 1.0 - 1e-9
    assert np.allclose(cov, cov.T)


def test_a_closed_room_constrains_every_direction() -> None:
    world = _walls(BOX)
    rng = np.random.default_rng(2)
    pose = np.array([0.3, -0.2, 0.4])
    local = _scan(world, pose, 10.0, rng)
    cov = match_covariance(make_scorer(PointMap(world)), local, pose, FLOOR)
    white = np.linalg.eigvalsh(cov / np.outer(FLOOR, FLOOR))
    assert white.min() >= 1.0 - 1e-9 and white.max() < 4.0, white  # about the floor everywhere


def test_a_scan_the_map_does_not_see_is_not_constrained() -> None:
    world = _walls(BOX)
    far = np.array([[40.0, 0.0], [41.0, 1.0], [42.0, -1.0], [40.5, 2.0]])  # nothing mapped there
    cov = match_covariance(make_scorer(PointMap(world)), far, np.zeros(3), FLOOR)
    white = np.linalg.eigvalsh(cov / np.outer(FLOOR, FLOOR))
    assert np.allclose(white, DISTINCT_CAP)


def test_a_corridor_run_is_tracked_without_sliding_along_it() -> None:
    """A 20 m corridor (2 m wide) and a room at its end, mapped from one simulated run and
    tracked along another (true odometry: every error is the tracker's). Mid-corridor windows
    fix the pose across the corridor but hardly along it; weighed by what they constrain
    (``distinct``), the matches no longer pull the pose along the corridor."""
    from shapely.geometry import box

    from benchmarks.bench_track import ate
    from hecmap.floorplan import FloorPlan
    from hecmap.simulate import simulate_log
    from hecmap.tracking import track

    path = [(1, 1), (19, 1), (22, 1), (22, 2), (19, 1.2), (1, 1.2)]
    plan = FloorPlan.from_polygons(box(0, 0, 20, 2).union(box(20, -1, 24, 3)), path=path)
    model = HECKohonen(random_state=0).fit(simulate_log(plan, seed=0).points())
    run = simulate_log(plan, np.asarray(path) + np.array([0.0, 0.1]), seed=3)
    fixed = ate(track(model, run, start=run.pose[0]), run.pose)[0]
    weighed = ate(track(model, run, start=run.pose[0], distinct=True), run.pose)[0]
    assert weighed < 0.2, f"ATE {weighed:.3f} m with the match covariance"
    assert weighed < fixed, f"{weighed:.3f} m, no better than the fixed match error's {fixed:.3f}"


@pytest.mark.parametrize("shift", [(0.6, 0.0), (0.5, 0.3)])
def test_an_update_between_two_modes_keeps_the_prediction_on_probation(shift) -> None:
    """Without the gate (and without re-localization), one window of a room run replaced by
    the room seen from a path shifted by ``shift`` m is a match the Kalman update blends with
    the prediction, to a pose 0.3 m off that explains less than either. With ``probation`` the
    window keeps its prediction, flagged, and the next window (a real one) does not leave the
    truth for the look-alike."""
    from benchmarks.bench_track import ate
    from hecmap import load_log
    from hecmap.tracking import track

    model = HECKohonen(random_state=0).fit(load_log("room").points())
    phantom, truth = look_alike_run(shift)
    k = 8
    off = {}
    for probation in (False, True):
        r = track(model, phantom, start=truth[0], window=12, gate=None, relocalize=None,
                  probation=probation)  # fmt: skip
        w = r.windows[k]
        off[probation] = float(np.hypot(*(w.pose[:2] - truth[w.ref, :2])))
    assert not w.matched and w.reason.startswith("between modes"), w.reason
    assert np.allclose(w.pose, w.predicted)
    nxt = r.windows[k + 1]  # climbed from the look-alike too, it lands on the truth again
    assert nxt.matched and float(np.hypot(*(nxt.pose[:2] - truth[nxt.ref, :2]))) < 0.1
    assert off[True] < 0.1 < 0.2 < off[False], off
    assert ate(r, truth)[0] < 0.15  # the target
