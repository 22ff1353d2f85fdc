"""How small is a HEC map next to a certainty grid of the same log, and how good is each?

Question (issue 3): *the map file of the room is at least 100x smaller than a 5 cm certainty grid
of it.* For each bundled environment a ``HECKohonen`` (paper defaults, 100 epochs, seed 0) is
trained on 90 % of the log's points and saved with :func:`hecmap.io.mapfile.save_map`, once whole
(nodes, retained points, provenance) and once nodes only; the rows compare those file sizes with
the raw points (float64) and with Moravec–Elfes certainty grids of the same log
(:class:`hecmap.grid.CertaintyGrid`, float32 log-odds, also shown zlib-compressed).

A second table times the grid builds (median of several runs), including the real Intel lab laser
log and its emulated 16-sonar ring when ``../shared/data`` is present (not in ``--quick``).

A third table scores the maps against the bundled floor plans: held-out log-likelihood, contour
calibration, and occupancy IoU of the 0.9-contours (HEC) or of cells with p > 0.5 (grid) against
the walls buffered to 0.2 m (:data:`hecmap.metrics.DEFAULT_WALL_THICKNESS`).

Run: ``python -m benchmarks.bench_map [--quick] [--json out.json]``.
"""

from __future__ import annotations

import time
import zlib
from pathlib import Path
from typing import Any, NamedTuple

from benchmarks._common import Table, main_for, median_time


class _Env(NamedTuple):
    """One bundled environment: its log, the map trained on 90 % of its points, the held-out
    points, the training seconds, and certainty grids of the log by resolution (5 and 10 cm)."""

    log: Any
    model: Any
    heldout: Any
    seconds: float
    grids: dict[float, Any]


def _train(name: str) -> _Env:
    from hecmap.grid import CertaintyGrid
    from hecmap.io import load_log
    from hecmap.metrics import holdout_split
    from hecmap.model import HECKohonen

    log = load_log(name)
    train, heldout = holdout_split(log.points(), 0.1, seed=0)
    t0 = time.perf_counter()
    model = HECKohonen(random_state=0).fit(train)
    seconds = time.perf_counter() - t0
    grids = {res: CertaintyGrid.from_log(log, res) for res in (0.05, 0.10)}
    return _Env(log, model, heldout, seconds, grids)


def _sizes(envs: dict[str, _Env]) -> Table:
    from hecmap.io.mapfile import encode_map

    table = Table(
        "Map size: HEC map file vs certainty grids of the same log (bytes)",
        [
            "env",
            "points",
            "nodes",
            "raw points",
            "map file",
            "map, nodes only",
            "grid 5 cm",
            "grid 5 cm zlib",
            "grid 10 cm",
            "grid 5 cm / map",
            "grid 5 cm / nodes-only map",
        ],
    )
    for name, (log, model, _, _, grids) in envs.items():
        pts = log.points()
        full = len(encode_map(model, source=name))
        nodes = len(encode_map(model, source=name, retained=False))
        g5, g10 = grids[0.05], grids[0.10]
        g5z = len(zlib.compress(g5.log_odds.tobytes(), 6))
        table.add(
            name,
            len(pts),
            model.means_.shape[0],
            pts.nbytes,
            full,
            nodes,
            g5.nbytes,
            g5z,
            g10.nbytes,
            g5.nbytes / full,
            g5.nbytes / nodes,
        )
        verdict = "meets" if g5.nbytes / full >= 100 else "falls short of"
        table.notes.append(
            f"{name}: the whole map file is {g5.nbytes / full:.1f}x smaller than the 5 cm grid "
            f"({verdict} the 100x target); nodes only: {g5.nbytes / nodes:.1f}x."
        )
    table.notes.append(
        "The map file stores float64 exactly (round-trips bit for bit) plus a JSON header of "
        "~0.5 kB compressed; the retained points (for `update`) are most of the whole file."
    )
    table.notes.append(
        "Grid bounds: every sensor position and return plus 10 cm; float32 per cell."
    )
    return table


