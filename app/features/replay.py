"""Replay: scrub back through training, epoch by epoch (the *Replay* folder).

Every epoch's map is kept as the model reported it (:class:`~hecmap.model.EpochStats`: means,
covariances, counts, the daughters born, how many nodes were pruned). The *Epoch shown* slider
draws any of them in place of the current map's ellipses, with that epoch's births ringed;
moving it pauses training and hides the live map's path polygons and path meanwhile. *Live*
(or the slider at its right end, or the next epoch) shows the current map again.

Memory: an epoch costs ``K × 56`` bytes (2 + 4 floats and one count per node), more once it
has been drawn (its axes and whiteners are kept with it; :attr:`Replay.nbytes` counts them);
``benchmarks/bench_app.py`` measures it on fr079. At most :data:`MAX_EPOCHS` are kept (the
oldest are dropped first), and Reset or a new log clears them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from app import draw, style
from app.features.training import Training, ellipse_segments
from app.session import MapChange, Post, Session, client_of, show_text
from hecmap.nodes import Nodes

__all__ = [
    "LIVE_ONLY",
    "MAX_EPOCHS",
    "SNAPSHOT_EPOCHS",
    "SNAPSHOT_SECONDS",
    "Replay",
    "Snapshot",
    "epoch_layers",
]

#: The most epochs kept for replay.
MAX_EPOCHS = 2000
#: The live map's layers hidden while a past epoch is shown: its path polygons and path belong
#: to the current map, not to that epoch (and the see-through polygons are the costliest fill
#: of a frame in software WebGL).
LIVE_ONLY = ("polygons", "path")
#: A saved snapshot replays at most this many epochs (evenly spread), this long each (s).
SNAPSHOT_EPOCHS = 200
SNAPSHOT_SECONDS = 0.1


@dataclass(frozen=True)
class Snapshot:
    """One epoch's map, as the model reported it."""

    epoch: int
    nodes: Nodes
    born: npt.NDArray[np.intp]
    pruned: int

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays it holds, with those its nodes computed once drawn (axes,
        whiteners: ``Nodes``' cached properties)."""
        return _arrays_nbytes(vars(self.nodes)) + int(self.born.nbytes)


def _arrays_nbytes(values: Any) -> int:
    """Bytes of the numpy arrays among ``values`` (a dict's values, tuples followed)."""
    items = values.values() if isinstance(values, dict) else values
    total = 0
    for v in items:
        if isinstance(v, np.ndarray):
            total += int(v.nbytes)
        elif isinstance(v, tuple):
            total += _arrays_nbytes(v)
    return total


class Replay:
    """The *Replay* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session, training: Training) -> None:
        self.session = session
        self.training = training
        self.history: list[Snapshot] = []
        self.shown: int | None = None  # the epoch drawn (None: the live map)
        session.epoch_done.connect(self._record)
        session.map_changed.connect(self._on_map)
        # Training redraws the live map on a confidence change; a past epoch shown stays shown.
        session.confidence_changed.connect(self._on_confidence)

    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Replay"):
            self.slider = gui.add_slider("Epoch shown", 0, 1, 1, 0, disabled=True)
            self.live_button = gui.add_button("Live")
            self.text = gui.add_markdown("No epochs yet.")

        @self.slider.on_update
        def _(event: Any) -> None:
            epoch = int(self.slider.value)
            cid = client_of(event)
            if cid is not None:  # a user's move (the server's own updates are not commands)
                post(lambda: self.show_epoch(epoch), "replay", cid, key="replay")

        self.live_button.on_click(lambda event: post(self.go_live, "live", client_of(event)))

    @property
    def nbytes(self) -> int:
        return sum(s.nbytes for s in self.history)

    # -- commands ------------------------------------------------------------------------------
    def show_epoch(self, epoch: int) -> None:
        """Draw the map as it was after ``epoch`` (pausing training); the last epoch: live."""
        if not self.history:
            raise ValueError("no epochs to replay yet: press Step or Play")
        first, last = self.history[0].epoch, self.history[-1].epoch
        if not first <= epoch <= last:
            raise ValueError(f"epoch {epoch} is not kept (epochs {first}..{last} are)")
        if epoch == last:
            self.go_live()
            return
        if self.training.state.playing:
            self.training.set_playing(False)
        snap = self.history[epoch - first]
        self.shown = epoch
        self.session.canvas.hold(LIVE_ONLY, True)
        self._draw(snap.nodes, snap.born)
        show_text(
            self.text,
            f"Showing epoch **{epoch}** of {last} · {snap.nodes.n_nodes} nodes · "
            f"{snap.born.size} born, {snap.pruned} pruned in it",
        )

    def go_live(self) -> None:
        """Show the current map again."""
        was = self.shown
        self.shown = None
        self.session.canvas.hold(LIVE_ONLY, False)
        if was is not None:
            # The live map at the level of detail the *Detail level* slider picks (not level 0),
            # without the past epoch's birth rings.
            self.session.canvas.segments("born", draw.EMPTY_SEGMENTS, style.BORN)
            self.training.redraw()
        self._describe()

    # -- following training --------------------------------------------------------------------
    def _on_confidence(self, _p: float) -> None:
        if self.shown is not None and self.history:
            snap = self.history[self.shown - self.history[0].epoch]
            self._draw(snap.nodes, snap.born)

    def _record(self, stats: Any) -> None:
        nodes = Nodes(np.array(stats.means), np.array(stats.covariances), np.array(stats.counts))
        born = np.asarray(stats.born, dtype=np.intp).reshape(-1)
        born = born[(born >= 0) & (born < nodes.n_nodes)]
        self.history.append(Snapshot(len(self.history) + 1, nodes, born, int(stats.pruned)))
        if len(self.history) > MAX_EPOCHS:
            del self.history[0]

    def _on_map(self, change: MapChange) -> None:
        if change.kind == "cleared":
            self.history, self.shown = [], None
            self.session.canvas.hold(LIVE_ONLY, False)
        elif self.shown is not None and change.kind == "epoch":
            self.shown = None  # training moved on: the live map is drawn again
            self.session.canvas.hold(LIVE_ONLY, False)
        if self.history:
            self.slider.max = max(self.history[-1].epoch, 1)
            self.slider.min = self.history[0].epoch
            if self.shown is None and self.slider.value != self.history[-1].epoch:
                self.slider.value = self.history[-1].epoch
        self.slider.disabled = len(self.history) < 2
        if self.shown is None:
            self._describe()

    def _describe(self) -> None:
        if not self.history:
            show_text(self.text, "No epochs yet.")
            return
        show_text(
            self.text,
            f"Live: epoch {self.history[-1].epoch} · {len(self.history)} epochs kept "
            f"({self.nbytes / 1e6:.2f} MB)",
        )

    def timeline(self, most: int = SNAPSHOT_EPOCHS) -> list[dict[str, Any]]:
        """The kept epochs as scene frames (:func:`epoch_layers`), at most ``most`` of them
        evenly spread, the last epoch always included; empty before any epoch."""
        n = len(self.history)
        if n == 0:
            return []
        picks = np.unique(np.linspace(0, n - 1, min(n, max(1, most))).round().astype(int))
        p = self.session.confidence
        return [epoch_layers(self.history[i].nodes, self.history[i].born, p) for i in picks]

    def _draw(self, nodes: Nodes, born: Any) -> None:
        c = self.session.canvas
        layers = epoch_layers(nodes, born, self.session.confidence)
        c.segments("ellipses", layers["ellipses"], style.ELLIPSES)
        c.segments("born", layers["born"], style.BORN)


def epoch_layers(nodes: Nodes, born: Any, p: float) -> dict[str, Any]:
    """One epoch on the scene: ``"ellipses"`` (every node's p-contour) and ``"born"`` (a ring
    around each node born in it; ``born``: their indices, or None), as line segments."""
    seg = draw.EMPTY_SEGMENTS
    if born is not None and len(born):
        at = nodes.means[np.asarray(born, dtype=np.intp)]
        seg = draw.circle_segments(at, style.BORN_RADIUS, style.BORN_VERTICES, style.BORN.z)
    return {"ellipses": ellipse_segments(nodes, p), "born": seg}
