"""Tests of hecmap.log: points logs and scans (robot frame, first pose, no readings)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fakes import random_log, write

from hecmap.errors import LogFormatError
from hecmap.io import load_scan, save_log
from hecmap.log import Scan, points_log, scan_from_log


def test_points_log_helper() -> None:
    pts = np.array([[0.25, -1.0], [3.0, 7.5]])
    np.testing.assert_array_equal(points_log(pts).points(), pts)


def test_scan_from_log_uses_first_pose_of_start_scan() -> None:
    log = random_log(200, seed=3)
    log = log.subset(np.isfinite(log.range) & (log.range < 6.0) & (log.range > 0.05))
    ids = np.unique(log.scan)
    scan = scan_from_log(log, 2, 3)
    chosen = np.isin(log.scan, ids[2:5])
    first = int(np.argmax(log.scan == ids[2]))
    np.testing.assert_array_equal(scan.pose, log.pose[first])
    assert len(scan) == int(chosen.sum())
    np.testing.assert_allclose(scan.world_points(), log.points(chosen), atol=1e-9)
    with pytest.raises(ValueError, match=rf"start must be in \[0, {len(ids)}\).*got {len(ids)}$"):
        scan_from_log(log, len(ids), 1)
    with pytest.raises(ValueError, match="count must be >= 1, got 0"):
        scan_from_log(log, 0, 0)


def test_load_scan_point_file_and_log(tmp_path: Path) -> None:
    scan = load_scan(write(tmp_path / "s.xy", "0.5 1\n2 -1\n"))
    assert isinstance(scan, Scan) and np.isnan(scan.pose).all()
    np.testing.assert_array_equal(scan.points, [[0.5, 1.0], [2.0, -1.0]])
    log = random_log(50, seed=5)
    whole = load_scan(save_log(log, tmp_path / "w.log"))
    assert len(whole) == len(log.points())
    np.testing.assert_array_equal(whole.pose, log.pose[0])


def test_load_scan_of_a_log_without_readings_names_the_file(tmp_path: Path) -> None:
    empty = save_log(random_log(20, seed=2).subset(np.zeros(20, dtype=bool)), tmp_path / "e.log")
    with pytest.raises(LogFormatError, match=r"e\.log: no readings"):
        load_scan(empty)
