"""The inspector in a real browser: Debian chromium (headless) driven by PyPI playwright.

One inspector runs in this process (on 127.0.0.1, a free port) and one page stays open for the
module; the tests run in order and build on each other, like a user's session: connect, step,
play/pause, train, plan, slide the confidence, localize, upload; a test that needs an earlier
one's state (a trained map, a path) makes it itself when run on its own (``given_trained``,
``given_path``), so any ``-k`` subset runs. Each saves a screenshot to
``test-artifacts/``. The page is read through the DOM (the panel's text) and the in-process
inspector (its scene handles and state).
"""

from __future__ import annotations

import contextlib
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from app_fakes import Notifications, drawn, read_viser

from app.canvas import PANEL_PX
from app.features.replay import SNAPSHOT_SECONDS
from benchmarks._browser import (
    VIEWPORT,
    dismiss_webgl_notice,
    launch,
    open_inspector,
    screen_point,
    set_number,
    wait_for,
    wait_text,
)

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"


@pytest.fixture(scope="module")
def notes(inspector: Any) -> Notifications:
    return Notifications(inspector.canvas)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright import sync_api  # in the test extra

    with sync_api.sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()


@pytest.fixture(scope="module")
def page(inspector: Any, browser: Any) -> Iterator[Any]:
    ARTIFACTS.mkdir(exist_ok=True)
    pg = open_inspector(browser, inspector.server.get_port(), settle=2.5)
    wait_text(pg, r"Epoch 0/\d+", 30)
    wait_for(lambda: len(inspector.server.get_clients()) >= 1)
    yield pg
    pg.close()


def shot(page: Any, name: str) -> None:
    page.screenshot(path=str(ARTIFACTS / f"app-{name}.png"))


def status(page: Any) -> str:
    return wait_text(page, r"^Epoch \d+/\d+.*$")


def epoch_of(page: Any) -> int:
    m = re.match(r"Epoch (\d+)/", status(page))
    assert m, status(page)
    return int(m.group(1))


def client_of(inspector: Any) -> Any:
    clients = list(inspector.server.get_clients().values())
    assert clients
    return clients[0]


def world_to_screen(
    inspector: Any, xy: tuple[float, float], client: Any = None, viewport: dict[str, int] = VIEWPORT
) -> tuple[float, float]:
    """Pixel of a floor point in a client's view (the first one's by default)."""
    return screen_point((client or client_of(inspector)).camera, xy, viewport)


def room_in_view(inspector: Any, client: Any = None, viewport: dict[str, int] = VIEWPORT) -> bool:
    """Whether the whole floor plan is on screen, left of the control panel."""
    x0, y0, x1, y1 = inspector.features.session.data.floor.bounds
    corners = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)]
    px = [world_to_screen(inspector, c, client, viewport) for c in corners]
    w, h = viewport["width"], viewport["height"]
    return all(0 < u < w - PANEL_PX and 0 < v < h for u, v in px)


def click_floor(page: Any, inspector: Any, xy: tuple[float, float]) -> None:
    x, y = world_to_screen(inspector, xy)
    assert 0 < x < VIEWPORT["width"] - PANEL_PX and 0 < y < VIEWPORT["height"], (x, y)
    page.mouse.click(x, y)


def run(inspector: Any, fn: Callable[[], Any]) -> Any:
    return inspector.worker.call(fn)


def training(inspector: Any) -> Any:
    return inspector.features.training.state


def planning(inspector: Any) -> Any:
    return inspector.features.planning.state


# --- the session ---------------------------------------------------------------------------------


def given_trained(page: Any, inspector: Any) -> None:
    """The trained room map the session has by now (test_full_speed_training_finishes); a
    test run on its own (``-k``) trains it here (``page``, if any, then shows it)."""
    if not training(inspector).finished:
        run(inspector, inspector.features.training.run_to_end)
    if page is not None:
        wait_text(page, r"^Epoch 100/100 .* done", 60)


def pick_start_and_goal(page: Any, inspector: Any) -> None:
    """Pick the session's start (1.3, 1.3) and goal (5.2, 4.6) by clicks; waits for the path."""
    page.get_by_role("button", name="Pick start & goal").click()
    wait_text(page, re.escape("Click the start on the map"))
    click_floor(page, inspector, (1.3, 1.3))
    wait_text(page, re.escape("Click the goal on the map"))
    click_floor(page, inspector, (5.2, 4.6))
    wait_text(page, r"^Path \d+\.\d+ m · p ", 15)


