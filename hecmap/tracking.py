"""Follow a robot through its map: predict from odometry, correct on the map, window by window.

A run (a :class:`~hecmap.log.SonarLog`) is cut into *windows* of ``W`` consecutive ring readings
(or laser scans). For each window in turn:

1. **Points.** The window's returns are placed with the log's own odometry and expressed in the
   robot frame of its *reference* reading, the middle one: odometry drifts, but little within
   one window, so the window is one rigid scan. What drift there is bends the window about its
   reference; with the reference in the middle the bend is symmetric and the climbed pose is
   that reading's (with the last reading as reference, the 2°/m drift of the benchmark left a
   steady 3-7° heading error on fr079 that the next prediction carried on).
   On a map fitted on carved returns (``carve``) each return is placed on its arc against the
   window's own fans (:func:`hecmap.arcs.carved_points`), where the map's own returns were.
2. **Predict.** The pose of the reference is the previous estimate composed with the odometry
   increment since the previous reference (:func:`hecmap.se2.between` /
   :func:`~hecmap.se2.compose`); the first window starts from ``start`` (default: the log's first
   pose).
3. **Correct.** The scan hill-climbs on the map from the prediction
   (:func:`hecmap.localize.localize`: coarse-to-fine on an HEC map's levels of detail, the scorer
   built once per map with :func:`~hecmap.localize.make_scorer`); its confidence is the fraction
   of the points the map explains at the climbed pose.
4. **Flag.** A window with fewer than ``min_points`` returns, or whose climbed confidence is below
   ``min_confidence``, keeps the prediction and says why (``reason``); it is never an error, and
   the next window predicts from there. So does a climbed pose the odometry cannot explain (the
   *plausibility gate*: farther from the prediction than the two covariances below allow, at
   probability ``gate``; however much more of the window it explains: a look-alike place
   explains a window as well as the true one, and in a map built from another run, better).
4b. **Fuse** (``fuse=True``, the default: an extended Kalman filter on SE(2)). The pose carries a
   covariance in its robot frame (:attr:`Tracker.covariance`). The prediction's is the last
   pose's carried through the odometry increment (:func:`propagate`) plus that increment's own
   error (the calibrator's model: its bias uncertainty and random walk). A match is a
   measurement with the calibrator's match error (``match_xy``, ``match_theta``, default 0.1 m
   and 5°); the window's pose is the Kalman update of the prediction by it (:func:`fuse`), and
   the gate above is the update's validation gate (the innovation's Mahalanobis distance under
   the sum of both covariances). So a match moves a pose the odometry is sure of a little and a
   lost one fully, and one match's error (a sonar window on a map of another run is matched
   to a few degrees) no longer becomes the pose outright. ``fuse=False`` is the tracker before
   it: the match taken outright, gated against the calibrator's covariance since the last
   trusted match, and a far match believed when it explains clearly more of the window.
   With ``distinct=True`` a match's covariance says what its scan constrains
   (:func:`match_covariance`, the sandwich covariance of the climbed maximum floored at the
   match error: long along a corridor, short across it), so a corridor window corrects the
   pose across the corridor and leaves it to the odometry along it. With ``probation=True``
   an update that explains clearly less of the window than its match (it fell between two
   modes) keeps the prediction and puts the match on probation like a refused
   re-localization (step 5). Both are off by default: on the real logs most large errors are
   look-alike matches, not Gaussian ones, and a wider match covariance widens the gate that
   lets them in (the README's "Follow a robot" has the figures).
4c. **The bias in the state** (``bias_state=True``, off by default). The odometry's bias is
   then a part of the filter's state, a 5-D ``[pose, scale, heading_per_m]`` with a joint
   covariance that starts at the calibrator's prior: the prediction carries the bias's error
   into the pose through the Jacobian of the de-biased odometry w.r.t. the bias
   (:func:`propagate` with ``bias_jacobian``, :func:`hecmap.odometry.end_jacobian`), so pose and
   bias become correlated, and every fused match corrects both (:func:`condition`: the
   augmented Kalman update). The prediction's covariance then holds the bias's posterior,
   not its prior, from the first fused match on; the calibrator's segments (step 5) are not
   used. A pose taken outright (a re-localization) keeps the bias and drops the correlation.
5. **Calibrate, re-localize.** A *trusted* match (explaining at least ``trust`` of its window)
   teaches the :class:`~hecmap.odometry.OdometryCalibrator` the segment since the previous one;
   its scale and heading-per-metre bias are removed from the increments of steps 1 and 2. A
   window without a trusted match searches around the prediction, over the gate's bound
   (:func:`hecmap.localize.global_localize` with ``around=``: re-localization). Its winner
   (explaining ``trust`` of the window and ``gate_margin`` more than the pose chosen) is taken
   outright: the prediction is doubted. Except, with ``fuse``, in a window whose match the gate
   has just refused where the map covers it: one window that explains a far pose well is what
   a look-alike place looks like, so the winner is gated like that match and, refused, put on
   probation: the next window climbs from it too (carried by the same odometry), and it becomes
   the pose (flagged ``relocalized``) only if it explains that window at least as well as the
   pose the tracker would choose, and at least ``trust`` of it. A look-alike fails the next
   window; a true correction the prediction missed passes it.
   *Where the map is silent* (most of the window's returns, at the prediction, far from every
   surface the map models: :class:`~hecmap.mapping.KnownSpace`) neither a far correction nor a
   re-localization is believed: the prediction explains little there because nothing is
   mapped, and a pose that explains more is a look-alike place; the tracker coasts on the
   calibrated odometry until a window sees mapped surfaces again. With ``void=True`` a window
   with fewer than ``min_points`` of its returns in known space at the prediction is not
   climbed at all: the climb would start where no mapped surface is near any return, and what
   it reaches by following the nodes' far tails is a search result, not a correction (on a map
   of another run, often a look-alike place metres away that explains half the window).
   With ``free_space=True`` the climbs score the map's explored space too
   (:mod:`hecmap.freespace`): a return deep inside space the map's own beams saw free is an
   unlikely stray echo, so a look-alike pose that puts more of the window there scores lower.
6. **Changes.** The placed points go to a :class:`~hecmap.changes.ChangeDetector`: novelty,
   added clusters, nodes the beams see through (see :mod:`hecmap.changes`). With
   ``update=True`` each change is learned once the robot has moved on from it (``settle``
   windows without new evidence there): the points of an added cluster the map does not explain
   (:meth:`~hecmap.changes.ChangeDetector.unlearned`), and only those, go to ``model.update``
   with the swept area of the windows that saw them as explored space and the detector's
   explained level as ``far=`` (so none of them drags an old node); removed nodes are named to
   it as ``gone=``
   (where the model accepts these); the next windows match against the updated map.
7. **Mapping while tracking** (``learn=True``, off by default): where the map is silent, the
   window's returns the map does not explain, at the chosen pose, join a point map scored
   beside the map (:mod:`hecmap.mapping`), so the next windows out of the map match against
   what the last ones saw (scan-to-map odometry) and count as known space.

The default window holds about :data:`WINDOW_POINTS` returns (12 readings of a 16-transducer
ring): the size at which the place-recognition benchmark found the HEC map ahead of a grid and
the raw points on the real logs (``benchmarks/bench_localize.py``, its window sweep); fewer
points leave a sonar scan's pose poorly fixed, more let odometry drift inside the window.

:class:`Tracker` is the stepping object (one window per :meth:`Tracker.step` or ``next()``, its
current map, pose and changes readable between steps, for the inspector);
:func:`iter_track` returns one, :func:`track` runs it to the end. Example::

    from hecmap.tracking import track
    run = track(model, log, start=(1.0, 2.0, 0.0))
    run.poses, run.matched_share, run.changes    # corrected poses (N, 3), share matched, changes
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.stats import chi2

from hecmap import odometry, se2
from hecmap.arcs import carved_at, carved_points, fitted_on_carved
from hecmap.changes import Change, ChangeDetector
from hecmap.explored import explored_space
from hecmap.freespace import FreeSpace, with_free_space
from hecmap.localize import Climb, explained_share, global_localize, localize, make_scorer
from hecmap.log import SonarLog, reading_points
from hecmap.mapping import KnownSpace, LearnedPoints, with_points
from hecmap.nodes import Nodes

__all__ = [
    "MIN_CONFIDENCE",
    "MIN_POINTS",
    "WINDOW_POINTS",
    "Track",
    "TrackedWindow",
    "Tracker",
    "default_window",
    "iter_track",
    "track",
    "window_bounds",
    "window_ranges",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Returns a default window aims for (see the module docstring).
WINDOW_POINTS = 192
#: Fewer returns than this and a window is not matched: 3 degrees of freedom from a handful of
#: sonar points is a guess.
MIN_POINTS = 8
#: A climbed pose explaining less than this share of its points is not trusted (the climb found
#: a local maximum that fits the map badly: the prediction is kept instead).
MIN_CONFIDENCE = 0.3
#: A climbed pose farther from the prediction than the odometry's error model allows at this
#: probability (chi-square, 3 degrees of freedom) is suspect ...
GATE = 0.99
#: ... and believed only when it explains this much more of the window than the prediction does.
GATE_MARGIN = 0.2
#: A match explaining at least this share of its window is *trusted*: it anchors the prediction's
#: uncertainty and teaches the odometry calibration. Weaker matches still give the pose.
TRUST = 0.7
#: After this many windows without a trusted match, search around the prediction (re-localize);
#: each search that finds nothing doubles the wait for the next (1, 2, 4, ... windows), so a run
#: through unmapped space costs a few searches, not one per window.
RELOCALIZE = 1
#: The re-localization lattice: positions this far apart (the global search's coarse field is
#: blurred to match), headings this far apart, over at most this radius (m) around the prediction.
RELOCALIZE_STEP = 0.5
RELOCALIZE_HEADING_STEP = math.radians(10.0)
RELOCALIZE_XY = 10.0
#: Starts the re-localization climbs (the best of the lattice, then the best of those finishes):
#: a search is accepted only when it explains the window well, so a few suffice.
RELOCALIZE_CLIMBS = 3
#: A far correction (beyond the gate) or a re-localization needs at least this share of the
#: window's returns, at the prediction, in the map's known space (:class:`~hecmap.mapping.
#: KnownSpace`): where the map is silent the prediction explains little because nothing is
#: mapped there, not because the robot is lost, and a pose that explains more is an alias (a
#: look-alike room). Until the first trusted match the start pose is all the tracker has, so
#: re-localization is then allowed anyway (a wrong start is told from an unmapped one only by
#: a match).
KNOWN = 0.7


def _adjoint(pose: FloatArray) -> FloatArray:
    """The adjoint ``(3, 3)`` of an SE(2) pose: how a small motion ``e`` in the frame at the end
    of ``pose`` looks in the frame at its start, ``pose ⊕ e = Ad·e ⊕ pose`` to first order."""
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, y], [s, c, -x], [0.0, 0.0, 1.0]])


def propagate(
    cov: FloatArray, step: FloatArray, noise: FloatArray, bias_jacobian: FloatArray | None = None
) -> FloatArray:
    """The covariance ``(3, 3)`` of ``pose ⊕ step``, errors in each pose's own robot frame: the
    pose's ``cov`` carried to the end of ``step`` (its inverse adjoint), plus the step's own
    ``noise`` (given in the frame at its start, as the odometry error model reports it: its
    translation turned into the end's frame).

    With the odometry's bias in the state (``cov`` of ``(3 + k, 3 + k)``: the pose, then the
    bias; ``bias_jacobian (3, k)`` how the step's end moves with the bias, in the step's start
    frame, :func:`hecmap.odometry.end_jacobian`) the joint covariance ``(3 + k, 3 + k)``: the
    bias's error moves the end through the Jacobian, and the bias itself is carried unchanged,
    so the pose and the bias become correlated and a match that corrects the pose corrects the
    bias too (:func:`condition`)."""
    a = np.linalg.inv(_adjoint(step))
    r = np.eye(3)
    r[:2, :2] = se2.rotation(-float(step[2]))
    if bias_jacobian is None:
        out = a @ cov @ a.T + r @ noise @ r.T
    else:
        k = cov.shape[0] - 3
        f = np.eye(3 + k)
        f[:3, :3] = a
        f[:3, 3:] = r @ np.asarray(bias_jacobian, dtype=np.float64).reshape(3, k)
        out = f @ cov @ f.T
        out[:3, :3] += r @ noise @ r.T
    return np.asarray(0.5 * (out + out.T), dtype=np.float64)


def condition(
    joint: FloatArray, correction: FloatArray, pose_cov: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The bias's share of a pose update: given the prediction's ``joint (3 + k, 3 + k)``
    covariance (pose, then bias) and the pose's update, its ``correction (3,)`` (the updated pose
    seen from the predicted one) and its covariance ``pose_cov (3, 3)``, the bias's correction
    ``(k,)`` and the updated joint covariance.

    A match measures the pose alone, so the bias learns only through its correlation with the
    pose: with ``A = C^T P^-1`` (``P`` the pose's predicted covariance, ``C`` the pose-bias
    cross-covariance) the bias moves by ``A·correction``, its covariance becomes
    ``B - A C + A P' A^T`` and the cross-covariance ``P' A^T`` (``P'`` the updated pose's). This
    is exactly the Kalman update of the augmented state (pose and bias) for any linear Gaussian
    measurement of the pose, so it composes with :func:`fuse` as it is; an unchanged pose
    (the prediction kept) leaves the bias and the joint unchanged."""
    j = np.asarray(joint, dtype=np.float64)
    p, c, b = j[:3, :3], j[:3, 3:], j[3:, 3:]
    a = np.linalg.solve(p, c).T  # C^T P^-1 (P symmetric)
    out = np.empty_like(j)
    out[:3, :3] = pose_cov
    out[:3, 3:] = pose_cov @ a.T
    out[3:, :3] = out[:3, 3:].T
    out[3:, 3:] = b - a @ c + a @ pose_cov @ a.T
    delta = np.asarray(a @ np.asarray(correction, dtype=np.float64), dtype=np.float64)
    return delta, np.asarray(0.5 * (out + out.T), dtype=np.float64)


