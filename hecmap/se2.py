"""Planar rigid motions: headings, robot <-> world frames, pose composition and interpolation.

A *pose* is ``(x, y, theta)``: the robot frame's origin in the world (metres) and its heading
(radians, counter-clockwise from the world's x axis). Everything here is vectorized: a pose
argument may be ``(3,)`` or ``(P, 3)``, points ``(N, 2)``.

The one convention every module shares: headings are wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "angle_diff",
    "apply",
    "between",
    "compose",
    "interpolate_poses",
    "robot_to_world",
    "rotation",
    "world_to_robot",
    "wrap",
    "yaw_from_quaternion",
]

FloatArray = npt.NDArray[np.float64]


def wrap(theta: Any) -> Any:
    """Angles wrapped to ``[-pi, pi)`` (a float for a float, an array for an array)."""
    out = np.remainder(np.asarray(theta, dtype=np.float64) + math.pi, 2.0 * math.pi) - math.pi
    return float(out) if out.ndim == 0 else out


def angle_diff(a: Any, b: Any) -> Any:
    """The signed smallest rotation from ``b`` to ``a``, in ``[-pi, pi)``."""
    return wrap(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64))


def rotation(theta: Any) -> FloatArray:
    """Rotation matrices ``(..., 2, 2)`` of headings ``(...)``."""
    t = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def robot_to_world(points: npt.ArrayLike, pose: npt.ArrayLike) -> FloatArray:
    """Robot-frame ``points (N, 2)`` in the world: ``(N, 2)`` for one pose ``(3,)``, ``(P, N, 2)``
    for poses ``(P, 3)``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(pose, dtype=np.float64)
    out = apply(q.reshape(-1, 3)[:, None, :], pts[None, :, :])
    return out[0] if q.ndim == 1 else out


def apply(poses: npt.ArrayLike, points: npt.ArrayLike) -> FloatArray:
    """Points each given in the frame of its own pose, in the world: ``poses (..., 3)`` and
    ``points (..., 2)`` broadcast against each other (one pose per point, or one for all)."""
    pa = np.asarray(poses, dtype=np.float64)
    pb = np.asarray(points, dtype=np.float64)
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    x = pa[..., 0] + c * pb[..., 0] - s * pb[..., 1]
    y = pa[..., 1] + s * pb[..., 0] + c * pb[..., 1]
    return np.stack([x, y], axis=-1)


def world_to_robot(points: npt.ArrayLike, pose: npt.ArrayLike) -> FloatArray:
    """World ``points (N, 2)`` in the frame of one robot pose ``(3,)``: ``(N, 2)``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    x, y, theta = np.asarray(pose, dtype=np.float64).reshape(3)
    c, s = math.cos(theta), math.sin(theta)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy))


def compose(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """``a ⊕ b``: the pose ``b``, given in the frame of ``a``, in the world (broadcasts)."""
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    x = pa[..., 0] + c * pb[..., 0] - s * pb[..., 1]
    y = pa[..., 1] + s * pb[..., 0] + c * pb[..., 1]
    return np.stack([x, y, wrap(pa[..., 2] + pb[..., 2])], axis=-1)


def between(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """The pose ``b`` seen from ``a``, so that ``compose(a, between(a, b)) == b``: the odometry
    increment from ``a`` to ``b`` (broadcasts)."""
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    c, s = np.cos(pa[..., 2]), np.sin(pa[..., 2])
    dx, dy = pb[..., 0] - pa[..., 0], pb[..., 1] - pa[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(pb[..., 2] - pa[..., 2])], axis=-1)


def yaw_from_quaternion(qx: Any, qy: Any, qz: Any, qw: Any) -> Any:
    """Heading (rotation about z, radians) of unit quaternions ``(x, y, z, w)``."""
    qx, qy, qz, qw = (np.asarray(q, dtype=np.float64) for q in (qx, qy, qz, qw))
    out = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return float(out) if out.ndim == 0 else out


def interpolate_poses(t_known: npt.ArrayLike, poses: npt.ArrayLike, t: npt.ArrayLike) -> FloatArray:
    """Poses ``(len(t), 3)`` linearly interpolated in time between known poses ``(M, 3)`` at
    times ``t_known (M,)`` (headings along the shorter arc), clamped at the ends."""
    tk = np.asarray(t_known, dtype=np.float64).reshape(-1)
    pk = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    tq = np.asarray(t, dtype=np.float64).reshape(-1)
    order = np.argsort(tk, kind="stable")
    tk, pk = tk[order], pk[order]
    theta = np.unwrap(pk[:, 2])
    out = np.column_stack(
        (np.interp(tq, tk, pk[:, 0]), np.interp(tq, tk, pk[:, 1]), np.interp(tq, tk, theta))
    )
    out[:, 2] = wrap(out[:, 2])
    return out
