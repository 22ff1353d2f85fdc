"""A map as a trinary occupancy grid, the form ROS navigation (Nav2's map_server) takes.

A cell is

* **occupied** when its centre lies inside the map's p-contour path polygons
  (:func:`hecmap.contours.path_polygons` with no robot-radius growth: Nav2 inflates obstacles by
  the robot's footprint itself);
* **free** when its centre lies in the explored space (a shapely geometry, such as a map's stored
  explored region) or, failing that, on a beam of a log (:func:`beam_cells`: each valid reading's
  segment from the sensor to half a cell short of its return, swept across the beam's cone);
* **unknown** everywhere else.

The grid is axis-aligned, its lower-left corner snapped to a multiple of the resolution; row 0
is the lowest ``y``. :func:`keepout_grid` is the same grid with the polygons as the keepout zones
and nothing unknown, the mask Nav2's keepout filter reads. The files (PGM + YAML) are written by
:func:`hecmap.io.exports.save_nav2`; the MCAP's ``/map`` by :mod:`hecmap.io.mcap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "OccupancyGrid",
    "beam_cells",
    "cells_inside",
    "keepout_grid",
    "occupancy_grid",
]

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]

#: Cell values, as in ``nav_msgs/OccupancyGrid``.
OCCUPIED, FREE, UNKNOWN = 100, 0, -1
#: Cells the grid may hold (a 100 m x 100 m floor at 5 cm is 4 M cells).
MAX_CELLS = 50_000_000


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A trinary occupancy grid.

    Attributes
    ----------
    cells : (H, W) int8
        :data:`OCCUPIED` (100), :data:`FREE` (0) or :data:`UNKNOWN` (-1); row 0 is the lowest y.
    resolution : float
        Cell size (m).
    origin : (2,) float64
        World position of the grid's lower-left corner (m).
    """

    cells: npt.NDArray[np.int8]
    resolution: float
    origin: FloatArray

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.cells.shape[0]), int(self.cells.shape[1]))

    def centers(self) -> tuple[FloatArray, FloatArray]:
        """Cell-centre coordinates ``x (W,)`` and ``y (H,)`` (m)."""
        h, w = self.shape
        x = self.origin[0] + (np.arange(w) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(h) + 0.5) * self.resolution
        return x, y


def _grid_frame(
    bounds: tuple[float, float, float, float], resolution: float
) -> tuple[FloatArray, tuple[int, int]]:
    x0, y0, x1, y1 = bounds
    ox = math.floor(x0 / resolution) * resolution - resolution
    oy = math.floor(y0 / resolution) * resolution - resolution
    w = math.ceil((x1 - ox) / resolution) + 1
    h = math.ceil((y1 - oy) / resolution) + 1
    if w * h > MAX_CELLS:
        raise ValueError(
            f"a {w} x {h} grid at {resolution} m is over {MAX_CELLS:,} cells; use a coarser "
            "resolution"
        )
    return np.array([ox, oy]), (h, w)


def cells_inside(geometry: Any, x: FloatArray, y: FloatArray) -> BoolArray:
    """(H, W) mask of the cell centres inside ``geometry`` (one vectorized shapely call)."""
    if geometry is None or shapely.is_empty(geometry):
        return np.zeros((y.size, x.size), dtype=bool)
    shapely.prepare(geometry)
    gx, gy = np.meshgrid(x, y)
    return np.asarray(shapely.contains_xy(geometry, gx, gy), dtype=bool)


