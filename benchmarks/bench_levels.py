"""Levels of detail from one fit (issue 12): size, speed, calibration, and nodes vs likelihood.

Every dataset is split by scan: the map is trained on the even-numbered scans and judged on the
odd ones (held out). Datasets: the bundled ``room`` and ``floor``, intel-lab and fr079 with
emulated sonar (fr079 thinned to every 8th scan with ``--quick``), the Crazyflie ToF ring.

1. *Levels*: nodes per level, and times in one run: level 0's 100 epochs, the finer levels, the
   whole fit, and ``GaussianMixture`` fitted with the finest level's K. Level 0 of the room for
   seeds 0-9 (the paper's "fewer than 26").
2. *Calibration*: the share of held-out points inside the p-contours (inside any node's contour
   of the level, :func:`hecmap.metrics.contour_calibration`) for p = 0.5 ... 0.99, with the
   chi-square radius and with the level's calibrated radius.
3. *Size*: the map file (all levels, with and without the retained points), each level's nodes
   as float64, a raw 5 cm certainty grid, and that grid as a Nav2-style trinary PNG (free 254,
   occupied 0, unknown 205; what ROS ``map_saver`` stores), encoded by Pillow.
4. *Nodes vs held-out log-likelihood*: HEC's levels and a ``ks_min_points`` sweep, each against
   ``GaussianMixture`` at the same K, ``EuclideanKohonen`` and MiniSom at about the same K. Also
   drawn as an SVG, ``docs/levels_loglik.svg``.

Run: ``python -m benchmarks.bench_levels [--quick]``.
"""

from __future__ import annotations

import io
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from benchmarks._common import ROOT, Table, main_for
from benchmarks.bench_peers import Dataset, _gmm, _minisom, datasets

FloatArray = npt.NDArray[np.float64]
PS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
SEED = 0
SVG = ROOT / "docs" / "levels_loglik.svg"


def loglik(nodes: Any, X: FloatArray, chunk: int = 4096) -> float:
    """Mean held-out log-likelihood per point of ``X`` under ``nodes`` read as a mixture."""
    from scipy.special import logsumexp

    from hecmap.nodes import as_nodes

    n = as_nodes(nodes) if not hasattr(nodes, "means_") else _as_nodes(nodes)
    logw = np.log(np.maximum(n.weights, 1e-300))
    const = logw - 0.5 * (n.log_det + n.dim * math.log(2 * math.pi))
    out = [
        logsumexp(const[None, :] - 0.5 * n.mahalanobis(X[s : s + chunk]), axis=1)
        for s in range(0, X.shape[0], chunk)
    ]
    return float(np.mean(np.concatenate(out)))


def _as_nodes(model: Any) -> Any:
    from hecmap.nodes import Nodes

    return Nodes(model.means_, model.covariances_, model.counts_)


_FITTED: dict[str, Any] = {}


def _fitted(ds: Dataset) -> Any:
    """The default map of a dataset's training half, fitted once per run."""
    from hecmap.model import HECKohonen

    if ds.name not in _FITTED:
        _FITTED[ds.name] = HECKohonen(random_state=SEED).fit(ds.train)
    return _FITTED[ds.name]


def levels_table(sets: Sequence[Dataset], quick: bool) -> Table:
    from hecmap.model import HECKohonen

    t = Table(
        "Levels from one fit: nodes per level and times in one run (seconds)",
        ["dataset", "train points", "nodes per level", "level 0 (100 epochs)", "finer levels",
         "whole fit", "GaussianMixture, finest K", "GMM / whole fit"],
    )  # fmt: skip
    for ds in sets:
        X = ds.train
        t0 = time.perf_counter()
        m = HECKohonen(random_state=SEED).fit(X)
        assert m.levels_  # built on first use: part of the fit
        whole = time.perf_counter() - t0
        _FITTED[ds.name] = m
        level0 = sum(h.seconds for h in m.history_)
        k = m.levels_[-1].n_nodes
        gmm_s = math.nan
        if k <= 450 and (ds.name == "room" or not quick):
            t0 = time.perf_counter()
            _gmm(X, k)
            gmm_s = time.perf_counter() - t0
        t.add(
            ds.name,
            len(X),
            "/".join(str(lv.n_nodes) for lv in m.levels_),
            round(level0, 3),
            round(whole - level0, 3),
            round(whole, 3),
            round(gmm_s, 2) if math.isfinite(gmm_s) else f"not run (K = {k})",
            round(gmm_s / whole, 1) if math.isfinite(gmm_s) else "n/a",
        )
    t.notes.append(
        "Targets (room, one run): level 0's 100 epochs < 0.15 s; whole fit < 0.5 s and >= 5x "
        "faster than GaussianMixture with the finest level's K. Wall times on a shared 2-core "
        "machine: noisy. GaussianMixture runs up to K = 450 (minutes per fit beyond), with "
        "--quick on the room only."
    )
    room = next((ds for ds in sets if ds.name == "room"), None)
    if room is not None:
        pts = room.log.points()
        counts = [HECKohonen(random_state=s).fit(pts).means_.shape[0] for s in range(10)]
        t.notes.append(
            f"Level 0 of the whole room log, seeds 0-9: {counts} nodes (target <= 26 each: "
            f"{'met' if max(counts) <= 26 else 'missed'})."
        )
    return t


