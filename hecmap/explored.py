"""Explored space: the region a log's sensor has seen free, as one compact polygon.

A sonar reading of range r says the beam's cone holds no echoing surface nearer than r: the
circular sector from the transducer out to r is free over the central :data:`CONE_FRACTION` of
``beam_width``, and out to the neighbouring transducer's range over the outer quarters (grazing
surfaces do not echo). A laser beam is a ray; it is
given the angular spacing of its scan as its width, so that neighbouring rays tile the fan
between them. The explored space is the union of all these sectors, simplified (by
``tolerance`` metres) to a compact polygon that planning can stay inside
(:func:`hecmap.planning.plan`, ``explored=True``) and the map file can store.

A specular surface met at a grazing angle returns nothing, so a cone can also pass *through* a wall
that runs along it and report a farther surface (a corridor's end): its sector then covers the wall
and the room behind it. Given the map (``surfaces``, :func:`attach` passes the model trained on the
same log), every ray of a fan that crosses a node's core (its calibrated
:data:`~hecmap.confidence.CORE_P` contour) and ends beyond the node's whole :data:`FAR_P` contour
(the return is not this node's) stops where it enters the core, when it meets the node at a grazing
angle (within :data:`GRAZING_ANGLE` of the node's major axis, which runs along the surface): a
surface there, seen edge-on, that could not echo. A round node (major/minor below
:data:`ELONGATION`) has no surface direction and stops every such ray. A ray that crosses an
elongated node squarely would have echoed off a real surface there, so it passes: a phantom arc in
front of a doorway, from the jambs' corner echoes, does not close the doorway's explored space.

Readings without a return (at or beyond ``max_range``) are left out: a missing echo (specular
reflection, dropout) says nothing reliable about free space. Point files have no sensor poses,
so they have no explored space. A map carries its explored space as ``explored`` on a
:class:`hecmap.nodes.Nodes` value or ``explored_`` on a fitted model (set from the log it was
trained on by :func:`attach`, grown by ``HECKohonen.update(..., explored=...)``).
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
import numpy.typing as npt
import shapely
from shapely.geometry import MultiPolygon, Polygon

from hecmap import se2
from hecmap.confidence import CORE_P, EXTENT_P

if TYPE_CHECKING:  # hecmap.nodes imports scipy: the upload parser's child imports this module
    from hecmap.nodes import MapLike

Region: TypeAlias = "Polygon | MultiPolygon"

#: Default simplification of the union (metres): a few centimetres keeps a room's explored
#: space to a few hundred vertices while moving its edge by at most this much.
TOLERANCE = 0.02
#: Arc points per sector (the sector's curved edge is a polyline through them).
ARC_POINTS = 5
#: Fraction of a sonar cone counted as seen free out to its range: the central half. A cone's
#: range is that of the nearest surface that echoes, and a surface met at a grazing angle inside
#: the cone does not echo (specular), so the cone's edges can pass through walls: the outer
#: quarters reach only as far as the neighbouring transducer's range on their side (which faces
#: such a wall more squarely). On the bundled floor whole cones let 46 of 300 paths out through
#: walls; this, none (bench_planning's floor-plan table).
CONE_FRACTION = 0.5
#: A ray within this angle of a node's major axis meets the surface the node lies along at a
#: grazing angle: specular surfaces do not echo beyond a critical incidence of about 65 degrees
#: from their normal (the simulator's default, typical of smooth walls for ultrasound).
GRAZING_ANGLE = np.deg2rad(25.0)
#: A ray stops where it enters a grazing node's core (:data:`~hecmap.confidence.CORE_P`) provided
#: it ends beyond the node's whole extent (this contour): the return is not the node's own.
FAR_P = EXTENT_P
#: Nodes rounder than this ratio of standard deviations (major / minor) have no surface
#: direction: every ray crossing their core is stopped, at any angle.
ELONGATION = 3.0
#: What plan() says (once, as a warning) about a map that has no explored space.
NO_EXPLORED_SPACE = (
    "this map has no explored space (a version-1 map file or a point file): planning treats "
    "everything the nodes leave free as free"
)


class UnexploredWarning(UserWarning):
    """Planning on a map without an explored space: unknown space counts as free."""


def sectors(
    pose: npt.ArrayLike,
    rng: npt.ArrayLike,
    bearing: npt.ArrayLike,
    offset: npt.ArrayLike,
    width: float | npt.ArrayLike,
    arc_points: int = ARC_POINTS,
) -> npt.NDArray[np.float64]:
    """The swept sector of each reading as a ring, (N, arc_points + 1, 2).

    ``pose`` (N, 3) robot poses, ``rng`` (N,) ranges, ``bearing`` (N,) transducer axes and
    ``offset`` (N, 2) transducer mounts in the robot frame, ``width`` the full cone angle(s).
    Vertex 0 is the transducer, the others lie on the arc at the range.
    """
    pz = np.asarray(pose, dtype=np.float64).reshape(-1, 3)
    r = np.asarray(rng, dtype=np.float64).reshape(-1)
    b = np.asarray(bearing, dtype=np.float64).reshape(-1)
    off = np.asarray(offset, dtype=np.float64).reshape(-1, 2)
    half = 0.5 * np.broadcast_to(np.asarray(width, dtype=np.float64), r.shape)
    apex = se2.apply(pz, off)  # the transducers in the world
    frac = np.linspace(-1.0, 1.0, int(arc_points))
    ang = (pz[:, 2] + b)[:, None] + half[:, None] * frac[None, :]  # (N, k)
    arc = apex[:, None, :] + r[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return np.concatenate([apex[:, None, :], arc], axis=1)


def _beam_widths(log: Any) -> npt.NDArray[np.float64]:
    """Each reading's cone angle: the log's beam width, or for rays the scan's beam spacing."""
    n = len(log.range)
    if float(log.beam_width) > 0.0:
        return np.full(n, CONE_FRACTION * float(log.beam_width))
    width = np.full(n, 0.0)
    order = np.lexsort((log.bearing, log.scan))
    b, sc = log.bearing[order], log.scan[order]
    gap = np.diff(b)
    same = sc[1:] == sc[:-1]
    spacing = np.where(same, gap, np.inf)
    # Each ray gets the smaller of the gaps to its neighbours in the same scan.
    left = np.r_[np.inf, spacing]
    right = np.r_[spacing, np.inf]
    w = np.minimum(left, right)
    w[~np.isfinite(w)] = 0.0
    width[order] = w
    return width


