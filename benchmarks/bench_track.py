"""Follow a robot through its map (issue 15): drift correction, a changed world, real drift.

**Drift correction** (intel-lab and fr079, laser logs turned into 16-transducer sonar by
:func:`hecmap.sonar.emulate_sonar`; their poses are SLAM-corrected, the best truth there is).
The log is split in time: the map is built from the first half (``HECKohonen().fit`` with
defaults; a 5 cm ``CertaintyGrid``; the raw points as a ``PointMap``); the second half is
tracked from its true first pose with its odometry replaced by a seeded drifting one
(:func:`drifted`): every increment between consecutive readings is scaled by 1.05 in
translation (5 % of distance), turned by 2° per metre driven, plus Gaussian noise of 1 % of the
distance in translation and 0.5° per metre (and 1 % of the turn) in heading. The same tracker
(:func:`hecmap.tracking.track`, defaults: odometry calibration, plausibility gate,
re-localization and the known-space rule) runs on the three maps, and on the HEC map once more
with ``learn=True`` (mapping while tracking); without --quick also three HEC ablations (without
the known-space rule, without calibration, without all of calibration, gate and
re-localization). ATE is the RMSE of the
position and heading errors of the window poses against the true poses of the windows' reference
readings, with no alignment (the run starts in the map's frame; ``evo_ape`` without ``-a``);
"windows/s" is windows tracked per second of wall time (the machine is shared: an upper bound
of the cost), "x real time" the log's seconds per wall second.

**Changed world** (:func:`hecmap.simulate.changed_world`: the bundled floor edited in memory,
``static_data`` untouched: the table of room A removed, a 0.6 m box added in room D, and a new
run of the edited floor simulated): the run's odometry is drifted as above and it is tracked
through the map of the original floor log, then again with ``update=True``. Reported: distance of
the nearest "added" change to the box, of the nearest "removed" change to the table, the other
changes (those within 1 m of an edit are consequences of it, e.g. the wall behind the removed
table now seen; the rest are false), the share of the box's returns (the new run's points within
0.1 m of it, at the true poses) that the updated map explains (inside a node's 0.9 contour, the
finest level, as localization), and how far the nodes modelling unchanged walls moved (level-0
nodes farther than 1.5 m from both edits, each against its nearest updated node).

**Leaving the map** (not with --quick): the bundled floor mapped from the readings taken west of
x = 10 m, a new simulated run of the whole floor (drifting odometry as above) tracked through it,
with the tracker's defaults, with ``learn=True`` and without the known-space rule.

**Real drift** (the Crazyflie bag, 4 ToF beams; its poses are its own drifting odometry): the map
of its first half in time, the second half tracked with its own odometry from its first pose.
Only odometry exists, so "ATE vs log" measures how far the tracker pulls the run from its own
odometry onto the first half's map, not an error against truth; the share of windows matched is
the figure that matters.

**Option combinations** (not with --quick, :func:`combos_table`): the default map's tracker with
its defaults, ``bias_state`` + ``void``, those + ``free_space``, and ``free_space`` alone, over
six seeds (:data:`COMBO_SEEDS`) on both logs (drifting and true odometry, and the even-readings
control) and the changed world; per row the median, mean and worst over the seeds, since one
window decides a seed's ATE. **What free space costs** (:func:`freespace_cost_table`): the
raster's build per map and the climb's evaluation with and without it.

Run: ``python -m benchmarks.bench_track [--quick] [--json OUT]``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import ROOT, Table, main_for
from hecmap import se2

#: The picture of the changed-floor run (odometry, tracked, truth, changes) for the README.
SVG = ROOT / "docs" / "track.svg"

#: The drift of the benchmark (and of the tracking test): scale, heading bias, noises.
SCALE = 0.05
HEADING_PER_M = math.radians(2.0)
NOISE_XY = 0.01
NOISE_HEADING_PER_M = math.radians(0.5)
NOISE_TURN = 0.01


def drifted(
    poses: np.ndarray,
    seed: int = 0,
    *,
    scale: float = SCALE,
    heading_per_m: float = HEADING_PER_M,
    noise_xy: float = NOISE_XY,
    noise_heading_per_m: float = NOISE_HEADING_PER_M,
    noise_turn: float = NOISE_TURN,
) -> np.ndarray:
    """Drifting odometry ``(N, 3)`` of true ``poses (N, 3)``: each increment between consecutive
    poses (in the robot frame) scaled by ``1 + scale``, turned by ``heading_per_m`` per metre,
    plus seeded Gaussian noise (``noise_xy`` x distance; ``noise_heading_per_m`` x distance +
    ``noise_turn`` x |turn|), then integrated from the first pose. Equal consecutive poses (the
    readings of one ring) stay equal."""
    p = np.asarray(poses, dtype=np.float64)
    rng = np.random.default_rng(seed)
    inc = se2.between(p[:-1], p[1:])
    d = np.hypot(inc[:, 0], inc[:, 1])
    n = inc.shape[0]
    xy = inc[:, :2] * (1.0 + scale) + rng.standard_normal((n, 2)) * (noise_xy * d)[:, None]
    turn = (
        inc[:, 2]
        + heading_per_m * d
        + rng.standard_normal(n) * (noise_heading_per_m * d + noise_turn * np.abs(inc[:, 2]))
    )
    # Integrate: heading first (a cumulative sum), then each step turned by the heading before it.
    theta = p[0, 2] + np.concatenate(([0.0], np.cumsum(turn)))
    steps = se2.apply(np.column_stack((np.zeros(n), np.zeros(n), theta[:-1])), xy)
    out = np.empty_like(p)
    out[:, :2] = p[0, :2] + np.vstack((np.zeros((1, 2)), np.cumsum(steps, axis=0)))
    out[:, 2] = se2.wrap(theta)
    return out


def with_poses(log: Any, poses: np.ndarray) -> Any:
    import dataclasses

    return dataclasses.replace(log, pose=np.asarray(poses, dtype=np.float64))


def ate(track: Any, truth: np.ndarray) -> tuple[float, float]:
    """RMSE of position (m) and heading (deg) of the window poses against ``truth (N, 3)``,
    the log's true poses (indexed by reading) at the windows' reference readings."""
    ref = np.array([w.ref for w in track.windows], dtype=np.intp)
    return pose_rmse(track.poses, truth[ref])


def pose_rmse(poses: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    if poses.shape[0] == 0:
        return math.nan, math.nan
    e = np.hypot(*(poses[:, :2] - truth[:, :2]).T)
    h = np.degrees(se2.angle_diff(poses[:, 2], truth[:, 2]))
    return float(np.sqrt(np.mean(e**2))), float(np.sqrt(np.mean(h**2)))


def split_in_time(log: Any) -> tuple[Any, Any]:
    """The readings of the first and the second half of ``log``'s time span (whole scans)."""
    t_mid = 0.5 * (float(log.time.min()) + float(log.time.max()))
    first_scan_time = np.zeros(len(log))
    ids, start = np.unique(log.scan, return_index=True)
    first_scan_time = log.time[start][np.searchsorted(ids, log.scan)]
    early = first_scan_time < t_mid
    return log.subset(early), log.subset(~early)


