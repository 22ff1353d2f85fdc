"""SVG pictures: valid standalone XML whose geometry lands where the world coordinates say."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from hecmap.contours import path_polygons
from hecmap.nodes import Nodes, chi2_radius
from hecmap.render import geometry_path_data, render_svg, save_svg

SVG = "{http://www.w3.org/2000/svg}"
NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


@pytest.fixture
def two_nodes() -> Nodes:
    means = np.array([[1.0, 1.0], [4.0, 2.0]])
    covs = np.array([[[0.04, 0.0], [0.0, 0.01]], [[0.02, 0.01], [0.01, 0.03]]])
    return Nodes(means, covs, np.array([50, 40]))


def _paths(svg: str) -> dict[str, ET.Element]:
    """The drawn layers by their <title> (first word), e.g. 'points', 'path', '2'."""
    root = ET.fromstring(svg)
    assert root.tag == f"{SVG}svg"
    out = {}
    for el in root.iter(f"{SVG}path"):
        title = el.find(f"{SVG}title")
        if title is not None and title.text:
            out[title.text] = el
    return out


def _subpaths(d: str) -> list[np.ndarray]:
    """Each ``M ... [L ...] [Z]`` sub-path of SVG path data as (n, 2) pixel vertices."""
    chunks = [c for c in re.split(r"(?=M)", d.replace("h0", "")) if c]
    return [np.array([float(v) for v in NUMBER.findall(c)]).reshape(-1, 2) for c in chunks]


def _inverse(svg: str, px: np.ndarray, bounds: tuple[float, float, float, float]) -> np.ndarray:
    """Map pixel coordinates back to the world, from the picture's size and the given bounds."""
    root = ET.fromstring(svg)
    width = float(root.get("width", "0"))
    margin = 12.0
    scale = (width - 2 * margin) / (bounds[2] - bounds[0])
    x = (px[:, 0] - margin) / scale + bounds[0]
    y = bounds[3] - (px[:, 1] - margin) / scale
    return np.column_stack((x, y))


def test_ellipse_vertices_lie_on_the_confidence_contour(two_nodes: Nodes) -> None:
    bounds = (0.0, 0.0, 5.0, 3.0)
    svg = render_svg(two_nodes, confidence=0.9, bounds=bounds, ellipse_vertices=40)
    layer = next(el for t, el in _paths(svg).items() if "confidence ellipses" in t)
    rings = _subpaths(layer.get("d", ""))
    assert len(rings) == 2 and all(r.shape == (40, 2) for r in rings)
    r = float(chi2_radius(0.9, 2))
    for ring, mean, cov in zip(rings, two_nodes.means, two_nodes.covariances, strict=True):
        world = _inverse(svg, ring, bounds)
        diff = world - mean
        md = np.sqrt(np.einsum("ni,ij,nj->n", diff, np.linalg.inv(cov), diff))
        np.testing.assert_allclose(md, r, rtol=0.02)  # 2-decimal pixels -> ~1 % radius error


def test_y_axis_points_up_and_points_are_all_drawn() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 1.0]])
    svg = render_svg(points=pts, bounds=(0.0, 0.0, 2.0, 2.0))
    layer = _paths(svg)["3 points"]
    dots = _subpaths(layer.get("d", ""))
    assert len(dots) == 3
    world = _inverse(svg, np.vstack(dots), (0.0, 0.0, 2.0, 2.0))
    np.testing.assert_allclose(world, pts, atol=0.01)
    assert dots[1][0, 1] < dots[0][0, 1]  # higher y is higher up the picture


def test_many_points_are_thinned_deterministically() -> None:
    pts = np.random.default_rng(0).uniform(0, 10, size=(50_000, 2))
    a = render_svg(points=pts, max_points=1000)
    assert a == render_svg(points=pts, max_points=1000)
    layer = next(el for t, el in _paths(a).items() if t.endswith("points"))
    assert 900 <= len(_subpaths(layer.get("d", ""))) <= 1000