def _innovation(
    predicted: FloatArray, measured: FloatArray, s: FloatArray
) -> tuple[FloatArray, float]:
    """The measured pose seen from the predicted one ``(3,)`` and its squared Mahalanobis
    distance under ``s`` (the sum of both covariances): what the update weighs and the
    validation gate judges."""
    d = np.asarray(se2.between(predicted, measured), dtype=np.float64)
    return d, float(d @ np.linalg.solve(s, d))


def fuse(
    predicted: FloatArray, cov: FloatArray, measured: FloatArray, match_cov: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """The Kalman update of a predicted pose by a measured one (both world poses ``(3,)``; the
    covariances ``(3, 3)`` in the predicted pose's robot frame): the pose moved by the gain
    ``K = P (P + R)^-1`` times the innovation (the measured pose seen from the predicted one),
    its covariance (Joseph form), and the innovation's squared Mahalanobis distance. A match
    weighs little where the prediction is already sure, and fully where it is lost."""
    s = cov + match_cov
    d, m2 = _innovation(predicted, measured, s)
    gain = np.linalg.solve(s.T, cov.T).T  # P S^-1
    pose = np.asarray(se2.compose(predicted, gain @ d), dtype=np.float64)
    i_k = np.eye(3) - gain
    new = i_k @ cov @ i_k.T + gain @ match_cov @ gain.T
    return pose, np.asarray(0.5 * (new + new.T), dtype=np.float64), m2


#: The match covariance's finite-difference step, in units of the match error (0.05 m and 2.5°
#: at the calibrator's defaults): the curvature is measured at the scale the floor claims.
DISTINCT_STEP = 0.5
#: The largest variance of a match, in squared match errors (a standard deviation of 100 match
#: errors: 10 m and more than a turn at the defaults): a direction the scan does not constrain
#: (no curvature, or a saddle) gets it, and the Kalman gain there is nil.
DISTINCT_CAP = 1e4

_PAIRS = ((0, 1), (0, 2), (1, 2))


def _stencil() -> FloatArray:
    """The curvature's 19 offsets ``(19, 3)``: the centre, +-1 along each axis, then the four
    corners (+,+), (+,-), (-,+), (-,-) of each pair of axes in :data:`_PAIRS`."""
    rows = [np.zeros(3)]
    for i in range(3):
        for sign in (1.0, -1.0):
            rows.append(sign * np.eye(3)[i])
    for i, j in _PAIRS:
        for a, b in ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)):
            rows.append(a * np.eye(3)[i] + b * np.eye(3)[j])
    return np.array(rows)


