"""A map (and a log) as ROS messages, in one ROS 2 MCAP file that Foxglove, rviz and Rerun open.

Topics written (ROS 2 Humble message definitions, CDR, embedded in the file):

* ``/map`` ``nav_msgs/msg/OccupancyGrid``: the Nav2 grid of :func:`hecmap.occupancy.occupancy_grid`
  (row-major from the lower-left cell, 100 occupied, 0 free, -1 unknown), frame ``map``;
* ``/hecmap/markers`` ``visualization_msgs/msg/MarkerArray``: namespace ``nodes`` (one
  ``LINE_LIST`` of every node's p-contour ellipse, 32 vertices each), ``polygons`` (one
  ``LINE_LIST`` of the path polygons' rings) and, with a plan, ``plan`` (a ``LINE_STRIP``);
* with a log (:func:`log_messages`): its scans on ``/scan`` (``sensor_msgs/msg/LaserScan`` in
  frame ``laser``, one per scan whose beams form a regular fan from one mount; other scans as
  ``sensor_msgs/msg/PointCloud2`` of robot-frame points on ``/scan_points``), its poses on
  ``/odom`` (``nav_msgs/msg/Odometry``, ``map`` -> ``base_link``) and ``/tf``, the mount on
  ``/tf_static``, each at the reading's own time.

The map and markers are stamped at the log's first time (or 0), so a player shows them from the
start. The file is written to a temporary name beside the target and renamed over it.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap._atomic import atomic_write

__all__ = [
    "MAP_TOPIC",
    "MARKER_TOPIC",
    "MessageBuilder",
    "log_messages",
    "map_messages",
    "marker_lines",
    "save_mcap",
    "write_bag",
]

FloatArray = npt.NDArray[np.float64]
Message = tuple[str, str, int, Any]  # topic, msgtype, time (ns), message

MAP_TOPIC = "/map"
MARKER_TOPIC = "/hecmap/markers"
SCAN_TOPIC = "/scan"
CLOUD_TOPIC = "/scan_points"
ODOM_TOPIC = "/odom"
#: Vertices per node ellipse in the markers.
ELLIPSE_VERTICES = 32


def typestore() -> Any:
    """The ROS 2 Humble typestore the messages are built and serialized with."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _ns(t: float) -> int:
    return round(t * 1e9)


