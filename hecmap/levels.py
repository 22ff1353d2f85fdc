"""Levels of detail from one fit: finer maps nested inside the compact one.

Level 0 is the map :class:`~hecmap.model.HECKohonen` trains (about 200 points per node: the
compact map of the paper, for planning and drawing). Each finer level continues mitosis *inside*
the nodes of the level above:

1. every training point belongs to its node of the coarser level (its *parent*), and competes
   only among that parent's children (the same rule as the model's daughter lock, made
   permanent), so the levels are nested: a point's node at level ``L + 1`` is a child of its node
   at level ``L``;
2. each level starts with one child per parent (the parent itself) and runs ``epochs`` batch
   epochs at ``rho = 0`` (pure Mahalanobis winners): move each child to the mean and covariance
   of the points it won, KS-test the children with at least ``min_points`` points
   (:func:`hecmap.compactness.grouped_ks`) and divide the non-compact ones at the foci of their
   contour (as the model does), prune children that won fewer than ``prune_below`` points;
3. all parents are refined at once: a point is scored only against the (few) children of its
   parent, padded to the widest family, so an epoch costs ``O(N · children per parent)``.

The KS minimum sizes (:data:`DEFAULT_LEVELS`: 60 points) set how fine each compact level gets;
below about 60 points the test can rarely tell a sonar cluster from a Gaussian (measured on
intel-lab: KS minimum 20 adds 46 nodes to 96, 8 adds 2 more), so the finest level, the one
localization climbs on, divides by size instead: every node of :data:`DEFAULT_DETAIL_POINTS`
(20) points or more divides, down to nodes of 10-20 points. In the research runs that level took
success at (0.10 m, 2°) on intel-lab from 63 % (KS levels only) to 87 %.

Each level is a :class:`~hecmap.nodes.Nodes` with its ``parents`` and its contour
:class:`~hecmap.calibration.Calibration` (measured on the same training points).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap.calibration import blend, calibrate
from hecmap.compactness import grouped_ks
from hecmap.nodes import Nodes

__all__ = [
    "DEFAULT_DETAIL_POINTS",
    "DEFAULT_LEVELS",
    "LEVEL_ARRAYS",
    "as_levels",
    "attach_levels",
    "check_levels",
    "describe_levels",
    "fit_levels",
    "level_labels",
    "pack_levels",
    "refine_level",
    "unpack_levels",
    "update_levels",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]

#: KS minimum node sizes of the finer compact levels (level 0 uses the model's
#: ``ks_min_points``, 200).
DEFAULT_LEVELS: tuple[int, ...] = (60,)
#: The finest level divides every node of this many points or more, compact or not (nodes of
#: 10-20 points, the level localization climbs on).
DEFAULT_DETAIL_POINTS = 20


def _families(parent_of_child: IntArray, n_parents: int) -> npt.NDArray[np.intp]:
    """``(P, W)`` table of each parent's children, padded with ``-1`` to the widest family."""
    k = parent_of_child.shape[0]
    order = np.argsort(parent_of_child, kind="stable")
    size = np.bincount(parent_of_child, minlength=n_parents)
    start = np.cumsum(size) - size
    rank = np.arange(k) - np.repeat(start, size)
    table = np.full((n_parents, max(1, int(size.max(initial=1)))), -1, dtype=np.intp)
    table[parent_of_child[order], rank] = order
    return table


def _whiteners(covs: FloatArray) -> FloatArray:
    lam, phi = np.linalg.eigh(covs)
    return np.swapaxes(phi, -1, -2) / np.sqrt(np.maximum(lam, 1e-300))[..., :, None]


