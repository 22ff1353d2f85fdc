"""A sonar-ring simulator over a 2-D floor plan.

The model is the one that makes sonar maps look the way they do:

* a ring of ``transducers`` (default 16, 22.5 degrees apart, like the Nomad 200's), each with a
  wide beam cone (default 25 degrees full width);
* the returned range is the **nearest surface inside the cone**, but the point is plotted on the
  beam **axis**: a wall seen obliquely smears into an arc, the elongated clusters the HEC map's
  Mahalanobis distance is built for;
* surfaces are **specular**: a sub-ray that meets its first surface at an incidence angle (from
  the surface normal) beyond ``critical_angle_deg`` bounces away and returns nothing; when no
  sub-ray of the cone returns, the reading is ``max_range`` ("no return");
* range noise grows with range, ``sigma = noise[0] + noise[1] * r``; a small ``dropout`` fraction
  of readings are lost (max range); ranges are quantized to 1 mm.

Each cone is cast as ``rays_per_beam`` sub-rays and every sub-ray is intersected with every wall
segment within reach at once in numpy (rays x segments), so thousands of ring readings take
tens of milliseconds.

The robot drives along waypoints taking one ring reading every ``spacing`` metres, turns in place
at corners, and its true heading wobbles a little about the path direction (``heading_jitter_deg``).
The log records the true poses (ground truth) unless ``odometry_drift`` asks for a drifting
odometry. Everything random comes from ``np.random.default_rng(seed)``; ranges are rounded to 1 mm
and poses to 1e-6, so a log's text is reproducible byte for byte.

The world is a :class:`~hecmap.floorplan.FloorPlan` (read from GeoJSON by
:func:`hecmap.io.floorplan.load_plan`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from shapely.geometry import Polygon, box

from hecmap import se2
from hecmap.floorplan import FloorPlan, path_fault
from hecmap.log import Scan, SonarLog
from hecmap.sonar import ring_bearings

__all__ = [
    "ChangedWorld",
    "changed_world",
    "path_poses",
    "ring_ranges",
    "simulate_log",
    "simulate_scan",
    "simulate_window",
]

FloatArray = npt.NDArray[np.float64]

#: Default sonar ring radius (m): the transducers sit on the robot's rim (Nomad 200: ~0.23 m).
RING_RADIUS = 0.2
#: Sensor dead zone (m): the simulated log's ``min_range``.
MIN_RANGE = 0.1


# --- ray casting ---------------------------------------------------------------------------------


def ring_ranges(
    segments: FloatArray,
    origins: FloatArray,
    directions: FloatArray,
    *,
    beam_width: float,
    max_range: float,
    critical_angle: float,
    rays_per_beam: int = 9,
    chunk: int = 100_000,
) -> FloatArray:
    """Noise-free sonar ranges (B,) of B beams against wall ``segments`` (M, 4).

    Each beam starts at ``origins[b]`` (B, 2) with axis angle ``directions[b]`` (B,) in the world
    frame. It is cast as ``rays_per_beam`` sub-rays spread evenly over the full cone
    ``beam_width`` (radians). A sub-ray returns the distance to its first surface when the
    incidence angle there (from the surface normal) is at most ``critical_angle``; the beam's range
    is the nearest return of any sub-ray, or ``max_range`` if none returns within range.
    Work is done in chunks of about ``chunk`` ray-segment pairs to bound memory.
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1)
    n_beams = len(directions)
    out = np.full(n_beams, float(max_range))
    if n_beams == 0 or len(segments) == 0:
        return out
    if rays_per_beam < 1:
        raise ValueError(f"rays_per_beam must be >= 1, got {rays_per_beam}")
    if rays_per_beam == 1 or beam_width <= 0:
        spread = np.zeros(1)
    else:
        spread = np.linspace(-beam_width / 2, beam_width / 2, rays_per_beam)
    segments = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    p0 = segments[:, :2]
    e = segments[:, 2:] - p0  # (M, 2)
    e_len = np.hypot(e[:, 0], e[:, 1])
    p0, e, e_len = p0[e_len > 0], e[e_len > 0], e_len[e_len > 0]
    if len(e_len) == 0:
        return out
    cos_crit = math.cos(critical_angle)
    seg_lo = np.minimum(p0, p0 + e)  # (M, 2) segment bounding boxes
    seg_hi = np.maximum(p0, p0 + e)
    per = max(1, chunk // (len(e_len) * len(spread)))
    for lo in range(0, n_beams, per):
        hi = min(n_beams, lo + per)
        # Walls farther than max_range from every origin of the chunk cannot change its ranges
        # (a first hit there reads max_range anyway): drop them. Exact, and keeps big plans fast.
        o_lo, o_hi = origins[lo:hi].min(axis=0), origins[lo:hi].max(axis=0)
        gap = np.maximum(0.0, np.maximum(seg_lo - o_hi, o_lo - seg_hi))  # (M, 2)
        near = np.hypot(gap[:, 0], gap[:, 1]) <= max_range
        if not near.any():
            continue
        q0, f, f_len = p0[near], e[near], e_len[near]
        ang = directions[lo:hi, None] + spread[None, :]  # (b, r)
        dx, dy = np.cos(ang)[..., None], np.sin(ang)[..., None]  # (b, r, 1)
        wx = q0[:, 0] - origins[lo:hi, 0, None]  # (b, M)
        wy = q0[:, 1] - origins[lo:hi, 1, None]
        denom = dx * f[:, 1] - dy * f[:, 0]  # cross(d, e): (b, r, M)
        ok = np.abs(denom) > 1e-12
        safe = np.where(ok, denom, 1.0)
        t = (wx[:, None, :] * f[:, 1] - wy[:, None, :] * f[:, 0]) / safe
        u = (wx[:, None, :] * dy - wy[:, None, :] * dx) / safe
        hit = ok & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
        t = np.where(hit, t, np.inf)
        first = np.argmin(t, axis=2)  # (b, r): the first surface each sub-ray meets
        t_first = np.take_along_axis(t, first[..., None], axis=2)[..., 0]
        cos_inc = np.abs(np.take_along_axis(denom, first[..., None], axis=2)[..., 0]) / f_len[first]
        t_ret = np.where(cos_inc >= cos_crit, t_first, np.inf)
        out[lo:hi] = np.minimum(t_ret.min(axis=1), max_range)
    return out


# --- robot motion --------------------------------------------------------------------------------


def path_poses(
    waypoints: npt.ArrayLike,
    spacing: float = 0.1,
    turn_step: float = math.radians(30.0),
) -> FloatArray:
    """Robot poses (S, 3) along ``waypoints`` (K, 2): one every ``spacing`` metres of path.

    The heading is the direction of the current leg. At each interior waypoint the robot turns in
    place towards the next leg, with a pose every ``turn_step`` radians (at most) of the turn.
    The last waypoint is always included.
    """
    wp = np.asarray(waypoints, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2:
        raise ValueError(f"waypoints must be (K, 2) with K >= 2, got shape {wp.shape}")
    if not np.isfinite(wp).all():
        raise ValueError("waypoints must be finite")
    if not (spacing > 0 and math.isfinite(spacing)):
        raise ValueError(f"spacing must be a positive number of metres, got {spacing}")
    if not turn_step > 0:
        raise ValueError(f"turn_step must be positive, got {turn_step}")
    step = np.diff(wp, axis=0)
    keep = np.hypot(step[:, 0], step[:, 1]) > 1e-12
    wp = np.vstack((wp[:1], wp[1:][keep]))
    if len(wp) < 2:
        raise ValueError("waypoints must not all coincide")
    leg = np.diff(wp, axis=0)
    leg_len = np.hypot(leg[:, 0], leg[:, 1])
    heading = np.arctan2(leg[:, 1], leg[:, 0])
    cum = np.concatenate(([0.0], np.cumsum(leg_len)))
    total = cum[-1]

    s = np.arange(math.floor(total / spacing + 1e-9) + 1) * spacing
    if total - s[-1] > 1e-9:
        s = np.append(s, total)
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(leg) - 1)
    frac = (s - cum[seg])[:, None] / leg_len[seg, None]
    xy = wp[seg] + frac * leg[seg]
    moves = np.column_stack((xy, heading[seg]))
    keys = np.column_stack((s, np.ones_like(s)))

    turns, turn_keys = [], []
    for i in range(1, len(leg)):
        delta = se2.angle_diff(heading[i], heading[i - 1])
        m = math.ceil(abs(delta) / turn_step - 1e-9)
        if m == 0:
            continue
        th = heading[i - 1] + delta * np.arange(1, m + 1) / m
        turns.append(np.column_stack((np.repeat(wp[i : i + 1], m, axis=0), th)))
        turn_keys.append(np.column_stack((np.full(m, cum[i]), np.zeros(m))))
    if turns:
        moves = np.vstack((moves, *turns))
        keys = np.vstack((keys, *turn_keys))
        moves = moves[np.lexsort((keys[:, 1], keys[:, 0]))]
    return moves


def _drifted(poses: FloatArray, drift: float, rng: np.random.Generator) -> FloatArray:
    """Odometry poses: the true ``poses`` with a random-walk error of ``drift`` per metre/radian.

    Each move's translation gets Gaussian noise of sigma ``drift * distance`` and its rotation
    sigma ``drift * (distance + |turn|)``; the errors accumulate like a real wheel encoder's.
    """
    d = np.diff(poses[:, :2], axis=0)
    dist = np.hypot(d[:, 0], d[:, 1])
    dth = np.diff(np.unwrap(poses[:, 2]))
    n = len(d)
    head_err = np.concatenate(
        ([0.0], np.cumsum(rng.standard_normal(n) * drift * (dist + np.abs(dth))))
    )
    turned = np.column_stack((np.zeros(n), np.zeros(n), head_err[:-1]))
    noisy = se2.apply(turned, d)  # each move, turned by the heading error so far
    noisy += rng.standard_normal((n, 2)) * (drift * dist)[:, None]
    xy = poses[0, :2] + np.vstack((np.zeros((1, 2)), np.cumsum(noisy, axis=0)))
    th = poses[:, 2] + head_err
    return np.column_stack((xy, se2.wrap(th)))


def _ring(transducers: int, ring_radius: float) -> tuple[FloatArray, FloatArray]:
    if not 1 <= transducers <= 3600:
        raise ValueError(f"transducers must be between 1 and 3600, got {transducers}")
    bearing = ring_bearings(transducers)
    # Mounts rounded to a micrometre: the log text then does not depend on libm's last bit.
    offset = np.round(ring_radius * np.column_stack((np.cos(bearing), np.sin(bearing))), 6)
    return bearing, offset


@dataclass(frozen=True)
class _Sonar:
    """The sensor model both simulators share (angles in radians); see :func:`simulate_log`."""

    beam_width: float
    max_range: float
    critical_angle: float
    noise: tuple[float, float]
    dropout: float
    rays_per_beam: int

    @classmethod
    def checked(
        cls,
        beam_width_deg: float,
        max_range: float,
        critical_angle_deg: float,
        noise: tuple[float, float],
        dropout: float,
        rays_per_beam: int,
    ) -> _Sonar:
        """Validate the public (degree-valued) parameters and convert them."""
        if not 0 <= beam_width_deg < 180:
            raise ValueError(f"beam_width_deg must be in [0, 180), got {beam_width_deg}")
        if not (max_range > MIN_RANGE and math.isfinite(max_range)):
            raise ValueError(f"max_range must be finite and > {MIN_RANGE} m, got {max_range}")
        if not 0 <= critical_angle_deg <= 90:
            raise ValueError(f"critical_angle_deg must be in [0, 90], got {critical_angle_deg}")
        if len(noise) != 2 or min(noise) < 0 or not all(map(math.isfinite, noise)):
            raise ValueError(f"noise must be two non-negative numbers (a, b), got {noise}")
        if not 0 <= dropout <= 1:
            raise ValueError(f"dropout must be in [0, 1], got {dropout}")
        beam_width, critical_angle = math.radians(beam_width_deg), math.radians(critical_angle_deg)
        return cls(beam_width, max_range, critical_angle, noise, dropout, rays_per_beam)


def _measure(
    plan: FloorPlan,
    poses: FloatArray,
    bearing: FloatArray,
    offset: FloatArray,
    sonar: _Sonar,
    rng: np.random.Generator,
) -> FloatArray:
    """Noisy quantized ranges (S, n) of the ring at each true pose (S, 3)."""
    max_range, noise = sonar.max_range, sonar.noise
    mounts = se2.apply(poses[:, None, :], offset[None, :, :])  # (S, n, 2): in the world
    axis = poses[:, 2:3] + bearing  # (S, n)
    true = ring_ranges(
        plan.segments(),
        mounts.reshape(-1, 2),
        axis.ravel(),
        beam_width=sonar.beam_width,
        max_range=max_range,
        critical_angle=sonar.critical_angle,
        rays_per_beam=sonar.rays_per_beam,
    )
    ret = true < max_range
    noisy = true + rng.standard_normal(true.shape) * (noise[0] + noise[1] * true)
    lost = rng.random(true.shape) < sonar.dropout
    rng_out = np.where(ret & ~lost, np.round(np.maximum(noisy, 0.0), 3), max_range)
    rng_out = np.where(rng_out >= max_range, max_range, rng_out)
    return rng_out.reshape(poses.shape[0], -1)


# --- public simulators ---------------------------------------------------------------------------


def simulate_log(
    plan: FloorPlan,
    waypoints: npt.ArrayLike | None = None,
    *,
    transducers: int = 16,
    beam_width_deg: float = 25.0,
    max_range: float = 6.0,
    spacing: float = 0.1,
    noise: tuple[float, float] = (0.01, 0.01),
    critical_angle_deg: float = 65.0,
    dropout: float = 0.01,
    turn_step_deg: float = 30.0,
    heading_jitter_deg: float = 1.0,
    odometry_drift: float = 0.0,
    rays_per_beam: int = 9,
    ring_radius: float = RING_RADIUS,
    speed: float = 0.3,
    turn_rate: float = math.radians(45.0),
    seed: int | None = 0,
) -> SonarLog:
    """Drive a sonar-ring robot along a path through ``plan`` and record a :class:`SonarLog`.

    Parameters
    ----------
    plan : FloorPlan
        The world (its wall segments are what the beams hit).
    waypoints : (K, 2) array, optional
        The robot's path; default ``plan.path``.
    transducers : int
        Ring size; bearings ``2 pi j / transducers`` (16 -> 22.5 degrees apart, the Nomad 200).
    beam_width_deg : float
        Full cone angle of one transducer (Polaroid sonar: ~25-30 degrees).
    max_range : float
        Readings with no return are recorded as exactly ``max_range`` (metres).
    spacing : float
        One ring reading every ``spacing`` metres of path (plus turn-in-place readings).
    noise : (a, b)
        Range noise sigma ``a + b * r`` in metres (default 1 cm + 1 % of range).
    critical_angle_deg : float
        Incidence angle from the surface normal beyond which a smooth surface reflects the
        sound away (specular miss).
    dropout : float
        Fraction of readings randomly lost (recorded as ``max_range``).
    turn_step_deg : float
        At corners the robot turns in place, one reading every ``turn_step_deg`` at most.
    heading_jitter_deg : float
        The robot's true heading wobbles about the path direction with this sigma (a real robot
        never drives perfectly straight; without it, beams repeat exactly and stack points).
        The wobble is part of the true pose, so it is logged exactly.
    odometry_drift : float
        Logged poses drift from the true ones by a random walk of this sigma per metre (and per
        radian turned); 0 (the default) logs the exact ground-truth poses.
    rays_per_beam : int
        Sub-rays cast across each cone.
    ring_radius : float
        Transducer mount radius on the robot (the log's ``offset``).
    speed, turn_rate : float
        Robot speed (m/s) and turn rate (rad/s), for the readings' timestamps.
    seed : int or None
        Seed of ``np.random.default_rng``: the same seed gives the same log.

    Returns
    -------
    SonarLog
        ``kind="sonar"``, one scan per ring reading, ``source = plan.name``.
    """
    sonar = _Sonar.checked(
        beam_width_deg, max_range, critical_angle_deg, noise, dropout, rays_per_beam
    )
    if odometry_drift < 0:
        raise ValueError(f"odometry_drift must be >= 0, got {odometry_drift}")
    if not 0 <= heading_jitter_deg <= 45:
        raise ValueError(f"heading_jitter_deg must be in [0, 45], got {heading_jitter_deg}")
    if not (speed > 0 and turn_rate > 0):
        raise ValueError("speed and turn_rate must be positive")
    wp = plan.path if waypoints is None else np.asarray(waypoints, dtype=np.float64)
    if waypoints is None and len(wp) < 2:
        raise ValueError(f"plan {plan.name!r} has no robot path; pass waypoints")
    if wp.ndim == 2 and wp.shape[1] == 2 and len(wp) >= 2 and np.isfinite(wp).all():
        fault = path_fault(plan.free, wp)
        if fault:
            raise ValueError(f"waypoints: {fault} of plan {plan.name!r}")
    poses = path_poses(wp, spacing, math.radians(turn_step_deg))
    rng = np.random.default_rng(seed)
    if heading_jitter_deg > 0:
        wobble = rng.standard_normal(len(poses)) * math.radians(heading_jitter_deg)
        poses[:, 2] = se2.wrap(poses[:, 2] + wobble)
    bearing, offset = _ring(transducers, ring_radius)
    ranges = _measure(plan, poses, bearing, offset, sonar, rng)
    logged = _drifted(poses, odometry_drift, rng) if odometry_drift > 0 else poses
    d = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    dth = np.abs(np.diff(np.unwrap(poses[:, 2])))
    t_scan = np.concatenate(([0.0], np.cumsum(d / speed + dth / turn_rate)))
    return _ring_log(
        np.round(t_scan, 3), np.round(logged, 6), ranges, bearing, offset, max_range, sonar, plan
    )


def _ring_log(
    times: npt.NDArray[np.float64],
    poses: npt.NDArray[np.float64],
    ranges: npt.NDArray[np.float64],
    bearing: npt.NDArray[np.float64],
    offset: npt.NDArray[np.float64],
    max_range: float,
    sonar: _Sonar,
    plan: FloorPlan,
) -> SonarLog:
    """The log of ring readings ``ranges`` (scans, transducers) taken at ``times`` and
    ``poses`` (one per scan) by the ring of ``bearing`` / ``offset``."""
    n_scans, n = ranges.shape
    return SonarLog(
        time=np.repeat(times, n),
        scan=np.repeat(np.arange(n_scans, dtype=np.int64), n),
        transducer=np.tile(np.arange(n, dtype=np.int64), n_scans),
        pose=np.repeat(poses, n, axis=0),
        range=ranges.ravel(),
        bearing=np.tile(bearing, n_scans),
        offset=np.tile(offset, (n_scans, 1)),
        max_range=float(max_range),
        min_range=MIN_RANGE,
        beam_width=sonar.beam_width,
        source=plan.name,
        kind="sonar",
    )


def simulate_window(
    plan: FloorPlan,
    pose: npt.ArrayLike,
    *,
    turns: int = 4,
    transducers: int = 16,
    beam_width_deg: float = 25.0,
    max_range: float = 6.0,
    noise: tuple[float, float] = (0.01, 0.01),
    critical_angle_deg: float = 65.0,
    dropout: float = 0.01,
    rays_per_beam: int = 9,
    ring_radius: float = RING_RADIUS,
    seed: int | None = 0,
) -> SonarLog:
    """The readings of one scan at ``pose``: ``turns`` ring readings while the robot turns in
    place, as a :class:`~hecmap.log.SonarLog` (what arc carving needs: every reading's pose,
    mount and beam width; the first reading's pose is ``pose``).

    The robot turns by ``(360 / transducers) / turns`` degrees between readings, so the readings
    interleave evenly between the transducer bearings.
    """
    sonar = _Sonar.checked(
        beam_width_deg, max_range, critical_angle_deg, noise, dropout, rays_per_beam
    )
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"pose must be three finite numbers (x, y, theta), got {pose!r}")
    if turns < 1:
        raise ValueError(f"turns must be >= 1, got {turns}")
    if path_fault(plan.free, p[None, :2]):
        raise ValueError(
            f"pose ({p[0]:g}, {p[1]:g}) is not in the free space of plan {plan.name!r}"
        )
    bearing, offset = _ring(transducers, ring_radius)
    dtheta = (2 * np.pi / transducers) / turns * np.arange(turns)
    poses = np.column_stack((np.full(turns, p[0]), np.full(turns, p[1]), p[2] + dtheta))
    ranges = _measure(plan, poses, bearing, offset, sonar, np.random.default_rng(seed))
    return _ring_log(np.zeros(turns), poses, ranges, bearing, offset, max_range, sonar, plan)


