"""How tests and benchmarks drive the inspector from outside: a port, waiting, headless chromium.

One place for the recipe the browser tests (``tests/test_app_browser.py``), the unit tests, the
app benchmark (``benchmarks/bench_app.py``) and the soak (``benchmarks/bench_soak.py``) share:
a free loopback port for the server, polling until something happens, and Debian's
``/usr/bin/chromium`` driven by PyPI ``playwright`` (never ``playwright install``) with the
flags it needs in a container, waiting for the page's text. Typical use::

    from playwright.sync_api import sync_playwright

    from app.server import Inspector
    from benchmarks._browser import free_port, launch, open_inspector, wait_text

    app = Inspector("room", port=free_port())
    with sync_playwright() as p:
        page = open_inspector(launch(p), app.server.get_port())
        page.get_by_role("button", name="Step", exact=True).click()
        wait_text(page, r"^Epoch 1/")

It lives beside the benchmarks, outside ``app/``: the inspector never imports it, and
playwright is only imported by its callers. (The tests import ``benchmarks`` already, for the
soak; ``tests/`` is not a package, so a ``tests.browser`` module would be imported twice, once
by pytest under another name.)
"""

from __future__ import annotations

import re
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

__all__ = [
    "CHROMIUM",
    "CHROMIUM_ARGS",
    "VIEWPORT",
    "dismiss_webgl_notice",
    "free_port",
    "launch",
    "number_box",
    "open_inspector",
    "returns_placed",
    "screen_point",
    "set_number",
    "wait_for",
    "wait_text",
]

T = TypeVar("T")

#: Debian's chromium (``apt-get install chromium``); playwright drives it, it never downloads one.
CHROMIUM = Path("/usr/bin/chromium")

#: Headless in a container: no sandbox (no user namespaces), software WebGL, no background
#: traffic (updates, sync, QUIC) that would compete with the page for two cores.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

#: A laptop-sized window: wide enough for viser to float the control panel on the right.
VIEWPORT = {"width": 1200, "height": 720}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def launch(playwright: Any) -> Any:
    """Start headless Debian chromium from a ``sync_playwright()`` context; returns the browser."""
    if not CHROMIUM.exists():
        raise FileNotFoundError(f"{CHROMIUM} not found (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)


def wait_for(pred: Callable[[], T], timeout: float = 20.0, every: float = 0.05) -> T:
    """Poll ``pred`` until it returns something truthy and return that.

    Raises
    ------
    TimeoutError
        If ``pred`` stays falsy for ``timeout`` seconds.
    """
    end = time.monotonic() + timeout
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > end:
            raise TimeoutError(f"timed out after {timeout} s waiting for {pred}")
        time.sleep(every)


def wait_text(page: Any, pattern: str, timeout: float = 10.0) -> str:
    """Wait until the page's text has a line matching ``pattern`` (multi-line regex); return it."""

    def found() -> str | None:
        m = re.search(pattern, page.locator("body").inner_text(), re.M)
        return m.group(0) if m else None

    return str(wait_for(found, timeout=timeout, every=0.1))


def dismiss_webgl_notice(page: Any) -> None:
    """Close chromium-without-GPU's "Software WebGL rendering detected" notice, if shown.

    viser shows it to every tab that renders in software; it covers the top-left of the map in
    screenshots. The inspector's own notifications are left alone.
    """
    notice = page.locator(".mantine-Notification-root", has_text="Software WebGL")
    for i in range(notice.count()):
        try:
            notice.nth(i).locator(".mantine-Notification-closeButton").click(timeout=2000)
        except Exception:  # cosmetic only: a notice that went away (or moved) is no failure
            pass


def screen_point(
    camera: Any, xy: tuple[float, float], viewport: dict[str, int] = VIEWPORT
) -> tuple[float, float]:
    """Pixel of a floor point in a tab's view (a viser ``CameraHandle``): a pinhole camera
    from its pose."""
    import math

    import numpy as np

    pos, look = np.asarray(camera.position), np.asarray(camera.look_at)
    up = np.asarray(camera.up_direction)
    fwd = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, fwd)
    d = np.array([xy[0], xy[1], 0.0]) - pos
    zc = d @ fwd
    t = math.tan(camera.fov / 2.0)
    nx = (d @ right) / (zc * t * camera.aspect)
    ny = (d @ true_up) / (zc * t)
    return (nx + 1.0) / 2.0 * viewport["width"], (1.0 - ny) / 2.0 * viewport["height"]


def open_inspector(
    browser: Any,
    port: int,
    viewport: dict[str, int] | None = None,
    settle: float = 2.0,
    init_script: str | None = None,
) -> Any:
    """A new page on the inspector at ``127.0.0.1:port``, connected and framed.

    Waits for the training status line, closes the software-WebGL notice and lets the first
    frames (scene fade-in, camera framing) pass for ``settle`` seconds. ``init_script`` runs in
    the page before viser's own scripts (a benchmark's instruments).
    """
    page = browser.new_page(viewport=viewport or VIEWPORT)
    if init_script:
        page.add_init_script(init_script)
    page.goto(f"http://127.0.0.1:{port}")
    wait_text(page, r"^Epoch \d+/\d+", 30)
    time.sleep(settle / 2)
    dismiss_webgl_notice(page)
    time.sleep(settle / 2)
    return page


def number_box(page: Any, label: str) -> Any:
    """The number box of a viser slider or number input, found through its label."""
    lab = page.locator("label", has_text=re.compile(f"^{re.escape(label)}$")).first
    target = lab.get_attribute("for")
    row = page.locator(f"[id='{target}']").locator(
        "xpath=ancestor::div[contains(@class,'mantine-Flex-root')][1]"
    )
    box = row.locator("input:not([type=hidden])").last
    if box.count() == 0:
        box = page.locator(f"input[id='{target}']")
    return box


def set_number(page: Any, label: str, value: str) -> None:
    """Type ``value`` into a slider's or number input's box and commit it with Enter."""
    box = number_box(page, label)
    box.click()
    box.fill(value)
    box.press("Enter")


def returns_placed(app: Any, timeout: float = 300.0) -> Any:
    """Wait until the inspector ``app`` has placed its log's returns (a wide-beam log's are
    carved in a child process a moment after it loads, and a map trained before they land is
    trained again on them); returns ``app``. Measure a trained map only after this."""
    wait_for(lambda: app.features.session.data.returns != "carving", timeout=timeout)
    return app