_STEPS = _stencil()


def match_covariance(
    scorer: Any,
    points: FloatArray,
    pose: FloatArray,
    floor: npt.ArrayLike,
    *,
    step: float = DISTINCT_STEP,
) -> FloatArray:
    """The covariance ``(3, 3)`` of a climbed ``pose`` in its robot frame, from what the scan
    ``points (N, 2)`` (robot frame) constrain there, never below the match error ``floor``
    (standard deviations ``(3,)``: m, m, rad).

    The climbed pose maximizes a weighted sum of per-sample scores (the scorer's samples and
    weights, :meth:`~hecmap.localize.Scorer.prepare`; a coarse-to-fine scorer's own score is its
    wide first stage). Its error is the *sandwich* covariance of such an estimate,
    ``H^-1 J H^-1``: ``H`` the curvature of the sum at the maximum and ``J`` the sum of the
    outer products of the samples' weighted gradients there (how much each sample pulls, and
    which way). Unlike the inverse curvature alone (a Laplace approximation) it does not need
    the score to be a log-likelihood (the grid's is a correlation) nor the model to be right
    (nodes widened by the scorer's spread), and its scale follows the samples' own
    disagreement. Along a corridor the score hardly changes and the samples pull across it:
    the covariance is long along the corridor and short across. Both come from central
    differences of ``step`` match errors: 19 poses ``pose ⊕ e``, one batched evaluation.

    It still takes the samples as independent, and a window's returns are not (they see the
    same walls), so it can claim more than matches are worth: it is floored in every direction
    at the calibrator's match error (its eigenvalues, in units of ``floor``, at least 1; the
    calibrated error of a match where the scan constrains it). A direction of no or negative
    curvature (a saddle: the climb's maximum is not one at this scale) is not constrained:
    :data:`DISTINCT_CAP`."""
    d = np.asarray(floor, dtype=np.float64).reshape(3)
    h = float(step)
    scan = scorer.prepare(points)
    poses = se2.compose(np.asarray(pose, dtype=np.float64), _STEPS * (h * d))
    world = se2.robot_to_world(scan.samples, poses).reshape(-1, 2)
    values = np.asarray(scorer.field(world), dtype=np.float64).reshape(_STEPS.shape[0], -1)
    f = values @ scan.weights
    curv = np.empty((3, 3))
    curv[[0, 1, 2], [0, 1, 2]] = (f[1:7:2] - 2.0 * f[0] + f[2:7:2]) / h**2
    corners = f[7:].reshape(3, 4)  # (+,+), (+,-), (-,+), (-,-) of each pair
    cross = (corners[:, 0] - corners[:, 1] - corners[:, 2] + corners[:, 3]) / (4.0 * h**2)
    for (i, j), c in zip(_PAIRS, cross, strict=True):
        curv[i, j] = curv[j, i] = c
    grads = (values[1:7:2] - values[2:7:2]).T * (scan.weights / (2.0 * h))[:, None]  # (S, 3)
    lam, vec = np.linalg.eigh(-curv)  # H in floor units: positive where the score peaks
    ok = np.isfinite(lam) & (lam > 0.0)
    inv = np.where(ok, 1.0 / np.where(ok, lam, 1.0), 0.0)
    pull = vec.T @ (grads.T @ grads) @ vec  # J in H's eigenbasis
    laplace = inv * float(np.sum(scan.weights**2))  # (n_eff H)^-1, n_eff = 1 / sum(w^2)
    cov = inv[:, None] * pull * inv[None, :] + np.diag(np.where(ok, laplace, DISTINCT_CAP))
    cov = vec @ cov @ vec.T
    lam2, vec2 = np.linalg.eigh(0.5 * (cov + cov.T))
    lam2 = np.clip(np.nan_to_num(lam2, nan=DISTINCT_CAP), 1.0, DISTINCT_CAP)
    out = (vec2 * lam2) @ vec2.T * np.outer(d, d)
    return np.asarray(0.5 * (out + out.T), dtype=np.float64)


def window_bounds(log: SonarLog, window: int) -> IntArray:
    """Reading indices ``(n_windows + 1,)`` where the windows of ``window`` ring readings start
    (the last entry is ``len(log)``; the last window may hold fewer readings)."""
    if isinstance(window, bool) or not isinstance(window, int | np.integer) or window < 1:
        raise ValueError(f"window must be a whole number of readings >= 1, got {window!r}")
    n = len(log)
    if n == 0:
        return np.zeros(1, dtype=np.int64)
    first = np.flatnonzero(np.r_[True, log.scan[1:] != log.scan[:-1]])
    return np.asarray(np.r_[first[:: int(window)], n], dtype=np.int64)


def window_ranges(log: SonarLog, window: int, stride: int | None = None) -> IntArray:
    """Windows of ``window`` ring readings whose references are ``stride`` readings apart
    (default ``window``: back to back), as reading indices ``(n_windows, 3)``: each row
    ``(start, first_new, stop)``, the window ``[start, stop)`` and the readings
    ``[first_new, stop)`` no earlier window held. The first windows may be shorter (there are
    no readings before the log's first)."""
    bounds = window_bounds(log, 1)  # the first reading of every ring reading, and len(log)
    step = int(window) if stride is None else stride
    if isinstance(step, bool) or not isinstance(step, int | np.integer) or step < 1:
        raise ValueError(f"stride must be a whole number of readings >= 1, got {stride!r}")
    window_bounds(log, window)  # validates window
    n_scans = bounds.size - 1
    if n_scans == 0:
        return np.zeros((0, 3), dtype=np.int64)
    ends = np.minimum(np.arange(step, n_scans + step, step), n_scans)
    new = np.r_[0, ends[:-1]]
    starts = np.maximum(ends - int(window), 0)
    return np.column_stack((bounds[starts], bounds[new], bounds[ends])).astype(np.int64)


def default_window(log: SonarLog) -> int:
    """The readings per window that give about :data:`WINDOW_POINTS` returns on this log
    (between 1 and 96)."""
    n_scans = max(1, int(np.count_nonzero(np.r_[True, log.scan[1:] != log.scan[:-1]])))
    per_reading = max(1.0, float(np.count_nonzero(log.valid())) / n_scans) if len(log) else 1.0
    return int(min(96, max(1, round(WINDOW_POINTS / per_reading))))


