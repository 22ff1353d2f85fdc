"""How fast is the sonar simulator, and what do the bundled environments hold?

Question (issue 2): *simulating 3000 readings takes well under a second.* Each row times
:func:`hecmap.simulate.simulate_log` (or :func:`~hecmap.simulate.simulate_scan`) end to end —
pose sampling, the rays x segments cast of every cone (9 sub-rays per beam; walls beyond max
range of a chunk of beams are culled first), noise and the ``SonarLog`` — as the median of
several runs. A second table counts what the bundled logs hold.

Run: ``python -m benchmarks.bench_simulate [--quick]``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks._common import Table, main_for, median_time


def _speed(quick: bool) -> Table:
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log, simulate_scan

    table = Table(
        "Sonar simulation speed (16 transducers, 25 deg cones, 9 sub-rays per cone)",
        ["case", "wall segments", "readings", "valid points", "median s", "readings / s"],
    )
    repeats = 3 if quick else 7
    room, floor = load_plan("room"), load_plan("floor")
    cases = [
        ("room, bundled recipe (spacing 0.1 m)", room, {}),
        ("floor, bundled recipe (spacing 0.2 m)", floor, {"spacing": 0.2}),
        ("floor, spacing 0.1 m", floor, {"spacing": 0.1}),
    ]
    if not quick:
        cases.append(("floor, spacing 0.1 m, 25 sub-rays", floor, {"rays_per_beam": 25}))
    for label, plan, kw in cases:
        log = simulate_log(plan, **kw)
        t = median_time(lambda plan=plan, kw=kw: simulate_log(plan, **kw), repeats=repeats)
        n = len(log)
        table.add(label, len(plan.segments()), n, len(log.points()), t, n / t)
    pose = np.array([5.0, 2.0, 0.0])
    scan = simulate_scan(room, pose)
    t = median_time(lambda: simulate_scan(room, pose), repeats=repeats * 5)
    table.add(
        "room, one simulate_scan (4 ring readings)", len(room.segments()), 64, len(scan), t, 64 / t
    )
    table.notes.append(
        "Issue 2 asks for 3000 readings well under a second: the room row is ~3000 readings."
    )
    return table


def _bundled() -> Table:
    from hecmap.data import bundled
    from hecmap.io import load_log

    table = Table(
        "Bundled environments (static_data/)",
        ["name", "readings", "ring readings", "valid points", "points bbox (m)", "log bytes"],
    )
    for name, path in bundled().items():
        log = load_log(name)
        pts = log.points()
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        bbox = f"[{lo[0]:.2f}, {lo[1]:.2f}, {hi[0]:.2f}, {hi[1]:.2f}]"
        table.add(name, len(log), log.n_scans, len(pts), bbox, path.stat().st_size)
    return table


def run(quick: bool, data: Path) -> list[Table]:
    """The speed table and the bundled-data table (``data`` is unused: no real logs needed)."""
    del data
    return [_speed(quick), _bundled()]


if __name__ == "__main__":
    main_for(run)
