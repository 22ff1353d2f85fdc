"""Exports for other tools: GeoJSON path polygons (and a planned path), GLB node meshes, and
the Nav2 map pair (a trinary PGM and its YAML, as ``map_saver`` writes them).

Both are written atomically (:func:`hecmap._atomic.atomic_write`). The geometry comes from
:mod:`hecmap.contours` (:func:`~hecmap.contours.path_polygons`,
:func:`~hecmap.contours.map_scene`); this module only turns it into files. The layouts are in
``docs/formats.md``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from shapely.geometry import LineString, Polygon, mapping

from hecmap._atomic import atomic_write, check_target
from hecmap.contours import map_scene
from hecmap.nodes import MapLike, as_nodes
from hecmap.occupancy import OccupancyGrid

__all__ = [
    "export_glb",
    "nav2_image_path",
    "nav2_pgm",
    "nav2_yaml",
    "polygons_geojson",
    "save_nav2",
]

#: map_saver's trinary pixels (occupied, free, unknown) and the thresholds its YAML states.
NAV2_PIXELS = (0, 254, 205)
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196


def export_glb(model: MapLike, path: str | Path, p: float = 0.9, height: float = 0.1) -> Path:
    """Write the map's p-confidence nodes as a binary glTF (GLB) file (atomic); returns the path.

    See :func:`hecmap.contours.map_scene` for what each node becomes.
    """
    if as_nodes(model).n_nodes == 0:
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


def nav2_pgm(grid: OccupancyGrid) -> bytes:
    """The binary P5 PGM map_saver writes: occupied 0, free 254, unknown 205, rows flipped (the
    image's first row is the grid's highest ``y``).

    Under map_server's trinary rule ``p = (255 - pixel) / 255``: 0 gives 1.0 > 0.65 (occupied),
    254 gives 0.004 < 0.196 (free) and 205 gives 0.19608, between the thresholds (unknown).
    """
    from hecmap.occupancy import FREE, OCCUPIED

    h, w = grid.shape
    lut = np.full(256, NAV2_PIXELS[2], dtype=np.uint8)
    lut[OCCUPIED] = NAV2_PIXELS[0]
    lut[FREE] = NAV2_PIXELS[1]
    pixels = lut[grid.cells.astype(np.uint8)][::-1]
    header = f"P5\n# CREATOR: hecmap {grid.resolution:.3f} m/pix\n{w} {h}\n255\n"
    return header.encode("ascii") + pixels.tobytes()


def nav2_yaml(grid: OccupancyGrid, image: str) -> str:
    """The map_server YAML of ``grid`` stored in the image file named ``image``."""
    ox, oy = (float(v) for v in grid.origin)
    return (
        f"image: {image}\n"
        "mode: trinary\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{ox!r}, {oy!r}, 0.0]\n"
        "negate: 0\n"
        f"occupied_thresh: {OCCUPIED_THRESH}\n"
        f"free_thresh: {FREE_THRESH}\n"
    )


def nav2_image_path(path: str | os.PathLike[str]) -> Path:
    """The PGM that :func:`save_nav2` writes beside the YAML ``path`` (same stem)."""
    return Path(path).with_suffix(".pgm")


def save_nav2(grid: OccupancyGrid, path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Write ``grid`` as ``path`` (YAML: ``image``, ``mode: trinary``, ``resolution``, ``origin`` =
    the lower-left corner, ``negate: 0``, the thresholds) and the PGM beside it (same stem).

    Each file is written atomically, the image first, so a YAML file on disk always names a
    complete image. Returns ``(yaml path, pgm path)``.
    """
    target = Path(path)
    if target.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"{target}: a Nav2 map file ends in .yaml")
    image = nav2_image_path(target)
    check_target(image)  # both refused before either is written (a FIFO, a folder, ...)
    check_target(target)
    atomic_write(image, nav2_pgm(grid))
    atomic_write(target, nav2_yaml(grid, image.name).encode("utf-8"))
    return target, image
