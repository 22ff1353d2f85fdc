"""The HEC Kohonen map builder: size, calibration, the Euclidean baseline, speed and scale.

Questions (issue 3):

1. *Bundled room: at most 26 nodes after 100 epochs; contour calibration within 0.05 of p.*
   ``HECKohonen`` with its defaults, seeds 0-4, trained on 75 % of the room's points; the held-out
   25 % give the calibration (fraction inside each p-contour) and the log-likelihood.
2. *The Euclidean Kohonen needs at least 10x as many nodes to reach the HEC map's held-out
   log-likelihood.* A sweep of ``EuclideanKohonen`` sizes on the same split.
3. *100 epochs on the room under 0.15 s median, at least 5x faster than scikit-learn's
   GaussianMixture (full covariance, same node count, 100 iterations, tol=0) in the same run;
   one epoch under 2 ms.*
4. *fr079 (~1.7 M laser points): 100 epochs under 60 s, peak memory under 2 GB; time vs points
   from 10 k to 1.7 M.* Uses ``bin_size=0.025`` (2.5 cm cells assigned by their centroid, node
   statistics exact) and ``max_nodes=256``; the exact per-point path is timed too where it fits.

Run: ``python -m benchmarks.bench_model [--quick] [--json out.json]``.
"""

from __future__ import annotations

import resource
import statistics
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import Table, main_for, median_time, peak_memory

PS = (0.5, 0.9, 0.95)
FR079 = "fr079/freiburg-079-corrected.log"


def _room() -> np.ndarray:
    from hecmap.io import load_log

    return load_log("room").points()


def _room_table(P: np.ndarray, seeds: list[int]) -> tuple[Table, float, int]:
    from hecmap.metrics import contour_calibration, heldout_loglik, holdout_split
    from hecmap.model import HECKohonen

    t = Table(
        "Room: HEC map size and held-out contour calibration (100 epochs, defaults)",
        ["seed", "nodes (all points)", "nodes (75 % train)", *[f"inside p={p}" for p in PS],
         "max |err|", "held-out loglik"],
    )  # fmt: skip
    lls, ks = [], []
    for seed in seeds:
        full = HECKohonen(random_state=seed).fit(P)
        train, held = holdout_split(P, 0.25, seed=seed)
        m = HECKohonen(random_state=seed).fit(train)
        cal = contour_calibration(m, held, PS)
        err = max(abs(cal[p] - p) for p in PS)
        ll = heldout_loglik(m, held)
        lls.append(ll)
        ks.append(m.means_.shape[0])
        t.add(seed, full.means_.shape[0], m.means_.shape[0], *[cal[p] for p in PS], err, ll)
    t.notes.append(
        f"{P.shape[0]} points. Target: <= 26 nodes and |inside - p| <= 0.05. Node size is set by "
        "ks_min_points=200 (the calibrated KS test rejects almost every sonar cluster of a few "
        "hundred points); p=0.5 runs low because sonar clusters are flatter than a Gaussian."
    )
    return t, float(np.mean(lls)), round(statistics.median(ks))


def _euclid_table(P: np.ndarray, hec_ll: float, hec_k: int, sizes: list[int]) -> Table:
    from hecmap.metrics import heldout_loglik, holdout_split
    from hecmap.model import EuclideanKohonen, HECKohonen

    train, held = holdout_split(P, 0.25, seed=0)
    t = Table(
        "Room: Euclidean Kohonen sweep vs the HEC map (held-out log-likelihood per point)",
        ["Euclidean nodes", "live nodes", "held-out loglik", "reaches HEC?"],
    )
    reached = None
    best = -np.inf
    for k in sizes:
        e = EuclideanKohonen(n_nodes=k, random_state=0).fit(train)
        ll = heldout_loglik(e, held)
        best = max(best, ll)
        ok = ll >= hec_ll
        if ok and reached is None:
            reached = k
        t.add(k, int((e.counts_ > 0).sum()), ll, "yes" if ok else "no")
    t.notes.append(f"HEC: median {hec_k} nodes, mean held-out loglik {hec_ll:.3f} (seeds above).")
    if reached is None:
        t.notes.append(
            f"No Euclidean size in the sweep reaches the HEC log-likelihood (best {best:.3f}): "
            f"more than {sizes[-1] / hec_k:.0f}x the HEC node count."
        )
    else:
        ratio = reached / hec_k
        verdict = "meets" if ratio >= 10 else "FALLS SHORT of"
        t.notes.append(
            f"First size reaching it: {reached} nodes = {ratio:.1f}x HEC ({verdict} the 10x claim)."
        )
    fine = HECKohonen(random_state=0, ks_min_points=60).fit(train)
    fine_ll = heldout_loglik(fine, held)
    t.notes.append(
        f"A finer HEC map (ks_min_points=60): {fine.means_.shape[0]} nodes, held-out loglik "
        f"{fine_ll:.3f}; Euclidean sizes reaching it: "
        f"{[r[0] for r in t.rows if r[2] >= fine_ll] or 'none (best ' + f'{best:.3f})'}."
    )
    return t