# --- (a) drift correction ------------------------------------------------------------------


def window_coverage(scorer: Any, log: Any, window: int) -> np.ndarray:
    """Per window (``window_ranges(log, window)``), the share of its returns the map explains at
    the TRUE poses (NaN for windows of fewer than 8 returns): where the map covers the run at
    all (no tracker can match what the map never saw)."""
    from hecmap.tracking import window_ranges

    index = np.arange(len(log))
    shares = []
    for lo, _, hi in window_ranges(log, window):
        pts = log.points((index >= lo) & (index < hi))
        shares.append(float(np.mean(scorer.explained(pts))) if pts.shape[0] >= 8 else math.nan)
    return np.array(shares, dtype=np.float64)


def coverage(scorer: Any, log: Any, window: int) -> float:
    """Median share of a window's returns the map explains at the TRUE poses."""
    shares = window_coverage(scorer, log, window)
    return float(np.nanmedian(shares)) if np.isfinite(shares).any() else math.nan


#: A window is "covered" when the HEC map explains at least this share of its returns at the
#: true poses (the extra "ATE where covered" column; the target's figure is the plain ATE).
COVERED = 0.5


def default_map(log: Any, seed: int = 0) -> Any:
    """The map `hecmap train` makes of ``log``: fitted on its returns carved on their arcs when
    its beams are wide (hecmap.arcs.training_points), recording that, carrying its explored
    space."""
    from hecmap.arcs import record_returns, training_points
    from hecmap.explored import attach
    from hecmap.model import HECKohonen

    pts, carved = training_points(log)
    model = record_returns(HECKohonen(random_state=seed).fit(pts), carved)
    attach(model, log)
    return model


