"""Tracking: follow the robot through the map along a log (the *Tracking* folder).

*Track the log* runs :func:`hecmap.tracking.iter_track` over the log loaded on the map (or one
uploaded with *Upload does: track this log through the map*) and plays the run on the scene: the
tracked pose and the odometry-only pose side by side (two robots and their trails), each window's
points (the ones the map does not explain, the novelty, highlighted), the changes found so far
outlined, and windows that could not be matched crossed. With *Learn changes* the tracker updates
its own copy of the map with the changed points as it goes (``update=True``); that copy becomes
the session's map, drawn by *Training* (:meth:`~app.features.training.Training.show_model`), and
the followers hear of it (``"epoch"`` while playing, ``"settled"`` at a pause or the end). The
map holds still during a run: *Track the log* pauses training, and an epoch pauses the run.

Playback: *Play track* / *Pause track* and a speed, real time (x1: a window is shown when the
log's clock reaches its time), x4, or as fast as the windows are matched (max, drawn at most 30
times a second). One window is matched per worker turn and the next is matched ahead while the
clock catches up, so every other command (a tab's click, a slider) runs in between: the page
never waits for the run. The status line gives ``Window i/N · matched ... · changes``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import draw, style
from app.features.training import Training
from app.session import LoadedData, MapChange, Post, Session, client_of, show_text
from app.upload import safe_display_name

FloatArray = npt.NDArray[np.float64]

__all__ = ["SPEEDS", "Tracking", "TrackingState"]

#: The speed list: label -> how many seconds of log per second of wall time (inf: max).
SPEEDS = {"x1 (real time)": 1.0, "x4": 4.0, "max": float("inf")}
#: While playing, the scene is redrawn at most this often (as training does).
MAX_REDRAW_HZ = 30.0
#: Novelty stays on the scene for this many windows (so it can be seen at x4 and max).
NOVELTY_WINDOWS = 30
#: A playback that falls this far (s of wall time) behind its clock restarts the clock from the
#: window it shows, rather than rushing through the backlog.
MAX_LAG_SECONDS = 1.0
#: The status line before any track.
IDLE_TEXT = "Train a map, then press *Track the log*."


@dataclass
class TrackingState:
    """The log being tracked and where its playback stands (metres, radians, seconds)."""

    source: str = ""  # the name of the log to track
    log: Any = None  # hecmap.log.SonarLog: the loaded log, or one uploaded to track
    uploaded: bool = False
    learn: bool = False  # update the map with the changes (iter_track(update=True))
    speed: float = 1.0  # seconds of log per second of wall time (inf: as fast as possible)
    tracker: Any = None  # what hecmap.tracking.iter_track returned (None: no run)
    n_windows: int = 0
    learning: bool = False  # the current run learns (fixed when it starts)
    playing: bool = False
    finished: bool = False
    pending: Any = None  # the next TrackedWindow, matched ahead, not shown yet
    clock_wall: float = 0.0  # the playback clock: wall time ...
    clock_log: float = 0.0  # ... at which the log's clock read this
    last_draw_at: float = 0.0
    shown: int = 0  # windows shown
    matched: int = 0
    last: Any = None  # the last window shown
    poses: list[FloatArray] = field(default_factory=list)
    odometry: list[FloatArray] = field(default_factory=list)
    unmatched: list[FloatArray] = field(default_factory=list)
    novelty: deque[FloatArray] = field(default_factory=lambda: deque(maxlen=NOVELTY_WINDOWS))
    changes: tuple[Any, ...] = ()
    map_updates: int = 0  # times the run's learning changed the map


class Tracking:
    """The *Tracking* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session, training: Training) -> None:
        self.session = session
        self.training = training
        self.state = TrackingState()
        self._emitting = False  # this feature is announcing a map it learned
        self._data_log: Any = None  # the session's log, as last seen
        self._sent: dict[str, Any] = {}  # what the rarely changing layers last showed
        session.data_changed.connect(self._on_data)
        session.map_changed.connect(self._on_map)
        session.add_ticker(self.tick)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Tracking"):
            self.track_button = gui.add_button(
                "Track the log",
                icon=viser.Icon.ROUTE,
                disabled=True,
                hint="follow the robot through the map along the log, from its first pose",
            )
            self.controls = gui.add_button_group("Playback", ("Play track", "Pause track"))
            self.speed = gui.add_dropdown("Track speed", tuple(SPEEDS))
            self.learn = gui.add_checkbox(
                "Learn changes",
                False,
                hint="update the map with the changed points as the run goes (from the next "
                "Track the log)",
            )
            self.source_text = gui.add_markdown("")
            self.status = gui.add_markdown(IDLE_TEXT)
            gui.add_markdown(style.TRACK_LEGEND)
        self.track_button.disabled = True  # (the fake panel ignores the keyword)

        @self.track_button.on_click
        def _(event: viser.GuiEvent) -> None:
            post(self.start, "track the log", client_of(event))

        @self.controls.on_click
        def _(event: viser.GuiEvent) -> None:
            playing, cid = self.controls.value == "Play track", client_of(event)
            post(lambda: self.set_playing(playing), "play track", cid)

        @self.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            factor = SPEEDS[str(self.speed.value)]
            post(lambda: self.set_speed(factor), "track speed", client_of(event), "track speed")

        @self.learn.on_update
        def _(event: viser.GuiEvent) -> None:
            on = bool(self.learn.value)
            post(lambda: self.set_learn(on), "learn changes", client_of(event), "learn")

    # -- commands ------------------------------------------------------------------------------
    def start(self) -> None:
        """*Track the log*: track the log to track from its first window (a run in progress
        starts over)."""
        self._begin(self.state.source, self.state.log, self.state.uploaded)

    def track_log(self, source: str, log: Any) -> None:
        """Track ``log`` (named ``source``: an upload) now, and from now on instead of the
        loaded log; raises before any change when there is no map or nothing to track."""
        self._begin(source, log, True)

    def _begin(self, source: str, log: Any, uploaded: bool) -> None:
        from hecmap.tracking import iter_track

        st, s = self.state, self.session
        if not s.fitted or s.nodes is None:
            raise ValueError("no map yet: train one (Play or Step) before tracking a log")
        if log is None:
            raise ValueError("no log to track: load or upload one")
        _check_trackable(source, log)
        t = self.training
        if t.state.playing:
            t.set_playing(False)  # the map holds still while the run is matched against it
        if st.learn and t.state.fit_iter is not None:
            t.run_to_end()  # learning updates a finished model (as an upload does)
        # Learning: the tracker learns on its own copy of the model (its ``map``), shown as it
        # changes; the model it started from is left as it was.
        tracker = iter_track(s.model if st.learn else self._map(), log, update=st.learn)
        self._stop_run()
        self._clear_scene()
        st.source, st.log, st.uploaded = source, log, uploaded
        st.tracker, st.n_windows = tracker, int(tracker.n_windows)
        st.learning = st.learn
        st.playing, st.finished = True, False
        st.clock_wall, st.clock_log = time.perf_counter(), _first_time(log)
        self._refresh()

    def set_playing(self, playing: bool) -> None:
        """Play or pause the run (Play with no run, or after the last window, starts one)."""
        st = self.state
        if playing and (st.tracker is None or st.finished):
            self.start()
            return
        if playing and not st.playing:
            st.clock_wall, st.clock_log = time.perf_counter(), self._shown_time()
        was = st.playing
        st.playing = bool(playing)
        if was and not st.playing and st.map_updates:
            self._announce_map(playing=False)
        self._refresh()

    def toggle(self) -> None:
        """The ``T`` key: pause a playing run, else resume it (or start one)."""
        self.set_playing(not self.state.playing)

    def set_speed(self, factor: float) -> None:
        """Seconds of log per second of wall time (``inf``: as fast as windows are matched)."""
        st = self.state
        if st.playing:  # restart the clock where it stands, at the new rate
            st.clock_log = self._clock_now()
            st.clock_wall = time.perf_counter()
        st.speed = float(factor)
        self._refresh()

    def set_learn(self, on: bool) -> None:
        self.state.learn = bool(on)
        self._refresh()

    # -- playback ------------------------------------------------------------------------------
    def tick(self) -> float | None:
        """One window per worker turn: match the next one ahead, show it when the clock says."""
        st = self.state
        if not st.playing:
            return None
        if st.pending is None and self._advance() is None:
            return None  # the run ended
        now = time.perf_counter()
        if not np.isfinite(st.speed):
            self._show(st.pending, draw_now=now - st.last_draw_at >= 1.0 / MAX_REDRAW_HZ)
            return 0.0
        at = float(st.pending.time)
        if not np.isfinite(at):  # a window without a time (no readings): show it at once
            self._show(st.pending, draw_now=True)
            return 0.0
        due = st.clock_wall + (at - st.clock_log) / st.speed
        if now < due:
            return due - now
        if now - due > MAX_LAG_SECONDS:  # matching is slower than the clock: go on from here
            st.clock_wall, st.clock_log = now, at
        self._show(st.pending, draw_now=True)
        return 0.0

    def _advance(self) -> Any:
        """Match the next window (kept as ``pending``); at the end, finish the run (None)."""
        st = self.state
        try:
            st.pending = next(st.tracker)
        except StopIteration:
            self._finish()
            return None
        except Exception:  # reported once (a notification), not on every turn after
            st.playing = False
            self._refresh()
            raise
        return st.pending

    def _show(self, window: Any, draw_now: bool) -> None:
        """Take ``window`` into the run (trails, novelty, changes, the map) and draw if due."""
        st = self.state
        st.pending, st.last = None, window
        st.shown += 1
        st.matched += bool(window.matched)
        st.poses.append(np.asarray(window.pose, dtype=np.float64))
        st.odometry.append(np.asarray(window.odometry, dtype=np.float64))
        if not window.matched:
            st.unmatched.append(np.asarray(window.pose, dtype=np.float64)[:2])
        points = np.asarray(window.points, dtype=np.float64).reshape(-1, 2)
        st.novelty.append(points[np.asarray(window.novelty, dtype=bool)])
        st.changes = tuple(st.tracker.changes)
        if st.learning:
            self._follow_map(playing=True)
        if draw_now:
            self._draw()
            self._refresh()

    def _finish(self) -> None:
        st = self.state
        st.playing, st.finished, st.pending = False, True, None
        if st.learning:
            self._follow_map(playing=False)
        self._draw()
        self._refresh()
        self.session.canvas.notify(
            "Tracking done",
            f"{safe_display_name(st.source)}: {self._summary()}",
            None,
            False,
        )

    def _follow_map(self, playing: bool) -> None:
        """While learning: when the tracker updated its map, make that the session's map (drawn
        by *Training*); at the end (``playing`` False) the followers hear it has settled."""
        st = self.state
        updates = int(st.tracker.updates)
        if updates == st.map_updates:
            if not playing and updates:
                self._announce_map(playing=False)
            return
        st.map_updates = updates
        self._emitting = True
        try:
            self.training.show_model(st.tracker.map, playing=playing)
        finally:
            self._emitting = False

    def _announce_map(self, playing: bool) -> None:
        """Tell the followers the learned map (e.g. *Planning* replans on a settled map)."""
        self._emitting = True
        try:
            self.session.map_changed.emit(MapChange("epoch" if playing else "settled", playing))
        finally:
            self._emitting = False

    # -- drawing -------------------------------------------------------------------------------
    def _draw(self) -> None:
        """The run so far on the scene; the layers that rarely change (the crosses, the changes'
        boxes) are only sent when they did."""
        st, c = self.state, self.session.canvas
        st.last_draw_at = time.perf_counter()
        w = st.last
        if w is None:
            return
        for name, poses, lines in (
            ("track_trail", st.poses, style.TRACK_TRAIL),
            ("odometry_trail", st.odometry, style.ODOMETRY_TRAIL),
        ):
            c.segments(name, draw.polyline_segments(np.asarray(poses)[:, :2], lines.z), lines)
        for name, pose, lines in (
            ("track_pose", w.pose, style.TRACKED),
            ("odometry_pose", w.odometry, style.ODOMETRY),
        ):
            c.segments(name, draw.robot_segments(pose, style.ROBOT_RADIUS, lines.z), lines)
        points = np.asarray(w.points, dtype=np.float64).reshape(-1, 2)
        explained = points[~np.asarray(w.novelty, dtype=bool)]
        novelty = np.concatenate(list(st.novelty), axis=0) if st.novelty else np.zeros((0, 2))
        for name, xy, dots in (
            ("track_scan", explained, style.TRACK_SCAN),
            ("novelty", novelty, style.NOVELTY),
        ):
            c.points(name, draw.padded(draw.lift(xy, dots.z), hidden_z=style.HIDDEN_Z), dots)
        if self._sent.get("unmatched") != len(st.unmatched):
            self._sent["unmatched"] = len(st.unmatched)
            crosses = np.asarray(st.unmatched).reshape(-1, 2)
            seg = draw.cross_segments(crosses, style.UNMATCHED_SIZE, style.UNMATCHED.z)
            c.segments("unmatched", seg, style.UNMATCHED)
        key = tuple((ch.kind, *map(float, ch.center), *map(float, ch.size)) for ch in st.changes)
        if self._sent.get("changes") != key:
            self._sent["changes"] = key
            for kind, paint in (("added", style.CHANGE_ADDED), ("removed", style.CHANGE_REMOVED)):
                mine = [ch for ch in st.changes if ch.kind == kind]
                centres = np.asarray([ch.center for ch in mine], dtype=np.float64).reshape(-1, 2)
                sizes = np.asarray([ch.size for ch in mine], dtype=np.float64).reshape(-1, 2)
                seg = draw.box_segments(centres, sizes + 2 * style.CHANGE_MARGIN, paint.z)
                c.segments(f"changes_{kind}", seg, paint)

    def _clear_scene(self) -> None:
        st, c = self.state, self.session.canvas
        st.shown = st.matched = st.map_updates = 0
        st.last, st.pending, st.changes = None, None, ()
        st.poses, st.odometry, st.unmatched = [], [], []
        st.novelty.clear()
        self._sent.clear()
        for name, lines in _LINE_LAYERS:
            c.segments(name, draw.EMPTY_SEGMENTS, lines)
        for name, dots in _DOT_LAYERS:
            c.points(name, draw.padded(np.zeros((0, 3)), hidden_z=style.HIDDEN_Z), dots)

    # -- the panel's text ----------------------------------------------------------------------
    def _summary(self) -> str:
        st = self.state
        n = len(st.changes)
        share = st.matched / st.shown if st.shown else 0.0
        line = draw.format_track_status(st.shown, st.n_windows, share, n)
        if st.learning:
            line += f" · map learned {st.map_updates}×" if st.map_updates else " · map unchanged"
        return line

    def _refresh(self) -> None:
        """The button's state, the source and status lines (all tabs see the same panel)."""
        st, s = self.state, self.session
        ready = s.fitted and s.nodes is not None and st.log is not None
        self.track_button.disabled = not ready
        if st.log is None:
            show_text(self.source_text, "")
        else:
            where = "uploaded to track" if st.uploaded else "the loaded log"
            show_text(self.source_text, f"Log to track: **{safe_display_name(st.source)}** "
                      f"({where})")  # fmt: skip
        if st.tracker is None:
            show_text(self.status, IDLE_TEXT if not ready else "Press *Track the log*.")
            return
        line = self._summary()
        if st.last is not None:
            line += f" · t {self._shown_time() - _first_time(st.log):.1f} s"
        line += " · done" if st.finished else " · playing" if st.playing else " · paused"
        if st.last is not None and not st.last.matched:
            line += f"\n\nWindow {st.last.index} not matched: {st.last.reason}"
        show_text(self.status, line)

    # -- following the session -----------------------------------------------------------------
    def _on_data(self, data: LoadedData) -> None:
        """A new log on the map: it is the one to track (an upload to track is dropped); the
        same log with points added to the map (an "add to map" upload): nothing changes."""
        st = self.state
        if data.log is not self._data_log:
            self._data_log = data.log
            self._stop_run()
            st.source, st.log, st.uploaded = data.source, data.log, False
            self._clear_scene()
        self._refresh()

    def _on_map(self, change: MapChange) -> None:
        if self._emitting:
            return
        if change.kind == "cleared":
            self._stop_run()
            self._clear_scene()
        elif change.kind == "epoch" and self.state.playing:
            self.set_playing(False)  # training moved the map on under the run
        self._refresh()

    def _stop_run(self) -> None:
        st = self.state
        if st.playing and st.map_updates:
            self._announce_map(playing=False)
        st.tracker, st.playing, st.finished, st.pending, st.n_windows = None, False, False, None, 0

    def _map(self) -> Any:
        """What the run matches against without learning: the model itself (coarse-to-fine over
        its levels of detail) while it holds the drawn map, else the drawn nodes."""
        s = self.session
        if s.fitted and s.nodes is not None and np.array_equal(s.model.means_, s.nodes.means):
            return s.model
        return s.nodes

    def _clock_now(self) -> float:
        """Where the playback clock stands (log seconds)."""
        st = self.state
        if not np.isfinite(st.speed):
            return self._shown_time()
        return st.clock_log + (time.perf_counter() - st.clock_wall) * st.speed

    def _shown_time(self) -> float:
        """The log time of the last window shown (the log's start before the first)."""
        st = self.state
        t = float(st.last.time) if st.last is not None else math.nan
        return t if math.isfinite(t) else _first_time(st.log)


_LINE_LAYERS = (
    ("track_trail", style.TRACK_TRAIL),
    ("odometry_trail", style.ODOMETRY_TRAIL),
    ("track_pose", style.TRACKED),
    ("odometry_pose", style.ODOMETRY),
    ("unmatched", style.UNMATCHED),
    ("changes_added", style.CHANGE_ADDED),
    ("changes_removed", style.CHANGE_REMOVED),
)
_DOT_LAYERS = (("track_scan", style.TRACK_SCAN), ("novelty", style.NOVELTY))


def _first_time(log: Any) -> float:
    return float(log.time[0]) if log is not None and len(log) else 0.0


def _check_trackable(source: str, log: Any) -> None:
    """Raise ``ValueError`` naming ``source`` when ``log`` cannot be tracked."""
    name = safe_display_name(source)
    if log is None or len(log) == 0:
        raise ValueError(f"{name}: no readings to track")
    if getattr(log, "kind", "") == "points":
        raise ValueError(f"{name}: a point file has no robot poses to track")
    if log.points().shape[0] == 0:
        raise ValueError(f"{name}: no valid readings to track")