def given_path(page: Any, inspector: Any) -> None:
    """The session's planned path (test_click_start_and_goal_gives_path), planned here when
    the test runs on its own."""
    given_trained(page, inspector)
    if planning(inspector).plan is None:
        pick_start_and_goal(page, inspector)


def test_page_connects(page: Any, inspector: Any) -> None:
    assert re.match(r"Epoch 0/100 · rho 1\.00 · 0 nodes", status(page))
    wait_text(page, r"room · sonar · \d+ points")
    # Sonar points, the robot path and the floor plan are on the scene from the start.
    assert (
        drawn(inspector.canvas, "points") == inspector.features.session.data.points.shape[0] > 1000
    )
    assert drawn(inspector.canvas, "walls") > 10
    assert drawn(inspector.canvas, "robot_path") > 10
    # The camera looks straight down at the map (up +z, y up the screen).
    cam = client_of(inspector).camera
    assert cam.position[2] > 3.0 and abs(cam.position[1] - cam.look_at[1]) < 0.05
    # The whole room (its floor plan, -0.4..8 m by 0..6.5 m) is in view, left of the control panel,
    # even though the browser applies the server's initial camera after the tab was framed.
    x0, _, x1, _ = inspector.features.session.data.floor.bounds
    assert x0 <= 0.0 and x1 >= 8.0
    wait_for(lambda: room_in_view(inspector), timeout=10)
    time.sleep(0.5)  # the view must stay put: nothing re-frames it behind the panel again
    assert room_in_view(inspector)
    shot(page, "01-connected")


def test_explored_space_is_drawn(page: Any, inspector: Any) -> None:
    """The log's explored space arrives from its child process a moment after the log is shown
    (the first epoch does not wait for it), is drawn and toggled by its checkbox."""
    from app import draw

    data = wait_for(lambda: (d := inspector.features.session.data).explored is not None and d)
    explored = data.explored
    assert explored.area > 40.0 and not data.explored_pending  # the 8 m x 6 m room, mostly
    # not "computing"; the room's returns carved on their arcs (a sonar log's default)
    wait_text(page, r"^room · sonar · \d+ points · \d+ scans · floor plan · returns carved$")
    n = len(draw.region_segments(explored))
    assert drawn(inspector.canvas, "explored") == n > 20
    page.get_by_text("Explored space", exact=True).click()
    wait_for(lambda: drawn(inspector.canvas, "explored") == 0, timeout=5)
    page.get_by_text("Explored space", exact=True).click()
    wait_for(lambda: drawn(inspector.canvas, "explored") == n, timeout=5)
    shot(page, "01b-explored")


def focus_page(page: Any) -> None:
    """Give the page the keyboard (not a text box): a click on the map's top-left corner."""
    page.locator("body").click(position={"x": 5, "y": 5})


def test_keys_step_play_reset_pick_and_help(page: Any, inspector: Any) -> None:
    focus_page(page)
    t0 = time.monotonic()
    page.keyboard.press("s")
    wait_text(page, r"^Epoch 1/100", 10)
    step_s = time.monotonic() - t0
    page.keyboard.press("Space")
    wait_for(lambda: training(inspector).playing, timeout=5)
    page.keyboard.press("Space")
    wait_for(lambda: not training(inspector).playing, timeout=5)
    page.keyboard.press("r")
    wait_text(page, r"^Epoch 0/100 · rho 1\.00 · 0 nodes", 10)
    page.keyboard.press("g")
    wait_text(page, re.escape("Click the start on the map"), 5)
    page.keyboard.press("p")
    wait_text(page, re.escape("Click where to drop the robot"), 5)
    run(inspector, lambda: inspector.features.session.pick(None))
    page.keyboard.press("Shift+Slash")  # "?"
    wait_text(page, r"Play / pause training", 5)
    assert page.get_by_text("Keys and mouse").count() >= 1
    assert page.get_by_text("Left drag", exact=True).count() == 1
    shot(page, "01b-help")
    page.get_by_role("button", name="Close", exact=True).click()
    wait_for(lambda: page.get_by_text("Left drag", exact=True).count() == 0, timeout=5)
    print(f"key s -> epoch 1 shown: {step_s:.2f} s")


def test_step_changes_epoch_and_ellipses(page: Any, inspector: Any) -> None:
    page.get_by_role("button", name="Step", exact=True).click()
    wait_text(page, r"^Epoch 1/100", 10)
    n1 = inspector.features.session.n_nodes
    assert n1 > 0
    wait_for(lambda: drawn(inspector.canvas, "ellipses") == 32 * n1)
    wait_text(page, rf"\b{n1} ellipses")
    for _ in range(3):
        page.get_by_role("button", name="Step", exact=True).click()
    wait_text(page, r"^Epoch 4/100", 10)
    n4 = inspector.features.session.n_nodes
    assert drawn(inspector.canvas, "ellipses") == 32 * n4
    assert run(inspector, lambda: training(inspector).epoch) == 4
    shot(page, "02-step")


