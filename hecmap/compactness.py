"""The Kolmogorov–Smirnov compactness test of a node, with Monte-Carlo calibrated critical values.

A node of the map is *compact* when its points look like one Gaussian: their squared Mahalanobis
distances ``D²`` then follow chi²(d). When the mean and the covariance are estimated from the same
``n`` points (sample mean, unbiased covariance) the law is exact and known (Gnanadesikan &
Kettenring 1972)::

    u = n · D² / (n - 1)²  ~  Beta(d / 2, (n - d - 1) / 2)

:func:`ks_compactness` compares the empirical CDF of ``u`` with that Beta law (``law="beta"``, the
default) or the ``D²`` with chi²(d) (``law="chi2"``) by the KS statistic
``sup |F_n - F|``. The ``n`` distances share the estimated mean and covariance, so they are not
independent and the nominal KS critical values (``scipy.stats.kstwo``) are far too conservative
here: at nominal alpha = 0.05 only ~0.2-0.7 % of truly Gaussian nodes are rejected. The
*calibrated* critical values come from simulating the statistic under the null (Gaussian samples,
stats estimated from the same points): the 5 % values are about 0.79x the nominal ones.

The calibration table (quantiles of ``sqrt(n) · KS`` over a grid of ``n`` and alpha, for d = 1..3
and both laws) is generated once by :func:`build_calibration` and committed as
``hecmap/_ks_calibration.npz``; other dimensions are simulated on first use (fixed seed, cached in
memory). Regenerate the file with ``python -m hecmap.compactness``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, lru_cache
from pathlib import Path

import numpy as np
import numpy.typing as npt
from scipy import special, stats

__all__ = [
    "ALPHA_GRID",
    "LAWS",
    "N_GRID",
    "CompactnessResult",
    "build_calibration",
    "calibration_quantiles",
    "critical_values",
    "grouped_ks",
    "ks_compactness",
    "null_ks_statistics",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

#: Reference laws the distances can be compared with.
LAWS = ("beta", "chi2")
#: Sample sizes of the calibration table (beyond the last, ``sqrt(n)·KS`` is taken as constant).
N_GRID = np.array(
    [5, 6, 7, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48, 64, 80, 96, 128, 160, 192, 256, 320, 384,
     512, 640, 768, 1024],
    dtype=np.int64,
)  # fmt: skip
#: Significance levels of the calibration table (log-spaced; other alphas are interpolated).
ALPHA_GRID = np.geomspace(1e-3, 0.5, 28)
#: Dimensions whose table is committed in ``_ks_calibration.npz``.
TABLE_DIMS = (1, 2, 3)
TABLE_REPS = 4000
TABLE_SEED = 20240611
_TABLE_PATH = Path(__file__).with_name("_ks_calibration.npz")


def _check_law(law: str) -> None:
    if law not in LAWS:
        raise ValueError(f"unknown law {law!r}; valid laws are {', '.join(map(repr, LAWS))}")


def _null_cdf(d2: FloatArray, n: FloatArray | float, d: int, law: str) -> FloatArray:
    """CDF of the reference law at squared distances ``d2`` of samples of size ``n``."""
    if law == "chi2":
        return -np.expm1(-0.5 * d2) if d == 2 else special.chdtr(d, d2)
    n = np.asarray(n, dtype=np.float64)
    u = np.clip(n * d2 / (n - 1.0) ** 2, 0.0, 1.0)
    if d == 2:  # Beta(1, b) has a closed form CDF: 1 - (1 - u)^b
        with np.errstate(divide="ignore"):  # u = 1 gives log1p(-1) = -inf, F = 1: exact
            return -np.expm1(0.5 * (n - 3.0) * np.log1p(-u))
    return special.betainc(0.5 * d, 0.5 * (n - d - 1.0), u)


def null_ks_statistics(
    n: int, d: int, reps: int, law: str = "beta", seed: int | np.random.Generator = 0
) -> FloatArray:
    """KS statistics of ``reps`` Gaussian samples of size ``n`` in ``d`` dimensions (the null).

    Each sample's mean and unbiased covariance are estimated from its own points, exactly as the
    test does, so the dependence between the distances is part of the simulated law.

    Returns
    -------
    (reps,) float64
    """
    _check_law(law)
    if n < d + 2:
        raise ValueError(f"the test needs n >= d + 2 points (n={n}, d={d})")
    rng = np.random.default_rng(seed)
    out = np.empty(reps)
    batch = max(1, 2_000_000 // (n * d))
    i = np.arange(n, dtype=np.float64)
    for start in range(0, reps, batch):
        b = min(batch, reps - start)
        x = rng.standard_normal((b, n, d))
        x -= x.mean(axis=1, keepdims=True)
        cov = np.einsum("bni,bnj->bij", x, x) / (n - 1)
        sol = np.linalg.solve(cov, np.swapaxes(x, 1, 2))  # (b, d, n)
        d2 = np.einsum("bni,bin->bn", x, sol)
        f = np.sort(_null_cdf(d2, float(n), d, law), axis=1)
        out[start : start + b] = np.maximum((i + 1) / n - f, f - i / n).max(axis=1)
    return out


def build_calibration(
    dims: tuple[int, ...] = TABLE_DIMS, reps: int = TABLE_REPS, seed: int = TABLE_SEED
) -> dict[str, FloatArray]:
    """Simulate the calibration table: quantiles of ``sqrt(n)·KS`` at ``1 - ALPHA_GRID``.

    Returns arrays named ``"<law>_d<d>"`` of shape ``(len(N_GRID), len(ALPHA_GRID))`` (rows with
    ``n < d + 2`` are NaN), plus ``n_grid`` and ``alpha_grid``.
    """
    table: dict[str, FloatArray] = {"n_grid": N_GRID.astype(np.float64), "alpha_grid": ALPHA_GRID}
    ss = np.random.SeedSequence(seed)
    for law in LAWS:
        for d in dims:
            q = np.full((N_GRID.size, ALPHA_GRID.size), np.nan)
            for row, n, child in zip(
                range(N_GRID.size), N_GRID, ss.spawn(N_GRID.size), strict=True
            ):
                if n < d + 2:
                    continue
                ks = null_ks_statistics(int(n), d, reps, law, np.random.default_rng(child))
                q[row] = math.sqrt(n) * np.quantile(ks, 1.0 - ALPHA_GRID)
            table[f"{law}_d{d}"] = q
    return table


@cache
def _table(d: int, law: str) -> FloatArray:
    key = f"{law}_d{d}"
    if d in TABLE_DIMS and _TABLE_PATH.is_file():
        with np.load(_TABLE_PATH) as f:
            if key in f.files:
                return np.asarray(f[key])
    # Not committed for this dimension: simulate once (fixed seed, fewer replicates).
    return build_calibration((d,), reps=1000, seed=TABLE_SEED + d)[key]


@lru_cache(maxsize=256)
def calibration_quantiles(d: int, law: str, alpha: float) -> tuple[FloatArray, FloatArray]:
    """The calibrated ``sqrt(n)·KS`` critical values at ``alpha`` over the valid part of N_GRID.

    Interpolated linearly in ``log(alpha)`` between the table's columns.

    Returns
    -------
    n : (m,) float64
        Sample sizes (``n >= d + 2``).
    q : (m,) float64
        ``sqrt(n)`` times the calibrated critical value.
    """
    _check_law(law)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    tab = _table(int(d), law)
    ok = ~np.isnan(tab[:, 0])
    la = np.log(ALPHA_GRID)
    x = float(np.clip(math.log(alpha), la[0], la[-1]))
    q = np.array([np.interp(x, la, row) for row in tab[ok]])
    return N_GRID[ok].astype(np.float64), q


def critical_values(
    n: npt.ArrayLike, d: int, alpha: float = 0.05, *, calibrated: bool = True, law: str = "beta"
) -> FloatArray:
    """KS critical values for samples of sizes ``n`` (reject when the statistic exceeds them).

    ``calibrated=False`` gives the nominal (independent-sample) values of ``scipy.stats.kstwo``.
    Calibrated values are interpolated in ``log n`` from the table; beyond its largest ``n`` the
    asymptotic scaling ``q / sqrt(n)`` is used. Sizes below ``d + 2`` get ``inf`` (never reject).
    """
    _check_law(law)
    n = np.asarray(n, dtype=np.float64)
    out = np.full(n.shape, np.inf)
    ok = n >= d + 2
    if not ok.any():
        return out
    if not calibrated:
        out[ok] = stats.kstwo.isf(alpha, n[ok].astype(np.int64))
        return out
    ng, q = calibration_quantiles(int(d), law, float(alpha))
    out[ok] = np.interp(np.log(n[ok]), np.log(ng), q) / np.sqrt(n[ok])
    return out


@dataclass(frozen=True)
class CompactnessResult:
    """One sample's KS compactness test: ``compact`` is ``statistic <= critical``."""

    statistic: float
    critical: float
    n: int
    compact: bool