def _nearest_child(
    X: FloatArray, owner: IntArray, table: npt.NDArray[np.intp], means: FloatArray, W: FloatArray
) -> IntArray:
    """Each point's nearest child (squared Mahalanobis) among its parent's children, chunked."""
    n, d = X.shape
    width = table.shape[1]
    out = np.empty(n, dtype=np.intp)
    step = max(1, 2_000_000 // max(1, width * d * d))
    for s in range(0, n, step):
        cand = table[owner[s : s + step]]  # (c, W)
        c = np.maximum(cand, 0)
        diff = X[s : s + step, None, :] - means[c]
        y = np.einsum("cwij,cwj->cwi", W[c], diff)
        d2 = np.einsum("cwi,cwi->cw", y, y)
        d2[cand < 0] = np.inf
        out[s : s + step] = cand[np.arange(cand.shape[0]), np.argmin(d2, axis=1)]
    return out


def _moments(
    X: FloatArray, w: FloatArray, lab: IntArray, k: int, eps: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Weighted counts ``(k,)``, means ``(k, d)`` and covariances ``(k, d, d)`` (+ eps I)."""
    d = X.shape[1]
    cnt = np.bincount(lab, w, k).astype(np.float64)
    safe = np.maximum(cnt, 1e-300)
    lo, hi = X.min(axis=0), X.max(axis=0)
    ref = lo + 0.5 * (hi - lo)  # sums about the data's centre: no overflow far out
    Z = X - ref
    mean = np.stack([np.bincount(lab, w * Z[:, i], k) for i in range(d)], axis=1) / safe[:, None]
    diff = Z - mean[lab]
    mean = mean + ref
    cov = np.empty((k, d, d))
    for i in range(d):
        for j in range(i, d):
            cov[:, i, j] = cov[:, j, i] = np.bincount(lab, w * diff[:, i] * diff[:, j], k) / safe
    ridge = eps + 1e-12 * np.trace(cov, axis1=1, axis2=2)  # as the model's: resolvable minor axes
    return cnt, np.asarray(mean, dtype=np.float64), cov + ridge[:, None, None] * np.eye(d)


def _divide(
    means: FloatArray, covs: FloatArray, which: IntArray, eps: float, split_radius: float
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Mitosis of the nodes ``which`` at ``m ± r·sqrt(λ1 - λ2)·e1``; daughter B is appended.

    Returns the new means and covariances and the nodes that actually divided (round nodes,
    whose foci coincide, cannot).
    """
    d = means.shape[1]
    lam, phi = np.linalg.eigh(covs[which] - eps * np.eye(d))
    lam = np.maximum(lam, 0.0)
    l1 = lam[:, -1]
    l2 = lam[:, -2] if d > 1 else np.zeros_like(l1)
    gap = l1 - l2
    ok = gap > eps
    which, l1, l2, gap, e1 = which[ok], l1[ok], l2[ok], gap[ok], phi[ok, :, -1]
    c = split_radius * np.sqrt(gap)
    off = c[:, None] * e1
    shrink = np.maximum(l1 - c**2, l2) - l1
    dcov = covs[which] + shrink[:, None, None] * e1[:, :, None] * e1[:, None, :]
    means = np.concatenate([means, means[which] - off])
    means[which] = means[which] + off
    covs = np.concatenate([covs, dcov])
    covs[which] = dcov
    return means, covs, which


def refine_level(
    X: npt.ArrayLike,
    owner: npt.ArrayLike,
    parent: Nodes,
    *,
    min_points: int,
    by_size: bool = False,
    weights: npt.ArrayLike | None = None,
    epochs: int = 10,
    eps: float = 1e-4,
    alpha: float = 0.05,
    calibrated: bool = True,
    law: str = "beta",
    split_radius: float = 1.0,
    maturity: int = 2,
    prune_below: int = 5,
    max_nodes: int = 4096,
) -> tuple[Nodes, IntArray]:
    """The next finer level inside ``parent``: its nodes (with ``parents``) and each point's node.

    Parameters
    ----------
    X : (N, d)
        The training points; ``owner (N,)`` is each point's node in ``parent``.
    min_points : int
        Nodes with fewer points are not KS-tested (what sets this level's node size).
    by_size : bool
        Divide every node of at least ``min_points`` points, compact or not (a level for
        localization: below ~20 points the KS test passes almost every sonar cluster, so only
        size can make a level finer).
    weights : (N,), optional
        Points standing for several (as in :meth:`HECKohonen.update`); default 1.
    epochs, maturity, prune_below
        Epochs run (the last two only settle, no division); epochs a daughter waits before it is
        tested or pruned; a child winning fewer points is removed (its points go to its siblings).
    eps, alpha, calibrated, law, split_radius
        As in :class:`~hecmap.model.HECKohonen`.
    max_nodes
        Cap on this level's size; when it binds, the largest (by size) or least compact nodes
        divide first.
    """
    pts = np.asarray(X, dtype=np.float64)
    own = np.asarray(owner, dtype=np.intp)
    w = np.ones(pts.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    n_par = parent.n_nodes
    if own.shape != (pts.shape[0],) or (own.size and (own.min() < 0 or own.max() >= n_par)):
        raise ValueError(f"owner must give each of the {pts.shape[0]} points a parent node")
    means = np.array(parent.means)
    covs = np.array(parent.covariances)
    family = np.arange(n_par, dtype=np.intp)  # parent of each child
    age = np.full(n_par, maturity + 1)
    last = int(epochs) - 1
    for t in range(int(epochs) + 2):
        k = means.shape[0]
        lab = _nearest_child(pts, own, _families(family, n_par), means, _whiteners(covs))
        cnt, mean, cov = _moments(pts, w, lab, k, eps)
        has = cnt > 0
        means[has], covs[has] = mean[has], cov[has]
        age += 1
        if t < last - 1:
            if by_size:
                urgency = cnt / float(min_points)  # the largest nodes divide first
            else:
                centre = pts.min(axis=0) + 0.5 * (pts.max(axis=0) - pts.min(axis=0))
                stat, crit = grouped_ks(  # about the points' centre: no rounding far out
                    pts - centre, lab, k, alpha=alpha, calibrated=calibrated, law=law, eps=eps,
                    min_points=min_points,
                )  # fmt: skip
                urgency = stat / np.maximum(crit, 1e-300)  # the least compact first
            bad = np.flatnonzero((urgency >= 1.0 if by_size else urgency > 1.0) & (age > maturity))
            bad = bad[np.argsort(-urgency[bad], kind="stable")][: max(0, max_nodes - k)]
            if bad.size:
                means, covs, born = _divide(means, covs, bad, eps, split_radius)
                family = np.concatenate([family, family[born]])
                age = np.concatenate([age, np.zeros(born.size, dtype=age.dtype)])
                age[born] = 0
                cnt = np.concatenate([cnt, np.full(born.size, float(min_points))])
        # prune dormant children (always keeping one per parent); the two extra epochs after
        # ``epochs`` and the last assignment below give their points to the siblings
        dead = (cnt < prune_below) & (age > maturity)
        if dead.any():
            alive = np.bincount(family[~dead], minlength=n_par)
            dead &= alive[family] > 0
            keep = ~dead
            means, covs, family, age = means[keep], covs[keep], family[keep], age[keep]
    k = means.shape[0]
    lab = _nearest_child(pts, own, _families(family, n_par), means, _whiteners(covs))
    cnt, mean, cov = _moments(pts, w, lab, k, eps)
    has = cnt > 0
    means[has], covs[has] = mean[has], cov[has]
    nodes = Nodes(means, covs, np.rint(cnt).astype(np.int64), family.astype(np.int64))
    return nodes, lab


def fit_levels(
    X: npt.ArrayLike,
    labels: npt.ArrayLike,
    level0: Nodes,
    min_points: Sequence[int] = DEFAULT_LEVELS,
    detail_points: int | None = DEFAULT_DETAIL_POINTS,
    *,
    weights: npt.ArrayLike | None = None,
    **options: Any,
) -> tuple[tuple[Nodes, ...], list[IntArray]]:
    """All the levels of a map: ``level0``, one finer level per entry of ``min_points`` (KS
    test), then with ``detail_points`` a last level divided by size (see :func:`refine_level`).

    ``labels (N,)`` is each training point's level-0 node. Every level comes back calibrated
    (:func:`hecmap.calibration.calibrate`, on the same points). Returns the levels and each
    level's point labels. ``options`` go to :func:`refine_level`.
    """
    pts = np.asarray(X, dtype=np.float64)
    lab = np.asarray(labels, dtype=np.intp)
    levels = [_calibrated(level0, pts, lab)]
    owners = [lab]
    plan = [(int(m), False) for m in min_points]
    if detail_points is not None:
        plan.append((int(detail_points), True))
    for m, by_size in plan:
        nodes, lab = refine_level(
            pts, lab, levels[-1], min_points=m, by_size=by_size, weights=weights, **options
        )
        levels.append(_calibrated(nodes, pts, lab))
        owners.append(lab)
    return tuple(levels), owners


def update_levels(
    old: Sequence[Nodes],
    level0: Nodes,
    same: npt.ArrayLike,
    X: npt.ArrayLike,
    labels: npt.ArrayLike,
    min_points: Sequence[int] = DEFAULT_LEVELS,
    detail_points: int | None = DEFAULT_DETAIL_POINTS,
    *,
    fresh: npt.ArrayLike | None = None,
    weights: npt.ArrayLike | None = None,
    **options: Any,
) -> tuple[Nodes, ...]:
    """The levels of a map after an update, keeping what the update did not remake.

    ``same (K,)`` gives, for each node of the new ``level0``, the node of ``old[0]`` it
    continues (the same node, perhaps with new points), or -1 for a node the update made (seeded,
    or a daughter). The finer levels inside a continued node are kept (they were fitted on all
    its points; an update only has stand-ins for those), and the ``fresh`` points of ``X`` in it
    (default: all) are added to the finer nodes they fall in, down the tree, as the model adds
    them to level 0 (old statistics plus the new points). Nodes the update made are refined from
    their points of ``X`` (``labels`` are level-0 nodes) as :func:`fit_levels` does. Each level's
    calibration is the old one for the continued nodes, blended by share
    (:func:`hecmap.calibration.blend`) with one measured on the remade nodes' points. When
    ``old`` has a different number of levels, everything is refitted.
    """
    pts = np.asarray(X, dtype=np.float64)
    lab = np.asarray(labels, dtype=np.intp)
    same = np.asarray(same, dtype=np.intp)
    w = None if weights is None else np.asarray(weights, dtype=np.float64)
    new_pts = np.ones(pts.shape[0], dtype=bool) if fresh is None else np.asarray(fresh, bool)
    old = check_levels(old)
    n_levels = 1 + len(min_points) + (detail_points is not None)
    changed = np.flatnonzero(same < 0)
    pos = np.full(level0.n_nodes, -1, dtype=np.intp)
    pos[changed] = np.arange(changed.size)
    mine = pos[lab] >= 0
    if len(old) != n_levels or (changed.size and not mine.any()):
        return fit_levels(pts, lab, level0, min_points, detail_points, weights=w, **options)[0]
    sub: tuple[Nodes, ...] = ()
    if changed.size:
        sub, _ = fit_levels(
            pts[mine],
            pos[lab[mine]],
            level0.subset(changed),
            min_points,
            detail_points,
            weights=None if w is None else w[mine],
            **options,
        )
    old_share = float(level0.counts[same >= 0].sum()) / max(float(level0.counts.sum()), 1.0)

    def calibrated(nodes: Nodes, was: Nodes, owner: IntArray) -> Nodes:
        """Unchanged nodes keep their calibration (measured on all their points), the others
        are measured on ``X``, blended by their shares of the points."""
        if was.calibration is None or not changed.size:
            return _calibrated(nodes, pts, owner) if was.calibration is None else _with(nodes, was)
        fresh = calibrate(nodes, pts[mine], owner[mine])
        cal = blend([was.calibration, fresh], [old_share, 1.0 - old_share])
        return Nodes(nodes.means, nodes.covariances, nodes.counts, nodes.parents, cal)

    eps = float(options.get("eps", 1e-4))
    grow = ~mine & new_pts  # new points in continued nodes
    levels = [calibrated(level0, old[0], lab)]
    owner = lab
    new_of_old = np.full(old[0].n_nodes, -1, dtype=np.intp)  # old node -> its index now
    new_of_old[same[same >= 0]] = np.flatnonzero(same >= 0)
    offset = 0  # where the refitted part of the level above starts
    for depth in range(1, n_levels):
        was = old[depth]
        par = _parents_of(was)
        kept = np.flatnonzero(new_of_old[par] >= 0)
        parts_m, parts_c = [was.means[kept]], [was.covariances[kept]]
        parts_n, parts_p = [was.counts[kept]], [new_of_old[par[kept]]]
        if sub:
            s = sub[depth]
            sp = _parents_of(s)
            parts_m.append(s.means)
            parts_c.append(s.covariances)
            parts_n.append(s.counts)
            parts_p.append(changed[sp] if depth == 1 else offset + sp)
        parents = np.concatenate(parts_p).astype(np.int64)
        means, covs = np.concatenate(parts_m), np.concatenate(parts_c)
        counts = np.concatenate(parts_n)
        families = _families(parents.astype(np.intp), levels[-1].n_nodes)
        owner = _nearest_child(pts, owner, families, means, _whiteners(covs))
        if grow.any():
            means, covs, counts = _absorb(
                means, covs, counts, pts[grow], None if w is None else w[grow], owner[grow], eps
            )
        nodes = Nodes(means, covs, counts, parents)
        levels.append(calibrated(nodes, was, owner))
        new_of_old = np.full(was.n_nodes, -1, dtype=np.intp)
        new_of_old[kept] = np.arange(kept.size)
        offset = kept.size
    return check_levels(levels)


def _absorb(
    means: FloatArray,
    covs: FloatArray,
    counts: npt.NDArray[np.int64],
    X: FloatArray,
    w: FloatArray | None,
    lab: IntArray,
    eps: float,
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Nodes ``(means, covs (eps I included), counts)`` with the points ``X`` (weights ``w``)
    added to the nodes ``lab``: the exact pooled mean and covariance of old and new points."""
    k, d = means.shape
    w = np.ones(X.shape[0]) if w is None else w
    n0 = counts.astype(np.float64)
    add = np.bincount(lab, w, k)
    n = n0 + add
    has = add > 0
    dx = X - means[lab]  # about the old mean: exact far from the origin
    sums = np.stack([np.bincount(lab, w * dx[:, i], k) for i in range(d)], axis=1)
    shift = sums / np.maximum(n, 1e-300)[:, None]
    dev = dx - shift[lab]  # about the new mean
    iu, ju = np.triu_indices(d)
    pairs = zip(iu, ju, strict=True)
    s2 = np.stack([np.bincount(lab, w * dev[:, i] * dev[:, j], k) for i, j in pairs], 1)
    scatter = np.zeros((k, d, d))
    scatter[:, iu, ju] = s2
    scatter[:, ju, iu] = s2
    scatter += n0[:, None, None] * (covs - eps * np.eye(d))
    scatter += n0[:, None, None] * shift[:, :, None] * shift[:, None, :]
    out_m, out_c = means.copy(), covs.copy()
    out_m[has] = means[has] + shift[has]
    out_c[has] = scatter[has] / n[has, None, None] + eps * np.eye(d)
    out_n = counts.copy()
    out_n[has] = np.rint(n[has]).astype(np.int64)
    return out_m, out_c, out_n


def _with(nodes: Nodes, was: Nodes) -> Nodes:
    """``nodes`` with the calibration of ``was``."""
    return Nodes(nodes.means, nodes.covariances, nodes.counts, nodes.parents, was.calibration)


def _parents_of(nodes: Nodes) -> IntArray:
    """The ``parents`` of a finer level as an index array (a finer level always has them)."""
    if nodes.parents is None:
        raise ValueError("a finer level needs its parents")
    return np.asarray(nodes.parents, dtype=np.intp)


def _calibrated(nodes: Nodes, X: FloatArray, labels: IntArray) -> Nodes:
    cal = calibrate(nodes, X, labels)
    return Nodes(nodes.means, nodes.covariances, nodes.counts, nodes.parents, cal)


def check_levels(levels: Sequence[Nodes]) -> tuple[Nodes, ...]:
    """``levels`` as a tuple, checked: one dimension, and every finer level's ``parents`` index
    the level above (ValueError naming the level otherwise). Level 0 has no parents."""
    out = tuple(levels)
    if not out:
        raise ValueError("a map needs at least one level")
    for i, nodes in enumerate(out):
        if not isinstance(nodes, Nodes):
            raise ValueError(f"level {i} is a {type(nodes).__name__}, not hecmap.nodes.Nodes")
        if nodes.dim != out[0].dim:
            raise ValueError(f"level {i} has dimension {nodes.dim}, level 0 has {out[0].dim}")
        if i == 0:
            continue
        par = nodes.parents
        if par is None:
            raise ValueError(f"level {i} has no parents (each finer node must name its parent)")
        if par.size and par.max() >= out[i - 1].n_nodes:
            raise ValueError(
                f"level {i} names parent {int(par.max())}, level {i - 1} has "
                f"{out[i - 1].n_nodes} nodes"
            )
    return out


def as_levels(map: Any) -> tuple[Nodes, ...]:
    """The levels of detail of ``map``, coarsest first: a model's or loaded map's ``levels_``,
    a sequence of :class:`Nodes`, or a single level (anything :func:`~hecmap.nodes.as_nodes`
    takes)."""
    from hecmap.nodes import as_nodes

    levels = getattr(map, "levels_", None)
    if levels is not None:
        return check_levels(levels)
    if isinstance(map, list | tuple) and map and all(isinstance(n, Nodes) for n in map):
        return check_levels(map)
    return (as_nodes(map),)


def level_labels(levels: Sequence[Nodes], labels: npt.ArrayLike, level: int) -> IntArray:
    """The level-0 ancestors of node indices ``labels`` of level ``level`` (``parents`` followed
    up the levels)."""
    lab = np.asarray(labels, dtype=np.intp)
    for i in range(int(level), 0, -1):
        par = levels[i].parents
        assert par is not None
        lab = par[lab]
    return lab


# --- flat arrays, for the map file ------------------------------------------------------------

#: The map file's arrays for the levels (format version 2); level 0 stays in ``means_`` etc.
LEVEL_ARRAYS = (
    "level_sizes_",
    "level_means_",
    "level_covariances_",
    "level_counts_",
    "level_parents_",
    "calibration_p_",
    "calibration_radii_",
)


def pack_levels(levels: Sequence[Nodes]) -> dict[str, np.ndarray]:
    """The levels as flat arrays (:data:`LEVEL_ARRAYS`): the finer levels' nodes stacked, every
    level's size, and the calibrations (one row of radii per level; a level without one stores
    its chi-square radii)."""
    from hecmap.calibration import GRID

    levels = check_levels(levels)
    d = levels[0].dim
    fine = levels[1:]
    p = levels[0].calibration.p if levels[0].calibration is not None else GRID
    radii = [_radii_at(n, p) for n in levels]
    return {
        "level_sizes_": np.array([n.n_nodes for n in levels], dtype=np.int64),
        "level_means_": np.concatenate([n.means for n in fine]) if fine else np.zeros((0, d)),
        "level_covariances_": (
            np.concatenate([n.covariances for n in fine]) if fine else np.zeros((0, d, d))
        ),
        "level_counts_": (
            np.concatenate([n.counts for n in fine]) if fine else np.zeros(0, np.int64)
        ),
        "level_parents_": (
            np.concatenate([n.parents for n in fine if n.parents is not None])
            if fine
            else np.zeros(0, np.int64)
        ),
        "calibration_p_": np.asarray(p, dtype=np.float64),
        "calibration_radii_": np.asarray(radii, dtype=np.float64).reshape(len(levels), -1),
    }


def _radii_at(nodes: Nodes, p: FloatArray) -> FloatArray:
    """A level's contour radii at the confidences ``p`` (its stored ones when they match)."""
    from hecmap.nodes import chi2_radius

    cal = nodes.calibration
    if cal is not None and np.array_equal(cal.p, p):
        return cal.radii
    r = chi2_radius(p, nodes.dim) if cal is None else cal.radius(p)
    return np.asarray(np.maximum.accumulate(r), dtype=np.float64)


def unpack_levels(arrays: dict[str, np.ndarray], level0: Nodes) -> tuple[Nodes, ...]:
    """The levels from :func:`pack_levels`' arrays and level 0 (ValueError naming the field
    when they do not fit together)."""
    from hecmap.calibration import Calibration

    missing = [n for n in LEVEL_ARRAYS if n not in arrays]
    if missing:
        raise ValueError(f"field {missing[0]!r} is missing")
    sizes = arrays["level_sizes_"]
    d = level0.dim
    if sizes.ndim != 1 or sizes.size < 1 or sizes[0] != level0.n_nodes or np.any(sizes < 1):
        raise ValueError(
            f"field 'level_sizes_' {sizes.tolist()} must start with level 0's "
            f"{level0.n_nodes} nodes, every level >= 1 node"
        )
    total = int(sizes[1:].sum())
    for name, shape in (
        ("level_means_", (total, d)),
        ("level_covariances_", (total, d, d)),
        ("level_counts_", (total,)),
        ("level_parents_", (total,)),
        ("calibration_radii_", (sizes.size, arrays["calibration_p_"].size)),
    ):
        if arrays[name].shape != shape:
            raise ValueError(f"field {name!r} has shape {arrays[name].shape}, expected {shape}")
    cov = arrays["level_covariances_"]
    if total:
        lowest = np.linalg.eigvalsh(0.5 * (cov + np.swapaxes(cov, 1, 2))).min(axis=1)
        if not np.all(lowest > 0.0):
            raise ValueError(
                f"field 'level_covariances_' is not positive-definite at row "
                f"{int(np.flatnonzero(~(lowest > 0.0))[0])}"
            )
    p, radii = arrays["calibration_p_"], arrays["calibration_radii_"]
    try:
        cals = [Calibration(p, radii[i], d) for i in range(sizes.size)]
    except ValueError as exc:
        raise ValueError(f"field 'calibration_radii_': {exc}") from None
    levels = [Nodes(level0.means, level0.covariances, level0.counts, None, cals[0])]
    start = 0
    for i, k in enumerate(sizes[1:].tolist(), start=1):
        sl = slice(start, start + k)
        par = arrays["level_parents_"][sl]
        if par.size and (par.min() < 0 or par.max() >= sizes[i - 1]):
            raise ValueError(f"field 'level_parents_' names nodes outside level {i - 1}")
        levels.append(
            Nodes(arrays["level_means_"][sl], cov[sl], arrays["level_counts_"][sl], par, cals[i])
        )
        start += k
    return check_levels(levels)


def attach_levels(model: Any, levels: Sequence[Nodes]) -> None:
    """Give a model (fitted, or loaded from a file) these levels, built from its current
    ``means_`` and ``covariances_``: ``levels_`` and ``nodes_`` return them until those arrays
    are replaced (an epoch, an update, or a caller assigning new ones)."""
    model._levels = check_levels(levels)
    model._levels_of = (model.means_, model.covariances_)


def describe_levels(levels: Sequence[Nodes]) -> list[dict[str, Any]]:
    """One JSON-ready summary per level: index, nodes, points per node, whether its contours are
    calibrated, and its whitened 0.9-contour radius (chi-square: 2.146)."""
    return [
        {
            "level": i,
            "nodes": n.n_nodes,
            "points_per_node": float(n.counts.sum()) / max(1, n.n_nodes),
            "calibrated": n.calibration is not None,
            "radius_90": float(n.radius(0.9)),
        }
        for i, n in enumerate(levels)
    ]
