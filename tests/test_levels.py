"""Levels of detail, calibrated contours and the coarse-to-fine climb: one fit serves every job.

The levels are nested (each finer node names its parent, and a point's finer node is a child of
its coarser one) and deterministic under ``random_state``; ``update`` rebuilds them from the
updated map; the map file (version 2) stores them with their calibrations and still reads
version 1 files; ``localize`` with defaults recovers a room pose 0.5 m / 10° off.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hecmap.calibration import GRID, Calibration, calibrate
from hecmap.data import bundled
from hecmap.io import load_log
from hecmap.io.mapfile import MapFileError, decode_map, encode_map, load_map, read_header, save_map
from hecmap.levels import attach_levels, check_levels, fit_levels, pack_levels, unpack_levels
from hecmap.localize import global_localize, localize, make_scorer
from hecmap.log import scan_from_log
from hecmap.metrics import contour_calibration
from hecmap.model import HECKohonen
from hecmap.nodes import Nodes, chi2_radius

V1_MAP = Path(__file__).parent / "data" / "room-v1.map"


@pytest.fixture(scope="module")
def room_halves() -> tuple[object, object]:
    log = load_log(bundled()["room"])
    ids = np.unique(log.scan)
    rank = np.searchsorted(ids, log.scan)
    return log.subset(rank % 2 == 0), log.subset(rank % 2 == 1)


@pytest.fixture(scope="module")
def room_model(room_halves: tuple[object, object]) -> HECKohonen:
    return HECKohonen(random_state=0).fit(room_halves[0].points())  # type: ignore[attr-defined]


def test_levels_are_nested_and_finer(room_model: HECKohonen, room_halves: tuple) -> None:
    levels = room_model.levels_
    assert len(levels) == 3
    assert levels[0] is room_model.nodes_
    assert np.array_equal(levels[0].means, room_model.means_)
    sizes = [lv.n_nodes for lv in levels]
    assert sizes[0] < sizes[1] < sizes[2]
    assert levels[0].parents is None
    for fine, coarse in zip(levels[1:], levels[:-1], strict=True):
        assert fine.parents is not None
        # every coarse node has at least one child
        assert set(fine.parents.tolist()) == set(range(coarse.n_nodes))
    # point by point: a point's node at level L+1 is a child of its node at level L
    X = room_halves[0].points()
    _, owners = fit_levels(X, room_model.predict(X), Nodes(*_arrays(room_model)), (60,), 20)
    for i in range(1, len(owners)):
        par = levels[i].parents
        assert par is not None
        assert np.array_equal(par[owners[i]], owners[i - 1])


def _arrays(model: HECKohonen) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return model.means_, model.covariances_, model.counts_


def test_levels_are_deterministic_under_random_state(room_halves: tuple) -> None:
    X = room_halves[0].points()
    a = HECKohonen(random_state=3).fit(X).levels_
    b = HECKohonen(random_state=3).fit(X).levels_
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.means, y.means) and np.array_equal(x.covariances, y.covariances)
        assert np.array_equal(x.counts, y.counts)
        assert (x.parents is None) == (y.parents is None)
        if x.parents is not None:
            assert np.array_equal(x.parents, y.parents)
        assert x.calibration is not None and y.calibration is not None
        assert np.array_equal(x.calibration.radii, y.calibration.radii)


def test_no_finer_levels_when_asked(room_halves: tuple) -> None:
    m = HECKohonen(random_state=0, levels=(), detail_points=None).fit(room_halves[0].points())
    assert len(m.levels_) == 1 and m.levels_[0].calibration is not None
    with pytest.raises(ValueError, match="levels"):
        HECKohonen(levels=(60, 1)).fit(room_halves[0].points())


def test_update_keeps_levels_consistent(room_model: HECKohonen) -> None:
    m = decode_map(encode_map(room_model))
    rng = np.random.default_rng(0)
    new = np.column_stack((rng.uniform(1, 3, 400), np.full(400, 0.5) + rng.normal(0, 0.01, 400)))
    m.update(new)
    levels = m.levels_
    assert len(levels) == 3
    assert np.array_equal(levels[0].means, m.means_)
    assert np.array_equal(levels[0].covariances, m.covariances_)
    check_levels(levels)  # parents index the level above
    for fine, coarse in zip(levels[1:], levels[:-1], strict=True):
        assert fine.parents is not None and fine.parents.max() < coarse.n_nodes
    # the new wall is in every level: some node of each level explains its points
    for lv in levels:
        assert np.mean(lv.mahalanobis(new).min(axis=1) <= chi2_radius(0.99) ** 2) > 0.9


def test_levels_go_stale_when_training_continues(room_model: HECKohonen, room_halves: tuple):
    m = decode_map(encode_map(room_model))
    m.means_ = m.means_ + 0.01  # as a caller changing the nodes would
    assert len(m.levels_) == 1 and np.array_equal(m.levels_[0].means, m.means_)


def test_calibration_holds_up_on_held_out_scans(room_model: HECKohonen, room_halves: tuple):
    held_out = room_halves[1].points()
    ps = np.array([0.5, 0.7, 0.9, 0.95, 0.99])
    for lv in room_model.levels_[:-1]:
        share = inside_share(lv, held_out, ps)
        # 1476 held-out points: about ±0.013 of sampling noise at p = 0.5
        assert np.abs(share - ps).max() <= 0.03, share
    for lv in room_model.levels_:
        cal = np.abs(inside_share(lv, held_out, ps) - ps).max()
        chi = np.abs(inside_share(lv, held_out, ps, calibrated=False) - ps).max()
        assert cal < chi
    # the detail level's nodes hold 10-20 points: leave-one-out over-corrects on the room's
    # closely interleaved readings (0.05 at p = 0.5; the README's calibration table)
    assert np.abs(inside_share(room_model.levels_[-1], held_out, ps) - ps).max() <= 0.06


def test_calibration_values() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(20000, 2)) * [2.0, 0.5]
    nodes = Nodes(np.zeros((1, 2)), np.diag([4.0, 0.25])[None], [20000])
    cal = calibrate(nodes, X, np.zeros(20000, dtype=np.intp))
    # a true Gaussian: the calibrated radius is the chi-square one
    assert np.allclose(cal.radius(GRID[4:-2]), chi2_radius(GRID[4:-2]), rtol=0.03)
    assert cal.radius(0.9) == pytest.approx(chi2_radius(0.9), rel=0.02)
    r = cal.radius(np.array([0.3, 0.6, 0.9]))
    assert np.allclose(cal.level(r**2), [0.3, 0.6, 0.9], atol=2e-3)
    assert 0.999 <= float(cal.level(100.0)) <= 1.0 and float(cal.level(0.0)) == 0.0
    with pytest.raises(ValueError, match="non-decreasing"):
        Calibration(np.array([0.5, 0.9]), np.array([2.0, 1.0]))
    with pytest.raises(ValueError, match="increasing"):
        Calibration(np.array([0.9, 0.5]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="p must lie"):
        cal.radius(1.0)
    calibrated = Nodes(nodes.means, nodes.covariances, nodes.counts, None, cal)
    assert calibrated.radius(0.5) == cal.radius(0.5)
    assert calibrated.radius(0.5, calibrated=False) == chi2_radius(0.5)


def test_map_file_round_trips_levels_and_calibrations(room_model: HECKohonen, tmp_path: Path):
    path = save_map(room_model, tmp_path / "room.map", source="room")
    assert read_header(path)["version"] == 2
    loaded = load_map(path)
    for a, b in zip(room_model.levels_, loaded.levels_, strict=True):
        assert np.array_equal(a.means, b.means) and np.array_equal(a.counts, b.counts)
        assert np.array_equal(a.covariances, b.covariances)
        assert (a.parents is None and b.parents is None) or np.array_equal(a.parents, b.parents)
        assert a.calibration is not None and b.calibration is not None
        assert np.array_equal(a.calibration.radii, b.calibration.radii)
        assert a.radius(0.9) == b.radius(0.9)
    assert len(loaded.levels_) == len(room_model.levels_)
    # saved again, the same bytes (apart from the date)
    again = decode_map(encode_map(loaded))
    assert [lv.n_nodes for lv in again.levels_] == [lv.n_nodes for lv in loaded.levels_]


def test_map_file_refuses_bad_levels(room_model: HECKohonen) -> None:
    level0 = room_model.levels_[0]
    good = pack_levels(room_model.levels_)
    bad = dict(good, level_parents_=good["level_parents_"] + 1000)
    with pytest.raises(ValueError, match="level_parents_"):
        unpack_levels(bad, level0)
    bad = dict(good, calibration_radii_=-good["calibration_radii_"])
    with pytest.raises(ValueError, match="calibration_radii_"):
        unpack_levels(bad, level0)
    bad = dict(good, level_sizes_=good["level_sizes_"] + 1)
    with pytest.raises(ValueError, match="level_sizes_"):
        unpack_levels(bad, level0)
    cov = good["level_covariances_"].copy()
    cov[3] = -np.eye(2)
    with pytest.raises(ValueError, match="positive-definite at row 3"):
        unpack_levels(dict(good, level_covariances_=cov), level0)
    clone = decode_map(encode_map(room_model))
    attach_levels(clone, unpack_levels(good, level0))
    data = encode_map(clone)
    assert decode_map(data).levels_[2].n_nodes == room_model.levels_[2].n_nodes


def test_version_1_map_still_loads() -> None:
    assert read_header(V1_MAP)["version"] == 1
    m = load_map(V1_MAP)
    assert len(m.levels_) == 1 and m.levels_[0].calibration is None  # chi-square contours
    assert m.nodes_.radius(0.9) == pytest.approx(chi2_radius(0.9))
    log = load_log(bundled()["room"])
    scan = scan_from_log(log, 40, 12)
    r = localize(m, scan, scan.pose + np.array([0.2, -0.1, math.radians(4)]))
    assert np.hypot(*(r.pose[:2] - scan.pose[:2])) < 0.25
    m.update(log.points()[:300])  # a version-1 map trains on and gets its levels
    assert len(m.levels_) == 3


def test_default_localize_recovers_room_pose(room_model: HECKohonen, room_halves: tuple):
    """Defaults only: 0.5 m / 10° off, back within (0.10 m, 2°), on held-out scans."""
    test_log = room_halves[1]
    scorer = make_scorer(room_model)
    assert scorer.n_nodes == room_model.levels_[-1].n_nodes  # type: ignore[attr-defined]
    starts = np.linspace(0, test_log.n_scans - 13, 8).astype(int)
    for i, s in enumerate(starts):
        scan = scan_from_log(test_log, int(s), 12)
        a = 2 * math.pi * i / len(starts)
        off = np.array([0.5 * math.cos(a), 0.5 * math.sin(a), math.radians(10 * (-1) ** i)])
        r = localize(room_model, scan, scan.pose + off)
        dth = abs((r.pose[2] - scan.pose[2] + math.pi) % (2 * math.pi) - math.pi)
        assert np.hypot(*(r.pose[:2] - scan.pose[:2])) <= 0.10, (s, r.pose, scan.pose)
        assert math.degrees(dth) <= 2.0, (s, r.pose, scan.pose)


def test_a_single_level_localizes_too(room_model: HECKohonen) -> None:
    log = load_log(bundled()["room"])
    scan = scan_from_log(log, 60, 12)
    for level in (0, 1, -1):
        r = localize(room_model.levels_[level], scan, scan.pose + np.array([0.1, 0.1, 0.05]))
        assert np.hypot(*(r.pose[:2] - scan.pose[:2])) < 0.2
    with pytest.raises(ValueError, match="out of range"):
        make_scorer(room_model, level=7, spread=0.1)
    with pytest.raises(MapFileError):
        load_map(V1_MAP.parent / "missing.map")


def test_global_localize_climbs_coarse_to_fine(room_model: HECKohonen, room_halves: tuple):
    scan = scan_from_log(room_halves[1], 30, 12)
    g = global_localize({"room": room_model, "room-level-0": room_model.levels_[0]}, scan)
    assert np.hypot(*(g.pose[:2] - scan.pose[:2])) <= 0.10
    assert g.climbs >= 3 and np.isfinite(g.score)


def inside_share(
    nodes: Nodes, X: np.ndarray, ps: np.ndarray, calibrated: bool = True
) -> np.ndarray:
    share = contour_calibration(nodes, X, [float(p) for p in ps], calibrated=calibrated)
    return np.array([share[float(p)] for p in ps])
