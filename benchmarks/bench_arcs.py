"""Arc carving (issue 13): sonar returns placed where their echo came from, and what it changes.

Five questions, each against the returns plotted on the beam axis (the log as recorded):

1. **Where the returns land**: distance of each valid return of the bundled room and floor to
   the nearest wall of the floor plan (their ground truth), on the axis and carved
   (:func:`hecmap.arcs.carved_points`), and the seconds carving took.
2. **Found rate**: the floor-plan pairs of ``bench_planning`` (300 per environment, at least
   0.25 m from any wall, that the plan connects for a 0.2 m robot; p = 0.9, radius 0.2 m,
   p_floor 0.5) planned on ``HECKohonen(random_state=0)`` fitted on axis or carved returns, each
   map's explored space from its log as ``hecmap train`` stores it (fans stopped at the grazing
   surfaces of that map), also with uncut fans (the inspector's) and explored=False; the same
   no-path classes as ``bench_planning``. Target: >= 80 % with a path, none leaving the plan.
3. **Localization** (``bench_localize``'s protocol: map of the even ring readings, test windows
   of odd ones, climbs from the truth moved up to 0.5 m / 10°): the map and the scans each on
   the axis or carved (``scan_from_log(..., carve=True)`` carves a window against its own swept
   space); the HEC map with all levels (``hec``) and level 0 alone.
4. **Tracking** (``bench_track``'s drift protocol on intel-lab as emulated sonar, the control
   "even readings" map; and a new simulated run of the bundled room and floor through the map
   of their bundled log, as ``tests/test_tracking.py``): the tracker on a map of axis returns,
   and on a map of carved returns with its windows' returns on the axis or carved
   (``track(..., carve=)``).
5. **Window match**: how a window of a new run meets a map of carved returns, at its true pose
   and moved from it: carved against its own fans (the tracker's default), or tested along its
   whole arc (explained when any point of the arc is), against the axis returns on the axis
   map. A diagnosis, not a feature: the tracker does not score arcs yet.

Run: ``python -m benchmarks.bench_arcs [--quick]``.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import shapely

from benchmarks._common import Table, main_for


def placement(quick: bool) -> Table:
    from hecmap.arcs import carved_points
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan

    t = Table(
        "Where sonar returns land: distance to the floor plan's nearest wall",
        ["env", "returns", "points", "median (m)", "p75 (m)", "p90 (m)", "within 5 cm",
         "seconds"],
    )  # fmt: skip
    for env in ("room", "floor"):
        log = load_log(env)
        walls = load_plan(env).free.boundary
        t0 = time.perf_counter()
        carved = carved_points(log)
        seconds = time.perf_counter() - t0
        for label, pts, s in (("axis", log.points(), ""), ("carved", carved, round(seconds, 2))):
            d = shapely.distance(walls, shapely.points(pts))
            t.add(
                env,
                label,
                len(pts),
                round(float(np.median(d)), 3),
                round(float(np.percentile(d, 75)), 3),
                round(float(np.percentile(d, 90)), 3),
                f"{100 * np.mean(d <= 0.05):.0f} %",
                s,
            )
    t.notes.append(
        "carved: hecmap.arcs.carved_points(log) with its defaults (13 bearings across the 25° "
        "cone, 2 cm tolerance, the log's uncut swept fans as the seen space); seconds include "
        "that swept-area union. Walls: every edge of the plan's free space (outline and "
        "obstacles)."
    )
    return t


def found_rate(quick: bool) -> Table:
    from benchmarks.bench_planning import WHY, _ground_truth_rows

    t = Table(
        "Floor-plan pairs with a path, maps of axis or carved returns (p = 0.9, radius 0.2 m, "
        "p_floor 0.5)",
        ["env", "returns", "explored", "pairs", "found", "pairs with a path",
         "leave the plan's free space (+5 cm)", *(f"no path: {k}" for k in WHY)],
    )  # fmt: skip
    floor_rows: list[list[Any]] = []
    for env in ("room", "floor"):
        for carve in (True,) if quick else (False, True):
            rows, notes = _ground_truth_rows(env, 300, carve, floor_rows, full=not quick)
            label = "carved" if carve else "axis"
            for row in rows:
                t.add(row[0], label, *row[1:])
            t.notes += [f"{label}: {n}" for n in notes if "diagnostic" not in n]
    for row in floor_rows:
        if row[1] != 0.5:
            t.notes.append(
                f"p_floor {row[1]} ({row[0]}): {row[3]} of {row[2]} with a path, "
                f"{row[6]} leaving the plan"
            )
    t.notes += doorway_notes()
    t.notes.append(
        "explored 'stopped fans': attach(model, log), what `hecmap train` stores; 'uncut fans': "
        "swept_area(log), what the inspector computes on opening a log; 'no': explored=False. "
        "The p_floor notes follow the rows' order (environment, then axis before carved), "
        "stopped fans."
    )
    if quick:
        t.notes.append(
            "--quick: carved maps and their stored explored space only, no relaxation floors "
            "(the full run has the rest; bench_planning --quick has the axis rows)"
        )
    return t


#: Room B's door on the bundled floor (the passage the axis map's nodes close): its centre.
DOOR = (10.0, 6.5)


def doorway_notes() -> list[str]:
    """The nodes within 0.9 m of room B's door on the floor's axis and carved maps: where they
    sit (in the plan's free space or in a wall, and how far from the walls) and their shapes."""
    from benchmarks.bench_planning import _explored_map
    from hecmap.io.floorplan import load_plan

    free = load_plan("floor").free
    notes = []
    for carve in (False, True):
        n = _explored_map("floor", carve).nodes_
        near = np.flatnonzero(np.hypot(*(n.means - np.asarray(DOOR)).T) < 0.9)
        pts = shapely.points(n.means[near])
        inside = shapely.contains(free, pts)
        wall = shapely.distance(free.boundary, pts)
        parts = [
            f"node {i} at ({n.means[i, 0]:.2f}, {n.means[i, 1]:.2f}), σ {n.sigmas[i, 0]:.3f} x "
            f"{n.sigmas[i, 1]:.3f} m, {int(n.counts[i])} points, "
            f"{'in the free space' if f else 'in a wall'} {w:.2f} m from the walls"
            for i, f, w in zip(near, inside, wall, strict=True)
        ]
        label = "carved" if carve else "axis"
        notes.append(
            f"{label}: floor nodes within 0.9 m of room B's door {DOOR}: " + "; ".join(parts)
        )
    return notes


def localization(quick: bool, data: Path) -> Table:
    from benchmarks.bench_localize import build_case, offsets, run_localizer, test_scans
    from hecmap.io import load_log

    count = 12 if quick else 40
    t = Table(
        f"Localization with axis and carved returns ({count} scans per log, offsets up to "
        "0.5 m / 10°)",
        ["log", "map returns", "scan returns", "localizer", "scans", "ok (0.25 m, 5°)",
         "ok (0.10 m, 2°)", "median err (m)", "median err (°)", "median ms/climb",
         "scan carving ms"],
    )  # fmt: skip
    logs: list[tuple[str, Any]] = [("room", "room"), ("floor", "floor")]
    intel = data / "intel-lab" / "intel-corrected.log"
    if not quick and intel.is_file():
        logs.append(("intel-lab (emulated sonar)", intel))
    for name, src in logs:
        log = load_log(src)
        for map_carve, scan_carve in ((False, False), (True, False), (True, True)):
            case = build_case(log, name, carve=map_carve)
            t0 = time.perf_counter()
            scans = test_scans(case, case.default_window, count, carve=scan_carve)
            per_scan = 1e3 * (time.perf_counter() - t0) / max(1, len(scans))
            offs = offsets(len(scans), 0.5, 10.0, seed=1)
            for loc in ("hec", "hec-L0"):
                o = run_localizer(case.scorers[loc], scans, offs)
                t.add(
                    name,
                    "carved" if map_carve else "axis",
                    "carved" if scan_carve else "axis",
                    loc,
                    o.n,
                    f"{100 * o.ok_loose:.0f}%",
                    f"{100 * o.ok_tight:.0f}%",
                    round(o.med_xy, 3),
                    round(o.med_deg, 2),
                    round(o.med_ms, 1),
                    round(per_scan, 1),
                )
        t.add(*two_climbs(case, count))
    t.notes.append(
        "bench_localize's split, windows and offsets (seed 1); 'scan carving ms': building one "
        "test scan (scan_from_log) including the carving of its window, per scan. 'two climbs': "
        "hecmap.arcs.localize_window, the window carved against its own fans and climbed, then "
        "carved against the map's explored space (its log's fans stopped at the map, as `hecmap "
        "train` stores) at the pose found and climbed again; its ms are both climbs and both "
        "carvings."
    )
    if quick:
        t.notes.append("--quick: intel-lab left out (the full run has it)")
    return t


def two_climbs(case: Any, count: int) -> list[Any]:
    """The row of :func:`hecmap.arcs.localize_window` on ``case``'s test windows (the windows
    and offsets of ``test_scans`` / ``offsets``), its map of carved returns."""
    from benchmarks.bench_localize import TOL_LOOSE, TOL_TIGHT, errors, offsets, test_windows
    from hecmap.arcs import localize_window
    from hecmap.explored import swept_area

    seen = swept_area(case.map_log, surfaces=case.maps["hec"])
    windows = [win for _, win in test_windows(case, case.default_window, count, carve=False)]
    offs = offsets(len(windows), 0.5, 10.0, seed=1)
    e, ms = [], []
    for win, off in zip(windows, offs, strict=True):
        t0 = time.perf_counter()
        r = localize_window(case.scorers["hec"], win, win.pose[0] + off, seen=seen)
        ms.append(1e3 * (time.perf_counter() - t0))
        e.append(errors(r.pose, win.pose[0]))
    a = np.array(e).reshape(-1, 2)
    loose = np.mean((a[:, 0] <= TOL_LOOSE[0]) & (a[:, 1] <= TOL_LOOSE[1]))
    tight = np.mean((a[:, 0] <= TOL_TIGHT[0]) & (a[:, 1] <= TOL_TIGHT[1]))
    return [case.name, "carved", "carved, two climbs", "hec", len(windows),
            f"{100 * loose:.0f}%", f"{100 * tight:.0f}%", round(float(np.median(a[:, 0])), 3),
            round(float(np.median(a[:, 1])), 2), round(float(np.median(ms)), 1), ""]  # fmt: skip


def _tracking_runs(quick: bool, data: Path) -> tuple[list[tuple[str, Any, Any, Any]], list[str]]:
    """(name, log the maps are fitted on, drifting run, its true poses) per case, and notes."""
    from benchmarks.bench_localize import _sonar
    from benchmarks.bench_track import drifted, split_in_time, with_poses
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log
    from hecmap.tracking import default_window, window_bounds

    def head(log: Any, windows: int | None) -> Any:
        if windows is None:
            return log
        b = window_bounds(log, default_window(log))
        return log.subset(np.arange(len(log)) < int(b[min(windows, b.size - 1)]))

    cases, notes = [], []
    logs = [("intel-lab", data / "intel-lab" / "intel-corrected.log")]
    if not quick:
        logs.append(("fr079", data / "fr079" / "freiburg-079-corrected.log"))
    for name, path in logs:
        if not path.is_file():
            notes.append(f"{path} not found, {name} skipped")
            continue
        log = _sonar(load_log(path))
        ids = np.unique(log.scan)
        even = np.searchsorted(ids, log.scan) % 2 == 0
        t_mid = float(split_in_time(log)[1].time.min())
        first, second = log.subset(even), log.subset(~even & (log.time >= t_mid))
        second = head(second, 20 if quick else None)
        cases.append((f"{name} (emulated sonar)", first, second, 0))
    for name in ("room", "floor"):
        sim = head(simulate_log(load_plan(name), seed=3), 40 if quick and name == "floor" else None)
        cases.append((f"{name}, new run (seed 3)", load_log(name), sim, 3))
    # each run with drifting odometry (bench_track's seed 0 on the real logs, 3 on the simulated)
    return [(n, m, with_poses(r, drifted(r.pose, k)), r.pose.copy()) for n, m, r, k in cases], notes


def tracking(quick: bool, data: Path) -> Table:
    from benchmarks.bench_track import ate
    from hecmap.arcs import carved_points
    from hecmap.explored import attach
    from hecmap.model import HECKohonen
    from hecmap.tracking import track

    t = Table(
        "Tracking through maps of axis and carved returns, windows on the axis or carved",
        ["log", "map returns", "window returns", "windows", "ATE (m)", "ATE (°)", "matched",
         "windows/s", "CPU ms/window"],
    )  # fmt: skip
    cases, t.notes = _tracking_runs(quick, data)
    for name, mapped, run, truth in cases:
        for carved_map in (False, True):
            pts = carved_points(mapped) if carved_map else mapped.points()
            model = attach(HECKohonen(random_state=0).fit(pts), mapped)  # as `hecmap train`
            ways = ("axis", "carved", "carved, two climbs") if carved_map else ("axis",)
            for way in ways:
                r = track(model, run, start=truth[0], carve=way != "axis", recarve="two" in way)
                xy, deg = ate(r, truth)
                t.add(
                    name,
                    "carved" if carved_map else "axis",
                    way,
                    len(r.windows),
                    round(xy, 3),
                    round(deg, 2),
                    f"{100 * r.matched_share:.0f}%",
                    round(r.windows_per_second, 1),
                    round(1e3 * r.cpu_seconds / max(len(r.windows), 1), 1),
                )
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    t.notes.append(
        "intel-lab, fr079: bench_track's 'even readings' control (map of the even ring "
        "readings of the whole log, the odd readings of the second half tracked from the true "
        "first pose with drifting odometry, seed 0). room / floor: the map of the bundled log, "
        "a new simulated run of the same plan (simulate_log seed 3) tracked with drifting "
        "odometry (seed 3), as tests/test_tracking.py. track() with its defaults but carve= as "
        "the 'window returns' column says: on the beam axis, or carved on their arcs against "
        "the window's own fans (what track() does by default on a map that records carved "
        "returns, as `hecmap train --carve` maps do); 'two climbs': recarve=True, carved again "
        "against the map's explored space (the swept area of the log it was fitted on) plus "
        "the window's fans at the climbed pose and climbed again. windows/s is wall time "
        "(inflates with load), CPU ms/window the "
        f"tracker's process time per window. Load average {load:.1f}."
    )
    if quick:
        t.notes.append("--quick: intel-lab's first 20 windows, the floor's first 40, no fr079")
    return t


#: Pose offsets (robot frame: x, y m, heading rad) at which window_match scores a window.
OFFSETS = ((0.0, 0.0, 0.0), (0.15, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, 0.3, 0.0),
           (0.0, 0.0, math.radians(5.0)), (0.0, 0.0, math.radians(10.0)))  # fmt: skip


def _window_shares(scorer: Any, axis_scorer: Any, window: Any, arc_samples: int) -> np.ndarray:
    """Explained share of one window at each of :data:`OFFSETS` from its true middle pose: its
    returns carved against its own fans on ``scorer``'s carved map, any of ``arc_samples``
    points across each return's arc on that map, its axis returns on ``axis_scorer``."""
    import dataclasses

    from hecmap import se2
    from hecmap.arcs import carved_points
    from hecmap.log import reading_points

    ref = window.pose[len(window) // 2].astype(np.float64)
    rel = se2.between(ref, window.pose)
    own = carved_points(dataclasses.replace(window, pose=rel))  # in the middle reading's frame
    turn = np.linspace(-window.beam_width / 2, window.beam_width / 2, arc_samples)
    out = np.zeros((3, len(OFFSETS)))
    for j, offset in enumerate(OFFSETS):
        at = se2.compose(ref, np.array(offset))
        placed = se2.compose(at, rel)
        arcs = np.stack(
            [reading_points(placed, window.range, window.bearing + d, window.offset) for d in turn],
            axis=1,
        )
        hit = scorer.explained(arcs.reshape(-1, 2)).reshape(-1, arc_samples).any(axis=1)
        axis = reading_points(placed, window.range, window.bearing, window.offset)
        out[0, j] = np.mean(scorer.explained(se2.robot_to_world(own, at)))
        out[1, j] = np.mean(hit)
        out[2, j] = np.mean(axis_scorer.explained(axis))
    return out


def window_match(quick: bool, data: Path, arc_samples: int = 7) -> Table:
    """How a window of a new run meets the map at the truth and near it: the tracker's carving
    of the window against its own fans on a carved map, an arc test on the same map (a return
    is explained when any point of its arc is), the axis returns on the axis map."""
    from benchmarks.bench_localize import _sonar
    from benchmarks.bench_track import default_map, split_in_time
    from hecmap.io import load_log
    from hecmap.localize import make_scorer
    from hecmap.model import HECKohonen
    from hecmap.simulate import changed_world
    from hecmap.tracking import default_window, window_ranges

    t = Table(
        "A window's returns against a map of carved returns: own-fan carving or the whole arc "
        "(median explained share of the windows, at the true pose and moved from it)",
        ["run", "map", "window returns", "windows", "at the truth", "x +0.15 m", "x +0.3 m",
         "y +0.3 m", "+5°", "+10°"],
    )  # fmt: skip
    world = changed_world(seed=1)
    cases = [("changed floor, new run (seed 1)", world.log, world.new_log)]
    logs = [("intel-lab", data / "intel-lab" / "intel-corrected.log")]
    if not quick:
        logs.append(("fr079", data / "fr079" / "freiburg-079-corrected.log"))
    for name, path in logs:
        if not path.is_file():
            t.notes.append(f"{path} not found, {name} skipped")
            continue
        first, second = split_in_time(_sonar(load_log(path)))
        cases.append((f"{name} (emulated sonar), second half", first, second))
    for name, mapped, run in cases:
        carved = make_scorer(default_map(mapped))
        axis = make_scorer(HECKohonen(random_state=0).fit(mapped.points()))
        valid = run.valid()
        shares = []
        for lo, _, hi in window_ranges(run, default_window(run))[:: 4 if quick else 1]:
            keep = np.zeros(len(run), dtype=bool)
            keep[lo:hi] = valid[lo:hi]
            if keep.sum() >= 8:
                shares.append(_window_shares(carved, axis, run.subset(keep), arc_samples))
        med = np.median(np.array(shares), axis=0)
        ways = (("carved", "carved against its own fans (the tracker's default)"),
                ("carved", f"any of {arc_samples} points across the arc"),
                ("axis", "on the beam axis"))  # fmt: skip
        for (map_kind, way), row in zip(ways, med, strict=True):
            t.add(name, map_kind, way, len(shares), *(f"{100 * v:.0f}%" for v in row))
    t.notes.append(
        "Maps: 'carved' is bench_track.default_map (what `hecmap train` makes: fitted on the "
        "returns carved on their arcs against the whole log's fans), 'axis' the same fit on the "
        "beam axes; of the bundled floor (the changed-world table's original map) and of each "
        "real log's first half in time. A return counts as explained inside some node's "
        "calibrated 0.9 contour (the localizer's test). 'x', 'y', heading: the window placed "
        "that far from its true middle pose (robot frame). A good matcher explains much at the "
        "truth and loses it fast away from it."
    )
    if quick:
        t.notes.append("--quick: every 4th window, no fr079")
    return t


def run(quick: bool, data: Path) -> list[Table]:
    return [
        placement(quick),
        found_rate(quick),
        localization(quick, data),
        tracking(quick, data),
        window_match(quick, data),
    ]


if __name__ == "__main__":
    main_for(run)
