"""Range logs in: the :class:`SonarLog` dataclass, its loaders and sonar emulation.

A log is a flat table of *readings*: one range measured by one transducer at one time, with the
robot pose at that time and the transducer's mount (bearing and offset) in the robot frame. Laser
scans are stored the same way (one reading per beam), so every consumer sees one shape of data.

:func:`load_log` picks the loader from the file: the gzip magic (then the decompressed bytes), the
ROS bag magic, the native header line, the extension (``.bag``; ``.log``/``.clf``;
``.txt``/``.csv``/``.xy``/``.pts``), then the content (a CARMEN message name, or two numbers per
line). A bundled environment's name (:func:`bundled`) works wherever a path does.

* native text: :func:`save_log` / :func:`load_log`, an exact round trip (format below);
* CARMEN ``.log``/``.clf``, optionally gzipped: :func:`load_carmen` (SONAR, FLASER/RLASER,
  ROBOTLASER1/2, RAWLASER1-4; ODOM-interpolated poses where a line carries none);
* ROS 1 ``.bag`` and ROS 2 bags (folder, ``.mcap``, ``.db3``): :func:`load_bag`
  (:mod:`hecmap.bags`: LaserScan, Range, PointCloud2; Odometry, poses or TF; the multiranger);
* point files (``x y`` or ``x,y`` per line): ``kind="points"``, whose :meth:`SonarLog.points`
  are the file's points.

Every fault in a file raises :class:`~hecmap.errors.LogFormatError` naming the file, the line
(for text) and what is wrong; the only readings dropped are the documented sentinels (ranges at or
beyond ``max_range``, at or below ``min_range``, non-finite), and only by :meth:`SonarLog.points`
and :meth:`SonarLog.valid`, never by the loaders.

Native log format (``save_log`` / ``load_log``)
-----------------------------------------------
Plain UTF-8 text, one reading per line, numbers written in Python's shortest round-trip form
(``repr(float)``) so a load gives back exactly the arrays that were saved::

    # hecmap-log 1
    # kind sonar
    # source "room"
    # max_range 6.0
    # min_range 0.05
    # beam_width 0.4363323129985824
    # columns time scan transducer x y theta range bearing offset_x offset_y
    0.0 0 0 1.0 1.5 0.0 2.31 0.0 0.2 0.0
    0.0 0 1 1.0 1.5 0.0 6.0 0.39269908169744 0.18477590650225736 0.07653668647301796

* Line 1 is the magic ``# hecmap-log 1`` (format version 1).
* Then the header ``# key value`` lines, all required, any order: ``kind`` (``sonar``, ``laser``
  or ``points``), ``source`` (a JSON string), ``max_range``, ``min_range`` and ``beam_width``
  (metres, metres, radians; ``inf``/``-inf`` allowed for the ranges), and last ``columns`` naming
  the ten columns exactly as above.
* Then one reading per line, ten whitespace-separated numbers: time (s), scan index, transducer
  index (integers), robot pose x y theta (m, m, rad, world frame), range (m), transducer bearing
  (rad, robot frame) and mount offset x y (m, robot frame). Every value must be finite except the
  range, which may also be ``inf``, ``-inf`` or ``nan``: the sentinels some sensors report (ROS:
  +inf no return, -inf too close, nan invalid), kept as they are and dropped by
  :meth:`SonarLog.points`.
  Readings at or beyond ``max_range`` are the sensor's no-return readings and are kept in the file.
* Blank lines and further ``#`` comment lines after the header are ignored.
"""

from __future__ import annotations

import gzip
import json
import math
import os
import re
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap._atomic import atomic_write
from hecmap.errors import LogFormatError

__all__ = [
    "LogFormatError",
    "Scan",
    "SonarLog",
    "bundled",
    "bundled_plan",
    "emulate_sonar",
    "load_bag",
    "load_carmen",
    "load_log",
    "load_points",
    "load_scan",
    "points_log",
    "reading_points",
    "resolve_log",
    "ring_bearings",
    "save_log",
    "scan_from_log",
    "static_data_dir",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: First line of every native log.
NATIVE_MAGIC = "# hecmap-log 1"
_NATIVE_PREFIX = "# hecmap-log"
_NATIVE_COLUMNS = "time scan transducer x y theta range bearing offset_x offset_y"
_NATIVE_KEYS = ("kind", "source", "max_range", "min_range", "beam_width")
_KINDS = ("sonar", "laser", "points")
#: What the text loaders accept as a number: plain decimal notation, inf, infinity, nan.
_NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf|infinity|nan)\Z", re.IGNORECASE
)
#: ``width(body, line) -> (number count, description)`` for one CARMEN message body.
WidthFn = Callable[[str, int], tuple[int, str]]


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


# --- bundled environments ------------------------------------------------------------------------


def static_data_dir() -> Path:
    """Folder of the bundled environments: ``$HECMAP_STATIC_DATA`` or ``<repo>/static_data``."""
    env = os.environ.get("HECMAP_STATIC_DATA")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "static_data"


def bundled() -> dict[str, Path]:
    """Bundled environment name -> path of its native sonar log (``<name>/sonar.log``), sorted."""
    root = static_data_dir()
    if not root.is_dir():
        return {}
    return {
        d.name: d / "sonar.log"
        for d in sorted(root.iterdir())
        if d.is_dir() and (d / "sonar.log").is_file()
    }


def bundled_plan(name: str) -> Path | None:
    """Floor plan GeoJSON of bundled environment ``name``; None if it is not bundled or has none."""
    if not name or "/" in name or "\\" in name or name.startswith("."):
        return None
    path = static_data_dir() / name / "plan.geojson"
    return path if path.is_file() else None


def resolve_log(name_or_path: str | os.PathLike[str]) -> Path:
    """The file behind a log argument: an existing file, else a bundled environment's log.

    Raises
    ------
    LogFormatError
        If it is neither (the message lists the bundled names).
    """
    path = Path(name_or_path)
    if path.is_file() or (path / "metadata.yaml").is_file():
        return path  # a file, or a ROS 2 bag folder
    envs = bundled()
    key = str(name_or_path)
    if key in envs:
        return envs[key]
    if path.is_dir():
        raise LogFormatError(
            path, "is a folder, not a log file (a ROS 2 bag folder holds a metadata.yaml)"
        )
    names = ", ".join(envs) or "none installed"
    raise LogFormatError(key, f"no such file or bundled log (bundled: {names})")


