"""Test doubles shared by several test modules."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class FakeMap:
    """The least a map must have for contours, planning and metrics: nodes only, no methods."""

    means_: np.ndarray
    covariances_: np.ndarray
    counts_: np.ndarray


def fake_map(means: npt.ArrayLike, covs: npt.ArrayLike) -> FakeMap:
    """A map of the given nodes (K, d) and (K, d, d), each holding 50 points."""
    m = np.asarray(means, dtype=float)
    return FakeMap(m, np.asarray(covs, dtype=float), np.full(len(m), 50, dtype=np.int64))