def simulate_scan(
    plan: FloorPlan,
    pose: npt.ArrayLike,
    *,
    turns: int = 4,
    transducers: int = 16,
    beam_width_deg: float = 25.0,
    max_range: float = 6.0,
    noise: tuple[float, float] = (0.01, 0.01),
    critical_angle_deg: float = 65.0,
    dropout: float = 0.01,
    rays_per_beam: int = 9,
    ring_radius: float = RING_RADIUS,
    seed: int | None = 0,
) -> Scan:
    """One scan at ``pose``: the valid returns of :func:`simulate_window` (same parameters) on
    their beam axes, in the robot frame of ``pose`` (x forward), as a :class:`hecmap.log.Scan`
    with ``Scan.pose = pose``."""
    window = simulate_window(
        plan, pose, turns=turns, transducers=transducers, beam_width_deg=beam_width_deg,
        max_range=max_range, noise=noise, critical_angle_deg=critical_angle_deg,
        dropout=dropout, rays_per_beam=rays_per_beam, ring_radius=ring_radius, seed=seed,
    )  # fmt: skip
    p = window.pose[0].copy()
    return Scan(points=se2.world_to_robot(window.points(), p), pose=p, source=plan.name)


# --- a changed world -----------------------------------------------------------------------------

#: The bundled floor's edit (:func:`changed_world`): a 0.6 m box in room D, clear of the path ...
FLOOR_ADDED = (box(6.7, 11.5, 7.3, 12.1),)
#: ... and room A's table taken away (the robot's path loops around it).
FLOOR_REMOVED = (box(1.5, 1.5, 3.0, 2.5),)


