"""Point files: plain ``x y`` (or ``x,y``) text, one point per line, read as a points log.

``#`` starts a comment, blank lines are skipped and one non-numeric header line (``x,y``) is
allowed; the result is a ``kind="points"`` log (:func:`hecmap.log.points_log`) whose
:meth:`~hecmap.log.SonarLog.points` are the file's points, exactly.
"""

from __future__ import annotations

import numpy as np

from hecmap.errors import LogFormatError
from hecmap.io._reader import LogFile, LogReader
from hecmap.io._text import convert_rows, first_lines, require_finite, to_float
from hecmap.log import SonarLog, points_log

__all__ = ["READER"]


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
        if not seen_data and not header_used and all(to_float(p) is None for p in parts):
            header_used = True  # a column-name line such as "x,y"
            continue
        seen_data = True
        rows.append(parts)
        numbers.append(k + 1)
    if not rows:
        raise LogFormatError(source, "no points in the file")
    table = convert_rows(rows, numbers, 2, source)
    require_finite(table.values, table.line_numbers, source)
    return points_log(table.values, source=source)


def _points_fast(lines: list[str], source: str) -> SonarLog | None:
    """One numpy.loadtxt call for a file of only ``x y`` lines (after an optional header)."""
    while lines and not lines[-1].strip():
        lines = lines[:-1]
    if not lines:
        return None
    head = lines[0].replace(",", " ").split()
    if len(head) == 2 and to_float(head[0]) is None and to_float(head[1]) is None:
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


def _looks_like_points(head: bytes) -> bool:
    """First data line is two numbers, or two words (a column-name header such as ``x,y``)."""
    for line in first_lines(head):
        parts = line.split("#", 1)[0].replace(",", " ").split()
        if parts:
            numbers = [to_float(p) is not None for p in parts]
            return len(parts) == 2 and (all(numbers) or not any(numbers))
    return False


def _read(file: LogFile, max_range: float | None) -> SonarLog:
    """The point-file reader: points have no range, so ``max_range`` is not used."""
    return _parse_points(file.text(), file.source)


READER = LogReader(
    "points", (".txt", ".csv", ".xy", ".pts", ".xyz"), _read, sniff=_looks_like_points
)