def build_maps(first: Any, seed: int) -> tuple[dict[str, Any], dict[str, float]]:
    """The four maps of ``first`` (the readings mapped) and their build times: the HEC map of
    the returns on their beam axes (``HECKohonen(random_state=seed).fit``, as ``hecmap train
    --no-carve``), the default map (the same fit on the returns carved on their arcs, carrying its
    explored space, as ``hecmap train``), a 5 cm certainty grid, the raw points."""
    from hecmap.arcs import carves_by_default
    from hecmap.grid import CertaintyGrid
    from hecmap.localize import PointMap
    from hecmap.model import HECKohonen

    pts = first.points()
    maps: dict[str, Any] = {}
    t0 = time.perf_counter()
    maps["hec"] = HECKohonen(random_state=seed).fit(pts)
    build = {"hec": time.perf_counter() - t0}
    # the default map (`hecmap train`): an emulated sonar log's returns placed on their arcs;
    # the tracker then carves its windows too (issue 13's arcs)
    t0 = time.perf_counter()
    assert carves_by_default(first), "an emulated sonar log is carved by default"
    maps["carved"] = default_map(first, seed)
    build["carved"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    maps["grid"] = CertaintyGrid.from_log(first, resolution=0.05)
    build["grid"] = time.perf_counter() - t0
    maps["points"] = PointMap(pts)
    build["points"] = 0.0
    return maps, build


def drift_rows(
    name: str,
    log: Any,
    seed: int,
    max_windows: int | None,
    protocol: str = "first half",
    ablations: bool = False,
) -> list[list[Any]]:
    """The rows of one log: odometry and the three maps, under ``protocol``: ``"first half"``
    (the issue's: map of the first half in time, track the second) or ``"even readings"`` (the
    control: map of the even-numbered ring readings of the whole log, as bench_localize, track
    the odd readings of the second half; every place is mapped)."""
    from hecmap.localize import make_scorer
    from hecmap.tracking import default_window, track, window_bounds

    first, second = _halves(log, protocol)
    if max_windows is not None:
        b = window_bounds(second, default_window(second))
        stop = int(b[min(max_windows, b.size - 1)])
        second = second.subset(np.arange(len(second)) < stop)
    truth = second.pose.copy()
    run = with_poses(second, drifted(truth, seed))
    maps, build = build_maps(first, seed)
    rows: list[list[Any]] = []
    span = float(second.time.max() - second.time.min()) if len(second) else math.nan
    label = {
        "hec": "HEC tracking, axis map (--no-carve)",
        "carved": "HEC tracking, default map (carved)",
        "grid": "same tracker, grid",
        "points": "same, point map",
    }
    runs: list[tuple[str, Any, dict[str, Any]]] = [(k, m, {}) for k, m in maps.items()]
    runs[1:1] = [("hec", maps["hec"], {"learn": True})]
    runs[3:3] = [("carved", maps["carved"], {"recarve": True})]
    if ablations:
        runs[2:2] = [
            ("hec", maps["hec"], {"fuse": False}),
            ("hec", maps["hec"], {"known": None}),
            ("hec", maps["hec"], {"calibrate": False}),
            ("hec", maps["hec"], {"calibrate": False, "gate": None, "relocalize": None}),
        ]
        runs[7:7] = [
            ("carved", maps["carved"], {"fuse": False}),
            ("carved", maps["carved"], {"distinct": True}),
            ("carved", maps["carved"], {"probation": True}),
            ("carved", maps["carved"], {"bias_state": True}),
            ("carved", maps["carved"], {"void": True}),
        ]
    ablation = {
        "hec learn": "HEC tracking + learning, axis map",
        "hec fuse": "HEC, no Kalman update (fuse=False: last session's tracker)",
        "hec known": "HEC, no known-space rule",
        "hec calibrate": "HEC, no calibration",
        "hec calibrate gate relocalize": "HEC, none of the three (before them)",
        "carved fuse": "HEC tracking, default map, no Kalman update (fuse=False)",
        "carved distinct": "HEC tracking, default map, match covariance (distinct=True)",
        "carved probation": "HEC tracking, default map, updates between modes on probation",
        "carved bias_state": "HEC, default map, bias in the filter state (bias_state=True)",
        "carved void": "HEC tracking, default map, no climb from a void prediction (void=True)",
        "carved recarve": "HEC tracking, default map, two climbs (recarve=True)",
    }
    covered: np.ndarray | None = None
    for kind, m, opts in runs:
        r = track(m, run, start=truth[0], **opts)
        xy, deg = ate(r, truth)
        ref = np.array([w.ref for w in r.windows], dtype=np.intp)
        if covered is None:
            shares = window_coverage(make_scorer(maps["hec"]), second, r.window)
            covered = shares >= COVERED
            odo_xy, odo_deg = pose_rmse(r.odometry, truth[ref])
            odo_cov = pose_rmse(r.odometry[covered], truth[ref][covered])[0]
            cover = float(np.nanmedian(shares))
            rows.append([name, protocol, "odometry (drifting)", len(r.windows), r.window,
                         f"{100 * cover:.0f}%", round(odo_xy, 3), round(odo_deg, 2),
                         f"{round(odo_cov, 3)} ({int(covered.sum())})", "", "", "", "",
                         ""])  # fmt: skip
        xy_cov = pose_rmse(r.poses[covered], truth[ref][covered])[0]
        what = ablation[" ".join((kind, *opts))] if opts else label[kind]
        rows.append(
            [
                name,
                protocol,
                what,
                len(r.windows),
                r.window,
                "",
                round(xy, 3),
                round(deg, 2),
                f"{round(xy_cov, 3)} ({int(covered.sum())})",
                f"{100 * r.matched_share:.0f}%",
                round(r.windows_per_second, 1),
                round(len(r.windows) / r.cpu_seconds, 1) if r.cpu_seconds > 0 else "",
                round(span / r.seconds, 1) if r.seconds > 0 else "",
                round(build[kind], 2),
            ]
        )
    return rows


def drift_table(data: Path, quick: bool, seed: int = 0) -> Table:
    from benchmarks.bench_localize import _sonar
    from hecmap.io import load_log

    t = Table(
        "Drift correction: map of the first half, track the second half from its true first pose "
        "with drifting odometry (5 %, 2°/m, noise)",
        ["log", "map of", "poses", "windows", "window", "map covers", "ATE (m)", "ATE (°)",
         "ATE where covered (m, windows)", "matched", "windows/s", "windows/CPU s",
         "x real time", "map build s"],
    )  # fmt: skip
    logs = [
        ("intel-lab (emulated sonar)", data / "intel-lab" / "intel-corrected.log"),
        ("fr079 (emulated sonar)", data / "fr079" / "freiburg-079-corrected.log"),
    ]
    for name, path in logs:
        if not path.is_file():
            t.notes.append(f"{name}: {path} not found, skipped")
            continue
        if quick and "fr079" in name:
            t.notes.append("--quick: fr079 left out (the full run has it)")
            continue
        log = _sonar(load_log(path))
        for protocol in ("first half",) if quick else ("first half", "even readings"):
            rows = drift_rows(name, log, seed, 20 if quick else None, protocol, not quick)
            for row in rows:
                t.add(*row)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    t.notes.append(
        "Targets: HEC ATE < 0.15 m on both logs, no worse than either baseline, >= 10 windows/s. "
        f"Load average {load:.1f} on {os.cpu_count()} cores during the run (shared machine: "
        "windows/s are lower bounds of the speed)."
    )
    t.notes.append(
        "'map of': 'first half' is the issue's protocol (map of the first half in time); "
        "'even readings' is a control (map of the even ring readings of the whole log, as "
        "bench_localize; the odd readings of the second half tracked), where every place the "
        "run visits is mapped. 'map covers': the median share of a window's returns the HEC "
        "map explains at the TRUE poses."
    )
    t.notes.append(
        f"'ATE where covered': an extra figure, not the target's: the position RMSE over the "
        f"windows (their count in brackets) of which the HEC map explains at least "
        f"{COVERED:.0%} of the returns at the true poses, the only places a map-matcher can "
        "correct anything; the same windows for every row of a log and protocol."
    )
    t.notes.append(
        "HEC tracking runs with the tracker's defaults (odometry calibration, the Kalman "
        "update and its gate, re-localization, the known-space rule: no far correction or "
        "re-localization where the map is silent); '+ learning' is learn=True (mapping while "
        "tracking: the returns the map does not explain, in windows where it is silent, join a "
        "point map "
        "scored beside it, hecmap/mapping.py). The grid and point-map rows use the same "
        "defaults."
    )
    t.notes.append(
        "'default map': the fit `hecmap train` makes of an emulated sonar log, on its returns "
        "carved on their arcs (hecmap.arcs.training_points), carrying its explored space; the "
        "tracker carves each window against its own fans. 'axis map': the same fit on the "
        "returns on their beam axes (`hecmap train --no-carve`; the default before); the "
        "ablation rows without 'default map' use it. "
        "'two climbs' (recarve=True): then carves it again against the map's explored space "
        "plus its fans at the climbed pose and climbs again, kept when at least as confident."
    )
    if not quick:
        t.notes.append(
            "Ablations: 'no Kalman update' is fuse=False (each match taken outright, the "
            "tracker of the last session); 'no known-space rule' is known=None; 'no "
            "calibration' is calibrate=False (gate, re-localization and known-space rule kept); "
            "'none of the three' is calibrate=False, gate=None, relocalize=None (the known-space "
            "rule acts only through the gate and the re-localization). 'match covariance' is "
            "distinct=True (each match weighed by what its scan constrains, "
            "hecmap.tracking.match_covariance, floored at the match error); 'updates between "
            "modes on probation' is probation=True (a match whose Kalman update explains clearly "
            "less of the window than the match keeps the prediction, the match on probation); "
            "'bias in the filter state' is bias_state=True (the odometry's scale and heading "
            "bias carried in the Kalman state beside the pose, corrected by every fused match "
            "instead of the calibrator's segments of trusted matches); "
            "'no climb from a void prediction' is void=True (a window with fewer than 8 of its "
            "returns in known space at the prediction is not climbed: it keeps the prediction)."
        )
    if quick:
        t.notes.append(
            "--quick: the first 20 windows of the second half only, no 'even readings' control"
        )
    return t


# --- (a2) drift seeds, and the true odometry ----------------------------------------------------

#: The seeds of the sweep (each seeds both the HEC fits and the drift, as the first table).
SEEDS = (0, 1, 2)

#: A window is "lost" (the diagnosis of the true-odometry runs) when this far (m) from the truth.
LOST = 0.5

#: The trackers of the sweep: (label, map kind, tracker options).
SWEEP: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("HEC tracking, axis map (--no-carve)", "hec", {}),
    ("HEC tracking, default map (carved)", "carved", {}),
    ("same tracker, grid", "grid", {}),
    ("same, point map", "points", {}),
    ("HEC, fuse=False (last session's)", "hec", {"fuse": False}),
    ("HEC, default map, fuse=False", "carved", {"fuse": False}),
    ("HEC, default map, distinct=True (match covariance)", "carved", {"distinct": True}),
    ("HEC, default map, probation=True", "carved", {"probation": True}),
    (
        "HEC, default map, bias_state=True (bias in the filter state)",
        "carved",
        {"bias_state": True},
    ),
    ("HEC, default map, void=True (no climb from a void prediction)", "carved", {"void": True}),
    (
        "HEC, default map, bias_state=True and void=True",
        "carved",
        {"bias_state": True, "void": True},
    ),
)


