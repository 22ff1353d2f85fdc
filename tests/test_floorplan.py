"""Tests of floor plans: the FloorPlan type and its GeoJSON format (bad input, fuzz, bundled)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box

from hecmap.errors import PlanFormatError
from hecmap.floorplan import FloorPlan
from hecmap.io.floorplan import load_plan, plan_from_geojson, plan_to_geojson

ROOT = Path(__file__).resolve().parent.parent
BUNDLED = ("room", "floor")


# --- floor plans ---------------------------------------------------------------------------------


def test_plan_from_polygons_segments_bounds_and_holes() -> None:
    plan = FloorPlan.from_polygons(box(0, 0, 8, 6), [box(3, 2, 4, 3)], [[1, 1], [7, 1]], "t")
    seg = plan.segments()
    assert seg.shape == (8, 4)  # 4 outer walls + 4 obstacle faces
    assert plan.bounds == (0.0, 0.0, 8.0, 6.0)
    assert plan.free.area == pytest.approx(48.0 - 1.0)
    assert not plan.free.contains(Point(3.5, 2.5))
    # An obstacle against a wall merges into the outline: no face hidden inside the wall.
    plan2 = FloorPlan.from_polygons(box(0, 0, 8, 6), [box(7, 1, 8, 2)])
    assert plan2.walls.length == pytest.approx(28.0 + 2.0)


def test_geojson_round_trip() -> None:
    plan = load_plan("room")
    again = plan_from_geojson(plan_to_geojson(plan))
    assert again.free.symmetric_difference(plan.free).area < 1e-9
    np.testing.assert_array_equal(again.path, plan.path)
    assert again.name == plan.name == "room"


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_plans_load_with_path_in_free_space(name: str) -> None:
    plan = load_plan(name)
    assert plan.name == name
    assert len(plan.path) >= 2
    assert plan.free.contains(LineString(plan.path))
    # The robot (ring radius 0.2 m) keeps clear of every surface along its path.
    assert LineString(plan.path).distance(plan.walls) > 0.45  # doorways are 1 m wide
    assert load_plan(ROOT / "static_data" / name / "plan.geojson").free.equals(plan.free)


def _doc(*features: dict) -> str:
    return json.dumps({"type": "FeatureCollection", "features": list(features)})


def _feat(role: object, kind: str, coords: object) -> dict:
    return {
        "type": "Feature",
        "properties": {"role": role},
        "geometry": {"type": kind, "coordinates": coords},
    }


_SQUARE = [[[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]]]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{not json", "not JSON (line 1"),
        ("[" * 100_000, "JSON nested too deeply"),
        ("[" + "1" * 5000 + "]", "not JSON (Exceeds the limit"),
        (b"\xff\xfe{".decode("latin-1"), "not JSON"),
        (
            _doc(_feat("outline", "Polygon", [[[0, 0], [1e300, 0], [4, 4], [0, 0]]])),
            "feature 0: coordinate 1e+300 out of range",
        ),
        (json.dumps({"type": "Feature"}), "FeatureCollection"),
        (json.dumps({"type": "FeatureCollection", "features": 3}), '"features" must be a list'),
        (
            _doc(_feat("outline", "Polygon", _SQUARE), _feat("wall", "Polygon", _SQUARE)),
            "feature 1: properties.role must be one of outline, obstacle, path, got 'wall'",
        ),
        (_doc(_feat("outline", "LineString", [[0, 0], [1, 1]])), "feature 0: an outline must be"),
        (
            _doc(_feat("outline", "Polygon", [[[0, 0], [2, 2], [2, 0], [0, 2], [0, 0]]])),
            "feature 0: invalid outline polygon",
        ),
        (_doc(_feat("outline", "Polygon", [[[0, 0], [1, 0]]])), "feature 0: bad Polygon geometry"),
        (_doc(_feat("obstacle", "Polygon", _SQUARE)), 'no feature with role "outline"'),
        (
            _doc(
                _feat("outline", "Polygon", _SQUARE), _feat("path", "LineString", [[1, 1], [9, 1]])
            ),
            "feature 1: path leg 0",
        ),
        (
            _doc(_feat("outline", "Polygon", _SQUARE), _feat("path", "Point", [1, 1])),
            "feature 1: a path must be a LineString",
        ),
        (
            _doc(_feat("outline", "Polygon", [[[0, 0], [float("nan"), 0], [4, 4], [0, 0]]])),
            "feature 0: non-finite coordinate",
        ),
        (
            _doc(_feat("outline", "Polygon", _SQUARE), _feat("obstacle", "Polygon", _SQUARE)),
            "no free space",
        ),
        (_doc({"type": "Feature", "properties": {"role": "outline"}}), "feature 0: geometry"),
        (
            _doc(_feat("outline", "Polygon", [[[0, 0], ["a", 0], [4, 4], [0, 0]]])),
            "feature 0: coordinates must be numbers, got 'a'",
        ),
    ],
)
def test_bad_geojson_errors_name_the_file_and_feature(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "bad.geojson"
    path.write_text(text)
    with pytest.raises(PlanFormatError) as info:
        plan_from_geojson(path)
    assert str(path) in str(info.value)
    assert message in str(info.value)
    assert isinstance(info.value, ValueError)


def test_unreadable_plan_files(tmp_path: Path) -> None:
    with pytest.raises(PlanFormatError, match="no such plan file"):
        plan_from_geojson(tmp_path / "missing.geojson")
    (tmp_path / "bin.geojson").write_bytes(b"\xff\xfe\x00{")
    with pytest.raises(PlanFormatError, match="not UTF-8"):
        plan_from_geojson(tmp_path / "bin.geojson")
    with pytest.raises(PlanFormatError, match="is a folder"):
        load_plan(tmp_path)


def test_unknown_plan_name_lists_bundled() -> None:
    with pytest.raises(PlanFormatError, match=r"bundled: .*room"):
        load_plan("no-such-plan")


_NUM = st.one_of(
    st.floats(-10, 10), st.integers(-3, 12), st.just(float("nan")), st.just("1"), st.none()
)
_COORDS = st.recursive(st.lists(_NUM, max_size=4), lambda c: st.lists(c, max_size=6), max_leaves=40)
_GEOM = st.fixed_dictionaries(
    {
        "type": st.sampled_from(
            ["Polygon", "MultiPolygon", "LineString", "Point", "GeometryCollection", "Nope"]
        ),
        "coordinates": _COORDS,
    }
)
_FEATURE = st.one_of(
    st.fixed_dictionaries(
        {
            "type": st.just("Feature"),
            "properties": st.fixed_dictionaries(
                {"role": st.sampled_from(["outline", "obstacle", "path", "x", 3])}
            ),
            "geometry": _GEOM,
        }
    ),
    st.none(),
    st.integers(),
    st.dictionaries(st.sampled_from(["type", "geometry", "properties"]), st.integers()),
)


@settings(max_examples=80, deadline=None)
@given(features=st.lists(_FEATURE, max_size=4), name=st.one_of(st.text(max_size=5), st.integers()))
def test_random_geojson_raises_only_plan_format_error(features: list, name: object) -> None:
    text = json.dumps({"type": "FeatureCollection", "name": name, "features": features})
    try:
        plan = plan_from_geojson(text)
    except PlanFormatError as exc:
        assert "<geojson text>" in str(exc)
    else:
        assert not plan.free.is_empty


@settings(max_examples=60, deadline=None)
@given(cut=st.integers(0, 10_000))
def test_truncated_bundled_plan_raises_only_plan_format_error(cut: int) -> None:
    text = (ROOT / "static_data" / "room" / "plan.geojson").read_text()
    cut = cut % len(text)
    with pytest.raises(PlanFormatError):
        plan_from_geojson(text[:cut] if text[:cut].lstrip() else "{")
