"""hecmap: compact self-organizing geometric certainty maps (HEC Kohonen networks) from sonar.

The data flows one way, and each arrow is one function::

    load_log(path)          -> SonarLog        (hecmap.io; simulate_log in hecmap.simulate)
    SonarLog.points()       -> (N, 2) points
    HECKohonen().fit(X)     -> model.nodes_: Nodes (hecmap.model, hecmap.nodes)
    path_polygons(model, p) -> C-space polygons (hecmap.contours)
    plan(model, start, goal)-> Plan            (hecmap.planning; Planner for many queries)
    localize(model, scan, guess) -> pose       (hecmap.localize.localize)
    save_map / load_map                        (hecmap.io.mapfile)

No export shares a submodule's name (``hecmap.localize`` is the module; its function is
``hecmap.localize.localize``), so ``import hecmap.x`` never changes what ``hecmap.y`` means.
The names below are imported lazily from their modules on first use, so ``import hecmap`` stays
cheap; ``from hecmap.model import HECKohonen`` works just as well.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # logs and data
    "SonarLog": "log",
    "Scan": "log",
    "scan_from_log": "log",
    "load_log": "io",
    "save_log": "io",
    "load_scan": "io",
    "emulate_sonar": "sonar",
    "bundled": "data",
    "FloorPlan": "floorplan",
    "load_plan": "io.floorplan",
    "simulate_log": "simulate",
    "simulate_scan": "simulate",
    # the map and its baselines
    "Nodes": "nodes",
    "HECKohonen": "model",
    "EuclideanKohonen": "model",
    "EpochStats": "model",
    "CertaintyGrid": "grid",
    "save_map": "io.mapfile",
    "load_map": "io.mapfile",
    # using the map
    "ellipse_rings": "contours",
    "path_polygons": "contours",
    "plan": "planning",
    "Plan": "planning",
    "Planner": "planning",
    "Climb": "localize",
    "iter_localize": "localize",
    "global_localize": "localize",
    "LocalizeResult": "localize",
    "GlobalResult": "localize",
    "make_scorer": "localize",
    "PointMap": "localize",
    # errors
    "HecmapError": "errors",
    "LogFormatError": "errors",
    "MapFileError": "errors",
    "PlanFormatError": "errors",
}

__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'hecmap' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"hecmap.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from hecmap.contours import ellipse_rings, path_polygons
    from hecmap.data import bundled
    from hecmap.errors import HecmapError, LogFormatError, MapFileError, PlanFormatError
    from hecmap.floorplan import FloorPlan
    from hecmap.grid import CertaintyGrid
    from hecmap.io import load_log, load_scan, save_log
    from hecmap.io.floorplan import load_plan
    from hecmap.io.mapfile import load_map, save_map
    from hecmap.localize import (
        Climb,
        GlobalResult,
        LocalizeResult,
        PointMap,
        global_localize,
        iter_localize,
        make_scorer,
    )
    from hecmap.log import Scan, SonarLog, scan_from_log
    from hecmap.model import EpochStats, EuclideanKohonen, HECKohonen
    from hecmap.nodes import Nodes
    from hecmap.planning import Plan, Planner, plan
    from hecmap.simulate import simulate_log, simulate_scan
    from hecmap.sonar import emulate_sonar
