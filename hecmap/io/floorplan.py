"""Floor plans as GeoJSON: the hand-written source of every bundled environment.

A plan is a ``FeatureCollection`` whose features carry ``properties.role``: ``outline``
(Polygon or MultiPolygon: the outer walls, inside is free space), ``obstacle`` (Polygon or
MultiPolygon: furniture, pillars, interior wall blocks) and at most one ``path`` (LineString: the
default robot waypoints), in metres in a local frame; the layout is in ``docs/formats.md``. Every
fault raises :class:`~hecmap.errors.PlanFormatError` naming the file and the feature.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely
from shapely.errors import ShapelyError
from shapely.geometry import LineString, MultiPolygon, Polygon, mapping, shape
from shapely.validation import explain_validity

from hecmap.data import bundled_plan, bundled_plans
from hecmap.errors import PlanFormatError
from hecmap.floorplan import FloorPlan, path_fault
from hecmap.io._files import read_bounded

__all__ = ["MAX_COORDINATE", "load_plan", "plan_from_geojson", "plan_to_geojson"]

FloatArray = npt.NDArray[np.float64]

#: Largest plan coordinate accepted (m): a floor plan is local, and the geometry stays exact.
MAX_COORDINATE = 1e6
_ROLES = ("outline", "obstacle", "path")


def plan_from_geojson(source: str | Path) -> FloorPlan:
    """A plan from a GeoJSON file path or GeoJSON text.

    Raises :class:`PlanFormatError` naming the file and feature index for bad input.
    """
    text, where, default_name = _read_source(source)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanFormatError(
            where, f"not JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})"
        ) from None
    except RecursionError:
        raise PlanFormatError(where, "JSON nested too deeply") from None
    except ValueError as exc:  # e.g. an integer literal beyond Python's digit limit
        raise PlanFormatError(where, f"not JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise PlanFormatError(where, 'expected a GeoJSON object with "type": "FeatureCollection"')
    features = data.get("features")
    if not isinstance(features, list):
        raise PlanFormatError(where, '"features" must be a list')
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise PlanFormatError(where, '"name" must be a string')

    outlines: list[Polygon] = []
    obstacles: list[Polygon] = []
    path: FloatArray | None = None
    for i, feat in enumerate(features):
        role, geom = _parse_feature(feat, where, i)
        if role == "path":
            if path is not None:
                raise PlanFormatError(where, "a second path (only one is allowed)", i)
            if not isinstance(geom, LineString):
                raise PlanFormatError(
                    where, f"a path must be a LineString, got {geom.geom_type}", i
                )
            path = np.asarray(geom.coords, dtype=np.float64)[:, :2]
            continue
        if not isinstance(geom, Polygon | MultiPolygon):
            raise PlanFormatError(
                where, f"an {role} must be a Polygon or MultiPolygon, got {geom.geom_type}", i
            )
        if not geom.is_valid:
            raise PlanFormatError(where, f"invalid {role} polygon: {explain_validity(geom)}", i)
        parts = list(geom.geoms) if isinstance(geom, MultiPolygon) else [geom]
        (outlines if role == "outline" else obstacles).extend(parts)
    if not outlines:
        raise PlanFormatError(where, 'no feature with role "outline" (the outer walls)')
    try:
        plan = FloorPlan.from_polygons(shapely.union_all(outlines), obstacles, path, name)
    except (ValueError, ShapelyError) as exc:
        raise PlanFormatError(where, str(exc)) from None
    if path is not None:
        _check_path(plan, where, features)
    return plan


def plan_to_geojson(plan: FloorPlan) -> str:
    """The plan as GeoJSON text: one outline per free-space part, one obstacle per hole.

    ``plan_from_geojson(plan_to_geojson(plan))`` gives back the same free space and path.
    """
    parts = list(plan.free.geoms) if isinstance(plan.free, MultiPolygon) else [plan.free]
    features: list[dict[str, Any]] = []
    for part in parts:
        features.append(_feature("outline", Polygon(part.exterior)))
        features.extend(_feature("obstacle", Polygon(hole)) for hole in part.interiors)
    if len(plan.path):
        features.append(_feature("path", LineString(plan.path)))
    doc = {"type": "FeatureCollection", "name": plan.name, "features": features}
    return json.dumps(doc, indent=1) + "\n"


def load_plan(name_or_path: str | Path) -> FloorPlan:
    """A bundled plan by name (``"room"``, ``"floor"``) or a GeoJSON file by path."""
    text = str(name_or_path)
    path = Path(text)
    try:
        missing = not path.exists() or path.is_dir()
    except OSError:  # a name too long, a symlink loop: reading reports the OS error
        missing = False
    if missing:
        bundled = bundled_plan(text)
        if bundled is None:
            what = "is a folder, not a plan file" if path.is_dir() else "no such plan file"
            names = ", ".join(bundled_plans()) or "none"
            raise PlanFormatError(text, f"{what} and not a bundled plan name (bundled: {names})")
        path = bundled
    return plan_from_geojson(path)


def _read_source(source: str | Path) -> tuple[str, str, str]:
    """(text, where-for-errors, default name) of a GeoJSON path or text."""
    if isinstance(source, str) and source.lstrip().startswith(("{", "[")):
        return source, "<geojson text>", ""
    path = Path(source)
    data = read_bounded(path, PlanFormatError, what="plan file", inflate=False)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise PlanFormatError(path, "not UTF-8 text") from None
    default = path.parent.name if path.stem == "plan" and path.parent.name else path.stem
    return text, str(path), default


def _parse_feature(feat: Any, where: str, i: int) -> tuple[str, Any]:
    if not isinstance(feat, dict) or feat.get("type") != "Feature":
        raise PlanFormatError(where, 'expected an object with "type": "Feature"', i)
    props = feat.get("properties")
    role = props.get("role") if isinstance(props, dict) else None
    if role not in _ROLES:
        raise PlanFormatError(
            where, f"properties.role must be one of {', '.join(_ROLES)}, got {role!r}", i
        )
    gj = feat.get("geometry")
    if not isinstance(gj, dict) or "type" not in gj or "coordinates" not in gj:
        raise PlanFormatError(where, 'geometry must be an object with "type" and "coordinates"', i)
    try:
        fault = _coords_fault(gj["coordinates"])
    except RecursionError:
        fault = "coordinates nested too deeply"
    if fault:
        raise PlanFormatError(where, fault, i)
    try:
        geom = shape(gj)
    except Exception as exc:  # shapely raises several types for malformed coordinates
        raise PlanFormatError(where, f"bad {gj.get('type')} geometry: {exc}", i) from None
    if geom.is_empty:
        raise PlanFormatError(where, "empty geometry", i)
    return str(role), geom


def _coords_fault(c: Any) -> str:
    """What is wrong with a nested GeoJSON coordinate list ("" if every leaf is a finite number)."""
    if isinstance(c, list):
        for x in c:
            fault = _coords_fault(x)
            if fault:
                return fault
        return ""
    if isinstance(c, bool) or not isinstance(c, int | float):
        return f"coordinates must be numbers, got {c!r}"
    if not math.isfinite(c):
        return f"non-finite coordinate {c!r}"
    if abs(c) > MAX_COORDINATE:
        return f"coordinate {c!r} out of range (|value| <= {MAX_COORDINATE:g} m)"
    return ""


def _check_path(plan: FloorPlan, where: str, features: list[Any]) -> None:
    index = next(i for i, f in enumerate(features) if f["properties"]["role"] == "path")
    if len(plan.path) < 2:
        raise PlanFormatError(where, "a path needs at least two waypoints", index)
    fault = path_fault(plan.free, plan.path)
    if fault:
        raise PlanFormatError(where, fault, index)


def _feature(role: str, geom: Any) -> dict[str, Any]:
    gj = mapping(geom)
    gj = {"type": gj["type"], "coordinates": _round_coords(gj["coordinates"])}
    return {"type": "Feature", "properties": {"role": role}, "geometry": gj}


def _round_coords(c: Any) -> Any:
    if isinstance(c, int | float):
        return round(float(c), 9)
    return [_round_coords(x) for x in c]
