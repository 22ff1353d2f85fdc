"""The map value type: a set of Gaussian nodes, and the frames every consumer derives from them.

A map *is* its nodes: node ``k`` is a Gaussian with mean ``m_k (d,)`` and covariance
``C_k (d, d)``, and it won ``counts[k]`` training points. Contours, planning, localization,
metrics, rendering, the map file and the inspector all take a :class:`Nodes` (or anything
:func:`as_nodes` turns into one, such as a fitted :class:`~hecmap.model.HECKohonen`).

The eigen-decomposition ``C_k = Φ_k Λ_k Φ_k^T`` is done once per value, lazily, and shared:

* ``eigenvalues (K, d)``: descending (major axis first), floored at :data:`VARIANCE_FLOOR`;
* ``eigenvectors (K, d, d)``: the matching unit axes as columns, a proper rotation (det +1);
* ``axes = Φ Λ^1/2``: maps the whitened unit sphere onto the node's 1-sigma contour;
* ``whiteners = Λ^-1/2 Φ^T``: ``|W_k (x - m_k)|²`` is the squared Mahalanobis distance.

A :class:`Nodes` is immutable (its arrays are read-only), so it can be shared between threads
and cached against.

A level of detail finer than a map's first knows its ``parents``: ``parents[k]`` is the node of
the previous (coarser) level that node ``k`` subdivides (see :mod:`hecmap.levels`). A map may also
carry a :class:`~hecmap.calibration.Calibration`, the contour radii measured on its training
points; :meth:`Nodes.radius` then uses it (see :mod:`hecmap.calibration`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias

import numpy as np
import numpy.typing as npt
from scipy.special import logsumexp
from scipy.stats import chi2

if TYPE_CHECKING:
    from hecmap.calibration import Calibration

__all__ = [
    "VARIANCE_FLOOR",
    "HasNodes",
    "MapLike",
    "Nodes",
    "as_nodes",
    "chi2_radius",
    "principal_axes",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: The one floor on a node's variances (squared metres), applied to its eigenvalues: the larger
#: of this absolute floor and ``1e-12`` of the node's major variance. A degenerate node (all its
#: points on a line, or one point) still has finite whiteners and a valid, if thin, contour.
VARIANCE_FLOOR = 1e-12
_RELATIVE_FLOOR = 1e-12


def chi2_radius(p: float | npt.ArrayLike, d: int = 2) -> Any:
    """Whitened radius ``sqrt(chi2.ppf(p, d))`` of a d-dimensional Gaussian's p-contour.

    The Mahalanobis distance inside which a fraction ``p`` of a true Gaussian's points fall
    (2-D: ``sqrt(-2 ln(1 - p))``, 2.146 at p = 0.9). ``p`` must lie in [0, 1).
    """
    arr = np.asarray(p, dtype=np.float64)
    if np.any(~np.isfinite(arr)) or np.any(arr < 0.0) or np.any(arr >= 1.0):
        raise ValueError(f"confidence p must lie in [0, 1), got {p!r}")
    if int(d) < 1:
        raise ValueError(f"dimension d must be >= 1, got {d!r}")
    r = np.sqrt(chi2.ppf(arr, int(d)))
    return float(r) if r.ndim == 0 else r


def principal_axes(covariances: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """The one eigen-decomposition: variances ``(K, d)`` and unit axes ``(K, d, d)`` of
    covariances ``(K, d, d)``.

    Variances come major first, floored at the larger of :data:`VARIANCE_FLOOR` and ``1e-12``
    of the major one; the axes are the matching columns, a proper rotation (determinant +1).
    :class:`Nodes` derives all its frames from this; the model uses it for a node's split axis.
    """
    cov = np.asarray(covariances, dtype=np.float64)
    lam, phi = np.linalg.eigh(cov)  # ascending
    lam = lam[..., ::-1]
    phi = phi[..., :, ::-1].copy()
    top = np.abs(lam[..., :1])
    lam = np.maximum(lam, np.maximum(VARIANCE_FLOOR, _RELATIVE_FLOOR * top))
    # A proper rotation (det +1) keeps 2-D rings counter-clockwise and mesh faces outward.
    if phi.size:
        phi[_det(phi) < 0.0, :, -1] *= -1.0
    return lam, phi


def _det(phi: FloatArray) -> FloatArray:
    """Determinants of a stack of small matrices ``(K, d, d)`` (closed forms up to d = 3, which
    are several times faster than ``np.linalg.det`` on short stacks)."""
    d = phi.shape[-1]
    if d == 1:
        return phi[:, 0, 0]
    if d == 2:
        return phi[:, 0, 0] * phi[:, 1, 1] - phi[:, 0, 1] * phi[:, 1, 0]
    if d == 3:
        return np.einsum("ki,ki->k", phi[:, 0], np.cross(phi[:, 1], phi[:, 2]))
    return np.asarray(np.linalg.det(phi), dtype=np.float64)


def _readonly(a: npt.ArrayLike, dtype: Any) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True, order="C")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Nodes:
    """Gaussian nodes: ``means (K, d)``, ``covariances (K, d, d)``, ``counts (K,)``.

    Optional: ``parents (K,)``, each node's parent in the previous level of detail (None for a
    map's first level), and ``calibration``, the measured contour radii (None: chi-square).
    Built from any array-likes (copied, made read-only, covariances symmetrized); raises
    ``ValueError`` naming the field when the shapes disagree or a value is not finite.
    ``explored`` is the region the map's sensor saw free (a shapely Polygon or MultiPolygon,
    see :mod:`hecmap.explored`), or None when unknown.
    """

    means: FloatArray
    covariances: FloatArray
    counts: IntArray
    parents: IntArray | None = None
    calibration: Calibration | None = None
    explored: Any = None

    def __post_init__(self) -> None:
        m = np.asarray(self.means, dtype=np.float64)
        if m.ndim != 2 or m.shape[1] < 1:
            raise ValueError(f"node means must have shape (K, d), got {m.shape}")
        k, d = m.shape
        c = np.asarray(self.covariances, dtype=np.float64)
        if c.shape != (k, d, d):
            raise ValueError(f"node covariances must have shape {(k, d, d)}, got {c.shape}")
        n = np.asarray(self.counts)
        if n.shape != (k,):
            raise ValueError(f"node counts must have shape {(k,)}, got {n.shape}")
        if not np.isfinite(m).all():
            raise ValueError("node means contain NaN or infinite values")
        if not np.isfinite(c).all():
            raise ValueError("node covariances contain NaN or infinite values")
        if not np.isfinite(n.astype(np.float64)).all() or (n < 0).any():
            raise ValueError("node counts must be finite and >= 0")
        if self.explored is not None and getattr(self.explored, "geom_type", None) not in (
            "Polygon",
            "MultiPolygon",
        ):
            raise ValueError(
                f"explored must be a shapely Polygon or MultiPolygon, got {type(self.explored)}"
            )
        object.__setattr__(self, "means", _readonly(m, np.float64))
        object.__setattr__(self, "covariances", _readonly(0.5 * (c + c.swapaxes(1, 2)), np.float64))
        object.__setattr__(self, "counts", _readonly(np.rint(n), np.int64))
        if self.parents is not None:
            par = np.asarray(self.parents)
            if par.shape != (k,) or par.dtype.kind not in "iu" or (k and par.min() < 0):
                raise ValueError(f"node parents must be {k} indices >= 0, got shape {par.shape}")
            object.__setattr__(self, "parents", _readonly(par, np.int64))
        cal = self.calibration
        if cal is not None and getattr(cal, "dim", d) != d:
            raise ValueError(f"node calibration is for dimension {cal.dim}, the nodes have {d}")

    # -- size ------------------------------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        """``K``, the number of nodes."""
        return int(self.means.shape[0])

    @property
    def dim(self) -> int:
        """``d``, the dimension of the space."""
        return int(self.means.shape[1])

    def __len__(self) -> int:
        return self.n_nodes

    # -- the shared frames (computed once) --------------------------------------------------------

    @cached_property
    def _eigh(self) -> tuple[FloatArray, FloatArray]:
        lam, phi = principal_axes(self.covariances)
        return _readonly(lam, np.float64), _readonly(phi, np.float64)

    @property
    def eigenvalues(self) -> FloatArray:
        """Variances along each node's axes, ``(K, d)``, major first, floored."""
        return self._eigh[0]

    @property
    def eigenvectors(self) -> FloatArray:
        """Unit axes as columns, ``(K, d, d)``, major first, determinant +1."""
        return self._eigh[1]

    @cached_property
    def sigmas(self) -> FloatArray:
        """Standard deviations along each node's axes, ``(K, d)``, major first."""
        return _readonly(np.sqrt(self.eigenvalues), np.float64)

    @cached_property
    def axes(self) -> FloatArray:
        """``A_k = Φ_k Λ_k^1/2``, ``(K, d, d)``: ``A A^T = C``; columns are the scaled axes."""
        return _readonly(self.eigenvectors * self.sigmas[:, None, :], np.float64)

    @cached_property
    def whiteners(self) -> FloatArray:
        """``W_k = Λ_k^-1/2 Φ_k^T``, ``(K, d, d)``: ``W^T W = C^-1`` (with the floor)."""
        w = np.swapaxes(self.eigenvectors, 1, 2) / self.sigmas[:, :, None]
        return _readonly(w, np.float64)

    @cached_property
    def log_det(self) -> FloatArray:
        """``log det C_k``, ``(K,)`` (with the floor)."""
        return _readonly(np.log(self.eigenvalues).sum(axis=1), np.float64)

    @cached_property
    def weights(self) -> FloatArray:
        """Mixture weights ``(K,)`` proportional to the counts (uniform when all are 0)."""
        c = self.counts.astype(np.float64)
        total = c.sum()
        w = c / total if total > 0 else np.full(c.shape, 1.0 / max(c.size, 1))
        return _readonly(w, np.float64)

    # -- queries ---------------------------------------------------------------------------------

    def radius(self, p: float | npt.ArrayLike, *, calibrated: bool = True) -> Any:
        """Whitened radius of the nodes' p-confidence contour.

        The calibrated radius when the nodes carry a calibration (and ``calibrated``), else the
        chi-square radius :func:`chi2_radius`. Scalar p in, float out.
        """
        if calibrated and self.calibration is not None:
            return self.calibration.radius(p)
        return chi2_radius(p, self.dim)

    def confidence(self, r: float | npt.ArrayLike) -> Any:
        """The confidence p whose contour has whitened radius r: the inverse of :meth:`radius`
        (keep the two in step; 0 for r <= 0)."""
        arr = np.asarray(r, dtype=np.float64)
        if np.any(np.isnan(arr)):
            raise ValueError(f"contour radius must not be NaN, got {r!r}")
        d2 = np.square(np.maximum(arr, 0.0))
        if self.calibration is not None:
            out = np.asarray(self.calibration.level(d2), dtype=np.float64)
        else:
            out = chi2.cdf(d2, self.dim)
        return float(out) if out.ndim == 0 else out

    def mahalanobis(self, X: npt.ArrayLike, chunk: int = 65536) -> FloatArray:
        """Squared Mahalanobis distances ``(N, K)`` of points ``X (N, d)`` to every node."""
        pts = np.asarray(X, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"points must have shape (N, {self.dim}), got {pts.shape}")
        k, d = self.n_nodes, self.dim
        out = np.empty((pts.shape[0], k))
        step = max(1, min(int(chunk), 4_000_000 // max(1, k * d)))
        for s in range(0, pts.shape[0], step):
            diff = pts[s : s + step, None, :] - self.means[None, :, :]
            y = np.einsum("kij,ckj->cki", self.whiteners, diff)
            out[s : s + step] = np.einsum("cki,cki->ck", y, y)
        return out

    def nearest(self, X: npt.ArrayLike, chunk: int = 65536) -> tuple[IntArray, FloatArray]:
        """Each point's nearest node ``(N,)`` by Mahalanobis distance, and that squared
        distance ``(N,)``, without holding the whole ``(N, K)`` table."""
        pts = np.asarray(X, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"points must have shape (N, {self.dim}), got {pts.shape}")
        index = np.zeros(pts.shape[0], dtype=np.int64)
        d2 = np.full(pts.shape[0], np.inf)
        if self.n_nodes == 0:
            return index, d2
        step = max(1, min(int(chunk), 4_000_000 // max(1, self.n_nodes * self.dim)))
        for s in range(0, pts.shape[0], step):
            table = self.mahalanobis(pts[s : s + step], chunk)
            index[s : s + step] = table.argmin(axis=1)
            d2[s : s + step] = np.take_along_axis(table, index[s : s + step, None], axis=1)[:, 0]
        return index, d2

    def outside(
        self, X: npt.ArrayLike, p: float, *, calibrated: bool = True, chunk: int = 65536
    ) -> BoolArray:
        """Which points ``(N,)`` lie outside every node's p-confidence contour: what the map
        does not explain at confidence p (all of them when there are no nodes)."""
        r = float(self.radius(p, calibrated=calibrated))
        return np.asarray(self.nearest(X, chunk)[1] > r * r)

    def log_density(self, X: npt.ArrayLike, chunk: int = 65536) -> FloatArray:
        """Log-likelihood ``(N,)`` of points ``X (N, d)`` under the nodes read as a Gaussian
        mixture, weights proportional to the counts (nodes that won no point take no part)."""
        pts = np.asarray(X, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != self.dim:
            raise ValueError(f"points must have shape (N, {self.dim}), got {pts.shape}")
        live = np.flatnonzero(self.weights > 0)
        logw = np.log(self.weights[live])
        logdet = self.log_det[live]
        norm = self.dim * math.log(2.0 * math.pi)
        out = np.empty(pts.shape[0])
        step = max(1, min(int(chunk), 4_000_000 // max(1, self.n_nodes * self.dim)))
        for s in range(0, pts.shape[0], step):
            d2 = self.mahalanobis(pts[s : s + step], chunk)[:, live]
            lg = -0.5 * (d2 + logdet[None, :] + norm)
            out[s : s + step] = logsumexp(lg + logw[None, :], axis=1)
        return out

    def subset(self, index: npt.ArrayLike) -> Nodes:
        """The nodes selected by a boolean mask or an index array, as a new value."""
        i = np.asarray(index)
        parents = None if self.parents is None else self.parents[i]
        return Nodes(
            self.means[i],
            self.covariances[i],
            self.counts[i],
            parents,
            self.calibration,
            self.explored,
        )


class HasNodes(Protocol):
    """Anything that carries a map as a ``nodes_`` attribute (a fitted model, a loaded map)."""

    @property
    def nodes_(self) -> Nodes: ...


#: What every consumer's ``map`` argument accepts (see :func:`as_nodes`).
MapLike: TypeAlias = "Nodes | HasNodes"


def as_nodes(map: Any) -> Nodes:
    """The nodes of ``map``: a :class:`Nodes` itself, or anything with a ``nodes_`` attribute
    (a fitted model, a loaded map). Raises ``ValueError`` for anything else or an unfitted model."""
    if isinstance(map, Nodes):
        return map
    nodes = getattr(map, "nodes_", None)
    if isinstance(nodes, Nodes):
        return nodes
    if hasattr(type(map), "nodes_"):
        raise ValueError(f"this {type(map).__name__} is not fitted yet; call fit(X) first")
    raise ValueError(
        f"expected a map (hecmap.nodes.Nodes or a fitted model with nodes_), "
        f"got {type(map).__name__}"
    )
