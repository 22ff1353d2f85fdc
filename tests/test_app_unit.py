"""The inspector without a browser: drawing functions, the worker, the features on a recorder."""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from app_fakes import Notifications, Recorder, built, drawn, model_refuses, read_viser

from app import draw, style
from app.features import Features
from app.features.training import FINISHED_HINT
from app.upload import MAX_UPLOAD_BYTES, ParsedUpload, parse_upload, safe_display_name
from app.worker import Worker
from benchmarks._browser import free_port, wait_for

# --- drawing -----------------------------------------------------------------------------------


def test_ring_segments_close_each_ring() -> None:
    rings = np.array([[[0, 0], [1, 0], [1, 1]], [[5, 5], [6, 5], [6, 6]]], dtype=float)
    seg = draw.ring_segments(rings, z=0.5)
    assert seg.shape == (6, 2, 3) and seg.dtype == np.float32
    np.testing.assert_array_equal(seg[2, 1, :2], rings[0, 0])  # last joins back to first
    np.testing.assert_array_equal(seg[3, 0, :2], rings[1, 0])
    assert np.all(seg[..., 2] == 0.5)
    assert draw.ring_segments(np.zeros((0, 32, 2))).shape == (0, 2, 3)
    with pytest.raises(ValueError, match="shape"):
        draw.ring_segments(np.zeros((3, 2)))


def test_ribbon_mesh_draws_each_segment_as_a_strip_facing_up() -> None:
    """Two triangles a segment, ``width`` wide, running width/2 past both ends (so a ring's
    joints close), counter-clockwise seen from above, at the segments' heights; a zero-length
    segment is a square, none gives an empty mesh."""
    rng = np.random.default_rng(0)
    seg = rng.uniform(-5, 5, (50, 2, 3)).astype(np.float32)
    seg[0, 1] = seg[0, 0]  # zero length
    w = 0.1
    v, f = draw.ribbon_mesh(seg, w)
    assert v.shape == (200, 3) and v.dtype == np.float32
    assert f.shape == (100, 3) and f.dtype == np.uint32 and f.max() == 199
    tri = v[f].astype(np.float64)
    cross = np.cross(tri[:, 1, :2] - tri[:, 0, :2], tri[:, 2, :2] - tri[:, 0, :2])
    assert np.all(cross > 0)  # facing +z, the top-down camera
    quad = v.reshape(50, 4, 3).astype(np.float64)
    a, b = seg[:, 0].astype(np.float64), seg[:, 1].astype(np.float64)
    length = np.hypot(*(b - a)[:, :2].T)
    np.testing.assert_allclose(np.hypot(*(quad[:, 1] - quad[:, 0])[:, :2].T), length + w, atol=1e-5)
    np.testing.assert_allclose(np.hypot(*(quad[:, 3] - quad[:, 0])[:, :2].T), w, atol=1e-5)
    np.testing.assert_allclose(quad[:, [0, 3], 2], a[:, [2, 2]], atol=1e-6)
    np.testing.assert_allclose(quad[:, [1, 2], 2], b[:, [2, 2]], atol=1e-6)
    # Each segment's ends lie on its strip's centre line, width/2 inside the caps.
    mid_start = (quad[:, 0] + quad[:, 3]) / 2
    mid_end = (quad[:, 1] + quad[:, 2]) / 2
    along = (mid_end - mid_start)[:, :2] / (length + w)[:, None]
    np.testing.assert_allclose(mid_start[:, :2] + along * w / 2, a[:, :2], atol=1e-5)
    np.testing.assert_allclose(mid_end[:, :2] - along * w / 2, b[:, :2], atol=1e-5)
    v0, f0 = draw.ribbon_mesh(np.zeros((0, 2, 3), np.float32), w)
    assert v0.shape == (0, 3) and f0.shape == (0, 3)


def test_polyline_and_walls() -> None:
    seg = draw.polyline_segments([[0, 0], [1, 0], [1, 2]])
    assert seg.shape == (2, 2, 3)
    np.testing.assert_array_equal(seg[1].round(6), [[1, 0, 0], [1, 2, 0]])
    assert draw.polyline_segments([[0, 0]]).shape == (0, 2, 3)
    w = draw.wall_segments([[0, 0, 1, 1], [2, 2, 3, 3]])
    np.testing.assert_array_equal(w[1, 1, :2], [3, 3])


def test_polygon_mesh_fills_nonconvex_polygon_with_hole_exactly() -> None:
    u = shapely.Polygon(
        [(0, 0), (4, 0), (4, 4), (3, 4), (3, 1), (1, 1), (1, 4), (0, 4)],
        [[(0.2, 0.2), (0.8, 0.2), (0.8, 0.8), (0.2, 0.8)]],
    )
    tri = shapely.Polygon([(5, 5), (6, 5), (6, 6)])
    v, f = draw.polygon_mesh([u, tri], z=0.1)
    assert v.dtype == np.float32 and f.dtype == np.uint32 and f.shape[1] == 3
    t = v[f][:, :, :2].astype(np.float64)
    signed = 0.5 * (
        (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1])
        - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0])
    )
    assert np.all(signed > 0)  # all counter-clockwise, facing the top-down camera
    assert signed.sum() == pytest.approx(u.area + tri.area, rel=1e-5)
    # No triangle in the hole or in the notch of the U.
    centroids = shapely.points(t.mean(axis=1))
    assert not np.any(shapely.contains(shapely.box(0.2, 0.2, 0.8, 0.8), centroids))
    assert not np.any(shapely.contains(shapely.box(1.01, 1.01, 2.99, 4), centroids))
    v0, f0 = draw.polygon_mesh([])
    assert v0.shape == (0, 3) and f0.shape == (0, 3)


