"""Test doubles shared by several test modules."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hecmap.logs import SonarLog
from hecmap.nodes import Nodes


def map_of(means: npt.ArrayLike, covs: npt.ArrayLike) -> Nodes:
    """A map of the given nodes (K, d) and (K, d, d), each holding 50 points."""
    m = np.asarray(means, dtype=float)
    return Nodes(m, np.asarray(covs, dtype=float), np.full(len(m), 50, dtype=np.int64))


def scan_log(
    ranges: npt.ArrayLike,
    bearings: npt.ArrayLike,
    *,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    beam_deg: float = 25.0,
    max_range: float = 6.0,
    offset: tuple[float, float] = (0.0, 0.0),
) -> SonarLog:
    """One scan of readings ``ranges`` at ``bearings`` (N,) from ``pose``, every transducer at
    ``offset``: a sonar log, or a laser log when ``beam_deg`` is 0."""
    r = np.asarray(ranges, dtype=np.float64)
    n = len(r)
    return SonarLog(
        time=np.zeros(n),
        scan=np.zeros(n, dtype=np.int64),
        transducer=np.arange(n, dtype=np.int64),
        pose=np.tile(np.asarray(pose, dtype=np.float64), (n, 1)),
        range=r,
        bearing=np.asarray(bearings, dtype=np.float64),
        offset=np.tile(np.asarray(offset, dtype=np.float64), (n, 1)),
        max_range=max_range,
        beam_width=np.radians(beam_deg),
        kind="sonar" if beam_deg > 0 else "laser",
    )
