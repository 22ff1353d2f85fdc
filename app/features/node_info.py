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

Highlights: the log's points are sorted by their node of the drawn level once per map, by the
idle worker once the map has rested (:data:`HIGHLIGHT_DELAY`), so that no click, not even the
first, makes a pass over the points. Once a node has been selected on a settled map (training
paused or finished, a map loaded) and the clicks rest (:data:`HIGHLIGHT_DELAY`), the idle
worker builds every node's highlight (its points and contour) as a hidden *still*
(:meth:`app.canvas.ViserCanvas.still`), a few dozen a turn, the nodes with the most points
first; selecting such a node is then a switch of visibility, which the page draws one frame
sooner than new geometry. They hold at most :data:`HIGHLIGHT_POINTS` points and
:data:`MAX_HIGHLIGHTS` nodes in all (the others are drawn in place, as while training or a
tracking run changes the map), and go when the map, its drawn level, the confidence or the
log changes (a new map after Reset or a new log waits for a selection again).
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
from app.session import MapChange, Post, Session, client_of, one_batch, show_text

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "HIGHLIGHTS_PER_TICK",
    "HIGHLIGHT_DELAY",
    "HIGHLIGHT_LAYERS",
    "HIGHLIGHT_POINTS",
    "MAX_HIGHLIGHTS",
    "MAX_IDS",
    "NO_SELECTION",
    "NodeInfo",
    "NodeInspector",
    "level_owners",
    "level_points",
    "node_at",
]

NO_SELECTION = "Click a node on the map to inspect it."
#: While training plays, the selection and the ids are redrawn at most this often (s).
FOLLOW_SECONDS = 0.5
#: *Node ids* labels at most this many nodes (the ones with the most points).
MAX_IDS = 400
#: The folder lists at most this many children.
MAX_CHILDREN = 12
#: The prebuilt highlights hold at most this many points in all (12 bytes each in every tab,
#: with ~2.3 kB of contour a node): a point is in one node's, so this is the log's size.
HIGHLIGHT_POINTS = 250_000
#: ... and at most this many nodes: two hidden scene nodes each, and the page runs a callback
#: for every scene node in every frame (fr079's 432 highlights: ~8 ms of script a frame).
MAX_HIGHLIGHTS = 500
#: Highlights built per idle turn of the worker (a command waits at most for these).
HIGHLIGHTS_PER_TICK = 32
#: The highlights are built once no node has been selected for this long (s): sent right
#: behind a click, they would hold up the page drawing it.
HIGHLIGHT_DELAY = 0.5
#: The layers a highlight stands in for (where a node without one is drawn in place).
HIGHLIGHT_LAYERS = ("selected", "selected_points")
_GROUP = "node"  # the canvas' still group of the highlights (one shown at a time)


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


def level_owners(
    levels: Any, level: int, points: FloatArray, level0: npt.ArrayLike
) -> npt.NDArray[np.intp]:
    """Each point's node in level ``level``, as the levels of detail were fitted
    (:mod:`hecmap.levels`): ``level0`` is each point's level-0 winner; on each finer level a
    point goes to the nearest (Mahalanobis) child of its node (-1: its node has none).

    One pass per level over the points, grouped by their node (a loop over nodes, not points).
    """
    own = np.asarray(level0, dtype=np.intp).copy()
    for i in range(1, int(level) + 1):
        parents = np.asarray(levels[i].parents, dtype=np.intp)
        nxt = np.full(own.shape, -1, dtype=np.intp)
        order = np.argsort(own, kind="stable")
        bounds = np.searchsorted(own[order], np.arange(levels[i - 1].n_nodes + 1))
        kids = np.argsort(parents, kind="stable")
        kid_bounds = np.searchsorted(parents[kids], np.arange(levels[i - 1].n_nodes + 1))
        for p in np.flatnonzero((np.diff(bounds) > 0) & (np.diff(kid_bounds) > 0)):
            mine = order[bounds[p] : bounds[p + 1]]
            siblings = kids[kid_bounds[p] : kid_bounds[p + 1]]
            if siblings.size == 1:
                nxt[mine] = siblings[0]
                continue
            d2 = levels[i].subset(siblings).mahalanobis(points[mine])
            nxt[mine] = siblings[np.argmin(d2, axis=1)]
        own = nxt
    return own


