"""Peers not covered by the per-module benchmarks (issue 7, questions 1, 2 and 5).

Question 1, *how many nodes, how well?* — HEC against the density models a user would reach for
instead, on every dataset: MiniSom (a Euclidean SOM; each unit becomes a Gaussian of the training
points it wins), scikit-learn ``GaussianMixture`` (full covariance, K chosen by BIC over a sweep)
and ``BayesianGaussianMixture`` (Dirichlet-process prior, effective K = components holding at least
0.5 % of the weight). Every model is scored by the same functions,
:func:`hecmap.metrics.heldout_loglik` and :func:`hecmap.metrics.contour_calibration`, on points the
model never saw (the odd-numbered scans; training on the even ones).

Question 2, *how small?* — the map file against 5 and 10 cm certainty grids and the raw points on
every dataset (``bench_map`` covers the bundled rooms against their floor plans).

Question 5, *place recognition against a scan matcher from PyPI* — ``karto-scanmatcher`` (the
correlative scan matcher of OpenKarto, Python bindings) against :func:`hecmap.localize.localize`
on the HEC map, on the same scans with the same starting offsets. Karto matches a range scan
against reference range scans: the map's training scans and each test scan are given to it as
range scans binned at 0.25° around their poses (every point kept, to within a few mm).

Datasets: the bundled environments (``room``, ``floor``), intel-lab and fr079 with emulated sonar
(fr079 thinned to every 8th scan with ``--quick``), and the Crazyflie ToF ring (``rice.bag``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from benchmarks._common import Table, main_for
from hecmap.nodes import Nodes

FloatArray = npt.NDArray[np.float64]

CONFIDENCE = 0.9
SEED = 0
#: With ``--quick`` only these datasets run (CI-sized); the full run covers all of them.
QUICK_SETS = ("room", "intel-lab")
#: Half-widths (m) of Karto's translation search: one covering the 0.5 m offsets, one narrower.
KARTO_WINDOWS = (0.6, 0.3)


# --- datasets -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Dataset:
    """A log split into map-building (even scans) and held-out (odd scans) halves."""

    name: str
    log: Any  # hecmap.log.SonarLog
    train_mask: npt.NDArray[np.bool_]

    @property
    def train(self) -> FloatArray:
        return self.log.points(self.train_mask)

    @property
    def test(self) -> FloatArray:
        return self.log.points(~self.train_mask)


def _real_logs(data: Path, quick: bool) -> Iterator[tuple[str, Callable[[], Any] | None, str]]:
    """(name, loader or None, why missing) for each real log under ``data``."""
    from hecmap.io import load_log
    from hecmap.sonar import emulate_sonar

    def laser(path: Path, every: int) -> Callable[[], Any]:
        def load() -> Any:
            log = load_log(path)
            if every > 1:
                log = log.subset(log.scan % every == 0)
            return emulate_sonar(log)

        return load

    for name, rel, every in (
        ("intel-lab (sonar emulated)", "intel-lab/intel-corrected.log", 1),
        ("fr079 (sonar emulated)", "fr079/freiburg-079-corrected.log", 8 if quick else 1),
    ):
        path = data / rel
        yield name, (laser(path, every) if path.is_file() else None), f"{path} not found"
    bag = data / "crazyflie-multiranger" / "rice.bag"
    drone = (lambda: load_log(bag)) if bag.is_file() else None
    yield "crazyflie ToF ring", drone, f"{bag} not found"


def datasets(quick: bool, data: Path) -> tuple[list[Dataset], list[str]]:
    """The datasets, and a note for each one that could not be loaded."""
    from hecmap.data import bundled
    from hecmap.io import load_log

    found: list[Dataset] = []
    missing: list[str] = []
    loaders: list[tuple[str, Callable[[], Any] | None, str]] = [
        (name, (lambda p=path: load_log(p)), "") for name, path in sorted(bundled().items())
    ]
    loaders += list(_real_logs(data, quick))
    for name, load, why in loaders:
        if load is None:
            missing.append(f"{name}: skipped ({why})")
            continue
        try:
            log = load()
        except Exception as exc:  # one unreadable log must not sink the other datasets
            missing.append(f"{name}: skipped ({type(exc).__name__}: {exc})")
            continue
        rank = np.unique(log.scan, return_inverse=True)[1]  # ordinal of each reading's scan
        found.append(Dataset(name, log, (rank % 2) == 0))
    return found, missing


# --- question 1: node count and quality against density-model peers -----------------------------


def _mixture_from_labels(
    points: FloatArray, labels: npt.NDArray[np.int64], centres: FloatArray, eps: float
) -> Nodes:
    """Each centre's Gaussian: the mean and covariance of the points it wins (+ ``eps`` I).

    Centres winning fewer than 3 points are dead units and dropped.
    """
    k, d = centres.shape
    counts = np.bincount(labels, minlength=k)
    sums = np.zeros((k, d))
    np.add.at(sums, labels, points)
    live = counts >= 3
    means = sums[live] / counts[live, None]
    centred = points - (sums / np.maximum(counts, 1)[:, None])[labels]
    outer = np.einsum("ni,nj->nij", centred, centred)
    scatter = np.zeros((k, d, d))
    np.add.at(scatter, labels, outer)
    covs = scatter[live] / (counts[live, None, None] - 1) + eps * np.eye(d)
    return Nodes(means, covs, counts[live].astype(np.int64))


def _nearest(points: FloatArray, centres: FloatArray) -> npt.NDArray[np.int64]:
    from scipy.spatial import cKDTree

    return cKDTree(centres).query(points)[1].astype(np.int64)


def _minisom(train: FloatArray, side: int, epochs: int) -> Nodes:
    """A ``side x side`` MiniSom, ``epochs`` passes over the data, then one Gaussian per unit."""
    from minisom import MiniSom

    lo, hi = train.min(axis=0), train.max(axis=0)
    scale = float((hi - lo).max()) or 1.0
    unit = (train - lo) / scale  # MiniSom's default sigma / learning rate assume unit-scale data
    som = MiniSom(side, side, 2, sigma=max(1.0, side / 4), learning_rate=0.5, random_seed=SEED)
    som.pca_weights_init(unit)
    som.train(unit, epochs * len(unit), random_order=True)
    centres = som.get_weights().reshape(-1, 2) * scale + lo
    return _mixture_from_labels(train, _nearest(train, centres), centres, eps=1e-4)


def _gmm(train: FloatArray, k: int) -> Any:
    from sklearn.mixture import GaussianMixture

    return GaussianMixture(k, covariance_type="full", random_state=SEED, reg_covar=1e-4).fit(train)


def _gmm_by_bic(train: FloatArray, ks: list[int]) -> tuple[Nodes, int, list[float]]:
    """Fit a full-covariance GMM for each K in ``ks``; keep the one with the lowest BIC."""
    fits = [_gmm(train, k) for k in ks]
    bics = [float(g.bic(train)) for g in fits]
    best = fits[int(np.argmin(bics))]
    return _from_sklearn(best, len(train)), int(best.n_components), bics


def _bgmm(train: FloatArray, k_max: int) -> Nodes:
    from sklearn.mixture import BayesianGaussianMixture

    b = BayesianGaussianMixture(
        n_components=k_max,
        covariance_type="full",
        weight_concentration_prior_type="dirichlet_process",
        max_iter=200,
        random_state=SEED,
        reg_covar=1e-4,
    ).fit(train)
    return _from_sklearn(b, len(train), min_weight=0.005)


def _from_sklearn(g: Any, n: int, min_weight: float = 0.0) -> Nodes:
    keep = g.weights_ > min_weight
    counts = np.maximum(np.rint(g.weights_[keep] * n), 1).astype(np.int64)
    return Nodes(g.means_[keep], g.covariances_[keep], counts)


def _timed(fn: Callable[[], Any], repeats: int) -> tuple[Any, float]:
    """Result of the last of ``repeats`` runs and their median wall time."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, float(np.median(times))


