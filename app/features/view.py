"""View: what the scene shows (the *View* folder).

The legend, one checkbox per layer (sonar points, node ellipses, path polygons, the log's
robot path, the floor plan) and *Colour points by node*, which paints each sonar point in
the colour of the node that owns it, kept up to date as the map changes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from app import draw, style
from app.session import LoadedData, MapChange, Post, Session, client_of

__all__ = ["LAYERS", "View", "ViewState"]

#: The layers the View folder can hide: (checkbox label, scene node name).
LAYERS = (
    ("Sonar points", "points"),
    ("Node ellipses", "ellipses"),
    ("Path polygons", "polygons"),
    ("Robot path (log)", "robot_path"),
    ("Floor plan", "walls"),
    ("Explored space", "explored"),
)


@dataclass
class ViewState:
    color_by_node: bool = False


class View:
    """The *View* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.state = ViewState()
        session.map_changed.connect(self._on_map)
        session.data_changed.connect(self._on_data)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("View"):
            gui.add_markdown(style.LEGEND)
            # Layer checkboxes, with "Colour points by node" right under "Sonar points".
            (first, *rest) = LAYERS
            self.shown = {first[1]: gui.add_checkbox(first[0], True)}
            self.color_nodes = gui.add_checkbox("Colour points by node", False)
            self.shown.update({name: gui.add_checkbox(label, True) for label, name in rest})

        for name, box in self.shown.items():
            box.on_update(self._toggler(name, box, post))

        @self.color_nodes.on_update
        def _(event: viser.GuiEvent) -> None:
            on = bool(self.color_nodes.value)
            post(lambda: self.set_color_by_node(on), "colour points", client_of(event))

    def _toggler(self, name: str, box: Any, post: Post) -> Any:
        def on_update(event: viser.GuiEvent) -> None:
            on = bool(box.value)
            post(lambda: self.session.canvas.show(name, on), f"show {name}", client_of(event))

        return on_update

    # -- commands ------------------------------------------------------------------------------
    def set_color_by_node(self, on: bool) -> None:
        self.state.color_by_node = bool(on)
        self._color_points()

    # -- following the map and the data --------------------------------------------------------
    def _on_map(self, change: MapChange) -> None:
        if self.state.color_by_node:
            self._color_points()

    def _on_data(self, data: LoadedData) -> None:
        walls = self.shown["walls"]
        if data.floor is None:
            walls.value = False
            walls.disabled = True
        elif walls.disabled:  # a log with a floor plan after one without (a new map)
            walls.disabled = False
            walls.value = True
            self.session.canvas.show("walls", True)
        if self.state.color_by_node:
            self._color_points()

    def _color_points(self) -> None:
        s = self.session
        points = s.data.points[s.data.drawn]  # the points the scene shows
        xyz = draw.lift(points, style.POINTS.z)
        if not (self.state.color_by_node and s.nodes is not None and s.fitted):
            s.canvas.points("points", xyz, style.POINTS)
            return
        labels = np.asarray(s.model.predict(points), dtype=np.int64)
        s.canvas.points("points", xyz, style.POINTS, draw.point_colors(labels, s.nodes.n_nodes))
