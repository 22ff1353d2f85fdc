"""Confidence contours of HEC nodes: ellipses, C-space path polygons, ellipsoid meshes, exports.

A node is a Gaussian with mean ``m`` and covariance ``C``. Its p-confidence contour is the set of
points whose squared Mahalanobis distance is ``chi2.ppf(p, d)``: in the node's whitened frame a
circle (sphere) of radius ``r = sqrt(chi2.ppf(p, d))`` (2-D: ``sqrt(-2 ln(1 - p))``, 2.146 at
p = 0.9), mapped back through ``A = Phi Lambda^(1/2)`` (the node's eigen-axes scaled by the standard
deviations). Contours are nested in p: a lower p gives a smaller contour inside the larger one.

Two polygon conventions approximate a contour with ``n`` vertices (the paper's Figure 2):

``"inscribed"``
    the vertices lie on the contour, so the polygon is inside it (it misses thin slivers);
``"circumscribed"``
    the affine image of the regular n-gon circumscribing the whitened circle: vertices at radius
    ``r / cos(pi / n)``, edges tangent to the contour, so the polygon contains it (safe for
    planning; the default there).

Both are oriented along the node's eigen-axes (vertex 0 on the major axis). A robot of radius
``rho`` plans as a point among obstacles grown by ``rho`` (configuration space): the inscribed
vertices are pushed out along the ellipse's normals (they lie on the exact grown contour) and the
circumscribed edges are moved out by ``rho`` (a mitred offset, which contains the grown contour),
so the vertex count stays ``n`` and the polygons stay convex.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np
import numpy.typing as npt
import shapely
from scipy.stats import chi2
from shapely.geometry import LineString, Polygon, mapping

from hecmap._atomic import atomic_write

if TYPE_CHECKING:
    import trimesh

Convention = Literal["inscribed", "circumscribed"]
CONVENTIONS: tuple[str, ...] = ("inscribed", "circumscribed")

#: Smallest standard deviation (metres) a node axis is given, so a degenerate node (all its points
#: on a line) still makes a valid, if thin, polygon.
MIN_SIGMA = 1e-6


class GaussianMap(Protocol):
    """What the contour and planning functions need from a map (e.g. a fitted ``HECKohonen``)."""

    @property
    def means_(self) -> npt.NDArray[np.float64]: ...

    @property
    def covariances_(self) -> npt.NDArray[np.float64]: ...


def confidence_radius(p: float | npt.ArrayLike, d: int = 2) -> float | npt.NDArray[np.float64]:
    """Whitened-space radius of the p-confidence contour of a d-dimensional Gaussian.

    ``sqrt(chi2.ppf(p, d))``: the Mahalanobis distance inside which a fraction ``p`` of the node's
    points fall. ``p`` must lie in [0, 1) (p = 1 would be an infinite contour).
    """
    arr = np.asarray(p, dtype=np.float64)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr >= 1.0):
        raise ValueError(f"confidence p must lie in [0, 1), got {p!r}")
    if int(d) < 1:
        raise ValueError(f"dimension d must be >= 1, got {d!r}")
    r = np.sqrt(chi2.ppf(arr, int(d)))
    return float(r) if r.ndim == 0 else r


def _check_convention(convention: str) -> None:
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown convention {convention!r}; valid: {', '.join(CONVENTIONS)}")


def _axes(covs: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``A = Phi Lambda^(1/2)`` per node, (K, d, d): columns are the scaled eigen-axes, major first.

    ``A A^T = C`` and ``A`` maps the whitened unit circle onto the 1-sigma contour. Eigenvalues
    below ``MIN_SIGMA**2`` are raised to it.
    """
    sym = 0.5 * (covs + np.swapaxes(covs, -1, -2))
    lam, phi = np.linalg.eigh(sym)  # ascending
    lam = np.maximum(lam[..., ::-1], MIN_SIGMA**2)
    phi = phi[..., ::-1].copy()
    # A proper rotation (det > 0) keeps rings counter-clockwise and mesh faces outward.
    phi[..., -1] *= np.where(np.linalg.det(phi) < 0.0, -1.0, 1.0)[..., None]
    return phi * np.sqrt(lam)[..., None, :]


