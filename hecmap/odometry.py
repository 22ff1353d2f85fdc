"""Online odometry calibration: learn a run's systematic drift from the tracker's own corrections.

Wheel odometry errs in two systematic ways that dominate over a run (Borenstein's UMBmark
classification): a *scale* error (the wheels' effective radius: every distance is reported
``1 + scale`` times too long) and a *heading bias* (unequal wheel radii or a misjudged wheel base:
the heading turns ``heading_per_m`` radians per metre driven that the robot never turned). Both
are parameters of one :class:`OdometryBias`; :func:`debias` removes them from the increments
between consecutive readings (the exact inverse of that model), :func:`integrate` chains
increments back into poses.

:class:`OdometryCalibrator` estimates the two from *segments*: the raw odometry poses between two
windows the tracker matched, and the relative pose the map put between them. Gauss-Newton on
the segments' end-pose residuals (numeric Jacobians: three integrations per segment), a Gaussian
prior at zero (``prior_scale``, ``prior_heading_per_m``: no bias until the data says so),
Huber-weighted residuals (a wrong match pulls, but boundedly), and the estimate clipped to
``bound_scale`` / ``bound_heading_per_m``. Its :attr:`~OdometryCalibrator.covariance` is the
posterior of the two, from which the tracker sizes how far a prediction may be off
(:meth:`OdometryCalibrator.prediction_covariance`). A filter that carries the bias in its own
state (the tracker's ``bias_state``) takes :func:`end_jacobian`, how a stretch of odometry's end
moves with the bias, and the random walks from :meth:`OdometryCalibrator.motion` instead.

Cost: linear in the readings of the last ``memory`` segments per solve, all vectorized.

Example::

    cal = OdometryCalibrator()
    cal.add(raw_poses_between_two_matches, matched_relative_pose)
    poses = integrate(debias(increments(raw), cal.bias), start)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hecmap import se2

__all__ = [
    "OdometryBias",
    "OdometryCalibrator",
    "debias",
    "end_jacobian",
    "increments",
    "integrate",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OdometryBias:
    """The systematic errors of an odometry: it reports ``1 + scale`` times the distance driven
    and turns ``heading_per_m`` rad per metre more than the robot did."""

    scale: float = 0.0
    heading_per_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > -0.9):
            raise ValueError(f"scale must be a finite number > -0.9, got {self.scale!r}")
        if not math.isfinite(self.heading_per_m):
            raise ValueError(f"heading_per_m must be finite, got {self.heading_per_m!r}")


def increments(poses: npt.ArrayLike) -> FloatArray:
    """Increments ``(N - 1, 3)`` between consecutive ``poses (N, 3)``, each in the frame of the
    pose before it (:func:`hecmap.se2.between`)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    return np.asarray(se2.between(p[:-1], p[1:]), dtype=np.float64).reshape(-1, 3)


def debias(inc: npt.ArrayLike, bias: OdometryBias) -> FloatArray:
    """Increments ``(M, 3)`` with ``bias`` removed: translations divided by ``1 + scale``, each
    turn less ``heading_per_m`` times the distance truly driven."""
    d = np.asarray(inc, dtype=np.float64).reshape(-1, 3)
    out = d.copy()
    out[:, :2] /= 1.0 + bias.scale
    out[:, 2] -= bias.heading_per_m * np.hypot(out[:, 0], out[:, 1])
    return out


