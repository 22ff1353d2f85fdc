"""The inspector's track mode (issue 15, item 5): how fast it plays a run, how well it keeps time,
and how long the rest of the page waits meanwhile.

On a real viser server (scene messages included) with no browser attached, as the epoch table of
``bench_app`` is: a map of the bundled environment (30 epochs), then *Track the log* on the
worker thread, as the button posts it.

- **Throughput** (the floor, speed max): windows per second of the library's tracker alone
  (:func:`hecmap.tracking.track`) and of the inspector playing the same run (matching + drawing,
  at most 30 redraws a second), and the time of one redraw.
- **Responsiveness**: while that run plays, a no-op command is posted every 0.1 s (as a click or
  a slider would post one); how long each waited for the worker.
- **Pacing** (the room, speed x4): how late each window was shown against the log's clock
  (its time / 4 after the start).

Run: ``python -m benchmarks.bench_app_track`` (``--quick``: the floor's first 25 windows).
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._browser import free_port, returns_placed
from benchmarks._common import Table, main_for

#: Epochs of the map tracked against (a short fit: the run, not the map, is measured).
EPOCHS = 30


def _trained(source: str) -> Any:
    from app.server import Inspector

    app = returns_placed(Inspector(source, port=free_port()))
    f = app.features
    app.worker.call(lambda: f.training.reset({"epochs": EPOCHS}))
    app.worker.call(f.training.run_to_end, timeout=600)
    return app


def _timed(obj: Any, name: str, times: list[float], before: Any = None) -> None:
    """Wrap ``obj.name`` (an instance method) to append its wall time (s) to ``times``; with
    ``before(*args)``, append what it returns, taken before the call, instead."""
    fn = getattr(obj, name)

    def wrapped(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        mark = before(*args) if before is not None else None
        out = fn(*args, **kwargs)
        times.append(mark if mark is not None else time.perf_counter() - t0)
        return out

    setattr(obj, name, wrapped)


def _ms(xs: list[float]) -> tuple[float, float, float]:
    a = np.asarray(xs, dtype=np.float64) * 1000
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.max())


def _throughput_rows(quick: bool, t: Table) -> None:
    from hecmap.tracking import iter_track, track

    app = _trained("floor")
    try:
        f = app.features
        s, tr = f.session, f.tracking
        log = s.data.log
        limit = 25 if quick else None
        # The library alone, on the same map (what the inspector hands the tracker).
        target = app.worker.call(tr._map)
        if limit is None:
            alone = track(target, log)
            lib_n, lib_s = len(alone.windows), alone.seconds
        else:
            it = iter_track(target, log)
            t0 = time.perf_counter()
            for _ in range(limit):
                it.step()
            lib_n, lib_s = limit, time.perf_counter() - t0
        draws: list[float] = []
        _timed(tr, "_draw", draws)
        waits: list[float] = []
        stop = threading.Event()

        def poke() -> None:  # a tab's click, every 0.1 s
            while not stop.is_set():
                t0 = time.perf_counter()
                app.worker.call(lambda: None, timeout=60)
                waits.append(time.perf_counter() - t0)
                stop.wait(0.1)

        app.worker.call(lambda: tr.set_speed(float("inf")))
        t0 = time.perf_counter()
        app.worker.call(tr.start)
        poker = threading.Thread(target=poke, daemon=True)
        poker.start()
        while app.worker.call(lambda: tr.state.playing):
            if limit is not None and tr.state.shown >= limit:
                app.worker.call(lambda: tr.set_playing(False))
                break
            time.sleep(0.05)
        seconds = time.perf_counter() - t0
        stop.set()
        poker.join(10)
        shown = tr.state.shown
        t.add(
            "floor: the library's tracker alone",
            lib_n,
            round(lib_s, 2),
            round(lib_n / lib_s, 1),
            "-",
            "-",
        )
        t.add(
            "floor: the inspector playing it at max",
            shown,
            round(seconds, 2),
            round(shown / seconds, 1),
            "{:.1f} / {:.1f} / {:.1f}".format(*_ms(draws)),
            "{:.0f} / {:.0f} / {:.0f}".format(*_ms(waits)),
        )
        t.notes.append(
            f"floor map: {s.n_nodes} nodes ({EPOCHS} epochs); window {tr.state.tracker.window} "
            f"ring readings; {len(waits)} no-op commands posted during the run"
        )
    finally:
        app.close()


def _pacing_row(t: Table) -> None:
    app = _trained("room")
    try:
        tr = app.features.tracking
        late: list[float] = []

        def lateness(window: Any, draw_now: bool = True) -> float | None:
            st = tr.state
            if not np.isfinite(st.speed):
                return None
            due = st.clock_wall + (float(window.time) - st.clock_log) / st.speed
            return time.perf_counter() - due

        _timed(tr, "_show", late, before=lateness)
        app.worker.call(lambda: tr.set_speed(4.0))
        t0 = time.perf_counter()
        app.worker.call(tr.start)
        while app.worker.call(lambda: tr.state.playing):
            time.sleep(0.05)
        seconds = time.perf_counter() - t0
        log = app.features.session.data.log
        span = float(tr.state.last.time - log.time[0])  # to the last window's reference
        t.add(
            f"room at x4: {span:.1f} s of log in {seconds:.1f} s (ideal {span / 4:.1f} s)",
            tr.state.shown,
            round(seconds, 2),
            round(tr.state.shown / seconds, 1),
            "-",
            "late: {:.0f} / {:.0f} / {:.0f}".format(*_ms(late)),
        )
    finally:
        app.close()


def run(quick: bool, data: Path) -> list[Table]:
    load = os.getloadavg()[0]
    t = Table(
        "Inspector track mode: throughput, responsiveness, pacing (real viser server, no browser)",
        ["run", "windows", "seconds", "windows / s", "redraw ms (median / p90 / max)",
         "command wait ms (median / p90 / max)"],
    )  # fmt: skip
    _throughput_rows(quick, t)
    _pacing_row(t)
    t.notes.append(
        "The last column of the x4 row is how late each window was shown against the log's "
        "clock (ms), not a command wait. Issue 15 item 5 sets no number: it asks for real time "
        "or faster, pause, and a page that never waits for the run."
    )
    t.notes.append(
        f"load average at start {load:.1f} on {os.cpu_count()} cores (other jobs share them)"
    )
    return [t]


if __name__ == "__main__":
    main_for(run)
