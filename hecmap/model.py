"""The HEC Kohonen network: a self-organizing map of Gaussian nodes that grows by mitosis.

After Janet et al., "Self-Organizing Geometric Certainty Maps", with the hyperellipsoidal
clustering (HEC) of Mao & Jain (1996). Each node ``k`` is a Gaussian (mean ``m_k``, covariance
``C_k``). One *epoch* over the points ``X (N, d)``:

1. **Whitening.** ``W_k = Λ_k^-1/2 Φ_k^T`` from the eigen-decomposition of ``C_k`` (which already
   holds the ``eps·I`` regularizer, so it is always positive definite), through the one
   decomposition :func:`hecmap.nodes.principal_axes` (the frames ``nodes_`` exposes).
2. **Regularized distance** (paper eqs. 1-6)::

       D_k(x) = (1 - rho)·|W_k (x - m_k)|² + rho·|x - m_k|²

   ``rho`` starts at 1 (plain Euclidean: the net first spreads like a classic Kohonen map) and
   drops by ``rho_step`` per epoch down to ``rho_min`` (0: pure Mahalanobis, the nodes take the
   shape of the data). Winners ``argmin_k D_k(x)``, per-node total error ``sum D_winner``.
3. **Batch update.** Each node moves to the mean/covariance of the points it won, pooled with the
   points won by the nodes that count it among their ``neighbours`` (its 4 nearest nodes by mean)
   at weight ``beta_t = neighbour_rate · (1 - t / neighbourhood_epochs)`` (the neighbourhood
   shrinks linearly to none by epoch ``neighbourhood_epochs``). The step is ``learning_rate``
   (1: the batch-SOM / hard-EM fixed point, which converges in few epochs).
4. **Compactness & mitosis.** Each mature node with enough points is KS-tested
   (:mod:`hecmap.compactness`) on a random subsample of at most ``ks_max_points`` of its points;
   a non-compact node divides into two daughters at ``m ± r·sqrt(λ1 - λ2)·e1`` (the foci of its
   ``r``-contour ellipse). For ``maturity`` epochs the daughters compete only for the parent's
   points (and no other point may win them); then they are ordinary nodes.
5. **Pruning.** Once the neighbourhood is gone, mature nodes that won fewer than
   ``prune_below`` points are removed (``prune_below=1``: the paper's "never win").

Choices worth knowing (measured in ``benchmarks/bench_model.py``):

* The learning rate is 1 (batch / hard-EM updates) and a neighbour moves at ``neighbour_rate``
  (0.5 at epoch 0, linearly to 0 at epoch 16) of the winner's step; neighbours are the 4 nearest
  nodes by mean, recomputed each epoch.
* Node size. Sonar clusters are never exactly Gaussian, so the calibrated test splits nodes until
  they are too small to be shown non-Gaussian; ``ks_min_points`` (200) sets that size. A node
  whose division fails twice (a daughter pruned soon after maturing) is no longer tested.
* An epoch that changes nothing is an exact fixed point: the next ones are not recomputed
  (``EpochStats.converged``).
* Scale. Distances go through a quadratic-feature matrix product (``(N, P) @ (P, K)``), chunked
  so memory stays ``O(chunk_size · K)``; the KS test sees at most ``ks_max_points`` points of a
  node; ``max_nodes`` caps the map (the least compact nodes divide first); and ``bin_size``
  assigns the points of each occupied grid cell together (node statistics stay exact sums over
  the raw points). A 1.7 M-point laser log then trains in tens of seconds with
  ``bin_size=0.025, max_nodes=256``.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import numbers
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property, lru_cache
from typing import Any, Self, cast

import numpy as np
import numpy.typing as npt
from scipy import special
from shapely.geometry import MultiPolygon, Polygon

from hecmap.calibration import Calibration
from hecmap.compactness import LAWS, grouped_ks
from hecmap.confidence import EXTENT_P
from hecmap.levels import DEFAULT_DETAIL_POINTS, DEFAULT_LEVELS
from hecmap.nodes import Nodes, principal_axes

#: A node whose divisions failed this often (a daughter pruned soon after maturing) is no longer
#: tested: its non-Gaussianity is not a split along its major axis, and retrying only cycles.
_MAX_FAILED_SPLITS = 2

__all__ = [
    "FAR_LEVEL",
    "EpochStats",
    "EuclideanKohonen",
    "HECKohonen",
    "UpdateStats",
    "regularized_distances",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: :meth:`HECKohonen.update` gives new nodes to the points outside every node's calibrated
#: contour at this level (the map's own points: about 1 % lie there, and those are sparse).
FAR_LEVEL = EXTENT_P


# --- the maths: small module-level functions ----------------------------------------------------


@lru_cache(maxsize=16)
def _triu(d: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """Upper-triangle indices of a d x d matrix (cached: ``np.triu_indices`` is slow)."""
    iu, ju = np.triu_indices(d)
    iu.setflags(write=False)
    ju.setflags(write=False)
    return iu, ju


def _chunk_rows(n_nodes: int, d: int, chunk: int) -> int:
    """Rows per chunk so that a ``(rows, K, d)`` temporary stays around 4 M floats."""
    return max(1, min(chunk, 4_000_000 // max(1, n_nodes * d)))


def regularized_distances(
    X: npt.ArrayLike,
    means: npt.ArrayLike,
    W: npt.ArrayLike,
    rho: float,
    chunk: int = 65536,
) -> FloatArray:
    """The regularized distances ``D_k(x) = (1-rho)|W_k(x - m_k)|² + rho|x - m_k|²``.

    Exact (direct) evaluation, chunked over the points so the temporaries stay bounded.

    Parameters
    ----------
    X : (N, d) float64
    means : (K, d) float64
    W : (K, d, d) float64
        Whitening transforms (:attr:`hecmap.nodes.Nodes.whiteners`).
    rho : float
        1 gives the squared Euclidean distance, 0 the squared Mahalanobis distance.
    chunk : int
        Maximum points per block.

    Returns
    -------
    (N, K) float64
    """
    X = np.asarray(X, dtype=np.float64)
    means = np.asarray(means, dtype=np.float64)
    W = np.asarray(W, dtype=np.float64)
    n, d = X.shape
    k = means.shape[0]
    out = np.empty((n, k))
    step = _chunk_rows(k, d, chunk)
    for s in range(0, n, step):
        diff = X[s : s + step, None, :] - means[None, :, :]  # (c, K, d)
        acc = np.zeros(out[s : s + step].shape)
        if rho != 1.0:
            y = np.einsum("kij,ckj->cki", W, diff)
            acc += (1.0 - rho) * np.einsum("cki,cki->ck", y, y)
        if rho != 0.0:
            acc += rho * np.einsum("cki,cki->ck", diff, diff)
        out[s : s + step] = acc
    return out


def _metric(variances: FloatArray, axes: FloatArray, rho: float) -> FloatArray:
    """The regularized metric of each node, ``A_k = (1-rho) C_k^-1 + rho I`` ``(K, d, d)``, so
    that ``D_k(x) = (x - m_k)^T A_k (x - m_k)``, from the nodes' variances ``(K, d)`` and unit
    axes ``(K, d, d)`` (:func:`hecmap.nodes.principal_axes`)."""
    s = (1.0 - rho) / variances + rho  # eigenvalues of A
    return np.einsum("kij,kj,klj->kil", axes, s, axes)


def _quadratic_coefficients(means: FloatArray, A: FloatArray, origin: FloatArray) -> FloatArray:
    """Coefficients ``(P, K)`` so that ``D = F(x - origin) @ coef`` (see :func:`_features`).

    ``D_k(x) = (z - mu_k)^T A_k (z - mu_k)`` expanded in the quadratic features of
    ``z = x - origin``: one BLAS product then scores all nodes at once.
    """
    d = means.shape[1]
    iu, ju = _triu(d)
    mu = means - origin
    am = np.einsum("kij,kj->ki", A, mu)
    quad = A[:, iu, ju] * np.where(iu == ju, 1.0, 2.0)
    const = np.einsum("ki,ki->k", mu, am)
    return np.ascontiguousarray(np.concatenate([quad, -2.0 * am, const[:, None]], axis=1).T)


def _features(Z: FloatArray) -> FloatArray:
    """Quadratic features ``F(z) = [z_i z_j (i <= j), z_i, 1]``, ``(N, P)`` with
    ``P = d(d+1)/2 + d + 1``. Summed per node they are also its sufficient statistics."""
    d = Z.shape[1]
    iu, ju = _triu(d)
    return np.concatenate([Z[:, iu] * Z[:, ju], Z, np.ones((Z.shape[0], 1))], axis=1)


def _score_rows(n_nodes: int, chunk: int) -> int:
    """Points per block so that an ``(rows, K)`` score block stays around 2 M floats."""
    return max(256, min(chunk, 2_000_000 // max(1, n_nodes)))


def _winners(
    F: FloatArray,
    coef: FloatArray,
    chunk: int,
    blocked: npt.NDArray[np.bool_] | None = None,
    lock: npt.NDArray[np.intp] | None = None,
) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """Winner ``(N,)`` of every point and its regularized distance ``(N,)``, chunked.

    ``F`` are the points' quadratic features and ``coef`` the nodes' (``_quadratic_coefficients``).
    With immature daughters, no point may pick a ``blocked`` node (unless all are), except that a
    locked point (``lock[i] = (a, b)``, ``-1`` when free) picks the nearer of its two daughters.
    The expansion loses a few digits to cancellation (coordinates are centred first), harmless for
    the argmin and the statistics; :func:`regularized_distances` is the exact reference.
    """
    n = F.shape[0]
    win = np.empty(n, dtype=np.intp)
    dist = np.empty(n)
    shut = None
    if blocked is not None and blocked.any() and not blocked.all():
        shut = np.flatnonzero(blocked)
    step = _score_rows(coef.shape[1], chunk)
    for s in range(0, n, step):
        score = F[s : s + step] @ coef
        li = None
        if lock is not None:
            lk = lock[s : s + step]
            li = np.flatnonzero(lk[:, 0] >= 0)
            a, b = lk[li, 0], lk[li, 1]
            da, db = score[li, a], score[li, b]
        if shut is not None:
            score[:, shut] = np.inf
        w = np.argmin(score, axis=1)
        d = score[np.arange(w.size), w]
        if li is not None and li.size:
            pick_a = da <= db
            w[li] = np.where(pick_a, a, b)
            d[li] = np.where(pick_a, da, db)
        win[s : s + step] = w
        dist[s : s + step] = d
    np.maximum(dist, 0.0, out=dist)
    return win, dist


def _moments(
    Z: FloatArray,
    w: FloatArray,
    within: FloatArray | None,
    win: npt.NDArray[np.intp],
    k: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Counts ``(K,)``, means ``(K, d)`` and scatter about the means ``(K, d, d)`` of the points
    each node won, in two passes (the means, then the squared deviations from them).

    ``Z (M, d)`` are the representatives' (weighted) centroids with weights ``w (M,)`` and, for
    binned data, their own scatter about the centroid ``within (M, q)`` (upper triangles). Two
    passes never subtract large sums: a cluster 10^7 m from the origin keeps its millimetre
    spread, where ``sum z² - n·mean²`` would cancel to a negative variance. The last value is the
    ``(K, P)`` key of the statistics (identical for identical point sets).
    """
    d = Z.shape[1]
    iu, ju = _triu(d)
    cnt: FloatArray = np.bincount(win, w, k).astype(np.float64)
    zbar: FloatArray = np.stack([np.bincount(win, w * z, k) for z in Z.T], axis=1)
    zbar /= np.maximum(cnt, 1e-300)[:, None]
    dz = Z - zbar[win]
    pairs = zip(iu, ju, strict=True)
    s2 = np.stack([np.bincount(win, w * dz[:, i] * dz[:, j], k) for i, j in pairs], axis=1)
    if within is not None:
        s2 += np.stack([np.bincount(win, c, k) for c in within.T], axis=1)
    scatter = np.empty((k, d, d))
    scatter[:, iu, ju] = s2
    scatter[:, ju, iu] = s2
    return cnt, zbar, scatter, np.concatenate([s2, zbar, cnt[:, None]], axis=1)


