"""Tests of hecmap.logs: the native format, every loader, bad input, sonar emulation, scans."""

from __future__ import annotations

import gzip
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_file
from fakes import scan_log
from hypothesis import given, settings
from hypothesis import strategies as st

from hecmap import cli
from hecmap.errors import LogFormatError
from hecmap.logs import (
    NATIVE_MAGIC,
    Scan,
    SonarLog,
    bundled,
    bundled_plan,
    emulate_sonar,
    load_bag,
    load_carmen,
    load_log,
    load_scan,
    points_log,
    resolve_log,
    ring_bearings,
    save_log,
    scan_from_log,
)

FIELDS = ("time", "scan", "transducer", "pose", "range", "bearing", "offset")
TAIL = "12.5 host 12.5"


def random_log(n: int = 64, seed: int = 0, kind: str = "sonar") -> SonarLog:
    rng = np.random.default_rng(seed)
    scan = np.sort(rng.integers(0, max(n // 8, 1), n))
    ranges = rng.uniform(0.0, 7.0, n)
    ranges[rng.random(n) < 0.1] = np.inf
    ranges[rng.random(n) < 0.05] = -np.inf
    ranges[rng.random(n) < 0.05] = np.nan
    return SonarLog(
        time=np.cumsum(rng.random(n)),
        scan=scan,
        transducer=rng.integers(0, 16, n),
        pose=rng.normal(scale=5.0, size=(n, 3)),
        range=ranges,
        bearing=rng.uniform(-math.pi, math.pi, n),
        offset=rng.normal(scale=0.2, size=(n, 2)),
        max_range=6.0,
        min_range=0.05,
        beam_width=math.radians(25.0),
        source="test",
        kind=kind,
    )


def assert_same(a: SonarLog, b: SonarLog) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)  # NaN == NaN here
        # exact, including the sign of zeros
        assert np.array_equal(np.signbit(x), np.signbit(y)), name
    for name in ("max_range", "min_range", "beam_width", "source", "kind"):
        assert getattr(a, name) == getattr(b, name), name


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def flaser(ranges: list[float], pose: tuple[float, float, float], t: float, name: str = "FLASER"):
    values = " ".join(repr(r) for r in ranges)
    x, y, th = pose
    return f"{name} {len(ranges)} {values} {x} {y} {th} {x} {y} {th} {t} host {t}"


# --- native format -----------------------------------------------------------------------------


def test_native_round_trip_is_exact(tmp_path: Path) -> None:
    log = random_log(500)
    log.pose[0, 0] = -0.0
    log.range[1] = 1e-300
    log.range[2] = 0.1 + 0.2
    path = save_log(log, tmp_path / "a.log")
    text = path.read_text()
    assert text.startswith(NATIVE_MAGIC + "\n")
    assert "0.30000000000000004" in text  # shortest round-trip repr, human-readable
    assert_same(load_log(path), log)


def test_native_round_trip_source_with_quotes_and_newlines(tmp_path: Path) -> None:
    log = random_log(5)
    odd = SonarLog(
        **{
            **{f: getattr(log, f) for f in FIELDS},
            "max_range": math.inf,
            "min_range": -math.inf,
            "beam_width": 0.0,
            "source": 'a "b"\nc ü',
            "kind": "laser",
        }
    )
    back = load_log(save_log(odd, tmp_path / "odd.log"))
    assert_same(back, odd)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=False, allow_infinity=False),
            st.floats(allow_nan=False, allow_infinity=False),
            st.floats(min_value=0.0, allow_nan=False),
        ),
        min_size=0,
        max_size=20,
    )
)
def test_native_round_trip_property(tmp_path_factory: pytest.TempPathFactory, rows) -> None:
    n = len(rows)
    arr = np.array(rows, dtype=np.float64).reshape(n, 3)
    log = SonarLog(
        time=arr[:, 0].copy(),
        scan=np.arange(n, dtype=np.int64),
        transducer=np.zeros(n, dtype=np.int64),
        pose=arr[:, [0, 1, 0]].copy(),
        range=arr[:, 2].copy(),
        bearing=arr[:, 1].copy(),
        offset=arr[:, :2].copy(),
        max_range=6.5,
    )
    path = tmp_path_factory.mktemp("rt") / "p.log"
    assert_same(load_log(save_log(log, path)), log)