# --- native format -----------------------------------------------------------------------------


def _check_saveable(log: SonarLog) -> None:
    if log.kind not in _KINDS:
        raise ValueError(f"SonarLog.kind must be one of {', '.join(_KINDS)}, got {log.kind!r}")
    finite = {
        "time": log.time,
        "pose": log.pose,
        "bearing": log.bearing,
        "offset": log.offset,
    }
    for name, values in finite.items():
        if not np.all(np.isfinite(values)):
            raise ValueError(f"cannot save a log with non-finite {name} values")
    for name, ids in (("scan", log.scan), ("transducer", log.transducer)):
        if ids.size and (ids.min() < 0 or ids.max() > 2**53):
            raise ValueError(f"cannot save a log with {name} indices outside [0, 2**53]")
    if math.isnan(log.max_range) or math.isnan(log.min_range) or not math.isfinite(log.beam_width):
        raise ValueError("max_range/min_range must not be NaN and beam_width must be finite")


def _native_text(log: SonarLog) -> str:
    header = [
        NATIVE_MAGIC,
        f"# kind {log.kind}",
        f"# source {json.dumps(log.source)}",
        f"# max_range {float(log.max_range)!r}",
        f"# min_range {float(log.min_range)!r}",
        f"# beam_width {float(log.beam_width)!r}",
        f"# columns {_NATIVE_COLUMNS}",
    ]
    n = len(log)
    if n == 0:
        return "\n".join(header) + "\n"
    # Python floats' repr is the shortest string that parses back to the same double.
    floats = np.column_stack((log.time, log.pose, log.range, log.bearing, log.offset)).astype(
        np.float64
    )
    cols = [list(map(repr, floats[:, j].tolist())) for j in range(floats.shape[1])]
    scans = list(map(str, log.scan.astype(np.int64).tolist()))
    trans = list(map(str, log.transducer.astype(np.int64).tolist()))
    order = (cols[0], scans, trans, *cols[1:])
    body = "\n".join(map(" ".join, zip(*order, strict=True)))
    return "\n".join(header) + "\n" + body + "\n"


def save_log(log: SonarLog, path: str | os.PathLike[str]) -> Path:
    """Write ``log`` in the native text format (see the module docstring), atomically.

    The text goes to a temporary file in the same folder, is flushed and fsynced, then renamed
    over ``path`` (:func:`hecmap._atomic.atomic_write`): a reader sees the old file or the whole
    new one, never half of one. Returns the path written.
    """
    _check_saveable(log)
    return atomic_write(path, _native_text(log).encode("utf-8"))


def _header_float(path: str, key: str, value: str, line: int) -> float:
    try:
        number = float(value)
    except ValueError:
        raise LogFormatError(path, f"header {key} is not a number: {value!r}", line) from None
    if math.isnan(number):
        raise LogFormatError(path, f"header {key} is NaN", line)
    return number


def _parse_native(text: str, source: str) -> SonarLog:
    lines = text.split("\n")
    first = lines[0].rstrip("\r").strip()
    if first != NATIVE_MAGIC:
        if first.startswith(_NATIVE_PREFIX):
            version = first[len(_NATIVE_PREFIX) :].strip()[:20]
            message = f"native log format version {version!r} is not supported (only 1)"
        else:
            message = f"not a native log (first line must be {NATIVE_MAGIC!r})"
        raise LogFormatError(source, message, 1)
    meta: dict[str, str] = {}
    i = 1
    while True:
        if i >= len(lines):
            raise LogFormatError(source, "header ends before the '# columns' line", i)
        raw = lines[i].strip()
        i += 1
        if not raw:
            continue
        if not raw.startswith("#"):
            raise LogFormatError(source, "header ends before the '# columns' line", i)
        key, _, value = raw[1:].strip().partition(" ")
        value = value.strip()
        if key == "columns":
            if value.split() != _NATIVE_COLUMNS.split():
                raise LogFormatError(source, f"columns must be {_NATIVE_COLUMNS!r}", i)
            break
        if key not in _NATIVE_KEYS:
            raise LogFormatError(source, f"unknown header key {key!r}", i)
        if key in meta:
            raise LogFormatError(source, f"header key {key!r} given twice", i)
        meta[key] = value
        meta[f"{key}@"] = str(i)
    for key in _NATIVE_KEYS:
        if key not in meta:
            raise LogFormatError(source, f"header key {key!r} missing", i)
    kind = meta["kind"]
    if kind not in _KINDS:
        line = int(meta["kind@"])
        raise LogFormatError(source, f"kind must be one of {', '.join(_KINDS)}, got {kind!r}", line)
    try:
        src = json.loads(meta["source"])
    except (ValueError, RecursionError):
        src = None
    if not isinstance(src, str):
        line = int(meta["source@"])
        raise LogFormatError(source, "header source must be a JSON string", line)
    numbers = {
        key: _header_float(source, key, meta[key], int(meta[f"{key}@"]))
        for key in ("max_range", "min_range", "beam_width")
    }
    if not math.isfinite(numbers["beam_width"]):
        raise LogFormatError(source, "beam_width must be finite", int(meta["beam_width@"]))

    data = _native_rows(lines[i:], first_line=i + 1, source=source)
    # Every column but the range (6) must be finite; ranges may hold inf/-inf/nan sentinels.
    finite_cols = [0, 1, 2, 3, 4, 5, 7, 8, 9]
    _require_finite(data.values[:, finite_cols], data.line_numbers, source)
    scan = _integer_column(data.values[:, 1], data.line_numbers, "scan", source)
    trans = _integer_column(data.values[:, 2], data.line_numbers, "transducer", source)
    v = data.values
    return SonarLog(
        time=np.ascontiguousarray(v[:, 0]),
        scan=scan,
        transducer=trans,
        pose=np.ascontiguousarray(v[:, 3:6]),
        range=np.ascontiguousarray(v[:, 6]),
        bearing=np.ascontiguousarray(v[:, 7]),
        offset=np.ascontiguousarray(v[:, 8:10]),
        max_range=numbers["max_range"],
        min_range=numbers["min_range"],
        beam_width=numbers["beam_width"],
        source=src,
        kind=kind,
    )


