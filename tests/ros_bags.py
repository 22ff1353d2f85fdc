"""ROS bags written from the real logs, for the tests (never committed: built into tmp dirs).

Each builder returns the bag's path; ``conftest.py`` wraps them in session-scoped fixtures.

* :func:`intel_bag`: the intel-lab CARMEN log as a ROS 2 bag (MCAP or sqlite3 storage) or a ROS 1
  bag: ``/scan`` LaserScan in frame ``laser``, ``/odom`` Odometry of ``base_link``, and a
  ``/tf_static`` mount of the laser 0.12 m ahead and 0.03 m left of ``base_link`` (the base
  poses are the log's laser poses moved back by that mount, so the points are the log's).
* :func:`intel_tf_cloud_bag`: the same scans as PointCloud2 (the valid beams at z = 0 plus a copy
  0.5 m above, outside the planar band), poses only through ``/tf`` (``map -> odom`` fixed,
  ``odom -> base_link``), and two more pose topics (PoseStamped, PoseWithCovarianceStamped).
* :func:`crazyswarm_bag`: the rice flight as Crazyswarm2 publishes it: a 4-beam LaserScan
  (back, right, front, left), a PoseStamped, and an ``up`` Range topic.
* :func:`crazyflie_ranges_bag`: the rice flight as four Range topics with ``/tf_static`` mounts
  and a ``down`` Range topic.
* :func:`converted_rice`: ``rosbags-convert`` of ``rice.bag`` into a ROS 2 MCAP bag.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hecmap import se2
from hecmap.io.mcap import MessageBuilder, write_bag
from hecmap.log import SonarLog

MOUNT = np.array([0.12, 0.03, 0.0])


def time_ordered(log: SonarLog) -> SonarLog:
    """The log's readings in time order (stable), as a bag gives them back."""
    order = np.argsort(log.time, kind="stable")
    out = log.subset(order)
    ids = out.scan
    scan = np.concatenate(([0], np.cumsum(ids[1:] != ids[:-1]))).astype(np.int64)
    return SonarLog(
        out.time,
        scan,
        out.transducer,
        out.pose,
        out.range,
        out.bearing,
        out.offset,
        out.max_range,
        out.min_range,
        out.beam_width,
        out.source,
        out.kind,
    )


def _scans(log: SonarLog) -> list[slice]:
    starts = np.flatnonzero(np.concatenate(([True], log.scan[1:] != log.scan[:-1])))
    ends = np.append(starts[1:], log.scan.size)
    return [slice(a, b) for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]


def _ns(t: float) -> int:
    return round(t * 1e9)