def _logs(data: Path) -> list[tuple[str, Path]]:
    return [
        ("intel-lab (emulated sonar)", data / "intel-lab" / "intel-corrected.log"),
        ("fr079 (emulated sonar)", data / "fr079" / "freiburg-079-corrected.log"),
    ]


def lost_at(r: Any, truth: np.ndarray, scorer: Any) -> str:
    """Where a run first goes wrong: the first window farther than :data:`LOST` from the truth,
    whether it was matched (and trusted), its confidence against the share explained at the
    true pose, its known share, the jump it took; '-' when none."""
    from hecmap.localize import explained_share

    for w in r.windows:
        t = truth[w.ref]
        if float(np.hypot(*(w.pose[:2] - t[:2]))) <= LOST or w.n_points == 0:
            continue
        local = se2.world_to_robot(w.points, w.pose)
        at_truth = explained_share(scorer, local, t)
        jump = float(np.hypot(*(w.pose[:2] - w.predicted[:2])))
        turn = abs(math.degrees(se2.angle_diff(w.pose[2], w.predicted[2])))
        how = "trusted match" if w.trusted else "match" if w.matched else "kept prediction"
        return (
            f"window {w.index}: {how}, explains {w.confidence:.2f} vs {at_truth:.2f} at the "
            f"truth, known {w.known:.2f}, moved {jump:.2f} m {turn:.0f} deg from the prediction "
            f"(predicted {float(np.hypot(*(w.predicted[:2] - t[:2]))):.2f} m off)"
        )
    return "-"


