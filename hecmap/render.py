"""Standalone SVG pictures of a map: points, confidence ellipses, path polygons, a planned path.

No plotting library: the geometry (numpy rings and shapely polygons from :mod:`hecmap.contours`)
is written straight into SVG path data. World coordinates are metres with y up; the picture keeps
the aspect ratio, flips y, and draws a 1 m (or larger round) scale bar, so two pictures of the same
map at the same ``width`` are directly comparable.

>>> from hecmap.render import render_svg, save_svg          # doctest: +SKIP
>>> svg = render_svg(model, points, confidence=0.9, polygons=True, path=plan.path)
>>> save_svg(svg, "room.svg")

Layers, bottom to top: floor-plan walls (light grey), points (dark dots), path polygons (filled,
semi-transparent), confidence ellipses (blue outlines), the path (red, start green, goal red).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import numpy as np
import numpy.typing as npt

from hecmap._atomic import atomic_write
from hecmap.nodes import MapLike, as_nodes

__all__ = ["geometry_path_data", "render_svg", "save_svg"]

FloatArray = npt.NDArray[np.float64]
Bounds = tuple[float, float, float, float]


class _Frame:
    """World (metres, y up) to picture (pixels, y down) transform."""

    def __init__(self, bounds: Bounds, width: float, margin: float) -> None:
        xmin, ymin, xmax, ymax = bounds
        span_x = max(xmax - xmin, 1e-9)
        span_y = max(ymax - ymin, 1e-9)
        self.scale = (width - 2 * margin) / span_x
        self.xmin, self.ymax, self.margin = xmin, ymax, margin
        self.width = width
        self.height = span_y * self.scale + 2 * margin

    def __call__(self, xy: npt.ArrayLike) -> FloatArray:
        """Map (N, 2) world points to (N, 2) pixel coordinates."""
        a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.empty_like(a)
        out[:, 0] = (a[:, 0] - self.xmin) * self.scale + self.margin
        out[:, 1] = (self.ymax - a[:, 1]) * self.scale + self.margin
        return out


def _pairs(fmt: str, xy: FloatArray) -> str:
    """Format each row of ``xy`` with ``fmt`` (one ``%`` field per column) in one C operation."""
    if xy.shape[0] == 0:
        return ""
    return (fmt * xy.shape[0]) % tuple(xy.ravel().tolist())


def _ring_data(ring: FloatArray, closed: bool) -> str:
    """SVG path data of one polyline (N, 2) in pixels: ``M x y L x y ... [Z]``."""
    if ring.shape[0] == 0:
        return ""
    head = f"M{ring[0, 0]:.2f} {ring[0, 1]:.2f}"
    body = _pairs("L%.2f %.2f", ring[1:])
    return head + body + ("Z" if closed else "")


def geometry_path_data(geometry: Any, to_px: Any) -> str:
    """SVG path data for a shapely geometry (any type), rings closed, holes kept.

    ``to_px`` maps (N, 2) world coordinates to pixels. Polygons emit their exterior and interiors
    as separate closed sub-paths, so ``fill-rule="evenodd"`` draws holes as holes.
    """
    from shapely.geometry.base import BaseMultipartGeometry

    if geometry is None or geometry.is_empty:
        return ""
    kind = geometry.geom_type
    if isinstance(geometry, BaseMultipartGeometry):
        return "".join(geometry_path_data(g, to_px) for g in geometry.geoms)
    if kind == "Polygon":
        rings = [geometry.exterior, *geometry.interiors]
        return "".join(_ring_data(to_px(np.asarray(r.coords)[:, :2]), True) for r in rings)
    if kind in ("LineString", "LinearRing"):
        return _ring_data(to_px(np.asarray(geometry.coords)[:, :2]), kind == "LinearRing")
    if kind == "Point":
        x, y = to_px(np.asarray(geometry.coords)[:, :2])[0]
        return f"M{x:.2f} {y:.2f}h0"
    raise ValueError(f"cannot draw a {kind}")


def _nice_length(target: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above ``target`` (a round scale-bar length)."""
    if target <= 0 or not math.isfinite(target):
        return 1.0
    k = math.floor(math.log10(target))
    for m in (5.0, 2.0, 1.0):
        if m * 10**k <= target:
            return m * 10**k
    return 10.0 ** (k - 1) * 5.0


