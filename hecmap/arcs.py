"""Arc carving: each wide-beam sonar return placed where its echo can have come from.

A wide-beam sonar reports the range ``r`` of the *nearest* echo inside its cone, and a log
plots it on the beam axis. The echo came from somewhere on the arc of radius ``r`` across the
cone; for a wall seen obliquely that is the point where the arc touches the wall, and the axis
point lies in front of the wall (by ``r (1/cos a - 1)`` for a wall at ``a`` from square, if no
other surface is nearer). Maps fitted to axis points put wall nodes on the free side of the
walls, where the planner's robot would want to be.

*Arc carving* (Konolige 1997, "Improved occupancy grids for map building"; MURIEL) uses the
other readings to say which part of the arc is possible: a point that another reading's cone
saw through (inside its swept, free sector, nearer than its range) cannot have echoed. Here
each return's arc is sampled at ``samples`` bearings across the cone and every sample gets its
depth in the log's explored space (:func:`hecmap.explored.swept_area`, the union of the
readings' free fans; signed distance to its edge, negative outside). The echo lies among the
least contradicted samples, those within ``tolerance`` of the shallowest (or outside the seen
space): of their runs along the arc, the one nearest the axis is kept and the return placed at
its centre, at the measured range. A reading whose whole arc is equally possible (a wall seen
squarely, or a reading no other cone crossed) stays on its axis, and so do laser rays and
point files (no beam width: nothing to carve).

The explored space includes the reading's own fan, but the arc is that fan's rim (depth 0), so
it carves nothing of its own; ``tolerance`` absorbs the other fans' range noise and the
explored polygon's simplification (a few centimetres). The seen space defaults to the log's
fans not stopped at any map: a fan that passed through a wall met edge-on (no echo) counts that
wall as seen free and can carve true returns on it; give ``seen`` (e.g. a map's explored space)
to carve against something better. The cost is one explored-space union and one nearest-edge
query per sample (an STRtree of the edge's segments): linear in readings (times ``samples``), no
loop over readings.

A map fitted on carved returns expects carved scans: :func:`carved_scan` carves a window of
readings against its own fans, or, placed at a pose, against a map's explored space, and
:func:`localize_window` climbs with both in turn. A scan left on the axis lies ~0.1 m in front
of such a map's walls (measured in ``benchmarks/bench_arcs.py``). Such a map records it
(:func:`fitted_on_carved`), and the tracker (:mod:`hecmap.tracking`) then carves each window
against its own fans.

Carving is the default for wide beams (:func:`carves_by_default`: a beam of at least
:data:`MIN_BEAM_WIDTH`, which the emulated sonar of a laser log, the bundled environments and
real sonar and ranger rings carry); :func:`training_points` gives the points a map of a log is
fitted on and :func:`record_returns` marks the map, which ``hecmap train`` and the inspector
both use (``carve=False`` keeps the axis).

Arcs are 2-D sensing: a cone in the plane and its circular arc. A 3-D sonar would carve
spherical caps against a swept volume; nothing here generalizes to ``d`` dimensions, and
:func:`carved_points` only takes the planar logs :class:`hecmap.log.SonarLog` holds.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely

from hecmap import se2
from hecmap.explored import Region, explored_space, sectors, swept_area
from hecmap.log import Scan, SonarLog

if TYPE_CHECKING:
    from hecmap.localize import Climb, LocalizeResult

__all__ = [
    "MIN_BEAM_WIDTH",
    "SAMPLES",
    "TOLERANCE",
    "arc_depths",
    "arc_shifts",
    "carved_at",
    "carved_log",
    "carved_points",
    "carved_scan",
    "carves",
    "carves_by_default",
    "fitted_on_carved",
    "localize_window",
    "record_returns",
    "training_points",
]

FloatArray = npt.NDArray[np.float64]

#: Bearings sampled across a cone (odd, so the axis is one of them): 13 across 25 degrees is
#: about 2 degrees apart, finer than the simulator's 9 sub-rays; at 3 m a sample step is 0.1 m
#: along the arc and 2 mm off it at the touching point.
SAMPLES = 13
#: Samples this much deeper in the seen space than the shallowest still count as possible
#: (metres): range noise of the other readings (1 cm + 1 % of the range on the bundled logs)
#: and the explored polygon's 2 cm simplification.
TOLERANCE = 0.02
#: Arc samples measured per batch (their shapely points take ~100 bytes each).
CHUNK = 1 << 18
#: An explored space's edge of at most this many vertices is measured without a tree.
SMALL_EDGE = 300
#: The attribute a model fitted on carved returns carries, set to ``"carved"``
#: (:func:`record_returns` sets it, ``"axis"`` otherwise; a map file keeps it, and ``load_map``
#: also sets it from the file's ``extra.returns`` note).
RETURNS = "returns_"
#: Beams at least this wide (radians, full cone) are carved by default. Narrower, the arc is
#: nearly a point: a wall met anywhere inside a 5° cone lies at most ``1/cos(2.5°) - 1``, under
#: 0.1 %, of the range behind the axis point (5 mm at 5 m, within :data:`TOLERANCE`), while a
#: 25° sonar cone leaves up to 2.4 % (12 cm at 5 m). Lasers carry no width (0) at all.
MIN_BEAM_WIDTH = math.radians(5.0)


def fitted_on_carved(map: Any) -> bool:
    """Whether ``map`` records that it was fitted on carved returns (its ``returns_`` is
    ``"carved"``). Maps without the record (``Nodes``, grids, point maps, scorers, a model
    fitted on carved points without setting it) are axis maps: they expect returns on the beam
    axis."""
    return getattr(map, RETURNS, None) == "carved"


def carves_by_default(log: SonarLog) -> bool:
    """Whether a map of ``log`` is fitted on carved returns by default: a wide-beam log (its
    ``beam_width`` at least :data:`MIN_BEAM_WIDTH`) that is not a point file."""
    return log.kind != "points" and float(log.beam_width) >= MIN_BEAM_WIDTH


def carves(log: SonarLog, carve: bool | None = None) -> bool:
    """Whether a map of ``log`` is fitted on carved returns: ``carve`` None (the default) for a
    wide-beam log (:func:`carves_by_default`), True for any log with a beam width (not a point
    file; laser rays have none), False never."""
    if log.kind == "points" or float(log.beam_width) <= 0.0:
        return False
    return carves_by_default(log) if carve is None else bool(carve)


def training_points(
    log: SonarLog, carve: bool | None = None, seen: Region | None = None
) -> tuple[FloatArray, bool]:
    """The world points (M, 2) a map of ``log`` is fitted on, and whether they are carved.

    ``carve`` None (the default) carves wide-beam logs (:func:`carves_by_default`); True carves
    any log with a beam width (not a point file; laser rays have none), False keeps every
    return on its beam axis (``log.points()``). Carving is :func:`carved_points` against
    ``seen`` (default the log's own uncut fans). Rows are those of ``log.points()`` either way.
    """
    if not carves(log, carve):
        return log.points(), False
    return carved_points(log, seen), True


def record_returns(map: Any, carved: bool) -> Any:
    """Record on a model whether it was fitted on carved returns: its ``returns_`` (what
    :func:`fitted_on_carved` reads and a map file keeps) ``"carved"`` or ``"axis"``; returns
    ``map``."""
    setattr(map, RETURNS, "carved" if carved else "axis")
    return map


def arc_depths(
    pose: npt.ArrayLike,
    rng: npt.ArrayLike,
    bearing: npt.ArrayLike,
    offset: npt.ArrayLike,
    width: float,
    seen: Region,
    samples: int = SAMPLES,
) -> tuple[FloatArray, FloatArray]:
    """Each reading's arc samples (N, samples, 2) and their depths (N, samples) in ``seen``.

    ``pose`` (N, 3), ``rng`` (N,), ``bearing`` (N,) and ``offset`` (N, 2) as in a
    :class:`~hecmap.log.SonarLog`; ``width`` the full cone angle (radians). Sample ``k`` lies at
    ``bearing + width * (k / (samples - 1) - 1/2)``, at the reading's range. The depth is the
    distance to the edge of ``seen``, positive inside it (seen free) and negative outside.
    """
    if int(samples) != samples or samples < 1 or samples % 2 == 0:
        raise ValueError(f"samples must be a positive odd integer, got {samples!r}")
    if seen.is_empty:
        raise ValueError("the seen space is empty: there is nothing to carve against")
    arcs = sectors(pose, rng, bearing, offset, width, int(samples))[:, 1:, :]
    flat = arcs.reshape(-1, 2)
    edge = seen.boundary
    tree = None
    if shapely.get_num_coordinates(edge) > SMALL_EDGE:
        # A long edge as its segments in an STRtree: a nearest-segment query per sample is
        # logarithmic in the edge's vertices (GEOS's distance to the whole edge is linear: 2.4x
        # slower on fr079's log); a short one (a tracking window's) is measured directly.
        xy, part = shapely.get_coordinates(shapely.get_parts(edge), return_index=True)
        same = part[1:] == part[:-1]
        tree = shapely.STRtree(shapely.linestrings(np.stack([xy[:-1][same], xy[1:][same]], 1)))
    else:
        shapely.prepare(edge)
    shapely.prepare(seen)
    depth = np.empty(len(flat))
    for c0 in range(0, len(flat), CHUNK):  # shapely points are objects: a bounded batch at once
        batch = flat[c0 : c0 + CHUNK]
        points = shapely.points(batch)
        if tree is None:
            out = shapely.distance(edge, points)
        else:
            (which, _), dist = tree.query_nearest(points, return_distance=True, all_matches=False)
            out = np.empty(len(batch))
            out[which] = dist
        inside = shapely.contains_xy(seen, batch[:, 0], batch[:, 1])
        depth[c0 : c0 + CHUNK] = np.where(inside, out, -out)
    return arcs, depth.reshape(arcs.shape[:2])


def arc_shifts(
    pose: npt.ArrayLike,
    rng: npt.ArrayLike,
    bearing: npt.ArrayLike,
    offset: npt.ArrayLike,
    width: float,
    seen: Region,
    *,
    samples: int = SAMPLES,
    tolerance: float = TOLERANCE,
) -> FloatArray:
    """How far (radians, within ``±width/2``) each reading's return moves from its axis along
    its arc: to the centre of the run of possible samples nearest the axis (module notes).

    Readings as in :func:`arc_depths`, all of them returns (no max-range readings).
    """
    if not (np.isfinite(tolerance) and tolerance >= 0.0):
        raise ValueError(f"tolerance must be a non-negative number of metres, got {tolerance!r}")
    _, depth = arc_depths(pose, rng, bearing, offset, width, seen, samples)
    k = depth.shape[1]
    if k == 1:
        return np.zeros(depth.shape[0])
    idx = np.arange(k)
    possible = depth <= (np.maximum(depth.min(axis=1), 0.0) + tolerance)[:, None]
    # The possible run nearest the axis: its nearest sample, then the impossible samples that
    # bound the run on either side.
    near = np.where(possible, np.abs(idx - k // 2), k).argmin(axis=1)
    blocked = ~possible
    lo = np.where(blocked & (idx < near[:, None]), idx, -1).max(axis=1) + 1
    hi = np.where(blocked & (idx > near[:, None]), idx, k).min(axis=1) - 1
    return np.asarray(width * (0.5 * (lo + hi) / (k - 1) - 0.5), dtype=np.float64)


def carved_log(
    log: SonarLog,
    seen: Region | None = None,
    *,
    samples: int = SAMPLES,
    tolerance: float = TOLERANCE,
) -> SonarLog:
    """``log`` with every return's bearing moved along its arc to where the other readings leave
    its echo possible (module notes); ranges, poses and every other field unchanged, so
    ``carved_log(log).points()`` are the carved points, row for row those of ``log.points()``.

    ``seen`` is the space the log's readings saw free; default
    :func:`hecmap.explored.swept_area` of ``log`` (its fans not stopped at any map). Logs without
    a beam width (laser, point files) and logs with no explored space come back unchanged.
    """
    width = float(log.beam_width)
    if width <= 0.0 or log.kind == "points":
        return log
    if seen is None:
        seen = swept_area(log)
    keep = log.valid()
    if seen is None or seen.is_empty or not np.any(keep):
        return log
    shift = arc_shifts(
        log.pose[keep],
        log.range[keep],
        log.bearing[keep],
        log.offset[keep],
        width,
        seen,
        samples=samples,
        tolerance=tolerance,
    )
    bearing = log.bearing.astype(np.float64, copy=True)
    bearing[keep] += shift
    return replace(log, bearing=bearing)


def carved_points(
    log: SonarLog,
    seen: Region | None = None,
    *,
    samples: int = SAMPLES,
    tolerance: float = TOLERANCE,
) -> FloatArray:
    """World points (M, 2) of a log's valid readings placed on their arcs:
    ``carved_log(log, seen, ...).points()``."""
    return carved_log(log, seen, samples=samples, tolerance=tolerance).points()


def carved_scan(
    window: SonarLog,
    seen: Region | None = None,
    at: npt.ArrayLike | None = None,
    *,
    samples: int = SAMPLES,
    tolerance: float = TOLERANCE,
) -> Scan:
    """The returns of ``window`` (a few ring readings) carved, as a :class:`~hecmap.log.Scan` in
    the robot frame of its first reading (``Scan.pose`` that reading's logged pose).

    By default the window is carved against its own swept space (what
    ``scan_from_log(..., carve=True)`` gives). With ``at``, the first reading's pose in the frame
    of ``seen`` (a map's explored space; ``at`` e.g. a localization result), the window's readings
    are placed there and carved against ``seen``: the map saw free what the window's few fans did
    not, so its returns land closer to where the map's carved returns are.
    """
    if len(window) == 0:
        raise ValueError("the window has no readings")
    first = window.pose[0].astype(np.float64).copy()
    if at is None:
        return Scan(
            points=se2.world_to_robot(
                carved_points(window, seen, samples=samples, tolerance=tolerance), first
            ),
            pose=first,
            source=window.source,
        )
    here = np.asarray(at, dtype=np.float64).reshape(3)
    local = replace(window, pose=se2.between(first, window.pose))
    pts = carved_at(local, here, seen, samples=samples, tolerance=tolerance)
    return Scan(points=pts, pose=first, source=window.source)


def carved_at(
    local: SonarLog,
    at: npt.ArrayLike,
    seen: Region | None,
    *,
    own: bool = False,
    samples: int = SAMPLES,
    tolerance: float = TOLERANCE,
) -> FloatArray:
    """The returns of ``local`` (readings whose poses are in a robot frame) carved with that
    frame placed at ``at`` in the frame of ``seen`` (a map's explored space), as points in the
    robot frame: the second carving of :func:`localize_window` and of the tracker's windows.
    ``own`` adds the readings' own fans, placed at ``at``, to ``seen`` (None: their fans alone).
    """
    here = np.asarray(at, dtype=np.float64).reshape(3)
    placed = replace(local, pose=se2.compose(here, local.pose))
    if own and seen is not None:
        fans = swept_area(placed)
        if fans is not None and not fans.is_empty:
            seen = shapely.union(seen, fans)
    pts = carved_points(placed, seen, samples=samples, tolerance=tolerance)
    return se2.world_to_robot(pts, here)


def localize_window(
    map: Any,
    window: SonarLog,
    guess: npt.ArrayLike,
    *,
    seen: Region | None = None,
    climb: Climb | None = None,
) -> LocalizeResult:
    """The pose of ``window``'s first reading in a map fitted on carved returns, in two climbs.

    First the window carved against its own fans (:func:`carved_scan`) is climbed from ``guess``;
    then it is carved again against the map's explored space placed at the pose found, and
    climbed from there: its result is returned (``seconds`` and ``evaluations`` of both climbs).
    ``seen`` is that explored space; default :func:`hecmap.explored.explored_space` of ``map``
    (pass it when ``map`` is a scorer); a map without one gets the first climb only.
    """
    from hecmap.localize import Climb, localize

    steps = Climb() if climb is None else climb
    first = localize(map, carved_scan(window), guess, climb=steps)
    space = explored_space(map) if seen is None else seen
    if space is None:
        return first
    again = localize(map, carved_scan(window, space, first.pose), first.pose, climb=steps)
    return replace(
        again,
        seconds=first.seconds + again.seconds,
        evaluations=first.evaluations + again.evaluations,
    )