def test_save_log_is_atomic_and_leaves_no_temp_files(tmp_path: Path) -> None:
    target = tmp_path / "x.log"
    save_log(random_log(10), target)
    before = target.read_bytes()
    bad = random_log(10)
    bad.pose[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite pose"):
        save_log(bad, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.log"]


@pytest.mark.parametrize(
    ("edit", "message", "line"),
    [
        (lambda t: t.replace(NATIVE_MAGIC, "# hecmap-log 9"), "version '9' is not supported", 1),
        (lambda t: t.replace("# kind sonar", "# kind radar"), "kind must be one of", 2),
        (lambda t: t.replace("# max_range 6.0", "# max_range six"), "not a number", 4),
        (lambda t: t.replace("# beam_width", "# beam_wide"), "unknown header key", 6),
        (lambda t: t.replace('# source "test"\n', ""), "'source' missing", 6),
        (lambda t: t.replace('# source "test"', "# source test"), "JSON string", 3),
        (lambda t: t.replace("offset_x offset_y", "offset_x"), "columns must be", 7),
        (lambda t: t + "1 2 3\n", "too few fields", 12),
        (lambda t: t + "1 0 0 0 0 0 1 0 0 0 9\n", "too many fields", 12),
        (lambda t: t + "1 0 0 x 0 0 1 0 0 0\n", "not a number: 'x'", 12),
        (lambda t: t + "1 0 0 nan 0 0 1 0 0 0\n", "non-finite", 12),
        (lambda t: t + "1 0.5 0 0 0 0 1 0 0 0\n", "scan index", 12),
        (lambda t: t + "1 0 -1 0 0 0 1 0 0 0\n", "transducer index", 12),
    ],
)
def test_native_bad_input_names_line_and_fault(tmp_path: Path, edit, message, line) -> None:
    text = save_log(random_log(4), tmp_path / "good.log").read_text()
    path = write(tmp_path / "bad.log", edit(text))
    with pytest.raises(LogFormatError, match=message) as info:
        load_log(path)
    assert info.value.line == line
    assert str(path) in str(info.value)


# --- point files ------------------------------------------------------------------------------


def test_point_files_load_exactly(tmp_path: Path) -> None:
    path = write(
        tmp_path / "pts.csv", "x,y\n# a comment\n1.5,2\n\n-3 4.25  # trailing\n1e-3,-0.0\n"
    )
    log = load_log(path)
    assert log.kind == "points"
    assert log.min_range == -math.inf and log.max_range == math.inf
    np.testing.assert_array_equal(log.points(), [[1.5, 2.0], [-3.0, 4.25], [1e-3, 0.0]])
    np.testing.assert_array_equal(log.pose, 0.0)
    np.testing.assert_array_equal(log.range, 0.0)
    # a points log survives the native format too
    assert_same(load_log(save_log(log, tmp_path / "pts.log")), log)


def test_point_file_sniffed_without_extension(tmp_path: Path) -> None:
    np.testing.assert_array_equal(
        load_log(write(tmp_path / "p", "1 2\n3 4\n")).points(), [[1, 2], [3, 4]]
    )


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("1 2\n3 4 5\n", "too many fields", 2),
        ("1 2\n3\n", "too few fields", 2),
        ("x y\n1 2\n3 y\n", "not a number: 'y'", 3),
        ("1 2\ninf 3\n", "non-finite", 2),
        ("x y\n# only a header\n", "no points", None),
        ("", "empty file", None),
    ],
)
def test_point_file_errors(tmp_path: Path, text, message, line) -> None:
    with pytest.raises(LogFormatError, match=message) as info:
        load_log(write(tmp_path / "p.txt", text))
    assert info.value.line == line


def test_points_log_helper() -> None:
    pts = np.array([[0.25, -1.0], [3.0, 7.5]])
    np.testing.assert_array_equal(points_log(pts).points(), pts)


# --- bundled environments --------------------------------------------------------------------