@dataclass(frozen=True, eq=False)
class TrackedWindow:
    """One window of a tracked run.

    Attributes
    ----------
    index : int
        Window number (0 first).
    time : float
        Time of the window's reference reading, s.
    ref : int
        Index in the log of the reference reading (the window's middle one): ``pose`` is the
        robot's pose at it.
    start, stop : int
        Reading index range ``[start, stop)`` in the log.
    first_new : int
        Readings ``[first_new, stop)`` are new in this window (with a ``stride`` shorter than
        the window, the others were in earlier windows too).
    odometry : (3,)
        The odometry-only pose of the reference (dead reckoning from the start pose).
    predicted : (3,)
        The previous estimate composed with the log's odometry increment.
    pose : (3,)
        The corrected pose (equal to ``predicted`` when not matched).
    score : float
        The climbed score (NaN when no climb ran).
    confidence : float
        Fraction of the window's points the map explains at ``pose``.
    matched : bool
        Whether ``pose`` is the climbed pose.
    reason : str
        Empty when matched, else why not (``"2 points, fewer than 8"``, ...).
    points : (M, 2)
        The window's points in the world at ``pose``.
    novelty : (M,) bool
        Points the map does not explain (outside every node's calibrated contour at
        :data:`~hecmap.changes.NOVELTY_P`; for maps without nodes: not explained).
    origins : (M, 2)
        Where each point was measured from (its transducer), in the world at ``pose``.
    fresh : (M,) bool
        Points of the new readings (the only ones change detection counts, once each).
    trusted : bool
        Whether the match explained at least the tracker's ``trust`` share (an anchor: it
        taught the odometry calibration).
    relocalized : bool
        Whether ``pose`` came from the wider search around the prediction (re-localization).
    known : float
        Share of the window's returns, at ``predicted``, in the map's known space (NaN when the
        tracker does not judge it; see the tracker's ``known``).
    """

    index: int
    time: float
    ref: int
    start: int
    stop: int
    first_new: int
    odometry: FloatArray
    predicted: FloatArray
    pose: FloatArray
    score: float
    confidence: float
    matched: bool
    reason: str
    points: FloatArray
    novelty: BoolArray
    origins: FloatArray
    fresh: BoolArray
    trusted: bool = False
    relocalized: bool = False
    known: float = math.nan

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values (point arrays summarized by their counts)."""
        return {
            "index": self.index,
            "time": self.time,
            "ref": self.ref,
            "start": self.start,
            "first_new": self.first_new,
            "stop": self.stop,
            "odometry": [float(v) for v in self.odometry],
            "predicted": [float(v) for v in self.predicted],
            "pose": [float(v) for v in self.pose],
            "score": None if math.isnan(self.score) else float(self.score),
            "confidence": float(self.confidence),
            "matched": self.matched,
            "reason": self.reason,
            "points": self.n_points,
            "novel": int(np.count_nonzero(self.novelty)),
            "trusted": self.trusted,
            "relocalized": self.relocalized,
            "known": None if math.isnan(self.known) else float(self.known),
        }


@dataclass(frozen=True, eq=False)
class Track:
    """A tracked run: every window, the changes found, and the map after learning them.

    ``model`` is the updated model when tracking ran with ``update=True`` (else None);
    ``window`` the readings per window; ``seconds`` the wall time of the run and
    ``cpu_seconds`` its process CPU time (on a shared machine the wall time inflates with load);
    ``updates`` how many times the map learned; ``learned`` how many returns mapping while
    tracking (``learn=True``) added.
    """

    windows: tuple[TrackedWindow, ...]
    changes: tuple[Change, ...]
    model: Any
    window: int
    seconds: float
    cpu_seconds: float = math.nan
    updates: int = 0
    learned: int = 0

    @property
    def times(self) -> FloatArray:
        """Reference times ``(N,)``."""
        return np.array([w.time for w in self.windows], dtype=np.float64)

    @property
    def poses(self) -> FloatArray:
        """Corrected poses ``(N, 3)``."""
        return _stack([w.pose for w in self.windows])

    @property
    def odometry(self) -> FloatArray:
        """Odometry-only poses ``(N, 3)``."""
        return _stack([w.odometry for w in self.windows])

    @property
    def matched(self) -> BoolArray:
        """Which windows were matched ``(N,)``."""
        return np.array([w.matched for w in self.windows], dtype=bool)

    @property
    def matched_share(self) -> float:
        """Fraction of the windows matched (NaN for an empty run)."""
        return float(self.matched.mean()) if self.windows else math.nan

    @property
    def windows_per_second(self) -> float:
        return len(self.windows) / self.seconds if self.seconds > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready values."""
        return {
            "window": self.window,
            "windows": [w.to_dict() for w in self.windows],
            "changes": [c.to_dict() for c in self.changes],
            "matched_share": None if not self.windows else self.matched_share,
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            "updates": self.updates,
            "learned": self.learned,
        }


def _stack(rows: list[FloatArray]) -> FloatArray:
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def _levels(map: Any) -> tuple[Nodes, ...] | None:
    """An HEC map's levels of detail (coarsest first), or None for other maps."""
    from hecmap.levels import as_levels

    if (
        isinstance(map, Nodes)
        or hasattr(map, "nodes_")
        or (isinstance(map, tuple) and map and isinstance(map[0], Nodes))
    ):
        try:
            return as_levels(map)
        except ValueError:
            return None
    return None


