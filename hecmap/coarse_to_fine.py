"""Coarse-to-fine localization: a wide basin first, then precision, on a map's levels of detail.

A climb against a scorer with a wide ``spread`` (nodes widened by 0.2 m) is pulled toward the
right pose from far away but settles a few centimetres off; a narrow one (0.05 m) is precise but
only near the answer. :class:`StagedScorer` runs one climb per :class:`Stage`, each starting
where the previous one ended, with smaller first steps for the later stages (they start close).

The default plan (:data:`DEFAULT_STAGES`) climbs the finest level twice, wide then narrow.
Measured on room, floor, intel-lab, fr079 and the drone (``benchmarks/bench_levels.py``, the
research notes in the README): starting on level 0 instead costs success on every real log (its
few large nodes have their best pose a decimetre away, and the second climb does not recover),
while the wide spread gives the basin the coarse level was meant to give.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["DEFAULT_STAGES", "Stage", "StagedScorer", "staged_scorer"]

FloatArray = npt.NDArray[np.float64]
FOOT = 0.3048


@dataclass(frozen=True)
class Stage:
    """One climb of a coarse-to-fine plan.

    ``level``: which level of detail (0 the coarsest, -1 the finest); ``spread``: the scorer's
    node widening (m, see :class:`~hecmap.localize.HECScorer`); ``step_xy`` (m) and
    ``step_theta`` (rad): the climb's first steps (it halves them down to the usual 1/8 ft and
    1/8°).
    """

    level: int = -1
    spread: float = 0.1
    step_xy: float = FOOT
    step_theta: float = math.radians(1.0)


#: Wide then narrow on the finest level (see the module docstring for why not level 0 first).
DEFAULT_STAGES: tuple[Stage, ...] = (
    Stage(level=-1, spread=0.2),
    Stage(level=-1, spread=0.05, step_xy=FOOT / 4, step_theta=math.radians(0.5)),
)


class StagedScorer:
    """The scorers of a coarse-to-fine plan, built once per map (see :func:`staged_scorer`).

    It scores like its first stage (so :func:`~hecmap.localize.global_localize` ranks its starts
    on the wide basin) and explains points like its last; :func:`~hecmap.localize.localize`
    runs every stage in turn.
    """

    kind = "hec"

    def __init__(self, stages: Sequence[tuple[Any, Stage]]) -> None:
        if not stages:
            raise ValueError("a coarse-to-fine plan needs at least one stage")
        self.stages = tuple(stages)
        first = self.stages[0][0]
        self.bounds = first.bounds
        self.start_bounds = getattr(first, "start_bounds", first.bounds)

    @property
    def n_nodes(self) -> int:
        """Nodes of the last (finest) stage's level."""
        return int(self.stages[-1][0].n_nodes)

    def prepare(self, points: FloatArray) -> Any:
        return self.stages[0][0].prepare(points)

    def score(self, scan: Any, poses: FloatArray) -> FloatArray:
        return np.asarray(self.stages[0][0].score(scan, poses))

    def field(self, world: FloatArray) -> FloatArray:
        return np.asarray(self.stages[0][0].field(world))

    def explained(self, world: FloatArray) -> npt.NDArray[np.bool_]:
        return np.asarray(self.stages[-1][0].explained(world))


def staged_scorer(levels: Sequence[Any], stages: Sequence[Stage] = DEFAULT_STAGES) -> StagedScorer:
    """The :class:`StagedScorer` of ``levels`` (:class:`~hecmap.nodes.Nodes`, coarsest first).

    Raises ``ValueError`` when a stage names a level the map does not have.
    """
    from hecmap.localize import HECScorer

    built: dict[tuple[int, float], Any] = {}
    out = []
    n = len(levels)
    for s in stages:
        i = s.level if s.level >= 0 else n + s.level
        if not 0 <= i < n:
            raise ValueError(f"stage level {s.level} out of range: this map has {n} level(s)")
        key = (i, float(s.spread))
        if key not in built:
            built[key] = HECScorer(levels[i], spread=s.spread)
        out.append((built[key], s))
    return StagedScorer(out)
