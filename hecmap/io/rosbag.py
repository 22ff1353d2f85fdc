"""ROS bags, read with :mod:`rosbags`: range topics plus the poses that place them.

Two parts, so the module can grow by container without touching the layouts:

* the **container**: :func:`_open_ros1` opens a ROS 1 bag and hands out a :class:`_Bag`, its
  connections and their decoded messages (a ROS 2 opener would return the same thing);
* the **layouts**: which topics make a log (the Crazyflie multiranger, LaserScan or Range with
  Odometry), read from a :class:`_Bag` whatever container it came from.

The layouts read are listed in ``docs/formats.md``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap import se2
from hecmap.errors import LogFormatError
from hecmap.io._messages import assemble, flatten
from hecmap.io._reader import LogFile, LogReader
from hecmap.log import SonarLog

__all__ = [
    "CRAZYFLIE_BEAM_WIDTH",
    "CRAZYFLIE_BEARINGS",
    "CRAZYFLIE_MAX_RANGE",
    "RANGE_SIDE_BEARINGS",
    "READER",
    "load_bag",
]

FloatArray = npt.NDArray[np.float64]

#: First bytes of every ROS 1 bag (format 2.0).
ROS1_MAGIC = b"#ROSBAG V2.0"
#: Bearings (rad, robot frame) the loader assumes for Range frames/topics named after a side.
RANGE_SIDE_BEARINGS = {
    "front": 0.0,
    "left": math.pi / 2,
    "back": math.pi,
    "rear": math.pi,
    "right": -math.pi / 2,
}
#: Crazyflie multiranger layout (``infrastructure/msg/RawData``): raw[0:4] = right front left back.
CRAZYFLIE_BEARINGS = (-math.pi / 2, 0.0, math.pi / 2, math.pi)
#: Default no-return threshold for the crazyflie ToF rangers (m): see :func:`load_bag`.
CRAZYFLIE_MAX_RANGE = 3.5
#: Full field of view of one VL53L1x ranger (27 deg, its datasheet), used as the beam width.
CRAZYFLIE_BEAM_WIDTH = math.radians(27.0)

_LASERSCAN = "sensor_msgs/msg/LaserScan"
_RANGE = "sensor_msgs/msg/Range"
_ODOMETRY = "nav_msgs/msg/Odometry"
_RAWDATA = "infrastructure/msg/RawData"


# --- the container ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Bag:
    """An open bag as the layouts see it: its connections and their decoded messages."""

    reader: Any  # rosbags.rosbag1.Reader
    store: Any  # the rosbags typestore that decodes its messages

    @property
    def connections(self) -> list[Any]:
        return list(self.reader.connections)

    def register(self, connection: Any) -> None:
        """Teach the typestore a custom message type from the definition stored in the bag."""
        from rosbags.typesys import get_types_from_msg

        self.store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))

    def messages(self, connections: list[Any]) -> Iterator[tuple[Any, Any]]:
        """``(connection, decoded message)`` for every message on ``connections``, in time order."""
        for conn, _, raw in self.reader.messages(connections=connections):
            yield conn, self.store.deserialize_ros1(raw, conn.msgtype)


@contextmanager
def _open_ros1(path: Path) -> Iterator[_Bag]:
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    with Reader(path) as reader:
        yield _Bag(reader, get_typestore(Stores.ROS1_NOETIC))


# --- the layouts --------------------------------------------------------------------------------


def load_bag(
    path: str | os.PathLike[str],
    *,
    max_range: float | None = None,
    min_range: float | None = None,
    odom_topic: str | None = None,
    range_bearings: dict[str, float] | None = None,
    sync: str = "interpolate",
    source: str = "",
) -> SonarLog:
    """Load a ROS 1 bag with :mod:`rosbags`.

    Recognised layouts, first match wins (details in ``docs/formats.md``, ROS bags): the
    Crazyflie multiranger (``infrastructure/msg/RawData`` ranger and state topics, a 4-beam ring),
    ``sensor_msgs/LaserScan`` topics, ``sensor_msgs/Range`` topics (one transducer each). LaserScan
    and Range poses come from ``nav_msgs/Odometry``, at the readings' header stamps (s).

    Parameters
    ----------
    max_range, min_range : float, optional
        The no-return threshold and dead zone (m). Default: the messages' own limits (LaserScan
        ``range_max``/``range_min``, Range ``max_range``/``min_range``); for the Crazyflie
        :data:`CRAZYFLIE_MAX_RANGE` and 0.05 m.
    odom_topic : str, optional
        The Odometry topic to take poses from; default the only one in the bag.
    range_bearings : dict, optional
        Range topic or frame_id -> bearing (rad, robot frame); default a side word in the name
        (:data:`RANGE_SIDE_BEARINGS`).
    sync : {"interpolate", "nearest"}
        How a reading gets its pose: linear interpolation between the pose messages around its
        time (clamped at the ends), or the pose message nearest in time.
    source : str
        The name for messages and ``SonarLog.source``; default the path.

    Raises
    ------
    LogFormatError
        An unreadable bag, or one with none of those topics (the message lists what it has).
    """
    if sync not in ("interpolate", "nearest"):
        raise ValueError(f"sync must be 'interpolate' or 'nearest', got {sync!r}")
    src = source or str(path)
    try:
        with _open_ros1(Path(path)) as bag:
            conns = bag.connections
            by_type: dict[str, list[Any]] = {}
            for c in conns:
                by_type.setdefault(c.msgtype, []).append(c)
            if not conns:
                raise LogFormatError(src, "bag has no messages")
            rawdata = {c.topic: c for c in by_type.get(_RAWDATA, [])}
            ranger = next((c for t, c in rawdata.items() if t.endswith("state_ranger_qxyzw")), None)
            state = next((c for t, c in rawdata.items() if t.endswith("state_xyzv")), None)
            if ranger is not None and state is not None:
                bag.register(ranger)
                return _crazyflie(bag, ranger, state, src, max_range, min_range, sync)
            lasers = by_type.get(_LASERSCAN, [])
            ranges = by_type.get(_RANGE, [])
            odoms = by_type.get(_ODOMETRY, [])
            if odom_topic is not None:
                odoms = [c for c in odoms if c.topic == odom_topic]
            if not lasers and not ranges:
                have = ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in conns))
                raise LogFormatError(
                    src,
                    "bag has no sensor_msgs/LaserScan or sensor_msgs/Range topics (nor the "
                    f"crazyflie multiranger layout); it has: {have}",
                )
            if len(odoms) != 1:
                have = ", ".join(sorted(c.topic for c in by_type.get(_ODOMETRY, []))) or "none"
                raise LogFormatError(
                    src, f"need exactly one nav_msgs/Odometry topic for poses (odometry: {have})"
                )
            return _ros_generic(
                bag, lasers, ranges, odoms[0], src, max_range, min_range, range_bearings, sync
            )
    except LogFormatError:
        raise
    except Exception as exc:
        raise LogFormatError(src, f"unreadable ROS bag ({type(exc).__name__}: {exc})") from None


def _stamp(header: Any) -> float:
    stamp = header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _sync_pose(t_pose: FloatArray, pose: FloatArray, t: FloatArray, sync: str) -> FloatArray:
    if sync == "interpolate":
        return se2.interpolate_poses(t_pose, pose, t)
    order = np.argsort(t_pose, kind="stable")
    tp, pp = t_pose[order], pose[order]
    j = np.clip(np.searchsorted(tp, t), 1, max(tp.size - 1, 1))
    if tp.size == 1:
        return np.repeat(pp, t.size, axis=0)
    nearer_left = (t - tp[j - 1]) <= (tp[j] - t)
    return pp[np.where(nearer_left, j - 1, j)]


def _range_bearing(key: str, frame: str, bearings: dict[str, float] | None, source: str) -> float:
    """Bearing of a Range sensor: given by topic or frame, else from a side word in its name."""
    if bearings:
        for name in (key, frame):
            if name in bearings:
                return float(bearings[name])
    words = f"{key} {frame}".lower().replace("/", " ").replace("_", " ").split()
    sides = {RANGE_SIDE_BEARINGS[w] for w in words if w in RANGE_SIDE_BEARINGS}
    if len(sides) == 1:
        return sides.pop()
    raise LogFormatError(
        source,
        f"cannot tell the bearing of Range topic {key!r} (frame {frame!r}); name it front/left/"
        "back/right or pass range_bearings={topic or frame: radians}",
    )


def _crazyflie(
    bag: _Bag,
    ranger: Any,
    state: Any,
    src: str,
    max_range: float | None,
    min_range: float | None,
    sync: str,
) -> SonarLog:
    t_state: list[float] = []
    xy: list[npt.NDArray[np.float32]] = []
    t_rng: list[float] = []
    rows: list[npt.NDArray[np.float32]] = []
    for conn, msg in bag.messages([ranger, state]):
        values = np.asarray(msg.raw)
        if conn is state or conn.topic == state.topic:
            if values.size < 2:
                raise LogFormatError(src, f"{conn.topic}: raw has {values.size} values, need 11")
            t_state.append(_stamp(msg.header))
            xy.append(values[:2])
        else:
            if values.size < 9:
                raise LogFormatError(src, f"{conn.topic}: raw has {values.size} values, need 9")
            t_rng.append(_stamp(msg.header))
            rows.append(values[:9])
    if not rows or not t_state:
        raise LogFormatError(src, "crazyflie bag has no ranger or no state messages")
    r = np.asarray(rows, dtype=np.float64)
    t = np.asarray(t_rng, dtype=np.float64)
    ts = np.asarray(t_state, dtype=np.float64)
    pos = np.column_stack((np.asarray(xy, dtype=np.float64), np.zeros(len(xy))))
    pose = _sync_pose(ts, pos, t, sync)
    pose[:, 2] = se2.yaw_from_quaternion(r[:, 5], r[:, 6], r[:, 7], r[:, 8])
    if not np.isfinite(pose).all():
        raise LogFormatError(src, "non-finite pose in the crazyflie state messages")
    m = len(t)
    li = np.arange(m, dtype=np.int64)
    readings = flatten(li, t, pose, r[:, :4], np.asarray(CRAZYFLIE_BEARINGS), np.zeros(2))
    return assemble(
        [readings],
        src,
        max_range=CRAZYFLIE_MAX_RANGE if max_range is None else max_range,
        min_range=0.05 if min_range is None else min_range,
        beam_width=CRAZYFLIE_BEAM_WIDTH,
        kind="sonar",
    )


def _ros_generic(
    bag: _Bag,
    lasers: list[Any],
    ranges: list[Any],
    odom: Any,
    src: str,
    max_range: float | None,
    min_range: float | None,
    range_bearings: dict[str, float] | None,
    sync: str,
) -> SonarLog:
    t_odom: list[float] = []
    odom_pose: list[tuple[float, float, float, float, float, float]] = []  # x y qx qy qz qw
    scans: list[tuple[float, FloatArray, float, float]] = []  # time, ranges, angle_min, increment
    laser_limits: list[tuple[float, float]] = []
    shots: list[tuple[float, str, str, float]] = []  # time, topic, frame, range
    range_info: list[tuple[float, float, float]] = []  # field_of_view, min_range, max_range
    use = [odom, *(lasers if lasers else ranges)]
    for conn, msg in bag.messages(use):
        if conn.msgtype == _ODOMETRY:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            t_odom.append(_stamp(msg.header))
            odom_pose.append((float(p.x), float(p.y), q.x, q.y, q.z, q.w))
        elif conn.msgtype == _LASERSCAN:
            scans.append(
                (
                    _stamp(msg.header),
                    np.asarray(msg.ranges, dtype=np.float64),
                    float(msg.angle_min),
                    float(msg.angle_increment),
                )
            )
            laser_limits.append((float(msg.range_min), float(msg.range_max)))
        else:
            shots.append((_stamp(msg.header), conn.topic, msg.header.frame_id, float(msg.range)))
            range_info.append(
                (float(msg.field_of_view), float(msg.min_range), float(msg.max_range))
            )
    if not t_odom:
        raise LogFormatError(src, f"odometry topic {odom.topic} has no messages")
    to = np.asarray(t_odom)
    raw = np.asarray(odom_pose, dtype=np.float64)
    po = np.column_stack((raw[:, :2], se2.yaw_from_quaternion(*raw[:, 2:].T)))
    if not np.isfinite(po).all():
        raise LogFormatError(src, "non-finite odometry pose")
    if lasers:
        if not scans:
            raise LogFormatError(src, "LaserScan topics have no messages")
        parts = []
        for k, (t, rr, a0, da) in enumerate(scans):
            n = rr.size
            pose = _sync_pose(to, po, np.array([t]), sync)
            bearing = a0 + da * np.arange(n)
            parts.append(
                flatten(np.array([k]), np.array([t]), pose, rr[None, :], bearing, np.zeros(2))
            )
        lim = np.asarray(laser_limits)
        return assemble(
            parts,
            src,
            max_range=float(lim[:, 1].max()) if max_range is None else max_range,
            min_range=float(max(lim[:, 0].max(), 0.0)) if min_range is None else min_range,
            beam_width=0.0,
            kind="laser",
        )
    if not shots:
        raise LogFormatError(src, "Range topics have no messages")
    shots.sort(key=lambda s: s[0])
    topics = sorted({s[1] for s in shots})
    index = {topic: k for k, topic in enumerate(topics)}
    frames = {s[1]: s[2] for s in shots}
    bearings = np.array([_range_bearing(tp, frames[tp], range_bearings, src) for tp in topics])
    times = np.array([s[0] for s in shots])
    trans = np.array([index[s[1]] for s in shots], dtype=np.int64)
    rng = np.array([s[3] for s in shots])
    scan = np.zeros(len(shots), dtype=np.int64)
    current: set[int] = set()
    ring = 0
    for k, tr in enumerate(trans.tolist()):
        if tr in current:
            ring += 1
            current = set()
        current.add(tr)
        scan[k] = ring
    info = np.asarray(range_info)
    return SonarLog(
        time=times,
        scan=scan,
        transducer=trans,
        pose=_sync_pose(to, po, times, sync),
        range=rng,
        bearing=bearings[trans],
        offset=np.zeros((len(shots), 2)),
        max_range=float(info[:, 2].max()) if max_range is None else max_range,
        min_range=float(max(info[:, 1].max(), 0.0)) if min_range is None else min_range,
        beam_width=float(info[0, 0]),
        source=src,
        kind="sonar",
    )


# --- the registry entry -------------------------------------------------------------------------


def _read(file: LogFile, max_range: float | None) -> SonarLog:
    if file.gzipped:  # a bag is read in place, never whole
        raise LogFormatError(file.source, "gzip-compressed ROS bags are not supported; gunzip it")
    return load_bag(file.path, max_range=max_range, source=file.source)


READER = LogReader("rosbag", (".bag",), _read, magic=ROS1_MAGIC)