def test_play_then_pause_advances(page: Any, inspector: Any) -> None:
    before = epoch_of(page)
    page.get_by_role("button", name="Play", exact=True).click()
    wait_for(lambda: epoch_of(page) >= before + 5, timeout=10)
    page.get_by_role("button", name="Pause", exact=True).click()
    wait_for(lambda: not training(inspector).playing, timeout=5)
    paused = run(inspector, lambda: training(inspector).epoch)
    time.sleep(0.6)
    assert training(inspector).epoch == paused > before
    wait_for(lambda: epoch_of(page) == paused, timeout=5)
    shot(page, "03-paused")


def test_full_speed_training_finishes(page: Any, inspector: Any) -> None:
    set_number(page, "Epochs / s", "60")
    wait_for(lambda: training(inspector).epochs_per_second >= 60, timeout=5)
    page.get_by_role("button", name="Play", exact=True).click()
    # Measured: the remaining ~90 epochs in under 5 s; 180 s leaves room for a loaded machine.
    wait_text(page, r"^Epoch 100/100 .* done", 180)
    assert training(inspector).finished
    assert drawn(inspector.canvas, "polygons") > 0
    shot(page, "04-trained")


def test_detail_control_draws_finer_levels(page: Any, inspector: Any) -> None:
    """After training, the Detail level slider draws level 2's ellipses and the status line
    gives K of the drawn level plus every level's count."""
    given_trained(page, inspector)
    levels = run(inspector, lambda: [lv.n_nodes for lv in inspector.features.session.model.levels_])
    assert len(levels) == 3 and levels[0] < levels[1] < levels[2]
    before = drawn(inspector.canvas, "ellipses")
    set_number(page, "Detail level", "2")
    counts = " / ".join(map(str, levels))
    wait_text(page, rf"^Epoch 100/100 · rho 0\.00 · {levels[2]} nodes \(level 2 of {counts}\)", 10)
    assert drawn(inspector.canvas, "ellipses") > before  # more rings, more segments
    shot(page, "04b-detail-2")
    set_number(page, "Detail level", "0")
    wait_text(page, rf"^Epoch 100/100 · rho 0\.00 · {levels[0]} nodes \(level 0 of {counts}\)", 10)
    assert drawn(inspector.canvas, "ellipses") == before


def test_click_a_node_selects_it_and_highlights_its_points(page: Any, inspector: Any) -> None:
    given_trained(page, inspector)
    s = inspector.features.session
    assert s.pick_mode is None
    k = run(inspector, lambda: int(np.argmax(s.nodes.counts)))
    centre = tuple(float(v) for v in s.nodes.means[k])
    t0 = time.monotonic()
    click_floor(page, inspector, centre)
    wait_for(lambda: drawn(inspector.canvas, "selected_points") > 0, timeout=10)
    select_s = time.monotonic() - t0
    node = inspector.features.node
    assert node.selected == k and drawn(inspector.canvas, "selected_points") == node.info.n_points
    wait_text(page, rf"^Node {k} · level 0 · {node.info.n_points} points · age \d+", 10)
    wait_text(page, r"^KS \d\.\d+ vs critical \d\.\d+", 5)
    wait_text(page, r"^no parent \(level 0\) · \d+ child(ren)? \(level 1\)", 5)  # its family
    shot(page, "04b-node-selected")
    print(f"click a node -> its points drawn (server side): {select_s * 1000:.0f} ms")
    # Once a node was selected on the settled map, every node's highlight is built hidden (the
    # clicks resting), and a click shows its own.
    wait_for(
        lambda: run(inspector, lambda: bool(node.highlights) and not node.highlights_pending),
        timeout=30,
    )
    assert run(inspector, lambda: set(node.highlights)) >= {k}
    canvas = inspector.canvas
    cloud = canvas.still_layers(f"node{k}")["selected_points"]
    j = run(inspector, lambda: int(np.argsort(-np.asarray(s.nodes.counts))[1]))
    click_floor(page, inspector, tuple(float(v) for v in s.nodes.means[j]))
    wait_for(lambda: node.selected == j, timeout=10)
    assert not cloud.visible  # another node's highlight shows instead
    click_floor(page, inspector, centre)
    wait_for(lambda: canvas.shown_stills.get("node") == f"node{k}", timeout=10)
    assert cloud.visible and not canvas.handles["selected_points"].visible
    assert drawn(canvas, "selected_points") == node.info.n_points
    wait_text(page, rf"^Node {k} · level 0 · {node.info.n_points} points", 10)
    page.get_by_role("button", name="Clear selection").click()
    wait_for(lambda: node.selected is None, timeout=5)
    assert not cloud.visible and "node" not in canvas.shown_stills


