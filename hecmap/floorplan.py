"""A floor plan: the 2-D world a robot drives in, its walls, free space and default path.

:class:`FloorPlan` is the world the sonar simulator (:mod:`hecmap.simulate`) casts beams into and
the ground truth the metrics compare maps with. Plans are written by hand as GeoJSON and read by
:mod:`hecmap.io.floorplan`; :meth:`FloorPlan.from_polygons` builds one from shapely polygons.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import LineString, MultiLineString, MultiPolygon, Point, Polygon

__all__ = ["FloorPlan", "path_fault"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class FloorPlan:
    """A 2-D world: its walls, its free space and a default robot path.

    Attributes
    ----------
    walls : shapely MultiLineString
        Every surface a beam can hit: the boundary of ``free`` (outer walls and obstacle faces).
    free : shapely Polygon or MultiPolygon
        Where the robot may be: the outline(s) minus the obstacles (obstacles are holes).
    path : (K, 2) float64
        Default robot waypoints (metres); ``(0, 2)`` when the plan has none.
    name : str
        A short name (the GeoJSON ``"name"``, else the file's folder or stem).
    """

    walls: MultiLineString
    free: Polygon | MultiPolygon
    path: FloatArray
    name: str = ""

    @classmethod
    def from_polygons(
        cls,
        outline: Polygon | MultiPolygon,
        obstacles: list[Polygon] | tuple[Polygon, ...] = (),
        path: npt.ArrayLike | None = None,
        name: str = "",
    ) -> FloorPlan:
        """Build a plan from shapely polygons: ``free = outline - union(obstacles)``."""
        free = outline
        if len(obstacles):
            free = outline.difference(shapely.union_all(list(obstacles)))
        free = shapely.make_valid(free) if not free.is_valid else free
        free = _polygonal(free)
        if free.is_empty:
            raise ValueError("floor plan has no free space (obstacles cover the outline)")
        walls = _as_multiline(free.boundary)
        pts = np.zeros((0, 2)) if path is None else np.asarray(path, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"path must be (K, 2), got shape {pts.shape}")
        return cls(walls=walls, free=free, path=pts, name=name)

    def segments(self) -> FloatArray:
        """Wall segments (M, 4) as ``x0 y0 x1 y1`` rows (every edge of every wall line)."""
        rows = []
        for line in self.walls.geoms:
            xy = np.asarray(line.coords, dtype=np.float64)[:, :2]
            if len(xy) >= 2:
                rows.append(np.hstack((xy[:-1], xy[1:])))
        if not rows:
            return np.zeros((0, 4))
        seg = np.vstack(rows)
        return seg[np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]) > 0]

    def edited(
        self,
        add: list[Polygon] | tuple[Polygon, ...] = (),
        remove: list[Polygon] | tuple[Polygon, ...] = (),
        name: str | None = None,
    ) -> FloorPlan:
        """A new plan with obstacles ``add``-ed and the areas ``remove`` cleared (this one is
        unchanged): the world of a second run after furniture moved.

        Each added polygon must lie in the free space (it becomes a new obstacle, a hole or a
        bite out of the free space); each removed one must lie inside the building (the filled
        outline) and cover some obstacle, whose part inside it becomes free. The path stays.
        """
        filled = shapely.union_all([Polygon(p.exterior) for p in _parts(self.free)])
        free = self.free
        for i, poly in enumerate(remove):
            if not filled.buffer(1e-9).contains(poly):
                raise ValueError(f"remove[{i}] reaches outside the building's outline")
            if free.buffer(1e-9).contains(poly):
                raise ValueError(f"remove[{i}] covers no obstacle (it is all free space already)")
            free = free.union(poly)
        for i, poly in enumerate(add):
            if not free.buffer(1e-9).contains(poly):
                raise ValueError(f"add[{i}] is not inside the free space")
        return FloorPlan.from_polygons(
            free, list(add), self.path, self.name if name is None else name
        )

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the walls."""
        x0, y0, x1, y1 = self.walls.bounds
        return (float(x0), float(y0), float(x1), float(y1))


def path_fault(free: Polygon | MultiPolygon, path: FloatArray) -> str:
    """Why the polyline ``path`` (K, 2) is not inside ``free`` ("" when it is)."""
    inside = free.buffer(1e-9)
    if len(path) == 1 and not inside.contains(Point(path[0])):
        return f"point {path[0].tolist()} is not in the free space"
    for k in range(len(path) - 1):
        if not inside.contains(LineString(path[k : k + 2])):
            a, b = path[k].tolist(), path[k + 1].tolist()
            return f"path leg {k} ({a} -> {b}) leaves the free space"
    return ""


def _polygonal(geom: Any) -> Polygon | MultiPolygon:
    """Keep only the polygonal parts of a geometry (differences can leave slivers of lines)."""
    if isinstance(geom, Polygon | MultiPolygon):
        return geom
    polys = [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon | MultiPolygon)]
    flat: list[Polygon] = []
    for g in polys:
        flat.extend(g.geoms if isinstance(g, MultiPolygon) else [g])
    return MultiPolygon(flat) if len(flat) != 1 else flat[0]


def _parts(geom: Polygon | MultiPolygon) -> list[Polygon]:
    return list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]


def _as_multiline(boundary: Any) -> MultiLineString:
    if isinstance(boundary, MultiLineString):
        return boundary
    if isinstance(boundary, LineString):
        return MultiLineString([boundary])
    lines = [g for g in getattr(boundary, "geoms", []) if isinstance(g, LineString)]
    return MultiLineString(lines)