def _neighbour_index(means: FloatArray, k_nb: int) -> npt.NDArray[np.intp]:
    """The ``k_nb`` nearest other nodes of each node, by Euclidean distance between means."""
    k = means.shape[0]
    k_nb = min(k_nb, k - 1)
    if k_nb <= 0:
        return np.empty((k, 0), dtype=np.intp)
    means = means - means[0]  # relative to one node: no overflow or cancellation far out
    sq = np.einsum("ki,ki->k", means, means)
    out = np.empty((k, k_nb), dtype=np.intp)
    step = max(1, 4_000_000 // k)  # rows per block: memory O(K), not O(K²), for huge maps
    for s in range(0, k, step):
        e = min(s + step, k)
        d2 = sq[s:e, None] + sq[None, :] - 2.0 * means[s:e] @ means.T
        d2[np.arange(e - s), np.arange(s, e)] = np.inf
        out[s:e] = np.argpartition(d2, k_nb - 1, axis=1)[:, :k_nb]
    return out


def _pool(
    cnt: FloatArray, mean: FloatArray, scatter: FloatArray, nb: npt.NDArray[np.intp], beta: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pool each node's statistics with those of the nodes that have it as a neighbour.

    When node ``k`` wins ``x``, its neighbours ``nb[k]`` are pulled toward ``x`` at ``beta`` of
    the winner's step; in batch form node ``j`` receives ``beta`` times the statistics of every
    ``k`` with ``j in nb[k]`` (parallel-axis combination of means and scatters).
    """
    k, d = mean.shape
    src = np.repeat(np.arange(k), nb.shape[1])
    dst = nb.ravel()
    w = beta * cnt[src]
    tot = cnt + np.bincount(dst, w, k)
    sums = cnt[:, None] * mean
    for i in range(d):
        sums[:, i] += np.bincount(dst, w * mean[src, i], k)
    new_mean = np.where(tot[:, None] > 0, sums / np.maximum(tot, 1e-300)[:, None], mean)
    dm = mean - new_mean
    new_scatter = scatter + cnt[:, None, None] * dm[:, :, None] * dm[:, None, :]
    ds = mean[src] - new_mean[dst]
    contrib = beta * scatter[src] + w[:, None, None] * ds[:, :, None] * ds[:, None, :]
    np.add.at(new_scatter, dst, contrib)
    return tot, new_mean, new_scatter


# --- validation ---------------------------------------------------------------------------------


def _check_X(X: npt.ArrayLike, n_features: int | None = None, name: str = "X") -> FloatArray:
    """``X`` as a C-contiguous float64 ``(N, d)`` array, or a clear ValueError."""
    try:
        arr = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric (n_samples, n_features) array: {exc}") from None
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D (n_samples, n_features) array, got {arr.ndim}-D shape "
            f"{arr.shape}; reshape a single point with X.reshape(1, -1)"
        )
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape}); need at least one point")
    if arr.shape[1] == 0:
        raise ValueError(f"{name} has no features (shape {arr.shape})")
    if n_features is not None and arr.shape[1] != n_features:
        raise ValueError(
            f"{name} has {arr.shape[1]} features (shape {arr.shape}), but the model was fitted "
            f"with {n_features}"
        )
    if not np.isfinite(arr).all():
        bad = int((~np.isfinite(arr)).any(axis=1).sum())
        raise ValueError(f"{name} contains NaN or infinite values ({bad} rows)")
    return np.ascontiguousarray(arr)


#: The largest extent of training points (metres). Offsets are free (everything is computed
#: relative to the data's centre), but squared distances must stay finite: beyond this, or beyond
#: ``sqrt(1e250 * eps)``, ``fit`` refuses the data instead of producing NaN or inf.
MAX_SPAN = 1e100
#: The most grid cells ``bin_size`` may leave across the points (cell indices stay exact).
MAX_CELLS_ACROSS = 2**40


def max_span(eps: float) -> float:
    """The largest extent of points a model with regularizer ``eps`` trains on (metres)."""
    return min(MAX_SPAN, math.sqrt(1e250 * eps))


#: How far beyond the data's extent a fitted map's nodes may reach (a daughter born in the last
#: epoch sits at a focus of its parent): spans of data plus nodes are checked against this times
#: :func:`max_span`.
NODE_SLACK = 4.0


def _check_span(X: FloatArray, eps: float, name: str = "X", slack: float = 1.0) -> None:
    """Refuse points whose extent would overflow the squared distances (see :data:`MAX_SPAN`)."""
    with np.errstate(over="ignore"):
        span = float(np.max(X.max(axis=0) - X.min(axis=0)))
    limit = slack * max_span(eps)
    if not span <= limit:
        raise ValueError(
            f"{name} spans {span:.3g} m, more than hecmap can square without overflow "
            f"({limit:.3g} m with eps={eps:g}); rescale the coordinates"
        )


def _n_features(d: int) -> int:
    return d * (d + 1) // 2 + d + 1


@dataclass(eq=False)
class _Data:
    """A training set bound to a model.

    The winners are computed for ``M`` *representatives*: the points themselves, or with
    ``bin_size`` the centroids of the occupied cells of a grid. ``FT`` holds each
    representative's summed (weighted) quadratic features, so node statistics are exact sums over
    the raw points either way. The raw points (with fixed random keys) feed the KS test and the
    retained subsample.
    """

    X: FloatArray  # (M, d) representatives
    origin: FloatArray  # (d,)
    F: FloatArray  # (M, P) features of the representatives (for scoring)
    FT: FloatArray  # (P, M) summed weighted features of the raw points of each representative
    Zm: FloatArray  # (M, d) weighted centroid of each representative's raw points, minus origin
    within: FloatArray | None  # (M, q) their weighted scatter about it (None: one point each)
    lock: npt.NDArray[np.intp]  # (M, 2) daughters a representative is locked to, or -1
    points: FloatArray  # (N, d) raw points
    cell: npt.NDArray[np.intp] | None  # (N,) representative of each raw point (None: identity)
    n_raw: FloatArray  # (M,) raw points behind each representative
    key: FloatArray  # (N,) uniform [0, 1), fixed per point
    signature: tuple[Any, ...]
    #: (M,) the node each representative belongs to for good (an update's stand-ins for the
    #: old points: they never compete, they follow their node through a division), or -1
    pin: npt.NDArray[np.intp] | None = None

    def point_labels(self, rep_labels: npt.NDArray[np.intp]) -> npt.NDArray[np.intp]:
        """Labels of the raw points from labels of the representatives."""
        return rep_labels if self.cell is None else rep_labels[self.cell]


def _build_data(
    X: FloatArray,
    weights: FloatArray | None,
    bin_size: float | None,
    origin: FloatArray,
    key: FloatArray,
) -> _Data:
    """Bind points ``X (N, d)`` (with optional ``weights``) as training data about ``origin``:
    each point its own representative, or with ``bin_size`` one per occupied grid cell."""
    F = _features(X - origin)
    cell = None
    within: FloatArray | None = None
    if bin_size is None:
        reps = X
        Zm = X - origin
        FT = np.ascontiguousarray(F.T)
        if weights is not None:
            FT *= weights[None, :]
    else:
        lo, hi = X.min(axis=0), X.max(axis=0)
        with np.errstate(over="ignore"):
            cells = (hi - lo) / float(bin_size)
        if not np.all(cells < MAX_CELLS_ACROSS):
            raise ValueError(
                f"bin_size={bin_size:g} m is too small for points spanning "
                f"{float(np.max(hi - lo)):.3g} m (at most 2**40 cells per axis)"
            )
        q = np.floor((X - lo) / float(bin_size)).astype(np.int64)
        span = q.max(axis=0) + 1
        flat = np.ravel_multi_index(q.T, span) if np.prod(span.astype(float)) < 2**62 else None
        if flat is None:
            _, cell = np.unique(q, axis=0, return_inverse=True)
        else:
            _, cell = np.unique(flat, return_inverse=True)
        cell = cell.ravel().astype(np.intp)
        m = int(cell.max()) + 1
        w = np.ones(X.shape[0]) if weights is None else weights
        FT = np.stack([np.bincount(cell, f * w, m) for f in F.T])
        cnt = np.bincount(cell, minlength=m).astype(np.float64)
        Z = X - origin
        reps_z = np.stack([np.bincount(cell, z, m) for z in Z.T], axis=1) / cnt[:, None]
        reps = reps_z + origin
        F = _features(reps_z)
        Zm = np.stack([np.bincount(cell, w * z, m) for z in Z.T], axis=1)
        Zm /= np.maximum(FT[-1], 1e-300)[:, None]
        dz = Z - Zm[cell]
        pairs = zip(*_triu(X.shape[1]), strict=True)
        within = np.stack([np.bincount(cell, w * dz[:, i] * dz[:, j], m) for i, j in pairs], 1)
    return _Data(
        X=reps,
        origin=origin,
        F=F,
        FT=FT,
        Zm=Zm,
        within=within,
        lock=np.full((reps.shape[0], 2), -1, dtype=np.intp),
        points=X,
        cell=cell,
        n_raw=np.ones(X.shape[0]) if cell is None else np.bincount(cell).astype(np.float64),
        key=key,
        signature=(),
    )


def _join(a: _Data, b: _Data) -> _Data:
    """One training set from two bound about the same origin (``b``'s rows after ``a``'s)."""
    q = (
        a.within.shape[1]
        if a.within is not None
        else (b.within.shape[1] if b.within is not None else 0)
    )

    def within(x: _Data) -> FloatArray:
        return x.within if x.within is not None else np.zeros((x.X.shape[0], q))

    def cell(x: _Data) -> npt.NDArray[np.intp]:
        return x.cell if x.cell is not None else np.arange(x.points.shape[0], dtype=np.intp)

    def pin(x: _Data) -> npt.NDArray[np.intp]:
        return x.pin if x.pin is not None else np.full(x.X.shape[0], -1, dtype=np.intp)

    both_plain = a.cell is None and b.cell is None
    return _Data(
        X=np.concatenate([a.X, b.X]),
        origin=a.origin,
        F=np.concatenate([a.F, b.F]),
        FT=np.concatenate([a.FT, b.FT], axis=1),
        Zm=np.concatenate([a.Zm, b.Zm]),
        within=None
        if a.within is None and b.within is None
        else np.concatenate([within(a), within(b)]),
        lock=np.concatenate([a.lock, b.lock]),
        points=np.concatenate([a.points, b.points]),
        cell=None if both_plain else np.concatenate([cell(a), cell(b) + a.X.shape[0]]),
        n_raw=np.concatenate([a.n_raw, b.n_raw]),
        key=np.concatenate([a.key, b.key]),
        signature=(),
        pin=np.concatenate([pin(a), pin(b)]),
    )


def _stand_ins(
    means: FloatArray,
    covs: FloatArray,
    counts: FloatArray,
    retained: FloatArray,
    labels: IntArray,
    eps: float,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp], FloatArray]:
    """Weighted points that stand for the old points of each node in an update.

    A node's retained points are moved by the affine map that gives them exactly the node's
    mean and covariance (``m + T^1/2 S^-1/2 (x - x̄)``, ``S`` their own covariance, ``T`` the
    node's without ``eps``), each weighing ``counts / r`` for its ``r`` retained points. Their
    weighted sums are then the node's own sufficient statistics: a node that wins no new point
    comes out of an update as it went in. A node with fewer than ``d + 1`` retained points (or
    collinear ones) stands in as its ``2d`` sigma points ``m ± sqrt(d λ_i) e_i`` instead.

    Returns ``(reps, raw, node, weight)``: the stand-ins ``(S, d)``, the points behind them
    (the retained points themselves, for the KS test and the next retained subsample; the
    sigma points for the others), the node of each and its weight.
    """
    k, d = means.shape
    iu, ju = _triu(d)
    r = np.bincount(labels, minlength=k).astype(np.float64)
    sums = np.stack([np.bincount(labels, x, k) for x in retained.T], axis=1)
    xbar = sums / np.maximum(r, 1.0)[:, None]
    dx = retained - xbar[labels]
    s2 = np.stack(
        [np.bincount(labels, dx[:, i] * dx[:, j], k) for i, j in zip(iu, ju, strict=True)], 1
    )
    S = np.empty((k, d, d))
    S[:, iu, ju] = s2
    S[:, ju, iu] = s2
    S /= np.maximum(r, 1.0)[:, None, None]
    t, V = np.linalg.eigh(covs - eps * np.eye(d))
    t = np.maximum(t, 0.0)
    sv, U = np.linalg.eigh(S)
    ok = (r >= d + 1) & (sv[:, 0] > 1e-9 * np.maximum(sv[:, -1], 1e-300)) & (sv[:, -1] > 0.0)
    A = np.zeros((k, d, d))
    root_t = np.einsum("kij,kj,klj->kil", V[ok], np.sqrt(t[ok]), V[ok])
    inv_root_s = np.einsum("kij,kj,klj->kil", U[ok], 1.0 / np.sqrt(sv[ok]), U[ok])
    A[ok] = root_t @ inv_root_s
    use = ok[labels]
    lab = labels[use]
    moved = means[lab] + np.einsum("nij,nj->ni", A[lab], dx[use])
    raw = retained[use]
    weight = np.maximum(counts[lab], r[lab]) / r[lab]
    sig = np.flatnonzero(~ok)  # the sigma points of the other nodes
    if sig.size:
        off = np.sqrt(d * t[sig])[:, :, None] * np.swapaxes(V[sig], 1, 2)  # (n, d, d): rows ±
        pts = np.concatenate([means[sig, None, :] + off, means[sig, None, :] - off], axis=1)
        pts = pts.reshape(-1, d)
        node = np.repeat(sig, 2 * d)
        moved = np.concatenate([moved, pts])
        raw = np.concatenate([raw, pts])
        lab = np.concatenate([lab, node])
        weight = np.concatenate([weight, np.maximum(counts[node], 2 * d) / (2 * d)])
    return moved, raw, lab.astype(np.intp), np.asarray(weight, dtype=np.float64)


def _node_mask(gone: Any, k: int) -> npt.NDArray[np.bool_]:
    """``gone`` (node indices or a boolean mask over ``k`` nodes) as a mask, or a ValueError."""
    arr = np.asarray(gone)
    if arr.dtype == np.bool_:
        if arr.shape != (k,):
            raise ValueError(
                f"gone: a boolean mask needs one entry per node ({k}), got shape {arr.shape}"
            )
        return arr.copy()
    if arr.size == 0:
        return np.zeros(k, dtype=bool)
    if not np.issubdtype(arr.dtype, np.integer) or arr.ndim > 1:
        raise ValueError(
            f"gone must be node indices (ints) or a boolean mask over the {k} nodes, got "
            f"{arr.dtype} array of shape {arr.shape}"
        )
    idx = arr.reshape(-1)
    bad = idx[(idx < 0) | (idx >= k)]
    if bad.size:
        raise ValueError(f"gone names node {int(bad[0])}, but the map's nodes are 0..{k - 1}")
    mask = np.zeros(k, dtype=bool)
    mask[idx] = True
    return mask


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class EpochStats:
    """A read-only snapshot of the map after one epoch (what :meth:`HECKohonen.iter_fit` yields).

    Attributes
    ----------
    epoch : int
        Epochs done so far (1 after the first).
    rho : float
        The regularization used in this epoch (1 Euclidean ... 0 Mahalanobis).
    means : (K, d) float64
    covariances : (K, d, d) float64
    counts : (K,) int64
        Points won by each node in this epoch (0 for the daughters born at its end).
    total_error : float
        Sum over all points of the regularized distance to their winner.
    node_error : (K,) float64
        The same per node (0 for newborn daughters).
    born : (b,) intp
        Indices (into these arrays) of the daughters born in this epoch.
    split : int
        Number of nodes that divided.
    pruned : int
        Number of dormant nodes removed.
    seconds : float
        Wall time of the epoch.
    converged : bool
        True when the previous epoch changed nothing (an exact fixed point), so this one was
        not recomputed.
    """

    epoch: int
    rho: float
    means: FloatArray
    covariances: FloatArray
    counts: IntArray
    total_error: float
    node_error: FloatArray
    born: npt.NDArray[np.intp]
    split: int
    pruned: int
    seconds: float
    converged: bool = False

    @property
    def n_nodes(self) -> int:
        """Number of nodes after the epoch."""
        return int(self.means.shape[0])

    @cached_property
    def nodes(self) -> Nodes:
        """The map after the epoch as a :class:`~hecmap.nodes.Nodes` (what consumers take)."""
        return Nodes(self.means, self.covariances, self.counts)


@dataclass(frozen=True)
class UpdateStats:
    """What one :meth:`HECKohonen.update` did with its points (``model.last_update_``).

    Attributes
    ----------
    points : int
        New points given.
    near : int
        Points inside some node's calibrated :data:`FAR_LEVEL` contour: trained into the nodes
        they fall in (with the old points' weight, so those move a little).
    far : int
        Points outside every node's contour.
    seeded : int
        Far points dense enough to make nodes of their own (see :meth:`HECKohonen.update`).
    ignored : int
        Far points too sparse to make a node: outliers, not learned.
    removed : int
        Nodes removed by ``gone=``.
    seeded_nodes, divided, pruned : int
        Nodes the far points made, divisions during the update's epochs, and nodes born in
        this update that were pruned again (``nodes_after = nodes_before - removed +
        seeded_nodes + divided - pruned``).
    nodes_before, nodes_after : int
        Level-0 node counts before and after the update.
    seconds : float
        Wall time of the update (levels of detail included).
    """

    points: int
    near: int
    far: int
    seeded: int
    ignored: int
    removed: int
    seeded_nodes: int
    divided: int
    pruned: int
    nodes_before: int
    nodes_after: int
    seconds: float

    @property
    def added(self) -> int:
        """Nodes the update made (seeded, and divisions), net of those it pruned again."""
        return self.nodes_after - self.nodes_before + self.removed


# --- the parameters: one declarative table ------------------------------------------------------


@dataclass(frozen=True)
class _Interval:
    """A number of ``kind`` (int or float; never a bool) between ``low`` and ``high``.

    ``None`` leaves a side unbounded; ``open_low`` / ``open_high`` exclude the bound itself.
    Floats must be finite. ``or_none`` also accepts ``None``.
    """

    kind: type
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    or_none: bool = False

    def accepts(self, value: Any) -> bool:
        if value is None:
            return self.or_none
        number = numbers.Integral if self.kind is int else numbers.Real
        if isinstance(value, bool | np.bool_) or not isinstance(value, number):
            return False
        value = cast(Any, value)  # a number now
        if self.kind is float and not math.isfinite(value):
            return False
        if self.low is not None and (value < self.low or (self.open_low and value == self.low)):
            return False
        return self.high is None or not (
            value > self.high or (self.open_high and value == self.high)
        )

    def __str__(self) -> str:
        kind = "an int" if self.kind is int else "a float"
        if self.low is not None and self.high is not None:
            left, right = "(" if self.open_low else "[", ")" if self.open_high else "]"
            text = f"{kind} in {left}{self.low:g}, {self.high:g}{right}"
        elif self.low is not None:
            text = f"{kind} {'>' if self.open_low else '>='} {self.low:g}"
        elif self.high is not None:
            text = f"{kind} {'<' if self.open_high else '<='} {self.high:g}"
        else:
            text = kind
        return f"None or {text}" if self.or_none else text


@dataclass(frozen=True)
class _Options:
    """One of a fixed set of values."""

    values: tuple[Any, ...]

    def accepts(self, value: Any) -> bool:
        return any(isinstance(value, type(v)) and value == v for v in self.values)

    def __str__(self) -> str:
        return "one of " + ", ".join(map(repr, self.values))


@dataclass(frozen=True)
class _Seed:
    """What ``np.random.default_rng`` takes as a seed: None, an int >= 0 or a Generator."""

    def accepts(self, value: Any) -> bool:
        if value is None or isinstance(value, np.random.Generator):
            return True
        return _Interval(int, 0).accepts(value)

    def __str__(self) -> str:
        return "None, an int >= 0 or a numpy Generator"


@dataclass(frozen=True)
class _Boolean:
    """True or False (a Python or numpy bool)."""

    def accepts(self, value: Any) -> bool:
        return isinstance(value, bool | np.bool_)

    def __str__(self) -> str:
        return "True or False"


class _Sizes:
    """A tuple (or list) of ints, each at least ``low``."""

    def __init__(self, low: int) -> None:
        self.low = low

    def accepts(self, value: Any) -> bool:
        return isinstance(value, list | tuple) and all(
            isinstance(v, int | np.integer) and not isinstance(v, bool) and v >= self.low
            for v in value
        )

    def __str__(self) -> str:
        return f"a tuple of ints >= {self.low}"


_Constraint = _Interval | _Options | _Boolean | _Seed | _Sizes
_BOOL = _Boolean()


#: What each hyper-parameter of :class:`HECKohonen` may be: the one place they are checked
#: (by :meth:`HECKohonen.validate`, which ``fit``, ``partial_fit`` and ``update`` call). The CLI
#: and the inspector pass values through and show the error it raises.
_PARAMETER_CONSTRAINTS: dict[str, _Constraint] = {
    "n_nodes": _Interval(int, 1),
    "epochs": _Interval(int, 1),
    "rho_step": _Interval(float, 0.0),
    "rho_min": _Interval(float, 0.0, 1.0),
    "eps": _Interval(float, 0.0, 1e100, open_low=True),  # m²; above, squares overflow
    "learning_rate": _Interval(float, 0.0, 1.0, open_low=True),
    "neighbours": _Interval(int, 0),
    "neighbour_rate": _Interval(float, 0.0, 1.0),
    "neighbourhood_epochs": _Interval(int, 0),
    "alpha": _Interval(float, 0.0, 1.0, open_low=True, open_high=True),
    "calibrated": _BOOL,
    "law": _Options(LAWS),
    "mitosis": _BOOL,
    "split_radius": _Interval(float, 0.0, 100.0, open_low=True),
    "maturity": _Interval(int, 0),
    "ks_min_points": _Interval(int, 0),
    "ks_max_points": _Interval(int, 3),
    "max_nodes": _Interval(int, 1),
    "prune": _BOOL,
    "prune_below": _Interval(int, 1),
    "retained_per_node": _Interval(int, 0),
    "update_epochs": _Interval(int, 0, 100_000),  # a map file must not make update() endless
    "chunk_size": _Interval(int, 1),
    "bin_size": _Interval(float, 0.0, open_low=True, or_none=True),
    "levels": _Sizes(3),
    "detail_points": _Interval(int, 2, or_none=True),
    "random_state": _Seed(),
}


@dataclass(eq=False)
class _Work:
    """The map being built during one epoch, with its per-node bookkeeping.

    The five steps of :meth:`HECKohonen._epoch` read and replace these arrays; the epoch then
    commits them to the model.
    """

    means: FloatArray  # (K, d)
    covs: FloatArray  # (K, d, d)
    counts: IntArray  # (K,) points won this epoch (newborn daughters: their share)
    node_err: FloatArray  # (K,) summed regularized distance of the points won
    sums: FloatArray  # (K, P) feature sums of the points won (the KS memo key)
    win: npt.NDArray[np.intp]  # (M,) winner of each representative; -1 once its node is pruned
    age: IntArray  # (K,) epochs since birth
    ks_pass: FloatArray  # (K, P) sums of the points of the node's last passed KS test
    sib: npt.NDArray[np.intp]  # (K,) the other daughter of the node's last division, or -1
    fails: IntArray  # (K,) divisions whose sibling died young
    born: npt.NDArray[np.intp] = field(default_factory=lambda: np.empty(0, dtype=np.intp))
    split: int = 0
    pruned: int = 0


# --- the estimator ------------------------------------------------------------------------------


class HECKohonen:
    """Self-organizing hyperellipsoidal-clustering Kohonen map (scikit-learn conventions).

    Every parameter but ``n_nodes`` is keyword-only; :meth:`validate` checks them all against
    one table (``fit``, ``partial_fit`` and ``update`` call it), and ``get_params()`` of a
    default instance gives the defaults.

    Parameters
    ----------
    n_nodes : int, default 4
        Initial nodes, placed uniformly over the data's bounding box; mitosis grows the rest.
    epochs : int, default 100
        Epochs run by :meth:`fit` (the paper's 100).
    rho_step : float, default 0.05
        Decrease of ``rho`` per epoch (paper: 1 -> 0 in 20 epochs).
    rho_min : float, default 0.0
        Final ``rho`` (0: pure Mahalanobis distance).
    eps : float, default 1e-4
        Covariance regularizer added to every node's covariance, in squared data units (m²;
        1e-4 m² is a 1 cm standard-deviation floor, about a sonar's range resolution). It keeps
        nodes with fewer than d + 1 points, duplicates and collinear points finite.
    learning_rate : float, default 1.0
        Step of the batch update toward the (pooled) sample statistics; 1 is the batch-SOM fixed
        point (hard EM), smaller values move more slowly.
    neighbours : int, default 4
        Kohonen neighbours of each node: its nearest nodes by mean, recomputed every epoch.
    neighbour_rate : float, default 0.5
        A neighbour moves at this fraction of the winner's step at epoch 0 ...
    neighbourhood_epochs : int, default 16
        ... shrinking linearly to none at this epoch.
    alpha : float, default 0.05
        Significance of the KS compactness test (the false-split rate of a Gaussian node).
    calibrated : bool, default True
        Use Monte-Carlo calibrated critical values (about 0.79x the nominal ones at 5 %); with
        False the nominal KS values make the test far more conservative than ``alpha``.
    law : {"beta", "chi2"}, default "beta"
        Reference law of the squared distances: the exact Beta law or chi²(d).
    mitosis : bool, default True
        Divide non-compact nodes.
    split_radius : float, default 1.0
        ``r`` of the daughters' placement ``m ± r·sqrt(λ1 - λ2)·e1``.
    maturity : int, default 5
        Epochs during which daughters train only on their parent's points (and are neither
        tested nor pruned).
    ks_min_points : int, default 200
        Nodes with fewer points are not tested. This is what sets the node size: sonar clusters
        (arcs smeared over a 25° cone, bands along walls) are never exactly Gaussian, and the
        calibrated test rejects almost every cluster of a few hundred points, so nodes divide
        until they hold about this many points (~26 nodes on the bundled 2960-point room).
    ks_max_points : int, default 400
        A node is tested on a random subsample of about this many of its points, which bounds
        the test's power and cost on dense logs.
    max_nodes : int, default 1024
        Hard cap on the map size; when it binds, the least compact nodes divide first.
    prune : bool, default True
        Remove dormant nodes once the neighbourhood is gone.
    prune_below : int, default 10
        A mature node is dormant when it wins fewer points than this. 1 is the paper's rule
        (nodes that never win); the default also removes the eps-sized nodes that end up
        holding a handful of isolated sonar points (their points go to the other nodes).
    retained_per_node : int, default 32
        Points kept per node (a seeded subsample) for :meth:`update`.
    update_epochs : int, default 5
        Epochs :meth:`update` runs on the new points plus the retained ones (which stand for
        the old points of their nodes).
    chunk_size : int, default 65536
        Points per block when scoring distances (bounds memory on big logs).
    bin_size : float or None, default None
        None: every point is assigned to its winner (exact). A size (e.g. 0.01 m, the ``eps``
        scale) compresses dense logs first: the points of each occupied grid cell are assigned
        together, by their centroid, while the node means and covariances stay exact sums over
        the raw points and the KS test and retained points still use the raw points. On the
        1.7 M-point fr079 log a 1 cm grid keeps ~1/4 of the points as representatives.
    levels : tuple of int, default (60,)
        KS minimum node sizes of the finer levels of detail built at the end of training
        (:mod:`hecmap.levels`): mitosis continues inside each node, so every finer node has a
        parent.
    detail_points : int or None, default 20
        A last, finest level whose nodes divide by size (every node of this many points or more)
        rather than by the KS test: the level localization climbs on. With ``levels=()`` and
        ``detail_points=None`` the map has level 0 only. Each finer level holds at most
        ``4 · max_nodes`` nodes.
    random_state : int, numpy Generator or None
        Seeds the initial nodes and the subsamples (``np.random.default_rng``).

    Attributes
    ----------
    nodes_ : hecmap.nodes.Nodes
        The map: the fitted nodes as one immutable value, with their frames (what contours,
        planning, localization, metrics and rendering take).
    means_ : (K, d) float64
    covariances_ : (K, d, d) float64
        Regularized (``eps·I`` included), positive definite.
    counts_ : (K,) int64
        Points won by each node in the last assignment.
    n_epochs_ : int
    rho_ : float
        ``rho`` of the last epoch; :meth:`predict` uses it.
    retained_points_ : (R, d) float64
    retained_labels_ : (R,) int64
    n_features_in_ : int
    history_ : list of EpochStats
    last_update_ : UpdateStats
        What the last :meth:`update` did with its points (set by :meth:`update`).
    nodes_ : hecmap.nodes.Nodes
        Level 0 (the same nodes as ``means_``, ``covariances_``, ``counts_``), calibrated.
    levels_ : tuple of hecmap.nodes.Nodes
        All levels of detail, coarsest first: ``levels_[0]`` is ``nodes_``, each finer level's
        ``parents`` index the level above, each carries its contour calibration. Built on first
        use after :meth:`fit`, :meth:`partial_fit` or :meth:`update` (from their data), stored in
        the map file.

    Examples
    --------
    Two walls meeting in a corner, 3 cm of noise; the map grows from 4 nodes by mitosis:

    >>> import numpy as np
    >>> from hecmap.model import HECKohonen
    >>> rng = np.random.default_rng(0)
    >>> t = rng.uniform(0.0, 4.0, 1500)
    >>> wall = rng.integers(0, 2, 1500)
    >>> X = np.where(wall[:, None] == 0, np.c_[t, 0 * t], np.c_[0 * t, t])
    >>> X = X + rng.normal(0.0, 0.03, X.shape)
    >>> model = HECKohonen(random_state=0).fit(X)
    >>> 8 <= model.nodes_.n_nodes <= 24  # two 4 m walls of 750 points: a dozen nodes or so
    True
    >>> k = model.predict([[2.0, 0.0]])[0]  # the node that explains a point on the first wall
    >>> bool(abs(model.nodes_.eigenvectors[k, 0, 0]) > 0.99)  # its major axis runs along it
    True

    Parameters are checked when training starts, or on request:

    >>> HECKohonen(n_nodes=0).validate()
    Traceback (most recent call last):
    ...
    ValueError: HECKohonen: n_nodes must be an int >= 1, got 0
    """

    _fixed_rho: float | None = None
    _isotropic: bool = False
    _parameter_constraints = _PARAMETER_CONSTRAINTS

    def __init__(
        self,
        n_nodes: int = 4,
        *,
        epochs: int = 100,
        rho_step: float = 0.05,
        rho_min: float = 0.0,
        eps: float = 1e-4,
        learning_rate: float = 1.0,
        neighbours: int = 4,
        neighbour_rate: float = 0.5,
        neighbourhood_epochs: int = 16,
        alpha: float = 0.05,
        calibrated: bool = True,
        law: str = "beta",
        mitosis: bool = True,
        split_radius: float = 1.0,
        maturity: int = 5,
        ks_min_points: int = 200,
        ks_max_points: int = 400,
        max_nodes: int = 1024,
        prune: bool = True,
        prune_below: int = 10,
        retained_per_node: int = 32,
        update_epochs: int = 5,
        chunk_size: int = 65536,
        bin_size: float | None = None,
        levels: tuple[int, ...] = DEFAULT_LEVELS,
        detail_points: int | None = DEFAULT_DETAIL_POINTS,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.n_nodes = n_nodes
        self.epochs = epochs
        self.rho_step = rho_step
        self.rho_min = rho_min
        self.eps = eps
        self.learning_rate = learning_rate
        self.neighbours = neighbours
        self.neighbour_rate = neighbour_rate
        self.neighbourhood_epochs = neighbourhood_epochs
        self.alpha = alpha
        self.calibrated = calibrated
        self.law = law
        self.mitosis = mitosis
        self.split_radius = split_radius
        self.maturity = maturity
        self.ks_min_points = ks_min_points
        self.ks_max_points = ks_max_points
        self.max_nodes = max_nodes
        self.prune = prune
        self.prune_below = prune_below
        self.retained_per_node = retained_per_node
        self.update_epochs = update_epochs
        self.chunk_size = chunk_size
        self.bin_size = bin_size
        self.levels = levels
        self.detail_points = detail_points
        self.random_state = random_state

    # -- sklearn plumbing --------------------------------------------------------------------

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The hyper-parameters, as passed to ``__init__`` (of a default instance: the
        defaults)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> Self:
        """Set hyper-parameters by name; an unknown name raises ValueError listing the valid."""
        valid = self._param_names()
        for key, value in params.items():
            if key not in valid:
                raise ValueError(
                    f"invalid parameter {key!r} for {type(self).__name__}; "
                    f"valid parameters are: {', '.join(valid)}"
                )
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        defaults = {
            p.name: p.default for p in inspect.signature(type(self).__init__).parameters.values()
        }
        changed = [
            f"{k}={v!r}"
            for k, v in self.get_params().items()
            if defaults.get(k) is not v
            and not (isinstance(v, int | float | str | bool) and defaults.get(k) == v)
        ]
        return f"{type(self).__name__}({', '.join(changed)})"

    def validate(self) -> Self:
        """Check every hyper-parameter against the model's constraints table; returns ``self``.

        Raises ``ValueError`` naming the model, the parameter, what it must be and the value
        given (one line, fit to show a user as is).
        """
        for name, rule in self._parameter_constraints.items():
            value = getattr(self, name)
            if not rule.accepts(value):
                raise ValueError(f"{type(self).__name__}: {name} must be {rule}, got {value!r}")
        return self

    def _validate_params(self) -> None:
        """Same as :meth:`validate` (the name the map file reader calls)."""
        self.validate()

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise ValueError(
                f"this {type(self).__name__} is not fitted yet; call fit(X) or partial_fit(X)"
            )

    @property
    def nodes_(self) -> Nodes:
        """The fitted map as a :class:`~hecmap.nodes.Nodes` (level 0: the nodes themselves).

        Built from ``means_``, ``covariances_`` and ``counts_`` on first use and kept while those
        stay the same arrays, so its frames are computed once per epoch and shared by every
        consumer; assigning new arrays (as training and the map file reader do) makes a new one.
        """
        means, covs, counts = self.means_, self.covariances_, self.counts_
        levels = self._current_levels()
        if levels is not None:
            return levels[0]  # the same nodes, with their contour calibration
        explored = getattr(self, "explored_", None)
        cached = self.__dict__.get("_nodes")
        if (
            cached is not None
            and cached[0] is means
            and cached[1] is covs
            and cached[2] is counts
            and cached[3] is explored
        ):
            return cast(Nodes, cached[4])
        nodes = Nodes(means, covs, counts, explored=explored)
        self._nodes = (means, covs, counts, explored, nodes)
        return nodes

    # -- training ----------------------------------------------------------------------------

    def _rho_at(self, t: int) -> float:
        if self._fixed_rho is not None:
            return self._fixed_rho
        return max(float(self.rho_min), 1.0 - float(self.rho_step) * t)

    def _initialize(self, X: FloatArray) -> None:
        """Reset the learned state: nodes uniform over the bounding box, isotropic covariances."""
        self.validate()
        rng = np.random.default_rng(self.random_state)
        d = X.shape[1]
        lo, hi = X.min(axis=0), X.max(axis=0)
        k = int(self.n_nodes)
        self.means_ = lo + rng.random((k, d)) * (hi - lo)
        var = float(np.mean((X - lo).var(axis=0))) / max(k, 1) ** (2.0 / d)
        self.covariances_ = np.broadcast_to((var + self.eps) * np.eye(d), (k, d, d)).copy()
        self.counts_ = np.zeros(k, dtype=np.int64)
        self.n_epochs_ = 0
        self.rho_ = self._rho_at(0)
        self.n_features_in_ = d
        self.history_: list[EpochStats] = []
        self._rng = rng
        self.retained_points_ = np.empty((0, d))
        self.retained_labels_ = np.empty(0, dtype=np.int64)
        #: The region the training log's sensor saw free (set by hecmap.explored.attach).
        self.explored_: Polygon | MultiPolygon | None = None
        self._reset_private(k, d)

    def _reset_private(self, k: int, d: int) -> None:
        """Training state that is not part of the map (ages, locks, test memo)."""
        if not hasattr(self, "_rng"):
            self._rng = np.random.default_rng(self.random_state)
        if not hasattr(self, "history_"):
            self.history_ = []
        self._age = np.full(k, 1 << 30, dtype=np.int64)  # existing nodes are mature
        self._ks_pass = np.full((k, _n_features(d)), np.nan)
        self._sib = np.full(k, -1, dtype=np.intp)  # the other daughter of the last division
        self._fails = np.zeros(k, dtype=np.int64)  # divisions whose sibling died young
        self._data: _Data | None = None
        self._still: tuple[float, _Data] | None = None
        if not hasattr(self, "retained_points_"):
            self.retained_points_ = np.empty((0, d))
            self.retained_labels_ = np.empty(0, dtype=np.int64)

    def _bind_data(self, X: FloatArray, weights: FloatArray | None = None) -> _Data:
        """Per-dataset state: features, subsample keys, daughter locks (reused while X is the
        same data, so repeated ``partial_fit(X)`` continues exactly like ``fit``)."""
        with np.errstate(over="ignore", invalid="ignore"):  # a fingerprint: inf is fine
            sig = (X.shape, float(X.sum()), X[0].tobytes(), X[-1].tobytes())
        if self._data is not None and self._data.signature == sig and weights is None:
            return self._data
        lo, hi = X.min(axis=0), X.max(axis=0)
        origin = lo + 0.5 * (hi - lo)
        self._data = _build_data(X, weights, self.bin_size, origin, self._rng.random(X.shape[0]))
        self._data.signature = sig
        self._still = None
        return self._data

    def fit(self, X: npt.ArrayLike, y: Any = None) -> HECKohonen:
        """Train from scratch for ``epochs`` epochs, then build the levels of detail. Returns
        ``self``."""
        for _ in self.iter_fit(X):
            pass
        if self._data is not None:
            self._fit_levels(self._data)
        return self

    def iter_fit(self, X: npt.ArrayLike) -> Iterator[EpochStats]:
        """Train from scratch, yielding an :class:`EpochStats` after each epoch.

        The generator owns the run: each ``next()`` runs one epoch, so a UI can animate it and
        stop any time (the model is valid after every epoch).
        """
        X = _check_X(X)
        self.validate()
        _check_span(X, float(self.eps))
        self._initialize(X)
        data = self._bind_data(X)
        for _ in range(int(self.epochs)):
            yield self._epoch(data)

    def _ensure_private(self) -> None:
        if not hasattr(self, "_age") or self._age.shape[0] != self.means_.shape[0]:
            self._reset_private(*self.means_.shape)

    def partial_fit(self, X: npt.ArrayLike, y: Any = None) -> HECKohonen:
        """Run exactly one epoch on ``X`` (initialising from ``X`` on the first call).

        ``partial_fit`` called ``k`` times on the same ``X`` gives the same map as ``fit`` with
        ``epochs=k`` and the same ``random_state``.
        """
        if not hasattr(self, "means_"):
            X = _check_X(X)
            self.validate()
            _check_span(X, float(self.eps))
            self._initialize(X)
        else:
            self.validate()
            X = _check_X(X, self.n_features_in_)
            _check_span(np.concatenate([X, self.means_]), float(self.eps), slack=NODE_SLACK)
            self._ensure_private()
        self._epoch(self._bind_data(X))
        return self

    def update(
        self,
        X_new: npt.ArrayLike,
        *,
        explored: Any = None,
        gone: Any = None,
        far: float = FAR_LEVEL,
    ) -> HECKohonen:
        """Incremental learning (paper §2.3) that grows where the points are new and keeps the
        rest: a few epochs on the new points plus the old ones' stand-ins.

        1. ``gone``: node indices (ints) or a boolean mask over the current nodes that the new
           data shows to be gone (the tracker decides that: beams seeing through a node again
           and again); they and their retained points are removed first. Nothing else is ever
           pruned by an update: a node keeps its old points' weight whether or not new ones
           reach it.
        2. **Far points make new nodes.** A new point outside every node's calibrated ``far``
           contour (default :data:`FAR_LEVEL`; a tracker passes its explained level) is *far*.
           Far points with at least ``prune_below`` far points (themselves included) within
           one typical node size (the median major standard deviation of the nodes) are
           seeded: the usual training (``fit`` with these parameters, levels off) runs on them
           alone and its nodes of ``prune_below`` points or more are appended, each holding the
           points it won there. Sparser far points are outliers: a node made of them would be
           pruned at once, so they are not learned (``last_update_.ignored``).
        3. **The usual training, keeping.** ``update_epochs`` epochs (``rho`` at its final value,
           no neighbourhood) on the new points plus, for each old node, its retained points
           moved to carry exactly its mean and covariance and weighted by ``counts_ / r``
           (:func:`_stand_ins`). The stand-ins and the seeded points never change node (a
           division shares them out between the daughters); the near points compete for every
           node. So an old node is its old statistics plus the near points it wins, far points
           never drag an old node, and a node no near point reaches keeps its mean and
           covariance (to rounding). Mitosis works as in training; pruning only removes nodes
           born in this update that lost their points.

        ``X_new`` may be empty (``(0, d)``: only ``gone`` and ``explored`` apply). ``explored``:
        the readings ``X_new`` came from (a :class:`hecmap.log.SonarLog`: its fans stopped at
        the grazing surfaces of the updated map, as :func:`hecmap.explored.attach` does after
        ``fit``) or their swept area (a shapely polygon), added to the map's ``explored_``
        space. The levels of detail of every old node that did not divide are kept, grown by its
        new points; new nodes and daughters get theirs from the update's data
        (:func:`hecmap.levels.update_levels`).
        ``last_update_`` (an :class:`UpdateStats`) says what happened to the points.
        """
        t0 = time.perf_counter()
        self._check_fitted()
        self.validate()
        X_new = self._check_new(X_new)
        if not (isinstance(far, numbers.Real) and 0.0 < float(far) < 1.0):
            raise ValueError(f"far must be a contour level strictly between 0 and 1, got {far!r}")
        self._ensure_private()
        before = int(self.means_.shape[0])
        mask = None if gone is None else _node_mask(gone, before)
        _check_span(
            np.concatenate([X_new, self.means_]), float(self.eps), "X_new with the map", NODE_SLACK
        )
        # everything is checked: from here on the map changes
        old_levels = self._current_levels()
        calibration = self.nodes_.calibration
        origin = np.arange(before)  # each node's index in old_levels
        removed = 0
        if mask is not None:
            removed = self._remove_nodes(mask)
            origin = origin[~mask]
        ref = (self.means_, self.covariances_, self.counts_)
        away = self._far(X_new, float(far), calibration)
        seed = np.zeros(away.shape, dtype=bool)
        if away.sum() >= int(self.prune_below):
            seed[away] = self._dense(X_new[away])
        k_old = int(self.means_.shape[0])
        owner = self._seed(X_new[seed]) if seed.any() else np.zeros(0, dtype=np.intp)
        seeded = np.zeros_like(seed)
        seeded[seed] = owner >= 0
        data = self._bind_update(X_new[~away], X_new[seed][owner >= 0], owner[owner >= 0], k_old)
        rho = float(self.rho_)
        pin0 = cast(npt.NDArray[np.intp], data.pin).copy()
        epochs = [self._epoch(data, rho=rho, beta=0.0) for _ in range(int(self.update_epochs))]
        if explored is not None:
            from hecmap import explored as explored_module

            more = explored
            if not isinstance(explored, Polygon | MultiPolygon):
                # as attach() after fit: the fans stop at the grazing surfaces the map marks
                more = explored_module.swept_area(explored, surfaces=self)
            self.explored_ = explored_module.grow(getattr(self, "explored_", None), more)
        self._restore_unchanged(*ref)
        labels = self.predict(data.X)
        pin = cast(npt.NDArray[np.intp], data.pin)
        labels[pin >= 0] = pin[pin >= 0]
        if old_levels is not None:  # the old nodes that did not divide keep their finer levels
            stand_in = (pin0 >= 0) & (pin0 < k_old)
            divided = np.zeros(k_old, dtype=bool)
            divided[pin0[stand_in & (pin != pin0)]] = True
            same = np.full(self.means_.shape[0], -1, dtype=np.intp)
            same[:k_old] = np.where(divided, -1, origin)
            self._fit_levels(data, labels, (old_levels, same, ~stand_in))
        else:
            self._fit_levels(data, labels)
        n_far = int(away.sum())
        self.last_update_ = UpdateStats(
            points=int(X_new.shape[0]),
            near=int(X_new.shape[0]) - n_far,
            far=n_far,
            seeded=int(seeded.sum()),
            ignored=n_far - int(seeded.sum()),
            removed=removed,
            seeded_nodes=int(np.unique(owner[owner >= 0]).size),
            divided=sum(e.split for e in epochs),
            pruned=sum(e.pruned for e in epochs),
            nodes_before=before,
            nodes_after=int(self.means_.shape[0]),
            seconds=time.perf_counter() - t0,
        )
        return self

    def _restore_unchanged(self, means: FloatArray, covs: FloatArray, counts: IntArray) -> None:
        """After an update's epochs: the old nodes (the first ``len(means)`` slots, where they
        stay) that came back with their count and, to rounding (1e-6 of their size), their
        mean and covariance get their old values back exactly."""
        k = means.shape[0]
        scale = np.sqrt(np.trace(covs, axis1=1, axis2=2))
        dm = np.linalg.norm(self.means_[:k] - means, axis=1)
        dc = np.linalg.norm(self.covariances_[:k] - covs, axis=(1, 2))
        same_k = (np.asarray(self.counts_[:k]) == counts) & (dm <= 1e-6 * scale)
        same_k &= dc <= 1e-6 * scale**2
        if same_k.any():
            self.means_, self.covariances_ = self.means_.copy(), self.covariances_.copy()
            self.means_[:k][same_k] = means[same_k]
            self.covariances_[:k][same_k] = covs[same_k]

    def _check_new(self, X_new: npt.ArrayLike) -> FloatArray:
        """``X_new`` checked like ``X``, except that it may have no rows."""
        arr = np.asarray(X_new, dtype=np.float64) if isinstance(X_new, np.ndarray) else None
        d = int(self.n_features_in_)
        if arr is not None and arr.ndim == 2 and arr.shape == (0, d):
            return np.empty((0, d))
        return _check_X(X_new, d, "X_new")

    def _remove_nodes(self, gone: npt.NDArray[np.bool_]) -> int:
        """Remove the nodes of the mask ``gone`` and their retained points; returns how many."""
        n = int(gone.sum())
        if n == 0:
            return 0
        if gone.all():
            raise ValueError(f"gone names all {gone.size} nodes; a map keeps at least one")
        keep = ~gone
        remap = np.cumsum(keep) - 1
        remap[gone] = -1
        self.means_ = self.means_[keep]
        self.covariances_ = self.covariances_[keep]
        self.counts_ = self.counts_[keep]
        stays = keep[self.retained_labels_]
        self.retained_points_ = self.retained_points_[stays]
        self.retained_labels_ = remap[self.retained_labels_[stays]].astype(np.int64)
        sib = self._sib
        self._sib = np.where(sib >= 0, remap[np.maximum(sib, 0)], -1)[keep]
        self._age, self._ks_pass, self._fails = (
            self._age[keep],
            self._ks_pass[keep],
            self._fails[keep],
        )
        return n

    def _far(
        self, X: FloatArray, p: float = FAR_LEVEL, calibration: Calibration | None = None
    ) -> npt.NDArray[np.bool_]:
        """Which points lie outside every node's ``p``-contour (with ``calibration``, default the
        map's own once its levels are built, else chi²(d))."""
        nodes = self.nodes_
        if calibration is not None:
            nodes = dataclasses.replace(nodes, calibration=calibration)
        return nodes.outside(X, p)

    def _dense(self, X: FloatArray) -> npt.NDArray[np.bool_]:
        """Which far points have ``prune_below`` far points (themselves included) within the
        nodes' median major standard deviation: enough company to make a node that lasts."""
        from scipy.spatial import cKDTree

        radius = float(np.median(np.sqrt(self.nodes_.eigenvalues[:, 0])))
        near = cKDTree(X).query_ball_point(X, radius, return_length=True)
        return np.asarray(near >= int(self.prune_below))

    def _seed(self, X: FloatArray) -> npt.NDArray[np.intp]:
        """Train a map of these parameters on ``X`` alone (no levels) and append its nodes of
        ``prune_below`` points or more; returns the node of each point of ``X`` (-1: its node
        was too small)."""
        params = self.get_params()
        params["random_state"] = self._rng
        params["n_nodes"] = max(1, min(int(self.n_nodes), X.shape[0] // int(self.prune_below)))
        for name, off in (("levels", ()), ("detail_points", None)):
            if name in params:
                params[name] = off
        sub = type(self)(**params).fit(X)
        good = np.asarray(sub.counts_) >= int(self.prune_below)
        k_old = int(self.means_.shape[0])
        slot = np.where(good, k_old + np.cumsum(good) - 1, -1)
        if not good.any():
            return np.asarray(slot[sub.predict(X)], dtype=np.intp)
        k, d = sub.means_[good].shape
        self.means_ = np.concatenate([self.means_, sub.means_[good]])
        self.covariances_ = np.concatenate([self.covariances_, sub.covariances_[good]])
        self.counts_ = np.concatenate([self.counts_, np.asarray(sub.counts_)[good]])
        self._age = np.concatenate([self._age, np.full(k, int(self.maturity) + 1, np.int64)])
        self._ks_pass = np.concatenate([self._ks_pass, np.full((k, _n_features(d)), np.nan)])
        self._sib = np.concatenate([self._sib, np.full(k, -1, dtype=np.intp)])
        self._fails = np.concatenate([self._fails, np.asarray(sub._fails)[good]])
        return np.asarray(slot[sub.predict(X)], dtype=np.intp)

    def _bind_update(
        self, near: FloatArray, seeded: FloatArray, owner: npt.NDArray[np.intp], k_old: int
    ) -> _Data:
        """An update's training data: the ``near`` new points (free to win any node), the
        ``seeded`` far ones pinned to the new nodes ``owner`` they made, then the stand-ins of
        the first ``k_old`` nodes' old points (:func:`_stand_ins`), pinned to their nodes."""
        eps = float(self.eps)
        labels = np.asarray(self.retained_labels_, dtype=np.intp)
        ok = (labels >= 0) & (labels < k_old)
        reps, raw, node, weight = _stand_ins(
            self.means_[:k_old],
            self.covariances_[:k_old],
            np.asarray(self.counts_[:k_old], dtype=np.float64),
            self.retained_points_[ok],
            labels[ok],
            eps,
        )
        every = np.concatenate([near, seeded, reps, self.means_])
        lo, hi = every.min(axis=0), every.max(axis=0)
        origin = lo + 0.5 * (hi - lo)
        data = _build_data(reps, weight, None, origin, self._rng.random(reps.shape[0]))
        data.points, data.pin = raw, node
        if seeded.shape[0]:
            part = _build_data(seeded, None, None, origin, self._rng.random(seeded.shape[0]))
            part.pin = owner.astype(np.intp)
            data = _join(part, data)
        if near.shape[0]:
            part = _build_data(near, None, self.bin_size, origin, self._rng.random(near.shape[0]))
            data = _join(part, data)
        data.signature = ("update", self.n_epochs_)
        self._data = data
        self._still = None
        return data

    # -- levels of detail ---------------------------------------------------------------------

    def _fit_levels(
        self,
        data: _Data,
        labels: npt.NDArray[np.intp] | None = None,
        keep: tuple[tuple[Nodes, ...], npt.NDArray[np.intp], npt.NDArray[np.bool_]] | None = None,
    ) -> None:
        """Build every level of detail from the bound data (its representatives, weighted),
        each in its level-0 node ``labels`` (default: its winner). With ``keep = (old levels,
        same, fresh)`` the nodes that continue old ones keep their finer levels, grown by the
        fresh points (:func:`hecmap.levels.update_levels`)."""
        from hecmap.levels import attach_levels, fit_levels, update_levels

        level0 = Nodes(self.means_, self.covariances_, self.counts_)
        grows = self.mitosis and self._fixed_rho is None
        sizes = tuple(int(m) for m in self.levels) if grows else ()
        detail = None if not grows or self.detail_points is None else int(self.detail_points)
        weights = data.FT[-1]
        options: dict[str, Any] = {
            "weights": None if np.all(weights == 1.0) else weights,
            "eps": float(self.eps),
            "alpha": float(self.alpha),
            "calibrated": bool(self.calibrated),
            "law": str(self.law),
            "split_radius": float(self.split_radius),
            "max_nodes": 4 * int(self.max_nodes),
        }
        lab = self.predict(data.X) if labels is None else labels
        if keep is None:
            levels, _ = fit_levels(data.X, lab, level0, sizes, detail, **options)
        else:
            old, same, fresh = keep
            levels = update_levels(
                old, level0, same, data.X, lab, sizes, detail, fresh=fresh, **options
            )
        attach_levels(self, levels)

    @property
    def levels_(self) -> tuple[Nodes, ...]:
        """All levels of detail, coarsest first (see the class docstring).

        Built on first use from the data the map was last trained on (so training and
        animating epochs never wait for them), then kept until the nodes change.
        """
        self._check_fitted()
        levels = self._current_levels()
        if levels is not None:
            return levels
        data = getattr(self, "_data", None)
        if data is not None:
            self._fit_levels(data)
            return cast(tuple[Nodes, ...], self.__dict__["_levels"])
        return (self.nodes_,)

    def _current_levels(self) -> tuple[Nodes, ...] | None:
        """The built levels while they match ``means_`` and ``covariances_``, else None."""
        levels = self.__dict__.get("_levels")
        of = self.__dict__.get("_levels_of")
        if levels is None or of is None:
            return None
        if not (of[0] is self.means_ and of[1] is self.covariances_):
            return None
        levels = cast(tuple[Nodes, ...], levels)
        explored = getattr(self, "explored_", None)
        if levels[0].explored is not explored:  # every level knows the map's explored space
            levels = tuple(dataclasses.replace(level, explored=explored) for level in levels)
            self._levels = levels
        return levels

    # -- one epoch: five steps ---------------------------------------------------------------

    def _epoch(
        self, data: _Data, rho: float | None = None, beta: float | None = None
    ) -> EpochStats:
        """One epoch over the bound data. Updates the model in place and records the stats."""
        t0 = time.perf_counter()
        t = self.n_epochs_
        rho = self._rho_at(t) if rho is None else rho
        nbh = int(self.neighbourhood_epochs)
        if beta is None:
            beta = float(self.neighbour_rate) * max(0.0, 1.0 - t / nbh) if nbh > 0 else 0.0
        if self._still is not None and self._still == (rho, data) and beta == 0.0:
            # Exact fixed point: the previous epoch changed nothing, so this one cannot either.
            return self._repeat(t0)
        immature = self._age < int(self.maturity)
        win, dist = self._assign(data, rho, immature)
        work = self._batch_update(data, win, dist, beta)
        if self.mitosis and self._fixed_rho is None:
            parents = self._compactness_test(data, work)
            if parents.size:
                self._mitosis(data, work, parents)
        if self.prune and t + 1 >= nbh:
            self._prune(data, work)
        unchanged = (
            work.split == 0
            and work.pruned == 0
            and beta == 0.0
            and not immature.any()
            and np.array_equal(work.means, self.means_)
            and np.array_equal(work.covs, self.covariances_)
        )
        self._still = (rho, data) if unchanged else None
        return self._commit(data, work, rho, t0)

    def _assign(
        self, data: _Data, rho: float, immature: npt.NDArray[np.bool_]
    ) -> tuple[npt.NDArray[np.intp], FloatArray]:
        """Steps 1-2, metric and winners: each representative's winner under the regularized
        distance and that distance. Immature daughters compete only for their parent's points."""
        lock = data.lock
        A = _metric(*principal_axes(self.covariances_), rho)
        coef = _quadratic_coefficients(self.means_, A, data.origin)
        if not immature.any():
            lock[:] = -1
            win, dist = _winners(data.F, coef, int(self.chunk_size))
        else:
            live = lock[:, 0] >= 0
            live[live] = immature[lock[live, 0]] & immature[lock[live, 1]]
            lock[~live] = -1
            win, dist = _winners(data.F, coef, int(self.chunk_size), immature, lock)
        pin = data.pin
        if pin is not None:  # an update's stand-ins stay with their node (or its daughter)
            held = pin >= 0
            locked = held & (lock[:, 0] >= 0)
            pin[locked] = win[locked]
            fixed = np.flatnonzero(held & ~locked)
            win[fixed] = pin[fixed]
            own = np.einsum("np,pn->n", data.F[fixed], coef[:, pin[fixed]])
            dist[fixed] = np.maximum(own, 0.0)
        return win, dist

    def _batch_update(
        self, data: _Data, win: npt.NDArray[np.intp], dist: FloatArray, beta: float
    ) -> _Work:
        """Step 3, batch update: each node moves (by ``learning_rate``) to the mean and covariance
        of the points it won, pooled with its neighbours' at ``beta`` while the neighbourhood
        lasts."""
        means, covs = self.means_, self.covariances_
        k, d = means.shape
        wsum = data.FT[-1]  # weight (number of raw points) of each representative
        cnt, mean, scatter, sums = _moments(data.Zm, wsum, data.within, win, k)
        if beta > 0.0 and self.neighbours > 0 and k > 1:
            nb = _neighbour_index(means, int(self.neighbours))
            tot, mean, scatter = _pool(cnt, mean, scatter, nb, beta)  # about the data's centre
        else:
            tot = cnt
        mean = mean + data.origin
        has = tot > 0
        cov_new = scatter / np.maximum(tot, 1e-300)[:, None, None]
        if self._isotropic:
            iso = np.trace(cov_new, axis1=1, axis2=2) / d
            cov_new = iso[:, None, None] * np.eye(d)
        # eps·I, plus 1e-12 of the node's total variance so that a node spanning 1e30 m still
        # has a minor axis floating point can resolve (as hecmap.nodes floors eigenvalues)
        ridge = float(self.eps) + 1e-12 * np.trace(cov_new, axis1=1, axis2=2)
        cov_new = cov_new + ridge[:, None, None] * np.eye(d)
        cov_new = 0.5 * (cov_new + np.swapaxes(cov_new, 1, 2))
        lr = float(self.learning_rate)
        new_means = means.copy()
        new_covs = covs.copy()
        if lr == 1.0:
            new_means[has] = mean[has]
            new_covs[has] = cov_new[has]
        else:
            new_means[has] += lr * (mean[has] - means[has])
            new_covs[has] += lr * (cov_new[has] - covs[has])
        return _Work(
            means=new_means,
            covs=new_covs,
            counts=np.rint(cnt).astype(np.int64),
            node_err=np.asarray(np.bincount(win, dist * wsum, k), dtype=np.float64),
            sums=sums,
            win=win,
            age=self._age + 1,
            ks_pass=self._ks_pass,
            sib=self._sib,
            fails=self._fails,
        )

    def _compactness_test(self, data: _Data, work: _Work) -> npt.NDArray[np.intp]:
        """Step 4, compactness: the mature nodes with enough points whose points fail the KS
        test, least compact first (a node holding the same points as at its last passed test is
        not tested again).

        A node with more than ``ks_max_points`` points is tested on a random subsample of about
        that many (each point kept when its fixed random key is below ``ks_max_points / n``).
        """
        k, d = work.means.shape
        win = data.point_labels(work.win)
        n_pts = np.rint(np.bincount(work.win, data.n_raw, k)).astype(np.int64)  # raw points
        testable = (work.age > int(self.maturity)) & (n_pts >= max(int(self.ks_min_points), d + 2))
        testable &= work.fails < _MAX_FAILED_SPLITS
        testable &= ~(testable & (work.ks_pass == work.sums).all(axis=1))  # memo: passed before
        if not testable.any():
            return np.empty(0, dtype=np.intp)
        frac = np.minimum(1.0, float(self.ks_max_points) / np.maximum(n_pts, 1))
        idx = np.flatnonzero(testable[win] & (data.key < frac[win]))
        stat, crit = grouped_ks(
            data.points[idx] - data.origin,  # about the data's centre: no rounding far out
            win[idx],
            k,
            alpha=float(self.alpha),
            calibrated=bool(self.calibrated),
            law=str(self.law),
            eps=float(self.eps),
            min_points=int(self.ks_min_points),
        )
        bad = np.flatnonzero(testable & (stat > crit))
        passed = testable.copy()
        passed[bad] = False
        work.ks_pass = work.ks_pass.copy()
        work.ks_pass[passed] = work.sums[passed]
        return bad[np.argsort(-(stat[bad] / crit[bad]), kind="stable")]

    def _mitosis(self, data: _Data, work: _Work, parents: npt.NDArray[np.intp]) -> None:
        """Step 4, mitosis: each parent (up to ``max_nodes``) becomes two daughters at the foci
        ``m ± r·sqrt(λ1-λ2)·e1``.

        Daughter A takes the parent's slot, daughter B is appended; both get the parent's
        covariance shrunk along ``e1`` by the focal offset, and the points on their side of the
        split. The parent's points are locked to the pair until the daughters mature.
        """
        k, d = work.means.shape
        eps = float(self.eps)
        parents = parents[: max(0, int(self.max_nodes) - k)]
        if parents.size == 0:
            return
        lam, phi = principal_axes(work.covs[parents] - eps * np.eye(d))
        l1 = lam[:, 0]
        l2 = lam[:, 1] if d > 1 else np.zeros_like(l1)
        e1 = phi[:, :, 0]
        gap = l1 - l2
        ok = gap > eps  # the foci must be apart (duplicates / round nodes cannot divide)
        parents, e1, gap, l1, l2 = parents[ok], e1[ok], gap[ok], l1[ok], l2[ok]
        n = int(parents.size)
        if n == 0:
            return
        c = float(self.split_radius) * np.sqrt(gap)
        off = c[:, None] * e1
        shrink = np.maximum(l1 - c**2, l2) - l1  # new major variance minus old (<= 0)
        dcov = work.covs[parents] + shrink[:, None, None] * e1[:, :, None] * e1[:, None, :]
        b = np.arange(k, k + n)
        # lock the parent's points (of this epoch) to the pair; each goes to the nearer daughter,
        # i.e. by its side of the parent's mean (the daughters' bisector), taken before it moves
        slot = np.full(k, -1, dtype=np.intp)
        slot[parents] = np.arange(n)
        pts = np.flatnonzero(slot[work.win] >= 0)
        j = slot[work.win[pts]]
        side = np.einsum("ni,ni->n", data.X[pts] - work.means[parents[j]], e1[j]) >= 0.0
        data.lock[pts, 0] = parents[j]
        data.lock[pts, 1] = b[j]
        lab = np.where(side, parents[j], b[j])
        means = np.concatenate([work.means, work.means[parents] - off], axis=0)
        means[parents] = means[parents] + off
        covs = np.concatenate([work.covs, dcov], axis=0)
        covs[parents] = dcov
        born = np.concatenate([parents, b]).astype(np.intp)
        # the bookkeeping of the new slots
        work.means, work.covs, work.born, work.split = means, covs, born, n
        work.age = np.concatenate([work.age, np.zeros(n, dtype=np.int64)])
        work.age[born] = 0
        share = np.bincount(lab, data.FT[-1, pts], k + n)
        work.counts = np.concatenate([work.counts, np.zeros(n, dtype=np.int64)])
        work.counts[born] = np.rint(share[born]).astype(np.int64)
        work.node_err = np.concatenate([work.node_err, np.zeros(n)])
        work.node_err[born] = 0.0
        work.ks_pass = np.concatenate([work.ks_pass, np.full((n, work.ks_pass.shape[1]), np.nan)])
        work.ks_pass[born] = np.nan
        work.win = work.win.copy()
        work.win[pts] = lab
        work.sib = np.concatenate([work.sib, np.full(n, -1, dtype=np.intp)])
        work.sib[born[:n]], work.sib[born[n:]] = born[n:], born[:n]
        work.fails = np.concatenate([work.fails, work.fails[born[:n]]])

    def _prune(self, data: _Data, work: _Work) -> None:
        """Step 5, pruning: remove the mature nodes that won fewer than ``prune_below`` points
        (never the last one); their points' winners become -1."""
        maturity = int(self.maturity)
        dormant = (work.counts < int(self.prune_below)) & (work.age > maturity)
        k = work.means.shape[0]
        pin = data.pin
        if pin is not None:  # in an update, a node with old (or seeded) points never is
            dormant &= np.bincount(pin[pin >= 0], minlength=k) == 0
        if dormant.all():
            dormant[np.argmax(work.age)] = False
        if not dormant.any():
            return
        keep = ~dormant
        sib = work.sib
        # a daughter dying young means its parent's division did not take: count it
        young = np.flatnonzero(dormant & (work.age <= 2 * maturity + 2) & (sib >= 0))
        alive = sib[young][keep[sib[young]]]
        fails = work.fails.copy()
        np.add.at(fails, alive, 1)
        remap = np.cumsum(keep) - 1
        remap[dormant] = -1
        work.sib = np.where(sib >= 0, remap[np.maximum(sib, 0)], -1)[keep]
        work.fails = fails[keep]
        work.means, work.covs, work.counts = work.means[keep], work.covs[keep], work.counts[keep]
        work.age, work.node_err, work.ks_pass = (
            work.age[keep],
            work.node_err[keep],
            work.ks_pass[keep],
        )
        work.born = remap[work.born]
        lock = data.lock
        ok = lock[:, 0] >= 0
        lock[ok] = remap[lock[ok]]
        if pin is not None:
            pin[pin >= 0] = remap[pin[pin >= 0]]
        work.pruned = int(dormant.sum())
        work.win = remap[work.win]  # points of nodes pruned below prune_below map to -1

    def _commit(self, data: _Data, work: _Work, rho: float, t0: float) -> EpochStats:
        """Make the epoch's map the model's, and record its stats."""
        self.means_, self.covariances_, self.counts_ = work.means, work.covs, work.counts
        self._age, self._ks_pass, self._sib, self._fails = (
            work.age,
            work.ks_pass,
            work.sib,
            work.fails,
        )
        self.n_epochs_ += 1
        self.rho_ = rho
        self._retain(data, work.win)
        stats = EpochStats(
            epoch=self.n_epochs_,
            rho=rho,
            means=_frozen(work.means),
            covariances=_frozen(work.covs),
            counts=_frozen(work.counts),
            total_error=float(work.node_err.sum()),
            node_error=_frozen(work.node_err),
            born=_frozen(work.born),
            split=work.split,
            pruned=work.pruned,
            seconds=time.perf_counter() - t0,
        )
        self.history_.append(stats)
        return stats

    def _repeat(self, t0: float) -> EpochStats:
        prev = self.history_[-1]
        self.n_epochs_ += 1
        self._age = self._age + 1
        stats = EpochStats(
            epoch=self.n_epochs_,
            rho=prev.rho,
            means=prev.means,
            covariances=prev.covariances,
            counts=prev.counts,
            total_error=prev.total_error,
            node_error=prev.node_error,
            born=np.empty(0, dtype=np.intp),
            split=0,
            pruned=0,
            seconds=time.perf_counter() - t0,
            converged=True,
        )
        self.history_.append(stats)
        return stats

    def _retain(self, data: _Data, lab: npt.NDArray[np.intp]) -> None:
        """Keep about ``retained_per_node`` points per node: a point is kept when its fixed
        random key is below ``retained_per_node / n_k`` (a seeded subsample, no sort)."""
        k = self.means_.shape[0]
        ok = lab >= 0
        n = np.bincount(lab[ok], data.n_raw[ok], k)
        lab = data.point_labels(lab)
        ok = lab >= 0
        frac = np.minimum(1.0, float(self.retained_per_node) / np.maximum(n, 1))
        keep = np.flatnonzero(ok & (data.key < frac[np.maximum(lab, 0)]))
        self.retained_points_ = data.points[keep]
        self.retained_labels_ = lab[keep].astype(np.int64)

    # -- inference ---------------------------------------------------------------------------

    def predict(self, X: npt.ArrayLike) -> IntArray:
        """Winner node of each point under the final regularized distance (``rho_``)."""
        self._check_fitted()
        X = _check_X(X, self.n_features_in_)
        nodes = self.nodes_
        A = _metric(
            nodes.eigenvalues, nodes.eigenvectors, float(getattr(self, "rho_", self.rho_min))
        )
        lo, hi = self.means_.min(axis=0), self.means_.max(axis=0)
        origin = lo + 0.5 * (hi - lo)  # the nodes' centre, without overflow far out
        coef = _quadratic_coefficients(self.means_, A, origin)
        win = np.empty(X.shape[0], dtype=np.int64)
        step = _score_rows(coef.shape[1], int(self.chunk_size))
        for s in range(0, X.shape[0], step):
            win[s : s + step] = _winners(_features(X[s : s + step] - origin), coef, step)[0]
        return win

    def mahalanobis(self, X: npt.ArrayLike) -> FloatArray:
        """Squared Mahalanobis distances ``(N, K)`` of every point to every node."""
        self._check_fitted()
        X = _check_X(X, self.n_features_in_)
        return self.nodes_.mahalanobis(X, int(self.chunk_size))

    def score_samples(self, X: npt.ArrayLike) -> FloatArray:
        """Log-likelihood ``(N,)`` of each point under the map read as a Gaussian mixture with
        weights proportional to the nodes' counts (:meth:`hecmap.nodes.Nodes.log_density`)."""
        self._check_fitted()
        X = _check_X(X, self.n_features_in_)
        return self.nodes_.log_density(X, int(self.chunk_size))

    def score(self, X: npt.ArrayLike, y: Any = None) -> float:
        """Mean log-likelihood per point."""
        return float(np.mean(self.score_samples(X)))

    def confidence(self, X: npt.ArrayLike) -> FloatArray:
        """The level ``(N,)`` of the winner's contour through each point (0 at its mean, -> 1 far
        away): a point lies inside its node's p-contour when ``confidence <= p``. The calibrated
        level (:mod:`hecmap.calibration`) once the levels are built, else the chi²(d) one."""
        self._check_fitted()
        X = _check_X(X, self.n_features_in_)
        win = self.predict(X)
        W = self.nodes_.whiteners
        y = np.einsum("nij,nj->ni", W[win], X - self.means_[win])
        d2 = np.einsum("ni,ni->n", y, y)
        cal = self.nodes_.calibration
        return special.chdtr(X.shape[1], d2) if cal is None else cal.level(d2)


class EuclideanKohonen(HECKohonen):
    """The classic Kohonen net baseline: Euclidean winners (rho fixed at 1), no mitosis.

    Same API as :class:`HECKohonen`. For the likelihood metrics each node is read as an
    isotropic Gaussian with its own cluster's variance (``trace(S_k) / d + eps``).
    """

    _fixed_rho = 1.0
    _isotropic = True

    def __init__(
        self,
        n_nodes: int = 64,
        *,
        epochs: int = 100,
        eps: float = 1e-4,
        learning_rate: float = 1.0,
        neighbours: int = 4,
        neighbour_rate: float = 0.5,
        neighbourhood_epochs: int = 16,
        prune: bool = False,
        retained_per_node: int = 32,
        update_epochs: int = 5,
        chunk_size: int = 65536,
        bin_size: float | None = None,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        super().__init__(
            n_nodes=n_nodes,
            epochs=epochs,
            rho_step=0.0,
            rho_min=1.0,
            eps=eps,
            learning_rate=learning_rate,
            neighbours=neighbours,
            neighbour_rate=neighbour_rate,
            neighbourhood_epochs=neighbourhood_epochs,
            mitosis=False,
            prune=prune,
            retained_per_node=retained_per_node,
            update_epochs=update_epochs,
            chunk_size=chunk_size,
            bin_size=bin_size,
            levels=(),
            detail_points=None,
            random_state=random_state,
        )