class MessageBuilder:
    """Message constructors over one typestore (ROS 2 Humble by default, or ROS 1 Noetic)."""

    def __init__(self, store: Any = None) -> None:
        self.store = typestore() if store is None else store
        if "tf2_msgs/msg/TFMessage" not in self.store.types:  # ROS 1 Noetic's store lacks it
            from rosbags.typesys import get_types_from_msg

            tf = "geometry_msgs/TransformStamped[] transforms"
            self.store.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
        self.T = self.store.types
        self.ros1 = "seq" in self.T["std_msgs/msg/Header"].__dataclass_fields__

    def time(self, t: float) -> Any:
        ns = _ns(t)
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 10**9)

    def header(self, t: float, frame: str) -> Any:
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=self.time(t), frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id=frame)

    def point(self, x: float, y: float, z: float = 0.0) -> Any:
        return self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))

    def quaternion(self, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        )

    def pose(self, x: float, y: float, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Pose"](
            position=self.point(x, y), orientation=self.quaternion(yaw)
        )

    def vector(self, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def transform(self, t: float, parent: str, child: str, x: float, y: float, yaw: float) -> Any:
        g = "geometry_msgs/msg/"
        return self.T[g + "TransformStamped"](
            header=self.header(t, parent),
            child_frame_id=child,
            transform=self.T[g + "Transform"](
                translation=self.vector(x, y), rotation=self.quaternion(yaw)
            ),
        )

    def tf(self, transforms: list[Any]) -> Any:
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def odometry(self, t: float, x: float, y: float, yaw: float) -> Any:
        g = "geometry_msgs/msg/"
        zero = self.vector()
        return self.T["nav_msgs/msg/Odometry"](
            header=self.header(t, "map"),
            child_frame_id="base_link",
            pose=self.T[g + "PoseWithCovariance"](
                pose=self.pose(x, y, yaw), covariance=np.zeros(36)
            ),
            twist=self.T[g + "TwistWithCovariance"](
                twist=self.T[g + "Twist"](linear=zero, angular=zero), covariance=np.zeros(36)
            ),
        )

    def marker(self, t: float, ns: str, kind: int, xy: FloatArray, width: float, rgba: Any) -> Any:
        T = self.T
        m = "visualization_msgs/msg/"
        return T[m + "Marker"](
            header=self.header(t, "map"),
            ns=ns,
            id=0,
            type=kind,
            action=0,
            pose=self.pose(0.0, 0.0, 0.0),
            scale=self.vector(width, 0.0, 0.0),
            color=T["std_msgs/msg/ColorRGBA"](r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            frame_locked=False,
            points=[self.point(x, y) for x, y in np.asarray(xy, dtype=np.float64).tolist()],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=self.header(t, ""), format="", data=np.zeros(0, dtype=np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T[m + "MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False,
        )


def _segments(rings: list[FloatArray]) -> FloatArray:
    """``LINE_LIST`` points (2 per edge) of closed rings, each (n, 2) without the repeat."""
    if not rings:
        return np.zeros((0, 2))
    starts = np.vstack(rings)
    ends = np.vstack([np.roll(r, -1, axis=0) for r in rings])
    return np.stack((starts, ends), axis=1).reshape(-1, 2)


def marker_lines(
    model: Any, p: float, plan: FloatArray | None = None
) -> dict[str, tuple[int, FloatArray]]:
    """The marker geometry: namespace -> (Marker type, points (M, 2)).

    ``nodes`` and ``polygons`` are ``LINE_LIST`` (5) point pairs, ``plan`` a ``LINE_STRIP`` (4).
    """
    from hecmap.contours import ellipse_rings, path_polygons

    rings = ellipse_rings(model, p, ELLIPSE_VERTICES, "inscribed")
    polygon_rings = []
    for poly in path_polygons(model, p, 0.0):
        for ring in (poly.exterior, *poly.interiors):
            polygon_rings.append(np.asarray(ring.coords, dtype=np.float64)[:-1])
    out = {"nodes": (5, _segments(list(rings))), "polygons": (5, _segments(polygon_rings))}
    if plan is not None and len(plan) >= 2:
        out["plan"] = (4, np.asarray(plan, dtype=np.float64).reshape(-1, 2))
    return out


_COLORS = {
    "nodes": (0.1, 0.45, 0.9, 1.0),
    "polygons": (0.9, 0.3, 0.1, 1.0),
    "plan": (0.1, 0.7, 0.2, 1.0),
}


def map_messages(
    grid: Any, model: Any, p: float, plan: FloatArray | None = None, t: float = 0.0
) -> list[Message]:
    """The ``/map`` grid and the ``/hecmap/markers`` array, stamped at ``t`` (s)."""
    b = MessageBuilder()
    T = b.T
    h, w = grid.shape
    info = T["nav_msgs/msg/MapMetaData"](
        map_load_time=b.time(t),
        resolution=float(grid.resolution),
        width=w,
        height=h,
        origin=b.pose(float(grid.origin[0]), float(grid.origin[1]), 0.0),
    )
    occupancy = T["nav_msgs/msg/OccupancyGrid"](
        header=b.header(t, "map"),
        info=info,
        data=np.ascontiguousarray(grid.cells, dtype=np.int8).reshape(-1),
    )
    markers = [
        b.marker(t, ns, kind, xy, 0.03, _COLORS[ns])
        for ns, (kind, xy) in marker_lines(model, p, plan).items()
    ]
    array = T["visualization_msgs/msg/MarkerArray"](markers=markers)
    return [
        (MAP_TOPIC, "nav_msgs/msg/OccupancyGrid", _ns(t), occupancy),
        (MARKER_TOPIC, "visualization_msgs/msg/MarkerArray", _ns(t), array),
    ]


def _scan_layout(log: Any) -> tuple[np.ndarray, np.ndarray, bool]:
    """Scan starts, sizes, and whether every scan is a regular fan from one mount."""
    ids = log.scan
    if ids.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), False
    starts = np.flatnonzero(np.concatenate(([True], ids[1:] != ids[:-1])))
    sizes = np.diff(np.append(starts, ids.size))
    mount_same = bool(np.all(log.offset == log.offset[0]))
    regular = mount_same and bool(np.all(sizes >= 2))
    if regular:
        first = log.bearing[starts]
        step = log.bearing[starts + 1] - first
        k: npt.NDArray[np.int64] = np.arange(ids.size) - np.repeat(starts, sizes)
        expected = np.repeat(first, sizes) + k * np.repeat(step, sizes)
        regular = bool(np.allclose(log.bearing, expected, atol=1e-6)) and bool(
            np.all(log.transducer == k)
        )
    return starts, sizes, regular


def log_messages(log: Any, builder: MessageBuilder | None = None) -> Iterator[Message]:
    """A :class:`~hecmap.log.SonarLog` as ROS 2 messages, each at its reading's time.

    One pose per scan (its first reading's) on ``/odom`` and ``/tf``; a regular fan of beams
    (every scan: consecutive transducers, constant bearing step, one mount) as a LaserScan in
    frame ``laser`` mounted by ``/tf_static``; any other scan as a PointCloud2 of robot-frame
    points. Ranges keep their sentinels (inf, nan); limits are the log's. ``builder`` picks the
    typestore (ROS 2 Humble by default).
    """
    b = builder or MessageBuilder()
    T = b.T
    starts, sizes, regular = _scan_layout(log)
    if not starts.size:
        return
    t0 = float(log.time[starts[0]])
    mount = log.offset[0] if regular else np.zeros(2)
    yield (
        "/tf_static",
        "tf2_msgs/msg/TFMessage",
        _ns(t0),
        b.tf([b.transform(t0, "base_link", "laser", mount[0], mount[1], 0.0)]),
    )
    finite = float(log.max_range) if math.isfinite(log.max_range) else 1e9
    for start, size in zip(starts.tolist(), sizes.tolist(), strict=True):
        t = float(log.time[start])
        x, y, yaw = (float(v) for v in log.pose[start])
        ns = _ns(t)
        yield ODOM_TOPIC, "nav_msgs/msg/Odometry", ns, b.odometry(t, x, y, yaw)
        yield (
            "/tf",
            "tf2_msgs/msg/TFMessage",
            ns,
            b.tf([b.transform(t, "map", "base_link", x, y, yaw)]),
        )
        sl = slice(start, start + size)
        if regular:
            bearing = log.bearing[sl]
            yield (
                SCAN_TOPIC,
                "sensor_msgs/msg/LaserScan",
                ns,
                T["sensor_msgs/msg/LaserScan"](
                    header=b.header(t, "laser"),
                    angle_min=float(bearing[0]),
                    angle_max=float(bearing[-1]),
                    angle_increment=float(bearing[1] - bearing[0]),
                    time_increment=0.0,
                    scan_time=0.0,
                    range_min=float(max(log.min_range, 0.0)),
                    range_max=finite,
                    ranges=log.range[sl].astype(np.float32),
                    intensities=np.zeros(0, dtype=np.float32),
                ),
            )
        else:
            yield CLOUD_TOPIC, "sensor_msgs/msg/PointCloud2", ns, _cloud(b, log, sl, t)


def _cloud(b: MessageBuilder, log: Any, sl: slice, t: float) -> Any:
    """Robot-frame points of one scan's valid readings as a PointCloud2 (x y z float32)."""
    keep = log.valid()[sl]
    r, a, off = log.range[sl][keep], log.bearing[sl][keep], log.offset[sl][keep]
    xyz = np.zeros((r.size, 3), dtype=np.float32)
    xyz[:, 0] = off[:, 0] + r * np.cos(a)
    xyz[:, 1] = off[:, 1] + r * np.sin(a)
    T = b.T
    fields = [
        T["sensor_msgs/msg/PointField"](name=c, offset=4 * k, datatype=7, count=1)
        for k, c in enumerate("xyz")
    ]
    return T["sensor_msgs/msg/PointCloud2"](
        header=b.header(t, "base_link"),
        height=1,
        width=r.size,
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * r.size,
        data=np.frombuffer(xyz.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def write_bag(
    path: str | os.PathLike[str],
    messages: Iterable[Message],
    storage: str = "mcap",
    store: Any = None,
) -> Path:
    """Write messages into a new bag: a ROS 2 folder ``path`` (``storage`` ``mcap`` or
    ``sqlite3``) or a ROS 1 ``.bag`` file (``storage="ros1"``, messages of a ROS 1 ``store``)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore() if store is None else store
    if storage == "ros1":
        from rosbags.rosbag1 import Writer as Writer1

        conns1: dict[str, Any] = {}
        with Writer1(Path(path)) as writer1:
            for topic, msgtype, ns, msg in messages:
                if topic not in conns1:
                    conns1[topic] = writer1.add_connection(topic, msgtype, typestore=store)
                writer1.write(conns1[topic], ns, store.serialize_ros1(msg, msgtype))
        return Path(path)
    plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
    conns: dict[str, Any] = {}
    with Writer(Path(path), version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], ns, store.serialize_cdr(msg, msgtype))
    return Path(path)


def save_mcap(path: str | os.PathLike[str], messages: Iterable[Message]) -> Path:
    """Write ``messages`` (sorted by time) as one lone ``.mcap`` file at ``path``, atomically.

    rosbags writes a bag folder: it is written in a private temporary folder, and its one
    ``.mcap`` file's bytes go to ``path`` through :func:`hecmap._atomic.atomic_write`.
    """
    target = Path(path)
    if target.suffix.lower() != ".mcap":
        raise ValueError(f"{target}: an MCAP file ends in .mcap")
    ordered = sorted(messages, key=lambda m: m[2])
    with tempfile.TemporaryDirectory(prefix="hecmap-mcap-") as tmp:
        folder = write_bag(Path(tmp) / "bag", ordered, "mcap")
        (written,) = folder.glob("*.mcap")
        return atomic_write(target, written.read_bytes())