def test_palette_status_camera_ray() -> None:
    pal = draw.node_palette(30)
    assert pal.shape == (30, 3) and pal.dtype == np.uint8
    assert len({tuple(c) for c in pal}) == 30
    assert draw.point_colors([0, 2, 99], 3).shape == (3, 3)
    assert draw.format_status(12, 100, 0.4, 23) == "Epoch 12/100 · rho 0.40 · 23 nodes"
    assert draw.format_status(1, 5, 1.0, 1).endswith("1 node")
    pos, look, up = draw.camera_for_bounds((0, 0, 8, 6), fov=1.0, aspect=1.5)
    assert pos[2] > 0 and look[2] == 0 and tuple(up) == (0, 0, 1)
    assert 0 < look[1] - pos[1] < 0.01 * pos[2]  # tiny -y offset: +y up the screen
    # The whole map is inside the view.
    half_h = pos[2] * math.tan(0.5)
    assert half_h >= 3.0 and half_h * 1.5 >= 4.0
    # With a covered right part the camera shifts right (the map moves left on screen).
    pos2, _, _ = draw.camera_for_bounds((0, 0, 8, 6), fov=1.0, aspect=1.5, covered=0.3)
    assert pos2[0] > pos[0] and pos2[2] >= pos[2]
    # A phone's panel covers the bottom 60 %: the map fills the width above it.
    aspect = 390 / 844
    pos3, look3, _ = draw.camera_for_bounds((0, 0, 8, 6), 1.0, aspect, covered_below=0.6)
    half_h3 = pos3[2] * math.tan(0.5)
    top, bottom = look3[1] + half_h3, look3[1] - half_h3
    free_bottom = bottom + 0.6 * 2 * half_h3  # the panel's top edge, in metres
    assert free_bottom <= 0.0 and top >= 6.0 and half_h3 * aspect >= 4.0  # all of it above
    assert pos3[0] == pytest.approx(4.0)  # no desktop panel width reserved: centred
    assert draw.phone_panel_fraction(390, 844) == draw.phone_panel_fraction(780, 1688) == 0.6
    assert draw.phone_panel_fraction(1200, 720) == draw.phone_panel_fraction(1600, 1700) == 0.0
    np.testing.assert_allclose(draw.ray_ground_point((1, 2, 10), (0, 0, -1)), [1, 2])
    np.testing.assert_allclose(draw.ray_ground_point((0, 0, 4), (1, 0, -2)), [2, 0])
    assert draw.ray_ground_point((0, 0, 4), (1, 0, 0)) is None
    assert draw.ray_ground_point((0, 0, 4), (0, 0, 1)) is None


def test_grid_segments_fall_on_metres() -> None:
    minor, major = draw.grid_segments((-0.4, 0.0, 8.0, 6.5), 0.5)
    assert major.shape[0] > 0 and minor.shape[0] > 0
    xs = major[major[:, 0, 0] == major[:, 1, 0]][:, 0, 0]
    np.testing.assert_allclose(xs, np.round(xs))
    _, w, h = draw.grid_for_bounds((-0.4, 0.0, 8.0, 6.5))
    assert w == 11 and h == 9  # -2..9 and -1..8


def test_robot_and_markers() -> None:
    seg = draw.robot_segments((1.0, 2.0, math.pi / 2), 0.2)
    assert seg.shape == (25, 2, 3)
    np.testing.assert_allclose(seg[-1, 1, :2], [1.0, 2.28], atol=1e-6)  # heading line points +y
    assert draw.cross_segments([[0, 0], [1, 1]], 0.1).shape == (4, 2, 3)
    assert draw.circle_segments([[0, 0]], 1.0, n=8).shape == (8, 2, 3)


# --- the worker --------------------------------------------------------------------------------


def test_worker_runs_in_order_survives_errors_and_coalesces() -> None:
    errors: list[tuple[BaseException, Any]] = []
    w = Worker(lambda e, c: errors.append((e, c)))
    w.start()
    try:
        seen: list[int] = []
        threads: set[str] = set()

        def rec(i: int) -> None:
            threads.add(threading.current_thread().name)
            seen.append(i)

        for i in range(50):
            w.post(lambda i=i: rec(i))
        boom = w.post(lambda: 1 / 0, "boom", client_id=7)
        w.post(lambda: rec(50))
        assert w.call(lambda: len(seen)) == 51
        assert seen == list(range(51)) and threads == {"hecmap-worker"}
        assert isinstance(boom.exception(timeout=5), ZeroDivisionError)
        assert len(errors) == 1 and errors[0][1].label == "boom" and errors[0][1].client_id == 7
        # Keyed commands: only the newest waiting one runs.
        gate = threading.Event()
        w.post(gate.wait)
        ran: list[int] = []
        for i in range(100):
            w.post(lambda i=i: ran.append(i), key="slider")
        gate.set()
        w.call(lambda: None)
        assert ran == [99]
        assert w.alive
    finally:
        w.stop()
    assert not w.alive


def test_worker_idle_paces_and_reports_idle_errors() -> None:
    errors: list[BaseException] = []
    calls: list[float] = []

    def idle() -> float | None:
        calls.append(time.perf_counter())
        if len(calls) == 3:
            raise RuntimeError("idle failed")
        return 0.02 if len(calls) < 8 else None

    # Waits are generous (a loaded 2-core machine may stall a thread for seconds); what is
    # asserted is order and lower bounds, which load cannot break: idle runs again after the wait
    # it returned, and not at all after an error or None until woken.
    w = Worker(lambda e, c: errors.append(e), idle=idle)
    w.start()
    try:
        wait_for(lambda: len(calls) >= 3 and errors, timeout=30)
        assert isinstance(errors[0], RuntimeError)
        time.sleep(0.1)
        assert len(calls) == 3  # an idle error means: not until woken
        w.wake()
        wait_for(lambda: len(calls) >= 8, timeout=30)
        time.sleep(0.1)
        assert len(calls) == 8  # after None it waits for a command or wake()
        assert np.all(np.diff(calls[:3]) >= 0.02 - 1e-3)  # paced by the returned wait
        assert np.all(np.diff(calls[3:8]) >= 0.02 - 1e-3)
        assert w.alive
    finally:
        w.stop()


# --- the features on a recording canvas -------------------------------------------------------


@pytest.fixture(scope="module")
def trained() -> tuple[Features, Recorder]:
    f, rec, _ = built("room")
    f.training.run_to_end()
    return f, rec


