"""A window the map is void for at the prediction is not climbed (hecmap.tracking, void=True)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fakes import map_of

from hecmap.log import SonarLog
from hecmap.tracking import MIN_POINTS, track

#: The corridor the robot drives: walls at y = +-1 m, 10 m along x.
HALF_WIDTH = 1.0
#: The map's walls lie this far (m, in y) from the corridor's: every return, at the true pose,
#: is farther than the known-space reach (0.3 m) from them, yet close enough for the wide
#: first stage's tails to pull the climb onto them.
OFFSET = 0.6


def corridor_run(n_scans: int = 21, step: float = 0.5) -> SonarLog:
    """A 16-transducer ring driven along the corridor's axis with exact odometry: each return at
    the range to the wall its bearing meets (none along the axis)."""
    bearing = np.radians(22.5) * np.arange(16)
    s = np.sin(bearing)
    with np.errstate(divide="ignore"):
        rng = np.where(np.abs(s) > 0.2, HALF_WIDTH / np.abs(s), np.inf)
    n = 16 * n_scans
    x = step * np.repeat(np.arange(n_scans), 16)
    return SonarLog(
        time=0.1 * np.repeat(np.arange(n_scans), 16).astype(np.float64),
        scan=np.repeat(np.arange(n_scans), 16),
        transducer=np.tile(np.arange(16), n_scans),
        pose=np.column_stack((x, np.zeros(n), np.zeros(n))),
        range=np.tile(rng, n_scans),
        bearing=np.tile(bearing, n_scans),
        offset=np.zeros((n, 2)),
        max_range=6.0,
        beam_width=math.radians(25.0),
    )


def offset_map():
    """Nodes along both walls of the corridor, shifted by :data:`OFFSET` in y."""
    xs = np.arange(-3.0, 14.0, 1.0)
    means = np.vstack(
        [np.column_stack((xs, np.full(xs.size, y + OFFSET))) for y in (HALF_WIDTH, -HALF_WIDTH)]
    )
    covs = np.tile(np.diag([0.3**2, 0.02**2]), (means.shape[0], 1, 1))
    return map_of(means, covs)


@pytest.mark.parametrize("window", [4, 8])
def test_a_void_window_keeps_its_prediction(window) -> None:
    """At the true poses no return is within reach of a mapped wall: the climb (no gate, no
    re-localization, to isolate it) follows the nodes' tails onto the walls 0.6 m away; with
    ``void`` the windows are not climbed, say why, and keep their exact predictions."""
    run = corridor_run()
    m = offset_map()
    free = track(m, run, window=window, gate=None, relocalize=None)
    first = free.windows[0]
    assert first.known * first.n_points < MIN_POINTS  # void at the prediction ...
    assert first.matched and abs(first.pose[1]) > 0.4  # ... yet climbed onto the far walls
    kept = track(m, run, window=window, gate=None, relocalize=None, void=True)
    assert all(w.reason.startswith("void:") and not w.matched for w in kept.windows)
    assert all(np.allclose(w.pose, w.predicted) for w in kept.windows)
    ref = np.array([w.ref for w in kept.windows])
    assert np.abs(kept.poses[:, 1] - run.pose[ref, 1]).max() < 1e-9


def test_void_needs_the_known_space_rule_and_leaves_covered_windows_alone() -> None:
    """Without the known-space rule there is no known space to judge: ``void`` does nothing;
    on a map of the corridor itself (every return known) it changes no window."""
    run = corridor_run()
    m = offset_map()
    a = track(m, run, window=8, gate=None, relocalize=None, known=None, void=True)
    b = track(m, run, window=8, gate=None, relocalize=None, known=None)
    assert np.allclose(a.poses, b.poses) and not any(w.reason for w in a.windows)
    xs = np.arange(-3.0, 14.0, 1.0)
    walls = np.vstack([np.column_stack((xs, np.full(xs.size, y))) for y in (1.0, -1.0)])
    true_map = map_of(walls, np.tile(np.diag([0.3**2, 0.02**2]), (walls.shape[0], 1, 1)))
    c = track(true_map, run, window=8, void=True)
    d = track(true_map, run, window=8)
    assert np.allclose(c.poses, d.poses) and all(w.matched for w in c.windows)