def test_replay_slider_scrubs_the_epochs(page: Any, inspector: Any) -> None:
    given_trained(page, inspector)
    r = inspector.features.replay
    assert len(r.history) == 100
    times = []
    for epoch in (12, 3, 57):
        k = r.history[epoch - 1].nodes.n_nodes
        t0 = time.monotonic()
        set_number(page, "Epoch shown", str(epoch))
        wait_for(lambda e=epoch: r.shown == e, timeout=10)
        times.append(time.monotonic() - t0)
        assert drawn(inspector.canvas, "ellipses") == 32 * k
        wait_text(page, rf"^Showing epoch {epoch} of 100 · {k} nodes", 10)
    shot(page, "04c-replay-epoch-57")
    page.get_by_role("button", name="Live", exact=True).click()
    wait_text(page, r"^Live: epoch 100 · 100 epochs kept", 10)
    assert drawn(inspector.canvas, "ellipses") == 32 * inspector.features.session.n_nodes
    print(
        "scrub: slider typed -> epoch drawn (server side): "
        + ", ".join(f"{t * 1000:.0f} ms" for t in times)
    )


def test_save_png_and_snapshot_download(
    page: Any, inspector: Any, browser: Any, tmp_path: Path
) -> None:
    given_trained(page, inspector)
    page.get_by_text("Pictures", exact=True).click()  # the folder starts closed
    t0 = time.monotonic()
    with page.expect_download(timeout=30_000) as got:
        page.get_by_role("button", name="Save PNG").click()
    png = Path(got.value.path()).read_bytes()
    png_s = time.monotonic() - t0
    assert got.value.suggested_filename == "room.png" and png.startswith(b"\x89PNG")
    import imageio.v3 as iio

    image = iio.imread(png)
    assert image.shape[0] > 100 and image.shape[1] > 100 and image[..., :3].std() > 5  # a picture
    (ARTIFACTS / "app-04d-saved.png").write_bytes(png)
    with page.expect_download(timeout=30_000) as got:
        page.get_by_role("button", name="Save snapshot (.viser)").click()
    snap = Path(got.value.path()).read_bytes()
    assert got.value.suggested_filename == "room.viser" and len(snap) > 10_000
    (ARTIFACTS / "app-room.viser").write_bytes(snap)
    # Reload it: the file holds the 100 epochs on viser's timeline, and viser's offline player
    # (its client page with the file embedded, as StateSerializer.as_html writes it) plays it.
    duration, messages = read_viser(snap)
    history = inspector.features.replay.history
    frames = [
        m["updates"]["faces"].size // 6  # two triangles a segment
        for t, m in messages
        if t > 0 and m["type"] == "SceneNodeUpdateMessage" and m["name"] == "/ellipses"
    ]
    assert duration == pytest.approx(SNAPSHOT_SECONDS * len(history)) and len(history) == 100
    assert frames[:-1] == [32 * h.nodes.n_nodes for h in history[1:]]
    player = play_snapshot(browser, snap, tmp_path)
    try:
        shot(player, "04e-snapshot-replayed")
    finally:
        player.close()
        page.bring_to_front()  # a page in the background renders no frames: drags stall
    print(f"Save PNG -> download: {png_s:.2f} s; snapshot {len(snap) / 1e3:.0f} kB")


def play_snapshot(browser: Any, content: bytes, folder: Path) -> Any:
    """Open a ``.viser`` file in viser's offline player; wait until its timeline plays."""
    import base64

    import viser

    html = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_text()
    data = base64.b64encode(content).decode("ascii")
    script = (
        f'<script>window.__VISER_EMBED_DATA__="{data}";'
        "window.__VISER_EMBED_CONFIG__={darkMode:false};</script>"
    )
    at = html.index("</head>")
    page_file = folder / "snapshot.html"
    page_file.write_text(html[:at] + script + html[at:])
    pg = browser.new_page(viewport=VIEWPORT)
    loaded: list[str] = []
    pg.on("console", lambda m: loaded.append(m.text) if "Embedded data loaded" in m.text else None)
    pg.goto(page_file.as_uri())
    wait_for(lambda: pg.evaluate("() => true") and loaded, timeout=30)  # the call pumps events
    clock = pg.locator("input[type=text]").first  # the player's time box (seconds)
    first = wait_for(lambda: clock.input_value(), timeout=20)
    wait_for(lambda: clock.input_value() != first, timeout=20)  # the timeline runs
    dismiss_webgl_notice(pg)
    time.sleep(0.5)
    return pg


