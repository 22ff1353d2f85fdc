"""What the inspector does, one command at a time: the worker's side of the app.

A :class:`Session` owns the :class:`~app.state.AppState` and the model. Every public method is a
command the worker runs (never a GUI thread): it calls the ``hecmap`` library, turns the results
into arrays with :mod:`app.draw`, and hands them to a :class:`Canvas` (the viser scene and panel
in :mod:`app.server`; a recorder in the unit tests). The app arranges; the library computes.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from app import draw
from app.state import AppState, MapSnapshot, TrainParams, angle_error_deg
from app.upload import ParsedUpload, parse_upload, safe_display_name

FloatArray = npt.NDArray[np.float64]

__all__ = ["Canvas", "ParsedUpload", "Session", "parse_upload", "safe_display_name"]

#: How long (s) nodes born by mitosis / pruned are marked after an epoch.
MARK_SECONDS = 0.8
#: Ghost-robot animation: frames per second and the longest an animation may take (s).
ANIMATION_FPS = 30.0
ANIMATION_MAX_SECONDS = 1.5
#: Shown when Play or Step is pressed after the last epoch; cleared by Reset.
FINISHED_HINT = "Training finished: press Reset to train again."

#: Robot glyph radius (m) for the marker, the ghost and the start/goal dots.
ROBOT_RADIUS = 0.2
#: Fill of the path polygons (C-space obstacles at the slider's confidence).
POLYGON_COLOR = (235, 110, 70)
#: The explored space's outline: where planning stays.
EXPLORED_COLOR = (60, 170, 90)
POLYGON_OPACITY = 0.3
#: While playing, the page is redrawn at most this many times per second.
MAX_REDRAW_HZ = 30.0
#: After an epoch the path is replanned at most this often (s): debounced, as epochs come fast.
REPLAN_DEBOUNCE_SECONDS = 0.15
#: While playing, the path polygons are regenerated at most this often (s).
POLYGON_REFRESH_SECONDS = 0.25


class Canvas(Protocol):
    """Where the session draws. Names are scene nodes; ``text`` keys are panel read-outs."""

    def segments(
        self, name: str, seg: npt.NDArray[np.float32], color: tuple[int, int, int], width: float
    ) -> None: ...
    def points(self, name: str, xyz: npt.NDArray[np.float32], colors: Any, size: float) -> None: ...
    def mesh(
        self,
        name: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        color: tuple[int, int, int],
        opacity: float,
    ) -> None: ...
    def show(self, name: str, visible: bool) -> None: ...
    def text(self, key: str, value: str) -> None: ...
    def training(
        self, progress: float, epochs: list[int], errors: list[float], nodes: list[int]
    ) -> None: ...
    def marker(self, pose: FloatArray) -> None: ...
    def frame(self, bounds: tuple[float, float, float, float]) -> None: ...
    def notify(self, title: str, body: str, client_id: int | None, error: bool) -> None: ...
    def download(self, client_id: int | None, filename: str, content: bytes) -> None: ...


# --- the session ------------------------------------------------------------------------------


def _snapshot_of(model: Any) -> MapSnapshot:
    return MapSnapshot(
        np.asarray(model.means_, dtype=np.float64),
        np.asarray(model.covariances_, dtype=np.float64),
        np.asarray(model.counts_, dtype=np.int64),
        getattr(model, "explored_", None),
    )


class Session:
    """The inspector's commands. Run them only on the worker thread."""

    def __init__(self, canvas: Canvas) -> None:
        from hecmap.model import HECKohonen

        self.canvas = canvas
        self.state = AppState()
        defaults = HECKohonen().get_params()
        self.state.params = TrainParams(
            int(defaults["n_nodes"]), int(defaults["epochs"]), float(defaults["alpha"]), 0
        )
        self.epoch_seconds: list[float] = []  # wall time of each epoch + redraw (for the bench)
        self._last_polygons_at = 0.0
        self._last_draw_at = 0.0
        self._pending_born: list[FloatArray] = []
        self._pending_pruned: list[FloatArray] = []
        self._drops = 0
        self._replan_due = 0.0
        self._polygons_key: tuple[int, float, float] | None = None

    # -- loading -------------------------------------------------------------------------------
    def load(self, source: str = "room", map_path: str | None = None, emulate: bool = True) -> None:
        """Load a log (bundled name or path) and, optionally, a saved map to start from."""
        from hecmap.logs import bundled, emulate_sonar, load_log

        log = load_log(source)
        self._emulated = log.kind == "laser" and emulate
        if self._emulated:
            log = emulate_sonar(log)
        floor = None
        if source in bundled():
            from hecmap.simulate import load_plan

            floor = load_plan(source)
        from hecmap.explored import swept_area

        st = self.state
        st.source, st.log, st.floor = source, log, floor
        st.explored = swept_area(log)
        st.points = log.points()
        st.uploads_added, st.uploaded_points = 0, 0
        if st.points.shape[0] == 0:
            raise ValueError(f"{source}: no valid readings to learn from")
        first = np.unique(log.scan, return_index=True)[1]
        st.scan_poses = log.pose[first]
        st.robot_path = st.scan_poses[:, :2]
        lo = st.points.min(axis=0)
        hi = st.points.max(axis=0)
        if floor is not None:
            fb = np.asarray(floor.bounds, dtype=np.float64)
            lo, hi = np.minimum(lo, fb[:2]), np.maximum(hi, fb[2:])
        st.bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        self.canvas.frame(st.bounds)
        self._draw_data()
        if map_path is not None:
            from hecmap.mapfile import load_map

            model = load_map(map_path)
            if model.explored_ is not None:
                st.explored = model.explored_
            else:  # a version-1 map: the log it is shown with explored the space
                model.explored_ = st.explored
            self._draw_explored()
            st.model, st.fit_iter, st.finished = model, None, True
            st.snapshot = _snapshot_of(model)
            st.epoch = int(getattr(model, "n_epochs_", 0))
            st.params.epochs = max(st.epoch, 1)
            st.rho = float(getattr(model, "rho_", 0.0))
            self._draw_map(born=None, pruned=None)
            self._refresh_polygons()
            self._status()
        else:
            self.reset(st.params)

    def _draw_data(self) -> None:
        st = self.state
        self.canvas.points("points", draw.lift(st.points, 0.0), (40, 40, 40), 0.035)
        self.canvas.segments(
            "robot_path", draw.polyline_segments(st.robot_path, 0.002), (60, 140, 230), 0.015
        )
        if st.floor is not None:
            seg = draw.wall_segments(st.floor.segments(), 0.001)
            self.canvas.segments("walls", seg, (150, 150, 150), 0.03)
        else:
            self.canvas.segments("walls", draw.EMPTY_SEGMENTS, (150, 150, 150), 0.03)
            self.canvas.show("walls", False)
        self._draw_explored()
        self.canvas.text("source", self._describe_source())

    def _draw_explored(self) -> None:
        """The explored space's outline (green), where planning stays."""
        seg = draw.region_segments(self.state.explored, 0.0015)
        self.canvas.segments("explored", seg, EXPLORED_COLOR, 0.02)

    def _describe_source(self) -> str:
        st = self.state
        kind = getattr(st.log, "kind", "log")
        if getattr(self, "_emulated", False):
            kind = "sonar emulated from laser"
        plan = "floor plan" if st.floor is not None else "no floor plan"
        n = st.uploads_added
        added = f" ({st.uploaded_points} from {n} upload{'s' if n > 1 else ''})" if n else ""
        return (
            f"**{safe_display_name(st.source)}** · {kind} · {st.points.shape[0]} points{added} · "
            f"{st.scan_poses.shape[0]} scans · {plan}"
        )

    # -- training ------------------------------------------------------------------------------
    def reset(self, params: TrainParams | None = None) -> None:
        """A new untrained model with ``params`` (validated); nothing drawn until Step/Play."""
        from hecmap.model import HECKohonen

        st = self.state
        p = (params or st.params).check()
        model = HECKohonen(n_nodes=p.n_nodes, epochs=p.epochs, alpha=p.alpha, random_state=p.seed)
        st.params, st.model = p, model
        st.fit_iter = model.iter_fit(st.points)
        st.snapshot, st.epoch, st.rho, st.finished, st.playing = None, 0, 1.0, False, False
        st.history_epoch, st.history_error, st.history_nodes = [], [], []
        st.polygons, st.plan = [], None
        self._pending_born, self._pending_pruned = [], []
        self._map_text()
        for name in ("ellipses", "born", "pruned", "path"):
            self.canvas.segments(name, draw.EMPTY_SEGMENTS, (0, 0, 0), 0.01)
        self.canvas.mesh(
            "polygons",
            np.zeros((0, 3), np.float32),
            np.zeros((0, 3), np.uint32),
            POLYGON_COLOR,
            POLYGON_OPACITY,
        )
        self.canvas.points("points", draw.lift(st.points), (40, 40, 40), 0.035)
        self.canvas.text("plan", self._plan_text())
        self.canvas.text("training_hint", "")
        self._status()

    def step(self) -> bool:
        """One epoch plus its redraw. Returns False when training had already finished."""
        st = self.state
        if st.fit_iter is None:
            st.playing = False
            self.canvas.text("training_hint", FINISHED_HINT)
            self._status()
            return False
        t0 = time.perf_counter()
        prev = st.snapshot
        try:
            stats = next(st.fit_iter)
        except StopIteration:
            st.fit_iter, st.finished, st.playing = None, True, False
            self._after_training()
            return False
        st.epoch = len(st.history_epoch) + 1  # epochs run so far, whatever stats.epoch counts from
        st.rho = float(stats.rho)
        st.model.explored_ = st.explored  # the training log's explored space (as `train`)
        st.snapshot = MapSnapshot(
            np.asarray(stats.means, dtype=np.float64),
            np.asarray(stats.covariances, dtype=np.float64),
            np.asarray(stats.counts, dtype=np.int64),
            st.explored,
        )
        st.history_epoch.append(st.epoch)
        st.history_error.append(float(stats.total_error))
        st.history_nodes.append(st.snapshot.n_nodes)
        born = np.asarray(stats.born, dtype=np.int64).reshape(-1)
        born = born[(born >= 0) & (born < st.snapshot.n_nodes)]
        self._pending_born.append(st.snapshot.means_[born])
        self._pending_pruned.append(self._pruned_points(prev, st.snapshot, stats.pruned))
        now = time.perf_counter()
        last = st.epoch >= st.params.epochs
        # While playing, the page is redrawn at most MAX_REDRAW_HZ times a second: a browser
        # cannot show more, and a flood of updates only makes it fall behind.
        draw_now = not st.playing or last or now - self._last_draw_at >= 1.0 / MAX_REDRAW_HZ
        if draw_now:
            self._last_draw_at = now
            born_pts = np.concatenate(self._pending_born, axis=0)
            pruned_pts = np.concatenate(self._pending_pruned, axis=0)
            self._pending_born, self._pending_pruned = [], []
            self._draw_map(born=born_pts, pruned=pruned_pts)
            if not st.playing or now - self._last_polygons_at >= POLYGON_REFRESH_SECONDS:
                self._refresh_polygons(replan_now=False)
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
        self.epoch_seconds.append(time.perf_counter() - t0)
        return True

    def _after_training(self) -> None:
        st = self.state
        if getattr(st.model, "means_", None) is not None:
            st.snapshot = _snapshot_of(st.model)
            self._draw_map(born=None, pruned=None)
        self._refresh_polygons()
        self._status()

    @staticmethod
    def _pruned_points(prev: MapSnapshot | None, now: MapSnapshot, pruned: Any) -> FloatArray:
        """Where the nodes pruned this epoch were: the ``pruned`` previous nodes farthest from
        every current node (the model reports how many it pruned, not which)."""
        k = int(np.sum(pruned)) if pruned is not None else 0
        if prev is None or k <= 0 or prev.n_nodes == 0 or now.n_nodes == 0:
            return np.zeros((0, 2))
        d = np.min(
            np.linalg.norm(prev.means_[:, None, :] - now.means_[None, :, :], axis=-1), axis=1
        )
        return prev.means_[np.argsort(d)[::-1][: min(k, prev.n_nodes)]]

    def _draw_map(self, born: FloatArray | None, pruned: FloatArray | None) -> None:
        """All nodes as their confidence ellipses (one node), plus born/pruned marks."""
        from hecmap.contours import ellipse_rings

        st = self.state
        snap = st.snapshot
        if snap is None:
            return
        rings = ellipse_rings(snap.means_, snap.covariances_, st.confidence, 32)
        self.canvas.segments("ellipses", draw.ring_segments(rings, 0.003), (200, 60, 40), 0.02)
        self._map_text()
        marked = False
        if born is not None and born.shape[0]:
            seg = draw.circle_segments(born, 0.25, 20, 0.004)
            self.canvas.segments("born", seg, (20, 170, 60), 0.035)
            marked = True
        else:
            self.canvas.segments("born", draw.EMPTY_SEGMENTS, (20, 170, 60), 0.035)
        if pruned is not None and pruned.shape[0]:
            self.canvas.segments(
                "pruned", draw.cross_segments(pruned, 0.2, 0.004), (90, 90, 90), 0.035
            )
            marked = True
        else:
            self.canvas.segments("pruned", draw.EMPTY_SEGMENTS, (90, 90, 90), 0.035)
        if marked:
            st.marks_until = time.perf_counter() + MARK_SECONDS
        if st.color_by_node:
            self._color_points()

    def _color_points(self) -> None:
        st = self.state
        labels = None
        if st.snapshot is not None and st.color_by_node:
            labels = self._labels()
        if labels is None:
            self.canvas.points("points", draw.lift(st.points), (40, 40, 40), 0.035)
        else:
            colors = draw.point_colors(labels, st.snapshot.n_nodes if st.snapshot else 1)
            self.canvas.points("points", draw.lift(st.points), colors, 0.035)

    def _labels(self) -> npt.NDArray[np.int64] | None:
        """Node of each point, from the model (valid after every epoch of ``iter_fit``)."""
        st = self.state
        if st.model is None or getattr(st.model, "means_", None) is None:
            return None
        return np.asarray(st.model.predict(st.points), dtype=np.int64)

    def set_playing(self, playing: bool) -> None:
        st = self.state
        if playing and st.fit_iter is None:
            st.playing = False
            self.canvas.text("training_hint", FINISHED_HINT)
        else:
            st.playing = playing
            st.next_epoch_at = time.perf_counter()
        if not playing:
            self._refresh_polygons()
        self._status()

    def set_speed(self, epochs_per_second: float) -> None:
        self.state.epochs_per_second = float(min(max(epochs_per_second, 0.5), 1000.0))

    def run_to_end(self) -> int:
        """Run the remaining epochs (no pacing); returns how many ran."""
        n = 0
        while self.state.fit_iter is not None:
            if self.step():
                n += 1
        return n

    def tick(self) -> float | None:
        """The worker's idle hook: play epochs at the set pace, clear marks, animate the ghost."""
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
                for name in ("born", "pruned"):
                    self.canvas.segments(name, draw.EMPTY_SEGMENTS, (0, 0, 0), 0.03)
            else:
                waits.append(st.marks_until - now)
        if self._replan_due:
            if now >= self._replan_due:
                self._replan_due = 0.0
                self.replan()
            else:
                waits.append(self._replan_due - now)
        if st.animation:
            if now >= st.next_frame_at:
                pose = st.animation.pop(0)
                self.canvas.segments(
                    "ghost", draw.robot_segments(pose, ROBOT_RADIUS, 0.006), (230, 120, 0), 0.03
                )
                st.next_frame_at = now + 1.0 / ANIMATION_FPS
            if st.animation:
                waits.append(max(0.0, st.next_frame_at - now))
        return min(waits) if waits else None

    def _status(self) -> None:
        st = self.state
        line = draw.format_status(st.epoch, st.params.epochs, st.rho, st.n_nodes)
        if st.finished:
            line += " · done"
        elif st.playing:
            line += " · playing"
        self.canvas.text("status", line)
        self.canvas.training(
            st.epoch / max(st.params.epochs, 1) * 100.0,
            st.history_epoch,
            st.history_error,
            st.history_nodes,
        )

    # -- confidence, polygons and planning -----------------------------------------------------
    def set_confidence(self, p: float) -> None:
        """New confidence: redraw the ellipses, regenerate the polygons and replan at once."""
        if not 0.5 <= p <= 0.99:
            raise ValueError(f"confidence must be in [0.50, 0.99], got {p}")
        self.state.confidence = float(p)
        self._draw_map(born=None, pruned=None)
        self._refresh_polygons()

    def _refresh_polygons(self, replan_now: bool = True) -> None:
        """Regenerate the path polygons; replan now, or (after an epoch) debounced in ``tick``."""
        from hecmap.contours import path_polygons

        st = self.state
        self._last_polygons_at = time.perf_counter()
        if st.snapshot is None:
            return
        st.polygons = list(
            path_polygons(st.snapshot, p=st.confidence, robot_radius=st.robot_radius)
        )
        self._polygons_key = (id(st.snapshot), st.confidence, st.robot_radius)
        v, f = draw.polygon_mesh(st.polygons, 0.0005)
        self.canvas.mesh("polygons", v, f, POLYGON_COLOR, POLYGON_OPACITY)
        self._map_text()
        if replan_now:
            self._replan_due = 0.0
            self.replan()
        elif st.start is not None and st.goal is not None and not self._replan_due:
            # Epochs come fast; plan at most once per REPLAN_DEBOUNCE_SECONDS meanwhile.
            self._replan_due = time.perf_counter() + REPLAN_DEBOUNCE_SECONDS

    def _map_text(self) -> None:
        st = self.state
        if st.snapshot is None:
            self.canvas.text("map", "")
            return
        self.canvas.text(
            "map",
            f"{st.snapshot.n_nodes} ellipses · {len(st.polygons)} path polygons "
            f"at p {st.confidence:.2f}",
        )

    def replan(self, client_id: int | None = None, announce: bool = False) -> None:
        """Plan start -> goal at the current confidence (relaxing it if the planner must)."""
        from hecmap.explored import UnexploredWarning
        from hecmap.planning import plan

        st = self.state
        if st.start is None or st.goal is None or st.snapshot is None:
            st.plan = None
            self.canvas.segments("path", draw.EMPTY_SEGMENTS, (20, 90, 220), 0.05)
            self.canvas.text("plan", self._plan_text())
            self.canvas.text("relaxed", "")
            return
        fresh = self._polygons_key == (id(st.snapshot), st.confidence, st.robot_radius)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnexploredWarning)  # the plan text says so
            result = plan(
                st.snapshot,
                st.start,
                st.goal,
                p=st.confidence,
                robot_radius=st.robot_radius,
                bounds=self._plan_bounds(),
                polygons=st.polygons if fresh else None,
            )
        st.plan = result
        if result.found:
            seg = draw.polyline_segments(result.path, 0.008)
        else:
            seg = draw.EMPTY_SEGMENTS
        self.canvas.segments("path", seg, (20, 90, 220), 0.06)
        self.canvas.text("plan", self._plan_text())
        relaxed = bool(getattr(result, "relaxed", False)) and result.found
        self.canvas.text(
            "relaxed", f"relaxed to p = {float(result.confidence):.2f}" if relaxed else ""
        )
        if not result.found and announce:
            self.canvas.notify("No path", str(result.reason or "no path found"), client_id, True)

    def _plan_bounds(self) -> tuple[float, float, float, float]:
        xmin, ymin, xmax, ymax = self.state.bounds
        return (xmin - 1.0, ymin - 1.0, xmax + 1.0, ymax + 1.0)

    def _plan_text(self) -> str:
        st = self.state
        if st.pick == "start":
            return "Click the **start** on the map."
        if st.pick == "goal":
            return "Click the **goal** on the map."
        if st.plan is None:
            if st.start is not None and st.goal is not None:
                return "Start and goal set; train a map to plan."
            return "No path yet: press *Pick start & goal*."
        r = st.plan
        unexplored = "" if r.explored else " · no explored space: unknown counts as free"
        if not r.found:
            return f"No path: {r.reason}{unexplored}"
        used = float(r.confidence)
        asked = f" (relaxed from {float(r.requested):.2f})" if r.relaxed else ""
        return (
            f"Path {float(r.length):.2f} m · p {used:.2f}{asked} · {r.path.shape[0]} waypoints"
            f"{unexplored}"
        )

    def pick(self, mode: str | None) -> None:
        """Arm the next scene click: ``"start"`` (then goal), ``"robot"`` (drop robot) or None."""
        if mode not in (None, "start", "goal", "robot"):
            raise ValueError(f"unknown pick mode {mode!r}")
        self.state.pick = mode
        self.canvas.text("plan", self._plan_text())
        hint = {
            "start": "Click the start on the map",
            "goal": "Click the goal on the map",
            "robot": "Click where to drop the robot",
            None: "",
        }[mode]
        self.canvas.text("pick", hint)
        if mode == "robot":
            self.canvas.text("localize", "Click where to drop the robot on the map.")

    def click(self, xy: npt.ArrayLike, client_id: int | None = None) -> None:
        """A click on the floor at ``xy`` while a pick mode is armed."""
        st = self.state
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        if st.pick == "start":
            st.start, st.goal = p, None
            self.canvas.points("start", draw.lift(p[None], 0.01), (20, 170, 60), 0.18)
            self.canvas.points("goal", draw.lift(p[None], -1e3), (220, 40, 40), 0.18)
            self.pick("goal")
            self.replan()
        elif st.pick == "goal":
            st.goal = p
            self.canvas.points("goal", draw.lift(p[None], 0.01), (220, 40, 40), 0.18)
            self.pick(None)
            self.replan(client_id, announce=True)
        elif st.pick == "robot":
            self.pick(None)
            theta = 0.0 if st.marker is None else float(st.marker[2])
            self.drop_robot([p[0], p[1], theta], client_id)

    # -- localization --------------------------------------------------------------------------
    def drop_robot(self, pose: npt.ArrayLike, client_id: int | None = None) -> None:
        """The robot is at ``pose``: take a scan there and localize it from an offset guess."""
        st = self.state
        truth = np.asarray(pose, dtype=np.float64).reshape(3)
        st.marker = truth
        self.canvas.marker(truth)
        if st.snapshot is None:
            raise ValueError("no map yet: press Step or Play to train one first")
        scan = self._scan_at(truth)
        truth = np.asarray(scan.pose, dtype=np.float64)
        self._localize_scan(scan, truth, client_id)

    def _scan_at(self, pose: FloatArray) -> Any:
        st = self.state
        if st.floor is not None:
            from hecmap.simulate import simulate_scan

            if not st.floor.free.buffer(1e-9).contains(_point(pose)):
                raise ValueError(
                    f"({pose[0]:.2f}, {pose[1]:.2f}) is inside a wall or outside the floor plan: "
                    "drop the robot in free space"
                )
            self._drops += 1
            return simulate_scan(st.floor, pose, seed=st.localize_seed + self._drops)
        from hecmap.logs import scan_from_log

        d = np.hypot(*(st.scan_poses[:, :2] - pose[:2]).T)
        i = int(np.argmin(d))
        count = 1 if getattr(st.log, "kind", "") == "laser" else 8
        count = max(1, min(count, st.scan_poses.shape[0] - i))
        return scan_from_log(st.log, i, count)

    def _guess(self, truth: FloatArray) -> FloatArray:
        st = self.state
        rng = np.random.default_rng(st.localize_seed + self._drops)
        phi = rng.uniform(0.0, 2.0 * math.pi)
        sign = 1.0 if rng.random() < 0.5 else -1.0
        return truth + np.array(
            [
                st.offset_xy * math.cos(phi),
                st.offset_xy * math.sin(phi),
                sign * math.radians(st.offset_deg),
            ]
        )

    def _localize_scan(self, scan: Any, truth: FloatArray | None, client_id: int | None) -> None:
        from hecmap.localize import global_localize, localize

        st = self.state
        known = truth is not None and bool(np.isfinite(truth).all())
        if st.global_search or not known:
            g = global_localize(st.snapshot, scan)
            result, how = g.result, "global search"
        else:
            guess = self._guess(truth)  # type: ignore[arg-type]
            result = localize(st.snapshot, scan, guess)
            how = f"from a guess {st.offset_xy:.2f} m / {st.offset_deg:.1f}° off"
        st.estimate, st.truth = result, truth if known else None
        pose = np.asarray(result.pose, dtype=np.float64)
        path = np.asarray(result.path, dtype=np.float64).reshape(-1, 3)
        frames = max(1, int(ANIMATION_MAX_SECONDS * ANIMATION_FPS))
        if path.shape[0] > frames:
            path = path[np.linspace(0, path.shape[0] - 1, frames).round().astype(int)]
        st.animation = [*list(path), pose]
        st.next_frame_at = time.perf_counter()
        world = dataclasses.replace(scan, pose=pose).world_points()
        self.canvas.points("scan", draw.lift(world, 0.007), (230, 120, 0), 0.06)
        if known:
            err_cm = 100.0 * float(np.hypot(*(pose[:2] - truth[:2])))  # type: ignore[index]
            err_deg = angle_error_deg(float(pose[2]), float(truth[2]))  # type: ignore[index]
            text = (
                f"Error {err_cm:.1f} cm · {err_deg:.2f}° · {result.seconds * 1000:.0f} ms · "
                f"{result.moves} moves ({how})"
            )
        else:
            text = (
                f"Estimate ({pose[0]:.2f}, {pose[1]:.2f}, {math.degrees(pose[2]):.1f}°) · "
                f"{result.seconds * 1000:.0f} ms ({how}; true pose unknown)"
            )
        self.canvas.text("localize", text)

    # -- uploads and downloads -----------------------------------------------------------------
    def apply_upload(self, parsed: ParsedUpload, client_id: int | None = None) -> None:
        """Use a parsed upload: add its points to the map, or localize it as a scan."""
        st = self.state
        if parsed.action == "localize this scan":
            if st.snapshot is None:
                raise ValueError("no map yet: train one before localizing a scan")
            truth = np.asarray(parsed.scan.pose, dtype=np.float64)
            self._localize_scan(parsed.scan, truth, client_id)
            self.canvas.notify("Scan localized", f"{parsed.name}", client_id, False)
            return
        new = np.asarray(parsed.points, dtype=np.float64)
        if st.fit_iter is not None:
            self.run_to_end()
        if st.model is None or getattr(st.model, "means_", None) is None:
            raise ValueError("no fitted map to add to")
        before = st.snapshot.n_nodes if st.snapshot else 0
        backup = copy.deepcopy(st.model)
        try:
            st.model.update(new, explored=parsed.explored)
        except Exception:
            st.model = backup  # the map stays as it was
            raise
        st.points = np.concatenate((st.points, new), axis=0)
        st.explored = st.model.explored_
        self._draw_explored()
        st.uploads_added += 1
        st.uploaded_points += new.shape[0]
        st.snapshot = _snapshot_of(st.model)
        self._draw_data()
        self._draw_map(born=None, pruned=None)
        self._refresh_polygons()
        self._status()
        self.canvas.notify(
            "Map updated",
            f"{parsed.name}: {new.shape[0]} points added; {before} -> {st.snapshot.n_nodes} nodes",
            client_id,
            False,
        )

    def download_map(self, client_id: int | None = None) -> bytes:
        """The current map as a map file (:func:`hecmap.mapfile.encode_map`), sent to the client."""
        from hecmap.mapfile import MAP_SUFFIX, encode_map

        st = self.state
        if st.model is None or getattr(st.model, "means_", None) is None:
            raise ValueError("no map yet: press Step or Play to train one first")
        name = safe_display_name(st.source)
        content = encode_map(
            st.model, source=name, extra={"epoch": st.epoch, "finished": st.finished}
        )
        self.canvas.download(client_id, f"{Path(name).stem}{MAP_SUFFIX}", content)
        return content

    def download_polygons(self, client_id: int | None = None) -> bytes:
        """The current path polygons as GeoJSON, sent to the client that asked."""
        from hecmap.contours import polygons_geojson

        st = self.state
        if not st.polygons:
            raise ValueError("no polygons yet: train a map first")
        path = st.plan.path if st.plan is not None and st.plan.found else None
        doc = polygons_geojson(
            st.polygons, path, {"confidence": st.confidence}, explored=st.explored
        )
        content = json.dumps(doc).encode("utf-8")
        name = (
            f"{Path(safe_display_name(st.source)).stem}-p{round(st.confidence * 100):02d}.geojson"
        )
        self.canvas.download(client_id, name, content)
        return content

    # -- view toggles --------------------------------------------------------------------------
    def set_color_by_node(self, on: bool) -> None:
        self.state.color_by_node = bool(on)
        self._color_points()

    def set_robot_radius(self, r: float) -> None:
        if not 0.0 <= r <= 2.0:
            raise ValueError(f"robot radius must be in [0, 2] m, got {r}")
        self.state.robot_radius = float(r)
        self._refresh_polygons()


def _point(pose: FloatArray) -> Any:
    import shapely

    return shapely.Point(float(pose[0]), float(pose[1]))
