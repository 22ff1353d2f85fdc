"""CARMEN logs (``.log``/``.clf``, plain or gzip-compressed): sonar rings and laser scans.

Each line is one message, ``NAME contents ipc_timestamp ipc_hostname logger_timestamp``.
:func:`load_carmen` reads the messages that carry ranges (SONAR, FLASER/RLASER, ROBOTLASER1/2,
RAWLASER1-4), gives pose-less lines a pose interpolated from ODOM, and skips the known messages
that carry none; the layouts read are listed in ``docs/formats.md``. Lines of one message type
and width are parsed with one :func:`numpy.loadtxt` call; only a fault sends the reader back
over the lines to name the bad one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hecmap import se2
from hecmap.errors import LogFormatError
from hecmap.io._messages import Readings, assemble, flatten
from hecmap.io._reader import LogFile, LogReader, open_log
from hecmap.io._text import NUMBER, first_word, to_float
from hecmap.log import SonarLog

__all__ = [
    "CARMEN_IGNORED",
    "CARMEN_LASER_MAX_RANGE",
    "CARMEN_SONAR_MAX_RANGE",
    "READER",
    "load_carmen",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
#: ``width(body, line) -> (number count, description)`` for one CARMEN message body.
WidthFn = Callable[[str, int], tuple[int, str]]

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
        if not NUMBER.match(token):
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
                if len(body.split()) != expected or not all(NUMBER.match(t) for t in body.split()):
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


def _param_float(params: dict[str, str], name: str) -> float | None:
    value = params.get(name)
    if value is None:
        return None
    number = to_float(value)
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

    Reads SONAR, FLASER/RLASER, ROBOTLASER1/2 and RAWLASER1-4 lines (the last two families'
    poses, and SONAR's, interpolated in time from ODOM); skips the messages listed in
    :data:`CARMEN_IGNORED`, ``#`` comments and blank lines; any other message is an error. The
    layouts and bearing conventions are in ``docs/formats.md`` (CARMEN logs).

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
    file = open_log(path)
    return _parse_carmen(
        file.text(), file.source, sensor=sensor, max_range=max_range, min_range=min_range
    )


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

    parts: list[Readings] = []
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
                pose = se2.interpolate_poses(*odometry(), t)
                parts.append(flatten(li, t, pose, v[:, 2 : 2 + n], offs[:, :, 2], offs[:, :, :2]))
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
                    flatten(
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
                    mount = se2.between(pose, laser)[:, :2]  # the laser in the robot frame
                    offset = np.repeat(mount[:, None, :], n, axis=1)
                    beams = beams + (laser[:, 2] - pose[:, 2])[:, None]
                else:
                    pose = se2.interpolate_poses(*odometry(), t)
                    offset = np.zeros(2)
                parts.append(flatten(li, t, pose, v[:, 8 : 8 + n], beams, offset))
                limits.append(float(v[:, 4].max()))
    if max_range is None:
        max_range = max(limits) if limits else CARMEN_LASER_MAX_RANGE
    return assemble(
        parts, source, max_range=max_range, min_range=min_range, beam_width=beam_width, kind=kind
    )


def _read(file: LogFile, max_range: float | None) -> SonarLog:
    return _parse_carmen(file.text(), file.source, max_range=max_range)


def _sniff(head: bytes) -> bool:
    """The first word of the first data line is a CARMEN message name."""
    return first_word(head) in _CARMEN_MESSAGES


READER = LogReader("carmen", (".log", ".clf", ".carmen"), _read, sniff=_sniff)