def test_click_start_and_goal_gives_path(page: Any, inspector: Any) -> None:
    given_trained(page, inspector)
    pick_start_and_goal(page, inspector)
    st = planning(inspector)
    assert st.plan is not None and st.plan.found
    assert np.hypot(*(st.start - [1.3, 1.3])) < 0.25 and np.hypot(*(st.goal - [5.2, 4.6])) < 0.25
    assert drawn(inspector.canvas, "path") == st.plan.path.shape[0] - 1 >= 1
    shot(page, "05-path")


def test_slider_changes_polygons_and_path(page: Any, inspector: Any) -> None:
    given_path(page, inspector)
    st = planning(inspector)
    before_area = sum(p.area for p in st.polygons)
    before_path = np.array(st.plan.path)
    set_number(page, "Confidence", "0.6")
    wait_text(page, r"path polygons at p 0\.60", 10)
    wait_for(lambda: abs(inspector.features.session.confidence - 0.6) < 1e-9)
    after_area = run(inspector, lambda: sum(p.area for p in st.polygons))
    assert after_area < before_area  # lower confidence, smaller contours
    after_path = run(inspector, lambda: np.array(st.plan.path))
    assert st.plan.found
    assert after_path.shape != before_path.shape or not np.allclose(after_path, before_path)
    assert float(st.plan.length) <= float(np.sum(np.hypot(*np.diff(before_path, axis=0).T))) + 1e-6
    wait_text(page, r"^Path \d+\.\d+ m · p 0\.60", 10)
    shot(page, "06-confidence-0.60")


def test_drop_robot_localizes_within_10_cm(page: Any, inspector: Any) -> None:
    given_trained(page, inspector)
    page.get_by_role("button", name="Drop robot").click()
    wait_text(page, re.escape("Click where to drop the robot"))
    click_floor(page, inspector, (5.0, 1.5))
    line = wait_text(page, r"^Error \d+\.\d+ cm.*$", 20)
    err_cm = float(line.split()[1])
    assert err_cm < 10.0
    st = inspector.features.localize.state
    assert np.hypot(*(st.estimate.pose[:2] - st.truth[:2])) < 0.1
    assert np.hypot(*(st.truth[:2] - [5.0, 1.5])) < 0.25
    time.sleep(1.8)  # let the ghost robot finish its climb
    shot(page, "07-localized")


def hovered(page: Any, xy: tuple[float, float], timeout: float = 10.0) -> bool:
    """Move the pointer onto a transform-control handle at pixel ``xy`` and wait until the page
    shows it hovered (drawn in the controls' yellow): a press before that frame is missed."""
    import imageio.v3 as iio

    end = time.monotonic() + timeout
    nudge = 0
    while time.monotonic() < end:
        page.mouse.move(xy[0] + (nudge % 3) - 1, xy[1])
        nudge += 1
        time.sleep(0.15)
        clip = {"x": xy[0] - 5, "y": xy[1] - 5, "width": 10, "height": 10}
        rgb = iio.imread(page.screenshot(clip=clip))[..., :3].astype(int)
        if ((rgb[..., 0] > 200) & (rgb[..., 1] > 200) & (rgb[..., 2] < 140)).any():
            return True
    return False


def drag(page: Any, start: tuple[float, float], by: tuple[float, float], steps: int = 12) -> None:
    """Hover the handle at pixel ``start``, press, move by ``by`` pixels in ``steps``, release,
    and leave (so that the next press starts from nothing hovered)."""
    assert hovered(page, start), f"no handle under the pointer at {start}"
    page.mouse.down()
    time.sleep(0.2)
    for i in range(1, steps + 1):
        page.mouse.move(start[0] + by[0] * i / steps, start[1] + by[1] * i / steps)
        time.sleep(0.05)
    time.sleep(0.2)
    page.mouse.up()
    time.sleep(0.2)
    page.mouse.move(5, 5)
    time.sleep(0.3)


