"""Sonar rings: their geometry, and the sonar log a laser log would have been.

A sonar ring is ``n`` transducers spaced evenly over 360 degrees, the first looking ahead, each
with a wide beam cone. A wide-beam sonar reports the *nearest* echo inside its cone but the point
is plotted on the beam *axis*, which is what smears walls into the arcs HEC maps are built for;
:func:`emulate_sonar` makes those arcs from a laser log the same way.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap import se2
from hecmap.log import SonarLog

__all__ = ["emulate_sonar", "ring_bearings"]

FloatArray = npt.NDArray[np.float64]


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
            off = se2.angle_diff(direction[r0:r1], ring[k])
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
