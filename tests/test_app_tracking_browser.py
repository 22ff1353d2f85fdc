"""The *Tracking* folder in a real browser: the bundled floor, trained, its log tracked.

Its own inspector on the floor (the main browser module's runs on the room), driven like a user:
train a short map, press *Track the log*, watch the tracked pose move and the status line
advance at x4, pause (the ``T`` key), go on at full speed for a few windows, pause again. (Every
tab shows the same panel and scene: the folder is built on the server's GUI, as every other;
``test_app_browser.py`` checks a second tab.) Screenshots go to ``test-artifacts/`` as the
other browser tests' do.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from app_fakes import drawn
from conftest import skip_without_chromium

from benchmarks._browser import (
    dismiss_webgl_notice,
    launch,
    open_inspector,
    set_number,
    wait_for,
    wait_text,
)

pytestmark = pytest.mark.browser
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
WINDOW = re.compile(r"^Window (\d+)/(\d+) · matched (\d+)% · (\d+) changes?")


@pytest.fixture(scope="module")
def floor_app() -> Iterator[Any]:
    skip_without_chromium()
    from app.server import Inspector
    from benchmarks._browser import free_port

    app = Inspector("floor", host="127.0.0.1", port=free_port())
    yield app
    app.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright import sync_api

    with sync_api.sync_playwright() as p:
        b = launch(p)
        yield b
        b.close()


def shot(page: Any, name: str) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    dismiss_webgl_notice(page)  # it can come late on a loaded machine
    page.screenshot(path=str(ARTIFACTS / f"app-track-{name}.png"))


def window_of(page: Any) -> tuple[int, int]:
    line = wait_text(page, WINDOW.pattern)
    m = WINDOW.match(line)
    assert m, line
    return int(m.group(1)), int(m.group(2))


def pose_drawn(app: Any) -> np.ndarray:
    return np.asarray(app.canvas.lines["track_pose"]).copy()


def choose(page: Any, label: str, option: str) -> None:
    lab = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first
    page.locator(f"input[id='{lab.get_attribute('for')}']").click()
    page.get_by_role("option", name=option, exact=True).click()


def test_train_the_floor_then_track_its_log(floor_app: Any, browser: Any) -> None:
    page = open_inspector(browser, floor_app.server.get_port(), settle=2.0)
    try:
        wait_text(page, r"floor · sonar · \d+ points", 20)
        track = page.get_by_role("button", name="Track the log")
        assert track.is_disabled()  # no map yet
        # A short map: 30 epochs at full speed.
        page.get_by_text("Parameters (applied on Reset)", exact=True).click()
        set_number(page, "Epochs", "30")
        wait_for(lambda: floor_app.features.training.boxes["epochs"].value == 30, timeout=5)
        page.get_by_role("button", name="Reset", exact=True).click()
        wait_text(page, r"^Epoch 0/30", 10)
        set_number(page, "Epochs / s", "60")
        page.get_by_role("button", name="Play", exact=True).click()
        wait_text(page, r"^Epoch 30/30 .* done", 120)
        wait_for(lambda: not track.is_disabled(), timeout=10)
        # Track at x4: the tracked pose moves and the status line advances.
        choose(page, "Track speed", "x4")
        wait_for(lambda: floor_app.features.tracking.state.speed == 4.0, timeout=5)
        t0 = time.monotonic()
        track.click()
        wait_for(lambda: floor_app.features.tracking.state.shown >= 1, timeout=60)
        server_s = time.monotonic() - t0
        first, n = wait_for(lambda: window_of(page) if window_of(page)[0] >= 1 else None, 60)
        first_s = time.monotonic() - t0
        before = pose_drawn(floor_app)
        # The robot glyph moves (or turns) with the next window, and the page says so.
        wait_for(lambda: float(np.abs(pose_drawn(floor_app) - before).max()) > 0.05, 30)
        wait_for(lambda: window_of(page)[0] > first, timeout=30)
        assert n > 20
        assert drawn(floor_app.canvas, "track_trail") >= first  # (one segment per step)
        assert drawn(floor_app.canvas, "odometry_pose") > 0
        shot(page, "01-x4")
        # Pause (the T key) holds the run.
        page.locator("body").click(position={"x": 5, "y": 5})  # the keyboard to the page
        page.keyboard.press("t")
        wait_text(page, r"^Window \d+/\d+ .*· paused", 10)
        held = window_of(page)[0]
        time.sleep(1.0)
        assert window_of(page)[0] == held
        # At full speed the run goes on from there, windows faster than at x4; Pause holds it.
        choose(page, "Track speed", "max")
        wait_for(lambda: floor_app.features.tracking.state.speed == float("inf"), timeout=5)
        t1 = time.monotonic()
        page.get_by_role("button", name="Play track", exact=True).click()
        wait_for(lambda: window_of(page)[0] >= held + 5, timeout=60)
        burst_s = time.monotonic() - t1
        page.get_by_role("button", name="Pause track", exact=True).click()
        line = wait_text(page, r"^Window \d+/\d+ .*· (paused|done)", 10)  # (a fast machine ends)
        shown, _ = window_of(page)
        matched = int(WINDOW.match(line).group(3))  # type: ignore[union-attr]
        assert matched >= 80, line  # the floor's own log through its own map
        assert drawn(floor_app.canvas, "track_trail") == shown - 1
        shot(page, "02-max")
        print(
            f"track the floor: first window drawn {server_s:.2f} s (server), shown "
            f"{first_s:.2f} s (page) after the click; 5 windows at max in {burst_s:.1f} s "
            f"({line})"
        )
    finally:
        page.close()