def test_drag_robot_marker_and_the_estimate_follows(inspector: Any, browser: Any) -> None:
    """Drag the robot by its x arrow (a handle of the marker, in the robot's frame) to the right,
    then back part of the way: on each release the robot scans where it now stands and the
    estimate follows. In a tab of its own: in the session's long-used tab, and after a drag on
    one arrow, viser's transform controls in headless chromium miss a press on a handle now and
    then (the release comes, the marker has not moved): such a drag is tried again, twice."""
    from app.style import MARKER_SCALE

    given_trained(None, inspector)
    loc = inspector.features.localize
    st = loc.state
    before_tabs = set(inspector.server.get_clients())
    pg = open_inspector(browser, inspector.server.get_port())
    try:
        tab = wait_for(
            lambda: [c for i, c in inspector.server.get_clients().items() if i not in before_tabs]
        )[0]
        wait_for(lambda: room_in_view(inspector, tab), timeout=10)
        run(inspector, lambda: loc.drop_robot([5.0, 1.5, 0.0]))  # heading 0: the x arrow along x
        wait_for(lambda: not st.animation, timeout=10)
        time.sleep(1.0)
        unit = np.array([1.0, 0.0])
        for metres in (0.8, -0.5):
            before, drops = np.array(st.marker[:2]), st.drops
            grab = before + 0.5 * MARKER_SCALE * unit  # halfway along the arrow
            x0, y0 = world_to_screen(inspector, tuple(grab), tab)
            x1, y1 = world_to_screen(inspector, tuple(grab + metres * unit), tab)
            for _attempt in range(3):  # a press the controls missed: the marker never moved
                drag(pg, (x0, y0), (x1 - x0, y1 - y0))
                with contextlib.suppress(TimeoutError):
                    wait_for(lambda d=drops: st.drops > d, timeout=8)
                    break
            assert st.drops > drops, "three drags along the x arrow, and the robot never moved"
            moved = np.array(st.marker[:2]) - before
            assert abs(moved[0] - metres) < 0.15 and abs(moved[1]) < 0.05, moved  # along it
            assert abs(st.marker[2]) < 0.02  # moved, not turned
            wait_for(lambda: np.allclose(st.truth[:2], st.marker[:2], atol=1e-6), timeout=20)
            assert np.hypot(*(st.estimate.pose[:2] - st.truth[:2])) < 0.1  # the estimate followed
            assert np.allclose(inspector.canvas.robot.position[:2], st.marker[:2], atol=1e-3)
            line = wait_text(pg, r"^Error \d+\.\d+ cm.*$", 20)
            assert float(line.split()[1]) < 10.0
        time.sleep(1.8)  # the ghost's climb
        shot(pg, "07b-dragged")
    finally:
        pg.close()


def _upload(page: Any, name: str, content: bytes) -> None:
    page.locator("input[type=file]").first.set_input_files(
        files=[{"name": name, "mimeType": "application/octet-stream", "buffer": content}]
    )


def test_bad_upload_shows_error_and_keeps_map(
    page: Any, inspector: Any, notes: Notifications
) -> None:
    given_trained(page, inspector)
    s = inspector.features.session
    means = np.array(s.nodes.means)
    n_points = s.data.points.shape[0]
    errors = len(notes.titled("Upload rejected"))
    _upload(page, "../../etc/evil\x07name.log", b"\x00\xffnot a log at all\n" * 50)
    wait_text(page, re.escape("Upload rejected"), 15)
    wait_text(page, r"evil_?name\.log", 5)
    assert len(notes.titled("Upload rejected")) == errors + 1
    run(inspector, lambda: None)
    assert np.array_equal(s.nodes.means, means) and s.data.points.shape[0] == n_points
    _upload(page, "empty.log", b"")
    wait_for(lambda: len(notes.titled("Upload rejected")) == errors + 2, timeout=15)
    assert "empty" in notes.titled("Upload rejected")[-1]
    assert np.array_equal(s.nodes.means, means)
    shot(page, "08-bad-upload")


_WATCH_NOTICES = """() => {
    window.__notices = [];
    const seen = () => document.querySelectorAll('.mantine-Notification-root')
        .forEach(n => window.__notices.push(n.innerText));
    new MutationObserver(seen).observe(document.body,
        {subtree: true, childList: true, characterData: true});
}"""


def test_viser_upload_notices_reach_no_tab(
    page: Any, inspector: Any, browser: Any, notes: Notifications
) -> None:
    other = open_inspector(browser, inspector.server.get_port())
    try:
        for pg in (page, other):
            pg.evaluate(_WATCH_NOTICES)
        errors = len(notes.titled("Upload rejected"))
        _upload(page, "noise.log", b"not a log\n" * 120_000)  # 1.2 MB: three parts
        wait_for(lambda: len(notes.titled("Upload rejected")) == errors + 1, timeout=30)
        time.sleep(0.5)
        mine, theirs = page.evaluate("window.__notices"), other.evaluate("window.__notices")
        assert any("Uploading noise.log" in n for n in mine)  # its own progress, as before
        assert not any("File uploaded successfully" in n for n in mine), mine
        assert not any("Uploading" in n for n in theirs), theirs
        shot(page, "08b-upload-notices")
    finally:
        other.close()


