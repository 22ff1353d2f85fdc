"""Range logs in: the :class:`SonarLog` dataclass, its loaders and sonar emulation.

A log is a flat table of *readings*: one range measured by one transducer at one time, with the
robot pose at that time and the transducer's mount (bearing and offset) in the robot frame. Laser
scans are stored the same way (one reading per beam), so every consumer sees one shape of data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hecmap.errors import LogFormatError

__all__ = ["LogFormatError", "SonarLog", "reading_points"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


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
    kind: str = field(default="sonar")  # "sonar" or "laser"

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
    local_x = offset[:, 0] + rng * np.cos(bearing)
    local_y = offset[:, 1] + rng * np.sin(bearing)
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    return np.column_stack(
        (pose[:, 0] + c * local_x - s * local_y, pose[:, 1] + s * local_x + c * local_y)
    )
