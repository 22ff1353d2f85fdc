"""Planning: a path through the map at a confidence (the *Confidence & planning* folder).

The confidence slider (the p-contour of the ellipses and of the path polygons), the robot
radius, *Pick start & goal* and the plan's read-outs. On the scene: the path polygons (the
C-space obstacles at that confidence), the start and goal dots and the planned path. It follows
the map: after an epoch the polygons are regenerated (at most every 0.25 s while playing) and
the path replanned a little later (debounced); when the map settles, both at once.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import draw, style
from app.session import MapChange, Post, Session, client_of, one_batch, show_text
from app.upload import safe_display_name
from hecmap.nodes import Nodes

FloatArray = npt.NDArray[np.float64]

__all__ = ["Planning", "PlanningState"]

#: After an epoch the path is replanned at most this often (s): debounced, as epochs come fast.
REPLAN_DEBOUNCE_SECONDS = 0.15
#: While playing, the path polygons are regenerated at most this often (s).
POLYGON_REFRESH_SECONDS = 0.25


@dataclass
class PlanningState:
    """The plan and what it was made from (world-frame metres)."""

    robot_radius: float = 0.0
    polygons: list[Any] = field(default_factory=list)  # shapely polygons at the confidence
    start: FloatArray | None = None
    goal: FloatArray | None = None
    plan: Any = None  # hecmap.planning.Plan
    replan_due: float = 0.0  # perf_counter time of the debounced replan (0: none due)
    last_polygons_at: float = 0.0
    polygons_for: tuple[int, float, float] | None = None  # (nodes id, confidence, radius)
    explored_nodes: Any = None  # the nodes with the log's explored space, and their key
    explored_key: tuple[int, int] | None = None
    planner: Any = None  # hecmap.planning.Planner for that map, radius and bounds, and its key
    planner_key: tuple[Any, ...] | None = None
    planner_nodes: Any = None  # the nodes it was built for (compared by identity)


class Planning:
    """The *Confidence & planning* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.state = PlanningState()
        self._log: Any = None  # the log start and goal were picked on
        session.map_changed.connect(self._on_map)
        session.data_changed.connect(self._on_data)
        session.explored_changed.connect(lambda _region: self.replan())  # computed after loading
        session.pick_changed.connect(lambda _mode: show_text(self.plan_text, self._plan_text()))
        session.add_pick("start", "Click the start on the map", self._start_at)
        session.add_pick("goal", "Click the goal on the map", self._goal_at)
        session.add_ticker(self.tick)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Confidence & planning"):
            self.confidence = gui.add_slider(
                "Confidence", 0.50, 0.99, 0.01, 0.90, hint="contour probability of the polygons"
            )
            self.relaxed_text = gui.add_markdown("")
            self.map_text = gui.add_markdown("")
            self.radius = gui.add_number("Robot radius (m)", 0.0, min=0.0, max=2.0, step=0.05)
            self.pick_plan = gui.add_button("Pick start & goal", icon=viser.Icon.ROUTE)
            self.plan_text = gui.add_markdown("")

        @self.confidence.on_update
        def _(event: viser.GuiEvent) -> None:
            p = round(float(self.confidence.value), 2)
            post(lambda: self.set_confidence(p), "replan", client_of(event), key="confidence")

        @self.radius.on_update
        def _(event: viser.GuiEvent) -> None:
            r = float(self.radius.value)
            post(lambda: self.set_robot_radius(r), "radius", client_of(event), key="r")

        @self.pick_plan.on_click
        def _(event: viser.GuiEvent) -> None:
            post(lambda: self.session.pick("start"), "plan", client_of(event))

    # -- commands ------------------------------------------------------------------------------
    def set_confidence(self, p: float) -> None:
        """New confidence: ellipses redrawn, polygons regenerated, the path replanned at once,
        all sent to the page as one batch."""
        if not 0.5 <= p <= 0.99:
            raise ValueError(f"confidence must be in [0.50, 0.99], got {p}")
        with one_batch(self.session.canvas):
            self.session.confidence = float(p)
            self.session.confidence_changed.emit(float(p))
            self.refresh()

    def set_robot_radius(self, r: float) -> None:
        if not 0.0 <= r <= 2.0:
            raise ValueError(f"robot radius must be in [0, 2] m, got {r}")
        with one_batch(self.session.canvas):
            self.state.robot_radius = float(r)
            self.refresh()

    def refresh(self, replan_now: bool = True) -> None:
        """Regenerate the path polygons; replan now, or soon (debounced, see :meth:`tick`)."""
        from hecmap.contours import path_polygons

        st, s = self.state, self.session
        st.last_polygons_at = time.perf_counter()
        if s.nodes is None:
            return
        st.polygons = list(path_polygons(s.nodes, p=s.confidence, robot_radius=st.robot_radius))
        st.polygons_for = (id(s.nodes), s.confidence, st.robot_radius)
        v, f = draw.polygon_mesh(st.polygons, style.POLYGONS.z)
        s.canvas.mesh("polygons", v, f, style.POLYGONS)
        self._show_map_text()
        if replan_now:
            st.replan_due = 0.0
            self.replan()
        elif st.start is not None and st.goal is not None and not st.replan_due:
            st.replan_due = time.perf_counter() + REPLAN_DEBOUNCE_SECONDS

    def replan(self, client_id: int | None = None, announce: bool = False) -> None:
        """Plan start -> goal at the confidence (the planner relaxes it if it must); with
        ``announce``, a failure is also a notification to ``client_id``."""
        from hecmap.explored import UnexploredWarning

        st, s = self.state, self.session
        if st.start is None or st.goal is None or s.nodes is None:
            st.plan = None
            s.canvas.segments("path", draw.EMPTY_SEGMENTS, style.PATH)
            show_text(self.plan_text, self._plan_text())
            show_text(self.relaxed_text, "")
            return
        xmin, ymin, xmax, ymax = s.data.bounds
        fresh = st.polygons_for == (id(s.nodes), s.confidence, st.robot_radius)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnexploredWarning)  # the plan text says so
            planner = self._planner((xmin - 1.0, ymin - 1.0, xmax + 1.0, ymax + 1.0))
            result = planner.plan(
                st.start, st.goal, p=s.confidence, polygons=st.polygons if fresh else None
            )
        st.plan = result
        seg = draw.polyline_segments(result.path, style.PATH.z) if result.found else None
        s.canvas.segments("path", draw.EMPTY_SEGMENTS if seg is None else seg, style.PATH)
        show_text(self.plan_text, self._plan_text())
        relaxed = bool(getattr(result, "relaxed", False)) and result.found
        show_text(
            self.relaxed_text, f"relaxed to p = {float(result.confidence):.2f}" if relaxed else ""
        )
        if not result.found and announce:
            s.canvas.notify("No path", str(result.reason or "no path found"), client_id, True)

    def _planner(self, bounds: tuple[float, float, float, float]) -> Any:
        """The planner of the current map, robot radius and bounds (one per change of any: it
        keeps the map's touching graph and recent obstacles between slider moves)."""
        from hecmap.planning import Planner

        st = self.state
        nodes = self._explored_nodes()
        key = (st.robot_radius, bounds)
        if st.planner is None or st.planner_key != key or st.planner_nodes is not nodes:
            st.planner = Planner(nodes, st.robot_radius, bounds)
            st.planner_key, st.planner_nodes = key, nodes
        return st.planner

    def _explored_nodes(self) -> Nodes:
        """The map's nodes carrying the log's explored space (one copy per map change)."""
        st, s = self.state, self.session
        assert s.nodes is not None
        key = (id(s.nodes), id(s.data.explored))
        if st.explored_nodes is None or st.explored_key != key:
            st.explored_nodes = dataclasses.replace(s.nodes, explored=s.data.explored)
            st.explored_key = key
        return st.explored_nodes

    def polygons_file(self) -> tuple[str, bytes]:
        """The path polygons (and the path) as a GeoJSON file: ``(file name, content)``."""
        from hecmap.io.exports import polygons_geojson

        st, s = self.state, self.session
        if not st.polygons:
            raise ValueError("no polygons yet: train a map first")
        path = st.plan.path if st.plan is not None and st.plan.found else None
        doc = polygons_geojson(
            st.polygons, path, {"confidence": s.confidence}, explored=s.data.explored
        )
        stem = Path(safe_display_name(s.data.source)).stem
        return f"{stem}-p{round(s.confidence * 100):02d}.geojson", json.dumps(doc).encode("utf-8")

    def tick(self) -> float | None:
        """Run the debounced replan when it is due."""
        st = self.state
        if not st.replan_due:
            return None
        now = time.perf_counter()
        if now < st.replan_due:
            return st.replan_due - now
        st.replan_due = 0.0
        self.replan()
        return None

    # -- following the map and the clicks ------------------------------------------------------
    def _on_map(self, change: MapChange) -> None:
        st, s = self.state, self.session
        if change.kind == "cleared":
            st.polygons, st.plan = [], None
            s.canvas.segments("path", draw.EMPTY_SEGMENTS, style.PATH)
            s.canvas.mesh(
                "polygons",
                np.zeros((0, 3), np.float32),
                np.zeros((0, 3), np.uint32),
                style.POLYGONS,
            )
            show_text(self.plan_text, self._plan_text())
            self._show_map_text()
        elif change.kind == "epoch":
            due = time.perf_counter() - st.last_polygons_at >= POLYGON_REFRESH_SECONDS
            if not change.playing or due:
                self.refresh(replan_now=False)
            else:
                self._show_map_text()  # the node count changed, the polygons not yet
        else:
            self.refresh()

    def _on_data(self, data: Any) -> None:
        """A new log (not points added to this one): its start and goal and the plan go."""
        if data.log is self._log:
            return
        self._log = data.log
        st, c = self.state, self.session.canvas
        if st.start is None and st.goal is None and st.plan is None:
            return
        st.start = st.goal = st.plan = None
        st.replan_due = 0.0
        for name, paint in (("start", style.START), ("goal", style.GOAL)):
            c.points(name, draw.lift(np.zeros((1, 2)), style.HIDDEN_Z), paint)
        c.segments("path", draw.EMPTY_SEGMENTS, style.PATH)
        show_text(self.plan_text, self._plan_text())
        show_text(self.relaxed_text, "")

    def _start_at(self, xy: FloatArray, client_id: int | None) -> None:
        st, c = self.state, self.session.canvas
        st.start, st.goal = xy, None
        c.points("start", draw.lift(xy[None], style.START.z), style.START)
        c.points("goal", draw.lift(xy[None], style.HIDDEN_Z), style.GOAL)
        self.session.pick("goal")
        self.replan()

    def _goal_at(self, xy: FloatArray, client_id: int | None) -> None:
        self.state.goal = xy
        self.session.canvas.points("goal", draw.lift(xy[None], style.GOAL.z), style.GOAL)
        self.session.pick(None)
        self.replan(client_id, announce=True)

    # -- read-outs -----------------------------------------------------------------------------
    def _show_map_text(self) -> None:
        s = self.session
        text = ""
        if s.nodes is not None:
            text = (
                f"{s.nodes.n_nodes} ellipses · {len(self.state.polygons)} path polygons "
                f"at p {s.confidence:.2f}"
            )
        show_text(self.map_text, text)

    def _plan_text(self) -> str:
        st, mode = self.state, self.session.pick_mode
        if mode == "start":
            return "Click the **start** on the map."
        if mode == "goal":
            return "Click the **goal** on the map."
        if st.plan is None:
            if st.start is not None and st.goal is not None:
                return "Start and goal set; train a map to plan."
            return "No path yet: press *Pick start & goal*."
        r = st.plan
        unexplored = "" if r.explored else " · no explored space: unknown counts as free"
        if not r.found:
            return f"No path: {r.reason}{unexplored}"
        used = float(r.confidence)
        asked = f" (relaxed from {float(r.requested):.2f})" if r.relaxed else ""
        return (
            f"Path {float(r.length):.2f} m · p {used:.2f}{asked} · {r.path.shape[0]} waypoints"
            f"{unexplored}"
        )
