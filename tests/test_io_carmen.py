"""Tests of hecmap.io.carmen: every message family, odometry poses, bad lines, real logs."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_file
from fakes import write

from hecmap.errors import LogFormatError
from hecmap.io import load_carmen, load_log

TAIL = "12.5 host 12.5"


def flaser(ranges: list[float], pose: tuple[float, float, float], t: float, name: str = "FLASER"):
    values = " ".join(repr(r) for r in ranges)
    x, y, th = pose
    return f"{name} {len(ranges)} {values} {x} {y} {th} {x} {y} {th} {t} host {t}"


def test_flaser_geometry_and_counts(tmp_path: Path) -> None:
    ranges = [1.0] * 180
    ranges[90] = 2.0  # straight ahead
    ranges[0] = 81.83  # no return
    ranges[1] = 0.0  # zero sentinel
    text = "\n".join(
        [
            "# CARMEN Logfile",
            "PARAM robot_frontlaser_offset 0.0 nohost 0",
            "ODOM 0 0 0 0 0 0 0.1 host 0.1",
            flaser(ranges, (1.0, 2.0, math.pi / 2), 1.0),
            "NEFF 12.0",
            "SYNC tag 1.5 host 1.5",
            flaser(ranges, (0.0, 0.0, 0.0), 2.0),
            "",
        ]
    )
    log = load_log(write(tmp_path / "a.log", text))
    assert (log.kind, log.n_scans, len(log), log.max_range) == ("laser", 2, 360, 40.0)
    assert log.valid().sum() == 2 * 178
    np.testing.assert_allclose(log.bearing[:180], -math.pi / 2 + np.arange(180) * math.pi / 180)
    np.testing.assert_array_equal(log.time, np.repeat([1.0, 2.0], 180))
    np.testing.assert_array_equal(log.scan, np.repeat([0, 1], 180))
    np.testing.assert_array_equal(log.transducer, np.tile(np.arange(180), 2))
    ahead = log.points(log.transducer == 90)
    np.testing.assert_allclose(ahead, [[1.0, 4.0], [2.0, 0.0]], atol=1e-12)


def test_laser_bearing_conventions(tmp_path: Path) -> None:
    lines = [
        flaser([1.0] * 361, (0, 0, 0), 1.0),
        flaser([1.0] * 360, (0, 0, 0), 2.0),
        flaser([1.0] * 4, (0, 0, 0), 3.0, name="RLASER"),
    ]
    log = load_log(write(tmp_path / "b.clf", "\n".join(lines)))
    b = log.bearing
    assert b[360] == pytest.approx(math.pi / 2)  # 361 beams: 0.5 deg, both ends
    assert b[361 + 359] == pytest.approx(math.pi / 2 - math.pi / 360)
    np.testing.assert_allclose(b[-4:], math.pi / 2 + np.arange(4) * math.pi / 4)  # rear laser


def test_robotlaser_uses_robot_pose_and_laser_mount(tmp_path: Path) -> None:
    # laser 0.5 m ahead of a robot at (1, 1) heading +y: the laser sits at (1, 1.5).
    n = 3
    body = (
        f"ROBOTLASER1 0 -0.5 1.0 0.5 20.0 0.01 0 {n} 2.0 3.0 25.0 0 "
        f"1.0 1.5 {math.pi / 2} 1.0 1.0 {math.pi / 2} 0 0 0 0 0 {TAIL}"
    )
    log = load_log(write(tmp_path / "r.log", body))
    assert log.max_range == 20.0 and log.n_scans == 1
    np.testing.assert_allclose(log.offset, [[0.5, 0.0]] * n, atol=1e-12)
    np.testing.assert_allclose(log.bearing, [-0.5, 0.0, 0.5])
    pts = log.points()
    assert len(pts) == 2  # 25 m >= max_range 20
    np.testing.assert_allclose(pts[1], [1.0, 1.5 + 3.0], atol=1e-12)


def test_rawlaser_and_sonar_interpolate_odometry(tmp_path: Path) -> None:
    odom = ["ODOM 0 0 0 0 0 0 0.0 h 0.0", f"ODOM 2 0 {math.pi / 2} 0 0 0 2.0 h 2.0"]
    raw = "RAWLASER1 0 0.0 0.1 0.1 30 0.01 0 2 1.0 1.0 0 1.0 h 1.0"
    sonar = f"SONAR 0.4 2 1.5 7.0 0.1 0.0 0.0 0.0 0.1 {math.pi / 2} 1.0 h 1.0"
    log = load_carmen(write(tmp_path / "s.log", "\n".join([*odom, raw])))
    np.testing.assert_allclose(log.pose[0], [1.0, 0.0, math.pi / 4])
    np.testing.assert_allclose(log.bearing, [0.0, 0.1])
    both = write(tmp_path / "t.log", "\n".join([*odom, raw, sonar]))
    son = load_log(both)  # SONAR lines win in "auto"
    assert son.kind == "sonar" and son.beam_width == 0.4 and son.max_range == 10.0
    np.testing.assert_allclose(son.offset, [[0.1, 0.0], [0.0, 0.1]])
    np.testing.assert_allclose(son.bearing, [0.0, math.pi / 2])
    assert len(son.points()) == 2  # both below the default 10 m sonar range
    # pose (1, 0, pi/4) at t = 1; transducer 1 at (0, 0.1) looking left: 7.1 m along +y, rotated
    h = 7.1 / math.sqrt(2)
    np.testing.assert_allclose(son.points()[1], [1.0 - h, h], atol=1e-12)
    las = load_carmen(both, sensor="laser")
    assert las.kind == "laser" and len(las) == 2


def test_sonar_max_range_param(tmp_path: Path) -> None:
    text = "\n".join(
        [
            "PARAM robot_max_sonar 5.0 h 0",
            "ODOM 0 0 0 0 0 0 0.0 h 0.0",
            f"SONAR 0.4 2 1.5 7.0 0.1 0.0 0.0 0.0 0.1 {math.pi / 2} 1.0 h 1.0",
        ]
    )
    log = load_log(write(tmp_path / "s.log", text))
    assert log.max_range == 5.0
    assert len(log.points()) == 1


def test_carmen_gzip_is_sniffed(tmp_path: Path) -> None:
    text = flaser([1.0, 2.0], (0, 0, 0), 1.0)
    path = tmp_path / "z.log.gz"
    path.write_bytes(gzip.compress(text.encode()))
    assert len(load_log(path)) == 2
    hidden = tmp_path / "z.clf"
    hidden.write_bytes(gzip.compress(text.encode()))
    assert len(load_log(hidden)) == 2


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("ODOM 0 0 0 0 0 0 1 h 1\nFLAZER 2 1 1 0 0 0 0 0 0 1 h 1", "unknown CARMEN message", 2),
        ("FLASER 3 1 1 0 0 0 0 0 0 1 h 1", "too few fields for FLASER with 3 readings", 1),
        ("FLASER 2 1 1 1 0 0 0 0 0 0 1 h 1", "too many fields", 1),
        ("FLASER 2 1 x 0 0 0 0 0 0 1 h 1", "not a number: 'x'", 1),
        ("FLASER two 1 1 0 0 0 0 0 0 1 h 1", "num_readings must be a non-negative integer", 1),
        ("FLASER 2 1 nan 0 0 0 0 0 0 1 h 1", "non-finite", 1),
        ("FLASER 2 1 1 0 0 0 0 0 0 1", "too few fields", 1),
        ("PARAM x\nFLASER 2 1 1 0 0 0 0 0 0 1 h 1", "PARAM", 1),
        ("PARAM a b c d e\nNEFF 3\n", "no range messages", None),
        ("RAWLASER1 0 0 1 1 30 0 0 1 1.0 0 1 h 1", "need ODOM", None),
        ("ODOM 0 0 0 0 0 0 1 h 1\nSONAR 0.4 2 1 1 0 0 0 1 h 1", "too few fields for SONAR", 2),
    ],
)
def test_carmen_errors(tmp_path: Path, text, message, line) -> None:
    with pytest.raises(LogFormatError, match=message) as info:
        load_log(write(tmp_path / "bad.log", text))
    assert info.value.line == line


def test_intel_lab_counts() -> None:
    log = load_log(shared_file("intel-lab/intel-corrected.log"))
    pts = log.points()
    assert (log.n_scans, len(log), len(pts)) == (910, 163_800, 159_628)
    assert (log.min_range, log.max_range) == (0.05, 40.0)
    np.testing.assert_allclose(pts.min(axis=0), [-19.9, -23.2], atol=0.05)
    np.testing.assert_allclose(pts.max(axis=0), [18.8, 12.8], atol=0.05)


def test_fr079_counts() -> None:
    log = load_log(shared_file("fr079/freiburg-079-corrected.log"))
    pts = log.points()
    assert (log.n_scans, len(log), len(pts)) == (4_791, 1_724_760, 1_688_756)
    np.testing.assert_allclose(pts.min(axis=0), [-24.6, -8.2], atol=0.05)
    np.testing.assert_allclose(pts.max(axis=0), [20.1, 8.2], atol=0.1)
    np.testing.assert_allclose(log.bearing[:360], -math.pi / 2 + np.arange(360) * math.pi / 360)


def test_carmen_family_choice_and_crlf(tmp_path: Path) -> None:
    robot = f"ROBOTLASER1 0 0.0 0.0 0.1 20.0 0.01 0 1 2.0 0 0 0 0 0 0 0 0 0 0 0 0 {TAIL}"
    text = "\r\n".join([flaser([1.0, 1.0], (0, 0, 0), 1.0), robot, ""])
    log = load_log(write(tmp_path / "both.log", text))
    assert len(log) == 1 and log.range[0] == 2.0  # ROBOTLASER wins: loggers duplicate scans
    only = load_log(write(tmp_path / "crlf.log", flaser([1.0, 1.5], (0, 0, 0), 1.0) + "\r\n"))
    np.testing.assert_array_equal(only.range, [1.0, 1.5])
    with pytest.raises(LogFormatError, match="no SONAR lines"):
        load_carmen(tmp_path / "crlf.log", sensor="sonar")
    with pytest.raises(ValueError, match="sensor must be"):
        load_carmen(tmp_path / "crlf.log", sensor="radar")
    capped = load_carmen(tmp_path / "crlf.log", max_range=1.2)
    assert capped.max_range == 1.2 and len(capped.points()) == 1