def ks_compactness(
    X: npt.ArrayLike,
    alpha: float = 0.05,
    *,
    calibrated: bool = True,
    law: str = "beta",
    eps: float = 0.0,
) -> CompactnessResult:
    """Test whether the points ``X (n, d)`` are compact (one Gaussian), estimating its mean and
    covariance (plus ``eps·I``) from the same points. Fewer than ``d + 2`` points are compact."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[0] == 0:
        raise ValueError(f"X must be a non-empty (n, d) array, got shape {X.shape}")
    stat, crit = grouped_ks(
        X, np.zeros(X.shape[0], dtype=np.intp), 1, alpha=alpha, calibrated=calibrated, law=law,
        eps=eps,
    )  # fmt: skip
    return CompactnessResult(float(stat[0]), float(crit[0]), X.shape[0], bool(stat[0] <= crit[0]))


def grouped_ks(
    X: FloatArray,
    labels: IntArray,
    n_groups: int,
    *,
    alpha: float = 0.05,
    calibrated: bool = True,
    law: str = "beta",
    eps: float = 0.0,
    min_points: int = 0,
) -> tuple[FloatArray, FloatArray]:
    """KS compactness statistics of many groups at once (vectorized, no loop over groups).

    Parameters
    ----------
    X : (M, d) float64
        The points.
    labels : (M,) int
        Group of each point in ``[0, n_groups)``.
    n_groups : int
    alpha, calibrated, law
        As in :func:`critical_values`.
    eps : float
        Added to each group's covariance diagonal (keeps degenerate groups finite).
    min_points : int
        Groups with fewer points (and always fewer than ``d + 2``) get statistic 0.

    Returns
    -------
    statistic : (n_groups,) float64
    critical : (n_groups,) float64
        A group is non-compact when ``statistic > critical``.
    """
    _check_law(law)
    d = X.shape[1]
    labels = np.asarray(labels, dtype=np.intp)
    n = np.bincount(labels, minlength=n_groups).astype(np.float64)
    stat = np.zeros(n_groups)
    crit = critical_values(n, d, alpha, calibrated=calibrated, law=law)
    testable = (n >= max(d + 2, min_points)) & np.isfinite(crit)
    if not testable.any():
        return stat, crit
    keep = testable[labels]
    X, labels = X[keep], labels[keep]
    nn = np.maximum(n, 1.0)
    sums = np.stack([np.bincount(labels, X[:, i], n_groups) for i in range(d)], axis=1)
    mean = sums.astype(np.float64) / nn[:, None]
    diff = X - mean[labels]
    cov = np.zeros((n_groups, d, d))
    for i in range(d):
        for j in range(i, d):
            cov[:, i, j] = cov[:, j, i] = np.bincount(labels, diff[:, i] * diff[:, j], n_groups)
    cov /= np.maximum(n - 1.0, 1.0)[:, None, None]
    cov += eps * np.eye(d)
    cov[~testable] = np.eye(d)
    lam, phi = np.linalg.eigh(cov)  # (batched inv is slow with threaded OpenBLAS)
    inv = np.einsum("kij,kj,klj->kil", phi, 1.0 / np.maximum(lam, 1e-300), phi)
    d2 = np.einsum("mi,mij,mj->m", diff, inv[labels], diff)
    f = _null_cdf(np.maximum(d2, 0.0), n[labels], d, law)
    order = np.argsort(labels + 0.5 * f)  # by group, then by F within the group
    f, lab = f[order], labels[order]
    starts = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    rank = np.arange(f.size) - np.repeat(starts, np.diff(np.r_[starts, f.size]))
    ng = n[lab]
    dev = np.maximum((rank + 1) / ng - f, f - rank / ng)
    stat[lab[starts]] = np.maximum.reduceat(dev, starts)
    return stat, crit


if __name__ == "__main__":  # regenerate the committed table
    np.savez_compressed(_TABLE_PATH, **build_calibration())
    print(f"wrote {_TABLE_PATH}")