def _grid_speed(quick: bool, data: Path) -> Table:
    from hecmap.grid import CertaintyGrid
    from hecmap.io import load_log
    from hecmap.sonar import emulate_sonar

    table = Table(
        "Certainty grid build time (Moravec–Elfes cones, vectorised)",
        ["log", "kind", "readings", "resolution m", "cells", "median s", "readings / s"],
    )
    repeats = 3 if quick else 5
    logs: list[tuple[str, Any]] = [("room", load_log("room")), ("floor", load_log("floor"))]
    intel = data / "intel-lab" / "intel-corrected.log"
    if not quick and intel.is_file():
        laser = load_log(intel)
        logs.append(("intel-lab laser", laser))
        logs.append(("intel-lab emulated 16-sonar", emulate_sonar(laser)))
    for name, log in logs:
        big = len(log) > 100_000
        for res in (0.05, 0.10):
            grid = CertaintyGrid.from_log(log, res)
            t = median_time(
                lambda log=log, res=res: CertaintyGrid.from_log(log, res),
                repeats=1 if big else repeats,
                warmup=0 if big else 1,
            )
            table.add(name, log.kind, len(log), res, grid.log_odds.size, t, len(log) / t)
    table.notes.append(
        "Cones are sampled on a polar lattice at half a cell and accumulated with np.bincount in "
        "batches of 1e6 samples; a laser beam (width 0) is a ray."
    )
    if quick or not intel.is_file():
        table.notes.append("Intel lab rows skipped (--quick or ../shared/data absent).")
    return table


def _quality(envs: dict[str, _Env]) -> Table:
    from hecmap.data import bundled_plan
    from hecmap.io.floorplan import load_plan
    from hecmap.metrics import contour_calibration, grid_iou, heldout_loglik, occupancy_iou

    table = Table(
        "Map quality against the bundled floor plans",
        [
            "env",
            "nodes",
            "train s",
            "held-out loglik",
            "cal 0.5",
            "cal 0.9",
            "cal 0.95",
            "HEC IoU (p=0.5)",
            "HEC IoU (p=0.9)",
            "grid 5 cm IoU (p>0.5)",
            "grid 10 cm IoU",
        ],
    )
    for name, (_, model, heldout, seconds, grids) in envs.items():
        if bundled_plan(name) is None:
            continue
        plan = load_plan(name)
        cal = contour_calibration(model, heldout)
        table.add(
            name,
            model.means_.shape[0],
            seconds,
            heldout_loglik(model, heldout),
            cal[0.5],
            cal[0.9],
            cal[0.95],
            occupancy_iou(model, plan, p=0.5),
            occupancy_iou(model, plan, p=0.9),
            grid_iou(grids[0.05], plan),
            grid_iou(grids[0.10], plan),
        )
    table.notes.append(
        "Calibration: the fraction of held-out points (10 %, seed 0) inside their winner's "
        "p-contour; it should be close to p."
    )
    table.notes.append(
        "IoU: rasterised at 5 cm (grid rows at their own resolution) against the walls buffered "
        "to 0.2 m total thickness."
    )
    return table


def _file_speed(envs: dict[str, _Env], quick: bool) -> Table:
    import tempfile

    from hecmap.io.mapfile import decode_map, encode_map, load_map, save_map

    table = Table(
        "Map file speed (median s)",
        ["env", "nodes", "bytes", "encode", "save (atomic, fsync)", "decode", "load + checks"],
    )
    repeats = 5 if quick else 21
    with tempfile.TemporaryDirectory() as tmp:
        for name, (_, model, _, _, _) in envs.items():
            path = Path(tmp) / f"{name}.map"
            data = encode_map(model, source=name)
            save_map(model, path, source=name)
            table.add(
                name,
                model.means_.shape[0],
                len(data),
                median_time(lambda m=model: encode_map(m), repeats=repeats),
                median_time(lambda m=model, p=path: save_map(m, p), repeats=repeats),
                median_time(lambda d=data: decode_map(d), repeats=repeats),
                median_time(lambda p=path: load_map(p), repeats=repeats),
            )
    table.notes.append("save includes the temporary file, fsync, rename and folder fsync.")
    return table


def run(quick: bool, data: Path) -> list[Table]:
    envs = {name: _train(name) for name in ("room", "floor")}
    return [_sizes(envs), _grid_speed(quick, data), _quality(envs), _file_speed(envs, quick)]


if __name__ == "__main__":
    main_for(run)
