"""Text helpers the line-based readers share: strict numbers, line-numbered tables, UTF-8.

A reader parses in bulk (one numpy conversion of all tokens) and, only when that fails, walks the
lines again to name the first bad one, so a good file costs one pass and a bad one still gets an
error naming its line.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hecmap.errors import LogFormatError

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: What the text readers accept as a number: plain decimal notation, inf, infinity, nan.
NUMBER = re.compile(
    r"[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf|infinity|nan)\Z", re.IGNORECASE
)
#: Lines a reader's sniff looks at for its first data line.
SNIFF_LINES = 200


def decode(data: bytes, source: str) -> str:
    """``data`` as UTF-8 text, or a :class:`LogFormatError` naming the first bad line."""
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise LogFormatError(
            source, "not UTF-8 text (wrong encoding or a binary file)", line
        ) from None


def first_lines(head: bytes | str) -> list[str]:
    """The first :data:`SNIFF_LINES` lines of a file's head, for sniffing (bad bytes replaced)."""
    text = head if isinstance(head, str) else head.decode("utf-8", errors="replace")
    return text.split("\n", SNIFF_LINES)[:SNIFF_LINES]


def first_word(head: bytes | str) -> str:
    """The first word of the first line that is not blank and not a ``#`` comment."""
    for line in first_lines(head):
        parts = line.split()
        if parts and not parts[0].startswith("#"):
            return parts[0]
    return ""


@dataclass(frozen=True)
class Table:
    """Numbers parsed from text lines, each row remembering the line it came from."""

    values: FloatArray  # (N, columns)
    line_numbers: IntArray  # (N,) 1-based line of each row


def to_float(token: str) -> float | None:
    """The token as a float if it is a plain decimal number (or inf/nan), else None."""
    if not NUMBER.match(token):
        return None
    return float(token)


def numeric_table(
    lines: Sequence[str], *, first_line: int, columns: int, source: str, comment: str | None
) -> Table:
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
    return convert_rows(rows, numbers, columns, source)


def convert_rows(rows: list[list[str]], numbers: list[int], columns: int, source: str) -> Table:
    """Rows of number strings -> float table, or a LogFormatError naming the first bad token."""
    line_numbers = np.asarray(numbers, dtype=np.int64)
    if not rows:
        return Table(np.empty((0, columns), dtype=np.float64), line_numbers)
    try:
        values = np.array(rows, dtype=np.float64)
    except Exception:  # any failure: find and name the bad token below
        values = None
    if values is None or values.shape != (len(rows), columns):
        for parts, ln in zip(rows, numbers, strict=True):
            for token in parts:
                if not NUMBER.match(token):
                    raise LogFormatError(source, f"not a number: {token[:40]!r}", ln) from None
        raise LogFormatError(source, "unreadable numbers", numbers[0])
    return Table(values, line_numbers)


def require_finite(values: FloatArray, line_numbers: IntArray, source: str) -> None:
    """Raise a :class:`LogFormatError` naming the first line holding a NaN or an infinity."""
    ok = np.isfinite(values)
    if not ok.all():
        row = int(np.argmax(~ok.all(axis=1)))
        raise LogFormatError(source, "non-finite value (nan or inf)", int(line_numbers[row]))


def integer_column(values: FloatArray, line_numbers: IntArray, name: str, source: str) -> IntArray:
    """The column as int64 indices, or a :class:`LogFormatError` naming the first line whose
    value is not a whole number in ``[0, 2**53]``."""
    bad = ~((values >= 0) & (values <= 2.0**53) & (np.floor(values) == values))
    if bad.any():
        k = int(np.argmax(bad))
        raise LogFormatError(
            source, f"{name} index must be a non-negative integer", int(line_numbers[k])
        )
    return values.astype(np.int64)
