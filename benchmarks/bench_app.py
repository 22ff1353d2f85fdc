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
    returns_placed,
    screen_point,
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
    app = returns_placed(Inspector("room", port=free_port()))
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
([pattern]) => {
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


#: Runs in the page before viser (``open_inspector(init_script=...)``): the first frame that
#: draws a vertex array ``window.__want = {n, x, y}`` (its length and first vertex), whether it
#: hands WebGL that array in the frame (new geometry) or draws a buffer that holds it already (a
#: still made visible: every vertex buffer's signature is kept, and each vertex array object's
#: buffers; meshes draw elements, point clouds arrays); at the end of that frame a one-pixel
#: read-back waits until the GPU process has rasterized it, and ``window.__drawn`` is the time
#: then (page clock).
_DRAWN = """
(() => {
  window.__want = null; window.__drawn = null;
  const same = (w, n, x, y) => w && w.gl === undefined && n === w.n && x === w.x && y === w.y;
  const hit = (ctx, data) => {
    if (data instanceof Float32Array && same(window.__want, data.length, data[0], data[1]))
      window.__want.gl = ctx;
  };
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, attrs) {
    const ctx = getContext.call(this, type, attrs);
    if (ctx && (type === 'webgl2' || type === 'webgl') && !ctx.__watched) {
      ctx.__watched = true;
      const sig = new WeakMap(), vaoBuffers = new WeakMap();
      let bound = null, vao = null;
      const f = (name) => ctx[name].bind(ctx);
      const bindBuffer = f('bindBuffer'), bufferData = f('bufferData');
      const bufferSubData = f('bufferSubData'), attrib = f('vertexAttribPointer');
      const drawElements = f('drawElements'), drawArrays = f('drawArrays');
      const bindVertexArray = ctx.bindVertexArray ? f('bindVertexArray') : null;
      const keep = (data) => {
        if (bound && data instanceof Float32Array) sig.set(bound, [data.length, data[0], data[1]]);
      };
      ctx.bindBuffer = (t, b) => {
        if (t === ctx.ARRAY_BUFFER) bound = b;
        return bindBuffer(t, b);
      };
      ctx.bufferData = (t, data, ...rest) => {
        if (t === ctx.ARRAY_BUFFER) keep(data);
        hit(ctx, data); return bufferData(t, data, ...rest);
      };
      ctx.bufferSubData = (t, at, data, ...rest) => {
        if (t === ctx.ARRAY_BUFFER && at === 0) keep(data);
        hit(ctx, data); return bufferSubData(t, at, data, ...rest);
      };
      if (bindVertexArray) ctx.bindVertexArray = (v) => { vao = v; return bindVertexArray(v); };
      ctx.vertexAttribPointer = (...a) => {
        if (vao && bound) {
          if (!vaoBuffers.has(vao)) vaoBuffers.set(vao, new Set());
          vaoBuffers.get(vao).add(bound);
        }
        return attrib(...a);
      };
      const drawsKept = () => {
        const w = window.__want;
        if (w && w.gl === undefined && vao && vaoBuffers.has(vao)) {
          for (const b of vaoBuffers.get(vao)) {
            const g = sig.get(b);
            if (g && same(w, g[0], g[1], g[2])) { w.gl = ctx; break; }
          }
        }
      };
      ctx.drawElements = (...a) => { drawsKept(); return drawElements(...a); };
      ctx.drawArrays = (...a) => { drawsKept(); return drawArrays(...a); };  // point clouds
    }
    return ctx;
  };
  const raf = window.requestAnimationFrame.bind(window);
  window.requestAnimationFrame = (cb) => raf((t) => {
    cb(t);
    const w = window.__want;
    if (w && w.gl && window.__drawn === null) {
      w.gl.readPixels(0, 0, 1, 1, w.gl.RGBA, w.gl.UNSIGNED_BYTE, new Uint8Array(4));
      window.__drawn = performance.now();
    }
  });
})();
"""


#: Records the gaps between the page's animation frames (how long each frame took to come).
_FRAMES = """
() => {
  window.__frames = []; let last = performance.now();
  const loop = (t) => { window.__frames.push(t - last); last = t; requestAnimationFrame(loop); };
  requestAnimationFrame(loop);
}
"""


def _confidence_to_text_ms(page: Any, value: float, pattern: str) -> float:
    """Type ``value`` into the Confidence number box; milliseconds (page clock) until a panel
    text matches ``pattern`` (NaN if none within 15 s)."""
    page.evaluate(_WATCH, [pattern])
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

    app = returns_placed(Inspector("room", port=free_port()))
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
    """A map of a bundled log with its explored space, saved as ``hecmap train`` would (on the
    returns carved on their arcs: the bundled logs are wide-beam sonar)."""
    from hecmap.arcs import record_returns, training_points
    from hecmap.explored import attach
    from hecmap.io import load_log
    from hecmap.io.mapfile import save_map
    from hecmap.model import HECKohonen

    log = load_log(env)
    points, carved = training_points(log)
    model = HECKohonen(random_state=0, **params).fit(points)  # type: ignore[arg-type]
    record_returns(attach(model, log), carved)
    returns = "carved" if carved else "axis"
    return save_map(model, folder / f"{env}.map", source=env, extra={"returns": returns})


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
                page.evaluate(_FRAMES)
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
                frames = np.asarray(page.evaluate("() => window.__frames.splice(0)"), float)
                if len(frames):
                    t.notes.append(
                        f"{env}: page frames during the moves (requestAnimationFrame gaps): "
                        f"median {np.median(frames):.0f} ms, p90 {np.percentile(frames, 90):.0f}, "
                        f"max {frames.max():.0f}; a move whose input lands in a long frame (the "
                        "software-WebGL redraw of the previous move) waits for it"
                    )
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
        "the path's segments arrive in the same batch (the feature sends one move's ellipses, "
        "polygons, path and texts in one atomic window). 'server': the worker's set_confidence "
        "(ellipses, path polygons, the replan by the map's Planner, scene messages), its wall "
        "time and its thread's CPU time.",
        "maps: HECKohonen(random_state=0) on the room; HECKohonen(n_nodes=500, mitosis=False, "
        "prune=False) on the floor; both fitted on the returns carved on their arcs and with the "
        "log's explored space (as `hecmap train`), loaded from a map file.",
    ]
    return t


