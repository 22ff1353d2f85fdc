"""Replay: scrub back through training, epoch by epoch (the *Replay* folder).

Every epoch's map is kept as the model reported it (:class:`~hecmap.model.EpochStats`: means,
covariances, counts, the daughters born, how many nodes were pruned). The *Epoch shown* slider
draws any of them in place of the current map's ellipses, with that epoch's births ringed;
moving it pauses training and hides the live map's path polygons and path meanwhile. *Live*
(or the slider at its right end, or the next epoch) shows the current map again.

Once an epoch has been asked for, every kept epoch's ellipses and birth rings are also built as
a *still* (:meth:`app.canvas.ViserCanvas.still`), a few at a time while the worker is idle and
the slider rests (:data:`STILLS_DELAY`: not behind the move that asked); an
epoch that has one is shown by switching visibility, which the page draws one frame sooner
than new geometry (the first epochs asked for are drawn in place, as before their stills
exist). The stills hold at most :data:`STILL_SEGMENTS` line segments in all (every tab keeps
them in memory), are drawn at the confidence of the time (a new confidence drops them) and
go with Reset or a new log.

Memory: an epoch costs ``K × 56`` bytes (2 + 4 floats and one count per node), more once it
has been drawn (its axes and whiteners are kept with it; :attr:`Replay.nbytes` counts them);
``benchmarks/bench_app.py`` measures it on fr079. At most :data:`MAX_EPOCHS` are kept (the
oldest are dropped first), and Reset or a new log clears them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from app import draw, style
from app.features.training import Training, ellipse_segments
from app.session import MapChange, Post, Session, client_of, one_batch, show_text
from hecmap.nodes import Nodes

__all__ = [
    "EPOCH_LAYERS",
    "LIVE_ONLY",
    "MAX_EPOCHS",
    "SNAPSHOT_EPOCHS",
    "SNAPSHOT_SECONDS",
    "STILLS_DELAY",
    "STILLS_PER_TICK",
    "STILL_SEGMENTS",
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
#: The live layers a past epoch's still is shown in place of.
EPOCH_LAYERS = ("ellipses", "born")
#: The stills of all kept epochs hold at most this many line segments (each one is 2 triangles,
#: 72 bytes, in every tab): fr079's 100 epochs take ~370,000.
STILL_SEGMENTS = 600_000
#: Stills built per idle turn of the worker (a command waits at most for these).
STILLS_PER_TICK = 4
#: The stills are built only once the slider has rested this long (s): sent right behind a
#: move, their meshes (megabytes on a large map) hold up the page drawing that move.
STILLS_DELAY = 0.5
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
        self._overdrawn = False  # a past epoch was drawn over the live layers (not a still)
        self._want_stills = False  # an epoch was asked for: build every kept epoch's still
        self._asked_at = 0.0  # when (perf_counter) the last epoch was asked for
        self._stills: dict[int, int] = {}  # epoch -> line segments of its still
        self._still_p: float | None = None  # the confidence the stills are drawn at
        session.epoch_done.connect(self._record)
        session.add_ticker(self._build_stills)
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

    @property
    def stills(self) -> tuple[int, ...]:
        """The epochs that have a still (shown by a switch of visibility), ascending."""
        return tuple(sorted(self._stills))

    @property
    def still_segments(self) -> int:
        """Line segments the stills hold in all (at most :data:`STILL_SEGMENTS`)."""
        return sum(self._stills.values())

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
        with one_batch(self.session.canvas):
            self._show(epoch, last)

    def _show(self, epoch: int, last: int) -> None:
        if self.training.state.playing:
            self.training.set_playing(False)
        snap = self.history[epoch - self.history[0].epoch]
        self.shown = epoch
        self._want_stills, self._asked_at = True, time.perf_counter()
        if self._still_p != self.session.confidence:
            self._drop_stills()
        c = self.session.canvas
        if epoch in self._stills:
            c.show_still(_still_name(epoch), EPOCH_LAYERS + LIVE_ONLY)
        else:  # drawn over the live layers, which a still shown before gives back first
            c.show_still(None)
            c.hold(LIVE_ONLY, True)
            self._draw(snap.nodes, snap.born)
            self._overdrawn = True
        show_text(
            self.text,
            f"Showing epoch **{epoch}** of {last} · {snap.nodes.n_nodes} nodes · "
            f"{snap.born.size} born, {snap.pruned} pruned in it",
        )

    def go_live(self) -> None:
        """Show the current map again."""
        was, overdrawn = self.shown, self._overdrawn
        self.shown, self._overdrawn = None, False
        self.session.canvas.show_still(None)
        self.session.canvas.hold(LIVE_ONLY, False)
        if was is not None and overdrawn:
            # The live map at the level of detail the *Detail level* slider picks (not level 0),
            # without the past epoch's birth rings.
            self.session.canvas.segments("born", draw.EMPTY_SEGMENTS, style.BORN)
            self.training.redraw()
        self._describe()

    # -- following training --------------------------------------------------------------------
    def _on_confidence(self, _p: float) -> None:
        self._drop_stills()  # drawn at the old confidence
        if self.shown is not None and self.history:
            snap = self.history[self.shown - self.history[0].epoch]
            self.session.canvas.hold(LIVE_ONLY, True)
            self._draw(snap.nodes, snap.born)
            self._overdrawn = True

    # -- stills --------------------------------------------------------------------------------
    def _drop_stills(self, epochs: Any = None) -> None:
        gone = list(self._stills) if epochs is None else [e for e in epochs if e in self._stills]
        if gone:
            self.session.canvas.drop_stills([_still_name(e) for e in gone])
        for e in gone:
            del self._stills[e]
        if epochs is None:
            self._still_p = self.session.confidence

    def _build_stills(self) -> float | None:
        """Idle ticker: build the next few kept epochs' stills (newest first) while one is
        wanted, training is paused and the slider has rested :data:`STILLS_DELAY`; 0 (call
        again) until they are all built or the budget is spent."""
        if not self._want_stills or self.training.state.playing or not self.history:
            return None
        rest = STILLS_DELAY - (time.perf_counter() - self._asked_at)
        if rest > 0:
            return rest
        if self._still_p != self.session.confidence:
            self._drop_stills()
        built, total = 0, sum(self._stills.values())
        for snap in reversed(self.history[:-1]):  # the last epoch is the live map
            if snap.epoch in self._stills:
                continue
            layers = epoch_layers(snap.nodes, snap.born, self.session.confidence)
            n = sum(int(seg.shape[0]) for seg in layers.values())
            if total + n > STILL_SEGMENTS:
                continue
            self.session.canvas.still(
                _still_name(snap.epoch),
                {
                    "ellipses": (layers["ellipses"], style.ELLIPSES),
                    "born": (layers["born"], style.BORN),
                },
            )
            self._stills[snap.epoch] = n
            total += n
            built += 1
            if built >= STILLS_PER_TICK:
                return 0.0
        return None

    def _record(self, stats: Any) -> None:
        nodes = Nodes(np.array(stats.means), np.array(stats.covariances), np.array(stats.counts))
        born = np.asarray(stats.born, dtype=np.intp).reshape(-1)
        born = born[(born >= 0) & (born < nodes.n_nodes)]
        self.history.append(Snapshot(len(self.history) + 1, nodes, born, int(stats.pruned)))
        if len(self.history) > MAX_EPOCHS:
            self._drop_stills([self.history[0].epoch])
            del self.history[0]

    def _on_map(self, change: MapChange) -> None:
        if change.kind == "cleared":
            self._drop_stills()
            self.history, self.shown, self._overdrawn, self._want_stills = [], None, False, False
            self.session.canvas.hold(LIVE_ONLY, False)
        elif self.shown is not None and change.kind == "epoch":
            self.shown, self._overdrawn = None, False  # training moved on: the live map again
            self.session.canvas.show_still(None)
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


def _still_name(epoch: int) -> str:
    return f"epoch{epoch}"


def epoch_layers(nodes: Nodes, born: Any, p: float) -> dict[str, Any]:
    """One epoch on the scene: ``"ellipses"`` (every node's p-contour) and ``"born"`` (a ring
    around each node born in it; ``born``: their indices, or None), as line segments."""
    seg = draw.EMPTY_SEGMENTS
    if born is not None and len(born):
        at = nodes.means[np.asarray(born, dtype=np.intp)]
        seg = draw.circle_segments(at, style.BORN_RADIUS, style.BORN_VERTICES, style.BORN.z)
    return {"ellipses": ellipse_segments(nodes, p), "born": seg}
