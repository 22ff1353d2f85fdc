"""Mapping while tracking (hecmap.mapping) and tracking where the map is silent."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.bench_track import drifted, with_poses
from hecmap import load_log, load_plan
from hecmap.grid import CertaintyGrid
from hecmap.localize import PointMap, make_scorer
from hecmap.mapping import KnownSpace, LearnedPoints, UnionScorer, surface_samples, with_points
from hecmap.model import HECKohonen
from hecmap.simulate import simulate_log
from hecmap.tracking import KNOWN, Tracker, default_window, track, window_bounds


@pytest.fixture(scope="module")
def west_floor():
    """The bundled floor's map from the readings taken west of x = 10 m only, and a new run of
    the whole floor (drifting odometry, true poses) that leaves that map eastwards: windows 60
    to 90 of it, where the robot crosses from the mapped rooms into the unmapped ones."""
    log = load_log("floor")
    model = HECKohonen(random_state=0).fit(log.subset(log.pose[:, 0] < 10.0).points())
    truth = simulate_log(load_plan("floor"), seed=3)
    run = with_poses(truth, drifted(truth.pose, seed=3))
    b = window_bounds(run, default_window(run))
    part = (np.arange(len(run)) >= b[60]) & (np.arange(len(run)) < b[90])
    return model, run.subset(part), truth.pose[part]


def test_learned_points_keep_one_return_per_cell() -> None:
    learned = LearnedPoints(cell=0.1)
    assert learned.add([[0.01, 0.01], [0.02, 0.03], [0.5, 0.5]]) == 2
    assert learned.add([[0.05, 0.05], [np.nan, 0.0]]) == 0  # its cell is taken; NaN dropped
    assert learned.add(np.array([[1.0, 1.0]])) == 1
    np.testing.assert_allclose(learned.points, [[0.01, 0.01], [0.5, 0.5], [1.0, 1.0]])
    assert len(learned) == 3
    with pytest.raises(ValueError, match="cell"):
        LearnedPoints(cell=0.0)


def test_learned_points_score_beside_the_map() -> None:
    model = HECKohonen(random_state=0).fit(load_log("room").points())
    base = make_scorer(model)
    assert with_points(base, np.zeros((0, 2))) is base
    far = np.array([[50.0, 50.0], [50.2, 50.0], [50.4, 50.0]])
    union = with_points(base, far)
    last = union.stages[-1][0]
    assert isinstance(last, UnionScorer)
    assert not base.explained(far).any() and union.explained(far).all()
    walls = load_log("room").points()[:200]
    np.testing.assert_array_equal(union.explained(walls), base.explained(walls))
    # the field is the larger of the two: never below the map's own
    assert np.all(union.field(walls) >= base.field(walls) - 1e-12)
    assert union.bounds[2] >= 50.4 and union.bounds[0] == base.bounds[0]
    points = with_points(make_scorer(PointMap(walls)), far)
    assert points.points.shape == (203, 2) and points.explained(far).all()
    grid = CertaintyGrid.from_log(load_log("room"), resolution=0.1)
    with pytest.raises(ValueError, match="learn=False"):
        with_points(make_scorer(grid), far)
    with pytest.raises(ValueError, match="learn=False"):
        Tracker(grid, load_log("room"), learn=True)


def test_known_space_is_near_the_maps_surfaces() -> None:
    model = HECKohonen(random_state=0).fit(load_log("room").points())
    scorer = make_scorer(model)
    samples = surface_samples(scorer)
    assert samples.shape == (5 * scorer.stages[-1][0].n_nodes, 2)
    known = KnownSpace(scorer, reach=0.3)
    on = model.nodes_.means
    off = on + 5.0 + np.hypot(*np.ptp(on, axis=0))  # far beyond the room
    assert known.known(on).all() and not known.known(off).any()
    known.add(off)
    assert known.known(off).all() and known.share(np.vstack((on, off))) == 1.0
    assert known.share(np.zeros((0, 2))) == 0.0
    with pytest.raises(ValueError, match="reach"):
        KnownSpace(scorer, reach=0)


def test_leaving_the_map_the_tracker_coasts_instead_of_jumping(west_floor) -> None:
    """Out of its map the robot's windows are predicted into space the map never saw; the rooms
    of the map look like the unmapped ones, so a climb finds a look-alike room metres away that
    explains the window well. Where most of the window's returns fall outside the map's known
    space, such a far correction (and a re-localization) is refused: the tracker coasts on the
    calibrated odometry and stays near the truth, while without the rule it jumps."""
    model, run, truth = west_floor
    r = track(model, run, start=truth[0])
    err = np.hypot(*(r.poses[:, :2] - truth[[w.ref for w in r.windows], :2]).T)
    silent = [w for w in r.windows if w.known < KNOWN]
    assert len(silent) >= 5, "the run should leave the map"
    assert any("map is silent" in w.reason for w in silent)
    assert not any(w.relocalized for w in silent)
    free = track(model, run, start=truth[0], known=None)
    err_free = np.hypot(*(free.poses[:, :2] - truth[[w.ref for w in free.windows], :2]).T)
    # the run starts uncalibrated at window 60: coasting drifts about 1 m by its end; the
    # look-alike room is 10 m away
    assert err.max() < 1.5
    assert err_free.max() > 5.0
    with pytest.raises(ValueError, match="known"):
        Tracker(model, run, known=1.5)


def test_learning_maps_the_returns_the_map_does_not_explain(west_floor) -> None:
    """learn=True: the returns of the windows where the map is silent that the map does not
    explain become a point map scored beside it."""
    model, run, truth = west_floor
    tracker = Tracker(model, run, start=truth[0], learn=True)
    r = tracker.result()
    assert len(tracker.learned) > 0 and r.windows
    base = make_scorer(model)
    assert not base.explained(tracker.learned.points).any()
    # the learned returns are returns of windows where the map was silent, where they were seen
    silent = np.vstack([w.points for w in r.windows if w.known < KNOWN])
    covered = np.vstack([w.points for w in r.windows if w.known >= KNOWN])
    learned = tracker.learned.points.view("f8,f8").ravel()
    assert np.isin(learned, silent.view("f8,f8").ravel()).all()
    assert not np.isin(learned, covered.view("f8,f8").ravel()).any()
    # out of the map the tracker follows its own returns and is not pulled onto the look-alike
    # room 10 m away (it drifts more than coasting does here, ~2 m against ~1 m: README)
    err = np.hypot(*(r.poses[:, :2] - truth[[w.ref for w in r.windows], :2]).T)
    assert err.max() < 3.0
    assert isinstance(tracker.scorer.stages[-1][0], UnionScorer)