def test_bundled_environments_resolve(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = tmp_path / "data"
    (env / "hall").mkdir(parents=True)
    save_log(random_log(8), env / "hall" / "sonar.log")
    (env / "hall" / "plan.geojson").write_text("{}")
    (env / "empty").mkdir()
    monkeypatch.setenv("HECMAP_STATIC_DATA", str(env))
    assert bundled() == {"hall": env / "hall" / "sonar.log"}
    assert bundled_plan("hall") == env / "hall" / "plan.geojson"
    assert bundled_plan("empty") is None and bundled_plan("../hall") is None
    assert resolve_log("hall") == env / "hall" / "sonar.log"
    assert_same(load_log("hall"), random_log(8))
    with pytest.raises(LogFormatError, match=r"bundled: hall"):
        resolve_log("nope")


def test_repository_bundles_room_and_floor() -> None:
    envs = bundled()
    if "room" not in envs:
        pytest.skip("static_data/room not generated yet")
    log = load_log("room")
    assert log.kind == "sonar" and len(log.points()) > 1000
    assert "floor" in envs


# --- CARMEN -------------------------------------------------------------------------------------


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


def test_wrong_encoding_and_bad_gzip(tmp_path: Path) -> None:
    path = tmp_path / "latin.log"
    path.write_bytes(b"ODOM 0 0 0 0 0 0 1 h 1\nPARAM name caf\xe9 h 1\n")
    with pytest.raises(LogFormatError, match="not UTF-8") as info:
        load_log(path)
    assert info.value.line == 2
    gz = tmp_path / "broken.log.gz"
    gz.write_bytes(gzip.compress(b"FLASER 1 1 0 0 0 0 0 0 1 h 1")[:-6])
    with pytest.raises(LogFormatError, match="bad gzip"):
        load_log(gz)
    with pytest.raises(LogFormatError, match="empty file"):
        load_log(write(tmp_path / "blank.log", "  \n\n"))
    with pytest.raises(LogFormatError, match="unrecognised log format"):
        load_log(write(tmp_path / "what", "hello world 42\n"))


# --- real logs ---------------------------------------------------------------------------------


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


def test_crazyflie_bag_counts() -> None:
    log = load_log(shared_file("crazyflie-multiranger/rice.bag"))
    pts = log.points()
    assert (log.n_scans, len(log), len(pts)) == (3_150, 12_600, 11_858)
    assert log.kind == "sonar" and log.max_range == 3.5
    np.testing.assert_allclose(log.bearing[:4], [-math.pi / 2, 0.0, math.pi / 2, math.pi])
    np.testing.assert_allclose(pts.min(axis=0), [-8.0, -3.6], atol=0.06)
    np.testing.assert_allclose(pts.max(axis=0), [28.1, 24.3], atol=0.06)
    near = load_bag(shared_file("crazyflie-multiranger/rice.bag"), sync="nearest")
    assert len(near.points()) == 11_858


# --- ROS bags written here ---------------------------------------------------------------------


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC)


def _header(store, t: float, frame: str):
    T = store.types
    sec = int(t)
    stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))
    return T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)