def _quality(model: Any, test: FloatArray) -> tuple[float, float]:
    """Held-out log-likelihood per point, and |observed - 0.9| of the 0.9 contour's coverage."""
    from hecmap.metrics import contour_calibration, heldout_loglik

    ll = float(heldout_loglik(model, test))
    cal = contour_calibration(model, test, ps=(CONFIDENCE,))
    observed = float(cal[CONFIDENCE]) if CONFIDENCE in cal else float(next(iter(cal.values())))
    return ll, abs(observed - CONFIDENCE)


def question_1(sets: list[Dataset], quick: bool) -> Table:
    from hecmap.model import HECKohonen

    table = Table(
        title="Q1 · How many nodes, how well? HEC vs MiniSom, GaussianMixture (BIC), "
        "BayesianGaussianMixture",
        columns=[
            "dataset",
            "train pts",
            "method",
            "nodes",
            "held-out loglik/pt",
            "|cover(0.9) - 0.9|",
            "seconds",
            "x HEC time",
        ],
    )
    repeats = 1 if quick else 3
    sides = [10] if quick else [5, 10, 20, 30]
    som_epochs = 2 if quick else 10
    max_train = 1500 if quick else None  # CI-sized; the full run uses every training point
    k_max = 20 if quick else 100
    for ds in sets:
        if quick and not ds.name.startswith(QUICK_SETS):
            continue
        train, test = ds.train, ds.test
        if max_train is not None and len(train) > max_train:
            train = train[:: math.ceil(len(train) / max_train)]
            test = test[:: math.ceil(len(test) / max_train)]
        hec, t_hec = _timed(lambda tr=train: HECKohonen(random_state=SEED).fit(tr), repeats)
        k_hec = len(hec.means_)
        rows: list[tuple[str, Any, float, Any]] = [("HEC (hecmap)", hec, t_hec, k_hec)]
        for side in sides:
            som, t = _timed(lambda s=side, tr=train: _minisom(tr, s, som_epochs), 1)
            rows.append((f"MiniSom {side}x{side}", som, t, f"{som.n_nodes} live / {side**2}"))
        ks = [5, 10, 20] if quick else sorted({5, 10, 15, 20, 30, 40, 60, 80} | {k_hec})
        (gmm, k_bic, _), t = _timed(lambda tr=train, ks=ks: _gmm_by_bic(tr, ks), 1)
        rows.append((f"GaussianMixture, K by BIC over {ks}", gmm, t, k_bic))
        bg, t = _timed(lambda tr=train, k=k_max: _bgmm(tr, k), 1)
        rows.append((f"BayesianGaussianMixture (DP, {k_max} max)", bg, t, bg.n_nodes))
        for method, model, seconds, nodes in rows:
            ll, cal = _quality(model, test)
            table.add(ds.name, len(train), method, nodes, ll, cal, seconds, seconds / t_hec)
    table.notes += [
        "Trained on the even-numbered scans, scored on the odd ones. Log-likelihood per point in "
        "nats (higher is better) under each model's Gaussian mixture weighted by point counts; "
        "coverage = share of held-out points inside their node's 0.9 contour (0 is perfect).",
        f"HEC times are medians of {repeats} runs, the peers' single runs (each takes seconds to "
        "minutes); the GMM BIC time is the whole sweep (a user must run it to pick K).",
        f"MiniSom: {som_epochs} passes of single-sample updates over the data, PCA initialised, "
        "coordinates scaled to the unit box; units winning < 3 points are dead and dropped.",
    ]
    return table


