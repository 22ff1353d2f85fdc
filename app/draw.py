"""Pure drawing functions: library results in, arrays and colours for viser out.

Nothing here touches a server. Every function takes plain numpy arrays or shapely geometry
(what the ``hecmap`` library returns) and gives back the ``(N, 2, 3)`` segment arrays,
``(N, 3)`` point arrays, ``(V, 3)``/``(F, 3)`` meshes and ``uint8`` colours that the canvas
(:mod:`app.canvas`) hands to viser (segments as strips: :func:`ribbon_mesh`), so they can be
tested without a browser and timed on their own.
"""

from __future__ import annotations

import colorsys
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from hecmap.se2 import robot_to_world

FloatArray = npt.NDArray[np.float64]
Float32Array = npt.NDArray[np.float32]
UInt8Array = npt.NDArray[np.uint8]

__all__ = [
    "EMPTY_SEGMENTS",
    "box_segments",
    "camera_for_bounds",
    "circle_segments",
    "cross_segments",
    "format_status",
    "format_track_status",
    "grid_for_bounds",
    "grid_segments",
    "labelled_bounds",
    "lift",
    "node_palette",
    "padded",
    "panel_fraction",
    "phone_panel_fraction",
    "point_colors",
    "polygon_mesh",
    "polyline_segments",
    "ray_ground_point",
    "ribbon_mesh",
    "ring_segments",
    "ring_vertices",
    "robot_segments",
    "thinned",
    "wall_segments",
]

#: One degenerate segment far below the floor: viser needs at least one segment in a node.
EMPTY_SEGMENTS: Float32Array = np.zeros((1, 2, 3), dtype=np.float32) - np.float32(1e3)


def lift(xy: npt.ArrayLike, z: float = 0.0) -> Float32Array:
    """Points (N, 2) on the floor -> (N, 3) float32 at height ``z``."""
    a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.empty((a.shape[0], 3), dtype=np.float32)
    out[:, :2] = a
    out[:, 2] = z
    return out


