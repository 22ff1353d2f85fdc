"""Free space in the match: a return where the map's own beams saw nothing is unlikely there.

An HEC map's score (:class:`~hecmap.localize.HECScorer`) says how well a pose puts a scan's
returns on the map's surfaces; a return far from every surface costs a bounded amount, the
*outlier floor* (a stray echo, uniform along a beam). But the map knows more than its surfaces:
its explored space (:func:`hecmap.explored.explored_space`, the fans its own beams swept) is
space those beams saw empty. A return lying deep inside it (more than ``margin`` m from its
edge) contradicts the map: the pose is wrong, or the world changed there. So such a return's
outlier density is ``factor`` times lower (``factor`` = 10 costs it ln 10 = 2.3 nats more at
the floor): at a look-alike pose, which explains the window as well as the truth, more returns
fall in seen-free space than at the true pose, and the climb now tells the two apart.

The field is ``log((1 - outlier) · nodes + outlier / OUTLIER_RANGE / f)``, ``f`` = ``factor``
for a deep return and 1 elsewhere; a return on a surface (the nodes' term dominating) keeps its
score. The margin keeps the edges of explored space (where the map's walls are) out of it, and
the sonar cone's width: the fans of a wide beam reach a little past the surface that echoed.

:class:`FreeSpace` rasterizes the explored space shrunk by ``margin`` once per map (a boolean
raster of ``resolution`` m cells, looked up by nearest cell: one index per return in the climb's
innermost loop); :class:`FreeSpaceScorer` wraps a scorer and its focus cache;
:func:`with_free_space` wraps every stage of a coarse-to-fine scorer. The tracker's
``free_space=True`` scores its climbs this way (:mod:`hecmap.tracking`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import shapely

from hecmap.localize import (
    OUTLIER_RANGE,
    PreparedScan,
    WholeFocus,
    WrappedFocus,
    WrapperScorer,
)
from hecmap.occupancy import cells_inside

__all__ = ["FACTOR", "MARGIN", "RESOLUTION", "FreeSpace", "FreeSpaceScorer", "with_free_space"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: A return deeper than this (m) inside the explored space lies where the map's beams saw free:
#: past the sonar cone's reach beyond the surface that echoed and the map's wall nodes' width.
MARGIN = 0.3
#: How many times less likely a stray echo is there than elsewhere (ln 10 = 2.3 nats).
FACTOR = 10.0
#: The raster's cell (m): the deep region's edge is known to half of it.
RESOLUTION = 0.05
#: At most this many raster cells (the cell grows beyond it: a 5 cm raster of a 200 m square).
MAX_CELLS = 16_000_000


class FreeSpace:
    """Where the explored space ``region`` lies more than ``margin`` m inside its edge, as a
    boolean raster of ``resolution`` m cells over its bounds (built once; :meth:`deep` looks
    points up by their cell). Raises ``ValueError`` for an empty region or a bad number."""

    def __init__(
        self, region: Any, *, margin: float = MARGIN, resolution: float = RESOLUTION
    ) -> None:
        if region is None or shapely.is_empty(region):
            raise ValueError("free space needs a map with an explored space (none given)")
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be a finite number >= 0 m, got {margin!r}")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"resolution must be > 0 m, got {resolution!r}")
        self.margin = float(margin)
        deep = shapely.buffer(region, -self.margin) if self.margin > 0 else region
        x0, y0, x1, y1 = shapely.bounds(region)
        res = float(resolution)
        cells = (x1 - x0) * (y1 - y0) / res**2
        if cells > MAX_CELLS:
            res *= math.sqrt(cells / MAX_CELLS)
        self.resolution = res
        self.origin = np.array([x0, y0], dtype=np.float64)
        w = max(1, math.ceil((x1 - x0) / res))
        h = max(1, math.ceil((y1 - y0) / res))
        self.shape = (h, w)
        mask = np.zeros((h, w), dtype=bool)
        cx = x0 + res * (np.arange(w) + 0.5)
        cy = y0 + res * (np.arange(h) + 0.5)
        block = max(1, 1_000_000 // w)
        for r0 in range(0, h, block):  # rows in blocks: bounded memory
            rows = cy[r0 : r0 + block]
            mask[r0 : r0 + rows.size] = cells_inside(deep, cx, rows)
        # One cell of False all round: every point off the raster looks up a False cell.
        self._mask = np.pad(mask, 1).ravel()
        self._w = w + 2
        self._top = np.array([w + 1.0, h + 1.0])  # the last cell coordinate (the far pad)

    @property
    def area(self) -> float:
        """Area (m²) of the deep region, as rasterized."""
        return float(np.count_nonzero(self._mask)) * self.resolution**2

    def deep(self, world: FloatArray) -> BoolArray:
        """Which world points ``(..., 2)`` lie deep inside the explored space (shape ``(...)``)."""
        w = np.asarray(world, dtype=np.float64)
        uv = np.moveaxis((w - self.origin) * (1.0 / self.resolution) + 1.0, -1, 0)
        return self._lookup(np.ascontiguousarray(uv))

    def deep_at(self, samples: FloatArray, poses: FloatArray) -> BoolArray:
        """Which robot-frame ``samples (S, 2)`` lie deep at each of ``poses (P, 3)``: ``(P, S)``
        (the world transform and the raster's cell coordinates in one product: the climb's
        innermost loop)."""
        k = 1.0 / self.resolution
        c, s = k * np.cos(poses[:, 2]), k * np.sin(poses[:, 2])
        rot = np.stack((np.stack((c, -s), -1), np.stack((s, c), -1)), 0)  # (2, P, 2)
        uv = rot @ samples.T  # (2, P, S): cell coordinates, before the shift
        uv += ((poses[:, :2] - self.origin) * k + 1.0).T[:, :, None]
        return self._lookup(uv)

    def _lookup(self, uv: FloatArray) -> BoolArray:
        """The mask at cell coordinates ``uv (2, ...)`` (the pad counted; clipped into it, in
        place): truncation floors them, and whatever is off the raster lands in the pad."""
        np.maximum(uv, 0.0, out=uv)
        np.minimum(uv, self._top.reshape((2,) + (1,) * (uv.ndim - 1)), out=uv)
        cells = uv.astype(np.intp)
        idx = cells[1] * self._w
        idx += cells[0]
        return np.asarray(self._mask[idx])


def _outlier_density(scorer: Any) -> float:
    """The outlier floor's density ``outlier / OUTLIER_RANGE`` of an HEC or point-map scorer
    (a :class:`~hecmap.mapping.UnionScorer`'s: its base's, the learned points share it)."""
    base = getattr(scorer, "base", scorer)
    outlier = getattr(base, "outlier", None)
    if getattr(base, "kind", "") not in ("hec", "points") or outlier is None:
        raise ValueError(
            f"free space needs a scorer with an outlier floor (an HEC map or a point map), got "
            f"a {type(base).__name__}: a certainty grid scores free space along its beams already"
        )
    return float(outlier) / OUTLIER_RANGE


class FreeSpaceScorer(WrapperScorer):
    """``base`` (an HEC, point-map or union scorer) with the outlier density of every return
    that :class:`FreeSpace` ``space`` finds deep in explored space divided by ``factor``.

    The base field is ``log(L + w)``, ``L`` the surfaces' likelihood and ``w`` the outlier
    density; a deep return's is ``log(L + w / factor)``, recovered from the base's value, so
    the base's focus cache (:meth:`focus`) serves it unchanged. ``explained`` is the base's.
    """

    def __init__(self, base: Any, space: FreeSpace, *, factor: float = FACTOR) -> None:
        if not (math.isfinite(factor) and factor >= 1.0):
            raise ValueError(f"factor must be a finite number >= 1, got {factor!r}")
        self.base, self.space, self.factor = base, space, float(factor)
        self._w_out = _outlier_density(base)
        self.kind = base.kind
        self.bounds = base.bounds
        self.start_bounds = getattr(base, "start_bounds", base.bounds)

    def penalize(self, values: FloatArray, deep: BoolArray) -> FloatArray:
        """Base field ``values (...)`` with those of the ``deep (...)`` returns lowered."""
        if not deep.any():
            return values
        v = values[deep]
        surfaces = np.maximum(np.exp(v) - self._w_out, 0.0)
        out = values.copy()
        out[deep] = np.log(surfaces + self._w_out / self.factor)
        return out

    def field(self, world: FloatArray) -> FloatArray:
        values = np.asarray(self.base.field(world), dtype=np.float64)
        return self.penalize(values, self.space.deep(world))

    def explained(self, world: FloatArray) -> BoolArray:
        return np.asarray(self.base.explained(world), dtype=bool)

    def focus(self, scan: PreparedScan, pose: FloatArray, slack: float) -> Any:
        """The base's focus cache with the deep returns lowered (a plain one without it)."""
        make = getattr(self.base, "focus", None)
        base = None if make is None else make(scan, pose, slack)
        if base is None or not hasattr(base, "values"):
            return WholeFocus(self, scan, pose, slack)
        return _FreeSpaceFocus(self, scan, base)