def calibration_table(sets: Sequence[Dataset]) -> Table:
    from hecmap.metrics import contour_calibration

    def inside_share(nodes: Any, X: FloatArray, ps: Any, calibrated: bool = True) -> Any:
        share = contour_calibration(nodes, X, [float(p) for p in ps], calibrated=calibrated)
        return np.array([share[float(p)] for p in ps])

    t = Table(
        "Calibration: share of held-out points inside the p-contours, chi-square / calibrated",
        ["dataset", "level", "nodes", *[f"p={p}" for p in PS], "max |share - p|"],
    )
    ps = np.array(PS)
    worst = 0.0
    for ds in sets:
        m = _fitted(ds)
        held = ds.test
        for i, lv in enumerate(m.levels_):
            chi = inside_share(lv, held, ps, calibrated=False)
            cal = inside_share(lv, held, ps)
            dev_chi, dev_cal = np.abs(chi - ps).max(), np.abs(cal - ps).max()
            worst = max(worst, float(dev_cal))
            t.add(
                ds.name,
                i,
                lv.n_nodes,
                *[f"{a:.3f} / {b:.3f}" for a, b in zip(chi, cal, strict=True)],
                f"{dev_chi:.3f} / {dev_cal:.3f}",
            )
    t.notes.append(
        "Inside = inside any node's p-contour of the level (the union of the drawn ellipses). "
        "Calibrated: one radius per level and p, the p-quantile of the training points' "
        "distances to the nearest node, the own node's taken leave-one-out. Target: "
        f"|share - p| <= 0.02 everywhere; worst calibrated here {worst:.3f}."
    )
    return t


def nav2_png_bytes(grid: Any) -> int:
    """Bytes of ``grid`` as a Nav2 trinary PNG: occupied 0 (p > 0.65), free 254 (p < 0.196),
    unknown 205, rows flipped (origin at the lower left), as ``map_saver`` writes it."""
    from PIL import Image

    prob = 1.0 / (1.0 + np.exp(-np.asarray(grid.log_odds, dtype=np.float64)))
    img = np.full(prob.shape, 205, dtype=np.uint8)
    img[prob > 0.65] = 0
    img[prob < 0.196] = 254
    img[np.asarray(grid.log_odds) == 0] = 205
    buf = io.BytesIO()
    Image.fromarray(img[::-1]).save(buf, format="PNG", optimize=True)
    return len(buf.getvalue())


def size_table(sets: Sequence[Dataset]) -> Table:
    from hecmap.grid import CertaintyGrid
    from hecmap.metrics import map_bytes

    t = Table(
        "Map size per level (bytes)",
        ["dataset", "map file", "map file, nodes only", "level 0 nodes", "level 1 nodes",
         "level 2 nodes", "grid 5 cm (raw)", "grid 5 cm, Nav2 PNG", "PNG / level 0"],
    )  # fmt: skip
    for ds in sets:
        m = _fitted(ds)
        per = [lv.n_nodes * (2 + 4 + 1) * 8 for lv in m.levels_]
        per += ["-"] * (3 - len(per))
        train_log = ds.log.subset(ds.train_mask)
        grid = CertaintyGrid.from_log(train_log, resolution=0.05)
        png = nav2_png_bytes(grid)
        t.add(
            ds.name,
            map_bytes(m),
            map_bytes(m, retained=False),
            *per[:3],
            grid.nbytes,
            png,
            round(png / per[0], 1),
        )
    t.notes.append(
        "Level nodes: float64 means, covariances and counts (7 numbers per 2-D node). The map "
        "file stores every level, their parents and calibrations, zlib-compressed; nodes only = "
        "without the retained points update() uses. Grid: CertaintyGrid of the same readings."
    )
    return t


