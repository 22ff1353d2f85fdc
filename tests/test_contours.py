"""Confidence contours, C-space path polygons, ellipsoid meshes and exports."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import shapely
from fakes import map_of
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2
from shapely.geometry import Point, Polygon

from hecmap.contours import (
    confidence_ellipsoid_mesh,
    ellipse_rings,
    map_scene,
    node_polygons,
    path_polygons,
)
from hecmap.io.exports import export_glb, polygons_geojson
from hecmap.nodes import chi2_radius


def mahal2(points: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
    d = points - mean
    return np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov), d)


COV = np.array([[2.0, 0.8], [0.8, 0.6]])
MEAN = np.array([1.0, -2.0])
NODE = map_of(MEAN[None], COV[None])


def ring_of(
    mean: object, cov: object, p: float, n: int, convention: str = "inscribed"
) -> np.ndarray:
    """The p-contour ring of one node (the first row of :func:`ellipse_rings`)."""
    node = map_of(np.asarray(mean, float)[None], np.asarray(cov, float)[None])
    return ellipse_rings(node, p, n, convention)[0]  # type: ignore[arg-type]


def test_contour_radius_matches_chi2_and_2d_closed_form() -> None:
    assert chi2_radius(0.9, 2) == pytest.approx(math.sqrt(-2 * math.log(0.1)))
    assert chi2_radius(0.9, 2) == pytest.approx(2.1460, abs=1e-4)
    assert chi2_radius(0.95, 3) == pytest.approx(math.sqrt(chi2.ppf(0.95, 3)))
    np.testing.assert_allclose(chi2_radius([0.5, 0.9], 2), np.sqrt(chi2.ppf([0.5, 0.9], 2)))
    assert NODE.radius(0.9) == chi2_radius(0.9, 2)  # the one place p becomes a radius
    for bad in (1.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="confidence"):
            chi2_radius(bad, 2)
        with pytest.raises(ValueError, match="confidence"):
            ellipse_rings(NODE, bad)


def test_inscribed_vertices_lie_on_the_contour() -> None:
    ring = ring_of(MEAN, COV, 0.9, 24, "inscribed")
    assert ring.shape == (24, 2)
    np.testing.assert_allclose(mahal2(ring, MEAN, COV), chi2.ppf(0.9, 2), rtol=1e-10)
    assert Polygon(ring).exterior.is_ccw


def test_circumscribed_polygon_contains_the_contour_with_tangent_edges() -> None:
    n = 12
    ring = ring_of(MEAN, COV, 0.9, n, "circumscribed")
    r2 = chi2.ppf(0.9, 2)
    np.testing.assert_allclose(mahal2(ring, MEAN, COV), r2 / math.cos(math.pi / n) ** 2)
    mids = 0.5 * (ring + np.roll(ring, -1, axis=0))  # tangent points in whitened space
    np.testing.assert_allclose(mahal2(mids, MEAN, COV), r2, rtol=1e-10)
    fine = Polygon(ring_of(MEAN, COV, 0.9, 2000, "inscribed"))
    assert Polygon(ring).buffer(1e-9).contains(fine)


def test_rings_are_oriented_along_the_major_axis() -> None:
    lam, phi = np.linalg.eigh(COV)
    major = phi[:, -1]
    ring = ring_of(MEAN, COV, 0.9, 16, "inscribed")
    v0 = ring[0] - MEAN
    assert abs(abs(v0 @ major) / np.linalg.norm(v0) - 1.0) < 1e-12
    assert np.linalg.norm(v0) == pytest.approx(chi2_radius(0.9) * math.sqrt(lam[-1]))


def test_contours_are_nested_in_p() -> None:
    small = Polygon(ring_of(MEAN, COV, 0.5, 32, "circumscribed"))
    big = Polygon(ring_of(MEAN, COV, 0.9, 32, "inscribed"))
    assert big.contains(small)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(1, 6),
    st.integers(3, 40),
    st.sampled_from(["inscribed", "circumscribed"]),
    st.integers(0, 2**31 - 1),
)
def test_ellipse_rings_equal_one_at_a_time(k: int, n: int, convention: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    means = rng.normal(0, 5, (k, 2))
    a = rng.normal(0, 1, (k, 2, 2))
    covs = a @ np.swapaxes(a, 1, 2) + 0.01 * np.eye(2)
    rings = ellipse_rings(map_of(means, covs), 0.8, n, convention)  # type: ignore[arg-type]
    assert rings.shape == (k, n, 2)
    for j in range(k):
        np.testing.assert_allclose(rings[j], ring_of(means[j], covs[j], 0.8, n, convention))
        assert Polygon(rings[j]).is_valid and Polygon(rings[j]).exterior.is_ccw


def test_robot_radius_grows_the_contour_by_that_distance() -> None:
    rho = 0.3
    fine = Polygon(ring_of(MEAN, COV, 0.9, 4000, "inscribed"))
    grown = fine.buffer(rho, quad_segs=64)
    ins = ellipse_rings(NODE, 0.9, 64, "inscribed", offset=rho)[0]
    # inscribed: vertices on the exact grown contour (Minkowski sum with a disc)
    np.testing.assert_allclose(shapely.distance(fine.exterior, shapely.points(ins)), rho, atol=1e-5)
    circ = ellipse_rings(NODE, 0.9, 16, "circumscribed", offset=rho)[0]
    assert Polygon(circ).buffer(1e-6).contains(grown)
    assert Polygon(circ).is_valid


def test_degenerate_node_still_makes_a_valid_polygon() -> None:
    ring = ring_of([0, 0], [[1.0, 0.0], [0.0, 0.0]], 0.9, 16, "circumscribed")
    assert Polygon(ring).is_valid and Polygon(ring).area > 0


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="inscribed, circumscribed"):
        ring_of(MEAN, COV, 0.9, 16, "diamond")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n >= 3"):
        ring_of(MEAN, COV, 0.9, 2)
    with pytest.raises(ValueError, match="2-D map"):
        ellipse_rings(map_of(np.zeros((3, 3)), np.repeat(np.eye(3)[None], 3, axis=0)))
    with pytest.raises(ValueError, match="offset"):
        ellipse_rings(NODE, offset=-1.0)
    with pytest.raises(ValueError, match="expected a map"):
        ellipse_rings(MEAN)  # type: ignore[arg-type]


def test_path_polygons_merge_overlapping_nodes() -> None:
    covs = np.repeat(np.diag([0.04, 0.01])[None], 4, axis=0)
    m = map_of([[0, 0], [0.5, 0], [1.0, 0], [5, 5]], covs)
    polys = path_polygons(m, 0.9)
    assert len(polys) == 2  # three overlapping nodes merge; the far one stays alone
    assert all(isinstance(p, Polygon) and p.is_valid for p in polys)
    nodes = node_polygons(m, 0.9)
    union = shapely.union_all(nodes)
    assert shapely.equals(shapely.union_all(polys), union)
    # radius grows them: every node polygon lies inside the grown union
    grown = shapely.union_all(path_polygons(m, 0.9, robot_radius=0.2))
    assert grown.contains(union) and grown.area > union.area


def test_path_polygons_keep_holes_of_a_ring_of_nodes() -> None:
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    means = 3.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    m = map_of(means, np.repeat((0.1 * np.eye(2))[None], 24, axis=0))
    polys = path_polygons(m, 0.9)
    assert len(polys) == 1 and len(polys[0].interiors) == 1
    assert not polys[0].contains(Point(0, 0))


def test_path_polygons_of_an_empty_map() -> None:
    assert path_polygons(map_of(np.zeros((0, 2)), np.zeros((0, 2, 2)))) == []


def test_ellipsoid_mesh_is_the_scaled_rotated_sphere() -> None:
    cov3 = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.2], [0.0, 0.2, 0.5]])
    mean3 = np.array([1.0, 2.0, 3.0])
    mesh = confidence_ellipsoid_mesh(mean3, cov3, 0.9, subdivisions=3)
    d = mesh.vertices - mean3
    np.testing.assert_allclose(
        np.einsum("ni,ij,nj->n", d, np.linalg.inv(cov3), d), chi2.ppf(0.9, 3), rtol=1e-9
    )
    assert mesh.is_watertight and mesh.volume > 0
    exact = 4 / 3 * math.pi * chi2.ppf(0.9, 3) ** 1.5 * math.sqrt(np.linalg.det(cov3))
    assert mesh.volume == pytest.approx(exact, rel=0.02)
    flat = confidence_ellipsoid_mesh([0, 0], np.diag([1.0, 4.0]), 0.9, thickness=0.05)
    assert flat.bounds[1][2] == pytest.approx(0.05)
    assert flat.bounds[1][1] == pytest.approx(2 * chi2_radius(0.9), rel=1e-6)


def test_export_glb_writes_one_mesh_per_node(tmp_path) -> None:
    import trimesh

    m = map_of([[0, 0], [3, 1]], np.repeat(np.diag([0.5, 0.1])[None], 2, axis=0))
    out = export_glb(m, tmp_path / "map.glb", 0.9)
    assert out.read_bytes()[:4] == b"glTF"
    scene = trimesh.load(out)
    assert len(scene.geometry) == 2
    assert len(map_scene(m).geometry) == 2
    m3 = map_of(np.zeros((3, 3)), np.repeat(np.eye(3)[None], 3, axis=0))
    assert len(trimesh.load(export_glb(m3, tmp_path / "m3.glb")).geometry) == 3


def test_polygons_geojson_has_obstacles_and_path(tmp_path) -> None:
    m = map_of([[0, 0], [5, 5]], np.repeat(np.eye(2)[None] * 0.1, 2, axis=0))
    polys = path_polygons(m, 0.9)
    out = tmp_path / "p.geojson"
    doc = polygons_geojson(polys, [[-2, 0], [2, 3]], {"confidence": 0.9}, out=out)
    assert doc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["obstacle", "obstacle", "path"]
    assert doc["features"][2]["geometry"]["type"] == "LineString"
    back = json.loads(out.read_text())
    assert back == doc
    assert shapely.geometry.shape(back["features"][0]["geometry"]).equals(polys[0])


def test_convex_prism_is_a_closed_solid_of_the_right_volume() -> None:
    from hecmap.contours import convex_prism

    ring = ring_of(MEAN, COV, 0.9, 32, "inscribed")
    mesh = convex_prism(ring, 0.25)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume == pytest.approx(Polygon(ring).area * 0.25, rel=1e-9)


def test_cli_export_glb_and_geojson(tmp_path, capsys) -> None:
    import trimesh

    from hecmap.cli import main
    from hecmap.io import load_log
    from hecmap.io.mapfile import load_map, save_map
    from hecmap.model import HECKohonen

    model = HECKohonen(random_state=0).fit(load_log("room").points())
    path = save_map(model, tmp_path / "room.map", source="room")
    glb, gj = tmp_path / "room.glb", tmp_path / "room.geojson"
    assert main(["export", str(path), "--glb", str(glb), "--geojson", str(gj)]) == 0
    assert "nodes" in capsys.readouterr().out
    loaded = load_map(path)
    assert len(trimesh.load(glb).geometry) == len(loaded.means_)
    doc = json.loads(gj.read_text())
    assert len(doc["features"]) == len(path_polygons(loaded, 0.9))
    assert doc["properties"]["confidence"] == 0.9
    assert main(["export", str(path)]) == 2
    assert "nothing to do" in capsys.readouterr().err