def _neighbour_ranges(log: Any) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Each reading's neighbours in its ring reading (the transducers next to it in bearing,
    cyclically): their ranges on the lower and the higher bearing side (inf: no return)."""
    n = len(log.range)
    b = np.mod(log.bearing, 2.0 * np.pi)
    order = np.lexsort((b, log.scan))
    sc = log.scan[order]
    r = np.where(log.valid(), log.range, np.inf)[order]
    starts = np.r_[0, np.flatnonzero(sc[1:] != sc[:-1]) + 1]
    ends = np.r_[starts[1:], n] - 1
    idx = np.arange(n)
    first = np.repeat(starts, ends - starts + 1)
    last = np.repeat(ends, ends - starts + 1)
    prev = np.where(idx == first, last, idx - 1)
    nxt = np.where(idx == last, first, idx + 1)
    lower = np.empty(n)
    higher = np.empty(n)
    lower[order] = r[prev]
    higher[order] = r[nxt]
    return lower, higher


def swept_area(
    log: Any, tolerance: float = TOLERANCE, surfaces: MapLike | None = None
) -> Region | None:
    """The explored space of a log (a :class:`hecmap.log.SonarLog`), or None without poses.

    The union of the returned readings' sectors, simplified by ``tolerance`` metres (holes
    and parts smaller than a square of that side are dropped). With ``surfaces`` (a map of the
    same place), the sonar fans' rays stop at the grazing surfaces its nodes mark (see the
    module notes). None for point logs and logs with no returned reading.
    """
    if getattr(log, "kind", "sonar") == "points" or len(log.range) == 0:
        return None
    widths = _beam_widths(log)
    keep = log.valid() & (widths > 0.0)  # a lone laser ray has no spacing, so no width
    if not np.any(keep):
        return None
    width = widths[keep]
    pose, rng, bearing, offset = (
        log.pose[keep],
        log.range[keep],
        log.bearing[keep],
        log.offset[keep],
    )
    if float(log.beam_width) > 0.0:
        # The cone's outer quarters reach only as far as the neighbouring transducer's range
        # on that side: a wall the cone meets at a grazing angle (no echo) faces the neighbour.
        low, high = _neighbour_ranges(log)
        low, high = low[keep], high[keep]
        q = 0.5 * (1.0 - CONE_FRACTION) * float(log.beam_width)
        step = 0.5 * (CONE_FRACTION + 0.5 * (1.0 - CONE_FRACTION)) * float(log.beam_width)
        centre = sectors(pose, rng, bearing, offset, width)
        lower = sectors(pose, np.minimum(rng, low), bearing - step, offset, q)
        higher = sectors(pose, np.minimum(rng, high), bearing + step, offset, q)
        # The three sectors share the apex and adjoin in angle: one stepped fan per reading
        # (apex, lower arc, centre arc, higher arc) is their union, and a third of the polygons
        # with no shared edges to merge makes the union below 3-4x faster.
        rings = np.concatenate([centre[:, :1], lower[:, 1:], centre[:, 1:], higher[:, 1:]], 1)
        if surfaces is not None:
            rings = stop_at_grazing(rings, surfaces)
        polys = shapely.polygons(rings)
    else:
        polys = _ray_fans(pose, rng, bearing, offset, width)
    polys = polys[shapely.is_valid(polys) & (shapely.area(polys) > 0.0)]
    return compact(shapely.union_all(polys), tolerance)


def _ray_fans(
    pose: npt.NDArray[np.float64],
    rng: npt.NDArray[np.float64],
    bearing: npt.NDArray[np.float64],
    offset: npt.NDArray[np.float64],
    width: npt.NDArray[np.float64],
) -> npt.NDArray[Any]:
    """The rays' sectors merged into one stepped fan per run of rays that tile each other.

    Rays from one apex whose sectors meet edge to edge (a laser scan's neighbours, in bearing
    order) form a star-shaped polygon (apex, then each ray's arc); a run is cut where sectors
    leave a gap or overlap, or where the fan would turn through more than a quarter turn (so
    it stays simple).
    The union is the same, from about a hundredth as many polygons.
    """
    apex_x, apex_y = se2.apply(pose, offset).T
    heading = pose[:, 2] + bearing
    order = np.lexsort((heading, apex_y, apex_x))
    ax, ay, h, w = apex_x[order], apex_y[order], heading[order], width[order]
    same_apex = (ax[1:] == ax[:-1]) & (ay[1:] == ay[:-1])
    # Edge to edge within a hundredth of a beam (bearings read from float32 clouds jitter).
    tiles = np.abs((h[1:] - 0.5 * w[1:]) - (h[:-1] + 0.5 * w[:-1])) <= 0.01 * w[1:]
    new_run = np.r_[True, ~(same_apex & tiles)]
    run = np.cumsum(new_run) - 1
    start = (h - 0.5 * w)[new_run][run]
    quarter = np.floor((h + 0.5 * w - start) / (0.5 * np.pi)).astype(np.int64)  # cut every 90 deg
    new_fan = new_run | np.r_[True, (quarter[1:] != quarter[:-1])]
    fan = np.cumsum(new_fan) - 1
    rings = sectors(pose[order], rng[order], bearing[order], offset[order], w)  # (N, 1 + k, 2)
    n, k = rings.shape[0], rings.shape[1] - 1
    # A fan's vertices: its apex once, then each ray's arc, in bearing order (rank within fan).
    arcs = rings[:, 1:, :].reshape(-1, 2)
    arc_fan = np.repeat(fan, k)
    first = np.flatnonzero(new_fan)
    coords = np.concatenate([rings[first, 0, :], arcs])
    ids = np.concatenate([fan[first], arc_fan])
    rank = np.concatenate([np.full(first.size, -1), np.arange(n * k)])
    pick = np.lexsort((rank, ids))
    return shapely.polygons(shapely.linearrings(coords[pick], indices=ids[pick]))


def stop_at_grazing(rings: npt.NDArray[np.float64], surfaces: MapLike) -> npt.NDArray[np.float64]:
    """Fans (N, 1 + k, 2) (vertex 0 the apex, the others the ends of its rays) with every ray
    shortened to where it enters the core of a node it grazes and crosses (module notes).

    Rays and nodes are paired by their bounding boxes (an STRtree), then tested in chunks of
    pairs in whitened space: the ray's entry and exit of a node's contour are the roots of a
    quadratic.
    """
    from hecmap.nodes import as_nodes

    nodes = as_nodes(surfaces)
    out = np.array(rings, dtype=np.float64, copy=True)
    if nodes.dim != 2 or nodes.n_nodes == 0 or len(out) == 0:
        return out
    sig = nodes.sigmas
    live = np.flatnonzero(nodes.counts > 0)
    if len(live) == 0:
        return out
    r_core, r_far = (float(x) for x in nodes.radius(np.array([CORE_P, FAR_P])))
    means, whiten = nodes.means[live], nodes.whiteners[live]
    major = nodes.eigenvectors[live][:, :, 0]  # (K', 2) unit vectors along the surface
    reach = r_far * np.sqrt(np.diagonal(nodes.covariances[live], axis1=1, axis2=2))
    boxes = shapely.box(*(means - reach).T, *(means + reach).T)
    lo, hi = out.min(axis=1), out.max(axis=1)
    tree = shapely.STRtree(boxes)
    fan, node = tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]), "intersects")
    if len(fan) == 0:
        return out
    apex = out[:, 0, :]
    ray = out[:, 1:, :] - apex[:, None, :]  # (N, k, 2)
    length = np.linalg.norm(ray, axis=-1)
    unit = ray / np.maximum(length, 1e-300)[..., None]
    stop = length.copy()
    cos_graze = math.cos(GRAZING_ANGLE)
    chunk = max(1, 2_000_000 // max(ray.shape[1], 1))
    for s0 in range(0, len(fan), chunk):
        f, k = fan[s0 : s0 + chunk], node[s0 : s0 + chunk]
        w = whiten[k]  # (P, 2, 2)
        a = np.einsum("pij,pj->pi", w, apex[f] - means[k])  # apex, whitened (P, 2)
        v = np.einsum("pij,pkj->pki", w, unit[f])  # ray directions, whitened (P, k, 2)
        vv = np.maximum(np.einsum("pki,pki->pk", v, v), 1e-300)
        av = np.einsum("pi,pki->pk", a, v)
        aa = np.einsum("pi,pi->p", a, a)[:, None]
        graze = np.abs(unit[f] @ major[k][:, :, None])[..., 0] >= cos_graze
        graze |= (sig[live[k], 0] < ELONGATION * sig[live[k], 1])[:, None]
        disc = av * av - vv * (aa - r_core**2)
        with np.errstate(invalid="ignore"):
            enter = (-av - np.sqrt(disc)) / vv
            leave = (-av + np.sqrt(disc)) / vv
        end = a[:, None, :] + length[f][..., None] * v  # the ray's end, whitened (P, k, 2)
        beyond = np.einsum("pki,pki->pk", end, end) > r_far**2
        cut = graze & (disc > 0.0) & (enter > 0.0) & (leave < length[f]) & beyond
        if np.any(cut):
            pf, pk = np.nonzero(cut)
            np.minimum.at(stop, (f[pf], pk), enter[pf, pk])
    out[:, 1:, :] = apex[:, None, :] + unit * np.maximum(stop, 1e-3)[..., None]
    return out


def compact(region: Any, tolerance: float = TOLERANCE) -> Region | None:
    """``region`` simplified by ``tolerance`` (topology kept), slivers, specks and pin-holes
    smaller than ``tolerance``² dropped; None when nothing is left."""
    geom = shapely.simplify(region, tolerance, preserve_topology=True)
    geom = shapely.make_valid(geom)
    parts = []
    for part in shapely.get_parts(geom):
        if not isinstance(part, Polygon) or part.area <= tolerance**2:
            continue
        holes = [h for h in part.interiors if Polygon(h).area > tolerance**2]
        parts.append(Polygon(part.exterior, holes))
    if not parts:
        return None
    merged = shapely.union_all(parts)
    return merged if isinstance(merged, Polygon | MultiPolygon) else None


def grow(region: Region | None, more: Region | None, tolerance: float = TOLERANCE) -> Region | None:
    """The union of two explored spaces (either may be None), compacted again."""
    if region is None:
        return more
    if more is None:
        return region
    return compact(shapely.union(region, more), tolerance)


def explored_space(map: Any) -> Region | None:
    """The explored space a map carries (``Nodes.explored`` or a model's ``explored_``, which
    its ``nodes_`` carry too), or None."""
    for name in ("explored", "explored_"):
        value = getattr(map, name, None)
        if isinstance(value, Polygon | MultiPolygon) and not value.is_empty:
            return value
    return None


def attach(model: Any, log: Any, tolerance: float = TOLERANCE) -> Any:
    """Set ``model.explored_`` to the swept area of the log it was trained on, its rays stopped
    at the grazing surfaces the model's nodes mark; returns model."""
    model.explored_ = swept_area(log, tolerance, surfaces=model)
    return model


def to_arrays(region: Region) -> dict[str, npt.NDArray[Any]]:
    """A region as flat arrays (shapely's ragged layout): coordinates and ring/polygon offsets."""
    multi = region if isinstance(region, MultiPolygon) else MultiPolygon([region])
    _, coords, (rings, polys, _parts) = shapely.to_ragged_array([multi])
    return {
        "explored_coords_": np.asarray(coords, dtype=np.float64),
        "explored_rings_": np.asarray(rings, dtype=np.int64),
        "explored_polygons_": np.asarray(polys, dtype=np.int64),
    }


def from_arrays(coords: npt.ArrayLike, rings: npt.ArrayLike, polygons: npt.ArrayLike) -> Region:
    """The region stored by :func:`to_arrays`; raises ValueError when the arrays disagree."""
    xy = np.asarray(coords, dtype=np.float64)
    r = np.asarray(rings, dtype=np.int64)
    p = np.asarray(polygons, dtype=np.int64)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 4:
        raise ValueError(f"explored coordinates must be (M >= 4, 2), got {xy.shape}")
    if not np.isfinite(xy).all():
        raise ValueError("explored coordinates hold NaN or inf")
    for name, off, top in (("rings", r, len(xy)), ("polygons", p, len(r) - 1)):
        if (
            off.ndim != 1
            or len(off) < 2
            or off[0] != 0
            or off[-1] != top
            or np.any(np.diff(off) < 1)
        ):
            raise ValueError(f"explored {name} offsets are inconsistent")
    if np.any(np.diff(r) < 4):
        raise ValueError("an explored ring has fewer than 4 coordinates")
    parts = np.array([0, len(p) - 1], dtype=np.int64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geom = shapely.from_ragged_array(shapely.GeometryType.MULTIPOLYGON, xy, (r, p, parts))[0]
    if not geom.is_valid:
        raise ValueError(
            f"explored region is not a valid polygon ({shapely.is_valid_reason(geom)})"
        )
    return geom.geoms[0] if len(geom.geoms) == 1 else geom
