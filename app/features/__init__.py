"""The inspector's features, one module each, on one shared :class:`~app.session.Session`.

Each feature module holds a small state dataclass, a ``build(gui, post)`` that makes its panel
folder and wires its callbacks (a control, its callback and the command it posts side by side),
and the commands themselves, which run on the worker thread:

=========================  ==========================================================
:mod:`.training`           Play / Pause / Step / Reset, parameters, status, the ellipses
:mod:`.replay`             scrub back through the epochs (the map as it was)
:mod:`.planning`           confidence, robot radius, start & goal, polygons, the path
:mod:`.localize`           drop or drag the robot, scan, localize, the ghost's climb
:mod:`.tracking`           track the log through the map: poses, novelty, changes, learning
:mod:`.view`               the legend, layer checkboxes, colour points by node
:mod:`.node_info`          click a node: its points, axes, KS test, age
:mod:`.files`              load a log (and a map), uploads, downloads
:mod:`.pictures`           save the view as a PNG, the scene as a .viser snapshot
:mod:`.keys`               keyboard shortcuts and the help dialog (keys and mouse)
=========================  ==========================================================

A new control goes into the module of the folder it appears in. :class:`Features` puts them
together in page order; :class:`app.server.Inspector` gives it a viser server and the worker,
the unit tests a recording canvas and a fake panel.
"""

from __future__ import annotations

from typing import Any

from app.features.files import Files
from app.features.keys import Keys
from app.features.localize import Localize
from app.features.node_info import NodeInspector
from app.features.pictures import Pictures
from app.features.planning import Planning
from app.features.replay import Replay
from app.features.tracking import Tracking
from app.features.training import Training
from app.features.view import View
from app.session import Canvas, Post, Session

__all__ = [
    "TITLE",
    "Features",
    "Files",
    "Keys",
    "Localize",
    "NodeInspector",
    "Pictures",
    "Planning",
    "Replay",
    "Tracking",
    "Training",
    "View",
]

TITLE = "**hecmap inspector** — a self-organizing sonar map"


class Features:
    """Every feature on one session, and the page that shows them."""

    def __init__(self, canvas: Canvas, background: bool = False) -> None:
        """``background``: compute a loaded log's explored space in a child process after its
        first epoch (:mod:`app.background`), as the running inspector does; else at once."""
        self.session = Session(canvas)
        self.training = Training(self.session)
        self.replay = Replay(self.session, self.training)
        self.planning = Planning(self.session)
        self.localize = Localize(self.session)
        self.tracking = Tracking(self.session, self.training)
        self.view = View(self.session)
        self.node = NodeInspector(self.session, self.training)
        self.pictures = Pictures(self.session, self.replay)
        self.files = Files(
            self.session, self.training, self.planning, self.localize, self.tracking, background
        )
        self.keys = Keys(self.session, self.training, self.tracking)

    def build(self, gui: Any, post: Post) -> None:
        """The panel: title, source line and help, one folder per feature, the pick hint."""
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        gui.add_markdown(TITLE)
        self.session.source_text = gui.add_markdown("")
        self.keys.build(gui, post)
        for feature in (
            self.training,
            self.replay,
            self.planning,
            self.localize,
            self.tracking,
            self.view,
            self.node,
            self.files,
            self.pictures,
        ):
            feature.build(gui, post)
        self.session.pick_text = gui.add_markdown("")

    def close(self) -> None:
        self.files.close()