def _check_2d(means: npt.ArrayLike, covs: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    m = np.asarray(means, dtype=np.float64)
    c = np.asarray(covs, dtype=np.float64)
    if m.ndim != 2 or m.shape[1] != 2 or c.shape != (m.shape[0], 2, 2):
        raise ValueError(
            f"need means (K, 2) and covariances (K, 2, 2), got {m.shape} and {c.shape}"
        )
    if not (np.all(np.isfinite(m)) and np.all(np.isfinite(c))):
        raise ValueError("means and covariances must be finite")
    return m, c


def ellipse_rings(
    means: npt.ArrayLike,
    covs: npt.ArrayLike,
    p: float = 0.9,
    n: int = 32,
    convention: Convention = "inscribed",
    offset: float = 0.0,
) -> npt.NDArray[np.float64]:
    """The p-contour polygons of all nodes at once, (K, n, 2), counter-clockwise, not closed.

    Parameters
    ----------
    means, covs
        (K, 2) node means and (K, 2, 2) covariances.
    p
        Confidence in [0, 1); the whitened radius is :func:`confidence_radius` ``(p, 2)``.
    n
        Vertices per ring (>= 3). 32 draws smoothly; planning uses fewer (16) for speed.
    convention
        ``"inscribed"`` (vertices on the contour) or ``"circumscribed"`` (edges tangent to it).
    offset
        Grow every contour by this distance (metres, >= 0): the robot radius for C-space.
    """
    m, c = _check_2d(means, covs)
    _check_convention(convention)
    if int(n) < 3:
        raise ValueError(f"a ring needs n >= 3 vertices, got {n!r}")
    if not (math.isfinite(offset) and offset >= 0.0):
        raise ValueError(f"offset (robot radius) must be finite and >= 0, got {offset!r}")
    shape, grow = ring_parts(c, n, convention, offset)
    return m[:, None, :] + float(confidence_radius(p, 2)) * shape + grow


def ring_parts(
    covs: npt.ArrayLike,
    n: int = 16,
    convention: Convention = "circumscribed",
    offset: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The two parts of every node's ring: ``ring(p) = mean + r(p) * shape + grow``, (K, n, 2) each.

    ``r(p)`` is the whitened contour radius; ``shape`` is the ring at ``r = 1`` around the origin
    and ``grow`` the vertices' displacement by the ``offset`` (robot radius). Circumscribed rings
    are ``r * conv(shape)`` Minkowski-plus ``conv(grow)``, two polygons with the same edge
    normals (the mitred offset moves every edge out by ``offset``), which is what lets
    :mod:`hecmap.relaxation` find the confidence at which two rings stop touching in closed form.
    """
    c = np.asarray(covs, dtype=np.float64)
    _check_convention(convention)
    n = int(n)
    theta = 2.0 * np.pi * np.arange(n) / n
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (n, 2)
    a = _axes(c)  # (K, 2, 2)
    scale = 1.0 if convention == "inscribed" else 1.0 / math.cos(math.pi / n)
    shape = scale * np.einsum("kij,nj->kni", a, unit)
    if offset <= 0.0:
        return shape, np.zeros_like(shape)
    if convention == "inscribed":
        # Outward normal of the ellipse at A u is A^-T u (then normalised).
        normals = np.einsum("kji,nj->kni", np.linalg.inv(a), unit)
        normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
        return shape, offset * normals
    return shape, _mitre_offset(shape, offset) - shape


def _mitre_offset(rings: npt.NDArray[np.float64], offset: float) -> npt.NDArray[np.float64]:
    """Move every edge of convex rings (K, n, 2) outwards by ``offset``; vertices where they meet.

    For a convex polygon the result contains its Minkowski sum with a disc of that radius.
    Orientation-agnostic: the outward side is taken from each ring's signed area.
    """
    nxt = np.roll(rings, -1, axis=1)
    edge = nxt - rings
    edge /= np.linalg.norm(edge, axis=-1, keepdims=True)
    x, y = rings[..., 0], rings[..., 1]
    area2 = np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1)
    sign = np.where(area2 >= 0.0, 1.0, -1.0)[:, None, None]
    normal = sign * np.stack([edge[..., 1], -edge[..., 0]], axis=-1)  # outward normal of edge i
    prev = np.roll(normal, 1, axis=1)  # normal of the edge ending at vertex i
    denom = 1.0 + np.sum(normal * prev, axis=-1, keepdims=True)
    return rings + offset * (normal + prev) / denom


def confidence_ellipse(
    mean: npt.ArrayLike,
    cov: npt.ArrayLike,
    p: float = 0.9,
    n: int = 32,
    convention: Convention = "inscribed",
) -> npt.NDArray[np.float64]:
    """The p-confidence contour of one 2-D node as an (n, 2) counter-clockwise ring.

    See :func:`ellipse_rings` for the conventions. Example: a unit-variance node at the origin has
    its p = 0.9 inscribed ring on the circle of radius 2.146.
    """
    m = np.asarray(mean, dtype=np.float64).reshape(1, -1)
    c = np.asarray(cov, dtype=np.float64)[None]
    return ellipse_rings(m, c, p, n, convention)[0]


def node_polygons(
    model: GaussianMap,
    p: float = 0.9,
    robot_radius: float = 0.0,
    convention: Convention = "circumscribed",
    n: int = 16,
) -> npt.NDArray[np.object_]:
    """One shapely Polygon per node (K,), grown by the robot radius, before merging."""
    rings = ellipse_rings(model.means_, model.covariances_, p, n, convention, robot_radius)
    return shapely.polygons(rings)


def path_polygons(
    model: GaussianMap,
    p: float = 0.9,
    robot_radius: float = 0.0,
    convention: Convention = "circumscribed",
    n: int = 16,
) -> list[Polygon]:
    """The map's C-space obstacles at confidence p: node polygons grown and merged, (list).

    Overlapping node polygons are merged with one ``shapely.union_all`` (holes, where a ring of
    nodes encloses free space, are kept). The default convention is ``"circumscribed"`` because a
    planner must not cut into the contour. Takes about 1 ms for 50 nodes and 30 ms for 500, so it
    can be redone on every confidence-slider move.
    """
    return merged_rings(
        ellipse_rings(model.means_, model.covariances_, p, n, convention, robot_radius)
    )


def merged_rings(rings: npt.NDArray[np.float64]) -> list[Polygon]:
    """Rings (K, n, 2) as polygons merged with one ``shapely.union_all`` (a list of parts)."""
    polys = shapely.polygons(rings)
    if len(polys) == 0:
        return []
    merged = shapely.union_all(polys)
    return [g for g in shapely.get_parts(merged) if isinstance(g, Polygon) and not g.is_empty]


def confidence_ellipsoid_mesh(
    mean: npt.ArrayLike,
    cov: npt.ArrayLike,
    p: float = 0.9,
    subdivisions: int = 2,
    thickness: float = 0.02,
) -> trimesh.Trimesh:
    """The p-confidence ellipsoid of a node as a triangle mesh (an icosphere scaled and rotated).

    A 3-D node uses ``confidence_radius(p, 3)``. A 2-D node becomes a flat ellipsoid: its 2-D
    p-contour in the plane z = 0, with half-height ``thickness`` (metres).
    """
    import trimesh

    m = np.asarray(mean, dtype=np.float64).ravel()
    c = np.asarray(cov, dtype=np.float64)
    d = m.shape[0]
    if d not in (2, 3) or c.shape != (d, d):
        raise ValueError(
            f"need a 2-D or 3-D mean and a matching covariance, got {m.shape}, {c.shape}"
        )
    r = float(confidence_radius(p, d))
    a = _axes(c[None])[0] * r
    if d == 2:
        a3 = np.zeros((3, 3))
        a3[:2, :2] = a
        a3[2, 2] = thickness
        a, m = a3, np.append(m, 0.0)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    vertices = sphere.vertices @ a.T + m
    return trimesh.Trimesh(vertices=vertices, faces=sphere.faces, process=False)


def map_scene(
    model: GaussianMap, p: float = 0.9, height: float = 0.1, subdivisions: int = 2
) -> trimesh.Scene:
    """The whole map as a trimesh Scene, one mesh ``node_<k>`` per node.

    3-D nodes are ellipsoids; 2-D nodes are their p-contours extruded to prisms ``height`` metres
    tall (standing on z = 0), the usual way to show a floor map in a 3-D viewer.
    """
    import trimesh

    means = np.asarray(model.means_, dtype=np.float64)
    covs = np.asarray(model.covariances_, dtype=np.float64)
    if means.ndim != 2 or means.shape[1] not in (2, 3):
        raise ValueError(f"need (K, 2) or (K, 3) means, got {means.shape}")
    scene = trimesh.Scene()
    if means.shape[1] == 3:
        for k in range(len(means)):
            mesh = confidence_ellipsoid_mesh(means[k], covs[k], p, subdivisions)
            scene.add_geometry(mesh, node_name=f"node_{k}", geom_name=f"node_{k}")
        return scene
    rings = ellipse_rings(means, covs, p, 32, "inscribed")
    for k, ring in enumerate(rings):
        mesh = convex_prism(ring, height)
        scene.add_geometry(mesh, node_name=f"node_{k}", geom_name=f"node_{k}")
    return scene


def convex_prism(ring: npt.ArrayLike, height: float) -> trimesh.Trimesh:
    """A closed prism over a convex counter-clockwise ring (n, 2), from z = 0 to ``height``.

    Triangulated directly (fans for the caps, two triangles per side), so no triangulation
    engine is needed.
    """
    import trimesh

    xy = np.asarray(ring, dtype=np.float64)
    n = len(xy)
    if n < 3 or not (height > 0.0):
        raise ValueError("a prism needs a ring of >= 3 vertices and a height > 0")
    vertices = np.vstack([np.c_[xy, np.zeros(n)], np.c_[xy, np.full(n, float(height))]])
    i = np.arange(n)
    j = (i + 1) % n
    sides = np.vstack([np.c_[i, j, j + n], np.c_[i, j + n, i + n]])
    fan = np.arange(1, n - 1)
    bottom = np.c_[np.zeros(n - 2, dtype=int), fan + 1, fan]  # facing -z
    top = np.c_[np.full(n - 2, n), fan + n, fan + 1 + n]  # facing +z
    faces = np.vstack([sides, bottom, top])
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)


def export_glb(model: GaussianMap, path: str | Path, p: float = 0.9, height: float = 0.1) -> Path:
    """Write the map's p-confidence nodes as a binary glTF (GLB) file (atomic); returns the path.

    See :func:`map_scene` for what each node becomes.
    """
    if len(np.asarray(model.means_)) == 0:
        raise ValueError("the map has no nodes to export")
    data = map_scene(model, p, height).export(file_type="glb")
    return atomic_write(path, data)


def polygons_geojson(
    polygons: Sequence[Polygon],
    path: npt.ArrayLike | None = None,
    properties: dict[str, Any] | None = None,
    out: str | Path | None = None,
    explored: Any = None,
) -> dict[str, Any]:
    """A GeoJSON FeatureCollection of the polygons (``kind: obstacle``) and optionally the path.

    ``path`` (k, 2) with k >= 2 is added as a LineString feature (``kind: path``), ``explored``
    (a shapely Polygon or MultiPolygon: the map's explored space) as ``kind: explored``.
    ``properties`` are copied onto the collection (e.g. the confidence used). With ``out`` the
    document is also written there (atomically). Coordinates are the map's metres, not
    longitude/latitude.
    """
    features: list[dict[str, Any]] = []
    if explored is not None and not explored.is_empty:
        features.append(
            {"type": "Feature", "properties": {"kind": "explored"}, "geometry": mapping(explored)}
        )
    for i, poly in enumerate(polygons):
        features.append(
            {
                "type": "Feature",
                "properties": {"kind": "obstacle", "index": i},
                "geometry": mapping(poly),
            }
        )
    if path is not None:
        pts = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(pts) >= 2:
            features.append(
                {
                    "type": "Feature",
                    "properties": {"kind": "path"},
                    "geometry": mapping(LineString(pts)),
                }
            )
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    if properties:
        doc["properties"] = dict(properties)
    doc = json.loads(json.dumps(doc))  # tuples -> lists: a plain JSON-ready dict
    if out is not None:
        atomic_write(out, json.dumps(doc).encode())
    return doc
