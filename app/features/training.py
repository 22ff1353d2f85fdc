"""Training: watch the HEC network learn the map, one epoch at a time (the *Training* folder).

Play, Pause, Step and Reset; the speed; the model's parameters (applied on Reset); the status
line ``Epoch N/100 · rho … · K nodes``, the progress bar and the fit / nodes plot (the fit
per point, :func:`fit_per_point`, compares across epochs whatever rho is). On the scene:
every node's ellipse at the confidence, and rings / crosses where nodes were born / pruned in
the last epoch. This is the one feature that changes the map (``session.model``,
``session.nodes``); it says so through ``session.map_changed``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import viser
import viser.uplot

from app import draw, style
from app.session import MapChange, Post, Session, client_of, show_text
from hecmap.nodes import Nodes

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "FINISHED_HINT",
    "PARAMETERS",
    "Parameter",
    "Training",
    "TrainingState",
    "ellipse_segments",
    "model_defaults",
]

#: How long (s) nodes born by mitosis / pruned stay marked after an epoch.
MARK_SECONDS = 0.8
#: The detail slider's finest level (a default map has levels 0, 1 and 2).
MAX_DETAIL = 2
#: Shown when Play or Step is pressed after the last epoch; cleared by Reset.
FINISHED_HINT = "Training finished: press Reset to train again."
#: While playing, the page is redrawn at most this many times per second: a browser cannot
#: show more, and a flood of updates only makes it fall behind.
MAX_REDRAW_HZ = 30.0


class Parameter(NamedTuple):
    """A number box for one :class:`~hecmap.model.HECKohonen` parameter. The model validates
    the value on Reset; ``low`` and ``high`` only bound what the box accepts."""

    label: str
    name: str
    step: float
    low: float | None = None
    high: float | None = None


#: The model parameters the panel edits (applied on Reset). The bounds keep the page usable
#: (thousands of nodes are ellipses the browser must draw); numpy's seeds are >= 0.
PARAMETERS = (
    Parameter("Initial nodes", "n_nodes", 1, high=2000),
    Parameter("Epochs", "epochs", 1, high=10_000),
    Parameter("KS alpha", "alpha", 0.001),
    Parameter("Seed", "random_state", 1, low=0, high=2**31 - 1),
)

_EMPTY_PLOT = (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan))

#: The plot's fit curve is measured on a fixed random sample of this many points (all of them
#: when the log has fewer): its cost per epoch stays bounded on a 43,000-point log.
FIT_SAMPLE = 2000
#: The plot's label for :func:`fit_per_point`, with its unit.
FIT_LABEL = "mean Mahalanobis² to nearest node (σ²)"


def fit_per_point(nodes: Nodes, points: FloatArray) -> float:
    """Mean over ``points`` of the squared Mahalanobis distance to the nearest node, in units
    of that node's own variance (σ²): about 2 for 2-D points that follow their node's Gaussian,
    large for points no node covers. Unlike the model's total error it does not change scale
    with rho, so epochs compare."""
    if nodes.n_nodes == 0 or points.shape[0] == 0:
        return float("nan")
    return float(np.mean(np.min(nodes.mahalanobis(points), axis=1)))


def fit_sample(points: FloatArray, seed: int = 0) -> FloatArray:
    """The fixed sample of at most :data:`FIT_SAMPLE` points the fit curve is measured on."""
    if points.shape[0] <= FIT_SAMPLE:
        return points
    pick = np.random.default_rng(seed).choice(points.shape[0], FIT_SAMPLE, replace=False)
    return points[np.sort(pick)]


def ellipse_segments(nodes: Nodes, p: float) -> npt.NDArray[np.float32]:
    """Every node's p-contour as line segments for one scene node, each ring with
    ``style.ELLIPSE_VERTICES`` vertices, fewer on a map of many nodes (``style.ELLIPSE_SEGMENTS``
    in all: what the page redraws every frame)."""
    from hecmap.contours import ellipse_rings

    n = draw.ring_vertices(
        nodes.n_nodes, style.ELLIPSE_VERTICES, style.ELLIPSE_SEGMENTS, style.ELLIPSE_MIN_VERTICES
    )
    return draw.ring_segments(ellipse_rings(nodes, p, n), style.ELLIPSES.z)


def model_defaults() -> dict[str, Any]:
    """The panel's starting parameters: the model's own defaults, with seed 0.

    The model's ``random_state=None`` draws fresh entropy on every fit; the inspector starts
    from seed 0 instead, so Reset replays the same run until the seed is changed.
    """
    from hecmap.model import HECKohonen

    defaults = HECKohonen().get_params()
    params = {p.name: defaults[p.name] for p in PARAMETERS}
    if params["random_state"] is None:
        params["random_state"] = 0
    return params


@dataclass
class TrainingState:
    """Where training is. ``params`` are the model's keyword arguments for the next Reset."""

    params: dict[str, Any] = field(default_factory=model_defaults)
    fit_iter: Iterator[Any] | None = None  # HECKohonen.iter_fit; None once finished
    epoch: int = 0
    rho: float = 1.0
    finished: bool = False
    playing: bool = False
    epochs_per_second: float = 30.0
    next_epoch_at: float = 0.0
    history_epoch: list[int] = field(default_factory=list)
    history_fit: list[float] = field(default_factory=list)  # fit_per_point after each epoch
    history_nodes: list[int] = field(default_factory=list)
    marks_until: float = 0.0  # born / pruned marks are cleared then (0: none shown)
    pending_born: list[FloatArray] = field(default_factory=list)  # not drawn yet (while playing)
    pending_pruned: list[FloatArray] = field(default_factory=list)
    last_draw_at: float = 0.0
    detail: int = 0  # the level of detail drawn (0: the compact map; finer once training ends)
    trained_on: Any = None  # the data points the model learns (None: a loaded map file)


