"""The native text log: hecmap's own format, an exact round trip of a :class:`SonarLog`.

One reading per line after a ``# hecmap-log 1`` magic line and a ``# key value`` header, numbers in
Python's shortest round-trip form, so :func:`save_log` then ``load_log`` gives back exactly the
arrays that were saved (the format is specified in ``docs/formats.md``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from hecmap._atomic import atomic_write
from hecmap.errors import LogFormatError
from hecmap.io._reader import LogFile, LogReader
from hecmap.io._text import Table, integer_column, numeric_table, require_finite
from hecmap.log import KINDS, SonarLog

__all__ = ["NATIVE_MAGIC", "READER", "save_log"]

#: First line of every native log.
NATIVE_MAGIC = "# hecmap-log 1"
_NATIVE_PREFIX = "# hecmap-log"
_NATIVE_COLUMNS = "time scan transducer x y theta range bearing offset_x offset_y"
_NATIVE_KEYS = ("kind", "source", "max_range", "min_range", "beam_width")


def _check_saveable(log: SonarLog) -> None:
    if log.kind not in KINDS:
        raise ValueError(f"SonarLog.kind must be one of {', '.join(KINDS)}, got {log.kind!r}")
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
    """Write ``log`` in the native text format, atomically (``docs/formats.md``).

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
    if kind not in KINDS:
        line = int(meta["kind@"])
        raise LogFormatError(source, f"kind must be one of {', '.join(KINDS)}, got {kind!r}", line)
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
    require_finite(data.values[:, finite_cols], data.line_numbers, source)
    scan = integer_column(data.values[:, 1], data.line_numbers, "scan", source)
    trans = integer_column(data.values[:, 2], data.line_numbers, "transducer", source)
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


def _native_rows(lines: list[str], *, first_line: int, source: str) -> Table:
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
            return Table(values, numbers)
    return numeric_table(lines, first_line=first_line, columns=10, source=source, comment="#")


def _read(file: LogFile, max_range: float | None) -> SonarLog:
    """The native reader: the file records its own ranges, so ``max_range`` is not used."""
    return _parse_native(file.text(), file.source)


#: Any file starting with the magic prefix is native (another version gets a clear error).
READER = LogReader("native", (), _read, magic=_NATIVE_PREFIX.encode())
