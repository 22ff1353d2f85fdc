"""The certainty-grid baseline: the Moravec–Elfes cone model, rasterised in batches."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import scan_log
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hecmap.grid as grid_module
from hecmap.grid import CertaintyGrid, grid_nbytes, log_grid_bounds
from hecmap.io import load_log
from hecmap.io.floorplan import load_plan
from hecmap.log import points_log
from hecmap.metrics import grid_iou, wall_mask

BOUNDS = (-1.0, -3.0, 5.0, 3.0)


def test_one_sonar_reading_marks_arc_occupied_and_cone_free() -> None:
    g = CertaintyGrid.from_log(scan_log([3.0], [0.0]), 0.05, BOUNDS)
    # on the arc at 3 m: occupied, strongest on the axis and falling toward the cone edge
    arc = g.lookup([[3.0, 0.0], [3.0 * np.cos(0.1), 3.0 * np.sin(0.1)]])
    assert arc[0] > 0 and 0 < arc[1] < arc[0]
    # inside the cone before the arc: free; stronger near the transducer
    inside = g.lookup([[0.8, 0.0], [2.2, 0.0]])
    assert inside[0] < inside[1] < 0
    # outside the cone (12.5 degree half-angle), behind the robot and beyond the arc: unknown
    outside = g.lookup([[2.0, 2.0 * np.tan(np.radians(16))], [-0.5, 0.0], [3.5, 0.0]])
    assert np.all(outside == 0)


def test_laser_reading_is_a_single_ray() -> None:
    # the ray runs up the middle of a column of cells (x = 0.025), not along a cell boundary
    log = scan_log([2.0], [np.pi / 2], beam_deg=0.0, pose=(0.025, 0.0, 0.0))
    g = CertaintyGrid.from_log(log, 0.05, BOUNDS)
    assert g.lookup([[0.025, 2.0]])[0] > 0
    assert g.lookup([[0.025, 1.0]])[0] < 0
    # one cell to the side of the ray and beyond the hit nothing is known
    assert np.all(g.lookup([[0.08, 1.0], [-0.03, 1.0], [0.025, 2.3]]) == 0)
    assert np.count_nonzero(g.log_odds) == np.count_nonzero(g.log_odds[:, 20])  # one column


def test_rotation_and_translation_equivariance() -> None:
    """The same reading turned by 90 degrees gives the transposed grid (up to rasterisation)."""
    a = CertaintyGrid.from_log(scan_log([2.0], [0.0]), 0.05, (-3.0, -3.0, 3.0, 3.0))
    b = CertaintyGrid.from_log(scan_log([2.0], [np.pi / 2]), 0.05, (-3.0, -3.0, 3.0, 3.0))
    assert np.allclose(a.log_odds.T, b.log_odds, atol=0.02 * np.abs(a.log_odds).max())
    c = CertaintyGrid.from_log(
        scan_log([2.0], [0.0], pose=(1.0, 0.5, 0.0)), 0.05, (-2.0, -2.5, 4.0, 3.5)
    )
    assert np.allclose(a.log_odds, c.log_odds, atol=1e-5)


def test_transducer_offset_moves_the_cone() -> None:
    a = CertaintyGrid.from_log(
        scan_log([2.0], [0.0], pose=(0.0, 0.0, np.pi / 2), offset=(0.5, 0.0)), 0.05, BOUNDS
    )
    assert a.lookup([[0.0, 2.5]])[0] > 0  # the offset is turned with the robot


def test_evidence_is_an_area_integral_independent_of_sampling() -> None:
    log = scan_log([1.0, 2.5, 4.0], [0.0, 0.7, -0.9])
    coarse = CertaintyGrid.from_log(log, 0.05, BOUNDS, samples_per_cell=2.0).log_odds
    fine = CertaintyGrid.from_log(log, 0.05, BOUNDS, samples_per_cell=6.0).log_odds
    assert abs(coarse.sum() - fine.sum()) < 0.03 * np.abs(fine).sum()
    assert (
        np.sign(coarse[np.abs(fine) > 0.2]).tolist() == np.sign(fine[np.abs(fine) > 0.2]).tolist()
    )


@pytest.mark.parametrize(("r", "beam_deg"), [(1.0, 25.0), (3.7, 25.0), (2.5, 40.0), (3.0, 0.0)])
def test_total_evidence_is_the_integral_of_the_sensor_model(r: float, beam_deg: float) -> None:
    """Summed over cells, one reading's evidence is the closed-form integral of the cone model.

    Sonar (half-angle a, band half-width t, free end f = r - t): occupied
    ``l_occ (4a/3)(4tr/3) / res²`` and free ``l_free (4a/3)(f²/4) / res²``; a laser ray:
    ``l_occ (4t/3) / res`` and ``l_free (2f/3) / res``.
    """
    res, t = 0.05, 0.05
    l_occ, l_free = 0.8, -0.4
    a, f = np.radians(beam_deg) / 2, r - t
    if beam_deg > 0:
        occ, free = l_occ * (4 * a / 3) * (4 * t * r / 3), l_free * (4 * a / 3) * f**2 / 4
        occ, free = occ / res**2, free / res**2
    else:
        occ, free = l_occ * 4 * t / 3 / res, l_free * 2 * f / 3 / res
    for samples, rel in ((2.0, 0.02), (6.0, 0.003)):  # midpoint rule: error shrinks as h²
        g = CertaintyGrid.from_log(
            scan_log([r], [0.3], beam_deg=beam_deg),
            res,
            (-6.0, -6.0, 6.0, 6.0),
            l_occupied=l_occ,
            l_free=l_free,
            tolerance=t,
            samples_per_cell=samples,
        )
        total = g.log_odds.sum(dtype=np.float64)
        assert abs(total - (occ + free)) <= rel * (abs(occ) + abs(free))


def test_batching_does_not_change_the_result(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(0)
    log = scan_log(list(rng.uniform(0.3, 5.0, 40)), list(rng.uniform(-np.pi, np.pi, 40)))
    whole = CertaintyGrid.from_log(log, 0.05, BOUNDS).log_odds
    monkeypatch.setattr(grid_module, "_SAMPLE_BATCH", 997)
    batched = CertaintyGrid.from_log(log, 0.05, BOUNDS).log_odds
    assert np.allclose(whole, batched, atol=1e-6)


def test_misses_add_nothing_unless_asked() -> None:
    log = scan_log([6.0, 7.0, np.nan, 0.01], [0.0, 1.0, 2.0, 3.0])
    assert not np.any(CertaintyGrid.from_log(log, 0.1, (-7, -7, 7, 7)).log_odds)
    cleared = CertaintyGrid.from_log(log, 0.1, (-7, -7, 7, 7), free_on_miss=True)
    assert cleared.lookup([[3.0, 0.0]])[0] < 0 and cleared.log_odds.max() == 0


def test_repeated_readings_accumulate_and_clamp() -> None:
    one = CertaintyGrid.from_log(scan_log([2.0], [0.0]), 0.05, BOUNDS)
    ten = CertaintyGrid.from_log(scan_log([2.0] * 10, [0.0] * 10), 0.05, BOUNDS)
    assert np.allclose(ten.log_odds, np.clip(10 * one.log_odds, -10, 10), atol=1e-4)
    many = CertaintyGrid.from_log(scan_log([2.0] * 400, [0.0] * 400), 0.05, BOUNDS, clamp=3.0)
    assert np.abs(many.log_odds).max() == pytest.approx(3.0)


def test_from_points_and_lookup() -> None:
    pts = np.array([[0.01, 0.01], [0.02, 0.04], [1.0, 1.0], [np.nan, 0.0], [50.0, 50.0]])
    g = CertaintyGrid.from_points(pts, 0.1, (0.0, 0.0, 2.0, 2.0), l_occupied=0.5)
    assert g.shape == (20, 20) and g.nbytes == 20 * 20 * 4
    assert g.lookup([[0.05, 0.05], [1.05, 1.05], [0.5, 0.5], [-1.0, 0.0]]).tolist() == [
        1.0,
        0.5,
        0.0,
        0.0,
    ]
    assert g.bounds == (0.0, 0.0, 2.0, 2.0)
    p = g.probability()
    assert p[0, 0] == pytest.approx(1 / (1 + np.exp(-1.0))) and p[5, 5] == 0.5
    assert np.array_equal(g.cell_centers(g.occupied(0.55)), [[0.05, 0.05], [1.05, 1.05]])
    auto = CertaintyGrid.from_points(pts[:3], 0.1)
    assert np.all(auto.lookup(pts[:3]) > 0)


def test_points_log_uses_the_points() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 2.0]])
    g = CertaintyGrid.from_log(points_log(pts), 0.05)
    assert np.all(g.lookup(pts) > 0) and np.count_nonzero(g.log_odds) == 2


def test_bad_arguments() -> None:
    log = scan_log([2.0], [0.0])
    for res in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="resolution"):
            CertaintyGrid.from_log(log, res)
    with pytest.raises(ValueError, match="bounds"):
        CertaintyGrid.from_log(log, 0.05, (1.0, 0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="cells"):
        CertaintyGrid.from_points(np.zeros((1, 2)), 1e-4, (0.0, 0.0, 100.0, 100.0))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        CertaintyGrid.from_points(np.zeros((3, 3)), 0.1)
    with pytest.raises(ValueError, match="samples_per_cell"):
        CertaintyGrid.from_log(log, 0.05, samples_per_cell=0)


def test_bundled_room_grid_sees_the_walls() -> None:
    log = load_log("room")
    plan = load_plan("room")
    g = CertaintyGrid.from_log(log, 0.05)
    assert g.nbytes == grid_nbytes(log, 0.05) == g.shape[0] * g.shape[1] * 4
    assert g.bounds[0] <= log_grid_bounds(log)[0] and g.bounds[2] >= log_grid_bounds(log)[2]
    centres = g.cell_centers()
    near = wall_mask(plan.segments(), centres, 0.2)
    far = ~wall_mask(plan.segments(), centres, 0.6)
    lo = g.log_odds.ravel()
    assert lo[near].mean() > 0.3 and lo[far & (lo != 0)].mean() < 0
    assert grid_iou(g, plan) > 0.3


@settings(max_examples=60, deadline=None)
@given(
    pts=hnp.arrays(
        np.float64,
        st.tuples(st.integers(1, 40), st.just(2)),
        elements=st.floats(-3.0, 3.0, allow_nan=False),
    ),
    res=st.sampled_from([0.05, 0.1, 0.37]),
)
def test_from_points_counts_points_per_cell(pts: np.ndarray, res: float) -> None:
    g = CertaintyGrid.from_points(pts, res, l_occupied=0.25, clamp=1e9)
    cells = np.floor((pts - g.origin) / res).astype(np.int64)
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    assert np.allclose(g.lookup(pts), 0.25 * counts[inverse.ravel()])
    assert g.log_odds.sum() == pytest.approx(0.25 * len(pts))
    x0, y0, x1, y1 = g.bounds
    assert np.all((pts >= [x0, y0]) & (pts < [x1, y1]))
    assert np.all(g.lookup(np.array([[x0 - 1e-6, y0], [x1, y1], [np.nan, 0.0]])) == 0)


def test_direct_construction_is_checked() -> None:
    g = CertaintyGrid(np.ones((3, 4)), [1.0, 2.0], 0.5)
    assert g.log_odds.dtype == np.float32 and g.bounds == (1.0, 2.0, 3.0, 3.5)
    assert g.lookup([[1.1, 2.1], [0.9, 2.1]]).tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match="log_odds"):
        CertaintyGrid(np.ones(3), [0.0, 0.0], 0.5)
    with pytest.raises(ValueError, match="origin"):
        CertaintyGrid(np.ones((2, 2)), [0.0, np.nan], 0.5)
    with pytest.raises(ValueError, match="resolution"):
        CertaintyGrid(np.ones((2, 2)), [0.0, 0.0], 0.0)