def seed_tables(data: Path, quick: bool) -> list[Table]:
    """The first-half protocol over drift seeds (:data:`SEEDS`; --quick: seed 0, intel-lab's
    first 20 windows), and the same trackers on the TRUE odometry (the seed-0 maps), with the
    window where each first goes wrong."""
    from benchmarks.bench_localize import _sonar
    from hecmap.io import load_log
    from hecmap.localize import make_scorer
    from hecmap.tracking import default_window, track, window_bounds

    seeds = SEEDS[:1] if quick else SEEDS
    sweep = Table(
        "Drift correction over seeds: map of the first half, track the second half (ATE, m)",
        ["log", "poses", *[f"seed {s}" for s in seeds], "mean", "worst", "windows/s (mean)"],
    )
    true = Table(
        "The same trackers on the TRUE odometry (map of the first half, seed 0): where they go "
        "wrong",
        ["log", "tracker", "ATE (m)", "matched", f"windows > {LOST} m off", "first goes wrong"],
    )
    for name, path in _logs(data):
        if not path.is_file():
            sweep.notes.append(f"{name}: {path} not found, skipped")
            continue
        if quick and "fr079" in name:
            continue
        log = _sonar(load_log(path))
        first, second = split_in_time(log)
        if quick:
            b = window_bounds(second, default_window(second))
            second = second.subset(np.arange(len(second)) < int(b[min(20, b.size - 1)]))
        truth = second.pose.copy()
        ates: dict[str, list[float]] = {"odometry (drifting)": []}
        speed: dict[str, list[float]] = {}
        seed0: dict[str, Any] = {}
        for seed in seeds:
            maps, _ = build_maps(first, seed)
            seed0 = seed0 or maps
            run = with_poses(second, drifted(truth, seed))
            for what, kind, opts in SWEEP:
                r = track(maps[kind], run, start=truth[0], **opts)
                if what == SWEEP[0][0]:
                    ref = np.array([w.ref for w in r.windows], dtype=np.intp)
                    ates["odometry (drifting)"].append(pose_rmse(r.odometry, truth[ref])[0])
                ates.setdefault(what, []).append(ate(r, truth)[0])
                speed.setdefault(what, []).append(r.windows_per_second)
        for what, values in ates.items():
            v = np.array(values)
            rate = round(float(np.mean(speed[what])), 1) if what in speed else ""
            sweep.add(name, what, *[round(float(x), 3) for x in v], round(float(v.mean()), 3),
                      round(float(v.max()), 3), rate)  # fmt: skip
        for what, kind, opts in SWEEP:
            r = track(seed0[kind], second, start=truth[0], **opts)
            ref = np.array([w.ref for w in r.windows], dtype=np.intp)
            off = np.hypot(*(r.poses[:, :2] - truth[ref, :2]).T) > LOST
            true.add(name, what, round(ate(r, truth)[0], 3), f"{100 * r.matched_share:.0f}%",
                     f"{int(off.sum())} of {len(r.windows)}",
                     lost_at(r, truth, make_scorer(seed0[kind])))  # fmt: skip
    sweep.notes.append(
        "Each seed seeds both the HEC fits (random_state) and the drift (as the first table's "
        "seed 0 row); the grid and the point map do not depend on it. HEC tracking is the "
        "tracker's defaults (the Kalman update, fuse=True); 'fuse=False' is the tracker that "
        "took each match outright (last session's); 'bias_state=True' carries the odometry's "
        "bias in the Kalman state (corrected by every fused match). Target: < 0.15 m on every "
        "seed."
    )
    true.notes.append(
        "The log's own poses (the SLAM-corrected truth) as the odometry: dead reckoning alone "
        f"would be exact, so every error is the tracker's. 'first goes wrong': the first window "
        f"farther than {LOST} m from the truth, what the tracker did there, the share of its "
        "returns explained at the chosen pose against at the true pose, its known share (at the "
        "prediction), and how far the pose moved from the prediction."
    )
    if quick:
        sweep.notes.append("--quick: seed 0, intel-lab's first 20 windows only")
    return [sweep, true]


# --- (b) a changed world -------------------------------------------------------------------


def changed_table(seed: int = 1, svg: Path | None = None) -> Table:
    from shapely.geometry import Point

    from hecmap.localize import make_scorer
    from hecmap.model import HECKohonen
    from hecmap.simulate import changed_world
    from hecmap.tracking import track

    world = changed_world(seed=seed)
    added, removed = world.added[0], world.removed[0]
    maps = {
        "default map (carved)": default_map(world.log),
        "axis map (--no-carve)": HECKohonen(random_state=0).fit(world.log.points()),
    }
    truth = world.new_log.pose.copy()
    run = with_poses(world.new_log, drifted(truth, seed))
    t = Table(
        "A changed world: the floor with a table removed and a box added, tracked through "
        "the original floor's map",
        ["map", "run", "windows", "ATE (m)", "added found (m from box)", "removed found (m from "
         "table)", "near the edits", "false changes", "box returns explained",
         "wall nodes moved (median / max cm)", "nodes", "seconds"],
    )  # fmt: skip
    pts = world.new_log.points()
    box_pts = pts[np.array([added.distance(Point(*q)) < 0.1 for q in pts])]
    runs = [
        (name, what, opts)
        for name in maps
        for what, opts in (("track only", {}), ("update=True", {"update": True}))
    ]
    runs[2:2] = [
        ("default map (carved)", f"{what}, two climbs (recarve=True)", {**opts, "recarve": True})
        for what, opts in (("track only", {}), ("update=True", {"update": True}))
    ]
    runs[4:4] = [
        ("default map (carved)", f"{what}, bias_state=True", {**opts, "bias_state": True})
        for what, opts in (("track only", {}), ("update=True", {"update": True}))
    ]
    runs[4:4] = [("default map (carved)", "track only, void=True", {"void": True})]
    for name, what, opts in runs:
        model = maps[name]
        r = track(model, run, start=truth[0], **opts)
        xy, _ = ate(r, truth)
        if svg is not None and name.startswith("axis") and not opts:
            draw_svg(world, truth, r, svg)
            t.notes.append(
                f"Drawn as {svg.relative_to(ROOT) if svg.is_relative_to(ROOT) else svg} (the "
                "axis map, track only)."
            )
        adds = [c for c in r.changes if c.kind == "added"]
        rems = [c for c in r.changes if c.kind == "removed"]
        d_add = [added.distance(Point(*c.center)) for c in adds]
        d_rem = [removed.distance(Point(*c.center)) for c in rems]
        near = [
            c
            for c in r.changes
            if min(added.distance(Point(*c.center)), removed.distance(Point(*c.center))) <= 1.0
        ]
        found = int(any(d <= 0.5 for d in d_add)) + int(any(d <= 1.0 for d in d_rem))
        explained = moved = "-"
        nodes = f"{model.nodes_.n_nodes}"
        if opts.get("update") and r.model is not None:
            new = r.model
            explained = f"{100 * float(np.mean(make_scorer(new).explained(box_pts))):.0f}%"
            m0 = model.nodes_.means
            keep = np.array(
                [added.distance(Point(*q)) > 1.5 and removed.distance(Point(*q)) > 1.5 for q in m0]
            )
            d = np.hypot(*(m0[keep, None, :] - new.nodes_.means[None, :, :]).transpose(2, 0, 1))
            shift = 100 * d.min(axis=1)
            moved = f"{np.median(shift):.2g} / {shift.max():.2g}"
            nodes = f"{model.nodes_.n_nodes} -> {new.nodes_.n_nodes} ({r.updates} updates)"
        t.add(
            name,
            what,
            len(r.windows),
            round(xy, 3),
            round(min(d_add), 3) if d_add else "not found",
            round(min(d_rem), 3) if d_rem else "not found",
            len(near) - found,
            len(r.changes) - len(near),
            explained,
            moved,
            nodes,
            round(r.seconds, 1),
        )
        false = [c for c in r.changes if c not in near]
        for c in false[:5]:
            t.notes.append(
                f"{name}, {what}: false {c.kind} at ({c.center[0]:.2f}, {c.center[1]:.2f}), "
                f"{len(c.windows)} windows, {c.n_points} "
                f"{'beams' if c.kind == 'removed' else 'points'}"
                + (f", nodes {list(c.nodes)}" if c.nodes else "")
            )
        if len(false) > 5:
            t.notes.append(f"{name}, {what}: {len(false) - 5} more false changes")
    t.notes.append(
        "Targets: the added box reported within 0.5 m; no false change elsewhere; after update "
        "the box's returns explained at p = 0.9 and unchanged-wall nodes moving < 5 cm. "
        "'near the edits': further changes within 1 m of an edit (not counted as false). "
        "'default map': `hecmap train floor` (its returns carved on their arcs; the tracker "
        "carves each window against its own fans); 'axis map': `--no-carve`."
    )
    return t