def test_load_and_step() -> None:
    f, rec, _ = built("room")
    s, t = f.session, f.training
    assert t.status.content.startswith("Epoch 0/")
    assert rec.count("points") == s.data.points.shape[0] > 1000
    assert rec.count("walls") > 0 and rec.count("ellipses") == 0
    t.reset({"n_nodes": 6, "epochs": 5, "alpha": 0.05, "random_state": 3})
    assert t.step()
    k1 = s.n_nodes
    assert t.status.content == f"Epoch 1/5 · rho {t.state.rho:.2f} · {k1} nodes"
    assert rec.count("ellipses") == 32 * k1 > 0
    assert rec.count("polygons") > 0
    for _ in range(4):
        t.step()
    assert t.state.finished and t.status.content.endswith("done") and t.progress.value == 100
    assert not t.step()  # finished: nothing more to run
    # The model's own rule and message; a refused Reset changes nothing.
    with pytest.raises(ValueError, match=r"^HECKohonen: n_nodes must be .*, got 0$"):
        t.reset({"n_nodes": 0})
    assert t.state.finished and t.state.params["n_nodes"] == 6
    f.view.set_color_by_node(True)
    colors = rec.nodes["points.colors"]
    assert colors.shape == (s.data.points.shape[0], 3) and len(np.unique(colors, axis=0)) > 1
    # Play or Step after the last epoch says why nothing happens; Reset clears that again.
    t.set_playing(True)
    assert not t.state.playing and t.hint.content == FINISHED_HINT
    t.hint.content = ""
    assert not t.step() and t.hint.content == FINISHED_HINT
    t.reset()
    assert t.hint.content == "" and t.step()


def test_explored_space_follows_the_first_epoch_from_a_child_process() -> None:
    """With ``background=True`` (the running inspector) a loaded log is shown and trained at
    once; its explored space and its carved returns are computed in a child process once the
    first epoch is drawn, then drawn, and training starts again on the carved returns. When it
    has finished, the explored space is computed again with the fans stopped at the map's
    grazing surfaces (as ``hecmap train`` stores it), and planning replans inside it. A log
    loaded meanwhile abandons it."""
    from app_fakes import FakeGui, run_now

    from hecmap.arcs import carved_points, fitted_on_carved
    from hecmap.explored import swept_area
    from hecmap.io import load_log

    rec, gui = Recorder(), FakeGui()
    f = Features(rec, background=True)
    f.build(gui, run_now)
    s = f.session
    try:
        f.files.load("floor")
        f.files.open_log("room")  # abandons the floor's, which has not started yet
        assert s.data.explored is None and s.data.explored_pending
        assert s.source_text.content.endswith("· explored space: computing…")
        assert rec.count("explored") == 0 and rec.count("points") == s.data.points.shape[0]
        with pytest.raises(ValueError, match="no map yet"):
            f.files.download_map()
        gui["Run"].click("Step")  # the first drawn epoch starts the job
        assert f.files.explored_job is not None and not f.files.explored_job.waiting
        f.planning.set_robot_radius(0.2)
        s.pick("start")
        s.click([1.3, 1.3])
        s.click([5.2, 4.6])
        assert f.planning.state.plan is not None and not f.planning.state.plan.explored
        with pytest.raises(ValueError, match="still being computed"):
            f.files.download_map()
        assert s.data.returns == "carving" and "carving returns…" in s.source_text.content
        wait_for(lambda: not s.data.explored_pending, timeout=120)
        region = s.data.explored
        assert region is not None and s.data.source == "room"
        log = load_log("room")
        want = swept_area(log)
        assert want is not None and region.symmetric_difference(want).area < 1e-6 * want.area
        assert rec.count("explored") == len(draw.region_segments(region)) > 20
        assert "computing" not in s.source_text.content
        # the map learns the carved returns now: training started again on them
        assert s.data.returns == "carved" and "returns carved" in s.source_text.content
        np.testing.assert_allclose(s.data.points, carved_points(log), atol=1e-9)
        t = f.training
        assert t.state.epoch == 0 and fitted_on_carved(s.model) and s.nodes is None
        assert t.run_to_end() > 0 and t.state.finished
        # the trained map's own explored space: fans stopped at its grazing surfaces
        assert s.data.explored_pending and "computing" in s.source_text.content
        wait_for(lambda: not s.data.explored_pending, timeout=120)
        stopped = swept_area(log, surfaces=s.model.nodes_)
        assert stopped is not None
        assert s.data.explored.symmetric_difference(stopped).area < 1e-6 * stopped.area
        s.pick("start")
        s.click([1.3, 1.3])
        s.click([5.2, 4.6])
        assert f.planning.state.plan is not None and f.planning.state.plan.explored
        assert f.files.download_map()  # now it can be saved, with its explored space
    finally:
        f.close()


def test_an_uploaded_laser_log_is_turned_into_sonar_by_the_parser(intel_log: Any) -> None:
    """The parser emulates the sonar (a fiftieth of a laser log's arrays cross back to the
    server); the new map says it is emulated, as a laser log given on the command line does."""
    from conftest import shared_file

    from hecmap.sonar import emulate_sonar

    content = shared_file("intel-lab/intel-corrected.log").read_bytes()
    action = "train a new map from this log"
    parsed = parse_upload("intel.log", content, action, emulate=True)
    assert parsed.emulated and parsed.log.kind == "sonar"
    want = emulate_sonar(intel_log).points()
    np.testing.assert_allclose(parsed.log.points(), want)
    raw = parse_upload("intel.log", content, action)  # not asked to: the laser log as it is
    assert not raw.emulated and raw.log.kind == "laser"
    f, _, _ = built("room")
    f.files.apply(parsed, 2)
    s = f.session
    assert s.data.emulated and s.data.points.shape == want.shape
    assert "sonar emulated from laser" in s.source_text.content
    f.files.apply(raw, 2)  # the server emulates it itself then: the same map data
    assert s.data.emulated and s.data.points.shape == want.shape


def test_a_large_log_draws_an_even_subsample_of_its_points() -> None:
    from app.session import LoadedData

    n = 3 * style.MAX_DRAWN_POINTS + 7
    points = np.column_stack((np.arange(n, dtype=float), np.zeros(n)))
    data = LoadedData(source="big.log", points=points)
    shown = points[data.drawn]
    assert style.MAX_DRAWN_POINTS // 2 < shown.shape[0] <= style.MAX_DRAWN_POINTS
    assert np.ptp(np.diff(shown[:, 0])) == 0 and shown[0, 0] == 0  # every k-th, evenly
    assert f"{n} points ({shown.shape[0]} drawn)" in data.describe()
    small = LoadedData(points=points[:100])
    assert small.points[small.drawn].shape[0] == 100 and "drawn" not in small.describe()


