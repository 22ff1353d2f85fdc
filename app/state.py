"""The inspector's state: what is loaded, what has been learned, what the user has asked for.

Only the worker thread (:mod:`app.worker`) reads or writes an :class:`AppState`; the GUI posts
commands and the worker applies them, so nothing here needs a lock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "MAX_UPLOAD_BYTES",
    "AppState",
    "MapSnapshot",
    "TrainParams",
]

#: Uploads larger than this are refused (stated on the upload button).
MAX_UPLOAD_BYTES = 20 * 1024 * 1024


@dataclass
class TrainParams:
    """Training hyper-parameters the user may edit before Reset."""

    n_nodes: int = 8
    epochs: int = 100
    alpha: float = 0.05
    seed: int = 0

    def check(self) -> TrainParams:
        """Validate, raising ``ValueError`` with the field named."""
        if not 1 <= int(self.n_nodes) <= 2000:
            raise ValueError(f"initial nodes must be in 1..2000, got {self.n_nodes}")
        if not 1 <= int(self.epochs) <= 10_000:
            raise ValueError(f"epochs must be in 1..10000, got {self.epochs}")
        if not (0.0 < float(self.alpha) < 1.0):
            raise ValueError(f"KS alpha must be in (0, 1), got {self.alpha}")
        if int(self.seed) < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        return TrainParams(int(self.n_nodes), int(self.epochs), float(self.alpha), int(self.seed))


@dataclass(frozen=True, eq=False)
class MapSnapshot:
    """The map as the library's planners and scorers see it: ``means_``, ``covariances_``,
    ``counts_`` of one epoch (a model mid-training is not fitted yet, its snapshot is)."""

    means_: FloatArray
    covariances_: FloatArray
    counts_: npt.NDArray[np.int64]
    explored_: Any = None  # the region the log's sensor saw free (hecmap.explored)

    @property
    def n_nodes(self) -> int:
        return int(self.means_.shape[0])


@dataclass
class AppState:
    """Everything the worker knows. Arrays are world-frame metres unless noted."""

    source: str = ""
    log: Any = None  # hecmap.logs.SonarLog
    explored: Any = None  # its swept area (hecmap.explored.swept_area), grown by uploads
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    robot_path: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    scan_poses: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    floor: Any = None  # hecmap.simulate.FloorPlan or None
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)
    uploads_added: int = 0  # files added to the map ("add to map" uploads)
    uploaded_points: int = 0  # their points, included in ``points``

    params: TrainParams = field(default_factory=TrainParams)
    model: Any = None  # hecmap.model.HECKohonen
    fit_iter: Any = None  # the iter_fit generator, None once finished
    snapshot: MapSnapshot | None = None
    epoch: int = 0
    rho: float = 1.0
    finished: bool = False
    playing: bool = False
    epochs_per_second: float = 30.0
    next_epoch_at: float = 0.0
    history_epoch: list[int] = field(default_factory=list)
    history_error: list[float] = field(default_factory=list)
    history_nodes: list[int] = field(default_factory=list)
    marks_until: float = 0.0

    confidence: float = 0.9
    robot_radius: float = 0.0
    polygons: list[Any] = field(default_factory=list)
    start: FloatArray | None = None
    goal: FloatArray | None = None
    plan: Any = None  # hecmap.planning.Plan
    pick: str | None = None  # "start", "goal", "robot" or None

    marker: FloatArray | None = None  # the dropped robot's pose
    offset_xy: float = 0.3
    offset_deg: float = 5.0
    global_search: bool = False
    localize_seed: int = 0
    estimate: Any = None  # hecmap.localize.LocalizeResult
    truth: FloatArray | None = None
    animation: list[FloatArray] = field(default_factory=list)
    next_frame_at: float = 0.0

    upload_action: str = "add to map"
    color_by_node: bool = False

    @property
    def map(self) -> Any:
        """The current map for planning and localization (None before the first epoch)."""
        return self.snapshot

    @property
    def n_nodes(self) -> int:
        return 0 if self.snapshot is None else self.snapshot.n_nodes


def angle_error_deg(a: float, b: float) -> float:
    """Smallest absolute difference between two headings, in degrees."""
    d = (a - b + math.pi) % (2.0 * math.pi) - math.pi
    return abs(math.degrees(d))