# --- question 2: map bytes on every dataset ---------------------------------------------------


def question_2(sets: list[Dataset]) -> Table:
    """HEC map file vs certainty grids (5 and 10 cm) vs the raw points, on every real log.

    ``bench_map`` answers this for the bundled environments (its size table), so they are not
    measured twice here; this table adds the real logs. Each map is trained on all of the
    dataset's points.
    """
    from hecmap.data import bundled
    from hecmap.grid import CertaintyGrid
    from hecmap.metrics import map_bytes
    from hecmap.model import HECKohonen

    sets = [ds for ds in sets if ds.name not in bundled()]

    table = Table(
        title="Q2 · How small? HEC map file vs certainty grids vs raw points (bytes)",
        columns=[
            "dataset",
            "points",
            "nodes",
            "raw points",
            "map file",
            "map, nodes only",
            "grid 5 cm",
            "grid 10 cm",
            "grid 5 cm / map",
            "grid 5 cm / nodes only",
        ],
    )
    for ds in sets:
        pts = ds.log.points()
        model = HECKohonen(random_state=SEED).fit(pts)
        whole, nodes_only = map_bytes(model), map_bytes(model, retained=False)
        g5 = CertaintyGrid.from_log(ds.log, resolution=0.05).nbytes
        g10 = CertaintyGrid.from_log(ds.log, resolution=0.10).nbytes
        table.add(
            ds.name,
            len(pts),
            len(model.means_),
            int(pts.nbytes),
            whole,
            nodes_only,
            g5,
            g10,
            g5 / whole,
            g5 / nodes_only,
        )
    table.notes += [
        "raw points: float64 x, y. Map file: hecmap.io.mapfile as saved (float64 nodes, header, "
        "and the retained points `update` needs); nodes only: the same file without retained "
        "points. Grids: CertaintyGrid.from_log (float32 log-odds per cell) over the log's extent.",
    ]
    for col, what in ((8, "whole map file"), (9, "nodes-only file")):
        hits = [r[0] for r in table.rows if r[col] >= 100]
        table.notes.append(
            f"{what} >= 100x smaller than the 5 cm grid (issue 3's target for the room): "
            + (", ".join(hits) if hits else "none")
        )
    return table