def beam_cells(
    log: Any, origin: FloatArray, shape: tuple[int, int], resolution: float
) -> BoolArray:
    """(H, W) mask of the cells a log's beams swept free, on the grid ``origin``/``shape``.

    Each valid reading (:meth:`SonarLog.valid`) is a segment from its sensor (the pose composed
    with the mount offset) to half a cell short of its return, sampled every half cell; a beam of
    width ``w`` is swept by rays ``resolution / 2`` apart at its range. Cost linear in the total
    swept length (chunked, vectorized).
    """
    h, w = shape
    free = np.zeros(h * w, dtype=bool)
    keep = log.valid()
    if not keep.any():
        return free.reshape(h, w)
    pose, rng = log.pose[keep], log.range[keep]
    bearing, offset = log.bearing[keep], log.offset[keep]
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    sx = pose[:, 0] + c * offset[:, 0] - s * offset[:, 1]
    sy = pose[:, 1] + s * offset[:, 0] + c * offset[:, 1]
    step = resolution / 2.0
    length = np.maximum(rng - step, 0.0)
    rays = np.maximum(1, np.ceil(log.beam_width * rng / step).astype(np.int64) + 1)
    if log.beam_width > 0:
        ray = np.arange(int(rays.sum())) - np.repeat(np.cumsum(rays) - rays, rays)
        frac = np.where(
            np.repeat(rays, rays) > 1, ray / np.maximum(np.repeat(rays, rays) - 1, 1), 0.5
        )
        heading = np.repeat(pose[:, 2] + bearing, rays) + (frac - 0.5) * log.beam_width
        sx, sy, length = np.repeat(sx, rays), np.repeat(sy, rays), np.repeat(length, rays)
    else:
        heading = pose[:, 2] + bearing
    samples = np.floor(length / step).astype(np.int64) + 1
    budget = 1 << 22
    ends = np.cumsum(samples)
    first = 0
    while first < samples.size:
        stop = int(np.searchsorted(ends, (ends[first - 1] if first else 0) + budget, "right"))
        stop = max(stop, first + 1)
        n = samples[first:stop]
        k = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        d = k * step
        hx = np.repeat(np.cos(heading[first:stop]), n)
        hy = np.repeat(np.sin(heading[first:stop]), n)
        px = np.repeat(sx[first:stop], n) + d * hx
        py = np.repeat(sy[first:stop], n) + d * hy
        col = np.floor((px - origin[0]) / resolution).astype(np.int64)
        row = np.floor((py - origin[1]) / resolution).astype(np.int64)
        ok = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        free[row[ok] * w + col[ok]] = True
        first = stop
    return free.reshape(h, w)


def _bounds(*boxes: tuple[float, float, float, float] | None) -> tuple[float, float, float, float]:
    real = [b for b in boxes if b is not None and all(math.isfinite(v) for v in b)]
    if not real:
        raise ValueError("nothing to grid: the map has no polygons and there is no free space")
    a = np.asarray(real)
    return (float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 2].max()), float(a[:, 3].max()))


def _log_box(log: Any) -> tuple[float, float, float, float] | None:
    keep = log.valid()
    if not keep.any():
        return None
    pts = np.vstack((log.points(), log.pose[keep, :2]))
    return (*pts.min(axis=0), *pts.max(axis=0))  # type: ignore[return-value]


def occupancy_grid(
    model: Any,
    *,
    resolution: float = 0.05,
    p: float = 0.9,
    explored: Any = None,
    log: Any = None,
) -> OccupancyGrid:
    """The map's trinary grid (see the module docstring).

    Parameters
    ----------
    model
        A 2-D map (anything :func:`hecmap.contours.path_polygons` takes).
    resolution
        Cell size in metres (Nav2's usual 0.05).
    p
        Confidence of the contours that become occupied cells.
    explored
        The explored space as a shapely geometry: its cells are free. Takes precedence over
        ``log``.
    log
        A :class:`~hecmap.log.SonarLog` whose beams give the free cells when there is no
        ``explored`` geometry. With neither, every cell outside the polygons is unknown.
    """
    from hecmap.contours import path_polygons

    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    polygons = path_polygons(model, p, 0.0)
    obstacles = shapely.union_all(polygons) if polygons else None
    boxes = [None if obstacles is None else tuple(obstacles.bounds)]
    if explored is not None:
        boxes.append(tuple(explored.bounds))
    elif log is not None:
        boxes.append(_log_box(log))
    origin, shape = _grid_frame(_bounds(*boxes), resolution)  # type: ignore[arg-type]
    grid = OccupancyGrid(np.full(shape, UNKNOWN, dtype=np.int8), float(resolution), origin)
    x, y = grid.centers()
    if explored is not None:
        free = cells_inside(explored, x, y)
    elif log is not None:
        free = beam_cells(log, origin, shape, resolution)
    else:
        free = np.zeros(shape, dtype=bool)
    cells = grid.cells.copy()
    cells[free] = FREE
    cells[cells_inside(obstacles, x, y)] = OCCUPIED
    cells.setflags(write=False)
    return OccupancyGrid(cells, grid.resolution, origin)


def keepout_grid(model: Any, grid: OccupancyGrid, *, p: float = 0.9) -> OccupancyGrid:
    """A keepout mask on ``grid``'s cells: inside the path polygons occupied, elsewhere free."""
    from hecmap.contours import path_polygons

    polygons = path_polygons(model, p, 0.0)
    x, y = grid.centers()
    inside = cells_inside(shapely.union_all(polygons) if polygons else None, x, y)
    cells = np.where(inside, OCCUPIED, FREE).astype(np.int8)
    cells.setflags(write=False)
    return OccupancyGrid(cells, grid.resolution, grid.origin)