def level_points(
    levels: Any, level: int, k: int, points: FloatArray, level0: npt.ArrayLike
) -> FloatArray:
    """The points node ``k`` of level ``level`` wins (see :func:`level_owners`)."""
    return points[level_owners(levels, level, points, level0) == int(k)]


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
        # The points sorted by node for one level's nodes and points (see _membership).
        self._members: tuple[Any, Any, npt.NDArray[np.intp], npt.NDArray[np.intp]] | None = None
        # The highlights: built for (the drawn level's nodes, the confidence, the points) ...
        self._hl_for: tuple[Any, float, Any] | None = None
        self._hl_built: set[int] = set()  # ... for these nodes, ...
        self._hl_todo: list[int] = []  # ... to be built for these, in this order
        self._rings: Any = None  # (K, n, 2) the contours of the nodes they are built for
        self._in_place = False  # the selection is drawn in place (no highlight)
        self._via_highlight = False  # the selection shows through its highlight
        self._want_highlights = False  # a node was selected: build every node's highlight
        self._selected_at = 0.0  # when (perf_counter) a node was last selected
        self._changing = False  # more map changes follow at once (training, a tracking run)
        self._map_at = 0.0  # when (perf_counter) the map last changed
        session.floor_clicked.connect(self.select_at)
        session.map_changed.connect(self._on_map)
        session.confidence_changed.connect(lambda _p: self._draw())
        session.add_ticker(self.tick)
        session.add_ticker(self._build_highlights)
        session.add_ticker(self._sort_ahead)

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
        self._want_highlights, self._selected_at = True, time.perf_counter()
        self._draw()

    def clear(self) -> None:
        self.selected, self.info, self._centre = None, None, None
        show_text(self.text, NO_SELECTION)
        c = self.session.canvas
        with one_batch(c):
            c.show_still(None, group=_GROUP)
            self._via_highlight = False
            self._clear_in_place()
            c.labels("selected_id", [], np.zeros((0, 3), np.float32))
        self._sync_highlights()

    def _clear_in_place(self) -> None:
        c = self.session.canvas
        c.segments("selected", draw.EMPTY_SEGMENTS, style.SELECTED)
        c.points("selected_points", draw.padded(np.zeros((0, 3))), style.SELECTED_POINTS)
        self._in_place = False

    def set_show_ids(self, on: bool) -> None:
        """Label every node of the drawn level with its id (or remove the labels)."""
        self.show_ids = bool(on)
        self._ids_for = None
        self._draw_ids()

    # -- following the map ---------------------------------------------------------------------
    def _on_map(self, change: MapChange) -> None:
        self._changing = change.kind == "epoch" and change.playing
        self._map_at = time.perf_counter()
        if change.kind == "cleared":
            self._want_highlights = False  # a new map: none until a node is selected again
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

    # -- highlights ----------------------------------------------------------------------------
    @property
    def highlights(self) -> tuple[int, ...]:
        """The nodes of the drawn level whose highlight is built (shown by a switch), ascending."""
        return tuple(sorted(self._hl_built)) if self._hl_for == self._highlight_key() else ()

    @property
    def highlights_pending(self) -> int:
        """Highlights still to build for the current map (0 once all are built)."""
        return len(self._hl_todo) if self._hl_for == self._highlight_key() else 0

    def _highlight_key(self) -> tuple[Any, float, Any] | None:
        levels, drawn = self.training.shown_levels()
        if not levels:
            return None
        return (levels[drawn], self.session.confidence, self.session.data.points)

    def _sync_highlights(self, plan: bool = True) -> bool:
        """Drop the highlights if they were built for another map, level, confidence or log
        (and, with ``plan``, plan the new map's); whether the current ones may be built or
        shown."""
        key = self._highlight_key()
        if self._hl_for is not None and (
            key is None or any(a is not b for a, b in zip(self._hl_for, key, strict=True))
        ):
            self.session.canvas.drop_stills([_highlight_name(k) for k in self._hl_built])
            self._hl_for, self._hl_built, self._hl_todo = None, set(), []
            if self._via_highlight:  # the selection showed through one: draw it in place
                self._via_highlight = False
                self._draw()
        if key is None or self.training.state.playing or self._changing:
            return False  # while playing (or tracking) the map changes at once: nothing to keep
        if self._hl_for is None and not plan:
            return False
        if self._hl_for is None:
            nodes = key[0]
            _, starts = self._membership(*self.training.shown_levels())
            sizes = np.diff(starts)
            order = np.argsort(-sizes, kind="stable")
            order = order[sizes[order] > 0][:MAX_HIGHLIGHTS]
            fits = np.cumsum(sizes[order]) <= HIGHLIGHT_POINTS
            self._hl_for, self._hl_todo = key, [int(k) for k in order[fits]]
            self._rings = None if nodes.n_nodes == 0 else self._contours(nodes)
        return True

    def _contours(self, nodes: Any) -> Any:
        from hecmap.contours import ellipse_rings

        return ellipse_rings(nodes, self.session.confidence, style.ELLIPSE_VERTICES)

    def _build_highlights(self) -> float | None:
        """Idle ticker, once the map is settled and a node has been selected: when the clicks
        have rested :data:`HIGHLIGHT_DELAY`, build the next few nodes' highlights; 0 (call
        again) until they are all built."""
        ready = self._sync_highlights(plan=self._want_highlights)  # stale ones go at once
        if not self._want_highlights or not ready or not self._hl_todo:
            return None
        rest = HIGHLIGHT_DELAY - (time.perf_counter() - self._selected_at)
        if rest > 0:
            return rest
        levels, drawn = self.training.shown_levels()
        c = self.session.canvas
        with one_batch(c):
            for k in self._hl_todo[:HIGHLIGHTS_PER_TICK]:
                c.still(
                    _highlight_name(k),
                    {
                        "selected": (
                            draw.ring_segments(self._rings[k : k + 1], style.SELECTED.z),
                            style.SELECTED,
                        ),
                        "selected_points": (
                            draw.lift(self._points_of(levels, drawn, k), style.SELECTED_POINTS.z),
                            style.SELECTED_POINTS,
                        ),
                    },
                    _GROUP,
                )
                self._hl_built.add(k)
        del self._hl_todo[:HIGHLIGHTS_PER_TICK]
        return 0.0 if self._hl_todo else None

    def _draw(self) -> None:
        with one_batch(self.session.canvas):
            self._draw_selected()

    def _draw_selected(self) -> None:
        from hecmap.compactness import ks_compactness

        s, k = self.session, self.selected
        levels, drawn = self.training.shown_levels()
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
        ring = self._contours(nodes.subset([k]))
        if level == drawn and self._sync_highlights() and k in self._hl_built:
            s.canvas.show_still(_highlight_name(k), HIGHLIGHT_LAYERS)
            self._via_highlight = True
            if self._in_place:  # not to flash the previous node when drawn in place again
                self._clear_in_place()
        else:
            s.canvas.show_still(None, group=_GROUP)
            self._via_highlight = False
            s.canvas.segments(
                "selected", draw.ring_segments(ring, style.SELECTED.z), style.SELECTED
            )
            s.canvas.points(
                # Padded: the page updates the cloud in place instead of building a new one
                # (and its shader) for each node's number of points.
                "selected_points",
                draw.padded(draw.lift(mine, style.SELECTED_POINTS.z)),
                style.SELECTED_POINTS,
            )
            self._in_place = True
        top = ring[0][np.argmax(ring[0][:, 1])]  # the id just above the contour
        s.canvas.labels(
            "selected_id",
            [f"node {k}" + (f" · level {level}" if level else "")],
            draw.lift(top[None], style.SELECTED.z),
        )

    def _sort_ahead(self) -> float | None:
        """Idle ticker: once the map has rested :data:`HIGHLIGHT_DELAY` (paused, trained,
        loaded), sort the log's points by node of the drawn level (:meth:`_membership`, one
        pass of the points over the nodes), so that a first click only draws."""
        levels, drawn = self.training.shown_levels()
        if not levels or self.training.state.playing or self._changing:
            return None
        if self._sorted_for(levels[drawn]):
            return None
        rest = HIGHLIGHT_DELAY - (time.perf_counter() - self._map_at)
        if rest > 0:
            return rest
        self._membership(levels, drawn)
        return None

    def _sorted_for(self, nodes: Any) -> bool:
        """Whether the points are sorted (:meth:`_membership`) for ``nodes`` and the log's
        current points."""
        m = self._members
        return m is not None and m[0] is nodes and m[1] is self.session.data.points

    def _points_of(self, levels: Any, level: int, k: int) -> FloatArray:
        """The log's points node ``k`` of ``level`` wins (the model's own assignment)."""
        order, starts = self._membership(levels, level)
        return self.session.data.points[order[starts[k] : starts[k + 1]]]

    def _membership(
        self, levels: Any, level: int
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """The points' indices sorted by their node of ``level`` (the model's own assignment,
        :func:`level_owners`) and where each node's run starts (K + 1,): computed once per
        level's nodes and log (one pass of the points over the nodes)."""
        s = self.session
        pts, nodes = s.data.points, levels[level]
        if self._members is not None and self._sorted_for(nodes):
            return self._members[2], self._members[3]
        if pts.shape[0] == 0:
            win = np.zeros(0, dtype=np.intp)
        elif not s.fitted:
            win = np.argmin(levels[0].mahalanobis(pts), axis=1)
        else:
            win = np.asarray(s.model.predict(pts))
        own = level_owners(levels, level, pts, win)
        order = np.argsort(own, kind="stable")  # a node's points in the log's order
        starts = np.searchsorted(own[order], np.arange(nodes.n_nodes + 1))
        self._members = (nodes, pts, order, starts)
        return order, starts


def _highlight_name(k: int) -> str:
    return f"node{k}"