def _native_rows(lines: list[str], *, first_line: int, source: str) -> _Table:
    """The reading rows: one numpy.loadtxt call when every line is a reading, else line by line."""
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    plain = bool(lines) and not any(not line.strip() or "#" in line for line in lines)
    if plain:
        try:
            values = np.loadtxt(lines, dtype=np.float64, ndmin=2, comments=None)
        except Exception:  # any fault: the line-by-line pass below names it
            values = None
        if values is not None and values.shape == (len(lines), 10):
            numbers = np.arange(first_line, first_line + len(lines), dtype=np.int64)
            return _Table(values, numbers)
    return _numeric_table(lines, first_line=first_line, columns=10, source=source, comment="#")


# --- shared text helpers ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Table:
    values: FloatArray  # (N, columns)
    line_numbers: IntArray  # (N,) 1-based line of each row


def _to_float(token: str) -> float | None:
    """The token as a float if it is a plain decimal number (or inf/nan), else None."""
    if not _NUMBER.match(token):
        return None
    return float(token)


def _numeric_table(
    lines: Sequence[str], *, first_line: int, columns: int, source: str, comment: str | None
) -> _Table:
    """Parse lines of exactly ``columns`` numbers each (blank and comment lines skipped).

    Fast path: one numpy conversion of all tokens; on any fault, a line-by-line pass finds the
    first bad line and raises a :class:`LogFormatError` naming it.
    """
    rows: list[list[str]] = []
    numbers: list[int] = []
    for k, line in enumerate(lines):
        if comment is not None and comment in line:
            line = line[: line.index(comment)]
        parts = line.split()
        if not parts:
            continue
        if len(parts) != columns:
            what = "too few" if len(parts) < columns else "too many"
            raise LogFormatError(
                source, f"{what} fields: expected {columns}, got {len(parts)}", first_line + k
            )
        rows.append(parts)
        numbers.append(first_line + k)
    return _convert_rows(rows, numbers, columns, source)


def _convert_rows(rows: list[list[str]], numbers: list[int], columns: int, source: str) -> _Table:
    """Rows of number strings -> float table, or a LogFormatError naming the first bad token."""
    line_numbers = np.asarray(numbers, dtype=np.int64)
    if not rows:
        return _Table(np.empty((0, columns), dtype=np.float64), line_numbers)
    try:
        values = np.array(rows, dtype=np.float64)
    except Exception:  # any failure: find and name the bad token below
        values = None
    if values is None or values.shape != (len(rows), columns):
        for parts, ln in zip(rows, numbers, strict=True):
            for token in parts:
                if not _NUMBER.match(token):
                    raise LogFormatError(source, f"not a number: {token[:40]!r}", ln) from None
        raise LogFormatError(source, "unreadable numbers", numbers[0])
    return _Table(values, line_numbers)


def _require_finite(values: FloatArray, line_numbers: IntArray, source: str) -> None:
    ok = np.isfinite(values)
    if not ok.all():
        row = int(np.argmax(~ok.all(axis=1)))
        raise LogFormatError(source, "non-finite value (nan or inf)", int(line_numbers[row]))


def _integer_column(values: FloatArray, line_numbers: IntArray, name: str, source: str) -> IntArray:
    bad = ~((values >= 0) & (values <= 2.0**53) & (np.floor(values) == values))
    if bad.any():
        k = int(np.argmax(bad))
        raise LogFormatError(
            source, f"{name} index must be a non-negative integer", int(line_numbers[k])
        )
    return values.astype(np.int64)


# --- plain point files ----------------------------------------------------------------------------


def _parse_points(text: str, source: str) -> SonarLog:
    """``x y`` or ``x,y`` per line; ``#`` starts a comment; one optional non-numeric header line."""
    lines = text.split("\n")
    fast = _points_fast(lines, source)
    if fast is not None:
        return fast
    rows: list[list[str]] = []
    numbers: list[int] = []
    seen_data = False
    header_used = False
    for k, line in enumerate(lines):
        if "#" in line:
            line = line[: line.index("#")]
        parts = line.replace(",", " ").split()
        if not parts:
            continue
        if len(parts) != 2:
            what = "too few" if len(parts) < 2 else "too many"
            raise LogFormatError(
                source, f"{what} fields: expected 2 (x y), got {len(parts)}", k + 1
            )
        if not seen_data and not header_used and all(_to_float(p) is None for p in parts):
            header_used = True  # a column-name line such as "x,y"
            continue
        seen_data = True
        rows.append(parts)
        numbers.append(k + 1)
    if not rows:
        raise LogFormatError(source, "no points in the file")
    table = _convert_rows(rows, numbers, 2, source)
    _require_finite(table.values, table.line_numbers, source)
    return points_log(table.values, source=source)


def _points_fast(lines: list[str], source: str) -> SonarLog | None:
    """One numpy.loadtxt call for a file of only ``x y`` lines (after an optional header)."""
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    if not lines:
        return None
    head = lines[0].replace(",", " ").split()
    if len(head) == 2 and _to_float(head[0]) is None and _to_float(head[1]) is None:
        lines = lines[1:]
    body = [line.replace(",", " ") for line in lines]
    if not body or any("#" in line or not line.strip() for line in body):
        return None
    try:
        values = np.loadtxt(body, dtype=np.float64, ndmin=2, comments=None)
    except Exception:  # any fault: the line-by-line pass names it
        return None
    if values.shape != (len(body), 2) or not np.isfinite(values).all():
        return None
    return points_log(values, source=source)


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


def load_points(path: str | os.PathLike[str]) -> FloatArray:
    """The (N, 2) points of a point file (or the world points of any log)."""
    return load_log(path).points()


# --- scans --------------------------------------------------------------------------------------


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
        return _to_world(self.points, self.pose)


def _to_robot(points: FloatArray, pose: FloatArray) -> FloatArray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx = points[:, 0] - pose[0]
    dy = points[:, 1] - pose[1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy))


def _to_world(points: FloatArray, pose: FloatArray) -> FloatArray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    x, y = points[:, 0], points[:, 1]
    return np.column_stack((pose[0] + c * x - s * y, pose[1] + s * x + c * y))


def scan_from_log(log: SonarLog, start: int = 0, count: int = 1) -> Scan:
    """The valid readings of scans ``start .. start+count-1`` as one robot-frame :class:`Scan`.

    ``start`` counts distinct scans in order (the ``start``-th ring reading / laser scan of the
    log, whatever its ``scan`` id). The points are expressed in the robot frame of the pose of the
    first reading of scan ``start``, which becomes :attr:`Scan.pose`.
    """
    ids = np.unique(log.scan)
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    if not 0 <= start < ids.size:
        raise ValueError(
            f"start must be in [0, {ids.size}) for a log of {ids.size} scans, got {start}"
        )
    chosen = ids[start : start + count]
    in_scans = (log.scan >= chosen[0]) & (log.scan <= chosen[-1])
    first = int(np.argmax(log.scan == chosen[0]))
    pose = log.pose[first].astype(np.float64).copy()
    world = log.points(in_scans)
    return Scan(points=_to_robot(world, pose), pose=pose, source=log.source)