def integrate(inc: npt.ArrayLike, start: npt.ArrayLike) -> FloatArray:
    """Poses ``(M + 1, 3)``: ``start`` then each increment ``(M, 3)`` composed onto the last."""
    d = np.asarray(inc, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(start, dtype=np.float64).reshape(3)
    theta = s[2] + np.concatenate(([0.0], np.cumsum(d[:, 2])))
    heads = np.column_stack((np.zeros(d.shape[0]), np.zeros(d.shape[0]), theta[:-1]))
    steps = se2.apply(heads, d[:, :2])
    out = np.empty((d.shape[0] + 1, 3))
    out[:, :2] = s[:2] + np.vstack((np.zeros((1, 2)), np.cumsum(steps, axis=0)))
    out[:, 2] = se2.wrap(theta)
    return out


def _end(inc: FloatArray, bias: OdometryBias) -> FloatArray:
    """The end pose of de-biased increments chained from the origin."""
    return integrate(debias(inc, bias), np.zeros(3))[-1]


def end_jacobian(inc: npt.ArrayLike, bias: OdometryBias) -> tuple[FloatArray, FloatArray]:
    """The end pose ``(3,)`` of increments ``(M, 3)`` de-biased by ``bias`` and chained from the
    origin, and its Jacobian ``(3, 2)`` with respect to ``(scale, heading_per_m)`` (forward
    differences; the translation's rows in the chain's start frame, the heading's wrapped): how
    an error in the bias moves the end of a stretch of odometry."""
    d = np.asarray(inc, dtype=np.float64).reshape(-1, 3)
    theta = np.array([bias.scale, bias.heading_per_m], dtype=np.float64)
    base = _end(d, bias)
    jac = np.empty((3, 2))
    for k, h in enumerate((1e-4, 1e-5)):
        t = theta.copy()
        t[k] += h
        e = _end(d, OdometryBias(*t))
        diff = e - base
        diff[2] = se2.angle_diff(e[2], base[2])
        jac[:, k] = diff / h
    return base, jac


def _ends(
    inc: FloatArray, starts: npt.NDArray[np.int_], sizes: npt.NDArray[np.int_], bias: OdometryBias
) -> FloatArray:
    """End poses ``(S, 3)`` of segments whose increments lie end to end in ``inc`` (segment
    ``s`` is ``inc[starts[s]:starts[s] + sizes[s]]``), each de-biased and chained from the
    origin."""
    d = debias(inc, bias)
    total = np.cumsum(d[:, 2])
    before = total - d[:, 2]  # heading before each step, counted from the first segment's start
    before -= np.repeat(before[starts], sizes)  # ... from its own segment's start
    steps = se2.apply(np.column_stack((np.zeros_like(before), np.zeros_like(before), before)),
                      d[:, :2])  # fmt: skip
    xy = np.add.reduceat(steps, starts, axis=0)
    turn = np.add.reduceat(d[:, 2], starts)
    return np.column_stack((xy, turn))


def _polar(e: FloatArray) -> FloatArray:
    """Relative poses ``(S, 3)`` as (translation length, its direction, heading change)."""
    return np.column_stack((np.hypot(e[:, 0], e[:, 1]), np.arctan2(e[:, 1], e[:, 0]), e[:, 2]))


def _polar_diff(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.column_stack(
        (a[:, 0] - b[:, 0], se2.angle_diff(a[:, 1], b[:, 1]), se2.angle_diff(a[:, 2], b[:, 2]))
    )


class OdometryCalibrator:
    """Estimates an :class:`OdometryBias` online from matched segments (see the module docstring).

    Parameters
    ----------
    prior_scale, prior_heading_per_m : float
        Standard deviations of the Gaussian prior at zero: how large a bias is believed before
        any segment (default 10 % and 3°/m, beyond what a working odometry shows).
    bound_scale, bound_heading_per_m : float
        The estimate is clipped to ``±`` these (default 15 % and 5°/m: an odometry worse than
        that is broken rather than biased, and a bias learnt from wrong matches must not turn
        dead reckoning into circles while the tracker is lost).
    match_xy, match_theta : float
        Standard deviation of one matched pose (m, rad): a segment's two ends each err by that.
    noise_xy, noise_heading : float
        The odometry's random error, the part no calibration removes, as random walks: after
        ``D`` metres its standard deviation is ``noise_xy * sqrt(D)`` along the path (m per
        root metre) and ``noise_heading * sqrt(D)`` in heading (rad per root metre; the heading
        error also bends the path sideways, ``noise_heading * sqrt(D**3 / 3)``). Defaults 2 cm
        and 1° per root metre.
    memory : int
        Segments kept (the most recent): the bias may wander slowly over a run.
    """

    def __init__(
        self,
        *,
        prior_scale: float = 0.1,
        prior_heading_per_m: float = math.radians(3.0),
        bound_scale: float = 0.15,
        bound_heading_per_m: float = math.radians(5.0),
        match_xy: float = 0.1,
        match_theta: float = math.radians(5.0),
        noise_xy: float = 0.02,
        noise_heading: float = math.radians(1.0),
        memory: int = 40,
    ) -> None:
        values = (prior_scale, prior_heading_per_m, bound_scale, bound_heading_per_m, match_xy,
                  match_theta, noise_xy, noise_heading)  # fmt: skip
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError("odometry calibration: every prior, bound and noise must be > 0")
        if memory < 1:
            raise ValueError(f"memory must be >= 1 segment, got {memory}")
        self.prior = np.array([prior_scale, prior_heading_per_m], dtype=np.float64)
        self.bound = np.array([bound_scale, bound_heading_per_m], dtype=np.float64)
        self.match = (float(match_xy), float(match_theta))
        self.noise = (float(noise_xy), float(noise_heading))
        #: The kept segments: increments ``(M, 3)``, measured end ``(3,)``, residual sigmas.
        self.segments: deque[tuple[FloatArray, FloatArray, FloatArray]] = deque(maxlen=int(memory))
        self._theta = np.zeros(2)
        self._cov = self.prior_covariance

    @property
    def bias(self) -> OdometryBias:
        """The current estimate."""
        return OdometryBias(float(self._theta[0]), float(self._theta[1]))

    @property
    def covariance(self) -> FloatArray:
        """Posterior covariance ``(2, 2)`` of ``(scale, heading_per_m)``."""
        return self._cov.copy()

    def _sigmas(self, inc: FloatArray, ends: int = 2) -> FloatArray:
        """Residual standard deviations ``(3,)`` of a segment's end pose: its matched ends (two
        for a segment, one for a prediction from a match) and the odometry's noise over its
        length (random walks; a heading error at a matched end swings the far end by the
        length times it)."""
        dist = float(np.hypot(inc[:, 0], inc[:, 1]).sum())
        mxy, mth = self.match
        nxy, nth = self.noise
        s_theta = math.sqrt(ends * mth**2 + nth**2 * dist)
        s_xy = math.sqrt(ends * mxy**2 + (mth * dist) ** 2 + nxy**2 * dist + nth**2 * dist**3 / 3.0)
        return np.array([s_xy, s_xy, s_theta])

    def add(self, raw: npt.ArrayLike, measured: npt.ArrayLike) -> OdometryBias:
        """Learn from one segment: raw odometry poses ``(M, 3)`` from one matched reference to
        the next and the ``measured (3,)`` relative pose between the two matches; returns the
        new estimate. Segments shorter than 2 poses or of no driving teach nothing."""
        inc = increments(raw)
        if inc.shape[0] == 0 or not np.all(np.isfinite(inc)):
            return self.bias
        if float(np.hypot(inc[:, 0], inc[:, 1]).sum()) < 1e-6:
            return self.bias
        m = np.asarray(measured, dtype=np.float64).reshape(3)
        self.segments.append((inc, m, self._segment_sigmas(inc, m)))
        self._solve()
        return self.bias

    def _segment_sigmas(self, inc: FloatArray, m: FloatArray) -> FloatArray:
        """Standard deviations ``(3,)`` of a segment's residuals (length m, direction rad,
        heading rad): both matched ends and the odometry's noise over the distance."""
        dist = float(np.hypot(inc[:, 0], inc[:, 1]).sum())
        (mxy, mth), (nxy, nth) = self.match, self.noise
        length = math.sqrt(2.0 * mxy**2 + nxy**2 * dist)
        chord = max(math.hypot(m[0], m[1]), 0.5)  # a short chord has no direction to speak of
        direction = math.sqrt(mth**2 + (2.0 * mxy**2 + nth**2 * dist**3 / 3.0) / chord**2)
        heading = math.sqrt(2.0 * mth**2 + nth**2 * dist)
        return np.array([length, direction, heading])

    def _solve(self, iterations: int = 4, huber: float = 2.0) -> None:
        """Gauss-Newton over every kept segment at once (their increments end to end, one
        vectorized chaining per parameter set).

        The residuals are the translation's length, its direction and the heading change: the
        first end's heading error turns the measured translation without changing its length,
        so the length sees the scale at the accuracy of positions, not of headings."""
        inc = np.concatenate([seg[0] for seg in self.segments])
        sizes = np.array([seg[0].shape[0] for seg in self.segments])
        starts = np.r_[0, np.cumsum(sizes)[:-1]]
        measured = _polar(np.array([seg[1] for seg in self.segments]))
        w0 = 1.0 / np.array([seg[2] for seg in self.segments]) ** 2  # (S, 3)
        theta = self._theta.copy()
        prior_info = np.diag(1.0 / self.prior**2)
        info = prior_info
        for _ in range(iterations):
            base = _polar(_ends(inc, starts, sizes, OdometryBias(*theta)))
            r = _polar_diff(measured, base)  # (S, 3)
            jac = np.empty((r.shape[0], 3, 2))
            for k, h in enumerate((1e-4, 1e-5)):
                t = theta.copy()
                t[k] += h
                jac[:, :, k] = (
                    _polar_diff(_polar(_ends(inc, starts, sizes, OdometryBias(*t))), base) / h
                )
            z = np.sqrt(np.sum(r**2 * w0, axis=1))
            w = w0 * np.minimum(1.0, huber / np.maximum(z, 1e-300))[:, None]  # Huber
            h_mat = prior_info + np.einsum("sik,si,sil->kl", jac, w, jac)
            g = -prior_info @ theta + np.einsum("sik,si,si->k", jac, w, r)
            step = np.linalg.solve(h_mat, g)
            theta = self.clip(theta + step)
            info = h_mat
            if np.all(np.abs(step) < [1e-5, 1e-6]):
                break
        self._theta = theta
        self._cov = np.linalg.inv(info)

    def prediction_covariance(self, raw: npt.ArrayLike, *, ends: int = 2) -> FloatArray:
        """Covariance ``(3, 3)`` of the end of raw odometry poses ``(M, 3)`` chained from the
        start's frame with the current estimate, against a match there: the estimate's own
        uncertainty carried through (its Jacobian), plus both ends' match error and the
        odometry's noise over the distance. The tracker's plausibility gate measures a
        correction against it. ``ends=0`` leaves the match error out (the odometry's own error,
        which the tracker's Kalman update adds to its pose's covariance)."""
        inc = increments(raw)
        if inc.shape[0] == 0 or not np.all(np.isfinite(inc)):
            s = np.array([self.match[0], self.match[0], self.match[1]])
            return np.diag(s**2) * (ends / 2.0)
        _, jac = end_jacobian(inc, self.bias)
        sig = self._sigmas(inc, ends=ends)
        return np.asarray(jac @ self._cov @ jac.T + np.diag(sig**2), dtype=np.float64)

    @property
    def prior_covariance(self) -> FloatArray:
        """The prior's covariance ``(2, 2)`` of ``(scale, heading_per_m)``: the bias believed
        before any data (what a filter carrying the bias in its state starts from)."""
        return np.diag(self.prior**2)

    def clip(self, theta: npt.ArrayLike) -> FloatArray:
        """``(scale, heading_per_m)`` clipped to the bounds (``bound_scale``,
        ``bound_heading_per_m``)."""
        return np.clip(np.asarray(theta, dtype=np.float64).reshape(2), -self.bound, self.bound)

    def motion(
        self, raw: npt.ArrayLike, bias: OdometryBias
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """What a filter carrying the bias in its state needs of raw odometry poses ``(M, 3)``
        (``M >= 2``): the end pose ``(3,)`` of their increments de-biased by ``bias`` (in the
        first pose's frame), its Jacobian ``(3, 2)`` w.r.t. the bias (:func:`end_jacobian`),
        and the odometry's random error over the distance ``(3, 3)`` (the random walks, no
        match ends, no bias uncertainty: the filter carries that itself)."""
        inc = increments(raw)
        end, jac = end_jacobian(inc, bias)
        return end, jac, np.diag(self._sigmas(inc, ends=0) ** 2)
