"""The changed-world fixture: the bundled floor edited in memory and simulated again."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import box

from hecmap.io.floorplan import load_plan
from hecmap.simulate import FLOOR_ADDED, FLOOR_REMOVED, changed_world


def _near(points: np.ndarray, poly, margin: float = 0.1) -> int:
    x0, y0, x1, y1 = poly.bounds
    inside = (points[:, 0] > x0 - margin) & (points[:, 0] < x1 + margin)
    inside &= (points[:, 1] > y0 - margin) & (points[:, 1] < y1 + margin)
    return int(inside.sum())


def test_changed_floor_sees_the_added_box_and_not_the_removed_table() -> None:
    world = changed_world()
    assert world.added == FLOOR_ADDED and world.removed == FLOOR_REMOVED
    np.testing.assert_allclose(world.added_centers, [[7.0, 11.8]])
    np.testing.assert_allclose(world.removed_centers, [[2.25, 2.0]])
    old, new = world.log.points(), world.new_log.points()
    assert _near(old, world.added[0]) == 0 < 20 < _near(new, world.added[0])
    assert _near(new, world.removed[0]) == 0 < 50 < _near(old, world.removed[0])
    # same path, same sensor: the rest of the floor is seen as before
    assert world.new_log.n_scans == world.log.n_scans
    assert np.array_equal(world.new_log.pose[:, :2], world.log.pose[:, :2])
    # the bundled plan is untouched: loading it again gives the original walls
    again = load_plan("floor")
    assert again.free.equals(world.plan.free) and not world.edited.free.equals(world.plan.free)


def test_changed_world_passes_simulator_options_through() -> None:
    world = changed_world(odometry_drift=0.02, seed=3)
    drift = np.hypot(*(world.new_log.pose[-1, :2] - world.log.pose[-1, :2]))
    assert drift > 0.01  # the new run's odometry drifts; the bundled one is exact


def test_bad_edits_are_refused_with_the_reason() -> None:
    plan = load_plan("floor")
    with pytest.raises(ValueError, match=r"add\[0\] is not inside the free space"):
        plan.edited(add=[box(1.6, 1.6, 2.0, 2.0)])  # on the table
    with pytest.raises(ValueError, match=r"remove\[0\] covers no obstacle"):
        plan.edited(remove=[box(4.0, 3.0, 4.5, 3.5)])
    with pytest.raises(ValueError, match=r"remove\[0\] reaches outside"):
        plan.edited(remove=[box(-1.0, 1.0, 0.5, 2.0)])
    with pytest.raises(ValueError, match="only 'floor' has a default edit"):
        changed_world("room")