def load_scan(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
) -> Scan:
    """A :class:`Scan` from a file: a point file's points are taken as robot-frame points (pose
    unknown, NaN); any other log gives :func:`scan_from_log` over the whole log. The topics choose
    among a ROS bag's scans and poses (:func:`load_log`)."""
    log = load_log(path, scan_topic=scan_topic, pose_topic=pose_topic)
    if len(log) == 0:
        raise LogFormatError(path, "no readings: a scan needs at least one")
    if log.kind == "points":
        return Scan(points=log.points(), pose=np.full(3, np.nan), source=log.source)
    return scan_from_log(log, 0, log.n_scans)


# --- format detection -----------------------------------------------------------------------------

_GZIP_MAGIC = b"\x1f\x8b"
_BAG_MAGIC = b"#ROSBAG V2.0"
_POINT_SUFFIXES = (".txt", ".csv", ".xy", ".pts", ".xyz")
_CARMEN_SUFFIXES = (".log", ".clf", ".carmen")


def _decode(data: bytes, source: str) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise LogFormatError(
            source, "not UTF-8 text (wrong encoding or a binary file)", line
        ) from None


def _gunzip(data: bytes, source: str) -> bytes:
    try:
        return gzip.decompress(data)
    except (OSError, EOFError, zlib.error) as exc:
        raise LogFormatError(source, f"bad gzip data: {exc}") from None


def _first_word(text: str) -> str:
    for line in text.split("\n", 200)[:200]:
        parts = line.split()
        if parts and not parts[0].startswith("#"):
            return parts[0]
    return ""


def _looks_like_points(text: str) -> bool:
    """First data line is two numbers, or two words (a column-name header such as ``x,y``)."""
    for line in text.split("\n", 200)[:200]:
        parts = line.split("#", 1)[0].replace(",", " ").split()
        if parts:
            numbers = [_to_float(p) is not None for p in parts]
            return len(parts) == 2 and (all(numbers) or not any(numbers))
    return False


def load_log(
    path_or_name: str | os.PathLike[str],
    *,
    max_range: float | None = None,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
) -> SonarLog:
    """Load a range log of any supported kind (see the module docstring for the detection order).

    Parameters
    ----------
    path_or_name : path or str
        A file, or the name of a bundled environment (:func:`bundled`).
    max_range : float, optional
        CARMEN laser and ROS logs only: readings at or beyond it count as no return. Default: the
        loader's own (CARMEN laser 40 m, see :func:`load_carmen`; ROS the message's
        ``range_max``). Ignored for native and point files, which carry their own.
    scan_topic, pose_topic : str, optional
        ROS bags only: the scan and pose topics to read when a bag has several
        (:func:`hecmap.bags.load_bag`). Given for any other format, an error.

    Raises
    ------
    LogFormatError
        For a missing file, an unknown format, or any fault in the contents (with the line).
    """
    from hecmap.bags import BAG_MAGICS, BAG_SUFFIXES
    from hecmap.bags import load_bag as read_bag

    path = resolve_log(path_or_name)
    source = str(path_or_name)
    suffixes = [s.lower() for s in path.suffixes]
    if path.is_dir():
        return read_bag(
            path, max_range=max_range, source=source, scan_topic=scan_topic, pose_topic=pose_topic
        )
    with path.open("rb") as fh:
        head = fh.read(16)
    bag_suffix = bool(suffixes) and suffixes[-1] in BAG_SUFFIXES
    if any(head.startswith(m) for m in BAG_MAGICS) or (bag_suffix and head):
        return read_bag(
            path, max_range=max_range, source=source, scan_topic=scan_topic, pose_topic=pose_topic
        )
    if scan_topic is not None or pose_topic is not None:
        raise LogFormatError(source, "scan and pose topics apply to ROS bags only")
    data = path.read_bytes()
    if data[:2] == _GZIP_MAGIC:
        data = _gunzip(data, source)
        if suffixes and suffixes[-1] in (".gz", ".tgz"):
            suffixes = suffixes[:-1]
        if data.startswith(_BAG_MAGIC) or suffixes[-1:] == [".bag"]:
            raise LogFormatError(source, "gzip-compressed ROS bags are not supported; gunzip it")
    suffix = suffixes[-1] if suffixes else ""
    if not data.strip():
        raise LogFormatError(source, "empty file")
    text = _decode(data, source)
    if text.startswith(_NATIVE_PREFIX):
        return _parse_native(text, source)
    if suffix in _POINT_SUFFIXES:
        return _parse_points(text, source)
    word = _first_word(text)
    if suffix in _CARMEN_SUFFIXES or word in _CARMEN_MESSAGES:
        return _parse_carmen(text, source, max_range=max_range)
    if _looks_like_points(text):
        return _parse_points(text, source)
    raise LogFormatError(source, f"unrecognised log format (first word {word[:40]!r})")


# --- CARMEN logs ----------------------------------------------------------------------------------

#: CARMEN messages that carry ranges this loader reads.
_CARMEN_SONAR = frozenset({"SONAR"})
_CARMEN_OLD_LASER = frozenset({"FLASER", "RLASER"})
_CARMEN_ROBOT_LASER = frozenset({"ROBOTLASER1", "ROBOTLASER2"})
_CARMEN_RAW_LASER = frozenset({"RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4"})
#: Known CARMEN messages that are skipped on purpose (no ranges, or no pose/bearing convention).
CARMEN_IGNORED = frozenset(
    {
        "PARAM",
        "COMMENT",
        "SYNC",
        "NEFF",
        "TRUEPOS",
        "POSITIONLASER",
        "NMEAGGA",
        "NMEARMC",
        "GPSNMEA",
        "BUMPER",
        "SCANMARK",
        "IMU",
        "XSENS_EULER",
        "VECTORMOVE",
        "ROBOTVELOCITY",
        "FOLLOWTRAJECTORY",
        "BASEVELOCITY",
        "LASER3",
        "LASER4",
        "REMISSIONFLASER",
        "REMISSIONRLASER",
        "REMISSIONLASER3",
        "REMISSIONLASER4",
    }
)
_CARMEN_MESSAGES = (
    _CARMEN_SONAR
    | _CARMEN_OLD_LASER
    | _CARMEN_ROBOT_LASER
    | _CARMEN_RAW_LASER
    | CARMEN_IGNORED
    | frozenset({"ODOM"})
)