def _odometry(store, t: float, x: float, y: float, yaw: float):
    T = store.types
    g = "geometry_msgs/msg/"
    pose = T[g + "Pose"](
        position=T[g + "Point"](x=x, y=y, z=0.0),
        orientation=T[g + "Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )
    zero = T[g + "Vector3"](x=0.0, y=0.0, z=0.0)
    return T["nav_msgs/msg/Odometry"](
        header=_header(store, t, "odom"),
        child_frame_id="base_link",
        pose=T[g + "PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T[g + "TwistWithCovariance"](
            twist=T[g + "Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
        ),
    )


def _write_bag(path: Path, messages: list[tuple[str, str, float, object]]) -> Path:
    from rosbags.rosbag1 import Writer

    store = _store()
    with Writer(path) as writer:
        conns = {}
        for topic, msgtype, t, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], int(t * 1e9), store.serialize_ros1(msg, msgtype))
    return path


def test_bag_laserscan_with_odometry(tmp_path: Path) -> None:
    store = _store()
    T = store.types
    msgs = [
        ("/odom", "nav_msgs/msg/Odometry", 0.0, _odometry(store, 0.0, 0.0, 0.0, 0.0)),
        ("/odom", "nav_msgs/msg/Odometry", 2.0, _odometry(store, 2.0, 2.0, 0.0, math.pi / 2)),
    ]
    for t in (0.5, 1.0):
        scan = T["sensor_msgs/msg/LaserScan"](
            header=_header(store, t, "laser"),
            angle_min=-math.pi / 2,
            angle_max=math.pi / 2,
            angle_increment=math.pi / 2,
            time_increment=0.0,
            scan_time=0.1,
            range_min=0.1,
            range_max=10.0,
            ranges=np.array([1.0, 2.0, 30.0], dtype=np.float32),
            intensities=np.zeros(0, dtype=np.float32),
        )
        msgs.append(("/scan", "sensor_msgs/msg/LaserScan", t, scan))
    log = load_log(_write_bag(tmp_path / "scan.bag", msgs))
    assert (log.kind, log.n_scans, len(log), log.max_range, log.min_range) == (
        "laser",
        2,
        6,
        10.0,
        pytest.approx(0.1),
    )
    np.testing.assert_allclose(log.pose[3], [1.0, 0.0, math.pi / 4])  # interpolated at t = 1
    np.testing.assert_allclose(log.bearing[:3], [-math.pi / 2, 0.0, math.pi / 2], atol=1e-7)
    assert len(log.points()) == 4
    s2 = math.sqrt(2.0)
    np.testing.assert_allclose(log.points()[3], [1.0 + s2, s2], atol=1e-6)  # 2 m ahead at t = 1


def test_bag_range_ring_with_odometry(tmp_path: Path) -> None:
    store = _store()
    T = store.types
    msgs = [("/odom", "nav_msgs/msg/Odometry", 0.0, _odometry(store, 0.0, 1.0, 1.0, 0.0))]
    sides = ["front", "left", "back", "right"]
    for t in (0.1, 0.2):
        for k, side in enumerate(sides):
            msg = T["sensor_msgs/msg/Range"](
                header=_header(store, t + 0.001 * k, f"sonar_{side}"),
                radiation_type=0,
                field_of_view=0.5,
                min_range=0.02,
                max_range=4.0,
                range=1.0 + k,
            )
            msgs.append((f"/range/{k}", "sensor_msgs/msg/Range", t + 0.001 * k, msg))
    log = load_log(_write_bag(tmp_path / "ring.bag", msgs))
    assert (log.kind, log.n_scans, len(log), log.beam_width) == ("sonar", 2, 8, 0.5)
    np.testing.assert_allclose(log.bearing[:4], [0.0, math.pi / 2, math.pi, -math.pi / 2])
    pts = log.points()
    assert len(pts) == 6  # 4.0 m readings are at max range
    np.testing.assert_allclose(pts[0], [2.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(pts[1], [1.0, 3.0], atol=1e-6)


def test_bag_range_without_side_names_needs_bearings(tmp_path: Path) -> None:
    store = _store()
    T = store.types
    rng = T["sensor_msgs/msg/Range"](
        header=_header(store, 0.5, "tof"),
        radiation_type=1,
        field_of_view=0.4,
        min_range=0.0,
        max_range=4.0,
        range=2.0,
    )
    msgs = [
        ("/odom", "nav_msgs/msg/Odometry", 0.0, _odometry(store, 0.0, 0.0, 0.0, 0.0)),
        ("/tof", "sensor_msgs/msg/Range", 0.5, rng),
    ]
    path = _write_bag(tmp_path / "tof.bag", msgs)
    with pytest.raises(LogFormatError, match="cannot tell the bearing"):
        load_log(path)
    log = load_bag(path, range_bearings={"/tof": 1.0})
    np.testing.assert_allclose(log.points(), [[2 * math.cos(1.0), 2 * math.sin(1.0)]], atol=1e-6)


def test_bag_without_topics_and_broken_bags(tmp_path: Path) -> None:
    store = _store()
    path = _write_bag(
        tmp_path / "odom.bag",
        [("/odom", "nav_msgs/msg/Odometry", 0.0, _odometry(store, 0.0, 0.0, 0.0, 0.0))],
    )
    with pytest.raises(LogFormatError, match="no sensor_msgs/LaserScan") as info:
        load_log(path)
    assert "/odom" in str(info.value)
    broken = tmp_path / "cut.bag"
    broken.write_bytes(path.read_bytes()[:200])
    with pytest.raises(LogFormatError, match="unreadable ROS bag"):
        load_log(broken)
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"not a bag at all\n")
    with pytest.raises(LogFormatError):
        load_log(junk)
    zipped = tmp_path / "odom.bag.gz"
    zipped.write_bytes(gzip.compress(path.read_bytes()))
    with pytest.raises(LogFormatError, match="gzip-compressed ROS bags"):
        load_log(zipped)
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty file"):
        load_log(empty)


# --- sonar emulation ---------------------------------------------------------------------------


def test_emulate_sonar_takes_nearest_return_in_each_cone() -> None:
    bearings = np.radians(np.arange(360) - 180.0)  # a full 360 deg laser, 1 deg apart
    ranges = np.full(360, 5.0)
    ranges[180 + 10] = 2.0  # 10 deg left: inside transducer 0's 25 deg cone
    ranges[180 + 13] = 1.0  # 13 deg: outside it (half width 12.5), inside transducer 1's
    ranges[180 - 90] = 90.0  # no return at -90 deg
    sonar = emulate_sonar(scan_log(ranges, bearings, beam_deg=0.0, max_range=40.0), max_range=6.0)
    assert (sonar.kind, len(sonar), sonar.max_range) == ("sonar", 16, 6.0)
    np.testing.assert_allclose(sonar.bearing, ring_bearings(16))
    by_k = dict(zip(sonar.transducer.tolist(), sonar.range.tolist(), strict=True))
    assert by_k[0] == pytest.approx(2.0) and by_k[1] == pytest.approx(1.0)
    assert by_k[12] == pytest.approx(5.0) and by_k[8] == pytest.approx(5.0)
    assert sonar.beam_width == pytest.approx(math.radians(25))


def test_emulate_sonar_no_return_and_uncovered_cones() -> None:
    bearings = np.radians(np.arange(181) - 90.0)  # front half only
    ranges = np.full(181, 50.0)  # nothing within range
    sonar = emulate_sonar(scan_log(ranges, bearings, beam_deg=0.0, max_range=40.0), max_range=6.0)
    assert sorted(sonar.transducer.tolist()) == [0, 1, 2, 3, 4, 12, 13, 14, 15]
    np.testing.assert_array_equal(sonar.range, 6.0)
    assert len(sonar.points()) == 0


def brute_force_emulation(log: SonarLog, transducers: int, width_deg: float, limit: float):
    out = {}
    half = math.radians(width_deg) / 2
    for s in np.unique(log.scan):
        sel = log.scan == s
        for k in range(transducers):
            beta = 2 * math.pi * k / transducers
            best, seen = math.inf, False
            for r, b, (ox, oy) in zip(
                log.range[sel], log.bearing[sel], log.offset[sel], strict=True
            ):
                valid = log.min_range < r < log.max_range and r < limit
                ex, ey = (ox + r * math.cos(b), oy + r * math.sin(b)) if valid else (0, 0)
                d = math.atan2(ey, ex) if valid else b
                if abs((d - beta + math.pi) % (2 * math.pi) - math.pi) <= half:
                    seen = True
                    if valid and math.hypot(ex, ey) < limit:
                        best = min(best, math.hypot(ex, ey))
            if seen:
                out[(int(s), k)] = best if best < math.inf else limit
    return out


@pytest.mark.parametrize(("transducers", "width"), [(16, 25.0), (8, 60.0), (5, 10.0)])
def test_emulate_sonar_matches_brute_force(transducers: int, width: float) -> None:
    rng = np.random.default_rng(transducers)
    n = 240
    log = SonarLog(
        time=np.repeat(np.arange(6.0), 40),
        scan=np.repeat(np.arange(6), 40),
        transducer=np.tile(np.arange(40), 6),
        pose=rng.normal(size=(n, 3)),
        range=np.where(rng.random(n) < 0.2, 99.0, rng.uniform(0.0, 8.0, n)),
        bearing=rng.uniform(-math.pi, math.pi, n),
        offset=rng.normal(scale=0.1, size=(n, 2)),
        max_range=40.0,
        kind="laser",
    )
    sonar = emulate_sonar(log, transducers, width, max_range=6.0, chunk=50)
    got = {
        (int(s), int(k)): r
        for s, k, r in zip(sonar.scan, sonar.transducer, sonar.range, strict=True)
    }
    want = brute_force_emulation(log, transducers, width, 6.0)
    assert got.keys() == want.keys()
    for key, value in want.items():
        assert got[key] == pytest.approx(value, abs=1e-12)


def test_emulate_sonar_rejects_bad_parameters() -> None:
    log = scan_log(np.ones(3), np.zeros(3), beam_deg=0.0, max_range=40.0)
    for kwargs in ({"transducers": 0}, {"beam_width_deg": 0.0}, {"max_range": -1.0}):
        with pytest.raises(ValueError):
            emulate_sonar(log, **kwargs)


def test_emulated_intel_lab_is_a_sonar_ring() -> None:
    sonar = emulate_sonar(load_log(shared_file("intel-lab/intel-corrected.log")), max_range=6.0)
    assert sonar.n_scans == 910 and sonar.kind == "sonar"
    assert set(np.unique(sonar.transducer).tolist()) == {0, 1, 2, 3, 4, 12, 13, 14, 15}
    assert len(sonar) == 910 * 9
    assert 0.9 * len(sonar) < len(sonar.points()) <= len(sonar)


# --- scans -------------------------------------------------------------------------------------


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
    with pytest.raises(ValueError):
        scan_from_log(log, len(ids), 1)
    with pytest.raises(ValueError):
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


# --- CLI ---------------------------------------------------------------------------------------


def test_cli_points_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = random_log(80, seed=1)
    path = save_log(log, tmp_path / "c.log")
    assert cli.main(["points", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    pts = log.points()
    assert out["points"] == len(pts) and out["readings"] == 80 and out["scans"] == log.n_scans
    np.testing.assert_allclose(out["bbox"], [*pts.min(axis=0), *pts.max(axis=0)])
    per = {p["transducer"]: p for p in out["per_transducer"]}
    assert sum(p["readings"] for p in per.values()) == 80
    assert sum(p["points"] for p in per.values()) == len(pts)
    assert cli.main(["points", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"points    {len(pts):,}" in text and "bbox" in text


def test_cli_convert_to_sonar(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bearings = np.radians(np.arange(360) - 180.0)
    laser = scan_log(np.full(360, 3.0), bearings, beam_deg=0.0, max_range=40.0)
    src = save_log(laser, tmp_path / "laser.log")
    out = tmp_path / "sonar.log"
    args = ["convert", str(src), "--to-sonar", "--transducers", "8", "--beam-width", "30"]
    assert cli.main([*args, "--max-range", "5", "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    sonar = load_log(out)
    assert (sonar.kind, len(sonar), sonar.max_range) == ("sonar", 8, 5.0)
    np.testing.assert_allclose(sonar.range, 3.0)
    assert sonar.beam_width == pytest.approx(math.radians(30))
    plain = tmp_path / "copy.log"
    assert cli.main(["convert", str(src), "--out", str(plain)]) == 0
    assert_same(load_log(plain), laser)


@pytest.mark.parametrize(
    "argv",
    [
        ["points", "no-such-log"],
        ["convert", "no-such-log", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--transducers", "0", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--beam-width", "nan", "--out", "x.log"],
        ["convert", "LOG", "--to-sonar", "--max-range", "-2", "--out", "x.log"],
        ["points", "BAD"],
    ],
)
def test_cli_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    good = save_log(random_log(8), tmp_path / "good.log")
    bad = write(tmp_path / "bad.log", "FLASER 2 1\n")
    argv = [str(good) if a == "LOG" else str(bad) if a == "BAD" else a for a in argv]
    argv = [str(tmp_path / a) if a == "x.log" else a for a in argv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("hecmap: error: ") and err.count("\n") == 1
    assert "Traceback" not in err
    assert not (tmp_path / "x.log").exists()


@pytest.mark.parametrize("command", ["points", "convert"])
def test_cli_help_has_example(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        cli.main([command, "--help"])
    assert info.value.code == 0
    assert f"hecmap {command} " in capsys.readouterr().out


def test_cli_points_on_a_bundled_name(capsys: pytest.CaptureFixture[str]) -> None:
    if "room" not in bundled():
        pytest.skip("static_data/room not generated yet")
    assert cli.main(["points", "room", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["points"] == len(load_log("room").points())


def test_env_var_is_read_at_call_time(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("HECMAP_STATIC_DATA", os.fspath(tmp_path / "none"))
    assert bundled() == {}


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