@dataclass(frozen=True, eq=False)
class ChangedWorld:
    """A bundled world, the same world after furniture moved, and a run through each.

    ``log`` is the bundled log of ``plan`` (what the map is trained on); ``new_log`` is a second
    run of the same simulator along the same path through ``edited``. ``added`` and ``removed``
    are the edit's polygons, ``added_centers`` and ``removed_centers`` ``(n, 2)`` their centroids.
    """

    plan: FloorPlan
    edited: FloorPlan
    log: SonarLog
    new_log: SonarLog
    added: tuple[Polygon, ...]
    removed: tuple[Polygon, ...]

    @property
    def added_centers(self) -> FloatArray:
        return _centers(self.added)

    @property
    def removed_centers(self) -> FloatArray:
        return _centers(self.removed)


def _centers(polys: tuple[Polygon, ...]) -> FloatArray:
    return np.array([[p.centroid.x, p.centroid.y] for p in polys], dtype=np.float64).reshape(-1, 2)


def changed_world(
    name: str = "floor",
    *,
    add: tuple[Polygon, ...] | None = None,
    remove: tuple[Polygon, ...] | None = None,
    seed: int | None = 1,
    **simulate: Any,
) -> ChangedWorld:
    """The bundled world ``name`` edited in memory (``static_data`` is never touched), with a
    second sonar log of the edited world.

    ``add`` / ``remove`` default, for ``"floor"``, to :data:`FLOOR_ADDED` (one 0.6 m box) and
    :data:`FLOOR_REMOVED` (one table); other worlds must name theirs. The new log comes from
    :func:`simulate_log` with the bundled logs' settings (``spacing=0.2`` as in the floor's
    recipe) and ``seed`` (a different seed: a different run's noise); any other
    :func:`simulate_log` keyword (``odometry_drift=0.02``, ``waypoints=...``) passes through.
    """
    from hecmap.io import load_log
    from hecmap.io.floorplan import load_plan

    if name != "floor" and (add is None or remove is None):
        raise ValueError(
            f"changed_world({name!r}): only 'floor' has a default edit; pass add and remove"
        )
    added = tuple(FLOOR_ADDED if add is None else add)
    removed = tuple(FLOOR_REMOVED if remove is None else remove)
    plan = load_plan(name)
    edited = plan.edited(add=added, remove=removed, name=f"{plan.name} (edited)")
    options: dict[str, Any] = {"spacing": 0.2, **simulate}
    new_log = simulate_log(edited, seed=seed, **options)
    return ChangedWorld(plan, edited, load_log(name), new_log, added, removed)