def thinned(n: int, most: int) -> slice:
    """Which of ``n`` points to draw when at most ``most`` may be: every k-th (an even
    subsample along the log, so each part of the route keeps its share); all when n <= most."""
    return slice(None, None, max(1, -(-int(n) // max(int(most), 1))))


def padded(xyz: npt.ArrayLike, minimum: int = 64, hidden_z: float = -1e3) -> Float32Array:
    """Points (N, 3) padded to the next power of two (at least ``minimum``) with points out of
    sight at height ``hidden_z``.

    A viser point cloud is updated in place only while its shape stays the same; a layer whose
    size changes every frame (a window's points) is otherwise rebuilt every frame, a new buffer
    and material in the browser. Padded, it is rebuilt only when it outgrows its capacity.
    """
    a = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    n = a.shape[0]
    size = max(int(minimum), 1 << max(0, (n - 1).bit_length()))
    out = np.zeros((size, 3), dtype=np.float32)
    out[:n] = a
    out[n:, 2] = hidden_z
    return out


def ring_segments(rings: npt.ArrayLike, z: float = 0.0) -> Float32Array:
    """Closed rings (K, n, 2) -> (K*n, 2, 3) segments, each ring joined back to its start.

    ``rings`` is what :func:`hecmap.contours.ellipse_rings` returns; the result is one array for
    one line layer (one scene node), so all K ellipses are drawn (and updated) together.
    """
    r = np.asarray(rings, dtype=np.float64)
    if r.ndim != 3 or r.shape[-1] != 2:
        raise ValueError(f"rings must have shape (K, n, 2), got {r.shape}")
    k, n, _ = r.shape
    if k == 0 or n < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    seg = np.empty((k, n, 2, 3), dtype=np.float32)
    seg[:, :, 0, :2] = r
    seg[:, :, 1, :2] = np.roll(r, -1, axis=1)
    seg[..., 2] = z
    return seg.reshape(k * n, 2, 3)


def ribbon_mesh(
    segments: npt.ArrayLike, width: float
) -> tuple[Float32Array, npt.NDArray[np.uint32]]:
    """Line segments (N, 2, 3) -> a flat mesh drawing each as a ``width`` (m) wide strip:
    ``(4N, 3)`` vertices and ``(2N, 3)`` triangles, wound counter-clockwise seen from above.

    Each strip runs ``width / 2`` past both ends (square caps), so consecutive segments of a
    polyline or ring overlap at their joint instead of leaving a notch; a zero-length segment
    becomes a ``width`` square. Two plain triangles a segment are what software WebGL draws
    cheaply: viser's own line segments are instanced quads with a ray-distance fragment shader,
    drawn twice (an opaque core and a blended anti-aliasing fringe).
    """
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 2, 3)
    n = s.shape[0]
    a, b = s[:, 0, :2], s[:, 1, :2]
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    unit = np.where(length[:, None] > 0, d / np.maximum(length, 1e-300)[:, None], [1.0, 0.0])
    along = unit * (0.5 * float(width))
    side = np.column_stack((-along[:, 1], along[:, 0]))  # unit turned left, half a width
    v = np.empty((n, 4, 3), dtype=np.float32)
    v[:, 0, :2] = a - along - side
    v[:, 1, :2] = b + along - side
    v[:, 2, :2] = b + along + side
    v[:, 3, :2] = a - along + side
    v[:, [0, 3], 2] = s[:, :1, 2]  # a's height at a's end, b's at b's
    v[:, [1, 2], 2] = s[:, 1:, 2]
    first = 4 * np.arange(n, dtype=np.uint32)[:, None]
    corners = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)  # two triangles sharing 0-2
    faces = first + corners[None, :]
    return v.reshape(4 * n, 3), faces.reshape(2 * n, 3)


def ring_vertices(k: int, most: int, budget: int, least: int) -> int:
    """Vertices per ring when ``k`` rings are drawn: ``most``, fewer when ``k`` rings of ``most``
    would be over ``budget`` segments in all, never fewer than ``least``."""
    return int(min(most, max(least, budget // max(int(k), 1))))


def region_segments(region: Any, z: float = 0.0) -> Float32Array:
    """Every ring of a shapely (Multi)Polygon (None: nothing) -> (S, 2, 3) segments."""

    if region is None or region.is_empty:
        return np.zeros((0, 2, 3), dtype=np.float32)
    rings = shapely.get_rings(np.asarray(shapely.get_parts(region), dtype=object))
    coords, ring_id = shapely.get_coordinates(rings, return_index=True)
    same = ring_id[1:] == ring_id[:-1]  # consecutive coordinates of one ring: an edge
    seg = np.empty((int(same.sum()), 2, 3), dtype=np.float32)
    seg[:, 0, :2] = coords[:-1][same]
    seg[:, 1, :2] = coords[1:][same]
    seg[..., 2] = z
    return seg


def polyline_segments(path: npt.ArrayLike, z: float = 0.0) -> Float32Array:
    """An open polyline (k, 2) -> its (k-1, 2, 3) segments (none for fewer than 2 vertices)."""
    p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 2:
        return np.zeros((0, 2, 3), dtype=np.float32)
    seg = np.empty((p.shape[0] - 1, 2, 3), dtype=np.float32)
    seg[:, 0, :2] = p[:-1]
    seg[:, 1, :2] = p[1:]
    seg[..., 2] = z
    return seg


def wall_segments(segments: npt.ArrayLike, z: float = 0.0) -> Float32Array:
    """Floor-plan segments (M, 4) as ``x0 y0 x1 y1`` -> (M, 2, 3)."""
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    seg = np.empty((s.shape[0], 2, 3), dtype=np.float32)
    seg[:, 0, :2] = s[:, :2]
    seg[:, 1, :2] = s[:, 2:]
    seg[..., 2] = z
    return seg


def circle_segments(
    centres: npt.ArrayLike, radius: float, n: int = 16, z: float = 0.0
) -> Float32Array:
    """Circles of one ``radius`` around each of C centres (C, 2) -> (C*n, 2, 3) segments."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    unit = np.column_stack((np.cos(t), np.sin(t)))
    rings = c[:, None, :] + radius * unit[None, :, :]
    return ring_segments(rings, z)


def cross_segments(centres: npt.ArrayLike, size: float, z: float = 0.0) -> Float32Array:
    """An ``x`` of half-width ``size`` at each centre (C, 2) -> (2C, 2, 3) segments."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    d = np.array([[[-1.0, -1.0], [1.0, 1.0]], [[-1.0, 1.0], [1.0, -1.0]]]) * size
    seg = np.empty((c.shape[0], 2, 2, 3), dtype=np.float32)
    seg[..., :2] = c[:, None, None, :] + d[None]
    seg[..., 2] = z
    return seg.reshape(-1, 2, 3)


def box_segments(centres: npt.ArrayLike, sizes: npt.ArrayLike, z: float = 0.0) -> Float32Array:
    """Axis-aligned rectangles, C centres (C, 2) and their sizes ``(width, height)`` (C, 2)
    -> (4C, 2, 3) segments (a change's outline)."""
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    half = np.asarray(sizes, dtype=np.float64).reshape(-1, 2) / 2.0
    if half.shape != c.shape:
        raise ValueError(f"sizes must have shape {c.shape}, got {half.shape}")
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return ring_segments(c[:, None, :] + half[:, None, :] * corners[None], z)


def robot_segments(pose: npt.ArrayLike, radius: float, z: float = 0.0) -> Float32Array:
    """A robot glyph in the world: a circle of ``radius`` and a heading line from its centre.

    ``pose`` is ``(x, y, theta)``; the heading line ends on the circle in direction ``theta``.
    """
    q = np.asarray(pose, dtype=np.float64).reshape(3)
    ring = circle_segments(q[None, :2], radius, n=24, z=z)
    tip = robot_to_world([[1.4 * radius, 0.0]], q)
    head = polyline_segments(np.concatenate((q[None, :2], tip)), z)
    return np.concatenate((ring, head), axis=0)


def polygon_mesh(
    polygons: Iterable[shapely.Polygon | shapely.MultiPolygon], z: float = 0.0
) -> tuple[Float32Array, npt.NDArray[np.uint32]]:
    """Triangulate filled polygons (holes and non-convex outlines respected) into a flat mesh.

    Uses GEOS's constrained Delaunay triangulation (``shapely.constrained_delaunay_triangles``),
    which keeps every polygon edge and every hole, so a non-convex or holed C-space polygon is
    filled exactly (the triangles' areas sum to the polygon's). Returns ``vertices (3T, 3)``
    float32 and ``faces (T, 3)`` uint32, each triangle counter-clockwise seen from +z; both empty
    when there is nothing to fill.
    """
    geoms = [g for g in polygons if g is not None and not g.is_empty]
    if not geoms:
        return np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.uint32)
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(np.asarray(geoms, object)))
    tris = shapely.get_parts(tris)  # the results are collections of triangles
    tris = tris[shapely.get_type_id(tris) == 3]  # polygons only
    if tris.size == 0:
        return np.zeros((0, 3), dtype=np.float32), np.zeros((0, 3), dtype=np.uint32)
    coords, index = shapely.get_coordinates(shapely.get_exterior_ring(tris), return_index=True)
    counts = np.bincount(index, minlength=tris.size)
    ok = counts == 4  # a closed triangle ring has 4 coordinates
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))[ok]
    tri = coords[starts[:, None] + np.arange(3)[None, :]]  # (T, 3, 2)
    # Orient every triangle counter-clockwise (front face up, towards a top-down camera).
    cross = (tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1]) - (
        tri[:, 1, 1] - tri[:, 0, 1]
    ) * (tri[:, 2, 0] - tri[:, 0, 0])
    keep = np.abs(cross) > 1e-12
    tri, cross = tri[keep], cross[keep]
    cw = cross < 0
    tri[cw] = tri[cw][:, ::-1]
    vertices = lift(tri.reshape(-1, 2), z)
    faces = np.arange(vertices.shape[0], dtype=np.uint32).reshape(-1, 3)
    return vertices, faces


