"""TUM trajectory files: one pose per line, ``t x y z qx qy qz qw``, read by ``evo``.

The format of the TUM RGB-D benchmark, which ``evo_ape`` / ``evo_rpe`` / ``evo_traj`` read with
``evo_ape tum truth.txt tracked.txt``: a timestamp (s), a position (m) and an orientation as a
unit quaternion (x, y, z, w), separated by spaces; ``#`` starts a comment line. A planar pose
``(x, y, theta)`` is written with ``z = 0`` and the rotation ``theta`` about z
(``qz = sin(theta/2)``, ``qw = cos(theta/2)``); reading keeps x, y and the heading about z of
the (normalized) quaternion.

:func:`write_tum` writes atomically (:func:`hecmap._atomic.atomic_write`): a reader sees the old
file or the whole new one.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hecmap._atomic import atomic_write
from hecmap.errors import LogFormatError
from hecmap.se2 import yaw_from_quaternion

__all__ = ["encode_tum", "read_tum", "write_tum"]

FloatArray = npt.NDArray[np.float64]


def _checked(times: npt.ArrayLike, poses: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] != t.shape[0]:
        raise ValueError(f"poses must be (N, 3) for {t.shape[0]} times, got shape {p.shape}")
    bad = ~(np.isfinite(t) & np.isfinite(p).all(axis=1))
    if bad.any():
        raise ValueError(f"pose {int(np.argmax(bad))} has a NaN or infinite time or coordinate")
    return t, p


def encode_tum(times: npt.ArrayLike, poses: npt.ArrayLike, comment: str = "") -> bytes:
    """The text of a TUM file of planar ``poses (N, 3)`` at ``times (N,)``."""
    t, p = _checked(times, poses)
    half = 0.5 * p[:, 2]
    z = np.zeros_like(t)
    table = np.column_stack((t, p[:, 0], p[:, 1], z, z, z, np.sin(half), np.cos(half)))
    head = "# t x y z qx qy qz qw\n"
    if comment:
        head += "".join(f"# {line}\n" for line in comment.splitlines())
    rows = "".join(
        "{:.6f} {:.6f} {:.6f} {:.6f} {:.9f} {:.9f} {:.9f} {:.9f}\n".format(*row)
        for row in table.tolist()
    )
    return (head + rows).encode("ascii")


def write_tum(
    path: str | os.PathLike[str],
    times: npt.ArrayLike,
    poses: npt.ArrayLike,
    comment: str = "",
) -> Path:
    """Write planar ``poses (N, 3)`` at ``times (N,)`` to ``path`` as a TUM trajectory,
    atomically; ``comment`` lines go in the header. Returns the path."""
    atomic_write(path, encode_tum(times, poses, comment))
    return Path(path)


def read_tum(path: str | os.PathLike[str]) -> tuple[FloatArray, FloatArray]:
    """``(times (N,), poses (N, 3))`` of a TUM trajectory file.

    Raises :class:`~hecmap.errors.LogFormatError` naming the file and line for a line that is
    not 8 finite numbers or whose quaternion is zero.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise LogFormatError(source, "not a text file (TUM trajectories are text)") from None
    rows: list[list[float]] = []
    for k, line in enumerate(text.splitlines(), start=1):
        body = line.strip()
        if not body or body.startswith("#"):
            continue
        parts = body.replace(",", " ").split()
        if len(parts) != 8:
            raise LogFormatError(
                source, f"expected 8 fields (t x y z qx qy qz qw), got {len(parts)}", k
            )
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise LogFormatError(source, f"not a number in {body[:60]!r}", k) from None
        if not all(math.isfinite(v) for v in values):
            raise LogFormatError(source, "NaN or infinite value", k)
        if math.hypot(*values[4:]) == 0.0:
            raise LogFormatError(source, "zero quaternion", k)
        rows.append(values)
    if not rows:
        return np.zeros(0), np.zeros((0, 3))
    a = np.array(rows, dtype=np.float64)
    q = a[:, 4:] / np.linalg.norm(a[:, 4:], axis=1, keepdims=True)
    yaw = yaw_from_quaternion(q[:, 0], q[:, 1], q[:, 2], q[:, 3])
    return a[:, 0].copy(), np.column_stack((a[:, 1], a[:, 2], yaw))