class FakeClock:
    """Stands in for the ``time`` module of the features: ``perf_counter`` is advanced by hand."""

    def __init__(self) -> None:
        self.now = 1000.0

    def perf_counter(self) -> float:
        return self.now


def test_play_paces_epochs(monkeypatch: pytest.MonkeyPatch) -> None:
    import app.features.localize
    import app.features.planning
    import app.features.training

    clock = FakeClock()
    for module in (app.features.training, app.features.planning, app.features.localize):
        monkeypatch.setattr(module, "time", clock)
    f, _, _ = built("room")
    t = f.training
    t.set_speed(20)
    t.set_playing(True)
    waits = []
    for _ in range(50):  # half a second of ticks, 10 ms apart: 10 epochs at 20 epochs/s
        waits.append(f.session.tick())
        clock.now += 0.01
    assert t.state.epoch == 10
    assert all(w is not None and 0.0 <= w <= 0.05 + 1e-9 for w in waits)  # it asks to be woken
    t.set_playing(False)
    e = t.state.epoch
    f.session.tick()
    assert t.state.epoch == e


def test_confidence_plan_and_relaxation(trained: tuple[Features, Recorder]) -> None:
    f, rec = trained
    s, pl = f.session, f.planning
    s.pick("start")
    s.click([1.3, 1.3])
    s.click([5.2, 4.6])
    assert s.pick_mode is None and pl.state.plan.found
    assert pl.plan_text.content.startswith("Path ") and rec.count("path") >= 1
    area90 = sum(p.area for p in pl.state.polygons)
    faces90 = rec.count("polygons")
    pl.set_confidence(0.6)
    assert sum(p.area for p in pl.state.polygons) < area90
    assert rec.count("polygons") > 0 and faces90 > 0
    assert "p 0.60" in pl.map_text.content and pl.state.plan.found
    with pytest.raises(ValueError, match="confidence"):
        pl.set_confidence(0.3)
    # A goal inside an obstacle: no path, with the planner's reason as a notification.
    pl.set_confidence(0.9)
    inside = s.nodes.means[np.argmax(s.nodes.counts)]
    s.pick("start")
    s.click([1.3, 1.3])
    s.click(inside, client_id=3)
    plan = pl.state.plan
    if not plan.found:
        title, body, cid, err = rec.notes[-1]
        assert title == "No path" and cid == 3 and err and body
        assert pl.plan_text.content.startswith("No path")
    else:  # the planner relaxed p to get out of the obstacle
        assert plan.relaxed and "relaxed" in pl.relaxed_text.content


def test_a_confidence_move_reaches_the_page_in_one_batch() -> None:
    """Ellipses, polygons, path and texts of one slider move are sent inside one atomic block
    of the server (one window for the page: no frame is rendered between them)."""
    f, rec, _ = built("room")
    f.training.run_to_end()

    class Server:
        depth = 0

        @contextlib.contextmanager
        def atomic(self) -> Any:
            self.depth += 1
            try:
                yield
            finally:
                self.depth -= 1

    server = Server()
    seen: list[tuple[str, int]] = []
    seg, mesh = rec.segments, rec.mesh
    rec.server = server  # type: ignore[attr-defined]
    rec.segments = lambda n, *a: (seen.append((n, server.depth)), seg(n, *a))[1]  # type: ignore[method-assign]
    rec.mesh = lambda n, *a: (seen.append((n, server.depth)), mesh(n, *a))[1]  # type: ignore[method-assign]
    f.session.pick("start")
    f.session.click([1.3, 1.3])
    f.session.click([5.2, 4.6])
    seen.clear()
    f.planning.set_confidence(0.7)
    names = {n for n, _ in seen}
    assert {"ellipses", "polygons", "path"} <= names
    assert all(depth == 1 for _, depth in seen) and server.depth == 0
    seen.clear()
    f.planning.set_robot_radius(0.1)
    assert {"polygons", "path"} <= {n for n, _ in seen} and all(d == 1 for _, d in seen)


def test_localizes_dropped_robot(trained: tuple[Features, Recorder]) -> None:
    f, rec = trained
    loc = f.localize
    loc.drop_robot([5.0, 1.5, 0.3])
    est, truth = loc.state.estimate, loc.state.truth
    assert np.hypot(*(est.pose[:2] - truth[:2])) < 0.1
    assert loc.text.content.startswith("Error ")
    assert len(loc.state.animation) >= 2  # the ghost has a climb to show
    while loc.state.animation:
        loc.state.next_frame_at = 0.0
        f.session.tick()
    assert rec.count("ghost") == 25 and rec.count("scan") > 10
    with pytest.raises(ValueError, match=r"wall|outside"):
        loc.drop_robot([-5.0, -5.0, 0.0])


def test_downloads(trained: tuple[Features, Recorder]) -> None:
    from hecmap.io.mapfile import MAP_SUFFIX, decode_map

    f, rec = trained
    content = f.files.download_map(client_id=4)
    cid, name, data = rec.downloads[-1]
    assert cid == 4 and name == f"room{MAP_SUFFIX}" and data == content
    loaded = decode_map(content)
    np.testing.assert_allclose(loaded.means_, f.session.model.means_)
    f.files.download_polygons(client_id=4)
    _, gname, gdata = rec.downloads[-1]
    assert gname.endswith(".geojson")
    doc = json.loads(gdata)
    assert doc["type"] == "FeatureCollection"
    assert sum(feat["properties"]["kind"] == "obstacle" for feat in doc["features"]) == len(
        f.planning.state.polygons
    )


# --- uploads -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("../../etc/passwd", "passwd"),
        ("C:\\Users\\x\\scan.log", "scan.log"),
        ("evil\x00\x07name\n.log", "evilname.log"),
        ("...", "upload"),
        (".bashrc", "bashrc"),
        ("ünï cødé.txt", "uni_cde.txt"),
    ],
)
def test_safe_display_name(name: str, expected: str) -> None:
    assert safe_display_name(name) == expected


