"""The inspector's figures (issue 6): epoch + redraw time, slider-to-path latency in the browser,
and 100 epochs at full speed in the browser, all on the bundled room.

The epoch figure runs the real session on a real viser server (scene messages included) with no
browser attached; the other two drive the real page in headless Debian chromium via playwright
and time on the browser's clock (``performance.now()``).

Run: ``python -m benchmarks.bench_app`` (``--quick`` for fewer repetitions).
"""

from __future__ import annotations

import math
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


def _confidence_to_text_ms(page: Any, value: float, pattern: str) -> float:
    """Type ``value`` into the Confidence number box; milliseconds (page clock) until a panel
    text matches ``pattern`` (NaN if none within 15 s)."""
    page.evaluate(_WATCH, pattern)
    box = number_box(page, "Confidence")
    box.fill(f"{value:.2f}")
    box.press("Enter")
    end = time.monotonic() + 15
    while page.evaluate("() => window.__t1") is None and time.monotonic() < end:
        time.sleep(0.005)
    t0, t1 = page.evaluate("() => [window.__t0, window.__t1]")
    return float("nan") if t1 is None or t0 is None else float(t1 - t0)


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
                ms = _confidence_to_text_ms(page, v, rf"^(Path \d+\.\d+ m · p {v:.2f}|No path)")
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


def _map_file(env: str, folder: Path, **params: object) -> Path:
    """A map of a bundled log with its explored space, saved as ``hecmap train`` would."""
    from hecmap.explored import attach
    from hecmap.io import load_log
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    log = load_log(env)
    model = attach(HECKohonen(random_state=0, **params).fit(log.points()), log)  # type: ignore[arg-type]
    return save_map(model, folder / f"{env}.map", source=env)


def _connected_pair(path: Path, env: str, rng: np.random.Generator) -> tuple[tuple, tuple]:
    """A start and goal among the log's robot poses (where the robot was), at least 8 m apart,
    with a path at p = 0.6 (most of the 500-node floor map is covered by nodes)."""
    from hecmap.io import load_log
    from hecmap.io.mapfile import load_map
    from hecmap.planning import plan

    model = load_map(path)
    poses = load_log(env).pose[:, :2]
    for _ in range(300):
        s, g = poses[rng.integers(0, len(poses), 2)]
        if np.hypot(*(s - g)) >= 8.0 and plan(model, s, g, 0.6, 0.2).found:
            return tuple(s.tolist()), tuple(g.tolist())
    raise RuntimeError("no connected start/goal pair found")


def _timed_confidence(planning: Any) -> list[tuple[float, float]]:
    """(wall, thread CPU) seconds of every ``set_confidence`` the worker runs from now on:
    ellipses, polygons, the replan and their scene messages, server side."""
    times: list[tuple[float, float]] = []
    inner = planning.set_confidence

    def timed(p: float) -> None:
        t0, c0 = time.perf_counter(), time.thread_time()
        inner(p)
        times.append((time.perf_counter() - t0, time.thread_time() - c0))

    planning.set_confidence = timed
    return times


def _median_ms(times: list[tuple[float, float]], column: int) -> float:
    return statistics.median(t[column] for t in times) * 1e3 if times else math.nan


def _slider_table(quick: bool) -> Table:
    """Slider -> path on the page over many confidence moves, room and a 500-node floor."""
    import tempfile

    from app.server import Inspector

    moves = 30 if quick else 100
    t = Table(
        f"Inspector in the browser: {moves} confidence moves -> new path on the page",
        [
            "map",
            "nodes",
            "moves",
            "median ms",
            "p90 ms",
            "max ms",
            "relaxed",
            "no path",
            "server median ms (wall)",
            "server median ms (thread CPU)",
            "target",
        ],
    )
    if not CHROMIUM.exists():
        t.notes.append("skipped: /usr/bin/chromium not found")
        return t
    from playwright.sync_api import sync_playwright

    cases: list[tuple[str, dict, tuple | None, tuple | None, str]] = [
        ("room", {}, (1.3, 1.3), (5.2, 4.6), "median < 100 ms, max < 200 ms"),
        (
            "floor",
            {"n_nodes": 500, "mitosis": False, "prune": False, "epochs": 20 if quick else 100},
            None,
            None,
            "-",
        ),
    ]
    rng = np.random.default_rng(5)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        browser = launch(p)
        for env, params, start, goal, target in cases:
            path = _map_file(env, Path(tmp), **params)
            if start is None or goal is None:
                start, goal = _connected_pair(path, env, rng)
            app = Inspector(env, map_path=str(path), port=free_port())
            try:
                page = open_inspector(browser, app.server.get_port())
                f = app.features

                def place(s: tuple = start, g: tuple = goal, f: Any = f) -> None:
                    f.planning.set_robot_radius(0.2)
                    f.session.pick("start")
                    f.session.click(list(s))
                    f.session.click(list(g))

                app.worker.call(place)
                wait_text(page, r"^(Path \d|No path)", 20)
                server = _timed_confidence(f.planning)
                times: list[float] = []
                relaxed = missing = 0
                current = round(f.session.confidence, 2)
                for _ in range(moves):
                    v = current
                    while v == current:
                        v = round(float(rng.uniform(0.55, 0.98)), 2)
                    current = v
                    pattern = (
                        rf"^(Path \d+\.\d+ m · p {v:.2f} |Path .*relaxed from {v:.2f}\)|"
                        rf"No path: no path at p={v:g}:)"
                    )
                    times.append(_confidence_to_text_ms(page, v, pattern))
                    result = f.planning.state.plan
                    relaxed += bool(result is not None and result.relaxed and result.found)
                    missing += bool(result is None or not result.found)
                ok = np.array([x for x in times if x == x])
                t.add(
                    env,
                    f.session.n_nodes,
                    f"{len(ok)}/{moves}",
                    float(np.median(ok)) if len(ok) else math.nan,
                    float(np.percentile(ok, 90)) if len(ok) else math.nan,
                    float(ok.max()) if len(ok) else math.nan,
                    relaxed,
                    missing,
                    _median_ms(server, 0),
                    _median_ms(server, 1),
                    target,
                )
                page.close()
            finally:
                app.close()
        browser.close()
    t.notes += [
        "random confidences in [0.55, 0.98] typed into the slider's number box, robot radius "
        "0.2 m, start and goal fixed; from the box's input event to the plan's text for that "
        "confidence in the DOM (chromium clock; polygons, plan and their scene messages): "
        "the path's segments arrive in the same batch. 'server': the worker's set_confidence "
        "(ellipses, path polygons, the replan by the map's Planner, scene messages), its wall "
        "time and its thread's CPU time.",
        "maps: HECKohonen(random_state=0) on the room; HECKohonen(n_nodes=500, mitosis=False, "
        "prune=False) on the floor; both with the log's explored space, loaded from a map file.",
    ]
    return t


def run(quick: bool, data: Path) -> list[Table]:
    load = os.getloadavg()[0]
    tables = [_epoch_table(quick), *_browser_tables(quick), _slider_table(quick)]
    for t in tables:
        t.notes.append(
            f"load average at start {load:.1f} on {os.cpu_count()} cores (other jobs share them)"
        )
    return tables


if __name__ == "__main__":
    main_for(run)
