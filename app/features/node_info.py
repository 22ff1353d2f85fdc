"""Node: click a node to see what it is (the *Node* folder).

A click on the floor with nothing armed selects the node of the drawn level of detail whose
p-contour holds the point, the nearest by Mahalanobis distance when several do. The folder
shows its id (its row in that level), level, the points it wins, its axes (one standard
deviation, m) and orientation, the KS compactness statistic of its points against the critical
value (:mod:`hecmap.compactness`: above it, the node divides once it is mature), its age in
epochs (level 0), and its family in the levels of detail (``Nodes.parents``): the coarser node it
subdivides and the finer nodes that subdivide it. Its points and contour are drawn in the
selection colour, its id on the map beside it; *Node ids* labels every node of the drawn level.
(viser sends the server clicks, not pointer moves, so an id cannot follow the mouse: the labels
stand in for a hover.)

The model keeps no node identities across epochs, so the selection follows the node whose
contour holds the selected node's previous centre; when none does (the node was pruned, or
divided and moved away) the selection ends and the folder says so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from app import draw, style
from app.features.training import Training
from app.session import MapChange, Post, Session, client_of, show_text

FloatArray = npt.NDArray[np.float64]

__all__ = ["MAX_IDS", "NO_SELECTION", "NodeInfo", "NodeInspector", "level_points", "node_at"]

NO_SELECTION = "Click a node on the map to inspect it."
#: While training plays, the selection and the ids are redrawn at most this often (s).
FOLLOW_SECONDS = 0.5
#: *Node ids* labels at most this many nodes (the ones with the most points).
MAX_IDS = 400
#: The folder lists at most this many children.
MAX_CHILDREN = 12


@dataclass(frozen=True)
class NodeInfo:
    """What the folder shows about one node (``axes_m``: standard deviations, major first;
    ``heading_deg``: the major axis's direction, degrees in [-90, 90))."""

    index: int
    level: int
    n_points: int
    mean: tuple[float, float]
    axes_m: tuple[float, float]
    heading_deg: float
    ks_statistic: float
    ks_critical: float
    age: int | None
    parent: int | None = None  # its node in level ``level - 1`` (None on level 0)
    children: tuple[int, ...] | None = None  # its nodes in level ``level + 1`` (None: no finer)

    def markdown(self) -> str:
        split = "divides when mature" if self.ks_statistic > self.ks_critical else "compact"
        age = "?" if self.age is None else str(self.age)
        return (
            f"**Node {self.index}** · level {self.level} · {self.n_points} points · age {age}\n\n"
            f"centre ({self.mean[0]:.2f}, {self.mean[1]:.2f}) m · axes (1σ) "
            f"{self.axes_m[0]:.3f} × {self.axes_m[1]:.3f} m · heading {self.heading_deg:.0f}°\n\n"
            f"KS {self.ks_statistic:.3f} vs critical {self.ks_critical:.3f}: {split}\n\n"
            f"{self.family()}"
        )

    def family(self) -> str:
        """``parent node 3 (level 0) · 4 children (level 2): 7, 8, 19, 20``."""
        parent = (
            "no parent (level 0)"
            if self.parent is None
            else f"parent node {self.parent} (level {self.level - 1})"
        )
        if self.children is None:
            return f"{parent} · no finer level yet (training ends with the levels of detail)"
        shown = ", ".join(map(str, self.children[:MAX_CHILDREN]))
        more = ", …" if len(self.children) > MAX_CHILDREN else ""
        n = len(self.children)
        kids = f"{n} child{'ren' if n != 1 else ''} (level {self.level + 1})"
        return f"{parent} · {kids}{': ' + shown + more if n else ''}"


def node_at(nodes: Any, xy: npt.ArrayLike, p: float) -> int | None:
    """The node whose p-contour holds ``xy`` (the nearest by Mahalanobis distance), or None."""
    if nodes is None or nodes.n_nodes == 0:
        return None
    d2 = nodes.mahalanobis(np.asarray(xy, dtype=np.float64).reshape(1, 2))[0]
    k = int(np.argmin(d2))
    return k if d2[k] <= float(nodes.radius(p)) ** 2 else None


def level_points(
    levels: Any, level: int, k: int, points: FloatArray, level0: npt.ArrayLike
) -> FloatArray:
    """The points node ``k`` of level ``level`` wins, as the levels of detail were fitted
    (:mod:`hecmap.levels`): ``level0`` is each point's level-0 winner; on each finer level a
    point goes to the nearest (Mahalanobis) child of its node."""
    chain = [int(k)]
    for i in range(int(level), 0, -1):
        chain.append(int(levels[i].parents[chain[-1]]))
    chain.reverse()  # the node's ancestors, level 0 first
    mine = points[np.asarray(level0) == chain[0]]
    for i in range(1, int(level) + 1):
        siblings = np.flatnonzero(levels[i].parents == chain[i - 1])
        if mine.shape[0] == 0 or siblings.size == 0:
            return mine[:0]
        nearest = siblings[np.argmin(levels[i].subset(siblings).mahalanobis(mine), axis=1)]
        mine = mine[nearest == chain[i]]
    return mine


class NodeInspector:
    """The *Node* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session, training: Training) -> None:
        self.session = session
        self.training = training
        self.selected: int | None = None
        self.level = 0  # the selected node's level of detail
        self.info: NodeInfo | None = None
        self.show_ids = False
        self._centre: FloatArray | None = None
        self._drawn_at = 0.0
        self._ids_for: tuple[int, float] | None = None  # (drawn nodes' id, when) of the labels
        session.floor_clicked.connect(self.select_at)
        session.map_changed.connect(self._on_map)
        session.confidence_changed.connect(lambda _p: self._draw())
        session.add_ticker(self.tick)

    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Node"):
            self.text = gui.add_markdown(NO_SELECTION)
            self.ids_box = gui.add_checkbox(
                "Node ids", False, hint="label every node of the drawn level with its id"
            )
            self.clear_button = gui.add_button("Clear selection")
        self.clear_button.on_click(lambda _event: post(self.clear, "clear selection"))

        @self.ids_box.on_update
        def _(event: Any) -> None:
            on = bool(self.ids_box.value)
            post(lambda: self.set_show_ids(on), "node ids", client_of(event))

    # -- commands ------------------------------------------------------------------------------
    def select_at(self, xy: FloatArray) -> None:
        """Select the node of the drawn level at ``xy`` (nothing there: the selection is
        cleared)."""
        levels, drawn = self.training.shown_levels()
        k = node_at(levels[drawn] if levels else None, xy, self.session.confidence)
        if k is None:
            self.clear()
            if levels:
                show_text(self.text, f"No node at ({xy[0]:.2f}, {xy[1]:.2f}) m. {NO_SELECTION}")
            return
        self.select(k, drawn)

    def select(self, k: int, level: int = 0) -> None:
        """Select node ``k`` of level of detail ``level`` of the current map and show it."""
        levels, _ = self.training.shown_levels()
        if not 0 <= level < len(levels) or not 0 <= k < levels[level].n_nodes:
            raise ValueError(f"no node {k} in level {level} of the map")
        self.selected, self.level = k, level
        self._centre = np.array(levels[level].means[k])
        self._draw()

    def clear(self) -> None:
        self.selected, self.info, self._centre = None, None, None
        show_text(self.text, NO_SELECTION)
        c = self.session.canvas
        c.segments("selected", draw.EMPTY_SEGMENTS, style.SELECTED)
        c.points("selected_points", draw.padded(np.zeros((0, 3))), style.SELECTED_POINTS)
        c.labels("selected_id", [], np.zeros((0, 3), np.float32))

    def set_show_ids(self, on: bool) -> None:
        """Label every node of the drawn level with its id (or remove the labels)."""
        self.show_ids = bool(on)
        self._ids_for = None
        self._draw_ids()

    # -- following the map ---------------------------------------------------------------------
    def _on_map(self, change: MapChange) -> None:
        if self.selected is None or self._centre is None:
            return
        if change.kind == "cleared" or self.session.nodes is None:
            self.clear()
            return
        now = time.perf_counter()
        if change.playing and now - self._drawn_at < FOLLOW_SECONDS:
            return  # while playing, follow the node a few times a second (its points cost N·K)
        levels, _ = self.training.shown_levels()
        level = min(self.level, len(levels) - 1)
        k = node_at(levels[level], self._centre, self.session.confidence)
        if k is None:
            self.clear()
            show_text(self.text, f"The node was pruned or divided. {NO_SELECTION}")
            return
        self.select(k, level)

    def tick(self) -> float | None:
        """Keep the id labels on the drawn level (a few times a second while it changes)."""
        if not self.show_ids:
            return None
        levels, drawn = self.training.shown_levels()
        key = id(levels[drawn]) if levels else 0
        if self._ids_for is not None and self._ids_for[0] == key:
            return None
        wait = FOLLOW_SECONDS - (time.perf_counter() - (self._ids_for or (0, 0.0))[1])
        if self.training.state.playing and wait > 0:
            return wait
        self._draw_ids()
        return None

    def _draw_ids(self) -> None:
        levels, drawn = self.training.shown_levels()
        nodes = levels[drawn] if levels and self.show_ids else None
        if nodes is None:
            self.session.canvas.labels("node_ids", [], np.zeros((0, 3), np.float32))
            self._ids_for = (0, time.perf_counter())
            return
        keep = np.sort(np.argsort(-np.asarray(nodes.counts), kind="stable")[:MAX_IDS])
        self.session.canvas.labels(
            "node_ids", [str(int(i)) for i in keep], draw.lift(nodes.means[keep], style.SELECTED.z)
        )
        self._ids_for = (id(nodes), time.perf_counter())

    def _draw(self) -> None:
        from hecmap.compactness import ks_compactness
        from hecmap.contours import ellipse_rings

        s, k = self.session, self.selected
        levels, _ = self.training.shown_levels()
        if k is None or not levels or self.level >= len(levels):
            return
        level = self.level
        nodes = levels[level]
        mine = self._points_of(levels, level, k)
        model = s.model
        alpha = float(getattr(model, "alpha", 0.05))
        if mine.shape[0] > 0:
            ks = ks_compactness(mine, alpha, eps=float(getattr(model, "eps", 0.0)))
            stat, crit = ks.statistic, ks.critical
        else:
            stat, crit = math.nan, math.nan
        ages = getattr(model, "_age", None)  # the model's own per-node age (epochs since birth)
        age = (
            int(ages[k]) if level == 0 and ages is not None and len(ages) == nodes.n_nodes else None
        )
        major = nodes.eigenvectors[k][:, 0]
        heading = (math.degrees(math.atan2(major[1], major[0])) + 90.0) % 180.0 - 90.0
        sig = nodes.sigmas[k]
        parent = None if level == 0 or nodes.parents is None else int(nodes.parents[k])
        children = None
        if level + 1 < len(levels) and levels[level + 1].parents is not None:
            children = tuple(int(c) for c in np.flatnonzero(levels[level + 1].parents == k))
        self.info = NodeInfo(
            index=k,
            level=level,
            n_points=int(mine.shape[0]),
            mean=(float(nodes.means[k, 0]), float(nodes.means[k, 1])),
            axes_m=(float(sig[0]), float(sig[1])),
            heading_deg=float(heading),
            ks_statistic=float(stat),
            ks_critical=float(crit),
            age=age,
            parent=parent,
            children=children,
        )
        self._drawn_at = time.perf_counter()
        show_text(self.text, self.info.markdown())
        ring = ellipse_rings(nodes.subset([k]), s.confidence, style.ELLIPSE_VERTICES)
        s.canvas.segments("selected", draw.ring_segments(ring, style.SELECTED.z), style.SELECTED)
        s.canvas.points(
            # Padded: the page updates the cloud in place instead of building a new one (and
            # its shader) for each node's number of points.
            "selected_points",
            draw.padded(draw.lift(mine, style.SELECTED_POINTS.z)),
            style.SELECTED_POINTS,
        )
        top = ring[0][np.argmax(ring[0][:, 1])]  # the id just above the contour
        s.canvas.labels(
            "selected_id",
            [f"node {k}" + (f" · level {level}" if level else "")],
            draw.lift(top[None], style.SELECTED.z),
        )

    def _points_of(self, levels: Any, level: int, k: int) -> FloatArray:
        """The log's points node ``k`` of ``level`` wins (the model's own assignment)."""
        s = self.session
        pts = s.data.points
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        if not s.fitted:
            win = np.argmin(levels[0].mahalanobis(pts), axis=1)
        else:
            win = np.asarray(s.model.predict(pts))
        return level_points(levels, level, k, pts, win)