# --- question 5: place recognition against a PyPI scan matcher ---------------------------------


class KartoMatcher:
    """OpenKarto's correlative scan matcher over reference scans of the map's training data.

    ``search`` is the half-width (m) of the translation window searched around the guess.
    """

    BIN = math.radians(0.25)

    def __init__(self, log: Any, window: int, max_range: float, search: float = 0.6) -> None:
        import karto_scanmatcher as k

        self.k = k
        self.max_range = max_range
        n_bins = round(2 * math.pi / self.BIN)
        self.config = k.LaserScanConfig(
            -math.pi, -math.pi + (n_bins - 1) * self.BIN, self.BIN, 0.01, max_range, max_range, "s"
        )
        self.n_bins = n_bins
        cfg = k.ScanMatcherConfig()
        cfg.search_size = 2 * search  # Karto's search_size is the full side of the window
        cfg.resolution = 0.02
        cfg.coarse_search_angle_offset = math.radians(12.0)  # covers the 10° offsets
        cfg.coarse_angle_resolution = math.radians(1.0)
        cfg.fine_search_angle_resolution = math.radians(0.125)
        cfg.range_threshold = max_range
        self.matcher = k.Wrapper(cfg)
        from hecmap.log import scan_from_log

        ref_log = log
        scans = np.unique(ref_log.scan)
        self.refs, poses = [], []
        for i, s in enumerate(range(0, len(scans), window)):
            scan = scan_from_log(ref_log, s, window)
            if len(scan.points) == 0:
                continue
            self.refs.append(self._scan(scan.points, scan.pose, i))
            poses.append(scan.pose[:2])
        self.ref_xy = np.asarray(poses)

    def _scan(self, points: FloatArray, pose: FloatArray, num: int) -> Any:
        """A Karto range scan at ``pose`` whose readings reproduce ``points`` (robot frame)."""
        ang = np.arctan2(points[:, 1], points[:, 0])
        rng = np.hypot(points[:, 0], points[:, 1])
        b = np.clip(np.floor((ang + math.pi) / self.BIN + 0.5).astype(int), 0, self.n_bins - 1)
        ranges = np.full(self.n_bins, np.inf)
        np.minimum.at(ranges, b, rng)
        ranges[~np.isfinite(ranges) | (ranges >= self.max_range)] = 0.0  # "no reading"
        p = self.k.Pose2(float(pose[0]), float(pose[1]), float(pose[2]))
        return self.k.LocalizedRangeScan(self.config, ranges.tolist(), p, p, num, 0.0)

    def match(self, points: FloatArray, guess: FloatArray) -> FloatArray:
        """Best pose of ``points`` near ``guess``, against the reference scans within reach."""
        near = np.linalg.norm(self.ref_xy - guess[:2], axis=1) < self.max_range + 1.0
        refs = [r for r, keep in zip(self.refs, near, strict=True) if keep] or self.refs
        result = self.matcher.match_scan(self._scan(points, guess, 10**6), refs, False, True)
        b = result.best_pose
        return np.array([b.x, b.y, b.yaw])


