"""Replay: scrub back through training, epoch by epoch (the *Replay* folder).

Every epoch's map is kept as the model reported it (:class:`~hecmap.model.EpochStats`: means,
covariances, counts, the daughters born, how many nodes were pruned). The *Epoch shown* slider
draws any of them in place of the current map's ellipses, with that epoch's births ringed;
moving it pauses training. *Live* (or the slider at its right end, or the next epoch) shows the
current map again.

Memory: an epoch costs ``K × 56`` bytes (2 + 4 floats and one count per node), so 100 epochs
of a 300-node fr079 map take about 1.7 MB; at most :data:`MAX_EPOCHS` are kept (the oldest
are dropped first), and Reset or a new log clears them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from app import draw, style
from app.features.training import Training
from app.session import MapChange, Post, Session, client_of, show_text
from hecmap.nodes import Nodes

__all__ = ["MAX_EPOCHS", "Replay", "Snapshot"]

#: The most epochs kept for replay.
MAX_EPOCHS = 2000


@dataclass(frozen=True)
class Snapshot:
    """One epoch's map, as the model reported it."""

    epoch: int
    nodes: Nodes
    born: npt.NDArray[np.intp]
    pruned: int

    @property
    def nbytes(self) -> int:
        n = self.nodes
        return int(n.means.nbytes + n.covariances.nbytes + n.counts.nbytes + self.born.nbytes)


class Replay:
    """The *Replay* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session, training: Training) -> None:
        self.session = session
        self.training = training
        self.history: list[Snapshot] = []
        self.shown: int | None = None  # the epoch drawn (None: the live map)
        session.epoch_done.connect(self._record)
        session.map_changed.connect(self._on_map)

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
        self._draw(snap.nodes, snap.nodes.means[snap.born])
        show_text(
            self.text,
            f"Showing epoch **{epoch}** of {last} · {snap.nodes.n_nodes} nodes · "
            f"{snap.born.size} born, {snap.pruned} pruned in it",
        )

    def go_live(self) -> None:
        """Show the current map again."""
        s = self.session
        was = self.shown
        self.shown = None
        if was is not None and s.nodes is not None:
            self._draw(s.nodes, None)
        self._describe()

    # -- following training --------------------------------------------------------------------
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
        elif self.shown is not None and change.kind == "epoch":
            self.shown = None  # training moved on: the live map is drawn again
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

    def _draw(self, nodes: Nodes, born: Any) -> None:
        from hecmap.contours import ellipse_rings

        c = self.session.canvas
        rings = ellipse_rings(nodes, self.session.confidence, style.ELLIPSE_VERTICES)
        c.segments("ellipses", draw.ring_segments(rings, style.ELLIPSES.z), style.ELLIPSES)
        seg = draw.EMPTY_SEGMENTS
        if born is not None and len(born):
            seg = draw.circle_segments(born, style.BORN_RADIUS, style.BORN_VERTICES, style.BORN.z)
        c.segments("born", seg, style.BORN)
