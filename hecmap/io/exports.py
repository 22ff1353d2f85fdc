"""Exports for other tools: GeoJSON path polygons (and a planned path), GLB node meshes.

Both are written atomically (:func:`hecmap._atomic.atomic_write`). The geometry comes from
:mod:`hecmap.contours` (:func:`~hecmap.contours.path_polygons`,
:func:`~hecmap.contours.map_scene`); this module only turns it into files. The layouts are in
``docs/formats.md``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from shapely.geometry import LineString, Polygon, mapping

from hecmap._atomic import atomic_write
from hecmap.contours import map_scene
from hecmap.nodes import MapLike, as_nodes

__all__ = ["export_glb", "polygons_geojson"]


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