class _FreeSpaceFocus(WrappedFocus):
    """The base's focus for the surfaces, the raster for the deep returns."""

    def values(self, poses: FloatArray) -> FloatArray:
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        deep = self.scorer.space.deep_at(self.scan.samples, poses)  # (P, S)
        return self.scorer.penalize(np.asarray(self.base.values(poses)), deep)


def with_free_space(
    scorer: Any,
    region: Any,
    *,
    margin: float = MARGIN,
    factor: float = FACTOR,
    resolution: float = RESOLUTION,
) -> Any:
    """``scorer`` (from :func:`~hecmap.localize.make_scorer`, or a union with learned points)
    scoring returns deep in the explored space ``region`` as :class:`FreeSpaceScorer` does;
    every stage of a coarse-to-fine scorer, one raster for all. Raises ``ValueError`` without
    a region or for a certainty grid's scorer."""
    from hecmap.coarse_to_fine import StagedScorer

    space = region if isinstance(region, FreeSpace) else None
    if space is None:
        space = FreeSpace(region, margin=margin, resolution=resolution)
    if isinstance(scorer, StagedScorer):
        return StagedScorer(
            [(FreeSpaceScorer(sc, space, factor=factor), st) for sc, st in scorer.stages]
        )
    return FreeSpaceScorer(scorer, space, factor=factor)