def _as_points(points: npt.ArrayLike | None, name: str) -> FloatArray:
    if points is None:
        return np.empty((0, 2))
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {a.shape}")
    return a[np.isfinite(a).all(axis=1)]


def render_svg(
    model: MapLike | None = None,
    points: npt.ArrayLike | None = None,
    *,
    confidence: float = 0.9,
    ellipses: bool = True,
    polygons: bool | Sequence[Any] = False,
    robot_radius: float = 0.0,
    path: npt.ArrayLike | None = None,
    walls: Any | None = None,
    title: str | None = None,
    width: int = 800,
    max_points: int = 20_000,
    bounds: Bounds | None = None,
    ellipse_vertices: int = 48,
) -> str:
    """Draw a map as a standalone SVG document (a string).

    Parameters
    ----------
    model : Nodes or a fitted model, optional
        A 2-D map (anything :func:`hecmap.nodes.as_nodes` takes); its p-confidence ellipses are
        drawn (``hecmap.contours.ellipse_rings``) unless ``ellipses=False``.
    points : (N, 2) array, optional
        World points, e.g. ``log.points()``. More than ``max_points`` are thinned by an even stride
        (deterministic) so a million-point log still gives a picture of a few MB at most.
    confidence : float
        The p of the drawn contours and polygons, in (0, 1).
    polygons : bool or sequence of shapely polygons
        ``True`` draws ``hecmap.contours.path_polygons(model, confidence, robot_radius)``; a
        sequence draws those polygons as given.
    path : (k, 2) array, optional
        A planned path; its first point is marked as start (green), its last as goal (red).
    walls : shapely geometry, optional
        The ground-truth floor plan (e.g. ``FloorPlan.walls``), drawn underneath.
    bounds : (xmin, ymin, xmax, ymax), optional
        World window; default: everything drawn, plus 3 % margin.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if width < 64:
        raise ValueError(f"width must be at least 64 pixels, got {width}")
    pts = _as_points(points, "points")
    if pts.shape[0] > max_points > 0:
        pts = pts[:: math.ceil(pts.shape[0] / max_points)]
    route = _as_points(path, "path")

    nodes = None if model is None else as_nodes(model)
    rings = np.empty((0, ellipse_vertices, 2))
    if nodes is not None and ellipses:
        from hecmap.contours import ellipse_rings

        if nodes.dim != 2:
            raise ValueError(
                f"render_svg draws 2-D maps; this map has means of shape {nodes.means.shape}"
            )
        if nodes.n_nodes:
            rings = ellipse_rings(nodes, confidence, ellipse_vertices)
    if polygons is True:
        if nodes is None:
            raise ValueError("polygons=True needs a model")
        from hecmap.contours import path_polygons

        polys: list[Any] = list(path_polygons(nodes, confidence, robot_radius=robot_radius))
    elif polygons is False:
        polys = []
    else:
        polys = list(polygons)

    if bounds is None:
        boxes = [a for a in (pts, route, rings.reshape(-1, 2)) if a.shape[0]]
        lo = [a.min(axis=0) for a in boxes]
        hi = [a.max(axis=0) for a in boxes]
        for geom in [*polys, walls]:
            if geom is not None and not geom.is_empty:
                b = geom.bounds
                lo.append(np.array(b[:2]))
                hi.append(np.array(b[2:]))
        if not lo:
            lo, hi = [np.zeros(2)], [np.ones(2)]
        low, high = np.min(lo, axis=0), np.max(hi, axis=0)
        pad = 0.03 * max(float((high - low).max()), 1e-3)
        bounds = (low[0] - pad, low[1] - pad, high[0] + pad, high[1] + pad)
    xmin, ymin, xmax, ymax = (float(v) for v in bounds)
    if not (math.isfinite(xmin + ymin + xmax + ymax) and xmax > xmin and ymax > ymin):
        raise ValueError(f"bounds must be finite with min < max, got {bounds}")
    top = 28.0 if title else 0.0
    frame = _Frame((xmin, ymin, xmax, ymax), float(width), 12.0)
    height = frame.height + top + 22.0
    dot = max(1.6, min(3.0, 0.04 * frame.scale))

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height:.0f}" '
        f'viewBox="0 0 {width} {height:.0f}" font-family="sans-serif">',
        f'<rect width="{width}" height="{height:.0f}" fill="white"/>',
    ]
    if title:
        parts.append(f'<text x="12" y="19" font-size="15" fill="#222">{escape(title)}</text>')
    parts.append(f'<g transform="translate(0 {top:.0f})">')
    if walls is not None:
        parts.append(
            f'<path d="{geometry_path_data(walls, frame)}" fill="none" stroke="#b8b8b8" '
            f'stroke-width="{max(2.0, 2 * dot):.1f}" stroke-linecap="round" '
            'stroke-linejoin="round"><title>floor plan</title></path>'
        )
    if pts.shape[0]:
        parts.append(
            f'<path d="{_pairs("M%.1f %.1fh0", frame(pts))}" stroke="#333" '
            f'stroke-width="{dot:.1f}" stroke-linecap="round" stroke-opacity="0.8">'
            f"<title>{pts.shape[0]} points</title></path>"
        )
    if polys:
        data = "".join(geometry_path_data(p, frame) for p in polys)
        parts.append(
            f'<path d="{data}" fill="#f28e2b" fill-opacity="0.35" fill-rule="evenodd" '
            'stroke="#c0611a" stroke-width="1.2" stroke-linejoin="round">'
            f"<title>{len(polys)} path polygons at p = {confidence:g}</title></path>"
        )
    if rings.shape[0]:
        k, n = rings.shape[:2]
        ring_fmt = "M%.2f %.2f" + "L%.2f %.2f" * (n - 1) + "Z"
        data = _pairs(ring_fmt, frame(rings.reshape(-1, 2)).reshape(k, 2 * n))
        parts.append(
            f'<path d="{data}" fill="none" stroke="#1f5fbf" stroke-width="1.3">'
            f"<title>{rings.shape[0]} nodes, p = {confidence:g} confidence ellipses</title></path>"
        )
    if route.shape[0]:
        px = frame(route)
        parts.append(
            f'<path d="{_ring_data(px, False)}" fill="none" stroke="#d62728" stroke-width="2.5" '
            'stroke-linejoin="round" stroke-linecap="round"><title>path</title></path>'
        )
        for (x, y), color, label in ((px[0], "#2ca02c", "start"), (px[-1], "#d62728", "goal")):
            parts.append(
                f'<circle cx="{x:.2f}" cy="{y:.2f}" r="5" fill="{color}" stroke="white" '
                f'stroke-width="1.5"><title>{label}</title></circle>'
            )
    parts.append("</g>")
    bar = _nice_length(0.25 * (xmax - xmin))
    bar_px = bar * frame.scale
    y0 = height - 9.0
    label = f"{bar:g} m"
    parts.append(
        f'<path d="M12 {y0:.1f}h{bar_px:.1f}M12 {y0 - 4:.1f}v4M{12 + bar_px:.1f} {y0 - 4:.1f}v4" '
        'stroke="#222" stroke-width="1.5" fill="none"/>'
        f'<text x="{18 + bar_px:.1f}" y="{y0 + 1:.1f}" font-size="12" fill="#222">{label}</text>'
    )
    parts.append("</svg>\n")
    return "\n".join(parts)


def save_svg(svg: str, path: str | os.PathLike[str]) -> Path:
    """Write ``svg`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    return atomic_write(path, svg.encode("utf-8"))