def test_good_upload_updates_map(page: Any, inspector: Any, tmp_path: Path) -> None:
    given_trained(page, inspector)
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    plan = load_plan("room")
    extra = simulate_log(plan, np.array([[1.5, 4.8], [6.5, 4.8]]), seed=7)
    path = save_log(extra, tmp_path / "extra.log")
    s = inspector.features.session
    n_points = s.data.points.shape[0]
    means = np.array(s.nodes.means)
    _upload(page, "extra.log", Path(path).read_bytes())
    wait_text(page, re.escape("Map updated"), 30)
    run(inspector, lambda: None)
    m = extra.points().shape[0]
    assert s.data.points.shape[0] == n_points + m
    wait_text(page, rf"{n_points + m} points \({m} from 1 upload\)", 10)
    assert s.nodes.means.shape != means.shape or not np.allclose(s.nodes.means, means)
    shot(page, "09-good-upload")


def test_lone_mcap_upload_updates_map(page: Any, inspector: Any, tmp_path: Path) -> None:
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan
    from hecmap.io.mcap import log_messages, write_bag
    from hecmap.simulate import simulate_log

    extra = simulate_log(load_plan("room"), np.array([[1.5, 1.2], [6.5, 1.2]]), seed=8)
    bag = write_bag(tmp_path / "extra", sorted(log_messages(extra), key=lambda m: m[2]), "mcap")
    mcap = next(bag.glob("*.mcap"))
    m = load_log(mcap).points().shape[0]
    assert m == extra.points().shape[0]
    s = inspector.features.session
    n_points = s.data.points.shape[0]
    _upload(page, "extra_0.mcap", mcap.read_bytes())
    wait_for(lambda: s.data.points.shape[0] == n_points + m, timeout=30)
    wait_text(page, rf"{n_points + m} points \(", 10)
    shot(page, "09b-mcap-upload")


def test_second_tab_sees_same_state(inspector: Any, browser: Any, page: Any) -> None:
    given_path(page, inspector)
    first = set(inspector.server.get_clients())
    other = open_inspector(browser, inspector.server.get_port())
    try:
        wait_text(other, r"^Epoch 100/100", 30)
        assert status(other) == status(page)
        # Its own framing: resizing an untouched view re-fits the room left of the panel.
        clients = inspector.server.get_clients()
        (tab,) = (c for i, c in clients.items() if i not in first)
        assert room_in_view(inspector, tab)
        x_before = float(tab.camera.position[0])
        bigger = {"width": 1500, "height": 800}
        other.set_viewport_size(bigger)
        wait_for(lambda: tab.camera.image_width == 1500, timeout=10)
        wait_for(lambda: abs(float(tab.camera.position[0]) - x_before) > 0.05, timeout=10)
        wait_for(lambda: room_in_view(inspector, tab, bigger), timeout=10)
        other.set_viewport_size(VIEWPORT)
        wait_for(lambda: tab.camera.image_width == VIEWPORT["width"], timeout=10)
        wait_for(lambda: room_in_view(inspector, tab), timeout=10)
        set_number(other, "Confidence", "0.8")
        wait_text(page, r"path polygons at p 0\.80", 10)
        wait_text(other, r"path polygons at p 0\.80", 10)
        shot(other, "10-second-tab")
    finally:
        other.close()


def choose(page: Any, label: str, option: str) -> None:
    """Pick ``option`` in a viser dropdown, found through its label."""
    lab = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first
    page.locator(f"input[id='{lab.get_attribute('for')}']").click()
    page.get_by_role("option", name=option, exact=True).click()