def lapped_log(env: str, max_bytes: int, seed: int = 0) -> tuple[bytes, int]:
    """A native sonar log of whole laps of a bundled environment's route, as large as fits in
    ``max_bytes``: each lap's ranges with fresh 1 cm noise, times and scan ids running on.
    Returns ``(file bytes, laps)``."""
    import dataclasses
    import tempfile

    from hecmap.io import load_log, save_log

    log = load_log(env)
    rng = np.random.default_rng(seed)
    with tempfile.TemporaryDirectory() as tmp:
        one = Path(save_log(log, Path(tmp) / "lap.log")).stat().st_size
        laps = max(1, max_bytes // one)
        while True:
            n = log.range.shape[0]
            span = float(log.time[-1] - log.time[0]) + 1.0
            scans = int(log.scan.max()) + 1
            tiled = dataclasses.replace(
                log,
                time=np.concatenate([log.time + i * span for i in range(laps)]),
                scan=np.concatenate([log.scan + i * scans for i in range(laps)]),
                transducer=np.tile(log.transducer, laps),
                pose=np.tile(log.pose, (laps, 1)),
                range=np.tile(log.range, laps) + rng.normal(0.0, 0.01, n * laps),
                bearing=np.tile(log.bearing, laps),
                offset=np.tile(log.offset, (laps, 1)),
            )
            tiled = dataclasses.replace(tiled, range=np.clip(tiled.range, log.min_range, None))
            content = Path(save_log(tiled, Path(tmp) / "laps.log")).read_bytes()
            if len(content) <= max_bytes or laps == 1:
                return content, laps
            laps -= 1


_WATCH_EVENT = """
([pattern, event]) => {
  window.__t0 = null; window.__t1 = null;
  const re = new RegExp(pattern, 'm');
  document.addEventListener(event, () => {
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


def _open_log_table(quick: bool, data: Path) -> Table:
    """Open a log from the page ("train a new map from this log") to its first drawn epoch."""
    import re
    import tempfile

    from app.server import Inspector
    from app.upload import MAX_UPLOAD_BYTES

    t = Table(
        "Inspector in the browser: open a log from the page to its first drawn epoch",
        [
            "log",
            "MB",
            "readings",
            "points",
            "transfer s",
            "parse s",
            "load s",
            "to page s",
            "Step -> epoch 1 s",
            "total s",
            "target",
            "explored s (after)",
            "worker wait ms meanwhile (median / max)",
        ],
    )
    if not CHROMIUM.exists():
        t.notes.append("skipped: /usr/bin/chromium not found")
        return t
    from playwright.sync_api import sync_playwright

    from hecmap.io.floorplan import load_plan  # noqa: F401 - the laps need the bundled data

    cases: list[tuple[str, bytes, str]] = []
    # One lap of the floor's route, and as many as the upload limit (20 MiB) holds.
    sizes = [1_300_000] + ([] if quick else [5_200_000]) + [MAX_UPLOAD_BYTES]
    for size in sizes:
        laps, n_laps = lapped_log("floor", size)
        cases.append((f"floor-{n_laps}-laps.log", laps, f"native sonar, floor route x {n_laps}"))
    fr079 = data / "fr079/freiburg-079-corrected.log"
    if fr079.is_file():
        cases.append(("freiburg-079-corrected.log", fr079.read_bytes(), "CARMEN laser (fr079)"))
    else:
        t.notes.append(f"fr079 skipped: {fr079} not found")
    app = returns_placed(Inspector("room", port=free_port()))
    f = app.features
    marks: dict[str, float] = {}
    upload, apply, arrived = f.files.upload, f.files.apply, f.files._explored_arrived

    def timed_arrived(log: Any, *args: Any) -> Any:
        current = log is f.session.data.log  # else it is dropped: another log came since
        try:
            return arrived(log, *args)
        finally:
            if current:
                marks["explored"] = time.perf_counter()

    def timed_upload(*args: Any, **kw: Any) -> Any:
        marks["received"] = time.perf_counter()
        return upload(*args, **kw)

    def timed_apply(*args: Any, **kw: Any) -> Any:
        marks["parsed"] = time.perf_counter()
        try:
            return apply(*args, **kw)
        finally:
            marks["loaded"] = time.perf_counter()

    f.files.upload, f.files.apply = timed_upload, timed_apply  # type: ignore[method-assign]
    f.files._explored_arrived = timed_arrived  # type: ignore[method-assign]
    notes: list[tuple[str, str]] = []
    notify = app.canvas.notify

    def heard(title: str, body: str, *rest: Any) -> None:
        notes.append((title, body))
        notify(title, body, *rest)

    app.canvas.notify = heard  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
            browser = launch(p)
            page = open_inspector(browser, app.server.get_port())
            lab = page.locator("label", has_text=re.compile("^Upload does$")).first
            page.locator(f"input[id='{lab.get_attribute('for')}']").click()
            page.get_by_role("option", name="train a new map from this log", exact=True).click()
            wait_for(lambda: f.files.upload_action.value.startswith("train"), timeout=5)
            wait_for(lambda: not f.session.data.explored_pending, timeout=60)  # the room's
            for name, content, kind in cases:
                marks.clear()
                page.evaluate(_WATCH_EVENT, [rf"{re.escape(name)} · .* \d+ points", "change"])
                path = Path(tmp) / name  # a file on disk: the browser reads it itself
                path.write_bytes(content)
                sent = time.perf_counter()
                page.locator("input[type=file]").first.set_input_files(path, timeout=120_000)
                end = time.monotonic() + 900
                while page.evaluate("() => window.__t1") is None and time.monotonic() < end:
                    time.sleep(0.05)
                t0, t1 = page.evaluate("() => [window.__t0, window.__t1]")
                if t1 is None or "loaded" not in marks:
                    said = [n[:2] for n in notes[-3:]]
                    t.add(name, len(content) / 1e6, *["-"] * 7, "failed", "", "-", "-")
                    t.notes.append(f"{name}: not shown within 900 s ({sorted(marks)}; {said})")
                    continue
                shown = time.perf_counter()
                page.evaluate(_WATCH_EVENT, [r"^Epoch 1/", "click"])
                step = page.get_by_role("button", name="Step", exact=True)
                step.click(no_wait_after=True, timeout=120_000)
                end = time.monotonic() + 120
                while page.evaluate("() => window.__t1") is None and time.monotonic() < end:
                    time.sleep(0.01)
                s0, s1 = page.evaluate("() => [window.__t0, window.__t1]")
                step_s = math.nan if s1 is None or s0 is None else (s1 - s0) / 1000.0
                open_s = (t1 - t0) / 1000.0
                # The explored space follows in the background: wait for it (the next log
                # would abandon it), timed from the end of the load, posting a no-op to the
                # worker every 0.1 s meanwhile (as clicks would be) to time how long it waits.
                waits: list[float] = []
                end = time.monotonic() + 600
                while "explored" not in marks and time.monotonic() < end:
                    c0 = time.perf_counter()
                    app.worker.call(lambda: None)
                    waits.append(time.perf_counter() - c0)
                    time.sleep(0.1)
                d = f.session.data
                t.add(
                    f"{name} ({kind})",
                    len(content) / 1e6,
                    int(d.log.range.shape[0]) if d.log is not None else "-",
                    int(d.points.shape[0]),
                    marks["received"] - sent,
                    marks["parsed"] - marks["received"],
                    marks["loaded"] - marks["parsed"],
                    shown - marks["loaded"],
                    step_s,
                    open_s + step_s,
                    "< 5 s",
                    marks["explored"] - marks["loaded"] if "explored" in marks else "-",
                    f"{np.median(waits) * 1e3:.1f} / {max(waits) * 1e3:.0f}" if waits else "-",
                )
            browser.close()
    finally:
        app.close()
    t.notes += [
        "'Upload does: train a new map from this log', a file on disk given to the page's "
        "upload input; transfer: from choosing the file to the server holding every byte; "
        "parse: the parser process (sonar emulated there from a laser log) and the wait for "
        "the worker; load: the worker replacing the data (scene), training reset; to page: until "
        "the page shows the new log's source line; Step -> epoch 1: the Step click to "
        "'Epoch 1/' on the page (one epoch on every point, ellipses drawn). total: the page "
        "clock from the file input's change event to the source line, plus Step.",
        "explored s (after): the log's explored space (hecmap.explored.swept_area), computed "
        "in a child process started by the first drawn epoch (app.background), from the end "
        "of the load to its arrival on the worker: off the critical path, not in total. "
        "worker wait: a no-op command posted every 0.1 s meanwhile, from posting to done "
        "(what a click waits for while the explored space is computed).",
        "the 20 MiB upload limit holds at most 2 million readings (UPLOAD_LIMITS), so a 20 MB "
        "log is a sonar log (~94 bytes a reading): the floor's route driven lap after lap "
        "(1 lap, and the 17 laps of 20 MB; a full run adds 4 laps); fr079 (1.7 million laser "
        "readings in 9.5 MB, sonar emulated on loading) is the densest real log that fits.",
    ]
    return t


#: In a watching tab: every animation frame's time and gap, and each new epoch on the status
#: line (time, epoch), on the page clock.
_TAB_WATCH = """
() => {
  window.__fr = []; window.__ep = [];
  let last = performance.now(), el = null, prev = null;
  const loop = (t) => { window.__fr.push([t, t - last]); last = t; requestAnimationFrame(loop); };
  requestAnimationFrame(loop);
  const re = /^Epoch (\\d+)\\//;
  new MutationObserver(() => {
    if (!el || !el.isConnected)
      el = [...document.querySelectorAll('p')].find((p) => re.test(p.textContent)) || null;
    const m = el && re.exec(el.textContent);
    if (m && m[1] !== prev) { prev = m[1]; window.__ep.push([performance.now(), +m[1]]); }
  }).observe(document.body, {subtree: true, childList: true, characterData: true});
}
"""


def _tab_rates(frames: np.ndarray, epochs: np.ndarray, t0: float, t1: float) -> list[str]:
    """A watching tab over [t0, t1] ms (page clock): its animation frames per second and
    longest frame gap (ms), and the epochs per second its status line advanced and the longest
    time without a new epoch (s)."""
    f = frames[(frames[:, 0] > t0) & (frames[:, 0] <= t1)]
    e = epochs[(epochs[:, 0] > t0) & (epochs[:, 0] <= t1)]
    seconds = (t1 - t0) / 1000.0
    steps = np.diff(np.concatenate(([t0], e[:, 0], [t1])))
    prior = epochs[epochs[:, 0] <= t0, 1][-1:]  # the epoch shown at t0, if any
    advanced = int(np.clip(np.diff(np.concatenate((prior, e[:, 1]))), 0, None).sum())
    return [
        f"{seconds:.1f}",
        f"{len(f) / seconds:.1f}",
        f"{f[:, 1].max():.0f}" if len(f) else "-",
        f"{advanced / seconds:.1f}",
        f"{steps.max() / 1000.0:.2f}",
    ]


def _other_tab_table(quick: bool) -> Table:
    """Another tab's frame rate while one tab opens a 20 MB log and trains it (issue 16)."""
    import re
    import tempfile

    from app.server import Inspector
    from app.upload import MAX_UPLOAD_BYTES

    t = Table(
        "Inspector in the browser: another tab while one tab opens a 20 MB log and trains it",
        ["phase", "seconds", "frames/s", "longest frame ms", "epochs/s shown", "longest s"],
    )
    if not CHROMIUM.exists():
        t.notes.append("skipped: /usr/bin/chromium not found")
        return t
    from playwright.sync_api import sync_playwright

    content, laps = lapped_log("floor", MAX_UPLOAD_BYTES)
    name = f"floor-{laps}-laps.log"
    app = returns_placed(Inspector("room", port=free_port()))
    f = app.features

    def play(epochs: int) -> None:  # as Reset (with that many epochs), 30 / s and Play do
        f.training.reset({"epochs": epochs})
        f.training.set_speed(30.0)
        f.training.set_playing(True)

    try:
        with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
            browser = launch(p)
            tab = open_inspector(browser, app.server.get_port())  # the one opening the log
            other = open_inspector(browser, app.server.get_port())
            lab = tab.locator("label", has_text=re.compile("^Upload does$")).first
            tab.locator(f"input[id='{lab.get_attribute('for')}']").click()
            tab.get_by_role("option", name="train a new map from this log", exact=True).click()
            wait_for(lambda: f.files.upload_action.value.startswith("train"), timeout=5)
            wait_for(lambda: not f.session.data.explored_pending, timeout=60)
            path = Path(tmp) / name
            path.write_bytes(content)
            other.bring_to_front()  # a tab in the background renders no frames
            other.evaluate(_TAB_WATCH)
            app.worker.call(lambda: play(10_000))
            time.sleep(4.0)
            t_send = float(other.evaluate("() => performance.now()"))
            tab.locator("input[type=file]").first.set_input_files(path, timeout=120_000)
            wait_for(lambda: f.session.data.points.shape[0] > 100_000, timeout=300)
            wait_text(other, rf"{re.escape(name)} · ", 60)
            # Shown in the other tab when its epoch counter went back (training reset).
            seen = np.array(other.evaluate("() => window.__ep"), dtype=float).reshape(-1, 2)
            back = np.flatnonzero((np.diff(seen[:, 1]) < 0) & (seen[1:, 0] > t_send))
            t_shown = float(seen[back[0] + 1, 0]) if len(back) else math.nan
            time.sleep(1.0)
            t_play = float(other.evaluate("() => performance.now()"))
            app.worker.call(lambda: play(10_000))  # the new log trained, watched by the tab
            time.sleep(5.0)
            t_end = float(other.evaluate("() => performance.now()"))
            frames = np.array(other.evaluate("() => window.__fr"), dtype=float).reshape(-1, 2)
            epochs = np.array(other.evaluate("() => window.__ep"), dtype=float).reshape(-1, 2)
            app.worker.call(lambda: f.training.set_playing(False))
            n = f.session.data.points.shape[0]
            t.add("room training (before)", *_tab_rates(frames, epochs, t_send - 3000, t_send))
            if t_shown == t_shown:
                t.add(
                    f"{len(content) / 1e6:.1f} MB log sent, parsed, loaded, shown (room training)",
                    *_tab_rates(frames, epochs, t_send, t_shown),
                )
            else:
                t.notes.append("the other tab's epoch counter never went back: no log shown")
            t.add(
                f"the new log ({n} points) training at 30 / s",
                *_tab_rates(frames, epochs, t_play, t_end),
            )
            browser.close()
    finally:
        app.close()
    t.notes += [
        "two tabs of one headless chromium on the same inspector; training plays at 30 "
        "epochs/s (10,000 epochs, so it never ends) while the first tab opens the log with "
        "'Upload does: train a new map from this log'; the other tab's animation frames "
        "(requestAnimationFrame; an idle page ticks at 60 / s, a frame the scene is redrawn in "
        "takes longer) and its status line's epoch counter, on its own clock (the page applies "
        "every queued message in a frame, so the counter jumps when frames are slow). The "
        "second row runs from choosing the file to the other tab's epoch counter going back "
        "(the new log applied and shown there: every tab follows); the third trains the new "
        "log (214,014 points, one epoch ~0.17 s of CPU: slower than 30 / s by itself).",
    ]
    return t


def _median_p90(ms: list[float]) -> str:
    a = np.array([x for x in ms if x == x])
    return f"{np.median(a):.0f} / {np.percentile(a, 90):.0f}" if len(a) else "-"


def _select_times(app: Any, page: Any, n: int) -> tuple[list[float], int, float, list[float]]:
    """Click the ``n`` nodes with the most points at their means, one after another: ms (page
    clock) from the pointerdown to the end of the first frame that hands WebGL the node's
    highlighted points, rasterized (``page`` opened with ``init_script=_DRAWN``).

    A first click (on the next largest node) is drawn in place and starts the prebuilt
    highlights; the ``n`` clicks are timed once they are built (a node with one shows its
    points by a switch of visibility). Returns their times, how many had a highlight, the
    first click's time, and the timed clicks' ms to the node's text in the DOM."""
    from app import draw, style
    from app.features.node_info import level_points

    f = app.features
    s = f.session

    def targets() -> list[tuple[int, tuple[float, float], Any]]:  # what each click will draw
        levels, level = f.training.shown_levels()
        nodes, pts = levels[level], s.data.points
        win = np.asarray(s.model.predict(pts))
        order = np.argsort(-np.asarray(nodes.counts), kind="stable")[: n + 1]
        z = style.SELECTED_POINTS.z
        out = []
        for k in np.roll(order, 1):  # the (n+1)-th largest first
            xyz = draw.lift(level_points(levels, level, int(k), pts, win), z)
            if int(k) not in f.node.highlights:
                xyz = draw.padded(xyz)  # drawn in place
            out.append((int(k), (float(nodes.means[k, 0]), float(nodes.means[k, 1])), xyz))
        return out

    (client,) = app.server.get_clients().values()
    texts: list[float] = []  # ms to the node's text in the DOM (the batch applied)

    def click(k: int, centre: tuple[float, float], xyz: Any) -> float:
        page.evaluate(
            "([n, x, y]) => { window.__want = {n, x, y}; window.__drawn = null; }",
            [int(xyz.size), float(xyz[0, 0]), float(xyz[0, 1])],
        )
        page.evaluate(_WATCH_EVENT, [rf"^Node {k} · ", "pointerdown"])
        page.mouse.click(*screen_point(client.camera, centre))
        end = time.monotonic() + 15
        while page.evaluate("() => window.__drawn") is None and time.monotonic() < end:
            time.sleep(0.005)
        t0, t1, t2 = page.evaluate("() => [window.__t0, window.__t1, window.__drawn]")
        texts.append(math.nan if t0 is None or t1 is None else float(t1 - t0))
        return math.nan if t0 is None or t2 is None else float(t2 - t0)

    first = click(*app.worker.call(targets)[0])
    wait_for(
        lambda: app.worker.call(lambda: bool(f.node.highlights) and not f.node.highlights_pending),
        timeout=120,
    )
    time.sleep(1.0)
    out: list[float] = []
    clicks = app.worker.call(targets)[1:]
    prebuilt = sum(1 for k, _, _ in clicks if k in f.node.highlights)
    for k, centre, xyz in clicks:
        if xyz.shape[0] == 0:
            continue
        out.append(click(k, centre, xyz))
        time.sleep(0.3)
    app.worker.call(f.node.clear)
    return out, prebuilt, first, texts[1:]


def _highlight_bytes(app: Any) -> int:
    """Bytes of the node highlights' vertex data on the scene (points, strip vertices and
    faces): what each tab holds for them."""
    total = 0
    for name in app.canvas.stills:
        if name.startswith("node"):
            for h in app.canvas.still_layers(name).values():
                for attr in ("points", "vertices", "faces"):
                    total += int(np.asarray(getattr(h, attr, np.zeros(0))).nbytes)
    return total


def _room_and_fr079(t: Table, data: Path) -> list[str]:
    """The inspector sources of the scrub and frame tables: the bundled room and fr079 (its
    path under ``data``; left out, with a note on ``t``, when it is not there)."""
    fr079 = data / "fr079/freiburg-079-corrected.log"
    if not fr079.is_file():
        t.notes.append(f"fr079 skipped: {fr079} not found")
        return ["room"]
    return ["room", str(fr079)]


def _row_name(source: str) -> str:
    return "room" if source == "room" else "fr079 (sonar emulated)"


def _scrub_table(quick: bool, data: Path) -> Table:
    """Epoch shown slider -> that epoch drawn on the page, room and fr079, after training."""
    from app import draw, style
    from app.features.replay import epoch_layers
    from app.server import Inspector

    moves = 15 if quick else 50
    t = Table(
        f"Inspector in the browser: {moves} moves of the Epoch shown slider -> that epoch drawn",
        [
            "log",
            "points",
            "nodes (last epoch)",
            "epochs kept",
            "history MB",
            "median ms",
            "p90 ms",
            "max ms",
            "drawn ms (median / p90)",
            "server ms (median)",
            "page frame ms (median / max)",
            "target",
            "select -> points drawn ms (median / p90)",
            "target (select)",
            "first move drawn ms (no stills yet)",
            "stills (epochs / MB / built in s)",
        ],
    )
    if not CHROMIUM.exists():
        t.notes.append("skipped: /usr/bin/chromium not found")
        return t
    from playwright.sync_api import sync_playwright

    cases = _room_and_fr079(t, data)
    rng = np.random.default_rng(3)
    with sync_playwright() as p:
        browser = launch(p)
        for source in cases:
            app = returns_placed(Inspector(source, port=free_port()))
            f = app.features
            try:
                app.worker.call(f.training.run_to_end, timeout=600)
                server: list[float] = []
                show = f.replay.show_epoch

                def timed(epoch: int, show: Any = show, server: list[float] = server) -> None:
                    t0 = time.perf_counter()
                    show(epoch)
                    server.append(time.perf_counter() - t0)

                f.replay.show_epoch = timed  # type: ignore[method-assign]
                page = open_inspector(browser, app.server.get_port(), init_script=_DRAWN)
                page.evaluate(_FRAMES)
                history = f.replay.history
                last = history[-1].epoch

                def move(
                    epoch: int, page: Any = page, f: Any = f, last: int = last
                ) -> tuple[float, float]:
                    """Type ``epoch`` into the slider's box: ms to its text, ms to it drawn."""
                    snap = f.replay.history[epoch - f.replay.history[0].epoch]
                    seg = epoch_layers(snap.nodes, snap.born, f.session.confidence)["ellipses"]
                    v, _ = draw.ribbon_mesh(seg, style.ELLIPSES.width)  # what the page draws
                    page.evaluate(
                        "([n, x, y]) => { window.__want = {n, x, y}; window.__drawn = null; }",
                        [int(v.size), float(v[0, 0]), float(v[0, 1])],
                    )
                    page.evaluate(_WATCH, [rf"^Showing epoch {epoch} of {last} "])
                    box = number_box(page, "Epoch shown")
                    box.fill(str(epoch))
                    box.press("Enter")
                    end = time.monotonic() + 15
                    while page.evaluate("() => window.__drawn") is None and time.monotonic() < end:
                        time.sleep(0.005)
                    t0, t1, t2 = page.evaluate("() => [window.__t0, window.__t1, window.__drawn]")
                    return (
                        math.nan if t0 is None or t1 is None else float(t1 - t0),
                        math.nan if t0 is None or t2 is None else float(t2 - t0),
                    )

                # The first move draws in place and starts the stills; time their building.
                _, first = move(last // 2)
                t_build = time.perf_counter()
                kept = len(history) - 1  # all but the live one
                previous, stable_at = -1, time.perf_counter()
                while time.perf_counter() - t_build < 120:
                    n_stills = app.worker.call(lambda r=f.replay: len(r.stills))
                    if n_stills != previous:
                        previous, stable_at = n_stills, time.perf_counter()
                    if n_stills >= kept or time.perf_counter() - stable_at > 2.0:
                        break
                    time.sleep(0.05)
                built_s = stable_at - t_build
                time.sleep(1.0)
                n_stills = len(f.replay.stills)
                page.evaluate("() => window.__frames.splice(0)")
                times: list[float] = []
                drawn: list[float] = []  # to the first frame drawing the epoch's ellipses
                current = last // 2
                for _ in range(moves):
                    epoch = current
                    while epoch == current:
                        epoch = int(rng.integers(1, last))  # a past epoch (the last is live)
                    current = epoch
                    text_ms, drawn_ms = move(epoch)
                    times.append(text_ms)
                    drawn.append(drawn_ms)
                ok = np.array([x for x in times if x == x])
                frames = np.array(page.evaluate("() => window.__frames"), dtype=float)
                frames = frames[frames > 20.0]  # the rendered ones (an idle tick is ~16 ms)
                app.worker.call(f.replay.go_live)
                time.sleep(1.0)
                selects, prebuilt, first_select, texts = _select_times(
                    app, page, 5 if quick else 15
                )
                name = _row_name(source)
                t.add(
                    name,
                    f.session.data.points.shape[0],
                    f.replay.history[-1].nodes.n_nodes,
                    len(f.replay.history),
                    f.replay.nbytes / 1e6,
                    float(np.median(ok)) if len(ok) else math.nan,
                    float(np.percentile(ok, 90)) if len(ok) else math.nan,
                    float(ok.max()) if len(ok) else math.nan,
                    _median_p90(drawn),
                    float(np.median(server) * 1000) if server else math.nan,
                    f"{np.median(frames):.0f} / {frames.max():.0f}" if len(frames) else "-",
                    "median < 100 ms",
                    _median_p90(selects),
                    "< 100 ms",
                    f"{first:.0f}",
                    f"{n_stills} / {f.replay.still_segments * 72 / 1e6:.1f} / {built_s:.1f}",
                )
                if len(ok) < moves:
                    t.notes.append(f"{name}: {moves - len(ok)} moves not drawn within 15 s")
                t.notes.append(
                    f"{name}: {prebuilt} of {len(selects)} clicked nodes shown by their "
                    f"prebuilt highlight ({len(f.node.highlights)} nodes have one, "
                    f"{_highlight_bytes(app) / 1e6:.2f} MB in each tab); to the "
                    f"node's text in the DOM {_median_p90(texts)} ms (median / p90); the first "
                    f"click (drawn in place, before the highlights): {first_select:.0f} ms"
                )
                missed = sum(1 for x in selects if x != x)
                if missed or not selects:
                    t.notes.append(f"{name}: {missed} of {len(selects)} clicks not drawn in 15 s")
                page.close()
            finally:
                app.close()
        browser.close()
    t.notes += [
        "after 100 epochs of training (default parameters); random past epochs typed into the "
        "slider's number box; median / p90 / max ms: from the box's input event to 'Showing "
        "epoch N of 100' in the DOM (chromium clock), set when the page applies the message "
        "batch that also carries the epoch's ellipses and births. drawn ms: to the end of the "
        "first frame that hands WebGL the epoch's ellipse vertices (found by their length and "
        "first vertex), after a one-pixel read-back that returns once the GPU process has "
        "rasterized that frame. viser applies a batch at the start of a frame and React commits "
        "the new geometry after it, so the frame that applies the batch still draws the old "
        "map: drawn = waiting for a frame + that frame + the next. "
        "server ms: Replay.show_epoch on the worker (rings built, scene messages queued).",
        "stills: the first move (to the middle epoch) is drawn in place and starts the "
        "stills (every kept past epoch's ellipses and births, built hidden on the idle worker, "
        "a few a turn, and shown by a switch of visibility: one frame sooner than new "
        "geometry); the timed moves start once they are built (epochs with one, their size "
        "in every tab at 72 bytes a segment, seconds from the first move until the last was "
        "built). drawn ms then finds the frame that draws the still's buffer.",
        "history MB: the replay's kept epochs (means, covariances, counts, births: "
        "Replay.nbytes), the memory scrubbing costs.",
        "page frame ms: the gaps between the page's animation frames over the moves that are "
        "longer than 20 ms, i.e. frames the software-WebGL scene was redrawn in.",
        "select -> points drawn: then, on the live map, a first click (drawn in place: it "
        "starts the highlights), and once every node's highlight is built (hidden, on the idle "
        "worker) the nodes with the most points clicked at their means one after another (5; "
        "15 in a full run), from the pointerdown to the end of the first frame that hands "
        "WebGL (or draws from a buffer holding) the node's highlighted points, rasterized.",
    ]
    return t


#: In the page: per animation frame that drew something, the time its callbacks took and the
#: time a one-pixel read-back then waited for the GPU process to rasterize it (ms).
_FRAME_COST = """
(() => {
  window.__cost = [];
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, attrs) {
    const ctx = getContext.call(this, type, attrs);
    if (ctx && (type === 'webgl2' || type === 'webgl') && !ctx.__costed) {
      ctx.__costed = true; window.__costGl = ctx; window.__draws = 0;
      for (const name of ['drawElements', 'drawArrays']) {
        const f = ctx[name].bind(ctx);
        ctx[name] = (...a) => { window.__draws += 1; return f(...a); };
      }
    }
    return ctx;
  };
  const raf = window.requestAnimationFrame.bind(window);
  window.requestAnimationFrame = (cb) => raf((t) => {
    window.__draws = 0;
    const a = performance.now(); cb(t); const b = performance.now();
    const gl = window.__costGl;
    if (!gl || !window.__draws) return;
    gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array(4));
    window.__cost.push([b - a, performance.now() - b, gl.canvas.width]);
  });
})();
"""


def _gpu_process_seconds() -> float:
    """CPU seconds (user + system) of the chromium GPU processes started by this process (the
    software-WebGL rasterizer): a frame's cost that other jobs' load does not stretch."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            kids.setdefault(int(stat[stat.rfind(")") + 2 :].split()[1]), []).append(int(entry))
    total, todo = 0.0, [os.getpid()]
    while todo:
        pid = todo.pop()
        todo += kids.get(pid, [])
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_text().replace("\0", " ")
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            continue
        if "--type=gpu-process" in cmd:
            fields = stat[stat.rfind(")") + 2 :].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _frame_rows(t: Table, browser: Any, source: str, seconds: float) -> None:
    """Rows of :func:`_frame_table` for one log: the trained map's frame, layer by layer."""
    from app.canvas import AMBIENT
    from app.server import Inspector

    app = returns_placed(Inspector(source, port=free_port()))
    f, canvas, scene = app.features, app.canvas, app.server.scene
    name = _row_name(source)
    try:
        app.worker.call(f.training.run_to_end, timeout=600)
        wait_for(lambda: not f.session.data.explored_pending, timeout=120)
        ticker = scene.add_frame("/bench_ticker", show_axes=False, visible=False)
        page = open_inspector(browser, app.server.get_port(), init_script=_FRAME_COST)
        order = ("grid_minor", "grid", "walls", "robot_path", "explored", "points", "ellipses")
        layers = [
            n
            for n in (*order, "polygons", "path")
            if n in canvas.handles and canvas.handles[n].visible
        ]

        def frames(label: str) -> None:
            page.evaluate("() => { window.__cost = []; }")
            c0, w0, i = _gpu_process_seconds(), time.perf_counter(), 0
            while time.perf_counter() - w0 < seconds:  # each move: ~250 ms of frames
                ticker.position = (1e-3 * (i % 2), 0.0, 0.0)
                i += 1
                time.sleep(0.15)
            time.sleep(0.3)
            cpu = _gpu_process_seconds() - c0
            cost = np.array(page.evaluate("() => window.__cost"), float).reshape(-1, 3)
            if not len(cost):
                t.notes.append(f"{name}, {label}: no frame drawn")
                return
            t.add(
                name,
                label,
                len(cost),
                f"{np.median(cost[:, 1]):.0f} / {np.percentile(cost[:, 1], 90):.0f}",
                1000.0 * cpu / len(cost),
                f"{cost[:, 2].min():.0f}-{cost[:, 2].max():.0f}",
            )

        def only(keep: list[str]) -> None:
            for n in layers:
                app.worker.call(lambda n=n: canvas.show(n, n in keep))
            time.sleep(0.5)

        frames("all (as the inspector draws them)")
        with app.server.atomic():  # viser's defaults, as the inspector had them before
            scene.configure_environment_map(hdri="city")
            scene.configure_default_lights(enabled=True)
            scene.add_light_ambient("/ambient", intensity=0.0)
            canvas.handles["points"].point_shape = "circle"
        time.sleep(1.0)
        frames("all, lit by viser's default lights + environment map, round points")
        with app.server.atomic():
            scene.configure_environment_map(hdri=None)
            scene.configure_default_lights(enabled=False)
            scene.add_light_ambient("/ambient", intensity=AMBIENT)
            canvas.handles["points"].point_shape = "square"
        time.sleep(1.0)
        only([])
        frames("none (labels only)")
        for n in layers:
            only([n])
            frames(f"{n} alone")
        only(layers)
        frames("all again")
        page.close()
    finally:
        app.close()


def _frame_table(quick: bool, data: Path) -> Table:
    """What one frame of the trained map costs the page, layer by layer (issue 16)."""
    t = Table(
        "Inspector in the browser: one frame of the trained map, by layer (software WebGL)",
        [
            "log",
            "layers drawn",
            "frames",
            "raster ms (median / p90)",
            "GPU-process CPU ms per frame",
            "canvas px wide",
        ],
    )
    if not CHROMIUM.exists():
        t.notes.append("skipped: /usr/bin/chromium not found")
        return t
    from playwright.sync_api import sync_playwright

    cases = _room_and_fr079(t, data)
    seconds = 2.0 if quick else 5.0
    with sync_playwright() as p:
        browser = launch(p)
        for source in cases:
            _frame_rows(t, browser, source, seconds)
        browser.close()
    t.notes += [
        "after 100 epochs (default parameters), nothing armed, the explored space drawn; the "
        "page is made to draw frames by moving a hidden empty node every 0.15 s (each move "
        "asks viser for ~250 ms of frames), for "
        f"{seconds:g} s per row. raster ms: per frame that drew, how long a one-pixel "
        "read-back at its end waited for the GPU process (software WebGL) to rasterize it; "
        "GPU-process CPU ms per frame: the CPU time chromium's GPU process spent over the "
        "row, per frame drawn (the rasterizer's threads; another job's load does not stretch "
        "it the way it stretches wall time). canvas px: viser lowers the canvas' pixel ratio "
        "when frames come slowly (1200 px: ratio 1, 900: 0.75), so compare rows at one width.",
        "The 'viser's default lights' row puts back what the inspector drew before this "
        "change (two directional lights with cascades and the 'city' environment map, toon "
        "meshes lit by them, round points) on the same page.",
    ]
    return t


def run(quick: bool, data: Path) -> list[Table]:
    load = os.getloadavg()[0]
    tables = [
        _epoch_table(quick),
        *_browser_tables(quick),
        _slider_table(quick),
        _open_log_table(quick, data),
        _other_tab_table(quick),
        _scrub_table(quick, data),
        _frame_table(quick, data),
    ]
    for t in tables:
        t.notes.append(
            f"load average at start {load:.1f} on {os.cpu_count()} cores (other jobs share them)"
        )
    return tables


if __name__ == "__main__":
    main_for(run)
