"""Range logs: the :class:`SonarLog` every reader returns, and the :class:`Scan` localization takes.

A log is a flat table of *readings*: one range measured by one transducer at one time, with the
robot pose at that time and the transducer's mount (bearing and offset) in the robot frame. Laser
scans are stored the same way (one reading per beam), so every consumer sees one shape of data.
The readers live in :mod:`hecmap.io` (``load_log`` picks one from the file).

The only readings ever dropped are the documented sentinels (ranges at or beyond ``max_range``,
at or below ``min_range``, non-finite), and only by :meth:`SonarLog.points` and
:meth:`SonarLog.valid`, never by the readers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hecmap import se2

__all__ = ["Scan", "SonarLog", "points_log", "reading_points", "scan_from_log", "scan_readings"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The kinds of log: a sonar ring, a laser, or a plain point file (see :func:`points_log`).
KINDS = ("sonar", "laser", "points")


@dataclass(frozen=True, eq=False)
class SonarLog:
    """Range readings with the robot pose of each.

    Attributes
    ----------
    time : (N,) float64
        Time of each reading in seconds.
    scan : (N,) int64
        Index of the ring reading / laser scan each reading belongs to (non-decreasing).
    transducer : (N,) int64
        Index of the transducer (or laser beam) that produced the reading.
    pose : (N, 3) float64
        Robot pose ``(x, y, theta)`` in the world frame (metres, radians) at that time.
    range : (N,) float64
        Measured range in metres.
    bearing : (N,) float64
        Transducer axis in the robot frame (radians, CCW from the robot's heading).
    offset : (N, 2) float64
        Transducer mount position in the robot frame (metres).
    max_range : float
        Readings at or beyond this are "no return" and are dropped by :meth:`points`.
    min_range : float
        Readings at or below this are dropped too (sensor dead zone, zero sentinels).
    beam_width : float
        Full cone angle of one transducer in radians (sonar ~0.44 rad; laser ~0).
    source : str
        Where the log came from (a path or a bundled name), for provenance and error messages.
    kind : str
        One of :data:`KINDS`.
    """

    time: FloatArray
    scan: IntArray
    transducer: IntArray
    pose: FloatArray
    range: FloatArray
    bearing: FloatArray
    offset: FloatArray
    max_range: float
    min_range: float = 0.05
    beam_width: float = 0.0
    source: str = ""
    kind: str = field(default="sonar")

    def __post_init__(self) -> None:
        n = self.range.shape[0]
        for name, shape in (
            ("time", (n,)),
            ("scan", (n,)),
            ("transducer", (n,)),
            ("pose", (n, 3)),
            ("range", (n,)),
            ("bearing", (n,)),
            ("offset", (n, 2)),
        ):
            value = getattr(self, name)
            if value.shape != shape:
                raise ValueError(f"SonarLog.{name} has shape {value.shape}, expected {shape}")

    def __len__(self) -> int:
        return int(self.range.shape[0])

    @property
    def n_scans(self) -> int:
        """Number of distinct ring readings / laser scans."""
        return int(np.unique(self.scan).size)

    def valid(self) -> npt.NDArray[np.bool_]:
        """Mask of readings that are real returns (finite, inside ``(min_range, max_range)``)."""
        r = self.range
        return np.isfinite(r) & (r > self.min_range) & (r < self.max_range)

    def points(self, mask: npt.NDArray[np.bool_] | None = None) -> FloatArray:
        """World-frame points (M, 2) of the valid readings (optionally also within ``mask``)."""
        keep = self.valid() if mask is None else self.valid() & mask
        return reading_points(
            self.pose[keep], self.range[keep], self.bearing[keep], self.offset[keep]
        )

    def subset(self, mask: npt.NDArray[np.bool_]) -> SonarLog:
        """A new log holding only the readings selected by ``mask``."""
        return SonarLog(
            time=self.time[mask],
            scan=self.scan[mask],
            transducer=self.transducer[mask],
            pose=self.pose[mask],
            range=self.range[mask],
            bearing=self.bearing[mask],
            offset=self.offset[mask],
            max_range=self.max_range,
            min_range=self.min_range,
            beam_width=self.beam_width,
            source=self.source,
            kind=self.kind,
        )


def reading_points(
    pose: FloatArray, rng: FloatArray, bearing: FloatArray, offset: FloatArray
) -> FloatArray:
    """World points (N, 2) of readings: the range placed on the transducer axis.

    ``pose`` is (N, 3), ``rng`` and ``bearing`` (N,), ``offset`` (N, 2) in the robot frame.
    """
    local = np.column_stack(
        (offset[:, 0] + rng * np.cos(bearing), offset[:, 1] + rng * np.sin(bearing))
    )
    return se2.apply(pose, local)


def points_log(points: npt.ArrayLike, source: str = "") -> SonarLog:
    """A ``kind="points"`` log whose :meth:`SonarLog.points` returns ``points`` (N, 2) exactly.

    Each point is a zero-range reading from a transducer mounted at the point, on a robot at the
    origin: pose zeros, offset = the point, range 0, ``min_range=-inf``, ``max_range=inf``.
    """
    xy = np.array(points, dtype=np.float64).reshape(-1, 2)
    n = xy.shape[0]
    zeros = np.zeros(n, dtype=np.float64)
    return SonarLog(
        time=zeros.copy(),
        scan=np.zeros(n, dtype=np.int64),
        transducer=np.zeros(n, dtype=np.int64),
        pose=np.zeros((n, 3), dtype=np.float64),
        range=zeros.copy(),
        bearing=zeros.copy(),
        offset=xy,
        max_range=math.inf,
        min_range=-math.inf,
        beam_width=0.0,
        source=source,
        kind="points",
    )


@dataclass(frozen=True, eq=False)
class Scan:
    """Range points seen from one pose, for localization.

    Attributes
    ----------
    points : (N, 2) float64
        The points in the robot frame of ``pose`` (metres).
    pose : (3,) float64
        The true pose ``(x, y, theta)`` in the world frame, NaN when unknown.
    source : str
        Where the scan came from.
    """

    points: FloatArray
    pose: FloatArray
    source: str = ""

    def __post_init__(self) -> None:
        if self.points.ndim != 2 or self.points.shape[1] != 2:
            raise ValueError(f"Scan.points has shape {self.points.shape}, expected (N, 2)")
        if self.pose.shape != (3,):
            raise ValueError(f"Scan.pose has shape {self.pose.shape}, expected (3,)")

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def world_points(self) -> FloatArray:
        """The points in the world frame of :attr:`pose` (NaN if the pose is unknown)."""
        return se2.robot_to_world(self.points, self.pose)


def scan_from_log(log: SonarLog, start: int = 0, count: int = 1, *, carve: bool = False) -> Scan:
    """The valid readings of scans ``start .. start+count-1`` as one robot-frame :class:`Scan`.

    ``start`` counts distinct scans in order (the ``start``-th ring reading / laser scan of the
    log, whatever its ``scan`` id). The points are expressed in the robot frame of the pose of the
    first reading of scan ``start``, which becomes :attr:`Scan.pose`. With ``carve`` a wide-beam
    window's returns are placed on their arcs against the window's own swept space
    (:func:`hecmap.arcs.carved_points`), as a map fitted to carved points expects them.
    """
    window = scan_readings(log, start, count)
    first = int(np.argmax(window.scan == window.scan.min()))  # scan ``start``'s first reading
    pose = window.pose[first].astype(np.float64).copy()
    if carve:
        from hecmap.arcs import carved_points

        world = carved_points(window)
    else:
        world = window.points()
    return Scan(points=se2.world_to_robot(world, pose), pose=pose, source=log.source)


def scan_readings(log: SonarLog, start: int = 0, count: int = 1) -> SonarLog:
    """The readings of scans ``start .. start+count-1`` (counted as :func:`scan_from_log` counts
    them) as a log of their own: what a scan is made of, for carving it on its arcs."""
    ids = np.unique(log.scan)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if not 0 <= start < ids.size:
        raise ValueError(
            f"start must be in [0, {ids.size}) for a log of {ids.size} scans, got {start}"
        )
    chosen = ids[start : start + count]
    return log.subset((log.scan >= chosen[0]) & (log.scan <= chosen[-1]))