class Training:
    """The *Training* folder and its commands. Commands run on the worker, after :meth:`build`."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.state = TrainingState()
        self._sample: FloatArray = np.zeros((0, 2))  # the fit curve's points (fit_sample)
        session.confidence_changed.connect(lambda _p: self._draw_map(None, None))
        session.add_ticker(self.tick)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Training"):
            self.status = gui.add_markdown("Epoch 0")
            self.progress = gui.add_progress_bar(0.0, color=style.PROGRESS)
            self.controls = gui.add_button_group("Run", ("Play", "Pause", "Step", "Reset"))
            self.speed = gui.add_slider(
                "Epochs / s", 1, 60, 1, 30, hint="60 = full speed (as fast as epochs run)"
            )
            self.detail = gui.add_slider(
                "Detail level", 0, MAX_DETAIL, 1, 0,
                hint="Which level of detail the ellipses show: 0 the compact map, finer levels "
                "nested in it (built when training ends)",
            )  # fmt: skip
            self.hint = gui.add_markdown("")
            self.plot = gui.add_uplot(
                data=_EMPTY_PLOT,
                series=(
                    viser.uplot.Series(label="epoch"),
                    viser.uplot.Series(
                        label=FIT_LABEL, stroke=style.PLOT_ERROR, width=2, scale="y"
                    ),
                    viser.uplot.Series(label="nodes", stroke=style.PLOT_NODES, width=2, scale="n"),
                ),
                scales={
                    "x": {"time": False, "auto": True},
                    "y": {"auto": True},
                    "n": {"auto": True},
                },
                axes=(
                    viser.uplot.Axis(),
                    viser.uplot.Axis(scale="y", stroke=style.PLOT_ERROR, size=60),
                    viser.uplot.Axis(
                        scale="n", side=1, stroke=style.PLOT_NODES, grid={"show": False}
                    ),
                ),
                aspect=1.6,
                title="Fit per point (σ²) and nodes per epoch",
            )
            with gui.add_folder("Parameters (applied on Reset)", expand_by_default=False):
                self.boxes = {
                    p.name: gui.add_number(
                        p.label, self.state.params[p.name], min=p.low, max=p.high, step=p.step
                    )
                    for p in PARAMETERS
                }

        @self.controls.on_click
        def _(event: viser.GuiEvent) -> None:
            what, cid = self.controls.value, client_of(event)
            if what == "Play":
                post(lambda: self.set_playing(True), "play", cid)
            elif what == "Pause":
                post(lambda: self.set_playing(False), "pause", cid)
            elif what == "Step":
                post(self.step_once, "step", cid)
            elif what == "Reset":
                params = self.panel_params()
                post(lambda: self.reset(params), "reset", cid)

        @self.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            eps = float(self.speed.value)
            post(lambda: self.set_speed(eps), "speed", client_of(event), "speed")

        @self.detail.on_update
        def _(event: viser.GuiEvent) -> None:
            level = int(self.detail.value)
            post(lambda: self.set_detail(level), "detail", client_of(event), "detail")

    def set_detail(self, level: int) -> None:
        """Draw the ellipses of level of detail ``level`` (the finest when the map has fewer)."""
        self.state.detail = max(0, int(level))
        self._draw_map(None, None)
        self._status()

    def redraw(self) -> None:
        """Draw the current map's ellipses again, at the level of detail the slider picks (what
        *Replay*'s *Live* goes back to)."""
        self._draw_map(None, None)

    def _levels(self) -> tuple[Nodes, ...]:
        """The map's levels of detail once training has finished (else just the drawn nodes)."""
        s = self.session
        if s.nodes is None:
            return ()
        if self.state.finished and s.fitted and hasattr(s.model, "levels_"):
            levels = tuple(s.model.levels_)
            if np.array_equal(levels[0].means, s.nodes.means):
                return levels
        return (s.nodes,)

    def _drawn(self) -> Nodes | None:
        levels = self._levels()
        return levels[min(self.state.detail, len(levels) - 1)] if levels else None

    def shown_levels(self) -> tuple[tuple[Nodes, ...], int]:
        """The map's levels of detail (only the current nodes while training) and the index of
        the one the ellipses show."""
        levels = self._levels()
        return levels, min(self.state.detail, len(levels) - 1) if levels else 0

    def panel_params(self) -> dict[str, Any]:
        """The parameter boxes' values, for the next Reset (read on the GUI thread)."""
        return {name: box.value for name, box in self.boxes.items()}

    # -- commands ------------------------------------------------------------------------------
    def reset(self, params: Mapping[str, Any] | None = None) -> None:
        """A new untrained model; ``params`` (any of :data:`PARAMETERS`' names) change the
        current ones. The model validates them: a bad value raises its ``ValueError`` and
        nothing changes. Nothing is drawn until Step or Play."""
        from hecmap.arcs import record_returns
        from hecmap.model import HECKohonen

        st, s = self.state, self.session
        wanted = {**st.params, **(params or {})}
        model = HECKohonen(**wanted)
        model.validate()  # the model's own rules and message, before anything changes
        st.params, s.model = wanted, model
        # on the returns the data place (carved on their arcs for a wide-beam log): the map says
        # so (hecmap.arcs.fitted_on_carved), and localizing and tracking on it carve too
        record_returns(model, s.data.returns == "carved")
        st.fit_iter, st.trained_on = model.iter_fit(s.data.points), s.data.points
        s.nodes = None
        st.epoch, st.rho, st.finished, st.playing = 0, 1.0, False, False
        st.history_epoch, st.history_fit, st.history_nodes = [], [], []
        self._sample = fit_sample(s.data.points)
        st.pending_born, st.pending_pruned = [], []
        s.canvas.segments("ellipses", draw.EMPTY_SEGMENTS, style.ELLIPSES)
        s.canvas.segments("born", draw.EMPTY_SEGMENTS, style.BORN)
        s.canvas.segments("pruned", draw.EMPTY_SEGMENTS, style.PRUNED)
        s.map_changed.emit(MapChange("cleared"))
        show_text(self.hint, "")
        self._status()

    def start_from(self, model: Any) -> None:
        """Show a fitted (loaded) model as the finished map."""
        st, s = self.state, self.session
        s.model, st.fit_iter, st.finished, st.trained_on = model, None, True, None
        s.nodes = model.nodes_
        st.epoch = int(getattr(model, "n_epochs_", 0))
        st.params["epochs"] = max(st.epoch, 1)
        st.rho = float(getattr(model, "rho_", 0.0))
        for name, box in self.boxes.items():
            box.value = st.params[name]
        self._draw_map(None, None)
        s.map_changed.emit(MapChange("settled"))
        self._status()

    def step_once(self) -> bool:
        """The Step button: stop playing, then one epoch."""
        self.set_playing(False)
        return self.step()

    def step(self) -> bool:
        """One epoch plus its redraw. Returns False when training had already finished."""
        st, s = self.state, self.session
        if st.fit_iter is None:
            st.playing = False
            show_text(self.hint, FINISHED_HINT)
            self._status()
            return False
        prev = s.nodes
        try:
            stats = next(st.fit_iter)
        except StopIteration:
            st.fit_iter, st.finished, st.playing = None, True, False
            self._after_training()
            return False
        st.epoch = len(st.history_epoch) + 1  # epochs run so far, whatever stats.epoch counts
        st.rho = float(stats.rho)
        nodes = s.nodes = stats.nodes
        s.epoch_done.emit(stats)
        st.history_epoch.append(st.epoch)
        st.history_fit.append(fit_per_point(nodes, self._sample))
        st.history_nodes.append(nodes.n_nodes)
        born = np.asarray(stats.born, dtype=np.int64).reshape(-1)
        born = born[(born >= 0) & (born < nodes.n_nodes)]
        st.pending_born.append(nodes.means[born])
        st.pending_pruned.append(_pruned_points(prev, nodes, stats.pruned))
        now = time.perf_counter()
        last = st.epoch >= st.params["epochs"]
        draw_now = not st.playing or last or now - st.last_draw_at >= 1.0 / MAX_REDRAW_HZ
        if draw_now:
            st.last_draw_at = now
            born_pts = np.concatenate(st.pending_born, axis=0)
            pruned_pts = np.concatenate(st.pending_pruned, axis=0)
            st.pending_born, st.pending_pruned = [], []
            self._draw_map(born_pts, pruned_pts)
            s.map_changed.emit(MapChange("epoch", playing=st.playing))
        if last:
            # The generator ends after the last epoch; close it now so the model is fitted.
            try:
                next(st.fit_iter)
            except StopIteration:
                pass
            st.fit_iter, st.finished, st.playing = None, True, False
            self._after_training()
        if draw_now:
            self._status()
        return True

    def run_to_end(self) -> int:
        """Run the remaining epochs (no pacing); returns how many ran."""
        n = 0
        while self.state.fit_iter is not None:
            if self.step():
                n += 1
        return n

    def set_playing(self, playing: bool) -> None:
        st = self.state
        if playing and st.fit_iter is None:
            st.playing = False
            show_text(self.hint, FINISHED_HINT)
        else:
            st.playing = playing
            st.next_epoch_at = time.perf_counter()
        if not playing:
            self.session.map_changed.emit(MapChange("settled"))
        self._status()

    def set_speed(self, epochs_per_second: float) -> None:
        self.state.epochs_per_second = float(min(max(epochs_per_second, 0.5), 1000.0))

    def add_points(self, points: FloatArray) -> tuple[int, int]:
        """Train ``points`` into the map (finishing training first): ``(nodes before, after)``.

        If the model refuses them, it is put back as it was and the error raised.
        """
        st, s = self.state, self.session
        if st.fit_iter is not None:
            self.run_to_end()
        if not s.fitted:
            raise ValueError("no fitted map to add to")
        before = s.n_nodes
        backup = copy.deepcopy(s.model)
        try:
            s.model.update(points)
        except Exception:
            s.model = backup  # the map stays as it was
            raise
        self.show_model(s.model)
        return before, s.n_nodes

    def show_model(self, model: Any, playing: bool = False) -> None:
        """Make ``model``, a fitted update of the map (an upload added, changes learned while
        tracking), the map, and draw it; ``playing``: more updates follow (an ``"epoch"``)."""
        s = self.session
        s.model = model
        s.nodes = model.nodes_
        self._draw_map(None, None)
        s.map_changed.emit(MapChange("epoch", playing=True) if playing else MapChange("settled"))
        self._status()

    def tick(self) -> float | None:
        """Play epochs at the set pace; clear the born / pruned marks when their time is up."""
        st = self.state
        now = time.perf_counter()
        waits: list[float] = []
        if st.playing:
            if now >= st.next_epoch_at:
                self.step()
                # Full speed (>= 60/s) means: as fast as the epochs run.
                period = 0.0 if st.epochs_per_second >= 60 else 1.0 / st.epochs_per_second
                st.next_epoch_at = max(st.next_epoch_at + period, time.perf_counter() - period)
            if st.playing:
                waits.append(max(0.0, st.next_epoch_at - time.perf_counter()))
        if st.marks_until:
            if now >= st.marks_until:
                st.marks_until = 0.0
                self.session.canvas.segments("born", draw.EMPTY_SEGMENTS, style.BORN)
                self.session.canvas.segments("pruned", draw.EMPTY_SEGMENTS, style.PRUNED)
            else:
                waits.append(st.marks_until - now)
        return min(waits) if waits else None

    # -- drawing -------------------------------------------------------------------------------
    def _after_training(self) -> None:
        s = self.session
        if s.fitted:
            if hasattr(s.model, "levels_"):
                s.model.levels_  # noqa: B018 - build the levels of detail (and calibration) now
            s.nodes = s.model.nodes_  # level 0, with its calibrated contours
            self._draw_map(None, None)
        s.map_changed.emit(MapChange("settled"))
        self._status()

    def _draw_map(self, born: FloatArray | None, pruned: FloatArray | None) -> None:
        """All nodes as their confidence ellipses (one scene node), plus born / pruned marks."""
        s = self.session
        nodes = self._drawn()
        if nodes is None:
            return
        s.canvas.segments("ellipses", ellipse_segments(nodes, s.confidence), style.ELLIPSES)
        marked = False
        seg = draw.EMPTY_SEGMENTS
        if born is not None and born.shape[0]:
            seg = draw.circle_segments(born, style.BORN_RADIUS, style.BORN_VERTICES, style.BORN.z)
            marked = True
        s.canvas.segments("born", seg, style.BORN)
        seg = draw.EMPTY_SEGMENTS
        if pruned is not None and pruned.shape[0]:
            seg = draw.cross_segments(pruned, style.PRUNED_SIZE, style.PRUNED.z)
            marked = True
        s.canvas.segments("pruned", seg, style.PRUNED)
        if marked:
            self.state.marks_until = time.perf_counter() + MARK_SECONDS

    def _status(self) -> None:
        st = self.state
        epochs = int(st.params["epochs"])
        levels = self._levels()
        drawn = min(st.detail, len(levels) - 1) if levels else 0
        k = levels[drawn].n_nodes if levels else 0
        line = draw.format_status(st.epoch, epochs, st.rho, k)
        if len(levels) > 1:
            counts = " / ".join(str(lv.n_nodes) for lv in levels)
            line += f" (level {drawn} of {counts})"
        if st.finished:
            line += " · done"
        elif st.playing:
            line += " · playing"
        show_text(self.status, line)
        self.progress.value = float(min(max(st.epoch / max(epochs, 1) * 100.0, 0.0), 100.0))
        if not st.history_epoch:  # uPlot needs at least one sample to draw later updates
            self.plot.data = _EMPTY_PLOT
            return
        self.plot.data = (
            np.asarray(st.history_epoch, dtype=np.float64),
            np.asarray(st.history_fit, dtype=np.float64),
            np.asarray(st.history_nodes, dtype=np.float64),
        )


def _pruned_points(prev: Nodes | None, now: Nodes, pruned: Any) -> FloatArray:
    """Where the nodes pruned this epoch were: the ``pruned`` previous nodes farthest from every
    current node (the model reports how many it pruned, not which)."""
    k = int(np.sum(pruned)) if pruned is not None else 0
    if prev is None or k <= 0 or prev.n_nodes == 0 or now.n_nodes == 0:
        return np.zeros((0, 2))
    d = np.min(np.linalg.norm(prev.means[:, None, :] - now.means[None, :, :], axis=-1), axis=1)
    return prev.means[np.argsort(d)[::-1][: min(k, prev.n_nodes)]]