def draw_svg(world: Any, truth: np.ndarray, r: Any, path: Path) -> None:
    """The changed floor's walls, the true path, the drifting odometry, the tracked poses and
    the changes found, as an SVG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    ref = np.array([w.ref for w in r.windows], dtype=np.intp)
    fig, ax = plt.subplots(figsize=(8.0, 6.4))
    for line in world.edited.walls.geoms:
        x, y = line.xy
        ax.plot(x, y, color="0.55", lw=1.0)
    for poly, color in ((world.added[0], "C2"), (world.removed[0], "C3")):
        x, y = poly.exterior.xy
        ax.fill(x, y, color=color, alpha=0.25, lw=0)
    ax.plot(truth[:, 0], truth[:, 1], color="k", lw=1.2, label="truth")
    odo = r.odometry
    ax.plot(odo[:, 0], odo[:, 1], "--", color="C1", lw=1.2, label="odometry (drifting)")
    ax.plot(r.poses[:, 0], r.poses[:, 1], "o-", color="C0", ms=3, lw=1.0, label="tracked")
    ax.plot(truth[ref, 0], truth[ref, 1], ".", color="k", ms=2)
    for c in r.changes:
        color = "C2" if c.kind == "added" else "C3"
        lo = c.center - c.size / 2
        ax.add_patch(Rectangle(tuple(lo), *c.size, fill=False, ec=color, lw=1.5, ls="-"))
        above = (float(c.center[0]), float(c.center[1] + c.size[1] / 2 + 0.15))
        ax.annotate(c.kind, above, color=color, ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlim(-0.5, 20.5)
    ax.set_ylim(-0.5, 15.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        "hecmap track: the changed floor (box added: green, table removed: red) through the "
        "original map",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="upper right", framealpha=0.9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg", metadata={"Date": None})
    plt.close(fig)


# --- (b2) leaving the map ------------------------------------------------------------------


def leave_table(seed: int = 3, west_of: float = 10.0) -> Table:
    """The bundled floor mapped from the readings taken west of ``west_of`` m only, a new run of
    the whole floor (drifting odometry) tracked through it: the robot leaves the map eastwards,
    into rooms that look like the mapped ones, and comes back."""
    from hecmap import load_log, load_plan
    from hecmap.localize import make_scorer
    from hecmap.model import HECKohonen
    from hecmap.simulate import simulate_log
    from hecmap.tracking import track

    log = load_log("floor")
    west = log.subset(log.pose[:, 0] < west_of)
    model = HECKohonen(random_state=0).fit(west.points())
    carved = default_map(west)
    truth_log = simulate_log(load_plan("floor"), seed=seed)
    truth = truth_log.pose.copy()
    run = with_poses(truth_log, drifted(truth, seed))
    t = Table(
        f"Leaving the map: the floor mapped west of x = {west_of:g} m, a whole run of it tracked",
        ["run", "windows", "out of the map", "ATE (m)", "ATE (°)", "ATE out of the map (m)",
         "max error (m)", "matched", "windows/s"],
    )  # fmt: skip
    out: np.ndarray | None = None
    for what, m, opts in (
        ("HEC tracking, default map (carved)", carved, {}),
        ("HEC tracking, default map, two climbs (recarve=True)", carved, {"recarve": True}),
        ("HEC tracking, default map, bias_state=True", carved, {"bias_state": True}),
        ("HEC tracking, default map, void=True", carved, {"void": True}),
        ("HEC tracking, axis map (--no-carve)", model, {}),
        ("HEC tracking + learning, axis map", model, {"learn": True}),
        ("HEC, no known-space rule, axis map", model, {"known": None}),
    ):
        r = track(m, run, start=truth[0], **opts)
        ref = np.array([w.ref for w in r.windows], dtype=np.intp)
        if out is None:
            out = window_coverage(make_scorer(model), truth_log, r.window) < COVERED
        e = np.hypot(*(r.poses[:, :2] - truth[ref, :2]).T)
        xy, deg = ate(r, truth)
        t.add(what, len(r.windows), int(out.sum()), round(xy, 3), round(deg, 2),
              round(pose_rmse(r.poses[out], truth[ref][out])[0], 3), round(float(e.max()), 2),
              f"{100 * r.matched_share:.0f}%", round(r.windows_per_second, 1))  # fmt: skip
    t.notes.append(
        f"'out of the map': windows of which the map explains less than {COVERED:.0%} of the "
        "returns at the true poses. Drift as in the first table (seed "
        f"{seed}); the run is simulated from the floor plan (hecmap.simulate, seed {seed}). "
        "'out of the map' is judged by the axis map for every row."
    )
    return t


# --- (c) real drift ----------------------------------------------------------------------------


def drone_table(data: Path) -> Table:
    from hecmap.io import load_log
    from hecmap.model import HECKohonen
    from hecmap.tracking import track

    t = Table(
        "Real drift: the Crazyflie bag's second half tracked through the map of its first half, "
        "on its own odometry",
        ["log", "windows", "window", "matched", "ATE vs log (m)", "ATE vs log (°)", "windows/s"],
    )
    path = data / "crazyflie-multiranger" / "rice.bag"
    if not path.is_file():
        t.notes.append(f"{path} not found, skipped")
        return t
    log = load_log(path)
    first, second = split_in_time(log)
    maps = {
        "default map (carved)": default_map(first),
        "axis map (--no-carve)": HECKohonen(random_state=0).fit(first.points()),
    }
    for name, model in maps.items():
        r = track(model, second)
        xy, deg = ate(r, second.pose)
        t.add(f"crazyflie rice (4-beam ToF), {name}", len(r.windows), r.window,
              f"{100 * r.matched_share:.0f}%", round(xy, 3), round(deg, 2),
              round(r.windows_per_second, 1))  # fmt: skip
        reasons: dict[str, int] = {}
        for w in r.windows:
            if w.reason:
                key = "too few points" if "points" in w.reason else "low confidence"
                reasons[key] = reasons.get(key, 0) + 1
        if reasons:
            t.notes.append(
                f"{name}, unmatched windows: " + ", ".join(f"{k} {v}" for k, v in reasons.items())
            )
    t.notes.append(
        "The log's poses are its own drifting odometry (the only poses it has): the ATE is the "
        "correction the tracker applies, not an error against truth."
    )
    return t


# --- (d) combinations of the options over six seeds -----------------------------------------

#: The seeds of the combinations table: one window decides a run's ATE, so six, not three.
COMBO_SEEDS = (0, 1, 2, 3, 4, 5)

#: The combinations of tracker options compared (label, options), all on the default map.
COMBOS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("default", {}),
    ("bias_state+void", {"bias_state": True, "void": True}),
    ("bias_state+void+free_space", {"bias_state": True, "void": True, "free_space": True}),
    ("free_space", {"free_space": True}),
)

#: The runs of the combinations table: (label, protocol, odometry).
COMBO_RUNS = (
    ("first half, drifting", "first half", "drifting"),
    ("first half, true odometry", "first half", "true"),
    ("even readings (control), drifting", "even readings", "drifting"),
)


def _halves(log: Any, protocol: str) -> tuple[Any, Any]:
    """The mapped readings and the tracked run of ``protocol`` (as :func:`drift_rows`)."""
    first, second = split_in_time(log)
    if protocol == "even readings":
        ids = np.unique(log.scan)
        even = np.searchsorted(ids, log.scan) % 2 == 0
        t_mid = float(second.time.min())
        first, second = log.subset(even), log.subset(~even & (log.time >= t_mid))
    return first, second


def _combo_rows(
    where: str, ates: dict[str, list[float]], seeds: Sequence[int], speed: dict[str, list[float]]
) -> list[list[Any]]:
    rows = []
    for label, _ in COMBOS:
        v = np.array(ates.get(label, []), dtype=np.float64)
        if v.size == 0:
            continue
        rows.append([where, label, *[round(float(x), 3) for x in v],
                     round(float(np.median(v)), 3), round(float(v.mean()), 3),
                     round(float(v.max()), 3), round(float(np.mean(speed[label])), 1)])  # fmt: skip
    return rows


def _track_combos(
    model: Any,
    run: Any,
    truth: np.ndarray,
    ates: dict[str, list[float]],
    speed: dict[str, list[float]],
) -> None:
    """Track ``run`` through ``model`` from its true first pose with each of :data:`COMBOS`,
    adding each one's ATE (m) and windows/s to ``ates`` and ``speed``."""
    from hecmap.tracking import track

    for what, opts in COMBOS:
        r = track(model, run, start=truth[0], **opts)
        ates.setdefault(what, []).append(ate(r, truth)[0])
        speed.setdefault(what, []).append(r.windows_per_second)