#: Default no-return threshold for FLASER/RLASER lines (m); see :func:`load_carmen`.
CARMEN_LASER_MAX_RANGE = 40.0
#: Default sonar max range when the log has no ``robot_max_sonar`` PARAM (GMapping's default).
CARMEN_SONAR_MAX_RANGE = 10.0


@dataclass
class _Messages:
    """Parsed numeric bodies of one CARMEN message family, grouped by row width."""

    groups: list[tuple[IntArray, FloatArray]] = field(default_factory=list)  # (line idx, values)

    @property
    def count(self) -> int:
        return sum(len(idx) for idx, _ in self.groups)


def _locate_fault(
    body: str, expected: int, name: str, what: str, line: int, source: str
) -> LogFormatError:
    tokens = body.split()
    got = len(tokens) + 2  # + message name and host
    need = expected + 2
    if len(tokens) != expected:
        many = "too few" if len(tokens) < expected else "too many"
        return LogFormatError(
            source, f"{many} fields for {name}{what}: need {need}, got {got}", line
        )
    for k, token in enumerate(tokens):
        if not _NUMBER.match(token):
            return LogFormatError(
                source, f"{name}: field {k + 2} is not a number: {token[:40]!r}", line
            )
    return LogFormatError(source, f"{name}: unreadable numbers", line)


def _carmen_bodies(
    lines: Sequence[str], indices: Sequence[int], name: str, source: str, width: WidthFn
) -> _Messages:
    """Split each message into its numeric body (name and host dropped) and parse it in bulk.

    ``width(body)`` returns ``(expected number of numbers, description)`` from the leading count
    fields, so lines of equal width are parsed together with one :func:`numpy.loadtxt` call.
    """
    by_width: dict[tuple[int, str], tuple[list[int], list[str]]] = {}
    for i in indices:
        line = lines[i]
        parts = line.rsplit(None, 2)
        first = parts[0].split(None, 1)
        if len(parts) < 3 or len(first) < 2:
            raise LogFormatError(
                source,
                f"too few fields for {name}: need the contents, ipc_timestamp, ipc_hostname "
                "and logger_timestamp",
                i + 1,
            )
        body = f"{first[1]} {parts[2]}"
        expected, what = width(body, i + 1)
        slot = by_width.setdefault((expected, what), ([], []))
        slot[0].append(i)
        slot[1].append(body)
    out = _Messages()
    for (expected, what), (idx, bodies) in by_width.items():
        try:
            values = np.loadtxt(bodies, dtype=np.float64, ndmin=2, comments=None)
            ok = values.shape == (len(bodies), expected)
        except Exception:  # any failure: find and name the bad line below
            ok = False
        if not ok:
            for i, body in zip(idx, bodies, strict=True):
                if len(body.split()) != expected or not all(_NUMBER.match(t) for t in body.split()):
                    raise _locate_fault(body, expected, name, what, i + 1, source)
            raise LogFormatError(source, f"{name}: unreadable numbers", idx[0] + 1)
        line_idx = np.asarray(idx, dtype=np.int64)
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            bad_line = int(line_idx[int(np.argmax(bad))]) + 1
            raise LogFormatError(source, f"{name}: non-finite value (nan or inf)", bad_line)
        out.groups.append((line_idx, values))
    return out


def _count_field(token: str, what: str, name: str, line: int, source: str) -> int:
    if not (token.isascii() and token.isdigit()) or len(token) > 9:
        raise LogFormatError(
            source, f"{name}: {what} must be a non-negative integer, got {token[:40]!r}", line
        )
    return int(token)


def _tokens(body: str, k: int, name: str, line: int, source: str) -> list[str]:
    parts = body.split(None, k)
    if len(parts) < k:
        raise LogFormatError(source, f"too few fields for {name}", line)
    return parts


def _width_odom(body: str, line: int) -> tuple[int, str]:
    return 8, ""


def _make_width_old_laser(name: str, source: str) -> WidthFn:
    def width(body: str, line: int) -> tuple[int, str]:
        n = _count_field(
            _tokens(body, 1, name, line, source)[0], "num_readings", name, line, source
        )
        return n + 9, f" with {n} readings"

    return width


def _make_width_sonar(source: str) -> WidthFn:
    def width(body: str, line: int) -> tuple[int, str]:
        parts = _tokens(body, 2, "SONAR", line, source)
        n = _count_field(parts[1], "num_sonars", "SONAR", line, source)
        return 4 * n + 4, f" with {n} sonars"

    return width


def _make_width_config_laser(name: str, tail: int, source: str) -> WidthFn:
    """Width of RAWLASER (``tail`` 2) / ROBOTLASER (``tail`` 13) bodies: 7 config fields,
    num_readings, ranges, num_remissions, remissions, then ``tail`` numbers."""

    def width(body: str, line: int) -> tuple[int, str]:
        parts = body.split()
        if len(parts) < 9:
            raise LogFormatError(source, f"too few fields for {name}", line)
        n = _count_field(parts[7], "num_readings", name, line, source)
        if len(parts) < 9 + n:
            raise LogFormatError(source, f"too few fields for {name} with {n} readings", line)
        m = _count_field(parts[8 + n], "num_remissions", name, line, source)
        return 9 + n + m + tail, f" with {n} readings and {m} remissions"

    return width


def _interp_pose(t_odom: FloatArray, pose_odom: FloatArray, t: FloatArray) -> FloatArray:
    """Poses (len(t), 3) linearly interpolated in time (heading unwrapped), clamped at the ends."""
    order = np.argsort(t_odom, kind="stable")
    to, po = t_odom[order], pose_odom[order]
    theta = np.unwrap(po[:, 2])
    out = np.column_stack(
        (np.interp(t, to, po[:, 0]), np.interp(t, to, po[:, 1]), np.interp(t, to, theta))
    )
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


@dataclass
class _Readings:
    """Flat per-reading arrays of one message group, plus the file line of each reading."""

    line: IntArray
    time: FloatArray
    transducer: IntArray
    pose: FloatArray
    range: FloatArray
    bearing: FloatArray
    offset: FloatArray