def node_palette(k: int) -> UInt8Array:
    """K well-separated RGB colours (golden-ratio hue steps), ``uint8`` (K, 3)."""
    hues = (np.arange(k) * 0.618033988749895) % 1.0
    rgb = [colorsys.hsv_to_rgb(h, 0.75, 0.85) for h in hues]
    return (np.asarray(rgb, dtype=np.float64).reshape(-1, 3) * 255).round().astype(np.uint8)


def point_colors(labels: npt.ArrayLike, k: int) -> UInt8Array:
    """Colour (N, 3) of each point by the node it belongs to (``labels`` in ``0..k-1``)."""
    lab = np.asarray(labels, dtype=np.int64).reshape(-1)
    pal = node_palette(max(k, 1))
    return pal[np.clip(lab, 0, max(k, 1) - 1)]


def format_status(epoch: int, epochs: int, rho: float, nodes: int) -> str:
    """The status line: ``Epoch 12/100 · rho 0.40 · 23 nodes``."""
    return f"Epoch {epoch}/{epochs} · rho {rho:.2f} · {nodes} node{'s' if nodes != 1 else ''}"


def format_track_status(shown: int, windows: int, matched: float, changes: int) -> str:
    """The tracking status line: ``Window 12/100 · matched 92% · 1 change``."""
    return (
        f"Window {shown}/{windows} · matched {100.0 * matched:.0f}% · "
        f"{changes} change{'s' if changes != 1 else ''}"
    )


def grid_for_bounds(
    bounds: Sequence[float], margin: float = 1.0
) -> tuple[tuple[float, float], float, float]:
    """Centre and size of a metre grid covering ``bounds`` plus ``margin``, snapped to metres.

    Returns ``((cx, cy), width, height)`` with whole-metre edges, so the grid's 1 m section lines
    fall on integer coordinates and read as a metre scale.
    """
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    x0, y0 = math.floor(xmin - margin), math.floor(ymin - margin)
    x1, y1 = math.ceil(xmax + margin), math.ceil(ymax + margin)
    return ((x0 + x1) / 2.0, (y0 + y1) / 2.0), float(x1 - x0), float(y1 - y0)