def test_parse_upload_rejects_bad_files_with_the_users_name() -> None:
    with pytest.raises(ValueError, match=r"^scan\.log: empty file"):
        parse_upload("../scan.log", b"", "add to map")
    with pytest.raises(ValueError, match="upload limit"):
        parse_upload("big.log", b"x" * (MAX_UPLOAD_BYTES + 1), "add to map")
    with pytest.raises(ValueError) as info:
        parse_upload("../../x/evil.log", b"\x00\xff\xfe garbage" * 20, "add to map")
    msg = str(info.value)
    assert msg.startswith("evil.log") and "hecmap-upload" not in msg and "/tmp" not in msg
    with pytest.raises(ValueError, match="action"):
        parse_upload("a.txt", b"1 2\n", "rm -rf")


def test_upload_add_and_localize(trained: tuple[Features, Recorder], tmp_path: Path) -> None:
    from hecmap.io import load_log, save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log, simulate_scan

    f, rec = trained
    plan = load_plan("room")
    log = simulate_log(plan, np.array([[1.5, 4.8], [6.5, 4.8]]), seed=5)
    data = Path(save_log(log, tmp_path / "more.log")).read_bytes()
    parsed = parse_upload("more.log", data, "add to map")
    n = f.session.data.points.shape[0]
    f.files.apply(parsed, client_id=2)
    assert f.session.data.points.shape[0] == n + log.points().shape[0]
    # the room's map learned carved returns: so does the update (the parser carved them)
    from hecmap.arcs import carved_points, fitted_on_carved

    assert fitted_on_carved(f.session.model)
    np.testing.assert_allclose(f.session.data.points[n:], carved_points(log), atol=1e-9)
    np.testing.assert_array_equal(parsed.axis_points, log.points())
    assert rec.notes[-1][0] == "Map updated" and rec.notes[-1][2] == 2
    # The source line counts the uploaded points apart from the log's.
    m = log.points().shape[0]
    assert f"{n + m} points ({m} from 1 upload) · " in f.session.source_text.content
    # A point file is a robot-frame scan with no known pose: global search.
    scan = simulate_scan(plan, [2.0, 1.5, 0.0], seed=1)
    text = "\n".join(f"{x:.4f} {y:.4f}" for x, y in scan.points).encode()
    parsed = parse_upload("scan.txt", text, "localize this scan")
    f.files.apply(parsed, client_id=2)
    assert f.localize.text.content.startswith("Estimate (")
    assert np.hypot(*(f.localize.state.estimate.pose[:2] - [2.0, 1.5])) < 0.3
    # A sonar log uploaded as a scan keeps its readings: on the carved map they are carved and
    # climbed twice from a guess near its logged pose, as a dropped robot's.
    from hecmap.log import scan_readings

    window = scan_readings(load_log("room"), 40, 12)
    data = Path(save_log(window, tmp_path / "scan.log")).read_bytes()
    parsed = parse_upload("scan.log", data, "localize this scan")
    assert parsed.log is not None and len(parsed.log) == len(window)
    f.files.apply(parsed, client_id=2)
    assert "carved, two climbs" in f.localize.text.content
    err = np.hypot(*(f.localize.state.estimate.pose[:2] - window.pose[0, :2]))
    assert err < 0.1, f.localize.text.content


def test_failed_update_leaves_map_untouched(trained: tuple[Features, Recorder]) -> None:
    from hecmap.io import load_log

    f, _ = trained
    s = f.session
    means = s.nodes.means.copy()
    model = s.model
    points = s.data.points.shape[0]
    log = load_log("room")

    wrong = np.full((5, 3), 1.0)  # wrong dimension: the model refuses it
    with pytest.raises(ValueError, match=r"X_new has 3 features.*fitted with 2"):
        f.files.apply(ParsedUpload("x.log", "add to map", points=wrong))
    np.testing.assert_array_equal(s.model.means_, means)
    assert type(s.model) is type(model)
    np.testing.assert_array_equal(s.nodes.means, means)
    assert s.data.points.shape[0] == points >= log.points().shape[0]


def _parse_in_process(parser: Any, name: str, content: bytes, action: str) -> Any:
    """Submit to an :class:`app.upload.UploadParser` and wait for its outcome."""
    got: list[Any] = []
    parser.submit(name, content, action, got.append)
    return wait_for(lambda: got, timeout=60)[0]


