"""The inspector's figures (issue 6): epoch + redraw time, slider-to-path latency in the browser,
and 100 epochs at full speed in the browser, all on the bundled room.

The epoch figure runs the real session on a real viser server (scene messages included) with no
browser attached; the other two drive the real page in headless Debian chromium via playwright
and time on the browser's clock (``performance.now()``).

Run: ``python -m benchmarks.bench_app`` (``--quick`` for fewer repetitions).
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._browser import (
    CHROMIUM,
    free_port,
    launch,
    number_box,
    open_inspector,
    set_number,
    wait_for,
    wait_text,
)
from benchmarks._common import Table, main_for


def _timed_epochs(training: Any) -> list[float]:
    """Times (s) of every epoch + redraw ``training`` runs from now on, by Play or by Step.

    Wraps the instance's ``step`` (Play's ticker and Step both call ``self.step()``); a call
    that ran no epoch (training had finished) is not counted.
    """
    times: list[float] = []
    step = training.step

    def timed() -> bool:
        t0 = time.perf_counter()
        ran = step()
        if ran:
            times.append(time.perf_counter() - t0)
        return ran

    training.step = timed
    return times


def _epoch_table(quick: bool) -> Table:
    from app.server import Inspector

    t = Table(
        "Inspector: one epoch + redraw on the bundled room (real viser server, no browser)",
        ["what", "epochs", "median ms", "p90 ms", "max ms", "target"],
    )
    app = Inspector("room", port=free_port())
    try:
        s, tr = app.features.session, app.features.training
        times = _timed_epochs(tr)
        runs = 1 if quick else 3
        ellipse_only: list[float] = []
        full: list[float] = []
        for _ in range(runs):
            app.worker.call(tr.reset)
            # Play at full speed: the ellipses every epoch, polygons + replan at most every 0.25 s.
            app.worker.call(lambda: (times.clear(), tr.set_speed(60)))
            app.worker.call(lambda: tr.set_playing(True))
            while app.worker.call(lambda: tr.state.fit_iter is not None):
                time.sleep(0.05)
            ellipse_only += times
            # Stepping (not playing): polygons and replanning on every epoch too.
            app.worker.call(tr.reset)
            app.worker.call(lambda: (s.pick("start"), s.click([1.3, 1.3]), s.click([5.2, 4.6])))
            times.clear()
            while app.worker.call(lambda: tr.state.fit_iter is not None):
                app.worker.call(tr.step)
            full += times
        for name, xs in (
            ("epoch + ellipses (Play; polygons every 0.25 s)", ellipse_only),
            ("epoch + ellipses + polygons (Step; replan debounced 0.15 s)", full),
        ):
            a = np.asarray(xs) * 1000
            t.add(
                name,
                len(xs),
                float(np.median(a)),
                float(np.percentile(a, 90)),
                float(a.max()),
                "< 30 ms",
            )
        t.notes.append(
            f"final map: {s.n_nodes} nodes from {s.data.points.shape[0]} points; "
            "times include building and queueing the viser scene messages"
        )
    finally:
        app.close()
    return t


_WATCH = """
(pattern) => {
  window.__t0 = null; window.__t1 = null;
  const re = new RegExp(pattern, 'm');
  document.addEventListener('input', () => {
    if (window.__t0 === null) window.__t0 = performance.now();
  }, {capture: true, once: true});
  const obs = new MutationObserver(() => {
    if (window.__t0 !== null && window.__t1 === null && re.test(document.body.innerText)) {
      window.__t1 = performance.now(); obs.disconnect();
    }
  });
  obs.observe(document.body, {subtree: true, childList: true, characterData: true});
}
"""


def _browser_tables(quick: bool) -> list[Table]:
    from app.server import Inspector

    slider = Table(
        "Inspector in the browser: confidence change -> new path on the page (chromium clock)",
        ["confidence", "ms", "path"],
    )
    train = Table(
        "Inspector in the browser: 100 epochs at full speed (Play, 60 = full speed)",
        ["run", "seconds (browser clock)", "epochs/s", "server seconds", "nodes", "target"],
    )
    if not CHROMIUM.exists():
        for t in (slider, train):
            t.notes.append("skipped: /usr/bin/chromium not found")
        return [slider, train]
    from playwright.sync_api import sync_playwright

    app = Inspector("room", port=free_port())
    f = app.features
    try:
        with sync_playwright() as p:
            browser = launch(p)
            page = open_inspector(browser, app.server.get_port())
            set_number(page, "Epochs / s", "60")
            wait_for(lambda: f.training.state.epochs_per_second >= 60, timeout=5)
            for run in range(1 if quick else 3):
                if run:
                    page.get_by_role("button", name="Reset", exact=True).click()
                    wait_text(page, r"^Epoch 0/100", 10)
                t0 = page.evaluate("() => performance.now()")
                page.get_by_role("button", name="Play", exact=True).click()
                s0 = time.perf_counter()
                while not f.training.state.finished and time.perf_counter() - s0 < 120:
                    time.sleep(0.005)
                server_sec = time.perf_counter() - s0
                wait_text(page, r"^Epoch 100/100 .* done", 120)
                t1 = page.evaluate("() => performance.now()")
                sec = (t1 - t0) / 1000.0
                train.add(run + 1, sec, 100 / sec, server_sec, f.session.n_nodes, "< 10 s")
            train.notes.append(
                "from the Play click to the page showing 'Epoch 100/100 … done', timed in the "
                "page (includes the click's round trip and the software-WebGL rendering)"
            )
            # Start and goal, then slide the confidence through its number box.
            app.worker.call(
                lambda: (
                    f.session.pick("start"),
                    f.session.click([1.3, 1.3]),
                    f.session.click([5.2, 4.6]),
                )
            )
            wait_text(page, r"^Path \d", 10)
            values = [0.8, 0.7, 0.6]
            if not quick:
                values = [0.85, 0.8, 0.75, 0.7, 0.65, 0.6, 0.7, 0.8, 0.9, 0.95]
            times: list[float] = []
            for v in values:
                page.evaluate(_WATCH, rf"^(Path \d+\.\d+ m · p {v:.2f}|No path)")
                box = number_box(page, "Confidence")
                box.fill(f"{v:.2f}")
                box.press("Enter")
                end = time.monotonic() + 15
                while page.evaluate("() => window.__t1") is None and time.monotonic() < end:
                    time.sleep(0.01)
                t0, t1 = page.evaluate("() => [window.__t0, window.__t1]")
                ms = float("nan") if t1 is None or t0 is None else t1 - t0
                times.append(ms)
                plan = f.planning.state.plan
                desc = f"{plan.length:.2f} m" if plan is not None and plan.found else "none"
                slider.add(f"{v:.2f}", ms, desc)
            ok = [x for x in times if x == x]
            if ok:
                slider.notes.append(
                    f"median {statistics.median(ok):.0f} ms, min {min(ok):.0f} ms, "
                    f"max {max(ok):.0f} ms (target "
                    "< 200 ms): from the number box's input event to the new path's text in "
                    "the DOM (the path's line segments arrive in the same message batch)"
                )
            browser.close()
    finally:
        app.close()
    return [slider, train]


def run(quick: bool, data: Path) -> list[Table]:
    load = os.getloadavg()[0]
    tables = [_epoch_table(quick), *_browser_tables(quick)]
    for t in tables:
        t.notes.append(
            f"load average at start {load:.1f} on {os.cpu_count()} cores (other jobs share them)"
        )
    return tables


if __name__ == "__main__":
    main_for(run)