def question_5(quick: bool, data: Path) -> Table:
    """Karto vs HEC on LOC's cases: same maps, scans, windows and offsets as ``bench_localize``."""
    from benchmarks import bench_localize as loc
    from hecmap.data import bundled
    from hecmap.io import load_log

    table = Table(
        title="Q5 · Place recognition: HEC hill climb vs OpenKarto's correlative scan matcher "
        "(karto-scanmatcher, PyPI), same scans and starting offsets",
        columns=[
            "dataset",
            "scans",
            "window",
            "method",
            "success (0.25 m, 5°)",
            "success (0.10 m, 2°)",
            "median err (m)",
            "median err (°)",
            "median ms",
            "x HEC time",
        ],
    )
    count = 12 if quick else 60
    named = sorted(bundled().items())
    if quick:
        named = [(n, p) for n, p in named if n == "room"]
    cases = [loc.build_case(load_log(p), n) for n, p in named]
    if not quick:  # the real logs (intel-lab, the drone) in the full run only
        cases += [loc.build_case(load_log(p), n) for n, p in loc.real_logs(data)]
    for case in cases:
        scans = loc.test_scans(case, case.default_window, count)
        offs = loc.offsets(len(scans), 0.5, 10.0, seed=1)  # bench_localize's local-table offsets
        if not scans:
            continue
        hec = loc.run_localizer(case.scorers["hec"], scans, offs)
        max_range = float(min(case.map_log.max_range, 10.0))
        (lxy, ldeg), (txy, tdeg) = loc.TOL_LOOSE, loc.TOL_TIGHT
        table.add(
            case.name,
            len(scans),
            case.default_window,
            f"HEC (hecmap.localize, {case.n_nodes} nodes)",
            hec.ok_loose,
            hec.ok_tight,
            hec.med_xy,
            hec.med_deg,
            hec.med_ms,
            1.0,
        )
        for search in KARTO_WINDOWS:
            karto = KartoMatcher(case.map_log, case.default_window, max_range, search)
            errs, times = [], []
            for sc, off in zip(scans, offs, strict=True):
                t0 = time.perf_counter()
                pose = karto.match(np.asarray(sc.points), sc.pose + off)
                times.append(time.perf_counter() - t0)
                errs.append(loc.errors(pose, sc.pose))
            e = np.asarray(errs)
            ms = 1e3 * float(np.median(times))
            table.add(
                case.name,
                len(scans),
                case.default_window,
                f"karto, ±{search:g} m window",
                float(np.mean((e[:, 0] <= lxy) & (e[:, 1] <= ldeg))),
                float(np.mean((e[:, 0] <= txy) & (e[:, 1] <= tdeg))),
                float(np.median(e[:, 0])),
                float(np.median(e[:, 1])),
                ms,
                ms / hec.med_ms,
            )
    table.notes += [
        "Cases from benchmarks.bench_localize: map from the even-numbered ring readings, test "
        "scans = windows of odd-numbered readings (robot frame of the first), guesses = truth + "
        "the same random offsets (disc of 0.5 m, ±10°) as its local table.",
        "Karto: search window ±0.6 m (covering the offsets) or ±0.3 m, and ±12°, around the guess; "
        "2 cm "
        "correlation grid, 1° coarse then 0.125° fine angles, no penalty for moving away from the "
        "guess; reference scans = the map's readings in windows of the same size, those whose "
        "pose is within sensor range of the guess. Scans are handed to Karto as range scans "
        "binned at 0.25° around their pose. HEC times exclude building its scorer (once per "
        "map); Karto's include building its correlation grid, which it does on every match.",
    ]
    return table


def run(quick: bool, data: Path) -> list[Table]:
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from threadpoolctl import threadpool_limits

    sets, missing = datasets(quick, data)
    # One BLAS/OpenMP thread for every method alike: on a loaded 2-core machine scikit-learn's
    # default thread pools oversubscribe and run ~10x slower, which would flatter HEC.
    with warnings.catch_warnings(), threadpool_limits(1):
        warnings.simplefilter("ignore", ConvergenceWarning)  # peers may stop at max_iter
        small = [d for d in sets if not quick or d.name.startswith(QUICK_SETS)]
        tables = [question_1(sets, quick), question_2(small), question_5(quick, data)]
    tables[0].notes.append("All methods timed with one BLAS/OpenMP thread (threadpoolctl).")
    for t in tables:
        t.notes += missing
    return tables


if __name__ == "__main__":
    main_for(run)