def test_an_added_logs_explored_space_stops_at_the_maps_surfaces(
    trained: tuple[Features, Recorder], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ "Add to map" sends the parser the map's nodes: the upload's explored space has its fans
    stopped at the map's grazing surfaces (as the log's own, hecmap.explored.attach), while its
    returns are still carved against the uncut fans."""
    from hecmap.arcs import carved_points
    from hecmap.explored import swept_area
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    f, _ = trained
    log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=5)
    data = Path(save_log(log, tmp_path / "more.log")).read_bytes()
    sent: dict[str, Any] = {}

    def submit(name: str, content: bytes, action: str, done: Any, *rest: Any) -> None:
        sent.update(action=action, rest=rest)

    monkeypatch.setattr(f.files.parser, "submit", submit)
    f.files.upload("more.log", data, "add to map", 2)
    assert sent["action"] == "add to map" and sent["rest"][1] is f.session.model.nodes_
    f.files.upload("scan.log", data, "localize this scan", 2)
    assert sent["rest"][1] is None  # only an added log's space joins the map's
    nodes = f.session.model.nodes_
    parsed = parse_upload("more.log", data, "add to map", surfaces=nodes)
    cut, uncut = swept_area(log, surfaces=nodes), swept_area(log)
    assert cut is not None and uncut is not None and cut.area < uncut.area
    assert parsed.explored.symmetric_difference(cut).area < 1e-9
    np.testing.assert_allclose(parsed.points, carved_points(log, uncut), atol=1e-9)


def test_upload_parser_parses_in_its_own_process(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import multiprocessing
    import os
    import tempfile

    from app.upload import UploadParser
    from hecmap.arcs import carved_points
    from hecmap.io import load_log, save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "private"))
    (tmp_path / "private").mkdir()
    log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=5)
    data = Path(save_log(log, tmp_path / "more.log")).read_bytes()
    before = {p.pid for p in multiprocessing.active_children()}
    parser = UploadParser()
    try:
        good = _parse_in_process(parser, "../more.log", data, "add to map")
        assert good.parsed is not None and good.parsed.name == "more.log" and not good.message
        more = load_log(tmp_path / "more.log")  # a sonar log: carved, and on the axis beside
        np.testing.assert_allclose(good.parsed.points, carved_points(more), atol=1e-12)
        np.testing.assert_array_equal(good.parsed.axis_points, more.points())
        children = [p for p in multiprocessing.active_children() if p.pid not in before]
        assert len(children) == 1 and children[0].pid != os.getpid()
        # A bad file comes back as a message naming the user's file (the library's exception
        # cannot be unpickled, so it never crosses the process boundary).
        bad = _parse_in_process(parser, "x/evil.log", b"\x00\xff garbage" * 50, "add to map")
        assert bad.parsed is None and bad.message.startswith("evil.log") and not bad.bug
        assert "hecmap-upload" not in bad.message and str(tmp_path) not in bad.message
        with pytest.raises(ValueError, match="empty file"):
            parser.submit("e.log", b"", "add to map", lambda _: None)
        # The parser process dies (say, out of memory): the next upload gets a fresh one.
        children[0].kill()
        children[0].join(10)
        again = _parse_in_process(parser, "more.log", data, "add to map")
        assert again.parsed is not None and again.parsed.points.shape == good.parsed.points.shape
        assert list((tmp_path / "private").iterdir()) == []  # every private copy removed
    finally:
        parser.close()
    wait_for(lambda: not [p for p in multiprocessing.active_children() if p.pid not in before])
    with pytest.raises(RuntimeError, match="closed"):
        parser.submit("more.log", data, "add to map", lambda _: None)


# --- the inspector without a browser -----------------------------------------------------------


def test_inspector_survives_bad_commands_and_refuses_big_uploads() -> None:
    from app.server import Inspector

    app = Inspector("room", port=free_port())
    notes = Notifications(app.canvas)
    f = app.features
    try:
        assert app.server.get_host() == "127.0.0.1"
        app.post(lambda: f.planning.set_confidence(5.0), "replan")
        app.post(lambda: f.localize.drop_robot([1.0, 1.0, 0.0]), "localize")  # no map yet
        app.worker.call(lambda: None)
        assert len(notes.errors()) == 2 and "confidence" in notes.errors()[0]
        assert notes.last[0] == "Localize failed" and notes.last[3] is True
        assert app.worker.alive
        assert app.worker.call(f.training.step) is True
        # the first epoch starts the carving, whose arrival restarts training: let it land
        wait_for(lambda: f.session.data.returns != "carving", timeout=60)
        epoch, points = app.worker.call(lambda: (f.training.state.epoch, f.session.data.points))
        f.files.upload("big.log", b"0" * (MAX_UPLOAD_BYTES + 10), "add to map", None)
        assert notes.last[0] == "Upload refused"
        f.files.upload("../../bad.log", b"\x00garbage", "add to map", None)
        wait_for(lambda: notes.titled("Upload rejected"), timeout=20)
        assert "bad.log" in notes.titled("Upload rejected")[-1]
        assert f.training.state.epoch == epoch and f.session.data.points is points
        # A bad parameter typed into the panel: Reset shows the model's message, once.
        f.training.boxes["n_nodes"].value = 0
        before = len(notes.sent)
        app.post(lambda: f.training.reset({"n_nodes": 0}), "reset")
        app.worker.call(lambda: None)
        assert notes.sent[before:] == [("Reset failed", model_refuses(n_nodes=0), None, True)]
        assert f.training.state.epoch == epoch  # the map is as it was
    finally:
        app.close()


def test_cli_warns_on_public_host(capsys: pytest.CaptureFixture[str]) -> None:
    from app.__main__ import build_parser, main

    args = build_parser().parse_args([])
    assert (args.source, args.host, args.port, args.map_path) == ("room", "127.0.0.1", 8080, None)
    assert main(["--port", "0"]) == 2
    assert main(["/nonexistent/file.log", "--host", "0.0.0.0", "--port", str(free_port())]) == 2
    err = capsys.readouterr().err
    assert "WARNING" in err and "anyone" in err and "error:" in err


def test_inspector_guards_uploads_and_localizes_on_marker_release() -> None:
    import viser
    import viser.transforms as tf
    from viser import _messages

    from app.server import Inspector

    app = Inspector("room", port=free_port())
    notes = Notifications(app.canvas)
    f = app.features
    try:
        # An oversized upload is dropped as soon as its size is announced (before any part).
        ws = app.server._websock_server
        msg = _messages.FileTransferStartUpload(
            source_component_uuid=f.files.upload_button._impl.uuid,
            transfer_uuid="t-1",
            filename="../huge.log",
            mime_type="application/octet-stream",
            part_count=50,
            size_bytes=MAX_UPLOAD_BYTES + 1,
        )
        for cb in ws._incoming_handlers[_messages.FileTransferStartUpload]:
            cb(0, msg)
        assert "t-1" not in app.server.gui._current_file_upload_states
        assert notes.last[0] == "Upload refused"
        # Releasing the robot marker after a drag localizes at its pose (on the map of the
        # room's carved returns, once they have arrived from the child process).
        wait_for(lambda: f.session.data.returns == "carved", timeout=120)
        app.worker.call(f.training.run_to_end)
        marker = app.canvas.robot
        assert marker is not None
        marker.position = (5.0, 1.5, 0.0)
        marker.wxyz = tf.SO3.from_z_radians(0.4).wxyz
        event = viser.TransformControlsEvent(
            client=None, client_id=None, target=marker, phase="end"
        )
        for cb in marker._impl_aux.update_cb:
            cb(event)
        app.worker.call(lambda: None)
        st = f.localize.state
        assert st.truth is not None and abs(st.truth[2] - 0.4) < 1e-6
        assert np.hypot(*(st.estimate.pose[:2] - st.truth[:2])) < 0.1
        assert f.localize.text.content.startswith("Error ")
    finally:
        app.close()


def test_console_script_prints_url_and_serves() -> None:
    import subprocess
    import sys
    import urllib.request

    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "room", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = ""
        deadline = time.time() + 60
        while "hecmap inspector:" not in line and time.time() < deadline:
            line = proc.stdout.readline() if proc.stdout else ""
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert f"http://localhost:{port}" in line
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as resp:
            assert resp.status == 200 and b"<html" in resp.read(2000).lower()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_starts_from_a_saved_map(trained: tuple[Features, Recorder], tmp_path: Path) -> None:
    from hecmap.io.mapfile import MAP_SUFFIX, encode_map

    f, _ = trained
    path = tmp_path / f"room{MAP_SUFFIX}"
    path.write_bytes(encode_map(f.session.model))
    f2, rec, gui = built("room", map_path=str(path))
    t = f2.training
    assert t.state.finished and t.state.fit_iter is None
    assert gui["Epochs"].value == t.state.params["epochs"] == f.session.model.n_epochs_
    np.testing.assert_allclose(f2.session.nodes.means, f.session.model.means_)
    assert rec.count("ellipses") == 32 * f2.session.n_nodes and rec.count("polygons") > 0
    f2.localize.drop_robot([5.0, 1.5, 0.0])
    st = f2.localize.state
    assert np.hypot(*(st.estimate.pose[:2] - st.truth[:2])) < 0.1


def test_concurrent_tabs_do_not_race() -> None:
    """Four 'tabs' fire commands at once; the worker serializes them and nothing breaks."""
    from app.server import Inspector

    app = Inspector("room", port=free_port())
    notes = Notifications(app.canvas)
    f = app.features
    s, t = f.session, f.training
    try:
        app.worker.call(lambda: [t.step() for _ in range(30)])
        app.worker.call(lambda: (s.pick("start"), s.click([1.3, 1.3]), s.click([5.2, 4.6])))

        def tab(seed: int) -> None:
            rng = np.random.default_rng(seed)
            for _ in range(40):
                r = rng.integers(4)
                if r == 0:
                    p = round(float(rng.uniform(0.5, 0.99)), 2)
                    app.post(
                        lambda p=p: f.planning.set_confidence(p), "replan", seed, key="confidence"
                    )
                elif r == 1:
                    app.post(t.step, "step", seed)
                elif r == 2:
                    xy = rng.uniform([1.2, 1.2], [6.8, 1.8])
                    app.post(
                        lambda xy=xy: f.localize.drop_robot([xy[0], xy[1], 0.0]), "localize", seed
                    )
                else:
                    on = bool(rng.integers(2))
                    app.post(lambda on=on: t.set_playing(on), "play", seed)
                time.sleep(float(rng.uniform(0, 0.01)))

        threads = [threading.Thread(target=tab, args=(i,)) for i in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        app.worker.call(lambda: t.set_playing(False))
        assert app.worker.alive and notes.errors() == []
        k = app.worker.call(lambda: s.n_nodes)
        assert drawn(app.canvas, "ellipses") == 32 * k
        assert t.status.content.startswith(f"Epoch {t.state.epoch}/")
    finally:
        app.close()


def test_replanning_after_epochs_is_debounced() -> None:
    f, _, _ = built("room")
    s, t, pl = f.session, f.training, f.planning
    for _ in range(20):
        t.step()
    s.pick("start")
    s.click([1.3, 1.3])
    s.click([5.2, 4.6])
    first = pl.state.plan
    assert first is not None
    for _ in range(5):
        t.step()
    assert pl.state.plan is first  # five epochs, no replan yet
    time.sleep(0.2)
    s.tick()
    assert pl.state.plan is not first and pl.state.plan.found  # one replan, for the newest map


class _FakeCamera:
    """The parts of a viser CameraHandle the canvas's framing reads and writes."""

    def __init__(self) -> None:
        self.position = np.array([3.0, 3.0, 3.0])
        self.look_at = np.zeros(3)
        self.up_direction = np.array([0.0, 0.0, 1.0])
        self.fov = math.radians(75.0)
        self.image_width, self.image_height = 1200, 720

    @property
    def aspect(self) -> float:
        return self.image_width / self.image_height