def grid_segments(
    bounds: Sequence[float], minor: float = 0.5, z: float = 0.0, margin: float = 1.0
) -> tuple[Float32Array, Float32Array]:
    """Grid lines over ``bounds`` (see :func:`grid_for_bounds`): ``(minor, major)`` segments.

    Major lines fall on whole metres (the metre scale), minor lines every ``minor`` metres between
    them. Each is an (M, 2, 3) array for one line layer.
    """
    (cx, cy), w, h = grid_for_bounds(bounds, margin)
    x0, y0, x1, y1 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
    xs = np.arange(x0, x1 + 1e-9, minor)
    ys = np.arange(y0, y1 + 1e-9, minor)
    vert = np.stack(
        (np.column_stack((xs, np.full_like(xs, y0))), np.column_stack((xs, np.full_like(xs, y1)))),
        axis=1,
    )
    horiz = np.stack(
        (np.column_stack((np.full_like(ys, x0), ys)), np.column_stack((np.full_like(ys, x1), ys))),
        axis=1,
    )
    lines = np.concatenate((vert, horiz), axis=0)  # (L, 2, 2)
    coord = np.concatenate((xs, ys))
    is_major = np.isclose(coord, np.round(coord), atol=1e-9)
    seg = np.empty((lines.shape[0], 2, 3), dtype=np.float32)
    seg[..., :2] = lines
    seg[..., 2] = z
    return seg[~is_major], seg[is_major]


def camera_for_bounds(
    bounds: Sequence[float],
    fov: float = 0.9,
    aspect: float = 1.6,
    covered: float = 0.0,
    covered_below: float = 0.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A top-down camera that frames ``bounds``: ``(position, look_at, up)``.

    viser has no orthographic camera, so the camera sits above the map at the height that fits
    the map in the vertical field of view ``fov`` (radians) and the ``aspect`` (width / height)
    left over once the right-hand ``covered`` fraction of the view (the control panel) is taken
    out; it is shifted right by half that fraction so the map is centred in the free part.
    ``covered_below`` is the same for a panel over the bottom of the view (a phone's).
    Looking exactly down the up axis makes the orbit controls pick an arbitrary heading, so the
    camera is offset by a tiny amount towards -y: +y then points up the screen and +x to the
    right, as on a paper map.
    """
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    cx, cy = (xmin + xmax) / 2.0, (ymin + ymax) / 2.0
    covered = min(max(covered, 0.0), 0.8)
    below = min(max(covered_below, 0.0), 0.8)
    usable = max(aspect * (1.0 - covered) / (1.0 - below), 1e-3)
    half_h = max((ymax - ymin) / 2.0, (xmax - xmin) / 2.0 / usable, 0.5) * 1.08 / (1.0 - below)
    height = half_h / math.tan(fov / 2.0)
    view_width = 2.0 * height * math.tan(fov / 2.0) * aspect
    cx += covered / 2.0 * view_width
    cy -= below * half_h  # the map's centre at the middle of the part above the panel
    position = np.array([cx, cy - 1e-3 * height, height])
    return position, np.array([cx, cy, 0.0]), np.array([0.0, 0.0, 1.0])


def labelled_bounds(bounds: Sequence[float]) -> tuple[float, float, float, float]:
    """``bounds`` grown to take in the metre labels drawn beside its left and bottom edges."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    span = max(xmax - xmin, ymax - ymin, 1.0)
    return (xmin - 0.06 * span, ymin - 0.04 * span, xmax, ymax)


def phone_panel_fraction(image_width: int, image_height: int, phone_px: int = 1152) -> float:
    """Fraction of a portrait phone's view (at most ``phone_px`` wide, in the camera's pixels:
    a 390 px phone at a device pixel ratio of 2 or more reports 780) that viser's control panel
    covers from below: it floats from 40 % of the window's height down (measured in chromium at
    390 x 844). 0 for any other window."""
    return 0.6 if 0 < image_width < image_height and image_width <= phone_px else 0.0


def panel_fraction(image_width: int, panel_px: int, mobile_px: int = 576) -> float:
    """Fraction of a ``image_width`` px wide view hidden by a ``panel_px`` wide control panel.

    viser floats its panel over the right of the view in any window wider than its mobile
    breakpoint (``mobile_px``, mantine's ``xs`` = 36 em); narrower ones get it as a bottom
    sheet instead, which hides nothing to plan a view around.
    """
    return panel_px / image_width if image_width > mobile_px else 0.0


def ray_ground_point(
    origin: Sequence[float], direction: Sequence[float], z: float = 0.0
) -> FloatArray | None:
    """Where a click ray meets the plane at height ``z``; ``None`` if parallel or behind."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    if abs(d[2]) < 1e-12:
        return None
    t = (z - o[2]) / d[2]
    if t < 0:
        return None
    return (o + t * d)[:2]
