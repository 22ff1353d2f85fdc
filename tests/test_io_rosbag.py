"""Tests of hecmap.io.rosbag: bags written here (LaserScan, Range), broken bags, the real one."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_file

from hecmap.errors import LogFormatError
from hecmap.io import load_bag, load_log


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
