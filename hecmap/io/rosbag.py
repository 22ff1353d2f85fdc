"""ROS bags in: ROS 1 ``.bag`` and ROS 2 bags (a folder with ``metadata.yaml``, a lone ``.mcap``
or a lone ``.db3``), read with :class:`rosbags.highlevel.AnyReader` into one :class:`SonarLog`.

What is read, for ROS 1 and ROS 2 alike (message names in ROS 2 spelling):

* **scans**, one source per log, chosen by ``scan_topic`` or, when not given, by rank: the one
  ``sensor_msgs/msg/LaserScan`` topic, else the one ``sensor_msgs/msg/PointCloud2`` topic, else all
  ``sensor_msgs/msg/Range`` topics as one ring. Several topics of the first kind present is an
  error naming them (choose with ``scan_topic``).

  - LaserScan: one scan per message, beam ``i`` at ``angle_min + i * angle_increment``
    (``kind="laser"``, limits from ``range_min``/``range_max``). A 4-beam LaserScan 90 deg apart
    is the Crazyswarm2 multiranger (back, right, front, left): read as a 4-transducer ToF ring,
    ``kind="sonar"`` with the VL53L1x's beam width (:data:`CRAZYFLIE_BEAM_WIDTH`).
  - PointCloud2 (``x y z`` float32/float64 fields): the points of the planar band
    ``|z| <= cloud_band / 2`` of the cloud's frame (the sensor's height), each a reading at range
    ``hypot(x, y)`` and bearing ``atan2(y, x)``; NaN points are kept as NaN ranges.
  - Range: one transducer per topic, a new ring when a topic repeats; topics or frames named
    ``up``/``down`` are vertical and skipped with a note in :attr:`SonarLog.source`.
    Bearings from ``/tf_static``, else ``range_bearings``, else a side word in the topic or frame
    (front 0, left pi/2, back/rear pi, right -pi/2).

* **poses**, chosen by ``pose_topic`` or the only one of: ``nav_msgs/msg/Odometry``,
  ``geometry_msgs/msg/PoseStamped``, ``geometry_msgs/msg/PoseWithCovarianceStamped``; with none of
  those, the TF tree on ``/tf``: ``map`` (else ``odom``) to the robot's base frame
  (``base_link``, ``base_footprint`` or the root of the static tree), each link interpolated in
  time and composed. ``pose_topic="/tf"`` asks for the TF tree explicitly.
* **mounts** from ``/tf_static``: the sensor's ``frame_id`` chained up to the base frame gives
  the transducer's offset and the rotation added to its bearings (identity when absent).
* the Crazyflie **RawData** layout (``infrastructure/msg/RawData`` topics ``.../state_ranger_qxyzw``
  and ``.../state_xyzv`` of ``rice.bag``), in either ROS version: each ranger message is one ring
  reading of 4 beams (raw[0:4] = right, front, left, back at -90, 0, 90, 180 deg), the heading the
  yaw of its quaternion (raw[5:9]), the position from ``state_xyzv`` (raw[0:2]); ``kind="sonar"``,
  beam width 27 deg (VL53L1x), default limits 0.05 < r < 3.5 m (the rangers are trusted to about
  2 m; readings of 4 m and more are spurious).

Times are header stamps (the bag's receive time when a stamp is zero). A reading's pose is
interpolated between the pose messages around it (``sync="interpolate"``: at a pose message's own
stamp exactly that pose) or taken from the nearest one (``sync="nearest"``). Every fault raises a
:class:`~hecmap.errors.LogFormatError` naming the bag; a missing or ambiguous choice names the
topics found and their types in one line.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap import se2
from hecmap.errors import LogFormatError
from hecmap.io._files import read_head, regular_file
from hecmap.io._reader import LogFile, LogReader
from hecmap.log import SonarLog

__all__ = [
    "BAG_SUFFIXES",
    "CRAZYFLIE_BEAM_WIDTH",
    "CRAZYFLIE_BEARINGS",
    "CRAZYFLIE_MAX_RANGE",
    "LASERSCAN",
    "ODOMETRY",
    "POINTCLOUD2",
    "POSESTAMPED",
    "POSE_COVARIANCE",
    "RANGE",
    "RANGE_SIDE_BEARINGS",
    "READER",
    "TFMESSAGE",
    "is_bag",
    "load_bag",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

LASERSCAN = "sensor_msgs/msg/LaserScan"
RANGE = "sensor_msgs/msg/Range"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
POSESTAMPED = "geometry_msgs/msg/PoseStamped"
POSE_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TFMESSAGE = "tf2_msgs/msg/TFMessage"
RAWDATA = "infrastructure/msg/RawData"
SCAN_TYPES = (LASERSCAN, POINTCLOUD2, RANGE)
POSE_TYPES = (ODOMETRY, POSESTAMPED, POSE_COVARIANCE)

#: Bearings (rad, robot frame) assumed for Range frames/topics named after a side.
RANGE_SIDE_BEARINGS = {
    "front": 0.0,
    "left": math.pi / 2,
    "back": math.pi,
    "rear": math.pi,
    "right": -math.pi / 2,
}
#: Crazyflie multiranger layout (``infrastructure/msg/RawData``): raw[0:4] = right front left back.
CRAZYFLIE_BEARINGS = (-math.pi / 2, 0.0, math.pi / 2, math.pi)
#: Default no-return threshold for the crazyflie ToF rangers (m).
CRAZYFLIE_MAX_RANGE = 3.5
#: Full field of view of one VL53L1x ranger (27 deg, its datasheet), used as the beam width.
CRAZYFLIE_BEAM_WIDTH = math.radians(27.0)

#: File suffixes of bags: ROS 1, ROS 2 MCAP storage, ROS 2 sqlite3 storage.
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
#: First bytes of each bag file kind.
BAG_MAGICS = (b"#ROSBAG V2.0", b"\x89MCAP0\r\n", b"SQLite format 3\x00")
#: Words in a Range topic or frame that mark a vertical (ceiling/floor) ranger.
VERTICAL_WORDS = frozenset({"up", "down", "top", "bottom", "ceiling", "floor", "zrange"})
#: Base frames looked for, in order, when the poses come from the TF tree.
BASE_FRAMES = ("base_link", "base_footprint")
#: Root frames looked for, in order, when the poses come from the TF tree.
WORLD_FRAMES = ("map", "odom")
#: Full height (m) of the PointCloud2 band kept around the sensor's plane.
CLOUD_BAND = 0.1


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a bag: a folder with ``metadata.yaml``, or a file with a bag suffix
    or a bag's first bytes (ROS 1 ``#ROSBAG V2.0``, MCAP, SQLite)."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    if p.suffix.lower() in BAG_SUFFIXES:
        return True
    try:
        head = read_head(p, 16, LogFormatError)  # never blocks on a FIFO
    except LogFormatError:
        return False
    return any(head.startswith(m) for m in BAG_MAGICS)


@dataclass(frozen=True)
class _Topic:
    topic: str
    msgtype: str
    count: int

    def describe(self) -> str:
        return f"{self.topic} ({self.msgtype})"


def _listing(topics: Iterable[_Topic]) -> str:
    return ", ".join(sorted(t.describe() for t in topics)) or "none"


def _stamp(header: Any, fallback_ns: int) -> float:
    sec, nsec = int(header.stamp.sec), int(header.stamp.nanosec)
    if sec == 0 and nsec == 0:
        return fallback_ns * 1e-9
    return sec + 1e-9 * nsec


def _frame(name: str) -> str:
    return name.lstrip("/")


def _words(*names: str) -> set[str]:
    text = " ".join(names).lower()
    for sep in "/_-.":
        text = text.replace(sep, " ")
    return set(text.split())


def _is_bag_folder(path: Path) -> bool:
    try:
        return path.is_dir() and (path / "metadata.yaml").is_file()
    except OSError:
        return False


def load_bag(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
    max_range: float | None = None,
    min_range: float | None = None,
    odom_topic: str | None = None,
    range_bearings: dict[str, float] | None = None,
    sync: str = "interpolate",
    cloud_band: float = CLOUD_BAND,
    source: str = "",
) -> SonarLog:
    """Load a ROS 1 or ROS 2 bag into a :class:`~hecmap.log.SonarLog` (see the module docstring).

    Parameters
    ----------
    path
        A ROS 1 ``.bag``, a ROS 2 bag folder, or a lone ``.mcap``/``.db3`` file.
    scan_topic, pose_topic
        The topics to read when the bag has several candidates (``pose_topic="/tf"``: the TF tree).
    max_range, min_range
        No-return and dead-zone limits; default the messages' own.
    range_bearings
        Range topic or frame -> bearing (rad), for rangers with no static TF and no side name.
    sync : {"interpolate", "nearest"}
        How a reading gets its pose.
    cloud_band
        Full height (m) of the PointCloud2 band kept around the sensor's plane.
    odom_topic
        The older name of ``pose_topic``.
    source
        Provenance string for the log and the error messages (default: ``path``).

    Raises
    ------
    LogFormatError
        An unreadable bag, or one without a scan or pose source (the message lists what it has).
    """
    from rosbags.highlevel import AnyReader

    if sync not in ("interpolate", "nearest"):
        raise ValueError(f"sync must be 'interpolate' or 'nearest', got {sync!r}")
    if odom_topic is not None:
        if pose_topic is not None and pose_topic != odom_topic:
            raise ValueError("give pose_topic or its older name odom_topic, not both")
        pose_topic = odom_topic
    if not (math.isfinite(cloud_band) and cloud_band > 0):
        raise ValueError(f"cloud_band must be a positive number of metres, got {cloud_band!r}")
    src = source or str(path)
    folder = Path(path)
    # rosbags opens the files itself: each must be a regular file (a FIFO would block it)
    for part in sorted(folder.iterdir()) if _is_bag_folder(folder) else [folder]:
        os.close(regular_file(part, LogFormatError, src if part == folder else str(part), "bag"))
    try:
        with AnyReader([Path(path)]) as reader:
            bag = _Bag(reader, src, sync)
            return bag.read(
                scan_topic, pose_topic, max_range, min_range, range_bearings, cloud_band
            )
    except LogFormatError:
        raise
    except RecursionError:
        raise LogFormatError(src, "unreadable ROS bag (nested too deeply)") from None
    except Exception as exc:  # rosbags, struct, sqlite3, yaml, zstd: a broken or foreign file
        detail = " ".join(str(exc).replace(str(path), "").split()).strip(" :")
        detail = (detail[:160] + "...") if len(detail) > 160 else detail or type(exc).__name__
        raise LogFormatError(src, f"unreadable ROS bag ({type(exc).__name__}: {detail})") from None


class _Bag:
    """One open bag: its topics, and the readers of each message kind."""

    def __init__(self, reader: Any, src: str, sync: str) -> None:
        self.reader = reader
        self.src = src
        self.sync = sync
        self.conns: dict[str, list[Any]] = {}
        for c in reader.connections:
            self.conns.setdefault(c.topic, []).append(c)
        self.topics = {
            topic: _Topic(topic, cs[0].msgtype, sum(int(c.msgcount) for c in cs))
            for topic, cs in self.conns.items()
        }
        self.notes: list[str] = []
        self.cache: dict[str, list[tuple[Any, int, Any]]] = {}

    # -- choosing topics ---------------------------------------------------------------------

    def of_type(self, *types: str) -> list[_Topic]:
        return [t for t in self.topics.values() if t.msgtype in types]

    def fail(self, message: str) -> LogFormatError:
        return LogFormatError(self.src, message)

    def messages(self, topics: Sequence[str], fast: Any = None) -> Iterable[tuple[str, int, Any]]:
        """``(topic, bag time ns, message)`` in time order; a message that does not decode as its
        declared type is a LogFormatError naming the topic.

        ``fast(raw, ros2)`` may decode the bytes itself (a :mod:`struct` read of a fixed layout,
        10-50x quicker than the generic deserializer); when it returns None the generic one runs.
        """
        ros2 = bool(self.reader.is2)
        for conn, timestamp, raw in self.raw(topics):
            if fast is not None:
                decoded = fast(raw, ros2)
                if decoded is not None:
                    yield conn.topic, timestamp, decoded
                    continue
            try:
                msg = self.reader.deserialize(raw, conn.msgtype)
            except Exception as exc:
                raise self.fail(
                    f"message on {conn.topic} does not decode as {conn.msgtype} "
                    f"({type(exc).__name__})"
                ) from None
            yield conn.topic, timestamp, msg

    def raw(self, topics: Sequence[str]) -> Iterable[tuple[Any, int, Any]]:
        """``(connection, time ns, bytes)`` of the topics, prefetched or read now."""
        if all(t in self.cache for t in topics):
            merged = [m for t in topics for m in self.cache[t]]
            if len(topics) > 1:
                merged.sort(key=lambda m: m[1])
            yield from merged
            return
        conns = [c for t in topics for c in self.conns[t]]
        if conns:  # rosbags reads every topic when given none
            yield from self.reader.messages(connections=conns)

    def prefetch(self, topics: Iterable[str]) -> None:
        """Read the bytes of several topics in one pass over the file (each pass decompresses and
        walks every chunk holding any of them)."""
        wanted = sorted({t for t in topics if t in self.conns})
        found: dict[str, list[tuple[Any, int, Any]]] = {t: [] for t in wanted}
        for conn, timestamp, raw in self.raw(wanted):
            found[conn.topic].append((conn, timestamp, raw))
        self.cache.update(found)

    def read(
        self,
        scan_topic: str | None,
        pose_topic: str | None,
        max_range: float | None,
        min_range: float | None,
        range_bearings: dict[str, float] | None,
        cloud_band: float,
    ) -> Any:
        if not self.topics:
            raise self.fail("bag has no topics")
        if sum(t.count for t in self.topics.values()) == 0:
            raise self.fail("bag has no messages")
        if scan_topic is None and pose_topic is None:
            raw = {t.topic: t for t in self.of_type(RAWDATA)}
            ranger = next((t for t in raw if t.endswith("state_ranger_qxyzw")), None)
            state = next((t for t in raw if t.endswith("state_xyzv")), None)
            if ranger is not None and state is not None:
                return self.crazyflie(ranger, state, max_range, min_range)
        scans = self.choose_scans(scan_topic)
        kind = self.topics[scans[0]].msgtype
        poses = self.choose_poses(pose_topic)
        self.prefetch([*scans, poses.topic, "/tf_static"])
        mounts = _StaticTree(self)
        if kind == LASERSCAN:
            readings = self.laser_scans(scans[0], mounts)
        elif kind == POINTCLOUD2:
            readings = self.clouds(scans[0], mounts, cloud_band)
        else:
            readings = self.ranges(scans, mounts, range_bearings)
        t_pose, pose = poses.series(self)
        log = readings.log(t_pose, pose, self.sync, max_range, min_range, self.src, self.notes)
        return log

    def choose_scans(self, scan_topic: str | None) -> list[str]:
        scans = self.of_type(*SCAN_TYPES)
        if scan_topic is not None:
            chosen = self.topics.get(scan_topic)
            if chosen is None:
                raise self.fail(f"no topic {scan_topic!r}; scan topics: {_listing(scans)}")
            if chosen.msgtype not in SCAN_TYPES:
                raise self.fail(
                    f"topic {scan_topic} is {chosen.msgtype}, not a LaserScan, PointCloud2 or "
                    f"Range; scan topics: {_listing(scans)}"
                )
            return [scan_topic]
        for msgtype in (LASERSCAN, POINTCLOUD2):
            found = self.of_type(msgtype)
            if len(found) == 1:
                return [found[0].topic]
            if len(found) > 1:
                raise self.fail(
                    f"{len(found)} {msgtype} topics, choose one with scan_topic "
                    f"(--scan-topic): {_listing(found)}"
                )
        ranges = self.of_type(RANGE)
        if not ranges:
            raise self.fail(
                "bag has no sensor_msgs/LaserScan, PointCloud2 or Range topics (nor the "
                f"crazyflie multiranger layout); it has: {_listing(self.topics.values())}"
            )
        return [t.topic for t in sorted(ranges, key=lambda t: t.topic)]

    def choose_poses(self, pose_topic: str | None) -> _Poses:
        poses = self.of_type(*POSE_TYPES)
        tf = self.of_type(TFMESSAGE)
        dynamic = [t for t in tf if t.topic != "/tf_static"]
        choices = _listing([*poses, *dynamic])
        if pose_topic is not None:
            chosen = self.topics.get(pose_topic)
            if chosen is None:
                raise self.fail(f"no topic {pose_topic!r}; pose topics: {choices}")
            if chosen.msgtype == TFMESSAGE:
                return _TreePoses(pose_topic)
            if chosen.msgtype not in POSE_TYPES:
                raise self.fail(
                    f"topic {pose_topic} is {chosen.msgtype}, not an Odometry, PoseStamped, "
                    f"PoseWithCovarianceStamped or TF topic; pose topics: {choices}"
                )
            return _TopicPoses(pose_topic)
        if len(poses) == 1:
            return _TopicPoses(poses[0].topic)
        if len(poses) > 1:
            raise self.fail(
                f"{len(poses)} pose topics, choose one with pose_topic (--pose-topic): {choices}"
            )
        if len(dynamic) == 1:
            return _TreePoses(dynamic[0].topic)
        raise self.fail(
            "no poses: need one nav_msgs/Odometry, geometry_msgs/PoseStamped, "
            "PoseWithCovarianceStamped or /tf topic; it has: "
            f"{_listing(self.topics.values())}"
        )

    # -- scan readers ------------------------------------------------------------------------

    def laser_scans(self, topic: str, mounts: _StaticTree) -> _Readings:
        times: list[float] = []
        ranges: list[npt.NDArray[Any]] = []
        starts: list[float] = []
        steps: list[float] = []
        limits: list[tuple[float, float]] = []
        frame = ""
        for _, ns, msg in self.messages([topic], _fast_laserscan):
            times.append(_stamp(msg.header, ns))
            ranges.append(np.asarray(msg.ranges))
            starts.append(float(msg.angle_min))
            steps.append(float(msg.angle_increment))
            limits.append((float(msg.range_min), float(msg.range_max)))
            frame = frame or _frame(msg.header.frame_id)
        if not times:
            raise self.fail(f"LaserScan topic {topic} has no messages")
        sizes = np.fromiter((r.size for r in ranges), dtype=np.int64, count=len(ranges))
        flat = np.concatenate(ranges).astype(np.float64) if sizes.sum() else np.zeros(0)
        scan = np.repeat(np.arange(len(times), dtype=np.int64), sizes)
        beam = np.arange(flat.size, dtype=np.int64) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        bearing = np.repeat(np.asarray(starts), sizes) + beam * np.repeat(np.asarray(steps), sizes)
        mount = mounts.mount(frame)
        lim = np.asarray(limits)
        ring = bool(np.all(sizes == 4)) and bool(
            np.all(np.abs(np.abs(np.asarray(steps)) - math.pi / 2) < 1e-3)
        )
        return _Readings(
            time=np.repeat(np.asarray(times), sizes),
            scan=scan,
            transducer=beam,
            range=flat,
            bearing=se2.wrap(bearing + mount[2]) if mount[2] else bearing,
            offset=np.broadcast_to(mount[:2], (flat.size, 2)).copy(),
            max_range=float(lim[:, 1].max()),
            min_range=float(max(lim[:, 0].max(), 0.0)),
            beam_width=CRAZYFLIE_BEAM_WIDTH if ring else 0.0,
            kind="sonar" if ring else "laser",
        )

    def clouds(self, topic: str, mounts: _StaticTree, band: float) -> _Readings:
        times: list[float] = []
        xy: list[FloatArray] = []
        frame = ""
        for _, ns, msg in self.messages([topic]):
            pts = _cloud_xyz(msg, topic, self.src)
            keep = ~(np.abs(pts[:, 2]) > band / 2)  # NaN z is kept (a NaN range)
            times.append(_stamp(msg.header, ns))
            xy.append(pts[keep, :2])
            frame = frame or _frame(msg.header.frame_id)
        if not times:
            raise self.fail(f"PointCloud2 topic {topic} has no messages")
        sizes = np.fromiter((p.shape[0] for p in xy), dtype=np.int64, count=len(xy))
        pts = np.concatenate(xy) if sizes.sum() else np.zeros((0, 2))
        mount = mounts.mount(frame)
        beam = np.arange(pts.shape[0], dtype=np.int64) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        return _Readings(
            time=np.repeat(np.asarray(times), sizes),
            scan=np.repeat(np.arange(len(times), dtype=np.int64), sizes),
            transducer=beam,
            range=np.hypot(pts[:, 0], pts[:, 1]),
            bearing=se2.wrap(np.arctan2(pts[:, 1], pts[:, 0]) + mount[2]),
            offset=np.broadcast_to(mount[:2], (pts.shape[0], 2)).copy(),
            max_range=math.inf,
            min_range=0.0,
            beam_width=0.0,
            kind="laser",
        )

    def ranges(
        self, topics: list[str], mounts: _StaticTree, bearings: dict[str, float] | None
    ) -> _Readings:
        times: list[float] = []
        which: list[str] = []
        values: list[float] = []
        frames: dict[str, str] = {}
        info: list[tuple[float, float, float]] = []
        for topic, ns, msg in self.messages(topics):
            frame = _frame(msg.header.frame_id)
            if _words(topic, frame) & VERTICAL_WORDS:
                frames.setdefault(topic, frame)
                continue
            times.append(_stamp(msg.header, ns))
            which.append(topic)
            values.append(float(msg.range))
            frames.setdefault(topic, frame)
            info.append((float(msg.field_of_view), float(msg.min_range), float(msg.max_range)))
        vertical = sorted(set(frames) - set(which))
        if vertical:
            self.notes.append(f"skipped vertical Range topics {', '.join(vertical)}")
        if not times:
            if vertical:
                raise self.fail(
                    f"only vertical Range topics ({', '.join(vertical)}); nothing in the plane"
                )
            raise self.fail(f"Range topics {', '.join(topics)} have no messages")
        t = np.asarray(times)
        order = np.argsort(t, kind="stable")
        planar = sorted(set(which))
        index = {topic: k for k, topic in enumerate(planar)}
        mount = np.array([self.range_mount(tp, frames[tp], mounts, bearings) for tp in planar])
        trans = np.array([index[which[i]] for i in order.tolist()], dtype=np.int64)
        scan = np.zeros(trans.size, dtype=np.int64)
        current: set[int] = set()
        ring = 0
        for k, tr in enumerate(trans.tolist()):  # a new ring starts when a topic repeats
            if tr in current:
                ring += 1
                current = set()
            current.add(tr)
            scan[k] = ring
        fov = np.asarray(info)[order]
        return _Readings(
            time=t[order],
            scan=scan,
            transducer=trans,
            range=np.asarray(values)[order],
            bearing=mount[trans, 2],
            offset=mount[trans, :2],
            max_range=float(fov[:, 2].max()),
            min_range=float(max(fov[:, 1].max(), 0.0)),
            beam_width=float(fov[0, 0]),
            kind="sonar",
        )

    def range_mount(
        self, topic: str, frame: str, mounts: _StaticTree, bearings: dict[str, float] | None
    ) -> tuple[float, float, float]:
        if frame in mounts.parent:
            x, y, yaw = mounts.mount(frame)
            return float(x), float(y), float(yaw)
        if bearings:
            for name in (topic, frame):
                if name in bearings:
                    return 0.0, 0.0, float(bearings[name])
        sides = {RANGE_SIDE_BEARINGS[w] for w in _words(topic, frame) if w in RANGE_SIDE_BEARINGS}
        if len(sides) == 1:
            return 0.0, 0.0, sides.pop()
        raise self.fail(
            f"cannot tell the bearing of Range topic {topic!r} (frame {frame!r}): no /tf_static "
            "mount; name it front/left/back/right or pass range_bearings={topic or frame: radians}"
        )

    def crazyflie(
        self, ranger: str, state: str, max_range: float | None, min_range: float | None
    ) -> Any:
        t_state: list[float] = []
        xy: list[npt.NDArray[Any]] = []
        t_rng: list[float] = []
        rows: list[npt.NDArray[Any]] = []
        for topic, ns, msg in self.messages([ranger, state]):
            values = np.asarray(msg.raw)
            if topic == state:
                if values.size < 2:
                    raise self.fail(f"{topic}: raw has {values.size} values, need 11")
                t_state.append(_stamp(msg.header, ns))
                xy.append(values[:2])
            else:
                if values.size < 9:
                    raise self.fail(f"{topic}: raw has {values.size} values, need 9")
                t_rng.append(_stamp(msg.header, ns))
                rows.append(values[:9])
        if not rows or not t_state:
            raise self.fail("crazyflie bag has no ranger or no state messages")
        r = np.asarray(rows, dtype=np.float64)
        pos = np.column_stack((np.asarray(xy, dtype=np.float64), np.zeros(len(xy))))
        t = np.asarray(t_rng)
        pose = _poses_at(np.asarray(t_state), pos, t, self.sync)
        pose[:, 2] = se2.yaw_from_quaternion(r[:, 5], r[:, 6], r[:, 7], r[:, 8])
        m = t.size
        readings = _Readings(
            time=np.repeat(t, 4),
            scan=np.repeat(np.arange(m, dtype=np.int64), 4),
            transducer=np.tile(np.arange(4, dtype=np.int64), m),
            range=r[:, :4].reshape(-1),
            bearing=np.tile(np.asarray(CRAZYFLIE_BEARINGS), m),
            offset=np.zeros((4 * m, 2)),
            max_range=CRAZYFLIE_MAX_RANGE,
            min_range=0.05,
            beam_width=CRAZYFLIE_BEAM_WIDTH,
            kind="sonar",
        )
        return readings.with_poses(np.repeat(pose, 4, axis=0), max_range, min_range, self.src, [])


# -- fixed-layout decoders -----------------------------------------------------------------------
# CDR (ROS 2, little-endian): a 4-byte encapsulation header, then fields aligned to their size
# relative to the end of it. ROS 1: packed, no alignment, a ``uint32 seq`` first in the header.


@dataclass(frozen=True)
class _Stamp:
    sec: int
    nanosec: int


@dataclass(frozen=True)
class _Header:
    stamp: _Stamp
    frame_id: str


@dataclass(frozen=True)
class _FastScan:
    header: _Header
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: npt.NDArray[np.float32]


@dataclass(frozen=True)
class _FastPose:
    header: _Header
    values: tuple[float, ...]  # x y qx qy qz qw


def _align(pos: int, size: int, base: int) -> int:
    return pos + (-(pos - base) % size)


def _header(raw: Any, ros2: bool) -> tuple[_Header, int] | None:
    """The header and the offset after it, or None when the bytes are not a plain header."""
    if ros2:
        if len(raw) < 16 or raw[0] != 0 or raw[1] != 1:  # CDR little-endian only
            return None
        sec, nsec, n = struct.unpack_from("<iII", raw, 4)
        end = 16 + n
        name = bytes(raw[16 : end - 1]) if n else b""
    else:
        if len(raw) < 16:
            return None
        _, sec, nsec, n = struct.unpack_from("<IIII", raw, 0)
        end = 16 + n
        name = bytes(raw[16:end])
    if end > len(raw):
        return None
    try:
        frame = name.decode("utf-8")
    except UnicodeDecodeError:
        return None
    return _Header(_Stamp(sec, nsec), frame), end


def _fast_laserscan(raw: Any, ros2: bool) -> _FastScan | None:
    head = _header(raw, ros2)
    if head is None:
        return None
    header, pos = head
    if ros2:
        pos = _align(pos, 4, 4)
    if pos + 32 > len(raw):
        return None
    a0, _, da, _, _, r0, r1, n = struct.unpack_from("<7fI", raw, pos)
    pos += 32
    if pos + 4 * n + 4 > len(raw):
        return None
    ranges = np.frombuffer(raw, dtype="<f4", count=n, offset=pos)
    (m,) = struct.unpack_from("<I", raw, pos + 4 * n)
    if not _exact_end(pos + 4 * n + 4 + 4 * m, len(raw), ros2):
        return None  # not this layout: the generic deserializer decides
    return _FastScan(header, a0, da, r0, r1, ranges)


def _exact_end(end: int, size: int, ros2: bool) -> bool:
    """Whether a layout ending at ``end`` fills a message of ``size`` bytes (CDR may pad to 4)."""
    return size == end or (ros2 and end < size <= _align(end, 4, 4))


def _fast_pose(msgtype: str) -> Any:
    """A decoder of the pose (x, y and the quaternion) for one of the pose message types."""
    child = msgtype == ODOMETRY  # Odometry has child_frame_id before its pose
    # Bytes from the pose to the end: the pose (7 float64), then Odometry's pose covariance, twist
    # and twist covariance, or PoseWithCovarianceStamped's covariance.
    tail = 8 * {ODOMETRY: 7 + 36 + 6 + 36, POSE_COVARIANCE: 7 + 36}.get(msgtype, 7)

    def decode(raw: Any, ros2: bool) -> _FastPose | None:
        head = _header(raw, ros2)
        if head is None:
            return None
        header, pos = head
        if child:
            if ros2:
                pos = _align(pos, 4, 4)
            if pos + 4 > len(raw):
                return None
            (n,) = struct.unpack_from("<I", raw, pos)
            pos += 4 + n
        if ros2:
            pos = _align(pos, 8, 4)
        if not _exact_end(pos + tail, len(raw), ros2):
            return None  # not this layout: the generic deserializer decides
        x, y, _, qx, qy, qz, qw = struct.unpack_from("<7d", raw, pos)
        return _FastPose(header, (x, y, qx, qy, qz, qw))

    return decode


def _cloud_xyz(msg: Any, topic: str, src: str) -> FloatArray:
    """The (N, 3) x y z of a PointCloud2 message, vectorized over its packed bytes."""
    fields = {f.name: f for f in msg.fields}
    formats = {7: "f4", 8: "f8"}
    if not all(n in fields and int(fields[n].datatype) in formats for n in "xyz"):
        have = ", ".join(f"{f.name}:{f.datatype}" for f in msg.fields) or "none"
        raise LogFormatError(
            src, f"PointCloud2 on {topic} needs float32/float64 x, y, z fields (has {have})"
        )
    order = ">" if msg.is_bigendian else "<"
    step = int(msg.point_step)
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    row = int(msg.row_step)
    if step <= 0 or data.size < n * step or (msg.height > 1 and row != msg.width * step):
        raise LogFormatError(src, f"PointCloud2 on {topic}: data does not hold {n} points")
    dtype = np.dtype(
        {
            "names": ["x", "y", "z"],
            "formats": [order + formats[int(fields[c].datatype)] for c in "xyz"],
            "offsets": [int(fields[c].offset) for c in "xyz"],
            "itemsize": step,
        }
    )
    packed = np.frombuffer(data[: n * step].tobytes(), dtype=dtype, count=n)
    return np.column_stack([packed[c].astype(np.float64) for c in "xyz"])


@dataclass
class _Readings:
    """Flat readings of one scan source, before they get their poses."""

    time: FloatArray
    scan: IntArray
    transducer: IntArray
    range: FloatArray
    bearing: FloatArray
    offset: FloatArray
    max_range: float
    min_range: float
    beam_width: float
    kind: str

    def log(
        self,
        t_pose: FloatArray,
        pose: FloatArray,
        sync: str,
        max_range: float | None,
        min_range: float | None,
        src: str,
        notes: list[str],
    ) -> Any:
        t = self.time
        if t.size == 0:
            return self.with_poses(np.zeros((0, 3)), max_range, min_range, src, notes)
        # Readings of one message share its time: find each run's pose once.
        starts = np.flatnonzero(np.concatenate(([True], t[1:] != t[:-1])))
        sizes = np.diff(np.append(starts, t.size))
        at = np.repeat(_poses_at(t_pose, pose, t[starts], sync), sizes, axis=0)
        return self.with_poses(at, max_range, min_range, src, notes)

    def with_poses(
        self,
        pose: FloatArray,
        max_range: float | None,
        min_range: float | None,
        src: str,
        notes: list[str],
    ) -> Any:
        source = src + "".join(f" [{note}]" for note in notes)
        if not np.isfinite(pose).all():
            raise LogFormatError(src, "non-finite pose in the pose messages")
        return SonarLog(
            time=np.ascontiguousarray(self.time, dtype=np.float64),
            scan=np.ascontiguousarray(self.scan, dtype=np.int64),
            transducer=np.ascontiguousarray(self.transducer, dtype=np.int64),
            pose=np.ascontiguousarray(pose, dtype=np.float64),
            range=np.ascontiguousarray(self.range, dtype=np.float64),
            bearing=np.ascontiguousarray(self.bearing, dtype=np.float64),
            offset=np.ascontiguousarray(self.offset, dtype=np.float64),
            max_range=float(self.max_range if max_range is None else max_range),
            min_range=float(self.min_range if min_range is None else min_range),
            beam_width=float(self.beam_width),
            source=source,
            kind=self.kind,
        )


def _poses_at(t_known: FloatArray, poses: FloatArray, t: FloatArray, sync: str) -> FloatArray:
    """Poses at times ``t``: interpolated (a known stamp gives its own pose) or the nearest."""
    order = np.argsort(t_known, kind="stable")
    tk, pk = t_known[order], poses[order]
    if tk.size == 1:
        return np.repeat(pk, t.size, axis=0)
    j = np.clip(np.searchsorted(tk, t), 1, tk.size - 1)
    if sync == "nearest":
        nearer_left = (t - tk[j - 1]) <= (tk[j] - t)
        return pk[np.where(nearer_left, j - 1, j)]
    out = se2.interpolate_poses(tk, pk, t)
    hit = np.searchsorted(tk, t, side="right") - 1
    exact = (hit >= 0) & (tk[np.maximum(hit, 0)] == t)
    out[exact] = pk[hit[exact]]
    return out


class _Poses:
    topic: str

    def series(self, bag: _Bag) -> tuple[FloatArray, FloatArray]:
        raise NotImplementedError


@dataclass
class _TopicPoses(_Poses):
    """Poses from one Odometry / PoseStamped / PoseWithCovarianceStamped topic."""

    topic: str

    def series(self, bag: _Bag) -> tuple[FloatArray, FloatArray]:
        rows: list[tuple[float, ...]] = []
        msgtype = bag.topics[self.topic].msgtype
        fast = _fast_pose(msgtype)
        for _, ns, msg in bag.messages([self.topic], fast):
            if isinstance(msg, _FastPose):
                rows.append((_stamp(msg.header, ns), *msg.values))
                continue
            pose = msg.pose.pose if msgtype in (ODOMETRY, POSE_COVARIANCE) else msg.pose
            p, q = pose.position, pose.orientation
            rows.append((_stamp(msg.header, ns), p.x, p.y, q.x, q.y, q.z, q.w))
        if not rows:
            raise bag.fail(f"pose topic {self.topic} has no messages")
        a = np.asarray(rows, dtype=np.float64)
        pose = np.column_stack((a[:, 1:3], se2.yaw_from_quaternion(*a[:, 3:7].T)))
        if not np.isfinite(pose).all():
            raise bag.fail(f"non-finite pose on {self.topic}")
        return a[:, 0], pose


@dataclass
class _TreePoses(_Poses):
    """Poses from the TF tree: ``map`` (else ``odom``) to the base frame, link by link."""

    topic: str

    def series(self, bag: _Bag) -> tuple[FloatArray, FloatArray]:
        links: dict[str, tuple[str, list[tuple[float, float, float, float]]]] = {}
        for _, ns, msg in bag.messages([self.topic]):
            for tr in msg.transforms:
                child, parent = _frame(tr.child_frame_id), _frame(tr.header.frame_id)
                v, q = tr.transform.translation, tr.transform.rotation
                yaw = se2.yaw_from_quaternion(q.x, q.y, q.z, q.w)
                entry = links.setdefault(child, (parent, []))
                entry[1].append((_stamp(tr.header, ns), float(v.x), float(v.y), float(yaw)))
        base = next((f for f in BASE_FRAMES if f in links), None)
        if base is None:
            roots = sorted(set(links) - {p for p, _ in links.values()})
            base = roots[0] if len(roots) == 1 else None
        if base is None:
            have = ", ".join(f"{p}->{c}" for c, (p, _) in sorted(links.items())) or "none"
            raise bag.fail(f"{self.topic} has no base_link/base_footprint frame (links: {have})")
        chain = [base]
        while chain[-1] in links and links[chain[-1]][0] not in chain:
            chain.append(links[chain[-1]][0])
        world = next((f for f in WORLD_FRAMES if f in chain[1:]), None)
        if world is None:
            raise bag.fail(
                f"{self.topic}: no map or odom frame above {base} (chain {' <- '.join(chain)})"
            )
        chain = chain[: chain.index(world) + 1]
        # Sample at every stamp of every link, then compose world -> ... -> base.
        t = np.unique(np.concatenate([np.array([r[0] for r in links[c][1]]) for c in chain[:-1]]))
        pose = np.zeros((t.size, 3))
        for child in reversed(chain[:-1]):
            rows = np.asarray(links[child][1])
            pose = se2.compose(pose, _poses_at(rows[:, 0], rows[:, 1:], t, bag.sync))
        return t, pose


class _StaticTree:
    """The ``/tf_static`` transforms: child frame -> (parent, x, y, yaw)."""

    def __init__(self, bag: _Bag) -> None:
        self.parent: dict[str, tuple[str, float, float, float]] = {}
        static = [t.topic for t in bag.of_type(TFMESSAGE) if t.topic == "/tf_static"]
        for _, _, msg in bag.messages(static):
            for tr in msg.transforms:
                v, q = tr.transform.translation, tr.transform.rotation
                yaw = float(se2.yaw_from_quaternion(q.x, q.y, q.z, q.w))
                self.parent[_frame(tr.child_frame_id)] = (
                    _frame(tr.header.frame_id),
                    float(v.x),
                    float(v.y),
                    yaw,
                )

    def mount(self, frame: str) -> FloatArray:
        """Pose ``(x, y, yaw)`` of ``frame`` in the robot's base frame (identity if unknown)."""
        pose = np.zeros(3)
        seen = {frame}
        while frame in self.parent and frame not in BASE_FRAMES:
            parent, x, y, yaw = self.parent[frame]
            pose = se2.compose(np.array([x, y, yaw]), pose)
            if parent in seen:
                break
            seen.add(parent)
            frame = parent
        return pose


# --- the registry entry -------------------------------------------------------------------------


def _sniff(head: bytes) -> bool:
    return any(head.startswith(m) for m in BAG_MAGICS[1:])


def read_file(
    file: LogFile,
    max_range: float | None,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
) -> SonarLog:
    """The registry's read: an opened bag file (never a gzipped one: a bag is read in place)."""
    if file.gzipped:
        raise LogFormatError(file.source, "gzip-compressed ROS bags are not supported; gunzip it")
    return load_bag(
        file.path,
        max_range=max_range,
        scan_topic=scan_topic,
        pose_topic=pose_topic,
        source=file.source,
    )


READER = LogReader("rosbag", BAG_SUFFIXES, read_file, magic=BAG_MAGICS[0], sniff=_sniff)
