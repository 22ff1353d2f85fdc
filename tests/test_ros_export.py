"""Nav2 and MCAP exports read back with the ecosystem's own readers (Pillow, PyYAML, rosbags)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from hecmap.contours import ellipse_rings, node_polygons, path_polygons
from hecmap.io import load_log
from hecmap.io.exports import save_nav2
from hecmap.io.mcap import MAP_TOPIC, MARKER_TOPIC, log_messages, map_messages, save_mcap
from hecmap.model import HECKohonen
from hecmap.occupancy import beam_cells, keepout_grid, occupancy_grid

yaml = pytest.importorskip("yaml", reason="PyYAML is in the test extra")
Image = pytest.importorskip("PIL.Image", reason="Pillow is in the test extra")


@pytest.fixture(scope="module")
def room():
    log = load_log("room")
    model = HECKohonen(random_state=0, epochs=40).fit(log.points())
    return model, log


def _map_server(yaml_path: Path) -> tuple[dict, np.ndarray]:
    """What Nav2's map_server does with the pair, trinary mode: (YAML, cells row 0 = lowest y)."""
    meta = yaml.safe_load(yaml_path.read_text())
    image = np.asarray(Image.open(yaml_path.parent / meta["image"]), dtype=np.float64)
    p = (255.0 - image) / 255.0 if not meta["negate"] else image / 255.0
    cells = np.full(image.shape, -1, dtype=np.int8)
    cells[p > meta["occupied_thresh"]] = 100
    cells[p < meta["free_thresh"]] = 0
    return meta, cells[::-1]  # image rows go down from the top; the grid's go up


def _centres(meta: dict, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    h, w = shape
    r = meta["resolution"]
    x = meta["origin"][0] + (np.arange(w) + 0.5) * r
    y = meta["origin"][1] + (np.arange(h) + 0.5) * r
    return np.meshgrid(x, y)


def test_nav2_pair_reads_back_to_the_polygons_and_the_swept_beams(room, tmp_path: Path) -> None:
    model, log = room
    grid = occupancy_grid(model, resolution=0.05, p=0.9, log=log)
    yaml_path, image = save_nav2(grid, tmp_path / "room.yaml")
    meta, cells = _map_server(yaml_path)
    assert meta["mode"] == "trinary" and meta["image"] == image.name == "room.pgm"
    assert (meta["negate"], meta["occupied_thresh"], meta["free_thresh"]) == (0, 0.65, 0.196)
    assert image.read_bytes().startswith(b"P5\n") and Image.open(image).mode == "L"
    gx, gy = _centres(meta, cells.shape)
    # Occupied: each node's own polygon, tested cell by cell (no merge, no growth).
    occupied = np.zeros(cells.shape, dtype=bool)
    for poly in node_polygons(model, 0.9):
        occupied |= shapely.contains_xy(poly, gx, gy)
    free = beam_cells(log, np.array(meta["origin"][:2]), cells.shape, meta["resolution"])
    want = np.where(occupied, 100, np.where(free, 0, -1))
    np.testing.assert_array_equal(cells, want)
    assert (cells == 0).sum() > 1000 and (cells == 100).sum() > 1000 and (cells == -1).sum() > 100
    assert meta["origin"][2] == 0.0 and np.allclose(meta["origin"][:2], grid.origin)


def test_beam_cells_on_one_laser_beam() -> None:
    from fakes import scan_log

    log = scan_log(np.array([1.0]), np.array([0.0]), beam_deg=0.0, max_range=10.0)
    free = beam_cells(log, np.array([-0.5, -0.5]), (10, 30), 0.1)
    row = free[5]  # y in [0, 0.1): the beam along +x from (0, 0)
    assert row[5:14].all() and not row[15:].any()  # free up to half a cell short of 1 m
    assert free.sum() == row.sum()


def test_explored_geometry_gives_the_free_cells(room) -> None:
    model, _ = room
    explored = shapely.box(-1.0, -1.0, 9.0, 8.0)
    grid = occupancy_grid(model, resolution=0.1, explored=explored)
    x, y = grid.centers()
    gx, gy = np.meshgrid(x, y)
    inside = shapely.contains_xy(explored, gx, gy)
    obstacle = shapely.contains_xy(shapely.union_all(path_polygons(model, 0.9)), gx, gy)
    np.testing.assert_array_equal(grid.cells == 0, inside & ~obstacle)
    keep = keepout_grid(model, grid)
    np.testing.assert_array_equal(keep.cells == 100, obstacle)
    assert set(np.unique(keep.cells).tolist()) == {0, 100}


def test_mcap_reads_back_to_the_same_grid_and_markers(room, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    model, log = room
    grid = occupancy_grid(model, resolution=0.05, log=log)
    plan = np.array([[1.0, 1.0], [3.0, 2.0], [6.5, 5.0]])
    t0 = float(log.time.min())
    out = save_mcap(
        tmp_path / "room.mcap", map_messages(grid, model, 0.9, plan, t0) + list(log_messages(log))
    )
    got: dict[str, list] = {}
    with AnyReader([out]) as reader:
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    (occ,) = got[MAP_TOPIC]
    assert (occ.info.width, occ.info.height) == (grid.shape[1], grid.shape[0])
    assert occ.info.resolution == pytest.approx(0.05)
    np.testing.assert_allclose(
        [occ.info.origin.position.x, occ.info.origin.position.y], grid.origin
    )
    np.testing.assert_array_equal(np.asarray(occ.data).reshape(grid.shape), grid.cells)
    (array,) = got[MARKER_TOPIC]
    markers = {m.ns: m for m in array.markers}
    assert set(markers) == {"nodes", "polygons", "plan"}
    nodes = np.array([[p.x, p.y] for p in markers["nodes"].points]).reshape(-1, 2, 2)
    rings = ellipse_rings(model, 0.9, 32, "inscribed")
    np.testing.assert_allclose(nodes[:, 0], rings.reshape(-1, 2))
    np.testing.assert_allclose(nodes[:, 1], np.roll(rings, -1, axis=1).reshape(-1, 2))
    edges = sum(
        len(r.coords) - 1 for g in path_polygons(model, 0.9) for r in (g.exterior, *g.interiors)
    )
    assert len(markers["polygons"].points) == 2 * edges
    np.testing.assert_allclose([[p.x, p.y] for p in markers["plan"].points], plan)
    assert markers["plan"].type == 4 and markers["nodes"].type == 5
    # The log's scans and poses, each at its own time.
    assert len(got["/odom"]) == log.n_scans
    assert sum(len(c.points) if hasattr(c, "points") else c.width for c in got["/scan_points"]) > 0
    back = load_log(out)
    np.testing.assert_allclose(
        np.sort(back.points(), axis=0), np.sort(log.points(), axis=0), atol=1e-5
    )


def test_failed_exports_leave_the_last_good_files(room, tmp_path: Path) -> None:
    model, log = room
    grid = occupancy_grid(model, resolution=0.1, log=log)
    good = save_mcap(tmp_path / "room.mcap", map_messages(grid, model, 0.9))
    before = good.read_bytes()
    broken = [*map_messages(grid, model, 0.9), ("/x", "nav_msgs/msg/Odometry", 5, object())]
    with pytest.raises(Exception):  # noqa: B017 - whatever rosbags raises, the file is kept
        save_mcap(good, broken)
    assert good.read_bytes() == before
    save_nav2(grid, tmp_path / "room.yaml")
    with pytest.raises(ValueError, match=r"ends in \.yaml"):
        save_nav2(grid, tmp_path / "room.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["room.mcap", "room.pgm", "room.yaml"]