def _flatten(
    line_idx: IntArray,
    time: FloatArray,
    pose: FloatArray,
    ranges: FloatArray,
    bearing: FloatArray,
    offset: FloatArray,
) -> _Readings:
    """Per-message arrays (M,), (M,3), (M,n) and per-beam (M,n) or (n,) -> flat readings."""
    m, n = ranges.shape
    bearing = np.broadcast_to(bearing, (m, n))
    offset = np.broadcast_to(offset, (m, n, 2))
    return _Readings(
        line=np.repeat(line_idx, n),
        time=np.repeat(time, n),
        transducer=np.tile(np.arange(n, dtype=np.int64), m),
        pose=np.repeat(pose, n, axis=0),
        range=ranges.reshape(-1),
        bearing=bearing.reshape(-1).astype(np.float64),
        offset=offset.reshape(-1, 2).astype(np.float64),
    )


def _param_float(params: dict[str, str], name: str) -> float | None:
    value = params.get(name)
    if value is None:
        return None
    number = _to_float(value)
    return number if number is not None and math.isfinite(number) else None


def _old_laser_resolution(n: int, params: dict[str, str], rear: bool) -> float:
    key = "laser_rear_laser_resolution" if rear else "laser_front_laser_resolution"
    if n not in (180, 181, 360, 361):
        deg = _param_float(params, key)
        if deg is not None and deg > 0:
            return math.radians(deg)
    return math.pi / (2 * (n // 2)) if n >= 2 else 0.0


def load_carmen(
    path: str | os.PathLike[str],
    *,
    sensor: str = "auto",
    max_range: float | None = None,
    min_range: float = 0.05,
) -> SonarLog:
    """Load a CARMEN log (``.log``/``.clf``, plain or gzip-compressed).

    Every message line is ``NAME contents ipc_timestamp ipc_hostname logger_timestamp``; the
    reading time is the ipc_timestamp. Read:

    * ``SONAR cone_angle num_sonars ranges... (x y theta)*num_sonars``: one ring reading per line;
      bearing and offset per transducer from the line, beam width = cone_angle (radians); pose
      linearly interpolated from ``ODOM x y theta tv rv accel`` by time (clamped at the ends).
    * ``FLASER``/``RLASER num_readings ranges... x y theta odom_x odom_y odom_theta``: the pose
      on the line; beam i bearing ``-pi/2 + i*res`` (``+pi`` for the rear laser) with GMapping's
      convention ``res = pi/180`` for 180/181 beams and ``pi/360`` for 360/361 beams, else the
      ``laser_front_laser_resolution`` PARAM (degrees) or ``pi / (2*(n//2))`` (a 180 deg fan).
      Laser mount offset PARAMs are not applied (the pose is taken as the laser's).
    * ``ROBOTLASER1/2 laser_type start_angle fov resolution max_range accuracy remission_mode
      num_readings ranges... num_remissions remissions... laser_x laser_y laser_theta robot_x
      robot_y robot_theta tv rv forward_safety side_safety turn_axis``: the robot pose, beam i
      bearing ``start_angle + i*resolution`` plus the laser's mount (laser pose in the robot frame).
    * ``RAWLASER1..4`` (the same config and ranges, no pose): pose interpolated from ``ODOM``.

    Skipped on purpose (listed in :data:`CARMEN_IGNORED`): PARAM, COMMENT, SYNC, NEFF, TRUEPOS,
    GPS, IMU, bumper, velocity and remission messages, and the pose-less LASER3/LASER4 lines, plus
    ``#`` comment lines and blank lines. Any other message name is an error.

    Parameters
    ----------
    sensor : {"auto", "sonar", "laser"}
        Which ranges to read. ``"auto"``: SONAR lines if there are any, else laser lines. Of the
        laser families only one is used (ROBOTLASER, else FLASER/RLASER, else RAWLASER), since
        loggers often write the same scan in two of them.
    max_range : float, optional
        Readings at or beyond it are "no return". Default: sonar the ``robot_max_sonar`` PARAM
        or 10 m; ROBOTLASER/RAWLASER the largest ``max_range`` their lines state; FLASER/RLASER
        40 m (:data:`CARMEN_LASER_MAX_RANGE`), which drops the SICK no-return codes (80.99 m and
        81.83 m in the Freiburg and Intel logs) and the unreliable far tail beyond 40 m.
    min_range : float
        Readings at or below it are dropped too (zero sentinels). Default 0.05 m.
    """
    text, source = _read_text(path)
    return _parse_carmen(text, source, sensor=sensor, max_range=max_range, min_range=min_range)


def _read_text(path: str | os.PathLike[str]) -> tuple[str, str]:
    resolved = resolve_log(path)
    source = str(path)
    data = resolved.read_bytes()
    if data[:2] == _GZIP_MAGIC:
        data = _gunzip(data, source)
    if not data.strip():
        raise LogFormatError(source, "empty file")
    return _decode(data, source), source


def _parse_carmen(
    text: str,
    source: str,
    *,
    sensor: str = "auto",
    max_range: float | None = None,
    min_range: float = 0.05,
) -> SonarLog:
    if sensor not in ("auto", "sonar", "laser"):
        raise ValueError(f"sensor must be 'auto', 'sonar' or 'laser', got {sensor!r}")
    lines = text.split("\n")
    wanted = _CARMEN_SONAR | _CARMEN_OLD_LASER | _CARMEN_ROBOT_LASER | _CARMEN_RAW_LASER
    found: dict[str, list[int]] = {}
    params: dict[str, str] = {}
    for i, line in enumerate(lines):
        head = line.split(None, 1)
        if not head or head[0][0] == "#":
            continue
        word = head[0]
        if word in wanted or word == "ODOM":
            found.setdefault(word, []).append(i)
        elif word == "PARAM":
            fields = line.split()
            if len(fields) < 3:
                raise LogFormatError(source, "too few fields for PARAM: need name and value", i + 1)
            params[fields[1]] = fields[2]
        elif word not in CARMEN_IGNORED:
            raise LogFormatError(source, f"unknown CARMEN message {word[:40]!r}", i + 1)

    def have(family: frozenset[str]) -> list[str]:
        return sorted(name for name in family if name in found)

    if sensor == "sonar" or (sensor == "auto" and have(_CARMEN_SONAR)):
        families = have(_CARMEN_SONAR)
        if not families:
            raise LogFormatError(source, "no SONAR lines in the log")
    else:
        families = have(_CARMEN_ROBOT_LASER) or have(_CARMEN_OLD_LASER) or have(_CARMEN_RAW_LASER)
        if not families:
            what = "laser" if sensor == "laser" else "range"
            raise LogFormatError(
                source,
                f"no {what} messages in the log (SONAR, FLASER, RLASER, ROBOTLASER1/2, "
                "RAWLASER1-4)",
            )

    odom: tuple[FloatArray, FloatArray] | None = None

    def odometry() -> tuple[FloatArray, FloatArray]:
        nonlocal odom
        if odom is None:
            if "ODOM" not in found:
                raise LogFormatError(
                    source, f"{families[0]} lines need ODOM lines for their poses; there are none"
                )
            msgs = _carmen_bodies(lines, found["ODOM"], "ODOM", source, _width_odom)
            vals = np.concatenate([v for _, v in msgs.groups])
            idx = np.concatenate([i for i, _ in msgs.groups])
            vals = vals[np.argsort(idx, kind="stable")]
            odom = (vals[:, 6], vals[:, 0:3])
        return odom

    parts: list[_Readings] = []
    limits: list[float] = []
    beam_width = 0.0
    kind = "laser"
    for name in families:
        idx_lines = found[name]
        if name == "SONAR":
            kind = "sonar"
            msgs = _carmen_bodies(lines, idx_lines, name, source, _make_width_sonar(source))
            for k, (li, v) in enumerate(msgs.groups):
                n = int(v[0, 1])
                t = v[:, 2 + 4 * n]
                offs = v[:, 2 + n : 2 + 4 * n].reshape(-1, n, 3)
                pose = _interp_pose(*odometry(), t)
                parts.append(_flatten(li, t, pose, v[:, 2 : 2 + n], offs[:, :, 2], offs[:, :, :2]))
                if k == 0:
                    beam_width = float(v[0, 0])
            limits.append(_param_float(params, "robot_max_sonar") or CARMEN_SONAR_MAX_RANGE)
        elif name in _CARMEN_OLD_LASER:
            width = _make_width_old_laser(name, source)
            msgs = _carmen_bodies(lines, idx_lines, name, source, width)
            for li, v in msgs.groups:
                n = int(v[0, 0])
                res = _old_laser_resolution(n, params, rear=name == "RLASER")
                start = -math.pi / 2 + (math.pi if name == "RLASER" else 0.0)
                bearing = start + res * np.arange(n)
                parts.append(
                    _flatten(
                        li, v[:, n + 7], v[:, n + 1 : n + 4], v[:, 1 : 1 + n], bearing, np.zeros(2)
                    )
                )
            limits.append(CARMEN_LASER_MAX_RANGE)
        else:
            robot = name in _CARMEN_ROBOT_LASER
            width = _make_width_config_laser(name, 13 if robot else 2, source)
            msgs = _carmen_bodies(lines, idx_lines, name, source, width)
            for li, v in msgs.groups:
                n = int(v[0, 7])
                m = int(v[0, 8 + n])
                rest = 9 + n + m
                t = v[:, rest + (11 if robot else 0)]
                beams = v[:, 1:2] + v[:, 3:4] * np.arange(n)
                if robot:
                    laser, pose = v[:, rest : rest + 3], v[:, rest + 3 : rest + 6]
                    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
                    dx, dy = laser[:, 0] - pose[:, 0], laser[:, 1] - pose[:, 1]
                    mount = np.column_stack((c * dx + s * dy, -s * dx + c * dy))
                    offset = np.repeat(mount[:, None, :], n, axis=1)
                    beams = beams + (laser[:, 2] - pose[:, 2])[:, None]
                else:
                    pose = _interp_pose(*odometry(), t)
                    offset = np.zeros(2)
                parts.append(_flatten(li, t, pose, v[:, 8 : 8 + n], beams, offset))
                limits.append(float(v[:, 4].max()))
    if max_range is None:
        max_range = max(limits) if limits else CARMEN_LASER_MAX_RANGE
    return _assemble(
        parts, source, max_range=max_range, min_range=min_range, beam_width=beam_width, kind=kind
    )


def _assemble(
    parts: list[_Readings],
    source: str,
    *,
    max_range: float,
    min_range: float,
    beam_width: float,
    kind: str,
) -> SonarLog:
    """Concatenate reading groups in file-line order; scan ids count the messages."""
    if len(parts) == 1:
        r = parts[0]
    else:
        r = _Readings(*(np.concatenate([getattr(p, f) for p in parts]) for f in _READING_FIELDS))
    if r.line.size and np.any(np.diff(r.line) < 0):
        order = np.argsort(r.line, kind="stable")
        r = _Readings(*(getattr(r, f)[order] for f in _READING_FIELDS))
    if r.line.size:
        scan = np.concatenate(([0], np.cumsum(np.diff(r.line) != 0))).astype(np.int64)
    else:
        scan = np.zeros(0, dtype=np.int64)
    return SonarLog(
        time=np.ascontiguousarray(r.time),
        scan=scan,
        transducer=np.ascontiguousarray(r.transducer),
        pose=np.ascontiguousarray(r.pose),
        range=np.ascontiguousarray(r.range),
        bearing=np.ascontiguousarray(r.bearing),
        offset=np.ascontiguousarray(r.offset),
        max_range=float(max_range),
        min_range=float(min_range),
        beam_width=float(beam_width),
        source=source,
        kind=kind,
    )


_READING_FIELDS = ("line", "time", "transducer", "pose", "range", "bearing", "offset")


# --- ROS bags (read by hecmap.bags) -------------------------------------------------------------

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


def load_bag(
    path: str | os.PathLike[str],
    *,
    max_range: float | None = None,
    min_range: float | None = None,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
    odom_topic: str | None = None,
    range_bearings: dict[str, float] | None = None,
    sync: str = "interpolate",
    source: str = "",
) -> SonarLog:
    """Load a ROS 1 or ROS 2 bag: :func:`hecmap.bags.load_bag` (its docstring lists the message
    types and layouts read). ``odom_topic`` is the older name of ``pose_topic``.

    Among them, the Crazyflie multiranger RawData layout: each ranger message is one ring reading
    of 4 beams (raw[0:4] = right, front, left, back at -90, 0, 90, 180 deg); the heading is the yaw
    of its quaternion (raw[5:9] = qx qy qz qw), the position comes from ``state_xyzv``
    (raw[0:2]). ``kind="sonar"``, beam width 27 deg (VL53L1x), default ``max_range`` 3.5 m (the
    rangers are trusted to about 2 m; readings of 4 m and more are spurious), ``min_range``
    0.05 m.

    Raises
    ------
    LogFormatError
        An unreadable bag, or one with none of those topics (the message lists what it has).
    """
    from hecmap.bags import load_bag as read_bag

    if odom_topic is not None and pose_topic is not None and odom_topic != pose_topic:
        raise ValueError("give pose_topic or its older name odom_topic, not both")
    return read_bag(
        path,
        scan_topic=scan_topic,
        pose_topic=pose_topic if pose_topic is not None else odom_topic,
        max_range=max_range,
        min_range=min_range,
        range_bearings=range_bearings,
        sync=sync,
        source=source,
    )


# --- sonar emulation ------------------------------------------------------------------------------


def ring_bearings(transducers: int) -> FloatArray:
    """Bearings (rad) of a ring of ``transducers`` evenly spaced over 360 deg, the first ahead."""
    return 2.0 * math.pi * np.arange(transducers, dtype=np.float64) / transducers


def emulate_sonar(
    log: SonarLog,
    transducers: int = 16,
    beam_width_deg: float = 25.0,
    max_range: float | None = None,
    *,
    chunk: int = 1 << 17,
) -> SonarLog:
    """Turn a laser log into the sonar-ring log a ring at the robot's centre would have recorded.

    For every scan and every transducer ``k`` (bearing ``2*pi*k/transducers``, the ring of
    :func:`ring_bearings`), the laser beams whose end point (seen from the robot's centre) lies
    inside the transducer's cone of full width ``beam_width_deg`` are collected; the emulated range
    is the smallest of their valid ranges, placed on the transducer axis, as a wide-beam sonar
    reports the nearest echo. A cone holding beams but no valid return gets ``max_range``
    (no return); a cone no laser beam falls into (behind a 180 deg laser) gives no reading.

    Parameters
    ----------
    log : SonarLog
        Usually ``kind="laser"``; valid readings are those of :meth:`SonarLog.valid`.
    transducers : int
        Ring size; 16 (22.5 deg apart) like the Nomad 200's ring.
    beam_width_deg : float
        Full cone angle in degrees; 25 by default, a Polaroid transducer's main lobe.
    max_range : float, optional
        Range of the emulated sonar; laser returns at or beyond it count as no return. Default:
        the input log's ``max_range``.
    chunk : int
        Readings processed per vectorized batch (memory ~ ``chunk * transducers * 9`` bytes).

    Returns
    -------
    SonarLog
        ``kind="sonar"``, one reading per (scan, covered transducer), the pose and time of the
        scan's first reading, zero mount offsets, ``beam_width = radians(beam_width_deg)``.
    """
    if int(transducers) != transducers or transducers < 1:
        raise ValueError(f"transducers must be a positive integer, got {transducers!r}")
    if not (0.0 < beam_width_deg <= 360.0):
        raise ValueError(f"beam_width_deg must be in (0, 360], got {beam_width_deg!r}")
    limit = float(log.max_range if max_range is None else max_range)
    if not limit > 0.0:
        raise ValueError(f"max_range must be positive, got {max_range!r}")
    transducers = int(transducers)
    half = math.radians(beam_width_deg) / 2.0
    ring = ring_bearings(transducers)

    order = np.argsort(log.scan, kind="stable") if np.any(np.diff(log.scan) < 0) else None
    scan = log.scan if order is None else log.scan[order]

    def take(a: npt.NDArray[Any]) -> npt.NDArray[Any]:
        return a if order is None else a[order]

    rng, bearing, offset = take(log.range), take(log.bearing), take(log.offset)
    ok = np.isfinite(rng) & (rng > log.min_range) & (rng < log.max_range) & (rng < limit)
    ex = offset[:, 0] + np.where(ok, rng, 1.0) * np.cos(bearing)
    ey = offset[:, 1] + np.where(ok, rng, 1.0) * np.sin(bearing)
    direction = np.where(ok, np.arctan2(ey, ex), bearing)
    dist = np.where(ok, np.hypot(ex, ey), np.inf)
    dist = np.where(dist < limit, dist, np.inf)

    n = scan.size
    if n:
        starts = np.flatnonzero(np.concatenate(([True], scan[1:] != scan[:-1])))
    else:
        starts = np.zeros(0, dtype=np.int64)
    scan_of = np.cumsum(np.concatenate(([False], scan[1:] != scan[:-1]))) if n else starts
    best = np.full(starts.size * transducers, np.inf)
    covered = np.zeros(starts.size * transducers, dtype=bool)
    # A beam lies in the cones of the transducers within half a beam width of it: at most
    # ceil(width / spacing) + 1 of them, found around the nearest ring bearing.
    spacing = 2.0 * math.pi / transducers
    reach = math.ceil(half / spacing)
    nearest = np.rint(direction / spacing).astype(np.int64)
    for r0 in range(0, n, chunk):
        r1 = min(n, r0 + chunk)
        for step in range(-reach, reach + 1):
            k = np.mod(nearest[r0:r1] + step, transducers)
            off = direction[r0:r1] - ring[k]
            off = np.remainder(off + math.pi, 2.0 * math.pi) - math.pi
            inside = np.abs(off) <= half
            key = scan_of[r0:r1][inside] * transducers + k[inside]
            covered[key] = True
            np.minimum.at(best, key, dist[r0:r1][inside])
    covered = covered.reshape(starts.size, transducers)
    best = best.reshape(starts.size, transducers)

    keep_scan, keep_k = np.nonzero(covered)
    out_range = best[keep_scan, keep_k]
    out_range[~np.isfinite(out_range)] = limit
    first = starts[keep_scan]
    return SonarLog(
        time=np.ascontiguousarray(take(log.time)[first], dtype=np.float64),
        scan=np.ascontiguousarray(scan[first], dtype=np.int64),
        transducer=keep_k.astype(np.int64),
        pose=np.ascontiguousarray(take(log.pose)[first], dtype=np.float64),
        range=out_range,
        bearing=ring[keep_k],
        offset=np.zeros((keep_k.size, 2)),
        max_range=limit,
        min_range=log.min_range,
        beam_width=math.radians(beam_width_deg),
        source=f"{log.source} [sonar emulated: {transducers} x {beam_width_deg:g} deg]",
        kind="sonar",
    )
