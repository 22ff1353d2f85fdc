"""How fast, how far? Training time vs point count, HEC against GaussianMixture (issue 7, Q3).

Random subsets (seeded) of the fr079 laser log, from 3 000 points up to the whole log (~1.69 M),
are each fitted by ``HECKohonen(bin_size=0.025, max_nodes=256)`` for 100 epochs (the large-N
setting of ``bench_model``), and by scikit-learn's ``GaussianMixture`` (full covariance,
``max_iter=100``, ``tol=0``) with the node count K the HEC map reached on the same points. Both
run with one BLAS/OpenMP thread (threadpoolctl). A GMM fit costs about N·K per iteration, so its
time at the next size is predicted from the previous one scaled by N·K; sizes whose prediction
exceeds :data:`GMM_BUDGET` seconds are not run and the table says so with the estimate. The slope
of log(time) against log(N) summarises how HEC grows. The paper's 205 s for 3 000 points (Janet et
al., 1995-era hardware) closes the table as the historical row.

Without the real logs, the bundled ``floor`` log's points are resampled (with replacement) up to
100 k points instead, and the table says so.

Run: ``python -m benchmarks.bench_scale [--quick] [--data ../shared/data]``.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from benchmarks._common import Table, main_for, median_time
from benchmarks.bench_model import FR079, _fr079

FloatArray = npt.NDArray[np.float64]

SEED = 0
#: HEC settings for large point counts (as in ``bench_model``'s fr079 tables).
HEC_PARAMS: dict[str, Any] = {"random_state": SEED, "bin_size": 0.025, "max_nodes": 256}
#: Do not start a GaussianMixture fit predicted to take longer than this (seconds): about a
#: minute, with room for the 30 k-point fit at the node cap (~60 s here) to be measured.
GMM_BUDGET = 90.0
#: The same with ``--quick`` (which must finish in about 25 s in all).
QUICK_GMM_BUDGET = 10.0
FULL_SIZES = (3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
QUICK_SIZES = (3_000, 10_000, 30_000)
FALLBACK_SIZES = (3_000, 10_000, 30_000, 100_000)
PAPER_POINTS, PAPER_SECONDS = 3000, 205.0


def _hec(P: FloatArray) -> tuple[float, int]:
    """Seconds for 100 HEC epochs on ``P`` (median of 3 when cheap) and the node count K."""
    from hecmap.model import HECKohonen

    model = HECKohonen(**HEC_PARAMS)
    t0 = time.perf_counter()
    model.fit(P)
    secs = time.perf_counter() - t0
    if secs < 2.0:
        secs = median_time(lambda: HECKohonen(**HEC_PARAMS).fit(P), repeats=3, warmup=0)
    return secs, int(model.means_.shape[0])


def _gmm(P: FloatArray, k: int) -> float:
    """Seconds for one ``GaussianMixture`` fit (full, 100 iterations, tol=0) with K components."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import GaussianMixture

    g = GaussianMixture(
        n_components=k, covariance_type="full", max_iter=100, tol=0.0, random_state=SEED
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        t0 = time.perf_counter()
        g.fit(P)
        return time.perf_counter() - t0


def _points(quick: bool, data: Path) -> tuple[FloatArray, list[int], bool, str]:
    """The pool of points, the sizes to sample from it, whether to resample, and a note."""
    fr = _fr079(data)
    if fr is not None:
        sizes = list(QUICK_SIZES) if quick else [*FULL_SIZES, int(fr.shape[0])]
        return fr, sizes, False, f"fr079 laser points ({fr.shape[0]} in all), random subsets."
    from hecmap.io import load_log

    floor = load_log("floor").points()
    sizes = list(QUICK_SIZES) if quick else list(FALLBACK_SIZES)
    note = (
        f"{data / FR079} not found: fr079 skipped. Used the bundled `floor` log's "
        f"{floor.shape[0]} points, resampled with replacement to each size "
        f"(up to {max(sizes)}), instead."
    )
    return floor, sizes, True, note


def run(quick: bool, data: Path) -> list[Table]:
    from threadpoolctl import threadpool_limits

    pool, sizes, resample, source = _points(quick, data)
    gmm_max = 30_000 if quick else None
    budget = QUICK_GMM_BUDGET if quick else GMM_BUDGET
    table = Table(
        "Q3 · How fast, how far? 100 epochs of HEC vs GaussianMixture at the same K, vs points",
        ["points", "HEC nodes K", "HEC s", "GMM s (full, 100 it, same K)", "GMM / HEC"],
    )
    rng = np.random.default_rng(SEED)
    hec_n, hec_s = [], []
    last: tuple[int, int, float] | None = None  # (N, K, seconds) of the last GMM actually run
    checks: list[str] = []  # predicted vs measured GMM seconds, to judge the N·K model
    with threadpool_limits(1):
        for n in sizes:
            if resample:
                P = pool[rng.integers(0, pool.shape[0], n)]
            elif n < pool.shape[0]:
                P = pool[np.sort(rng.choice(pool.shape[0], n, replace=False))]
            else:
                P = pool
            secs, k = _hec(P)
            hec_n.append(n)
            hec_s.append(secs)
            est = None if last is None else last[2] * (n * k) / (last[0] * last[1])
            if gmm_max is not None and n > gmm_max:
                table.add(n, k, secs, "not run (quick mode)", "")
            elif est is not None and est > budget:
                table.add(n, k, secs, f"not run (est. {est:.0f} s)", f"~{est / secs:.0f} (est.)")
            else:
                g = _gmm(P, k)
                if est is not None:
                    checks.append(f"{n} points: predicted {est:.1f} s, measured {g:.1f} s")
                last = (n, k, g)
                table.add(n, k, secs, g, g / secs)
    table.add(f"paper (Janet et al.), {PAPER_POINTS} points", "", PAPER_SECONDS, "", "")
    slope = float(np.polyfit(np.log(hec_n), np.log(hec_s), 1)[0])
    big = [i for i, n in enumerate(hec_n) if n >= 100_000]
    if len(big) >= 2:
        tail = np.polyfit(np.log([hec_n[i] for i in big]), np.log([hec_s[i] for i in big]), 1)
        slope_text = f"{slope:.2f} over all sizes, {float(tail[0]):.2f} from 100 k points up"
    else:
        slope_text = f"{slope:.2f}"
    table.notes += [
        source,
        f"HEC: HECKohonen(bin_size=0.025, max_nodes=256), 100 epochs; fit seconds (median of 3 "
        f"when under 2 s). Slope of log(time) vs log(N) for HEC: {slope_text} "
        "(1 = linear in N). K grows with N up to the cap of 256, so part of the growth is the "
        "node count; past the cap only the occupied 2.5 cm cells grow.",
        "GMM: sklearn GaussianMixture(n_components=K, covariance_type='full', max_iter=100, "
        f"tol=0, random_state=0), one run per size; skipped when the time predicted from the "
        f"previous run (linear in N·K) exceeds {budget:.0f} s, and the estimate is shown. "
        "Check of that model: " + ("; ".join(checks) or "no prediction was measured") + ".",
        "All fits with one BLAS/OpenMP thread (threadpoolctl); the 2-core machine is shared. "
        "The paper's row is its reported time on its own (1990s) hardware, not re-measured.",
    ]
    return [table]


if __name__ == "__main__":
    main_for(run)