def _laserscan(b: MessageBuilder, log: SonarLog, sl: slice, t: float, frame: str) -> Any:
    bearing = log.bearing[sl]
    return b.T["sensor_msgs/msg/LaserScan"](
        header=b.header(t, frame),
        angle_min=float(bearing[0]),
        angle_max=float(bearing[-1]),
        angle_increment=float(bearing[1] - bearing[0]),
        time_increment=0.0,
        scan_time=0.0,
        range_min=float(log.min_range),
        range_max=float(log.max_range),
        ranges=log.range[sl].astype(np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def intel_bag(log: SonarLog, path: Path, storage: str) -> Path:
    """The intel-lab log as a bag (``storage``: ``mcap``, ``sqlite3`` or ``ros1``)."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC) if storage == "ros1" else None
    b = MessageBuilder(store)
    back = np.array([-MOUNT[0], -MOUNT[1], 0.0])
    messages: list[tuple[str, str, int, Any]] = []
    t0 = float(log.time.min())
    messages.append(
        (
            "/tf_static",
            "tf2_msgs/msg/TFMessage",
            _ns(t0),
            b.tf([b.transform(t0, "base_link", "laser", MOUNT[0], MOUNT[1], 0.0)]),
        )
    )
    for sl in _scans(log):
        t = float(log.time[sl.start])
        x, y, yaw = (float(v) for v in se2.compose(log.pose[sl.start], back))
        messages.append(("/odom", "nav_msgs/msg/Odometry", _ns(t), b.odometry(t, x, y, yaw)))
        messages.append(
            ("/scan", "sensor_msgs/msg/LaserScan", _ns(t), _laserscan(b, log, sl, t, "laser"))
        )
    messages.sort(key=lambda m: m[2])
    return write_bag(path, messages, storage, b.store)


def _cloud(b: MessageBuilder, xyz: np.ndarray, t: float, frame: str) -> Any:
    pts = np.ascontiguousarray(xyz, dtype=np.float32)
    fields = [
        b.T["sensor_msgs/msg/PointField"](name=c, offset=4 * k, datatype=7, count=1)
        for k, c in enumerate("xyz")
    ]
    return b.T["sensor_msgs/msg/PointCloud2"](
        header=b.header(t, frame),
        height=1,
        width=pts.shape[0],
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * pts.shape[0],
        data=np.frombuffer(pts.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


#: The fixed map -> odom transform of the TF bag.
MAP_TO_ODOM = np.array([1.5, -2.0, 0.3])


def intel_tf_cloud_bag(log: SonarLog, path: Path) -> Path:
    """PointCloud2 scans in frame ``laser`` at the log's pose, poses through TF and two topics."""
    b = MessageBuilder()
    g = "geometry_msgs/msg/"
    messages: list[tuple[str, str, int, Any]] = []
    valid = log.valid()
    for k, sl in enumerate(_scans(log)):
        t = float(log.time[sl.start])
        pose = log.pose[sl.start]
        keep = valid[sl]
        r, a = log.range[sl][keep], log.bearing[sl][keep]
        plane = np.column_stack((r * np.cos(a), r * np.sin(a), np.zeros(r.size)))
        above = plane + np.array([0.0, 0.0, 0.5])
        ns = _ns(t)
        cloud = _cloud(b, np.vstack((plane, above)), t, "laser")
        messages.append(("/points", "sensor_msgs/msg/PointCloud2", ns, cloud))
        odom_base = se2.between(MAP_TO_ODOM, pose)
        links = [b.transform(t, "odom", "base_link", *(float(v) for v in odom_base))]
        if k % 50 == 0:  # the localizer's correction arrives now and then
            links.append(b.transform(t, "map", "odom", *(float(v) for v in MAP_TO_ODOM)))
        messages.append(("/tf", "tf2_msgs/msg/TFMessage", ns, b.tf(links)))
        x, y, yaw = (float(v) for v in pose)
        stamped = b.T[g + "PoseStamped"](header=b.header(t, "map"), pose=b.pose(x, y, yaw))
        messages.append(("/pose", g + "PoseStamped", ns, stamped))
        amcl = b.T[g + "PoseWithCovarianceStamped"](
            header=b.header(t, "map"),
            pose=b.T[g + "PoseWithCovariance"](pose=b.pose(x, y, yaw), covariance=np.zeros(36)),
        )
        messages.append(("/amcl_pose", g + "PoseWithCovarianceStamped", ns, amcl))
    t_last = float(log.time.max())
    last = [b.transform(t_last, "map", "odom", *(float(v) for v in MAP_TO_ODOM))]
    messages.append(("/tf", "tf2_msgs/msg/TFMessage", _ns(t_last), b.tf(last)))
    messages.sort(key=lambda m: m[2])
    return write_bag(path, messages, "mcap")


def _range(b: MessageBuilder, t: float, frame: str, value: float) -> Any:
    return b.T["sensor_msgs/msg/Range"](
        header=b.header(t, frame),
        radiation_type=1,
        field_of_view=math.radians(27.0),
        min_range=0.01,
        max_range=3.49,
        range=float(value),
    )


def crazyswarm_bag(rice: SonarLog, path: Path) -> Path:
    """Crazyswarm2's topics for the rice flight (sqlite3 storage)."""
    b = MessageBuilder()
    g = "geometry_msgs/msg/"
    order = np.array([3, 0, 1, 2])  # rice's right front left back -> back right front left
    messages: list[tuple[str, str, int, Any]] = []
    for sl in _scans(rice):
        t = float(rice.time[sl.start])
        ns = _ns(t)
        ranges = rice.range[sl][order].astype(np.float32)
        scan = b.T["sensor_msgs/msg/LaserScan"](
            header=b.header(t, "cf231"),
            angle_min=-math.pi,
            angle_max=math.pi / 2,
            angle_increment=math.pi / 2,
            time_increment=0.0,
            scan_time=0.0,
            range_min=0.01,
            range_max=3.49,
            ranges=ranges,
            intensities=np.zeros(0, dtype=np.float32),
        )
        messages.append(("/cf231/scan", "sensor_msgs/msg/LaserScan", ns, scan))
        x, y, yaw = (float(v) for v in rice.pose[sl.start])
        pose = b.T[g + "PoseStamped"](header=b.header(t, "world"), pose=b.pose(x, y, yaw))
        messages.append(("/cf231/pose", g + "PoseStamped", ns, pose))
        messages.append(("/cf231/up", "sensor_msgs/msg/Range", ns, _range(b, t, "cf231", 1.0)))
    return write_bag(path, messages, "sqlite3")


#: Range frames of :func:`crazyflie_ranges_bag` and their mounts (x, y, yaw) on ``base_link``.
RANGE_MOUNTS = {
    "cf/ranger_right": (0.0, -0.02, -math.pi / 2),
    "cf/ranger_front": (0.02, 0.0, 0.0),
    "cf/ranger_left": (0.0, 0.02, math.pi / 2),
    "cf/ranger_back": (-0.02, 0.0, math.pi),
}


def crazyflie_ranges_bag(rice: SonarLog, path: Path) -> Path:
    """The rice flight as four mounted Range topics plus a vertical one (MCAP storage)."""
    b = MessageBuilder()
    frames = list(RANGE_MOUNTS)
    t0 = float(rice.time.min())
    static = [b.transform(t0, "base_link", f, *m) for f, m in RANGE_MOUNTS.items()]
    messages: list[tuple[str, str, int, Any]] = [
        ("/tf_static", "tf2_msgs/msg/TFMessage", _ns(t0), b.tf(static))
    ]
    for sl in _scans(rice):
        t = float(rice.time[sl.start])
        ns = _ns(t)
        x, y, yaw = (float(v) for v in rice.pose[sl.start])
        messages.append(("/odom", "nav_msgs/msg/Odometry", ns, b.odometry(t, x, y, yaw)))
        for k, frame in enumerate(frames):
            msg = _range(b, t, frame, rice.range[sl][k])
            messages.append((f"/range/{k}", "sensor_msgs/msg/Range", ns + 100_000 * k, msg))
        messages.append(("/down", "sensor_msgs/msg/Range", ns, _range(b, t, "cf/down", 0.4)))
    messages.sort(key=lambda m: m[2])
    return write_bag(path, messages, "mcap")


def converted_rice(rice_bag: Path, path: Path) -> Path:
    """``rosbags-convert --src rice.bag --dst path --dst-storage mcap``."""
    exe = Path(sys.executable).with_name("rosbags-convert")
    command = [str(exe) if exe.exists() else shutil.which("rosbags-convert") or "rosbags-convert"]
    command += ["--src", str(rice_bag), "--dst", str(path), "--dst-storage", "mcap"]
    subprocess.run(command, check=True, capture_output=True, timeout=120)
    return path
