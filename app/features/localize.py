"""Localize: drop the robot on the map and watch it find itself (the *Localize* folder).

*Drop robot* arms a click on the floor; there (or wherever the robot marker is dragged to) the
robot takes a scan (simulated from the floor plan of a bundled environment, or the log's scan
nearest to that spot) and is localized against the map from a guess offset by the folder's
amounts, or by a global search. On the scene: the draggable robot, the scan drawn at the
estimate and a ghost robot replaying the hill climb.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import draw, style
from app.session import Post, Session, client_of, show_text
from hecmap.log import scan_from_log, scan_readings
from hecmap.se2 import angle_diff

FloatArray = npt.NDArray[np.float64]

__all__ = ["Localize", "LocalizeState"]

#: The ghost robot's climb: frames per second, and the longest it may take (s).
ANIMATION_FPS = 30.0
ANIMATION_MAX_SECONDS = 1.5
#: Points a dropped robot's scan of a ring log should hold (the window of readings is sized to
#: it): 8 readings of the drone's 4-beam ring are 32 points, too few to fix a pose (median
#: error 35 cm in ``benchmarks/bench_localize.py``'s drop table; about 192 points: 4 cm).
SCAN_POINTS = 192


@dataclass
class LocalizeState:
    """The dropped robot, how it is localized and the last result (metres, radians)."""

    marker: FloatArray | None = None  # the dropped robot's pose
    offset_xy: float = 0.3  # the guess is this far from the truth ...
    offset_deg: float = 5.0  # ... and turned by this much (degrees, as on the panel)
    global_search: bool = False
    seed: int = 0
    drops: int = 0  # robots dropped so far (each gets its own scan noise and guess)
    estimate: Any = None  # hecmap.localize.LocalizeResult
    truth: FloatArray | None = None
    animation: list[FloatArray] = field(default_factory=list)  # ghost poses still to show
    next_frame_at: float = 0.0


class Localize:
    """The *Localize* folder and its commands (worker thread, after :meth:`build`)."""

    def __init__(self, session: Session) -> None:
        self.session = session
        self.state = LocalizeState()
        session.add_pick("robot", "Click where to drop the robot", self._dropped_at)
        session.pick_changed.connect(self._on_pick)
        session.add_ticker(self.tick)

    # -- the panel -----------------------------------------------------------------------------
    def build(self, gui: Any, post: Post) -> None:
        with gui.add_folder("Localize"):
            self.drop = gui.add_button("Drop robot", icon=viser.Icon.ROBOT)
            self.offset_xy = gui.add_number("Guess offset (m)", 0.3, min=0.0, max=5.0, step=0.05)
            self.offset_deg = gui.add_number("Guess offset (°)", 5.0, min=0.0, max=90.0, step=0.5)
            self.global_search = gui.add_checkbox("Global search", False)
            self.text = gui.add_markdown("Drop the robot on the map.")

        @self.drop.on_click
        def _(event: viser.GuiEvent) -> None:
            post(lambda: self.session.pick("robot"), "drop robot", client_of(event))

        for widget, attr in (
            (self.offset_xy, "offset_xy"),
            (self.offset_deg, "offset_deg"),
            (self.global_search, "global_search"),
        ):
            widget.on_update(self._setter(widget, attr, post))

        def released(pose: FloatArray, client_id: int | None) -> None:
            post(lambda: self.drop_robot(pose, client_id), "localize", client_id)

        self.session.canvas.add_robot(released)

    def _setter(self, widget: Any, attr: str, post: Post) -> Any:
        def on_update(event: viser.GuiEvent) -> None:
            value = widget.value
            post(lambda: setattr(self.state, attr, value), attr, client_of(event), key=attr)

        return on_update

    # -- commands ------------------------------------------------------------------------------
    def drop_robot(self, pose: npt.ArrayLike, client_id: int | None = None) -> None:
        """The robot is at ``pose``: take a scan there and localize it."""
        st, s = self.state, self.session
        truth = np.asarray(pose, dtype=np.float64).reshape(3)
        st.marker = truth
        s.canvas.show_robot(truth)
        if s.nodes is None:
            raise ValueError("no map yet: press Step or Play to train one first")
        window = self._window_at(truth)
        first = window.pose[0].astype(np.float64).copy()
        self.localize_scan(scan_from_log(window, 0, window.n_scans), first, client_id, window)

    def localize_scan(
        self,
        scan: Any,
        truth: FloatArray | None,
        client_id: int | None,
        window: Any = None,
    ) -> None:
        """Localize ``scan`` (a :class:`hecmap.log.Scan`) against the map and show the result;
        ``truth`` is its true pose when known (then the error is shown), else a global search.

        On a map of carved returns (:func:`hecmap.arcs.fitted_on_carved`) the scan's readings,
        ``window`` (a :class:`~hecmap.log.SonarLog` whose first reading is at the scan's pose),
        are carved: two climbs from a guess (:func:`hecmap.arcs.localize_window`, as ``hecmap
        localize``), the own-fan carving for a global search. Without ``window`` (an uploaded
        point file: no beams to carve) the scan is climbed as it is."""
        from hecmap.arcs import carved_scan, fitted_on_carved, localize_window
        from hecmap.localize import global_localize, localize

        st, s = self.state, self.session
        known = truth is not None and bool(np.isfinite(truth).all())
        target = self._map()
        carved = window is not None and fitted_on_carved(s.model)
        if st.global_search or not known:
            found = carved_scan(window) if carved else scan
            result, how = global_localize(target, found).result, "global search"
            how += ", carved" if carved else ""
        elif carved:
            guess = self._guess(truth)  # type: ignore[arg-type]
            result = localize_window(target, window, guess, seen=s.data.explored)
            how = f"carved, two climbs from a guess {st.offset_xy:.2f} m / {st.offset_deg:.1f}° off"
        else:
            result = localize(target, scan, self._guess(truth))  # type: ignore[arg-type]
            how = f"from a guess {st.offset_xy:.2f} m / {st.offset_deg:.1f}° off"
        if carved:  # the returns as the last climb placed them
            scan = carved_scan(window, s.data.explored, result.pose)
        st.estimate, st.truth = result, truth if known else None
        pose = np.asarray(result.pose, dtype=np.float64)
        path = np.asarray(result.path, dtype=np.float64).reshape(-1, 3)
        frames = max(1, int(ANIMATION_MAX_SECONDS * ANIMATION_FPS))
        if path.shape[0] > frames:
            path = path[np.linspace(0, path.shape[0] - 1, frames).round().astype(int)]
        st.animation = [*list(path), pose]
        st.next_frame_at = time.perf_counter()
        world = dataclasses.replace(scan, pose=pose).world_points()
        s.canvas.points("scan", draw.lift(world, style.SCAN.z), style.SCAN)
        ms = result.seconds * 1000
        if known:
            err_cm = 100.0 * float(np.hypot(*(pose[:2] - truth[:2])))  # type: ignore[index]
            err_deg = abs(math.degrees(angle_diff(pose[2], truth[2])))  # type: ignore[index]
            text = (
                f"Error {err_cm:.1f} cm · {err_deg:.2f}° · {ms:.0f} ms · "
                f"{result.moves} moves ({how})"
            )
        else:
            text = (
                f"Estimate ({pose[0]:.2f}, {pose[1]:.2f}, {math.degrees(pose[2]):.1f}°) · "
                f"{ms:.0f} ms ({how}; true pose unknown)"
            )
        show_text(self.text, text)

    def tick(self) -> float | None:
        """Show the ghost robot's next frame when it is due."""
        st = self.state
        if not st.animation:
            return None
        now = time.perf_counter()
        if now >= st.next_frame_at:
            pose = st.animation.pop(0)
            seg = draw.robot_segments(pose, style.ROBOT_RADIUS, style.GHOST.z)
            self.session.canvas.segments("ghost", seg, style.GHOST)
            st.next_frame_at = now + 1.0 / ANIMATION_FPS
        return max(0.0, st.next_frame_at - now) if st.animation else None

    # -- helpers -------------------------------------------------------------------------------
    def _map(self) -> Any:
        """What the climb runs on: the model itself (coarse-to-fine over its levels of detail)
        while it holds the drawn map, else the drawn nodes."""
        s = self.session
        model = s.model
        if s.fitted and s.nodes is not None and np.array_equal(model.means_, s.nodes.means):
            return model
        return s.nodes

    def _on_pick(self, mode: str | None) -> None:
        if mode == "robot":
            show_text(self.text, "Click where to drop the robot on the map.")

    def _dropped_at(self, xy: FloatArray, client_id: int | None) -> None:
        self.session.pick(None)
        theta = 0.0 if self.state.marker is None else float(self.state.marker[2])
        self.drop_robot([xy[0], xy[1], theta], client_id)

    def _window_at(self, pose: FloatArray) -> Any:
        """The readings of a scan from ``pose`` (a :class:`~hecmap.log.SonarLog`): simulated in
        the floor plan, or the log's readings nearest to that spot."""
        st, data = self.state, self.session.data
        if data.floor is not None:
            import shapely

            from hecmap.simulate import simulate_window

            if not data.floor.free.buffer(1e-9).contains(shapely.Point(pose[0], pose[1])):
                raise ValueError(
                    f"({pose[0]:.2f}, {pose[1]:.2f}) is inside a wall or outside the floor plan: "
                    "drop the robot in free space"
                )
            st.drops += 1
            return simulate_window(data.floor, pose, seed=st.seed + st.drops)
        d = np.hypot(*(data.scan_poses[:, :2] - pose[:2]).T)
        i = int(np.argmin(d))
        # A laser reading is a scan; a ring's readings are few points each (4 on the drone):
        # take a window of about SCAN_POINTS points, as the localization benchmark does.
        per_reading = max(1.0, len(data.points) / max(1, data.scan_poses.shape[0]))
        ring = max(1, min(96, round(SCAN_POINTS / per_reading)))
        count = 1 if getattr(data.log, "kind", "") == "laser" else ring
        count = max(1, min(count, data.scan_poses.shape[0] - i))
        return scan_readings(data.log, i, count)

    def _guess(self, truth: FloatArray) -> FloatArray:
        """The start of the climb: ``offset_xy`` from the truth in a random direction, turned by
        ``offset_deg`` either way."""
        st = self.state
        rng = np.random.default_rng(st.seed + st.drops)
        phi = rng.uniform(0.0, 2.0 * math.pi)
        sign = 1.0 if rng.random() < 0.5 else -1.0
        return truth + np.array(
            [
                st.offset_xy * math.cos(phi),
                st.offset_xy * math.sin(phi),
                sign * math.radians(st.offset_deg),
            ]
        )
