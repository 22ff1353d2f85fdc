"""Test doubles shared by several test modules."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap.log import SonarLog
from hecmap.nodes import Nodes


def map_of(means: npt.ArrayLike, covs: npt.ArrayLike) -> Nodes:
    """A map of the given nodes (K, d) and (K, d, d), each holding 50 points."""
    m = np.asarray(means, dtype=float)
    return Nodes(m, np.asarray(covs, dtype=float), np.full(len(m), 50, dtype=np.int64))


def scan_log(
    ranges: npt.ArrayLike,
    bearings: npt.ArrayLike,
    *,
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    beam_deg: float = 25.0,
    max_range: float = 6.0,
    offset: tuple[float, float] = (0.0, 0.0),
) -> SonarLog:
    """One scan of readings ``ranges`` at ``bearings`` (N,) from ``pose``, every transducer at
    ``offset``: a sonar log, or a laser log when ``beam_deg`` is 0."""
    r = np.asarray(ranges, dtype=np.float64)
    n = len(r)
    return SonarLog(
        time=np.zeros(n),
        scan=np.zeros(n, dtype=np.int64),
        transducer=np.arange(n, dtype=np.int64),
        pose=np.tile(np.asarray(pose, dtype=np.float64), (n, 1)),
        range=r,
        bearing=np.asarray(bearings, dtype=np.float64),
        offset=np.tile(np.asarray(offset, dtype=np.float64), (n, 1)),
        max_range=max_range,
        beam_width=np.radians(beam_deg),
        kind="sonar" if beam_deg > 0 else "laser",
    )


#: The per-reading arrays of a SonarLog.
FIELDS = ("time", "scan", "transducer", "pose", "range", "bearing", "offset")


def random_log(n: int = 64, seed: int = 0, kind: str = "sonar") -> SonarLog:
    """A log of ``n`` random readings, with every range sentinel (inf, -inf, NaN) among them."""
    rng = np.random.default_rng(seed)
    scan = np.sort(rng.integers(0, max(n // 8, 1), n))
    ranges = rng.uniform(0.0, 7.0, n)
    ranges[rng.random(n) < 0.1] = np.inf
    ranges[rng.random(n) < 0.05] = -np.inf
    ranges[rng.random(n) < 0.05] = np.nan
    return SonarLog(
        time=np.cumsum(rng.random(n)),
        scan=scan,
        transducer=rng.integers(0, 16, n),
        pose=rng.normal(scale=5.0, size=(n, 3)),
        range=ranges,
        bearing=rng.uniform(-math.pi, math.pi, n),
        offset=rng.normal(scale=0.2, size=(n, 2)),
        max_range=6.0,
        min_range=0.05,
        beam_width=math.radians(25.0),
        source="test",
        kind=kind,
    )


def assert_same(a: SonarLog, b: SonarLog) -> None:
    """The two logs hold the same arrays bit for bit (NaNs and the sign of zeros too)."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)  # NaN == NaN here
        # exact, including the sign of zeros
        assert np.array_equal(np.signbit(x), np.signbit(y)), name
    for name in ("max_range", "min_range", "beam_width", "source", "kind"):
        assert getattr(a, name) == getattr(b, name), name


def write(path: Path, text: str) -> Path:
    """Write ``text`` as UTF-8 to ``path``; returns the path."""
    path.write_text(text, encoding="utf-8")
    return path


def look_alike_run(shift: npt.ArrayLike, window: int = 12, k: int = 8) -> tuple[SonarLog, Any]:
    """A simulated room run (seed 3, drifting odometry) whose window ``k`` (of ``window`` ring
    readings) holds the ranges of the same path shifted by ``shift`` m: the room seen from
    elsewhere, a match the map explains fully though the robot is not there. Returns the run
    and its true poses."""
    import dataclasses

    from benchmarks.bench_track import drifted, with_poses
    from hecmap import load_plan
    from hecmap.simulate import simulate_log
    from hecmap.tracking import window_bounds

    plan = load_plan("room")
    truth_log = simulate_log(plan, seed=3)
    alias = simulate_log(plan, np.asarray(plan.path) + np.asarray(shift), seed=3)
    assert len(alias) == len(truth_log)
    run = with_poses(truth_log, drifted(truth_log.pose, seed=3))
    b = window_bounds(run, window)
    inside = (np.arange(len(run)) >= b[k]) & (np.arange(len(run)) < b[k + 1])
    return dataclasses.replace(run, range=np.where(inside, alias.range, run.range)), truth_log.pose


def drifting_room(seed: int = 3) -> tuple[SonarLog, SonarLog]:
    """A new simulated run of the bundled room with the benchmark's drifting odometry (5 %,
    2°/m, noise; ``benchmarks.bench_track.drifted``), and the same run with its true poses."""
    from benchmarks.bench_track import drifted, with_poses
    from hecmap.io.floorplan import load_plan
    from hecmap.simulate import simulate_log

    truth = simulate_log(load_plan("room"), seed=seed)
    return with_poses(truth, drifted(truth.pose, seed=seed)), truth