def test_open_a_log_trains_a_new_map_in_every_tab(
    page: Any, inspector: Any, browser: Any, notes: Notifications, tmp_path: Path
) -> None:
    given_trained(page, inspector)
    from hecmap.io import save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    s = inspector.features.session
    other = open_inspector(browser, inspector.server.get_port())
    try:
        choose(page, "Upload does", "train a new map from this log")
        wait_for(lambda: inspector.features.files.upload_action.value.startswith("train"), 5)
        # A bad file changes nothing.
        rejected = len(notes.titled("Upload rejected"))
        _upload(page, "junk.log", b"\x00\xffnot a log at all\n" * 50)
        wait_for(lambda: len(notes.titled("Upload rejected")) == rejected + 1, timeout=15)
        assert s.data.source == "room" and s.fitted
        log = simulate_log(load_plan("room"), np.array([[1.5, 4.8], [6.5, 4.8]]), seed=11)
        content = Path(save_log(log, tmp_path / "corridor.log")).read_bytes()
        t0 = time.monotonic()
        _upload(page, "corridor.log", content)
        for pg in (page, other):
            wait_text(pg, r"^Epoch 0/100 · rho 1\.00 · 0 nodes", 20)
            wait_text(pg, rf"corridor\.log · sonar · {log.points().shape[0]} points", 10)
        focus_page(page)  # out of the dropdown: keys do nothing in a text box
        page.keyboard.press("s")
        # The first epoch starts the carving; when it lands, the stepped map starts again, paused.
        wait_text(page, r"corridor\.log · sonar · .* · returns carved", 30)
        run(inspector, lambda: None)
        if inspector.features.training.state.epoch == 0:
            page.keyboard.press("s")
        for pg in (page, other):
            wait_text(pg, r"^Epoch 1/100", 20)
        first_epoch_s = time.monotonic() - t0
        assert s.data.floor is None and drawn(inspector.canvas, "walls") == 0
        # The old log's start, goal and plan are gone with it.
        assert planning(inspector).start is None and planning(inspector).plan is None
        assert drawn(inspector.canvas, "path") == 0
        assert drawn(inspector.canvas, "ellipses") > 0
        shot(page, "11-opened-log")
        choose(page, "Environment", "floor")
        for pg in (page, other):
            wait_text(pg, r"floor · sonar · \d+ points", 30)
            wait_text(pg, r"^Epoch 0/100", 10)
        wait_for(lambda: drawn(inspector.canvas, "walls") > 10, timeout=10)
        time.sleep(1.0)
        shot(other, "12-environment-floor")
        print(f"open a {len(content) / 1e6:.2f} MB log to its first epoch: {first_epoch_s:.2f} s")
    finally:
        other.close()


@pytest.mark.parametrize(
    ("name", "size", "scale"),
    [
        ("desktop-1280x720", {"width": 1280, "height": 720}, 1),
        ("phone-390x844", {"width": 390, "height": 844}, 1),
        ("phone-390x844-3x", {"width": 390, "height": 844}, 3),
    ],
)
def test_layout_at_desktop_and_phone_sizes(
    inspector: Any, browser: Any, name: str, size: dict[str, int], scale: int
) -> None:
    """The whole room in view and clear of the panel (left of it on a desktop, above it on a
    phone, whose framing reserves no desktop panel width), at any pixel ratio; the panel folds
    to its title bar."""
    before = set(inspector.server.get_clients())
    pg = browser.new_page(viewport=size, device_scale_factor=scale)
    try:
        pg.goto(f"http://127.0.0.1:{inspector.server.get_port()}")
        line = pg.get_by_text(re.compile(r"^Epoch \d+/\d+")).first
        wait_text(pg, r"^Epoch \d+/\d+", 30)
        box = line.bounding_box()
        assert box is not None and 0 <= box["x"] and box["x"] + box["width"] <= size["width"] + 1
        canvas = pg.locator("canvas").first.bounding_box()
        assert canvas is not None and canvas["width"] >= size["width"] * 0.9
        tab = wait_for(
            lambda: [c for i, c in inspector.server.get_clients().items() if i not in before]
        )[0]
        title = pg.get_by_text("hecmap", exact=True).first
        panel_top = title.bounding_box()["y"]
        x0, y0, x1, y1 = inspector.features.session.data.floor.bounds
        corners = [(x0, y0), (x1, y0), (x0, y1), (x1, y1)]

        def clear_of_panel() -> bool:
            px = [world_to_screen(inspector, c, tab, size) for c in corners]
            if size["width"] > 576:
                return all(
                    0 < u < size["width"] - PANEL_PX and 0 < v < size["height"] for u, v in px
                )
            us = [u for u, _ in px]
            fills = max(us) - min(us) > 0.6 * size["width"]  # no desktop panel width kept free
            return fills and all(0 < u < size["width"] and 0 < v < panel_top for u, v in px)

        wait_for(clear_of_panel, timeout=15)
        time.sleep(1.0)
        dismiss_webgl_notice(pg)
        shot(pg, f"13-{name}")
        # The panel folds away to its title bar (viser's floating panel), leaving the map.
        title.click()
        wait_for(lambda: not pg.get_by_text(re.compile(r"^Epoch \d+/\d+")).first.is_visible(), 5)
        assert clear_of_panel()
        shot(pg, f"13-{name}-panel-folded")
    finally:
        pg.close()