def combos_table(
    data: Path,
    seeds: Sequence[int] = COMBO_SEEDS,
    logs: Sequence[str] | None = None,
    runs: Sequence[str] | None = None,
    changed: bool = True,
) -> Table:
    """ATE (m) of each of :data:`COMBOS` on the default map over ``seeds``: per log (``logs``:
    names containing these, default both), per run of :data:`COMBO_RUNS` (``runs``: labels,
    default all; each seed seeds the HEC fit and the drift, as :func:`seed_tables`), and the
    changed world (:func:`changed_table`'s protocol, track only, each seed the world's run and
    its drift) when ``changed``; with the median, mean and worst over the seeds."""
    from benchmarks.bench_localize import _sonar
    from hecmap.io import load_log
    from hecmap.simulate import changed_world

    t = Table(
        f"Option combinations over {len(seeds)} seeds, default map (ATE, m)",
        ["log", "run", "options", *[f"seed {s}" for s in seeds], "median", "mean", "worst",
         "windows/s (mean)"],
    )  # fmt: skip
    for name, path in _logs(data):
        if logs is not None and not any(k in name for k in logs):
            continue
        if not path.is_file():
            t.notes.append(f"{name}: {path} not found, skipped")
            continue
        log = _sonar(load_log(path))
        for label, protocol, odo in COMBO_RUNS:
            if runs is not None and label not in runs:
                continue
            first, second = _halves(log, protocol)
            truth = second.pose.copy()
            ates: dict[str, list[float]] = {}
            speed: dict[str, list[float]] = {}
            for seed in seeds:
                model = default_map(first, seed)
                run = second if odo == "true" else with_poses(second, drifted(truth, seed))
                _track_combos(model, run, truth, ates, speed)
            for row in _combo_rows(label, ates, seeds, speed):
                t.add(name, *row)
    if changed:
        ates, speed = {}, {}
        for seed in seeds:
            world = changed_world(seed=seed)
            model = default_map(world.log)
            truth = world.new_log.pose.copy()
            run = with_poses(world.new_log, drifted(truth, seed))
            _track_combos(model, run, truth, ates, speed)
        for row in _combo_rows("changed world, drifting (track only)", ates, seeds, speed):
            t.add("floor (simulated)", *row)
    t.notes.append(
        "Every row: `track(default_map(mapped, seed), run, start=truth[0], **options)`; "
        "'first half': map of the first half in time, the second tracked; 'even readings': "
        "the control (map of the even ring readings, the odd ones of the second half "
        "tracked); 'changed world': changed_table's protocol (the original floor's default "
        "map, the edited floor's run, drifting), its world and drift seeded by the seed. "
        "free_space: returns deeper than hecmap.freespace.MARGIN inside the map's explored "
        "space have a FACTOR times lower outlier density in the climb's score. windows/s: "
        "wall time on a shared machine (upper bounds of the cost)."
    )
    return t