def _speed_table(P: np.ndarray, repeats: int) -> Table:
    from hecmap.model import HECKohonen

    t = Table(
        "Room: training speed (100 epochs) vs scikit-learn GaussianMixture",
        ["method", "nodes", "median s", "per epoch ms (median)", "per epoch ms (p95)",
         "per epoch ms (max)"],
    )  # fmt: skip
    m = HECKohonen(random_state=0)
    m.fit(P)  # warm-up (loads the calibration table)
    walls, epochs = [], []
    converged = 0
    for _ in range(repeats):
        t0 = time.perf_counter()
        m.fit(P)
        walls.append(time.perf_counter() - t0)
        epochs += [h.seconds for h in m.history_ if not h.converged]
        converged += sum(h.converged for h in m.history_)
    hec_s = statistics.median(walls)
    k = m.means_.shape[0]
    ms = 1e3 * np.asarray(epochs)
    t.add("HECKohonen (defaults)", k, hec_s, np.median(ms), np.percentile(ms, 95), ms.max())
    try:
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.mixture import GaussianMixture
    except ImportError:  # pragma: no cover
        t.notes.append("scikit-learn not installed: no GaussianMixture comparison")
        return t

    def gmm() -> Any:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            return GaussianMixture(
                n_components=k, covariance_type="full", max_iter=100, tol=0.0, random_state=0
            ).fit(P)

    g_s = median_time(gmm, repeats=1, warmup=0)  # slow: one run
    t.add("sklearn GaussianMixture(full, max_iter=100, tol=0)", k, g_s, 10.0 * g_s, "", "")
    t.notes.append(
        f"HEC is {g_s / hec_s:.1f}x faster than GaussianMixture (target >= 5x); targets < 0.15 s "
        f"and < 2 ms per epoch; {repeats} runs after a warm-up. Epochs after an exact fixed "
        f"point are not recomputed: {converged} of {100 * repeats} here (not in the per-epoch "
        "columns). The paper took 205 s. The 2-core machine is shared with other jobs."
    )
    return t


def _fr079(data: Path) -> np.ndarray | None:
    path = data / FR079
    if not path.is_file():
        return None
    from hecmap.io import load_log

    return load_log(path).points()


def _scale_tables(P: np.ndarray, quick: bool) -> list[Table]:
    from hecmap.model import HECKohonen

    params = {"random_state": 0, "bin_size": 0.025, "max_nodes": 256}
    big = Table(
        "fr079: 100 epochs on the whole log",
        [
            "points",
            "representatives",
            "nodes",
            "fit s",
            "median epoch s",
            "peak MB (traced)",
            "process max RSS MB",
        ],
    )
    model = HECKohonen(**params)
    t0 = time.perf_counter()
    _, peak = peak_memory(lambda: model.fit(P))
    secs = time.perf_counter() - t0
    reps = model._data.X.shape[0] if model._data is not None else -1
    big.add(
        P.shape[0],
        reps,
        model.means_.shape[0],
        secs,
        statistics.median(h.seconds for h in model.history_),
        peak / 2**20,
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    )
    big.notes.append(
        "HECKohonen(bin_size=0.025, max_nodes=256): 2.5 cm cells are assigned by their centroid; "
        "node means/covariances are exact sums over the raw points, KS and retained points use "
        "raw points. The node cap binds (defaults would want ~N/200 nodes). Targets: < 60 s, "
        "< 2 GB. Time includes the binning; peak traced by tracemalloc (numpy buffers); the RSS is "
        "the whole benchmark process so far (log loading included)."
    )
    growth = Table(
        "fr079: time for 100 epochs vs number of points (random subsets)",
        ["points", "mode", "representatives", "nodes", "fit s", "s per M points"],
    )
    rng = np.random.default_rng(0)
    sizes = [10_000, 30_000, 100_000] if quick else [10_000, 30_000, 100_000, 300_000, 1_000_000]
    for n in [*sizes, P.shape[0]]:
        sub = P[np.sort(rng.choice(P.shape[0], n, replace=False))] if n < P.shape[0] else P
        modes = [("binned", params)]
        if n <= 100_000:
            modes.append(("exact", {"random_state": 0, "max_nodes": 256}))
        for label, kw in modes:
            m = HECKohonen(**kw)
            t0 = time.perf_counter()
            m.fit(sub)
            s = time.perf_counter() - t0
            r = m._data.X.shape[0] if m._data is not None else -1
            growth.add(n, label, r, m.means_.shape[0], s, s / (n / 1e6))
    growth.notes.append(
        "Exact mode grows linearly in points x nodes. Binned mode grows with the occupied cells, "
        "which saturate on a dense log (sub-linear in points)."
    )
    return [big, growth]


def run(quick: bool, data: Path) -> list[Table]:
    P = _room()
    seeds = [0, 1, 2] if quick else [0, 1, 2, 3, 4]
    room, hec_ll, hec_k = _room_table(P, seeds)
    sizes = [25, 50, 100, 260] if quick else [25, 50, 100, 150, 260, 400, 600]
    tables = [room, _euclid_table(P, hec_ll, hec_k, sizes), _speed_table(P, 3 if quick else 9)]
    if quick:
        return tables
    fr = _fr079(data)
    if fr is None:
        note = Table("fr079 scale", ["status"])
        note.add(f"skipped: {data / FR079} not found")
        return [*tables, note]
    return [*tables, *_scale_tables(fr, quick)]


if __name__ == "__main__":
    main_for(run)
