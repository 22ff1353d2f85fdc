"""Returns deep in the map's explored space score lower (hecmap.freespace, free_space=True)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely
from fakes import map_of
from shapely.geometry import box

from hecmap.coarse_to_fine import StagedScorer
from hecmap.freespace import FACTOR, MARGIN, FreeSpace, FreeSpaceScorer, with_free_space
from hecmap.grid import CertaintyGrid
from hecmap.localize import HECScorer, make_scorer
from hecmap.mapping import with_points
from hecmap.se2 import robot_to_world
from hecmap.tracking import Tracker, track

#: Two walls at y = +-1 m along x in [-3, 13]; the corridor between them is what was seen free.
XS = np.arange(-3.0, 14.0, 0.5)
CORRIDOR = box(-3.0, -1.0, 13.0, 1.0)


def corridor_map(explored=CORRIDOR):
    walls = np.vstack([np.column_stack((XS, np.full(XS.size, y))) for y in (1.0, -1.0)])
    m = map_of(walls, np.tile(np.diag([0.15**2, 0.02**2]), (walls.shape[0], 1, 1)))
    return dataclasses.replace(m, explored=explored)


def test_the_raster_agrees_with_the_exact_distance_to_the_edge() -> None:
    """A point is deep when it lies more than the margin inside the region: the raster agrees
    with shapely's exact distance everywhere but within a cell of the deep region's edge."""
    region = box(0.0, 0.0, 4.0, 3.0).union(box(3.0, 2.0, 6.0, 5.0))
    space = FreeSpace(region, margin=0.3, resolution=0.05)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1.0, 7.0, size=(4000, 2))
    exact = shapely.contains_xy(region, pts[:, 0], pts[:, 1]) & (
        shapely.distance(region.boundary, shapely.points(pts)) > 0.3
    )
    got = space.deep(pts)
    near = np.abs(shapely.distance(region.buffer(-0.3).boundary, shapely.points(pts))) < 0.08
    assert np.array_equal(got[~near], exact[~near])
    assert got.sum() > 500 and (~got).sum() > 1000
    assert space.deep(np.array([[2.0, 1.5], [0.1, 1.5], [50.0, -40.0]])).tolist() == [
        True,
        False,
        False,
    ]
    assert space.deep(pts.reshape(40, 100, 2)).shape == (40, 100)
    assert abs(space.area - region.buffer(-0.3).area) < 0.1


def test_a_deep_return_costs_ln_factor_at_the_floor_and_nothing_on_a_surface() -> None:
    """Far from every node a deep return scores the outlier floor ln(FACTOR) lower; on a wall
    (never deep: the margin) or outside the explored space it scores as before."""
    m = corridor_map()
    base = make_scorer(m)
    scorer = with_free_space(base, m.explored)
    pts = np.array([[5.0, 0.0], [5.0, 1.0], [5.0, 3.0], [20.0, 0.0]])
    b, f = base.field(pts), scorer.field(pts)
    assert f[0] == pytest.approx(b[0] - math.log(FACTOR), abs=1e-6)
    assert np.allclose(f[1:], b[1:])
    assert np.array_equal(scorer.explained(pts), base.explained(pts))


def test_free_space_tells_a_look_alike_pose_from_the_truth() -> None:
    """A scan of one wall plus returns through a doorway 0.8 m behind it fits the corridor's
    two walls equally at the truth (robot at y = 0, the wall at y = +1) and at its mirror
    (robot at y = -2: the wall at y = -1, the doorway returns inside the corridor). Only free
    space separates them: there the doorway returns lie deep in seen-free space."""
    m = corridor_map()
    wall = np.column_stack((np.linspace(-2.0, 2.0, 30), np.full(30, 1.0)))
    door = np.column_stack((np.linspace(-0.4, 0.4, 10), np.full(10, 1.8)))
    scan = np.vstack((wall, door))
    truth, mirror = np.array([5.0, 0.0, 0.0]), np.array([5.0, -2.0, 0.0])
    base = make_scorer(m)
    scorer = with_free_space(base, m.explored)
    prepared = base.prepare(scan)
    b = base.score(prepared, np.vstack((truth, mirror)))
    assert b[0] == pytest.approx(b[1], abs=1e-3)  # the map's likelihood cannot tell
    f = scorer.score(scorer.prepare(scan), np.vstack((truth, mirror)))
    assert f[0] == pytest.approx(b[0], abs=1e-6)
    assert f[0] - f[1] == pytest.approx(10 / 40 * math.log(FACTOR), rel=0.02)
    world = robot_to_world(scan, mirror)
    assert scorer.space.deep(world).sum() == 10


@pytest.mark.parametrize("staged", [False, True])
def test_the_focus_cache_scores_as_the_full_score(staged) -> None:
    """Through the climb's focus cache the wrapped scorer scores exactly as without it, on one
    HEC scorer and on every stage of a coarse-to-fine one."""
    m = corridor_map()
    rng = np.random.default_rng(1)
    scan = np.vstack(
        (
            np.column_stack((rng.uniform(-3, 3, 40), np.full(40, 1.0))),
            rng.uniform(-0.8, 0.8, size=(20, 2)),
        )
    )
    base = (
        StagedScorer([(HECScorer(m, spread=s), None) for s in (0.2, 0.05)])
        if staged
        else HECScorer(m)
    )
    scorer = with_free_space(base, m.explored)
    stages = scorer.stages if staged else [(scorer, None)]
    for sc, _ in stages:
        assert isinstance(sc, FreeSpaceScorer)
        prepared = sc.prepare(scan)
        pose = np.array([5.0, -0.1, 0.02])
        focus = sc.focus(prepared, pose, slack=0.5)
        poses = pose + rng.uniform(-0.05, 0.05, size=(12, 3)) * [1, 1, 0.1]
        assert np.allclose(focus.score(poses), sc.score(prepared, poses), rtol=1e-5, atol=1e-6)
        assert (sc.space.deep(robot_to_world(prepared.samples, pose))).any()


def test_learned_points_and_free_space_compose() -> None:
    """With learned points beside the map (the tracker's learn=True) the focus still serves the
    wrapped score."""
    m = corridor_map()
    union = with_points(
        make_scorer(m), np.column_stack((np.arange(0.0, 4.0, 0.1), np.full(40, 3.0)))
    )
    scorer = with_free_space(union, m.explored)
    scan = np.column_stack((np.linspace(-2, 2, 25), np.linspace(-0.5, 1.0, 25)))
    prepared = scorer.prepare(scan)
    pose = np.array([4.0, 0.0, 0.0])
    focus = scorer.focus(prepared, pose, slack=0.5)
    poses = pose + np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, -0.05, 0.01]])
    assert np.allclose(focus.score(poses), scorer.score(prepared, poses), rtol=1e-5, atol=1e-6)


def test_bad_input_is_refused_with_a_reason() -> None:
    m = corridor_map()
    with pytest.raises(ValueError, match="explored space"):
        FreeSpace(None)
    with pytest.raises(ValueError, match="margin"):
        FreeSpace(CORRIDOR, margin=-1.0)
    with pytest.raises(ValueError, match="resolution"):
        FreeSpace(CORRIDOR, resolution=0.0)
    with pytest.raises(ValueError, match="factor"):
        with_free_space(make_scorer(m), CORRIDOR, factor=0.5)
    grid = CertaintyGrid(np.zeros((10, 10)), np.zeros(2), 0.1)
    with pytest.raises(ValueError, match="certainty grid"):
        with_free_space(make_scorer(grid), CORRIDOR)
    from test_tracking_void import corridor_run

    with pytest.raises(ValueError, match="free_space=True needs a map that carries its explored"):
        Tracker(corridor_map(explored=None), corridor_run(), free_space=True)


def test_the_tracker_climbs_on_the_free_space_score() -> None:
    """free_space=True: the tracker's climbs score through the wrapper; where no return of the
    run lies deep (the robot in the corridor, its returns on the walls) every pose is the
    default's, and the margin is the module's."""
    from test_tracking_void import corridor_run

    run = corridor_run()
    m = corridor_map()
    t = Tracker(m, run, window=8, free_space=True)
    assert isinstance(t.scorer, FreeSpaceScorer) and t.scorer.space.margin == MARGIN
    a = t.result()
    b = track(m, run, window=8)
    assert np.allclose(a.poses, b.poses) and all(w.matched for w in a.windows)
    assert not Tracker(m, run, window=8)._free


def test_learning_keeps_the_free_space_score() -> None:
    """learn=True: once the tracker has learned returns where its map is silent, its climbs
    score the map and the learned points together, still through free space."""
    from test_tracking_void import corridor_run, offset_map

    from hecmap.mapping import UnionScorer

    m = dataclasses.replace(offset_map(), explored=CORRIDOR)
    run = corridor_run()
    t = Tracker(m, run, window=4, learn=True, void=True, relocalize=None, free_space=True)
    t.result()
    assert len(t.learned) > 0
    assert isinstance(t.scorer, FreeSpaceScorer) and isinstance(t.scorer.base, UnionScorer)