class _FakeClient:
    client_id = 7

    def __init__(self) -> None:
        self.camera = _FakeCamera()

    def atomic(self) -> Any:
        return contextlib.nullcontext()


def test_tab_is_framed_left_of_the_panel_and_reframed_until_the_user_moves() -> None:
    import viser

    from app.canvas import PANEL_PX, ViserCanvas

    assert draw.panel_fraction(1200, PANEL_PX) == pytest.approx(0.35)
    assert draw.panel_fraction(800, PANEL_PX) == pytest.approx(PANEL_PX / 800)
    assert draw.panel_fraction(560, PANEL_PX) == 0.0  # phone-sized: the panel is a bottom sheet
    lb = draw.labelled_bounds((-0.4, 0.0, 8.0, 6.5))
    assert lb[0] < -0.4 and lb[1] < 0.0 and lb[2:] == (8.0, 6.5)

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        canvas = ViserCanvas(server)
        canvas.frame((-0.4, 0.0, 8.0, 6.5))
        client = _FakeClient()
        cam = client.camera
        canvas.frame_client(client)  # type: ignore[arg-type]
        framed = np.array(cam.position)
        # Shifted right of the map's centre (x = 3.8): the map sits left of the panel.
        assert framed[0] > 3.8 + 1.0 and abs(cam.look_at[0] - framed[0]) < 1e-9
        # The browser applies the initial camera afterwards: the tab is framed again.
        init = server.initial_camera
        cam.position, cam.look_at = np.array(init.position), np.array(init.look_at)
        canvas._on_camera(client, cam)  # type: ignore[arg-type]
        np.testing.assert_allclose(cam.position, framed)
        # The window grows while the view is untouched: re-fitted to the new size.
        cam.image_width = 1600
        canvas._on_camera(client, cam)  # type: ignore[arg-type]
        wider = np.array(cam.position)
        assert not np.allclose(wider, framed)
        # The user moves the camera, then resizes: their view is left alone.
        moved = wider + np.array([1.0, 0.5, -2.0])
        cam.position = moved.copy()
        cam.image_width = 1300
        canvas._on_camera(client, cam)  # type: ignore[arg-type]
        np.testing.assert_allclose(cam.position, moved)
        canvas.forget_client(client)  # type: ignore[arg-type]
        assert client.client_id not in canvas._framed
    finally:
        server.stop()


