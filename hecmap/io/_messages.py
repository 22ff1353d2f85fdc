"""Range messages to a :class:`SonarLog`: the step the message-based readers share.

A CARMEN line or a ROS message holds one scan: a time, a pose, ``n`` ranges and each beam's
bearing and mount. :func:`flatten` turns a group of such messages into flat per-reading arrays
(remembering each reading's message, the ``line``), and :func:`assemble` puts the groups back in
message order as one log whose scan ids count the messages.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import numpy.typing as npt

from hecmap.log import SonarLog

__all__ = ["Readings", "assemble", "flatten"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass
class Readings:
    """Flat per-reading arrays of one message group, plus the file line of each reading."""

    line: IntArray
    time: FloatArray
    transducer: IntArray
    pose: FloatArray
    range: FloatArray
    bearing: FloatArray
    offset: FloatArray


def flatten(
    line_idx: IntArray,
    time: FloatArray,
    pose: FloatArray,
    ranges: FloatArray,
    bearing: FloatArray,
    offset: FloatArray,
) -> Readings:
    """Per-message arrays (M,), (M,3), (M,n) and per-beam (M,n) or (n,) -> flat readings."""
    m, n = ranges.shape
    bearing = np.broadcast_to(bearing, (m, n))
    offset = np.broadcast_to(offset, (m, n, 2))
    return Readings(
        line=np.repeat(line_idx, n),
        time=np.repeat(time, n),
        transducer=np.tile(np.arange(n, dtype=np.int64), m),
        pose=np.repeat(pose, n, axis=0),
        range=ranges.reshape(-1),
        bearing=bearing.reshape(-1).astype(np.float64),
        offset=offset.reshape(-1, 2).astype(np.float64),
    )


_FIELDS = tuple(f.name for f in fields(Readings))


def assemble(
    parts: list[Readings],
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
        r = Readings(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))
    if r.line.size and np.any(np.diff(r.line) < 0):
        order = np.argsort(r.line, kind="stable")
        r = Readings(*(getattr(r, f)[order] for f in _FIELDS))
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
