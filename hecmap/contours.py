"""Confidence contours of HEC nodes: ellipses, C-space path polygons, ellipsoid meshes.

Every function takes a map: a :class:`~hecmap.nodes.Nodes` or anything
:func:`~hecmap.nodes.as_nodes` turns into one (a fitted model). A node is a Gaussian with mean
``m`` and covariance ``C``. Its p-confidence contour is, in the node's whitened frame, a circle
(sphere) of radius ``r = Nodes.radius(p)`` (the chi-square radius ``sqrt(chi2.ppf(p, d))``;
2-D: ``sqrt(-2 ln(1 - p))``, 2.146 at p = 0.9), mapped back through the node's ``axes``
``A = Phi Lambda^(1/2)`` (its eigen-axes scaled by the standard deviations). Contours are nested
in p: a lower p gives a smaller contour inside the larger one.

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

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import Polygon

from hecmap.nodes import MapLike, Nodes, as_nodes

if TYPE_CHECKING:
    import trimesh

Convention = Literal["inscribed", "circumscribed"]
CONVENTIONS: tuple[str, ...] = ("inscribed", "circumscribed")


def _check_convention(convention: str) -> None:
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown convention {convention!r}; valid: {', '.join(CONVENTIONS)}")


def _planar(map: MapLike) -> Nodes:
    nodes = as_nodes(map)
    if nodes.dim != 2:
        raise ValueError(f"need a 2-D map (means (K, 2)), got means of shape {nodes.means.shape}")
    return nodes


def ellipse_rings(
    map: MapLike,
    p: float = 0.9,
    n: int = 32,
    convention: Convention = "inscribed",
    offset: float = 0.0,
) -> npt.NDArray[np.float64]:
    """The p-contour polygons of all nodes of a 2-D map at once, (K, n, 2), counter-clockwise,
    not closed.

    Parameters
    ----------
    map
        A :class:`~hecmap.nodes.Nodes` or a fitted model (anything :func:`~hecmap.nodes.as_nodes`
        takes).
    p
        Confidence in [0, 1); the whitened radius is the nodes' ``radius(p)``.
    n
        Vertices per ring (>= 3). 32 draws smoothly; planning uses fewer (16) for speed.
    convention
        ``"inscribed"`` (vertices on the contour) or ``"circumscribed"`` (edges tangent to it).
    offset
        Grow every contour by this distance (metres, >= 0): the robot radius for C-space.
    """
    nodes = _planar(map)
    _check_convention(convention)
    if int(n) < 3:
        raise ValueError(f"a ring needs n >= 3 vertices, got {n!r}")
    if not (math.isfinite(offset) and offset >= 0.0):
        raise ValueError(f"offset (robot radius) must be finite and >= 0, got {offset!r}")
    shape, grow = ring_parts(nodes, n, convention, offset)
    return nodes.means[:, None, :] + float(nodes.radius(p)) * shape + grow


def ring_parts(
    map: MapLike,
    n: int = 16,
    convention: Convention = "circumscribed",
    offset: float = 0.0,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The two parts of every node's ring: ``ring(p) = mean + radius(p) * shape + grow``,
    (K, n, 2) each.

    ``radius(p)`` is the nodes' whitened contour radius (:meth:`~hecmap.nodes.Nodes.radius`);
    ``shape`` is the ring at radius 1 around the origin and ``grow`` the vertices' displacement
    by the ``offset`` (robot radius). Circumscribed rings are ``r * conv(shape)`` Minkowski-plus
    ``conv(grow)``, two polygons with the same edge normals (the mitred offset moves every edge
    out by ``offset``), which is what lets :mod:`hecmap.relaxation` find the confidence at which
    two rings stop touching in closed form.
    """
    nodes = _planar(map)
    _check_convention(convention)
    n = int(n)
    theta = 2.0 * np.pi * np.arange(n) / n
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (n, 2)
    scale = 1.0 if convention == "inscribed" else 1.0 / math.cos(math.pi / n)
    shape = scale * np.einsum("kij,nj->kni", nodes.axes, unit)
    if offset <= 0.0:
        return shape, np.zeros_like(shape)
    if convention == "inscribed":
        # Outward normal of the ellipse at A u is A^-T u = W^T u (then normalised).
        normals = np.einsum("kji,nj->kni", nodes.whiteners, unit)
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


def node_polygons(
    model: MapLike,
    p: float = 0.9,
    robot_radius: float = 0.0,
    convention: Convention = "circumscribed",
    n: int = 16,
) -> npt.NDArray[np.object_]:
    """One shapely Polygon per node (K,), grown by the robot radius, before merging."""
    return shapely.polygons(ellipse_rings(model, p, n, convention, robot_radius))


def path_polygons(
    model: MapLike,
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
    return merged_rings(ellipse_rings(model, p, n, convention, robot_radius))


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
    """The p-confidence ellipsoid of one node as a triangle mesh (an icosphere scaled and rotated).

    A 3-D node uses its 3-D contour radius. A 2-D node becomes a flat ellipsoid: its 2-D
    p-contour in the plane z = 0, with half-height ``thickness`` (metres).
    """
    m = np.asarray(mean, dtype=np.float64).ravel()
    c = np.asarray(cov, dtype=np.float64)
    d = m.shape[0]
    if d not in (2, 3) or c.shape != (d, d):
        raise ValueError(
            f"need a 2-D or 3-D mean and a matching covariance, got {m.shape}, {c.shape}"
        )
    node = Nodes(m[None], c[None], np.zeros(1, dtype=np.int64))
    return _ellipsoid_mesh(node, 0, p, subdivisions, thickness)


def _ellipsoid_mesh(
    nodes: Nodes, k: int, p: float, subdivisions: int, thickness: float
) -> trimesh.Trimesh:
    """Node ``k``'s p-contour ellipsoid (see :func:`confidence_ellipsoid_mesh`)."""
    import trimesh

    a = nodes.axes[k] * float(nodes.radius(p))
    m = nodes.means[k]
    if nodes.dim == 2:
        a3 = np.zeros((3, 3))
        a3[:2, :2] = a
        a3[2, 2] = thickness
        a, m = a3, np.append(m, 0.0)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    vertices = sphere.vertices @ a.T + m
    return trimesh.Trimesh(vertices=vertices, faces=sphere.faces, process=False)


def map_scene(
    model: MapLike, p: float = 0.9, height: float = 0.1, subdivisions: int = 2
) -> trimesh.Scene:
    """The whole map as a trimesh Scene, one mesh ``node_<k>`` per node.

    3-D nodes are ellipsoids; 2-D nodes are their p-contours extruded to prisms ``height`` metres
    tall (standing on z = 0), the usual way to show a floor map in a 3-D viewer.
    """
    import trimesh

    nodes = as_nodes(model)
    if nodes.dim not in (2, 3):
        raise ValueError(f"need (K, 2) or (K, 3) means, got {nodes.means.shape}")
    scene = trimesh.Scene()
    if nodes.dim == 3:
        for k in range(nodes.n_nodes):
            mesh = _ellipsoid_mesh(nodes, k, p, subdivisions, 0.0)
            scene.add_geometry(mesh, node_name=f"node_{k}", geom_name=f"node_{k}")
        return scene
    rings = ellipse_rings(nodes, p, 32, "inscribed")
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