def test_polygons_and_path_are_drawn_with_start_and_goal(two_nodes: Nodes) -> None:
    path = np.array([[0.2, 0.2], [2.5, 2.8], [4.8, 0.2]])
    svg = render_svg(two_nodes, polygons=True, path=path)
    layers = _paths(svg)
    polys = path_polygons(two_nodes, 0.9)
    poly_layer = next(el for t, el in layers.items() if "path polygons" in t)
    n_rings = sum(1 + len(p.interiors) for p in polys)
    assert len(_subpaths(poly_layer.get("d", ""))) == n_rings
    assert poly_layer.get("fill-rule") == "evenodd"
    assert len(_subpaths(layers["path"].get("d", ""))[0]) == 3
    circles = {
        c.find(f"{SVG}title").text: c  # type: ignore[union-attr]
        for c in ET.fromstring(svg).iter(f"{SVG}circle")
    }
    assert set(circles) == {"start", "goal"}
    assert float(circles["start"].get("cx", "0")) < float(circles["goal"].get("cx", "0"))


def test_polygon_holes_become_separate_closed_subpaths() -> None:
    ring = Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], holes=[[(1, 1), (3, 1), (3, 3), (1, 3)]])
    d = geometry_path_data(ring, lambda xy: np.asarray(xy, dtype=float).reshape(-1, 2))
    assert d.count("M") == 2 and d.count("Z") == 2


def test_walls_title_and_scale_bar(two_nodes: Nodes) -> None:
    from shapely.geometry import MultiLineString

    walls = MultiLineString([[(0, 0), (5, 0)], [(5, 0), (5, 3)]])
    svg = render_svg(two_nodes, walls=walls, title="a <room> & more")
    assert "floor plan" in _paths(svg)
    root = ET.fromstring(svg)
    texts = [t.text for t in root.iter(f"{SVG}text")]
    assert "a <room> & more" in texts  # escaped in the file, intact once parsed
    assert any(t and t.endswith(" m") for t in texts)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"confidence": 1.0}, "confidence"),
        ({"confidence": 0.0}, "confidence"),
        ({"points": np.zeros((3, 3))}, "shape"),
        ({"width": 10}, "width"),
        ({"bounds": (0.0, 0.0, 0.0, 1.0)}, "bounds"),
        ({"polygons": True}, "model"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        render_svg(**kwargs)  # type: ignore[arg-type]


def test_three_dimensional_maps_are_refused() -> None:
    fake = Nodes(np.zeros((1, 3)), np.eye(3)[None], np.array([1]))
    with pytest.raises(ValueError, match="2-D"):
        render_svg(fake)


def test_empty_picture_is_still_valid_svg() -> None:
    root = ET.fromstring(render_svg())
    assert root.tag == f"{SVG}svg"


def test_save_svg_is_atomic_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "m.svg"
    target.write_text("old")
    save_svg(render_svg(points=np.zeros((1, 2))), target)
    assert ET.fromstring(target.read_text()).tag == f"{SVG}svg"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.svg"]
    with pytest.raises(OSError):
        save_svg("<svg/>", tmp_path / "missing-folder" / "x.svg")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.svg"]


def test_cli_render_draws_a_trained_map_with_a_plan(tmp_path: Path) -> None:
    from hecmap.cli import main
    from hecmap.io import load_log
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    points = load_log("room").points()
    model = HECKohonen(epochs=20, random_state=0).fit(points)
    save_map(model, tmp_path / "room.map")
    lo, hi = points.min(axis=0), points.max(axis=0)
    start = lo + 0.3 * (hi - lo)
    goal = lo + 0.7 * (hi - lo)
    out = tmp_path / "room.svg"
    argv = ["render", str(tmp_path / "room.map"), "--log", "room", "--svg", str(out)]
    argv += ["--plan", f"{start[0]},{start[1]}:{goal[0]},{goal[1]}"]
    assert main(argv) == 0
    layers = _paths(out.read_text())
    assert f"{len(points)} points" in layers
    assert any("confidence ellipses" in t for t in layers)
    assert any("path polygons" in t for t in layers)