def test_snapshot_file_replays_the_training_epoch_by_epoch() -> None:
    """Save snapshot writes a .viser file that holds every kept epoch's ellipses on viser's
    playback timeline, and ends on the map as it is; reading the file back finds them."""
    from app.features.replay import SNAPSHOT_SECONDS
    from app.server import Inspector

    app = Inspector("room", port=free_port())
    f = app.features
    try:
        for _ in range(12):
            app.worker.call(f.training.step)
        content = app.worker.call(lambda: f.pictures.save_snapshot(None))
        kept = [h.nodes.n_nodes for h in f.replay.history]
        live = drawn(app.canvas, "ellipses")
    finally:
        app.close()
    duration, messages = read_viser(content)
    assert duration == pytest.approx(SNAPSHOT_SECONDS * len(kept))
    types = {m["type"] for _, m in messages}
    assert {"MeshMessage", "PointCloudMessage", "ThemeConfigurationMessage"} <= types
    updates = [
        (t, m["updates"]["faces"].size // 6)  # (2N, 3) triangles: N segments drawn as strips
        for t, m in messages
        if m["type"] == "SceneNodeUpdateMessage"
        and m["name"] == "/ellipses"
        and "faces" in m["updates"]
    ]
    # After the scene's own state: one frame per epoch, SNAPSHOT_SECONDS apart, then the end.
    frames = updates[-(len(kept) + 1) :]
    times = [t for t, _ in frames]
    assert times == pytest.approx([SNAPSHOT_SECONDS * i for i in range(len(kept) + 1)])
    assert [n for _, n in frames[:-1]] == [32 * k for k in kept]
    assert frames[-1][1] == live == 32 * kept[-1]
    assert len(set(kept)) > 1  # the map changed during those epochs: a replay, not a still


def test_canvas_lights_the_map_flat_and_draws_many_points_square() -> None:
    """The scene viser serializes for a new tab: no environment map, no default lights, one
    ambient light that shows each mesh's own colour (pi); the sonar points square, the few
    large dots (start, goal) round."""
    import viser

    from app.canvas import AMBIENT, ViserCanvas

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        canvas = ViserCanvas(server)
        canvas.points("points", draw.lift(np.zeros((5, 2))), style.POINTS)
        canvas.points("start", draw.lift(np.zeros((1, 2))), style.START)
        _, messages = read_viser(bytes(server.get_scene_serializer().serialize()))
    finally:
        server.stop()
    last = {m["type"]: m for _, m in messages}  # the latest message of each type
    assert last["EnvironmentMapMessage"]["hdri_data"] is None
    assert last["EnableLightsMessage"]["enabled"] is False
    ambient = [m for _, m in messages if m["type"] == "AmbientLightMessage"]
    assert [m["props"]["intensity"] for m in ambient] == [pytest.approx(math.pi)]
    assert AMBIENT == pytest.approx(math.pi)
    shapes = {
        m["name"]: m["props"]["point_shape"]
        for _, m in messages
        if m["type"] == "PointCloudMessage"
    }
    assert shapes == {"/points": "square", "/start": "circle"}
    assert not style.POINTS.round and not style.SELECTED_POINTS.round and style.GOAL.round


def test_canvas_stills_are_kept_hidden_and_switched_by_visibility() -> None:
    """A still is built hidden, shown in place of the layers it stands for (held meanwhile)
    and hidden again by the next one; dropping it brings them back; a snapshot leaves the
    stills out of the file."""
    import viser

    from app.canvas import ViserCanvas

    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        canvas = ViserCanvas(server)
        ring = draw.circle_segments([[1.0, 1.0]], 0.5, 16, style.ELLIPSES.z)
        canvas.segments("ellipses", ring, style.ELLIPSES)
        for i in (1, 2):
            canvas.still(f"e{i}", {"ellipses": (ring * i, style.ELLIPSES)})
        meshes = {n: canvas.still_layers(n)["ellipses"] for n in canvas.stills}
        assert canvas.stills == ("e1", "e2") and canvas.still_shown is None
        assert [h.visible for h in meshes.values()] == [False, False]
        assert meshes["e1"].faces.shape == (2 * 16, 3)  # a strip of 2 triangles a segment
        canvas.show_still("e1", ["ellipses"])
        assert meshes["e1"].visible and not canvas.handles["ellipses"].visible
        assert drawn(canvas, "ellipses") == 16  # what the scene shows as the ellipses: the still
        canvas.show_still("e2", ["ellipses"])
        assert not meshes["e1"].visible and meshes["e2"].visible
        assert not canvas.handles["ellipses"].visible and canvas.still_shown == "e2"
        with pytest.raises(KeyError, match="e3"):
            canvas.show_still("e3")
        _, messages = read_viser(canvas.snapshot())
        names = {str(m.get("name", "")) for _, m in messages}
        assert "/ellipses" in names and not any(n.startswith("/stills/") for n in names)
        # Another group (a node's highlight: its contour and points) shows beside the epoch's.
        pts = draw.lift(np.array([[1.0, 1.0], [1.2, 0.9], [0.8, 1.1]]), style.SELECTED_POINTS.z)
        canvas.points("selected_points", draw.padded(pts[:1]), style.SELECTED_POINTS)
        canvas.still(
            "n1",
            {"selected": (ring, style.SELECTED), "selected_points": (pts, style.SELECTED_POINTS)},
            "node",
        )
        cloud = canvas.still_layers("n1")["selected_points"]
        assert isinstance(cloud, viser.PointCloudHandle) and not cloud.visible
        assert cloud.points.shape == (3, 3) and cloud.point_size == style.SELECTED_POINTS.size
        canvas.show_still("n1", ["selected", "selected_points"])
        assert canvas.shown_stills == {"": "e2", "node": "n1"} and meshes["e2"].visible
        assert cloud.visible and not canvas.handles["selected_points"].visible
        assert drawn(canvas, "selected_points") == 3 and drawn(canvas, "ellipses") == 16
        canvas.show_still(None, group="node")  # the epoch's still stays
        assert not cloud.visible and canvas.handles["selected_points"].visible
        assert canvas.shown_stills == {"": "e2"}
        canvas.drop_stills(["e2"])  # the one shown: the layer it stood in for comes back
        assert canvas.stills == ("e1", "n1") and canvas.handles["ellipses"].visible
        canvas.drop_stills()
        assert canvas.stills == ()
    finally:
        server.stop()
