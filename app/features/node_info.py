"""Node: click a node to see what it is (the *Node* folder).

A click on the floor with nothing armed selects the node whose p-contour holds the point, the
nearest by Mahalanobis distance when several do. The folder shows its id (its row in the map),
level, the points it wins, its axes (one standard deviation, m) and orientation, the KS
compactness statistic of its points against the critical value (:mod:`hecmap.compactness`:
above it, the node divides once it is mature) and its age in epochs; its points and contour
are drawn in the selection colour.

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
from app.session import MapChange, Post, Session, show_text

FloatArray = npt.NDArray[np.float64]

__all__ = ["NO_SELECTION", "NodeInfo", "NodeInspector", "node_at"]

NO_SELECTION = "Click a node on the map to inspect it."
#: While training plays, the selection is redrawn at most this often (s).
FOLLOW_SECONDS = 0.5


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

    def markdown(self) -> str:
        split = "divides when mature" if self.ks_statistic > self.ks_critical else "compact"
        age = "?" if self.age is None else str(self.age)
        return (
            f"**Node {self.index}** · level {self.level} · {self.n_points} points · age {age}\n\n"
            f"centre ({self.mean[0]:.2f}, {self.mean[1]:.2f}) m · axes (1σ) "
            f"{self.axes_m[0]:.3f} × {self.axes_m[1]:.3f} m · heading {self.heading_deg:.0f}°\n\n"
            f"KS {self.ks_statistic:.3f} vs critical {self.ks_critical:.3f}: {split}"
        )


def node_at(nodes: Any, xy: npt.ArrayLike, p: float) -> int | None:
    """The node whose p-contour holds ``xy`` (the nearest by Mahalanobis distance), or None."""
    if nodes is None or nodes.n_nodes == 0:
        return None
    d2 = nodes.mahalanobis(np.asarray(xy, dtype=np.float64).reshape(1, 2))[0]
    k = int(np.argmin(d2))
    return k if d2[k] <= float(nodes.radius(p)) ** 2 else None


class NodeInspector:
    """The *Node* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.selected: int | None = None
        self.info: NodeInfo | None = None
        self._centre: FloatArray | None = None
        self._drawn_at = 0.0
        session.floor_clicked.connect(self.select_at)
        session.map_changed.connect(self._on_map)
        session.confidence_changed.connect(lambda _p: self._draw())

    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Node"):
            self.text = gui.add_markdown(NO_SELECTION)
            self.clear_button = gui.add_button("Clear selection")
        self.clear_button.on_click(lambda _event: post(self.clear, "clear selection"))

    # -- commands ------------------------------------------------------------------------------
    def select_at(self, xy: FloatArray) -> None:
        """Select the node at ``xy`` (nothing there: the selection is cleared)."""
        k = node_at(self.session.nodes, xy, self.session.confidence)
        if k is None:
            self.clear()
            if self.session.nodes is not None:
                show_text(self.text, f"No node at ({xy[0]:.2f}, {xy[1]:.2f}) m. {NO_SELECTION}")
            return
        self.select(k)

    def select(self, k: int) -> None:
        """Select node ``k`` of the current map and show it."""
        s = self.session
        nodes = s.nodes
        if nodes is None or not 0 <= k < nodes.n_nodes:
            raise ValueError(f"no node {k} in the map")
        self.selected = k
        self._centre = np.array(nodes.means[k])
        self._draw()

    def clear(self) -> None:
        self.selected, self.info, self._centre = None, None, None
        show_text(self.text, NO_SELECTION)
        self.session.canvas.segments("selected", draw.EMPTY_SEGMENTS, style.SELECTED)
        self.session.canvas.points(
            "selected_points", np.zeros((0, 3), np.float32), style.SELECTED_POINTS
        )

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
        k = node_at(self.session.nodes, self._centre, self.session.confidence)
        if k is None:
            self.clear()
            show_text(self.text, f"The node was pruned or divided. {NO_SELECTION}")
            return
        self.select(k)

    def _draw(self) -> None:
        from hecmap.compactness import ks_compactness
        from hecmap.contours import ellipse_rings

        s, k = self.session, self.selected
        if k is None or s.nodes is None:
            return
        nodes = s.nodes
        mine = self._points_of(k)
        model = s.model
        alpha = float(getattr(model, "alpha", 0.05))
        if mine.shape[0] > 0:
            ks = ks_compactness(mine, alpha, eps=float(getattr(model, "eps", 0.0)))
            stat, crit = ks.statistic, ks.critical
        else:
            stat, crit = math.nan, math.nan
        ages = getattr(model, "_age", None)  # the model's own per-node age (epochs since birth)
        age = int(ages[k]) if ages is not None and len(ages) == nodes.n_nodes else None
        major = nodes.eigenvectors[k][:, 0]
        heading = (math.degrees(math.atan2(major[1], major[0])) + 90.0) % 180.0 - 90.0
        sig = nodes.sigmas[k]
        self.info = NodeInfo(
            index=k,
            level=0,
            n_points=int(mine.shape[0]),
            mean=(float(nodes.means[k, 0]), float(nodes.means[k, 1])),
            axes_m=(float(sig[0]), float(sig[1])),
            heading_deg=float(heading),
            ks_statistic=float(stat),
            ks_critical=float(crit),
            age=age,
        )
        self._drawn_at = time.perf_counter()
        show_text(self.text, self.info.markdown())
        ring = ellipse_rings(nodes.subset([k]), s.confidence, style.ELLIPSE_VERTICES)
        s.canvas.segments("selected", draw.ring_segments(ring, style.SELECTED.z), style.SELECTED)
        s.canvas.points(
            "selected_points", draw.lift(mine, style.SELECTED_POINTS.z), style.SELECTED_POINTS
        )

    def _points_of(self, k: int) -> FloatArray:
        """The log's points node ``k`` wins (the model's own assignment)."""
        s = self.session
        pts = s.data.points
        if not s.fitted or pts.shape[0] == 0:
            win = np.argmin(s.nodes.mahalanobis(pts), axis=1) if s.nodes is not None else None
        else:
            win = np.asarray(s.model.predict(pts))
        if win is None:
            return np.zeros((0, 2))
        return pts[win == k]