def loglik_table(sets: Sequence[Dataset], quick: bool) -> tuple[Table, dict[str, list]]:
    from hecmap.model import EuclideanKohonen, HECKohonen

    t = Table(
        "Nodes vs held-out log-likelihood (nats per point; even scans train, odd test)",
        ["dataset", "HEC map", "K", "HEC", "GaussianMixture (same K)", "EuclideanKohonen (K)",
         "MiniSom (side² ≈ K)"],
    )  # fmt: skip
    sweep = (400, 60) if quick else (800, 400, 200, 100, 60, 30)
    gmm_max = 150 if quick else 300
    curves: dict[str, list] = {}
    for ds in sets:
        X, H = ds.train, ds.test
        rows: list[tuple[str, int, float, float, float, float]] = []
        fits = [("levels", _fitted(ds))]
        fits += [
            (f"ks_min_points={k}", HECKohonen(random_state=SEED, ks_min_points=k, levels=(),
                                              detail_points=None).fit(X))
            for k in sweep
        ]  # fmt: skip
        for label, m in fits:
            levels = m.levels_ if label == "levels" else m.levels_[:1]
            for i, lv in enumerate(levels):
                k = lv.n_nodes
                name = f"level {i}" if label == "levels" else label
                gmm = loglik(_from_gmm(_gmm(X, k), len(X)), H) if k <= gmm_max else math.nan
                ek = loglik(EuclideanKohonen(n_nodes=k, random_state=SEED).fit(X), H)
                side = max(2, round(math.sqrt(k)))
                som = loglik(_minisom(X, side, 1 if quick else 3), H)
                rows.append((name, k, loglik(lv, H), gmm, ek, som))
        for name, k, hec, gmm, ek, som in rows:
            t.add(
                ds.name, name, k, round(hec, 3),
                round(gmm, 3) if math.isfinite(gmm) else f"skipped (K > {gmm_max})",
                round(ek, 3), round(som, 3),
            )  # fmt: skip
        curves[ds.name] = rows
    t.notes.append(
        "Each map read as a Gaussian mixture with weights proportional to its counts. "
        f"GaussianMixture (full covariance, reg_covar 1e-4) is skipped above K = {gmm_max} "
        "(minutes per fit on the larger logs). MiniSom: one (quick) or three passes, units "
        "become the Gaussians of the points they win (dead units dropped)."
    )
    return t, curves


def _from_gmm(g: Any, n: int) -> Any:
    from hecmap.nodes import Nodes

    return Nodes(g.means_, g.covariances_, np.maximum(np.rint(g.weights_ * n), 1))


def draw_svg(curves: dict[str, list], path: Path) -> None:
    """Held-out log-likelihood against nodes, one panel per dataset, as an SVG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(curves)
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.0), squeeze=False)
    for ax, (name, rows) in zip(axes[0], curves.items(), strict=True):
        lv = [r for r in rows if r[0].startswith("level")]
        sw = sorted((r for r in rows if not r[0].startswith("level")), key=lambda r: r[1])
        allr = sorted(rows, key=lambda r: r[1])
        ax.plot([r[1] for r in lv], [r[2] for r in lv], "o-", color="C0", label="HEC levels")
        ax.plot([r[1] for r in sw], [r[2] for r in sw], "s--", color="C0", alpha=0.6,
                label="HEC ks_min_points sweep")  # fmt: skip
        g = [r for r in allr if math.isfinite(r[3])]
        ax.plot([r[1] for r in g], [r[3] for r in g], "^-", color="C1", label="GaussianMixture")
        ax.plot([r[1] for r in allr], [r[4] for r in allr], "v-", color="C2",
                label="EuclideanKohonen")  # fmt: skip
        ax.plot([r[1] for r in allr], [r[5] for r in allr], "x-", color="C3", label="MiniSom")
        ax.set_xscale("log")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("nodes K")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("held-out log-likelihood (nats/pt)")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="svg", metadata={"Date": None})
    plt.close(fig)


#: With ``--quick`` (the 240 s quick suite) these datasets only; the full run has all five.
QUICK_SETS = ("room", "intel-lab (sonar emulated)", "crazyflie ToF ring")


def run(quick: bool, data: Path, svg: Path | None = SVG) -> list[Table]:
    sets, missing = datasets(quick, data)
    if quick:
        missing.append("--quick: " + ", ".join(QUICK_SETS) + " only (the full run has all five)")
        sets = [ds for ds in sets if ds.name in QUICK_SETS]
    tables = [levels_table(sets, quick), calibration_table(sets), size_table(sets)]
    t, curves = loglik_table(sets, quick)
    if svg is not None:
        draw_svg(curves, svg)
        t.notes.append(f"Drawn as {svg.relative_to(ROOT) if svg.is_relative_to(ROOT) else svg}.")
    tables.append(t)
    for table in tables:
        table.notes += missing
    return tables


if __name__ == "__main__":
    main_for(run)
