"""Regenerate the README's two inspector screenshots (headless Debian chromium, playwright).

    python -m docs.inspector_screenshots          # from the repository root

``docs/inspector-node.png``: the bundled room trained for 100 epochs (seed 0), the node with the
most points selected (its points and contour highlighted, the *Node* folder in view);
``docs/inspector-path.png``: the same map with a planned path and the robot dropped and
localized. Each is the browser's own picture of a 1200 x 720 window, quantized to 96 colours so
that it stays small (< 200 kB).
"""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np

from benchmarks._browser import (
    dismiss_webgl_notice,
    free_port,
    launch,
    open_inspector,
    wait_text,
)

DOCS = Path(__file__).resolve().parent


def save_small(png: bytes, path: Path, colours: int = 96) -> int:
    """Write a screenshot as a palette PNG of ``colours`` colours; returns its size in bytes."""
    from PIL import Image

    image = Image.open(io.BytesIO(png)).convert("RGB")
    small = image.quantize(colors=colours, method=Image.Quantize.MEDIANCUT, dither=0)
    small.save(path, optimize=True)
    return path.stat().st_size


def main() -> None:
    from playwright.sync_api import sync_playwright

    from app.server import Inspector

    app = Inspector("room", port=free_port())
    f, s = app.features, app.features.session
    try:
        app.worker.call(lambda: f.training.reset({"random_state": 0}))
        app.worker.call(f.training.run_to_end, timeout=120)
        with sync_playwright() as p:
            browser = launch(p)
            page = open_inspector(browser, app.server.get_port(), settle=3.0)
            wait_text(page, r"^Epoch 100/100 .* done", 30)
            k = app.worker.call(lambda: int(np.argmax(s.nodes.counts)))
            app.worker.call(lambda: s.click(s.nodes.means[k]))  # as a click on the node
            wait_text(page, rf"^Node {k} · level 0", 10)
            page.get_by_text("Clear selection").scroll_into_view_if_needed()
            dismiss_webgl_notice(page)
            time.sleep(1.0)
            size = save_small(page.screenshot(), DOCS / "inspector-node.png")
            print(f"docs/inspector-node.png: node {k}, {size / 1e3:.0f} kB")
            app.worker.call(f.node.clear)

            def plan_and_drop() -> None:
                s.pick("start")
                s.click([1.3, 1.3])
                s.click([5.2, 4.6])
                f.localize.drop_robot([5.0, 1.5, 0.5])

            app.worker.call(plan_and_drop)
            wait_text(page, r"^Path \d+\.\d+ m", 15)
            wait_text(page, r"^Error \d+\.\d+ cm", 20)
            page.get_by_role("button", name="Drop robot").scroll_into_view_if_needed()
            time.sleep(2.0)  # the ghost robot's climb
            dismiss_webgl_notice(page)
            time.sleep(0.5)
            size = save_small(page.screenshot(), DOCS / "inspector-path.png")
            print(f"docs/inspector-path.png: {size / 1e3:.0f} kB")
            browser.close()
    finally:
        app.close()


if __name__ == "__main__":
    main()