def freespace_cost_table(data: Path, quick: bool, repeats: int = 200) -> Table:
    """What ``free_space`` costs: the raster's build (once per map) and one evaluation of the
    climb's six moves through the focus cache (its innermost loop), with and without it, over
    the windows of the second half (seed 0's default map of the first half, true odometry,
    each window's points at its tracked pose, every stage of the coarse-to-fine scorer)."""
    from benchmarks.bench_localize import _sonar
    from hecmap.explored import explored_space
    from hecmap.freespace import FreeSpace, with_free_space
    from hecmap.io import load_log
    from hecmap.localize import _MOVES, FOOT, make_scorer
    from hecmap.tracking import track

    t = Table(
        "What free_space costs: the raster once per map, the climb's evaluation per move",
        ["log", "explored space (m²)", "deep (m²)", "raster cells", "raster build s",
         "windows", "µs per 6-pose evaluation", "with free_space", "ratio"],
    )  # fmt: skip
    for name, path in _logs(data):
        if not path.is_file():
            t.notes.append(f"{name}: {path} not found, skipped")
            continue
        if quick and "fr079" in name:
            continue
        first, second = split_in_time(_sonar(load_log(path)))
        model = default_map(first, 0)
        region = explored_space(model)
        t0 = time.perf_counter()
        space = FreeSpace(region)
        build = time.perf_counter() - t0
        r = track(model, second, start=second.pose[0])
        plain = make_scorer(model)
        wrapped = with_free_space(plain, space)
        cost = {"plain": 0.0, "free": 0.0}
        windows = [w for w in r.windows if w.n_points >= 8][: 10 if quick else None]
        for w in windows:
            local = se2.world_to_robot(w.points, w.pose)
            for key, scorer in (("plain", plain), ("free", wrapped)):
                for sc, _ in scorer.stages:
                    scan = sc.prepare(local)
                    focus = sc.focus(scan, w.pose, 6.0 * FOOT)
                    cands = w.pose + _MOVES * np.array([FOOT / 8, FOOT / 8, math.radians(0.125)])
                    t0 = time.perf_counter()
                    for _ in range(repeats):
                        focus.score(cands)
                    cost[key] += (time.perf_counter() - t0) / repeats
        n = len(windows) * len(plain.stages)
        t.add(name, round(float(region.area), 1), round(space.area, 1),
              int(space.shape[0] * space.shape[1]), round(build, 3), len(windows),
              round(1e6 * cost["plain"] / n, 1), round(1e6 * cost["free"] / n, 1),
              round(cost["free"] / cost["plain"], 2))  # fmt: skip
    t.notes.append(
        "The evaluation: one focus.score of the six moves at the smallest steps, averaged over "
        f"{repeats} repeats, every window and both stages; wall time on a shared machine "
        "(upper bounds)."
    )
    if quick:
        t.notes.append("--quick: intel-lab's first 10 windows only")
    return t


def run(quick: bool, data: Path, svg: Path | None = SVG) -> list[Table]:
    tables = [drift_table(data, quick), *seed_tables(data, quick)]
    tables.append(changed_table(svg=None if quick else svg))
    tables.append(freespace_cost_table(data, quick))
    if not quick:
        tables.append(leave_table())
        tables.append(combos_table(data))
    return [*tables, drone_table(data)]


def main(argv: Sequence[str] | None = None) -> None:
    main_for(run, argv)


if __name__ == "__main__":
    main()