class Tracker:
    """Tracks ``log`` through ``map``, one window per :meth:`step` (also an iterator).

    Parameters
    ----------
    map
        An HEC map (fitted model, loaded map, ``Nodes``), a ``CertaintyGrid``, a ``PointMap``,
        or a scorer from :func:`~hecmap.localize.make_scorer` (changes are then found with
        ``~explained`` as novelty, and no removals).
    log
        The run to follow (readings in time order, ``scan`` non-decreasing).
    start : (3,), optional
        The robot's pose in the map at the log's first reading (default: the log's own first
        pose, for a run recorded in the map's frame).
    window : int, optional
        Ring readings (laser scans) per window; default :func:`default_window`.
    stride : int, optional
        Readings from one window's reference to the next (default: the window, windows back to
        back). A shorter stride re-matches overlapping windows: each prediction then spans
        fewer readings of odometry.
    min_points, min_confidence
        When a window is matched (see the module docstring).
    climb
        The climb's steps (:class:`~hecmap.localize.Climb`; default the paper's).
    update : bool
        Learn confirmed added changes as they come (needs a fitted model with ``update``; the
        caller's model is copied, never changed: :attr:`map` is the updated copy).
    detect : dict, optional
        Options of the :class:`~hecmap.changes.ChangeDetector`.
    level : int
        The level of detail change detection judges against (default 0: the map's own nodes,
        the ones ``update`` trains and ``gone=`` names; the finest level's small nodes include
        sonar-artefact nodes that beams cross in an unchanged world).
    settle : int
        With ``update``, a change is learned once ``settle`` windows have passed without adding
        to it (the robot has moved on and seen it whole; one update per change), and whatever
        is left at the end of the run.
    calibrate : bool
        Learn the odometry's scale and heading-per-metre bias from the trusted matches and
        remove them from the increments, for the prediction and for placing each window's
        returns (:class:`~hecmap.odometry.OdometryCalibrator`; :attr:`calibrator`, None when
        off). Default True.
    calibration : dict, optional
        Options of the :class:`~hecmap.odometry.OdometryCalibrator` (its priors, bounds and
        error model; the gate uses that error model whether or not ``calibrate``).
    gate, gate_margin
        The plausibility gate: a climbed pose beyond the odometry's error model at probability
        ``gate`` (chi-square, 3 degrees of freedom) is not taken (None: no gate); with
        ``fuse=False`` it is, when it is trusted and explains ``gate_margin`` more of the window
        than the prediction. A re-localization must explain ``gate_margin`` more than the pose
        chosen so far.
    trust : float
        A match explaining at least this share of its window is trusted: it anchors the
        gate's error model and teaches the calibration.
    relocalize : int or None
        After this many windows without a trusted match, search around the prediction
        (:func:`~hecmap.localize.global_localize` with ``around=``), over the gate's bound;
        a search that finds nothing doubles the wait for the next. None: never.
    learn : bool
        Mapping while tracking: where the map is silent (see ``known``), each window's returns
        the map does not explain join a point map of learned returns (:attr:`learned`,
        :class:`~hecmap.mapping.LearnedPoints`) scored beside the map
        (:func:`~hecmap.mapping.with_points`; HEC maps and point maps). Change detection still
        judges against the map alone. Default False.
    known : float or None
        The share of a window's returns, at the prediction, that must lie in the map's known
        space (:class:`~hecmap.mapping.KnownSpace`, within
        :data:`~hecmap.mapping.KNOWN_REACH` of a modelled surface or a learned return) for a
        correction beyond the gate or a re-localization to be believed (default
        :data:`KNOWN`; None: no such rule). Windows carry their ``known`` share.
    carve : bool, optional
        Place each window's returns on their arcs (:func:`hecmap.arcs.carved_points` of the
        window's readings at their in-window poses, against the window's own fans) instead of
        on the beam axis: what a map fitted on carved returns expects. Default: what the map
        records (:func:`hecmap.arcs.fitted_on_carved`; a map without the record is an axis
        map). Change detection and learning then use the carved points too.
    fuse : bool
        The Kalman update (module docstring, step 4b): the match weighed against the prediction
        by their covariances, the gate the update's validation gate. Default True; False: the
        match taken outright (the tracker before it).
    distinct : bool
        Each match's covariance says what its window's scan constrains
        (:func:`match_covariance`: long along a corridor, short across it; never below the
        calibrator's match error) instead of the fixed match error. Default False: on the
        real logs it lets more look-alike matches through the gate than it stops
        (``benchmarks/bench_track.py``, README "Follow a robot").
    probation : bool
        A match whose Kalman update explains clearly less of the window (``gate_margin``) than
        the match itself fell between two modes (the prediction and a look-alike, or a
        correction its covariance does not allow for; one Gaussian cannot blend them): the
        window keeps its prediction and the match is put on probation like a refused
        re-localization (the next window climbs from it too and takes it only if it explains
        that window at least as well, and at least ``trust``). Default False.
    bias_state : bool
        Carry the odometry's bias (scale, heading per metre) in the Kalman filter's state
        beside the pose (module docstring, step 4c): every fused match, trusted or not,
        corrects it through its correlation with the pose, and the prediction's covariance
        narrows as soon as the bias is known. Replaces the calibrator's Gauss-Newton over
        trusted segments (:attr:`calibrator` is then None; :attr:`bias` and
        :attr:`bias_covariance` read the filter's). Needs ``calibrate`` and ``fuse``. Default
        False.
    void : bool
        Do not climb a window with fewer than ``min_points`` of its returns in known space at
        the prediction (flagged ``void: ...``; it keeps the prediction and may still
        re-localize where ``known`` allows it, before the first trusted match). The climb from
        such a prediction has no mapped surface near any return to hold it: it follows the
        nodes' far tails to wherever the window fits, a search result that the gate, built for
        local corrections, lets through while the odometry's covariance is wide. Needs the
        known-space rule (``known`` not None). Default False (``benchmarks/bench_track.py``).
    free_space : bool
        Score the climbs (and re-localization's search) with the map's explored space: a
        return deeper than :data:`~hecmap.freespace.MARGIN` inside it has a
        :data:`~hecmap.freespace.FACTOR` times lower outlier density
        (:func:`hecmap.freespace.with_free_space`). Needs a map carrying its explored space
        (``hecmap train``'s maps do; raises ``ValueError`` otherwise). Default False
        (``benchmarks/bench_track.py``, ``combos_table``).
    recarve : bool
        On a carved map with an explored space (:func:`hecmap.explored.explored_space`), after
        the climb on the own-fan carving, carve the window again against that space plus its
        own fans at the pose found (:func:`hecmap.arcs.carved_at`, as
        :func:`hecmap.arcs.localize_window`) and climb again from there; the second result is
        kept when its confidence is at least the first's, and the gates, trust and known-space
        rules then judge it. Default False: it helps where the map covers the run and hurts
        where the run leaves it (``benchmarks/bench_arcs.py``, ``benchmarks/bench_track.py``).
    """

    def __init__(
        self,
        map: Any,
        log: SonarLog,
        *,
        start: npt.ArrayLike | None = None,
        window: int | None = None,
        stride: int | None = None,
        min_points: int = MIN_POINTS,
        min_confidence: float = MIN_CONFIDENCE,
        climb: Climb | None = None,
        update: bool = False,
        detect: dict[str, Any] | None = None,
        level: int = 0,
        settle: int = 3,
        calibrate: bool = True,
        calibration: dict[str, Any] | None = None,
        gate: float | None = GATE,
        gate_margin: float = GATE_MARGIN,
        trust: float = TRUST,
        relocalize: int | None = RELOCALIZE,
        learn: bool = False,
        known: float | None = KNOWN,
        carve: bool | None = None,
        recarve: bool = False,
        fuse: bool = True,
        distinct: bool = False,
        probation: bool = False,
        bias_state: bool = False,
        void: bool = False,
        free_space: bool = False,
    ) -> None:
        if not isinstance(log, SonarLog):
            raise ValueError(f"tracking needs a SonarLog, got {type(log).__name__}")
        if min_points < 3:
            raise ValueError(f"min_points must be >= 3 (a pose has 3 unknowns), got {min_points}")
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must be in [0, 1], got {min_confidence}")
        if update and not callable(getattr(map, "update", None)):
            raise ValueError(
                f"update=True needs a fitted HEC model (with update()), got {type(map).__name__}"
            )
        self.log = log
        self.carve = fitted_on_carved(map) if carve is None else bool(carve)
        self.recarve = self.carve and bool(recarve)
        self.level = int(level)
        self.window = int(window) if window is not None else default_window(log)
        self.ranges = window_ranges(log, self.window, stride)
        self.stride = self.window if stride is None else int(stride)
        self.min_points, self.min_confidence = int(min_points), float(min_confidence)
        self.climb, self.update = climb or Climb(), bool(update)
        self.settle = int(settle)
        self.map = copy.deepcopy(map) if update else map
        self._base_scorer = make_scorer(self.map)
        self.free_space = bool(free_space)
        self._free: FreeSpace | None = None
        if self.free_space:
            region = explored_space(self.map)
            if region is None:
                raise ValueError(
                    "free_space=True needs a map that carries its explored space (`hecmap "
                    "train` keeps one; hecmap.explored.attach sets it); this map has none"
                )
            self._free = FreeSpace(region)
        self.learn = bool(learn)
        self.learned = LearnedPoints()
        self.scorer = self._matching()
        if self.learn:
            with_points(self._base_scorer, np.zeros((1, 2)))  # raises for maps that cannot learn
        if known is not None and not 0.0 <= known <= 1.0:
            raise ValueError(f"known must be in [0, 1] or None, got {known!r}")
        self.known = known
        self._known = KnownSpace(self._base_scorer) if known is not None else None
        self._detect = dict(detect or {})
        self.detector = ChangeDetector(self._nodes(), **self._detect)
        finite = np.all(np.isfinite(log.pose), axis=1)
        if start is None:
            first = np.flatnonzero(finite)
            start = log.pose[first[0]] if first.size else np.zeros(3)
        s = np.asarray(start, dtype=np.float64).reshape(-1)
        if s.shape != (3,) or not np.all(np.isfinite(s)):
            raise ValueError(f"start must be 3 finite numbers (x, y, theta), got {start!r}")
        self.start = s.copy()
        # The last reference reading: the log's first finite pose to start with.
        first = np.flatnonzero(finite)
        self._ref_idx: int | None = int(first[0]) if first.size else None
        self._odo_origin = log.pose[first[0]].astype(np.float64) if first.size else None
        # The last matched reference (the start pose is known: the first anchor).
        self._anchor_idx = self._ref_idx or 0
        self._anchor_pose = s.copy()
        model = odometry.OdometryCalibrator(**dict(calibration or {}))
        if bias_state and not (calibrate and fuse):
            raise ValueError("bias_state=True learns the bias in the Kalman filter: it needs "
                             "calibrate=True and fuse=True")  # fmt: skip
        self.bias_state = bool(bias_state)
        # with the bias in the filter's state the segments' Gauss-Newton does not run: the
        # calibrator is the error model only (its priors, bounds, noise and match error)
        self.calibrator = model if calibrate and not self.bias_state else None
        self._gate_model = model  # the calibrator, learning or not: its error model is the gate's
        self._cov_at: tuple[tuple[int, int], FloatArray] | None = None  # see _prediction_cov
        if gate is not None and not 0.0 < gate < 1.0:
            raise ValueError(f"gate must be a probability in (0, 1) or None, got {gate!r}")
        self.gate, self.gate_margin = gate, float(gate_margin)
        self._gate_m2 = math.nan if gate is None else float(chi2.ppf(gate, 3))
        self.fuse = bool(fuse)
        self.distinct = bool(distinct)
        self.probation = bool(probation)
        self.void = bool(void) and known is not None
        mxy, mth = model.match
        #: A match's covariance in the robot frame (the calibrator's error of one matched pose).
        self._match_cov = np.diag([mxy**2, mxy**2, mth**2])
        #: The pose's covariance ``(3, 3)`` in its robot frame (see :func:`propagate`; kept with
        #: ``fuse`` only); the start is known as well as a match.
        self.covariance = self._match_cov.copy()
        self._cov_pred = self.covariance.copy()
        #: With ``bias_state``: the bias estimate ``(scale, heading_per_m)`` and the joint
        #: covariance ``(5, 5)`` of the pose (robot frame) and the bias, now and as predicted.
        self._bias = np.zeros(2)
        self._joint = np.zeros((5, 5))
        self._joint[:3, :3], self._joint[3:, 3:] = self.covariance, model.prior_covariance
        self._joint_pred = self._joint.copy()
        self._r_cov = self._match_cov.copy()  # this window's match covariance (prediction frame)
        if not 0.0 <= trust <= 1.0:
            raise ValueError(f"trust must be in [0, 1], got {trust}")
        if relocalize is not None and (isinstance(relocalize, bool) or relocalize < 1):
            raise ValueError(f"relocalize must be a whole number >= 1 or None, got {relocalize!r}")
        self.trust, self.relocalize = float(trust), relocalize
        self._untrusted = 0  # windows since the last trusted match
        self._challenger: FloatArray | None = None  # a refused re-localization, on probation
        self._anchored = False  # whether any window was a trusted match (else the start is all)
        self._next_search, self._backoff = relocalize or 0, 1  # when to search, and its back-off
        self.pose = self.start.copy()
        self.updates = 0
        self.windows: list[TrackedWindow] = []
        self._next = 0
        self._t0: float | None = None
        self.seconds = self.cpu_seconds = 0.0
        self._valid = log.valid()

    def _matching(self) -> Any:
        """The scorer the climbs use: the map's, with the learned points beside it
        (:func:`~hecmap.mapping.with_points`; none: the map's own) and, with ``free_space``,
        its deep returns lowered (:func:`hecmap.freespace.with_free_space`)."""
        scorer = with_points(self._base_scorer, self.learned.points)
        return scorer if self._free is None else with_free_space(scorer, self._free)

    def _nodes(self) -> Nodes | None:
        levels = _levels(self.map)
        if levels is None:
            return None
        if not -len(levels) <= self.level < len(levels):
            raise ValueError(f"level {self.level} out of range: the map has {len(levels)} level(s)")
        return levels[self.level]

    # -- the stepping interface -----------------------------------------------------------------

    @property
    def n_windows(self) -> int:
        return int(self.ranges.shape[0])

    @property
    def done(self) -> bool:
        return self._next >= self.n_windows

    @property
    def changes(self) -> tuple[Change, ...]:
        """The changes the run supports so far."""
        return self.detector.changes

    def __iter__(self) -> Iterator[TrackedWindow]:
        return self

    def __next__(self) -> TrackedWindow:
        if self.done:
            raise StopIteration
        return self.step()

    def step(self) -> TrackedWindow:
        """Track the next window; raises ``StopIteration`` after the last."""
        if self.done:
            raise StopIteration
        t0, c0 = time.perf_counter(), time.process_time()
        w = self._track(self._next)
        self._next += 1
        self.windows.append(w)
        if self.update:
            self._learn()
        if self.learn:
            self._map_window(w)
        self.seconds += time.perf_counter() - t0
        self.cpu_seconds += time.process_time() - c0
        return w

    def result(self) -> Track:
        """Track the remaining windows and return the whole run."""
        for _ in self:
            pass
        return Track(
            windows=tuple(self.windows),
            changes=self.changes,
            model=self.map if self.update else None,
            window=self.window,
            seconds=self.seconds,
            cpu_seconds=self.cpu_seconds,
            updates=self.updates,
            learned=len(self.learned),
        )

    # -- one window -----------------------------------------------------------------------------

    def _track(self, i: int) -> TrackedWindow:
        log = self.log
        lo, new, hi = (int(v) for v in self.ranges[i])
        poses = log.pose[lo:hi]
        finite = np.all(np.isfinite(poses), axis=1)
        if not finite.any() or self._ref_idx is None or self._odo_origin is None:
            return self._unmatched(i, lo, new, hi, "no odometry pose in this window")
        at = np.flatnonzero(finite)
        ref_at = lo + int(at[at.size // 2])  # the middle reading: see the module docstring
        odo_ref = log.pose[ref_at].astype(np.float64)
        odometry = se2.compose(self.start, se2.between(self._odo_origin, odo_ref))
        # De-biased odometry of every reading from the previous reference to the window's end,
        # in the frame of this window's reference (the raw odometry when not calibrating).
        span = np.arange(min(lo, self._ref_idx), hi)
        span = span[np.all(np.isfinite(log.pose[span]), axis=1)]
        chain = self._chain(log.pose[span])
        at_ref = chain[int(np.searchsorted(span, ref_at))]
        rel = se2.between(at_ref, chain)  # (len(span), 3): each reading seen from the reference
        prev = rel[int(np.searchsorted(span, self._ref_idx))]
        step = se2.between(prev, np.zeros(3))  # the odometry since the previous reference
        predicted = se2.compose(self.pose, step)
        keep = self._valid[lo:hi] & finite
        sel = slice(lo, hi)
        in_window = rel[np.searchsorted(span, np.arange(lo, hi)[keep])]
        if self.carve:  # the window's returns on their arcs, against the window's own fans
            placed = dataclasses.replace(log.subset(np.arange(lo, hi)[keep]), pose=in_window)
            local = carved_points(placed)
        else:
            local = reading_points(
                in_window, log.range[sel][keep], log.bearing[sel][keep], log.offset[sel][keep]
            )
        mounts = se2.apply(in_window, log.offset[sel][keep])
        fresh = np.arange(lo, hi)[keep] >= new
        if self.fuse:
            self._cov_pred = self._propagated(self._ref_idx, ref_at)
        self._ref_idx = ref_at
        n = local.shape[0]
        known = self._known_share(local, predicted)
        pose, score, matched, reason = predicted, math.nan, False, ""
        silent = self._silent(known)
        if n < self.min_points:
            reason = f"{n} points, fewer than {self.min_points}"
            confidence = self._confidence(local, predicted)
        elif self.void and round(known * n) < self.min_points:  # nothing to climb on: see void
            reason = (
                f"void: {round(known * n)} of {n} returns in known space at the prediction, "
                f"fewer than {self.min_points}"
            )
            confidence = self._confidence(local, predicted)
        else:
            r = localize(self.scorer, local, predicted, climb=self.climb)
            space = explored_space(self.map) if self.recarve else None
            if space is not None:  # carved again against the map's explored space, climbed again
                again_local = carved_at(placed, r.pose, space, own=True)
                again = localize(self.scorer, again_local, r.pose, climb=self.climb)
                if again.confidence >= r.confidence:  # at least as good: the gates judge it
                    local, r = again_local, again
                    known = self._known_share(local, predicted)
                    silent = self._silent(known)
            self._r_cov = self._measured_cov(local, r.pose, predicted)
            if r.confidence < self.min_confidence:
                reason = f"confidence {r.confidence:.2f} below {self.min_confidence:g}"
                confidence = self._confidence(local, predicted)
            else:
                reason, at_prediction = self._implausible(r, local, predicted, ref_at, known)
                if reason:
                    confidence = at_prediction
                else:
                    pose, score, matched, confidence = r.pose, r.score, True, r.confidence
        probation: FloatArray | None = None
        cov, outright = self._cov_pred, False  # outright: the pose not from the prediction
        if matched and self.fuse:  # the match and the prediction weighed by their covariances
            pose_match = np.asarray(pose, dtype=np.float64).copy()
            pose, cov, _ = fuse(predicted, self._cov_pred, pose, self._r_cov)
            if self.probation:
                c_fused = self._confidence(local, pose)
                if c_fused < confidence - self.gate_margin:  # between two modes: see the option
                    probation = pose_match
                    reason = (
                        f"between modes: the update explains {c_fused:.2f} of the window, the "
                        f"match {confidence:.2f}; the match on probation"
                    )
                    pose, cov, matched = predicted, self._cov_pred, False
                    confidence = self._confidence(local, predicted)
        relocalized = False
        challenger, self._challenger = self._challenger, None
        if challenger is not None and n >= self.min_points:
            # last window's refused re-localization, carried by the same odometry: it becomes
            # the pose when it explains this window too, at least as well as the pose chosen
            rc = localize(self.scorer, local, se2.compose(challenger, step), climb=self.climb)
            if rc.confidence >= max(self.trust, confidence):
                pose, score, matched, confidence = rc.pose, rc.score, True, rc.confidence
                reason, relocalized = "", True
                cov, outright = self._measured_cov(local, rc.pose), True
        if probation is not None and self._challenger is None:
            self._challenger = probation
        weak = not matched or confidence < self.trust
        disagrees = reason.startswith(("implausible", "between modes")) and not silent
        if (
            weak
            and not relocalized
            and n >= self.min_points
            and self.relocalize is not None
            and self._untrusted + 1 >= self._next_search
            and not (silent and self._anchored)
        ):
            g = self._relocalized(local, predicted, ref_at, confidence)
            fused: tuple[FloatArray, FloatArray, float] | None = None
            if g is not None and self.fuse and self._anchored and disagrees:
                # the gate just refused this window's match where the map covers it: the
                # search's winner is a measurement like it, gated and weighed
                fused = fuse(
                    predicted, self._cov_pred, g.pose, self._measured_cov(local, g.pose, predicted)
                )
                if fused[2] > self._gate_m2:  # refused; the next window may confirm it
                    self._challenger, g = g.pose.copy(), None
            if g is not None:
                score, matched, confidence, reason = g.score, True, g.confidence, ""
                relocalized = True
                # gated above: weighed like a match; else the prediction is doubted (no trusted
                # match, and the winner explains clearly more; before any trusted match the
                # start itself may be wrong): taken outright
                if fused is None:
                    pose, cov = g.pose, self._measured_cov(local, g.pose)
                    outright = True
                else:
                    pose, cov = fused[:2]
            else:  # back off: each failed search waits twice as long for the next
                self._next_search = self._untrusted + 1 + 2 * self._backoff
                self._backoff *= 2
        trusted = matched and confidence >= self.trust
        self.pose = np.asarray(pose, dtype=np.float64).copy()
        self.covariance = self._believe(predicted, cov, outright)
        if matched and self.fuse:  # the share explained at the pose taken, not at the match's
            confidence = self._confidence(local, self.pose)
        if trusted:
            self._anchored = True
            self._matched_at(ref_at)
            self._untrusted, self._backoff = 0, 1
            self._next_search = self.relocalize or 0
        else:
            self._untrusted += 1
        world = se2.robot_to_world(local, self.pose)
        origins = se2.robot_to_world(mounts, self.pose)
        novelty = self._observe(i, world, origins, fresh)
        return TrackedWindow(
            index=i,
            time=float(log.time[ref_at]),
            ref=ref_at,
            start=lo,
            stop=hi,
            first_new=new,
            odometry=odometry,
            predicted=predicted,
            pose=self.pose.copy(),
            score=float(score),
            confidence=float(confidence),
            matched=matched,
            reason=reason,
            points=world,
            novelty=novelty,
            origins=origins,
            fresh=fresh,
            trusted=trusted,
            relocalized=relocalized,
            known=known,
        )

    # -- odometry calibration and the plausibility gate ----------------------------------------

    @property
    def bias(self) -> odometry.OdometryBias:
        """The odometry bias the tracker removes: the filter's estimate with ``bias_state``, the
        calibrator's with ``calibrate``, else none."""
        if self.bias_state:
            return odometry.OdometryBias(float(self._bias[0]), float(self._bias[1]))
        return self.calibrator.bias if self.calibrator is not None else odometry.OdometryBias()

    @property
    def bias_covariance(self) -> FloatArray:
        """The covariance ``(2, 2)`` of :attr:`bias`: the filter's with ``bias_state``, else the
        calibrator's posterior (its error model's prior without calibration)."""
        if self.bias_state:
            return self._joint[3:, 3:].copy()
        model = self.calibrator if self.calibrator is not None else self._gate_model
        return model.covariance

    @property
    def predicted_covariance(self) -> FloatArray:
        """The covariance ``(3, 3)`` of the last window's prediction, in its robot frame (what
        the gate and the Kalman update weighed the match against; kept with ``fuse``)."""
        return self._cov_pred.copy()

    def _chain(self, raw: FloatArray) -> FloatArray:
        """Raw odometry poses ``(M, 3)`` re-chained with the current bias removed (unchanged
        without calibration; any common frame: callers take relative poses)."""
        if (self.calibrator is None and not self.bias_state) or raw.shape[0] < 2:
            return raw.astype(np.float64)
        inc = odometry.debias(odometry.increments(raw), self.bias)
        return odometry.integrate(inc, raw[0])

    def _since_anchor(self, ref_at: int) -> FloatArray:
        """The raw odometry poses (finite) from the last matched reference to ``ref_at``."""
        span = self.log.pose[self._anchor_idx : ref_at + 1].astype(np.float64)
        return span[np.all(np.isfinite(span), axis=1)]

    def _prediction_cov(self, ref_at: int) -> FloatArray:
        """The gate's error model at ``ref_at``: the calibrator's covariance of the odometry since
        the last trusted match, computed once per window (the gate and the re-localization both
        ask; the calibrator only learns when the anchor moves, so the pair is the key)."""
        key = (self._anchor_idx, ref_at)
        if self._cov_at is None or self._cov_at[0] != key:
            raw = self._since_anchor(ref_at)
            self._cov_at = (key, self._gate_model.prediction_covariance(raw))
        return self._cov_at[1]

    def _propagated(self, prev: int, ref_at: int) -> FloatArray:
        """The covariance of the prediction at ``ref_at``: the last pose's, carried through the
        odometry from ``prev`` (:func:`propagate`), plus that odometry's own error (the
        calibrator's model without match ends: its bias uncertainty and random walk)."""
        span = self.log.pose[min(prev, ref_at) : ref_at + 1].astype(np.float64)
        raw = span[np.all(np.isfinite(span), axis=1)]
        if raw.shape[0] < 2:
            self._joint_pred = self._joint.copy()
            return self.covariance.copy()
        if self.bias_state:  # the joint of pose and bias, through the de-biased step
            step, jac, noise = self._gate_model.motion(raw, self.bias)
            self._joint_pred = propagate(self._joint, step, noise, jac)
            return self._joint_pred[:3, :3].copy()
        step = se2.between(raw[0], raw[-1])
        noise = self._gate_model.prediction_covariance(raw, ends=0)
        return propagate(self.covariance, step, noise)

    def _believe(self, predicted: FloatArray, cov: FloatArray, outright: bool) -> FloatArray:
        """The pose's covariance ``cov (3, 3)`` once :attr:`pose` is chosen; with ``bias_state``
        the bias and the joint follow: a pose updated from the prediction (fused, or the
        prediction kept) corrects the bias through their correlation (:func:`condition`); a pose
        taken ``outright`` (the prediction doubted) is independent of the odometry: the bias
        keeps its estimate and covariance, uncorrelated with the new pose."""
        if not self.bias_state:
            return cov
        if outright:
            self._joint = np.zeros((5, 5))
            self._joint[:3, :3], self._joint[3:, 3:] = cov, self._joint_pred[3:, 3:]
        else:
            delta, self._joint = condition(self._joint_pred, se2.between(predicted, self.pose), cov)
            self._bias = self._gate_model.clip(self._bias + delta)
        return np.asarray(self._joint[:3, :3], dtype=np.float64).copy()

    def _measured_cov(
        self, local: FloatArray, pose: FloatArray, predicted: FloatArray | None = None
    ) -> FloatArray:
        """The covariance of a match at ``pose`` (:func:`match_covariance` of the window's
        ``local`` points with ``distinct``, else the fixed match error), in the robot frame of
        ``predicted`` (default: of ``pose`` itself)."""
        if not self.distinct:
            return self._match_cov.copy()
        floor = np.sqrt(np.diag(self._match_cov))
        cov = match_covariance(self.scorer, local, pose, floor)
        if predicted is None:
            return cov
        turn = np.eye(3)  # the match's frame seen from the prediction's: turned by the innovation
        turn[:2, :2] = se2.rotation(float(se2.angle_diff(pose[2], predicted[2])))
        return np.asarray(turn @ cov @ turn.T, dtype=np.float64)

    def _known_share(self, local: FloatArray, pose: FloatArray) -> float:
        """The share of the window's returns at ``pose`` in the map's known space (NaN when
        not judged)."""
        if self._known is None:
            return math.nan
        return self._known.share(se2.robot_to_world(local, pose))

    def _silent(self, known: float) -> bool:
        """Whether the map is silent for a window with ``known`` of its returns in known space."""
        return self.known is not None and known < self.known

    def _implausible(
        self, r: Any, local: FloatArray, predicted: FloatArray, ref_at: int, known: float
    ) -> tuple[str, float]:
        """Why the climbed pose of ``r`` is not believed (empty when it is), and the share of the
        window the prediction explains when that was needed (else NaN): it lies beyond the
        ``gate`` bound from the prediction. With ``fuse`` the bound is the Kalman update's
        (the prediction's covariance plus the match's); without, the calibrator's error model
        over the distance driven since the last trusted match, and a trusted match explaining
        ``gate_margin`` more of the window than the prediction does is believed anyway where the
        map is not silent."""
        if self.gate is None:
            return "", math.nan
        if self.fuse:
            d, m2 = _innovation(predicted, r.pose, self._cov_pred + self._r_cov)
        else:
            cov = self._prediction_cov(ref_at)
            a = self._anchor_pose
            climbed, expected = se2.between(a, r.pose), se2.between(a, predicted)
            d = climbed - expected
            d[2] = se2.angle_diff(climbed[2], expected[2])
            m2 = float(d @ np.linalg.solve(cov, d))
        if m2 <= self._gate_m2:
            return "", math.nan
        c_pred = self._confidence(local, predicted)
        silent = self._silent(known)
        clearly = r.confidence >= max(self.trust, c_pred + self.gate_margin)
        if not self.fuse and not silent and clearly:
            return "", c_pred
        jump = float(np.hypot(d[0], d[1]))
        if silent:
            return (
                f"implausible: {jump:.2f} m, {math.degrees(abs(d[2])):.1f} deg from the "
                f"prediction (beyond the odometry's {self.gate:g} bound) where the map is silent "
                f"(at the prediction {known:.0%} of the window in known space)"
            ), c_pred
        return (
            f"implausible: {jump:.2f} m, {math.degrees(abs(d[2])):.1f} deg from the prediction "
            f"(beyond the odometry's {self.gate:g} bound), confidence {r.confidence:.2f} vs "
            f"{c_pred:.2f} there"
        ), c_pred

    def _relocalized(
        self, local: FloatArray, predicted: FloatArray, ref_at: int, confidence: float
    ) -> Any:
        """Re-localization: :func:`~hecmap.localize.global_localize` over the region the
        odometry's error model allows around the prediction (the ``gate`` bound since the last
        trusted match); its winner when it explains at least ``trust`` of the window and
        ``gate_margin`` more than the pose already chosen (``confidence``), else None."""
        cov = self._cov_pred + self._match_cov if self.fuse else self._prediction_cov(ref_at)
        k = math.sqrt(self._gate_m2 if self.gate is not None else chi2.ppf(GATE, 3))
        r_xy = min(k * math.sqrt(float(np.linalg.eigvalsh(cov[:2, :2])[-1])), RELOCALIZE_XY)
        r_th = min(k * math.sqrt(float(cov[2, 2])), math.pi)
        headings = 2 * math.ceil(r_th / RELOCALIZE_HEADING_STEP) + 1
        g = global_localize(
            self.scorer,
            local,
            around=predicted,
            radius=(r_xy, r_th),
            grid_step=RELOCALIZE_STEP,
            headings=headings,
            climbs=RELOCALIZE_CLIMBS,
            finish=1,
            climb=self.climb,
        )
        if g.confidence >= max(self.trust, confidence + self.gate_margin):
            return g
        return None

    def _matched_at(self, ref_at: int) -> None:
        """A match: teach the calibrator the segment since the last match; anchor here."""
        if self.calibrator is not None and ref_at > self._anchor_idx:
            raw = self._since_anchor(ref_at)
            self.calibrator.add(raw, se2.between(self._anchor_pose, self.pose))
        self._anchor_idx, self._anchor_pose = ref_at, self.pose.copy()

    def _unmatched(self, i: int, lo: int, new: int, hi: int, reason: str) -> TrackedWindow:
        mid = (lo + hi - 1) // 2
        empty = np.zeros((0, 2))
        return TrackedWindow(
            index=i,
            time=float(self.log.time[mid]) if hi > lo else math.nan,
            ref=mid,
            start=lo,
            stop=hi,
            first_new=new,
            odometry=self.pose.copy() if self._odo_origin is None else self._dead_reckoning(),
            predicted=self.pose.copy(),
            pose=self.pose.copy(),
            score=math.nan,
            confidence=0.0,
            matched=False,
            reason=reason,
            points=empty,
            novelty=np.zeros(0, dtype=bool),
            origins=empty.copy(),
            fresh=np.zeros(0, dtype=bool),
        )

    def _dead_reckoning(self) -> FloatArray:
        assert self._odo_origin is not None and self._ref_idx is not None
        odo_ref = self.log.pose[self._ref_idx]
        return np.asarray(se2.compose(self.start, se2.between(self._odo_origin, odo_ref)))

    def _confidence(self, local: FloatArray, pose: FloatArray) -> float:
        return explained_share(self.scorer, local, pose)

    def _observe(
        self, i: int, world: FloatArray, origins: FloatArray, fresh: BoolArray
    ) -> BoolArray:
        """Novelty of all the window's points; only the fresh ones go to the detector."""
        det = self.detector
        if det.nodes is None:
            novelty = ~np.asarray(self._base_scorer.explained(world), dtype=bool)
            det.observe(i, world[fresh], origins[fresh], novel=novelty[fresh])
            return novelty
        novelty = np.empty(world.shape[0], dtype=bool)
        novelty[fresh] = det.observe(i, world[fresh], origins[fresh])
        novelty[~fresh] = det.novelty(world[~fresh])
        return novelty

    # -- learning -------------------------------------------------------------------------------

    def _map_window(self, w: TrackedWindow) -> None:
        """Mapping while tracking: where the map is silent (the window's known share below
        ``known``; every window when ``known`` is None), the window's new returns the map does
        not explain, at the chosen pose, join the learned points the next windows are scored
        against. Where the map covers the window its unexplained returns are sonar clutter and
        arcs seen from a new place: learned, they compete with the map's own surfaces."""
        if self.known is not None and not self._silent(w.known):
            return
        pts = w.points[w.fresh]
        if pts.shape[0] == 0:
            return
        pts = pts[~np.asarray(self._base_scorer.explained(pts), dtype=bool)]
        if self.learned.add(pts):
            self.scorer = self._matching()
            if self._known is not None:
                self._known.add(self.learned.points)

    def corrected_log(self, windows: Any = None) -> SonarLog:
        """The readings of the tracked ``windows`` (indices; default all tracked so far) with
        their poses corrected: each reading's odometry pose moved with its window's reference."""
        chosen = range(len(self.windows)) if windows is None else windows
        parts, pose_parts = [], []
        for k in chosen:
            w = self.windows[int(k)]
            idx = np.arange(w.first_new, w.stop)
            odo = self.log.pose[idx].astype(np.float64)
            finite = np.all(np.isfinite(odo), axis=1)
            if not finite.any():
                continue
            ref = self.log.pose[w.ref].astype(np.float64)
            parts.append(idx[finite])
            pose_parts.append(se2.compose(w.pose, se2.between(ref, odo[finite])))
        mask = np.zeros(len(self.log), dtype=bool)
        poses = np.zeros((len(self.log), 3))
        if parts:
            idx = np.concatenate(parts)
            mask[idx] = True
            poses[idx] = np.concatenate(pose_parts)
        return dataclasses.replace(self.log.subset(mask), pose=poses[mask])

    def _learn(self) -> None:
        """Hand the points of newly confirmed added changes, and the nodes found removed, to
        the map's ``update`` (as ``gone=`` and with the explained level as ``far=``, where the
        model takes them), then match against the updated map."""
        before = None if self.done else self._next - self.settle
        pts, wins = self.detector.unlearned(before)
        gone = self.detector.removed_nodes(before)
        params = inspect.signature(self.map.update).parameters
        kwargs: dict[str, Any] = {}
        if gone.size and "gone" in params:
            kwargs["gone"] = gone
        if pts.shape[0] == 0 and not kwargs:
            return
        if wins.size:
            kwargs["explored"] = self.corrected_log(np.unique(wins))
        if "far" in params:
            kwargs["far"] = self.detector.explained_p
        self.map.update(pts, **kwargs)
        self.updates += 1
        self._base_scorer = make_scorer(self.map)
        if self._free is not None:  # the updated map's explored space has grown
            region = explored_space(self.map)
            self._free = FreeSpace(region) if region is not None else self._free
        self.scorer = self._matching()
        if self._known is not None:
            self._known = KnownSpace(self._base_scorer)
            self._known.add(self.learned.points)
        self.detector.bind(self._nodes(), kwargs.get("gone", ()))


def iter_track(map: Any, log: SonarLog, **options: Any) -> Tracker:
    """A :class:`Tracker` of ``log`` through ``map``: iterate it for one
    :class:`TrackedWindow` per ``next()``; its ``changes``, ``map`` and ``pose`` are readable
    between steps. Options as :class:`Tracker`."""
    return Tracker(map, log, **options)


def track(map: Any, log: SonarLog, **options: Any) -> Track:
    """Track ``log`` through ``map`` to the end (options as :class:`Tracker`); see the module
    docstring for the method."""
    return Tracker(map, log, **options).result()
