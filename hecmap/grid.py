"""Certainty (occupancy) grids: the baseline a HEC map is compared with.

A :class:`CertaintyGrid` stores one log-odds value per square cell, in the style of Moravec and
Elfes' sonar certainty grids ("High resolution maps from wide angle sonar", 1985; Elfes 1989).
Each sonar reading of range ``r`` is a cone of half-angle ``beam_width / 2`` from the transducer:

* the cells on the arc at distance ``r`` (within ``± tolerance``) receive *occupied* evidence —
  something is there, somewhere on the arc;
* the cells inside the cone before the arc receive *free* evidence — nothing was closer.

Both are weighted as in Elfes' model: strongest on the beam axis, falling to zero at the cone
edge (``1 - (θ/ω)²``); occupied evidence peaks at the measured range, free evidence is strongest
near the transducer. A laser beam (``beam_width == 0``) degenerates to a single ray.

Rasterisation is vectorised over readings: every reading's cone is sampled on a polar lattice
(about two samples per cell side), each sample carries the evidence density times the area of
cell it stands for (``ρ dρ dθ / resolution²``; ``dρ / resolution`` for a ray), and all samples of
a batch of readings are accumulated into the grid at once with :func:`numpy.bincount`. The
evidence a cell receives from one reading is therefore an area integral of the inverse sensor
model over the cell (midpoint rule: within ~2 % at two samples per cell side), not a count of how
many samples happened to land in it.

Evidence from all readings is summed, then clipped to ``± clamp``: the grid is the batch result of
independent log-odds updates, so it does not depend on the order of the readings.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hecmap.log import SonarLog
from hecmap.se2 import compose

__all__ = [
    "MAX_CELLS",
    "CertaintyGrid",
    "grid_bounds",
    "grid_nbytes",
    "grid_shape",
    "log_grid_bounds",
]

FloatArray = npt.NDArray[np.float64]

#: Largest grid :class:`CertaintyGrid` will allocate (cells); 10^8 float32 cells are 400 MB.
MAX_CELLS = 100_000_000

#: Cone samples rasterised per batch: bounds the temporary memory (about 60 bytes a sample).
_SAMPLE_BATCH = 1_000_000


def _logit(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


def grid_bounds(
    points: FloatArray, resolution: float, margin: float = 0.0
) -> tuple[float, float, float, float]:
    """Bounds ``(xmin, ymin, xmax, ymax)`` enclosing ``points`` (N, 2) plus ``margin``.

    The lower-left corner is snapped to a multiple of ``resolution`` so grids built from
    overlapping data share cell boundaries.
    """
    pts = np.asarray(points, dtype=np.float64)
    finite = pts[np.all(np.isfinite(pts), axis=1)] if pts.size else pts.reshape(0, 2)
    if finite.shape[0] == 0:
        lo = np.zeros(2)
        hi = np.zeros(2)
    else:
        lo = finite.min(axis=0)
        hi = finite.max(axis=0)
    lo = np.floor((lo - margin) / resolution) * resolution
    hi = hi + margin
    hi = np.maximum(hi, lo + resolution)
    return (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))


def _beams(
    log: SonarLog, free_on_miss: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """World geometry of the readings a grid uses: sensor xy (N, 2), beam axis angle (N,),
    reach (N,) (the range of a hit, ``max_range`` for a miss) and whether each is a hit (N,)."""
    rng = np.asarray(log.range, dtype=np.float64)
    hit = log.valid()
    use = hit.copy()
    if free_on_miss and np.isfinite(log.max_range):
        use |= np.isfinite(rng) & (rng >= log.max_range)
    pose = log.pose[use]
    mount = np.column_stack((log.offset[use], np.zeros(pose.shape[0])))  # transducer in the robot
    sensor = compose(pose, mount)[:, :2]
    axis = pose[:, 2] + log.bearing[use]
    is_hit = hit[use]
    reach = np.where(is_hit, rng[use], log.max_range)
    ok = np.all(np.isfinite(sensor), axis=1) & np.isfinite(axis) & np.isfinite(reach)
    return sensor[ok], axis[ok], reach[ok], is_hit[ok]


def _beam_bounds(
    sensor: FloatArray,
    axis: FloatArray,
    reach: FloatArray,
    is_hit: npt.NDArray[np.bool_],
    resolution: float,
    tolerance: float,
) -> tuple[float, float, float, float]:
    ends = sensor + reach[:, None] * np.column_stack((np.cos(axis), np.sin(axis)))
    return grid_bounds(np.vstack((sensor, ends[is_hit])), resolution, margin=tolerance + resolution)


def log_grid_bounds(
    log: SonarLog, resolution: float = 0.05, tolerance: float | None = None
) -> tuple[float, float, float, float]:
    """The bounds :meth:`CertaintyGrid.from_log` gives a grid of ``log`` by default.

    That is the box around every sensor position and every return, padded by the occupied band
    and one cell. For a ``kind="points"`` log, the box of the points padded by one cell.
    """
    res = _check_resolution(resolution)
    if log.kind == "points":
        return grid_bounds(log.points(), res, margin=res)
    tol = max(res, 0.05) if tolerance is None else float(tolerance)
    return _beam_bounds(*_beams(log), res, tol)


def grid_shape(bounds: tuple[float, float, float, float], resolution: float) -> tuple[int, int]:
    """``(H, W)`` of a grid of cell side ``resolution`` covering ``bounds``."""
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    if not all(np.isfinite(v) for v in (xmin, ymin, xmax, ymax)):
        raise ValueError(f"grid bounds must be finite, got {bounds!r}")
    if xmax <= xmin or ymax <= ymin:
        raise ValueError(f"grid bounds need xmax > xmin and ymax > ymin, got {bounds!r}")
    width = max(1, int(np.ceil((xmax - xmin) / resolution - 1e-9)))
    height = max(1, int(np.ceil((ymax - ymin) / resolution - 1e-9)))
    return height, width


def grid_nbytes(log: SonarLog, resolution: float = 0.05) -> int:
    """Bytes of the float32 grid :meth:`CertaintyGrid.from_log` builds (computed, not built)."""
    h, w = grid_shape(log_grid_bounds(log, resolution), _check_resolution(resolution))
    return h * w * np.dtype(np.float32).itemsize


def _check_resolution(resolution: float) -> float:
    res = float(resolution)
    if not np.isfinite(res) or res <= 0.0:
        raise ValueError(f"grid resolution must be a positive number of metres, got {resolution!r}")
    return res


def _empty_grid(bounds: tuple[float, float, float, float], resolution: float) -> CertaintyGrid:
    height, width = grid_shape(bounds, resolution)
    xmin, ymin = float(bounds[0]), float(bounds[1])
    if width * height > MAX_CELLS:
        raise ValueError(
            f"a {width} x {height} grid at {resolution} m exceeds {MAX_CELLS} cells; "
            "use a coarser resolution or smaller bounds"
        )
    return CertaintyGrid(
        log_odds=np.zeros((height, width), dtype=np.float32),
        origin=np.array([xmin, ymin], dtype=np.float64),
        resolution=resolution,
    )


@dataclass(eq=False)
class CertaintyGrid:
    """A 2-D log-odds certainty grid.

    Attributes
    ----------
    log_odds : (H, W) float32
        ``log(p / (1 - p))`` of each cell being occupied; 0 is "unknown" (p = 0.5). Row index is
        y, column index is x.
    origin : (2,) float64
        World ``(x, y)`` of the lower-left corner of cell ``[0, 0]`` (metres).
    resolution : float
        Cell side in metres.
    """

    log_odds: npt.NDArray[np.float32]
    origin: FloatArray
    resolution: float

    def __post_init__(self) -> None:
        self.log_odds = np.asarray(self.log_odds, dtype=np.float32)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        self.resolution = _check_resolution(self.resolution)
        if self.log_odds.ndim != 2 or 0 in self.log_odds.shape:
            raise ValueError(
                f"log_odds must be a non-empty (H, W) array, got {self.log_odds.shape}"
            )
        if self.origin.shape != (2,) or not np.all(np.isfinite(self.origin)):
            raise ValueError(f"origin must be a finite (x, y), got {self.origin!r}")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_log(
        cls,
        log: SonarLog,
        resolution: float = 0.05,
        bounds: tuple[float, float, float, float] | None = None,
        *,
        l_occupied: float = _logit(0.7),
        l_free: float = _logit(0.4),
        tolerance: float | None = None,
        clamp: float = 10.0,
        free_on_miss: bool = False,
        samples_per_cell: float = 2.0,
    ) -> CertaintyGrid:
        """Build a grid from every reading of ``log`` with the Moravec–Elfes cone model.

        Parameters
        ----------
        log : SonarLog
            The readings; valid returns add occupied and free evidence. A ``kind="points"`` log
            has no sensor geometry and is treated as :meth:`from_points` of its points.
        resolution : float
            Cell side in metres (default 5 cm, the resolution the benchmarks quote).
        bounds : (xmin, ymin, xmax, ymax), optional
            Grid extent; by default the box around all sensor positions and returns, padded by
            ``tolerance`` plus one cell (:func:`log_grid_bounds`). Evidence outside is dropped.
        l_occupied, l_free : float
            Log-odds added at full weight to an occupied / free cell (defaults: p = 0.7 and 0.4).
        tolerance : float, optional
            Half-thickness of the occupied band around the measured range (default: one cell or
            5 cm, whichever is larger).
        clamp : float
            Summed cell log-odds are clipped to ``[-clamp, clamp]`` (p within 4.5e-5 of 0 or 1).
        free_on_miss : bool
            If true, readings at or beyond ``max_range`` (no return) clear their whole cone. Off by
            default: a sonar misses specular walls, and clearing on a miss erases them.
        samples_per_cell : float
            Polar samples per cell side when rasterising a cone (2: within ~2 % of the integral).
        """
        res = _check_resolution(resolution)
        if log.kind == "points":
            return cls.from_points(log.points(), res, bounds, l_occupied=l_occupied, clamp=clamp)
        tol = max(res, 0.05) if tolerance is None else float(tolerance)
        if not np.isfinite(tol) or tol <= 0.0:
            raise ValueError(f"tolerance must be a positive number of metres, got {tolerance!r}")

        if not np.isfinite(samples_per_cell) or samples_per_cell <= 0:
            raise ValueError(f"samples_per_cell must be positive, got {samples_per_cell!r}")
        sensor, axis, reach, is_hit = _beams(log, free_on_miss)
        if bounds is None:
            bounds = _beam_bounds(sensor, axis, reach, is_hit, res, tol)
        grid = _empty_grid(bounds, res)
        half = max(0.0, float(log.beam_width) / 2.0)
        if not np.isfinite(half):
            raise ValueError(f"beam width must be finite, got {log.beam_width!r}")
        flat = np.zeros(grid.log_odds.size, dtype=np.float64)
        step = res / float(samples_per_cell)
        for idx, w in _cone_samples(
            grid, sensor, axis, reach, is_hit, half, tol, step, l_occupied, l_free
        ):
            flat += np.bincount(idx, weights=w, minlength=flat.size)
        np.clip(flat, -clamp, clamp, out=flat)
        grid.log_odds[...] = flat.reshape(grid.log_odds.shape)
        return grid

    @classmethod
    def from_points(
        cls,
        points: npt.ArrayLike,
        resolution: float,
        bounds: tuple[float, float, float, float] | None = None,
        *,
        l_occupied: float = _logit(0.7),
        clamp: float = 10.0,
    ) -> CertaintyGrid:
        """A grid holding occupied evidence only: ``l_occupied`` per point in the point's cell.

        This is the evidence grid of a scan (no free space is known without the sensor poses).
        Points outside ``bounds`` or not finite are ignored. ``points`` is (N, 2).
        """
        res = _check_resolution(resolution)
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points must be an (N, 2) array, got shape {pts.shape}")
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if bounds is None:
            bounds = grid_bounds(pts, res, margin=res)
        grid = _empty_grid(bounds, res)
        idx = grid._flat_index(pts)
        idx = idx[idx >= 0]
        counts = np.bincount(idx, minlength=grid.log_odds.size).astype(np.float64)
        grid.log_odds[...] = np.clip(counts * l_occupied, -clamp, clamp).reshape(
            grid.log_odds.shape
        )
        return grid

    # ------------------------------------------------------------------ queries
    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: rows (y) by columns (x)."""
        h, w = self.log_odds.shape
        return (int(h), int(w))

    @property
    def nbytes(self) -> int:
        """Bytes of the log-odds array (what a grid map costs to store, uncompressed)."""
        return int(self.log_odds.nbytes)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """World extent ``(xmin, ymin, xmax, ymax)`` of the grid."""
        h, w = self.shape
        x0, y0 = float(self.origin[0]), float(self.origin[1])
        return (x0, y0, x0 + w * self.resolution, y0 + h * self.resolution)

    def probability(self) -> npt.NDArray[np.float64]:
        """(H, W) occupancy probability ``1 / (1 + exp(-log_odds))``."""
        return 1.0 / (1.0 + np.exp(-self.log_odds.astype(np.float64)))

    def lookup(self, xy: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Log-odds of the cells containing world points ``xy`` (N, 2); 0 outside the grid."""
        pts = np.asarray(xy, dtype=np.float64)
        if pts.ndim == 1 and pts.shape[0] == 2:
            pts = pts[None, :]
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"lookup needs an (N, 2) array of points, got shape {pts.shape}")
        idx = self._flat_index(pts)
        out = np.zeros(pts.shape[0], dtype=np.float64)
        inside = idx >= 0
        out[inside] = self.log_odds.reshape(-1)[idx[inside]]
        return out

    def cell_centers(self, mask: npt.NDArray[np.bool_] | None = None) -> FloatArray:
        """World centres (M, 2) of the cells selected by ``mask`` (H, W) (all cells if None)."""
        h, w = self.shape
        if mask is None:
            mask = np.ones((h, w), dtype=bool)
        rows, cols = np.nonzero(mask)
        return np.column_stack(
            (
                self.origin[0] + (cols + 0.5) * self.resolution,
                self.origin[1] + (rows + 0.5) * self.resolution,
            )
        )

    def occupied(self, p: float = 0.5) -> npt.NDArray[np.bool_]:
        """(H, W) mask of cells whose occupancy probability exceeds ``p``."""
        if not 0.0 < p < 1.0:
            raise ValueError(f"p must be in (0, 1), got {p!r}")
        return self.log_odds > _logit(p)

    def _flat_index(self, pts: FloatArray) -> npt.NDArray[np.int64]:
        """Flat cell index of each point (N, 2), -1 outside the grid or not finite."""
        h, w = self.shape
        with np.errstate(invalid="ignore"):
            cell = np.floor((pts - self.origin) / self.resolution)
        finite = np.all(np.isfinite(cell), axis=1)
        inside = finite & (cell[:, 0] >= 0) & (cell[:, 0] < w) & (cell[:, 1] >= 0)
        inside &= cell[:, 1] < h
        out = np.full(pts.shape[0], -1, dtype=np.int64)
        ci = cell[inside].astype(np.int64)
        out[inside] = ci[:, 1] * w + ci[:, 0]
        return out


def _repeat_index(counts: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], ...]:
    """For groups of sizes ``counts``: (group of each item, index of each item in its group)."""
    group = np.repeat(np.arange(counts.shape[0]), counts)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    return group, np.arange(group.shape[0], dtype=np.int64) - start


def _cone_samples(
    grid: CertaintyGrid,
    sensor: FloatArray,
    axis: FloatArray,
    reach: FloatArray,
    is_hit: npt.NDArray[np.bool_],
    half: float,
    tol: float,
    step: float,
    l_occupied: float,
    l_free: float,
) -> Iterator[tuple[npt.NDArray[np.int64], FloatArray]]:
    """Yield ``(flat cell index, evidence)`` arrays for batches of readings.

    Each reading's cone (half-angle ``half``, out to ``reach + tol`` for a hit) is cut into
    ``n_rad`` rings of width ``dρ <= step``; ring ``i`` (mid-radius ``ρ_i``) is cut into
    ``ceil(2 · half · ρ_outer / step)`` angular cells, so samples are about ``step`` apart
    everywhere. The radial factor of the inverse sensor model and the area element are computed
    per ring, the angular factor per sample. Readings are grouped so that a batch holds about
    ``_SAMPLE_BATCH`` samples; the grouping is the only Python loop.
    """
    n = reach.shape[0]
    if n == 0:
        return
    extent = np.where(is_hit, reach + tol, reach)
    n_rad = np.maximum(1, np.ceil(extent / step)).astype(np.int64)
    # samples per reading, summing the ring sizes in closed form (an upper bound is enough here)
    approx = n_rad * (1 + np.ceil(2.0 * half * extent / step).astype(np.int64))
    ends = np.cumsum(approx)
    marks = np.arange(_SAMPLE_BATCH, int(ends[-1]), _SAMPLE_BATCH)
    cuts = np.unique(np.concatenate(([0], np.searchsorted(ends, marks, side="right"), [n])))
    res = grid.resolution
    h, w = grid.shape
    x0, y0 = float(grid.origin[0]), float(grid.origin[1])
    for a, b in itertools.pairwise(cuts.tolist()):
        if b <= a:
            continue
        # --- rings: one row per (reading, ring)
        ring_reading, i_rad = _repeat_index(n_rad[a:b])
        ring_reading += a
        d_rho = extent[ring_reading] / n_rad[ring_reading]
        rho = (i_rad + 0.5) * d_rho
        r = reach[ring_reading]
        hit = is_hit[ring_reading]
        free_end = np.where(hit, r - tol, r)
        radial = np.zeros(rho.shape[0])
        occ = hit & (np.abs(rho - r) <= tol)
        radial[occ] = l_occupied * (1.0 - ((rho[occ] - r[occ]) / tol) ** 2)
        free = rho < free_end
        radial[free] = l_free * (1.0 - (rho[free] / free_end[free]) ** 2)
        if half > 0.0:
            n_ang = np.maximum(1, np.ceil(2.0 * half * (rho + 0.5 * d_rho) / step))
            n_ang = n_ang.astype(np.int64)
            d_theta = 2.0 * half / n_ang
            radial *= rho * d_rho * d_theta / (res * res)
        else:
            n_ang = np.ones(rho.shape[0], dtype=np.int64)
            d_theta = np.zeros(rho.shape[0])
            radial *= d_rho / res
        keep = radial != 0.0
        ring_reading, rho, radial = ring_reading[keep], rho[keep], radial[keep]
        n_ang, d_theta = n_ang[keep], d_theta[keep]
        # --- samples: one row per (ring, angular cell), in float32 (cell-index precision)
        rd = ring_reading
        f32 = np.float32
        ring_start = (axis[rd] - half).astype(f32)  # angle of the ring's first edge
        ring_x = ((sensor[rd, 0] - x0) / res).astype(f32)  # in cell units
        ring_y = ((sensor[rd, 1] - y0) / res).astype(f32)
        ring_rho = (rho / res).astype(f32)
        ring, i_ang = _repeat_index(n_ang)
        frac = (i_ang.astype(f32) + f32(0.5)) * d_theta.astype(f32)[ring]  # theta + half
        ang = ring_start[ring] + frac
        dist = ring_rho[ring]
        col = np.floor(ring_x[ring] + dist * np.cos(ang))
        row = np.floor(ring_y[ring] + dist * np.sin(ang))
        evidence = radial[ring]
        if half > 0.0:
            t = frac / f32(half) - f32(1.0)  # theta / half in [-1, 1]
            evidence = evidence * (1.0 - t * t)
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        idx = row[inside].astype(np.int64) * w + col[inside].astype(np.int64)
        yield idx, evidence[inside]
