"""The control panel: viser GUI elements and their callbacks.

Callbacks run on viser's thread pool; each one only reads its widget and *posts* a command to
the worker (:class:`app.worker.Worker`), which runs them in order against the one session. The
slider and the speed box post with a key, so a drag coalesces into the latest value.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import viser
import viser.uplot

from app import draw
from app.state import MAX_UPLOAD_BYTES, AppState, TrainParams

if TYPE_CHECKING:
    from app.server import Inspector

__all__ = ["Panel"]

_EMPTY_PLOT = (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan))

_TEXT_KEYS = ("source", "status", "training_hint", "map", "relaxed", "plan", "pick", "localize")


class Panel:
    """Builds the panel on the inspector's server and routes widget events to the worker."""

    def __init__(self, app: Inspector) -> None:
        self.app = app
        self.server: viser.ViserServer = app.server
        self.texts: dict[str, Any] = {}
        self.marker: Any = None
        self._click_armed = False

    # -- layout --------------------------------------------------------------------------------
    def build(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        gui.add_markdown("**hecmap inspector** — a self-organizing sonar map")
        self.texts["source"] = gui.add_markdown("")

        with gui.add_folder("Training"):
            self.texts["status"] = gui.add_markdown("Epoch 0")
            self.progress = gui.add_progress_bar(0.0, color="teal")
            self.controls = gui.add_button_group("Run", ("Play", "Pause", "Step", "Reset"))
            self.speed = gui.add_slider(
                "Epochs / s", 1, 60, 1, 30, hint="60 = full speed (as fast as epochs run)"
            )
            self.texts["training_hint"] = gui.add_markdown("")
            self.plot = gui.add_uplot(
                data=_EMPTY_PLOT,
                series=(
                    viser.uplot.Series(label="epoch"),
                    viser.uplot.Series(label="total error", stroke="#c0392b", width=2, scale="y"),
                    viser.uplot.Series(label="nodes", stroke="#2471a3", width=2, scale="n"),
                ),
                scales={
                    "x": {"time": False, "auto": True},
                    "y": {"auto": True},
                    "n": {"auto": True},
                },
                axes=(
                    viser.uplot.Axis(),
                    viser.uplot.Axis(scale="y", stroke="#c0392b", size=60),
                    viser.uplot.Axis(scale="n", side=1, stroke="#2471a3", grid={"show": False}),
                ),
                aspect=1.6,
                title="Total error and nodes per epoch",
            )
            with gui.add_folder("Parameters (applied on Reset)", expand_by_default=False):
                p = TrainParams()
                self.n_nodes = gui.add_number("Initial nodes", p.n_nodes, min=1, max=2000, step=1)
                self.epochs = gui.add_number("Epochs", p.epochs, min=1, max=10000, step=1)
                self.alpha = gui.add_number("KS alpha", p.alpha, min=0.001, max=0.5, step=0.001)
                self.seed = gui.add_number("Seed", p.seed, min=0, max=2**31 - 1, step=1)

        with gui.add_folder("Confidence & planning"):
            self.confidence = gui.add_slider(
                "Confidence", 0.50, 0.99, 0.01, 0.90, hint="contour probability of the polygons"
            )
            self.texts["relaxed"] = gui.add_markdown("")
            self.texts["map"] = gui.add_markdown("")
            self.radius = gui.add_number("Robot radius (m)", 0.0, min=0.0, max=2.0, step=0.05)
            self.pick_plan = gui.add_button("Pick start & goal", icon=viser.Icon.ROUTE)
            self.texts["plan"] = gui.add_markdown("")

        with gui.add_folder("Localize"):
            self.drop = gui.add_button("Drop robot", icon=viser.Icon.ROBOT)
            self.offset_xy = gui.add_number("Guess offset (m)", 0.3, min=0.0, max=5.0, step=0.05)
            self.offset_deg = gui.add_number("Guess offset (°)", 5.0, min=0.0, max=90.0, step=0.5)
            self.global_search = gui.add_checkbox("Global search", False)
            self.texts["localize"] = gui.add_markdown("Drop the robot on the map.")

        with gui.add_folder("View"):
            gui.add_markdown(
                "*red: node ellipses at the confidence · peach: path polygons · "
                "green ○ born / grey × pruned this epoch · thin blue: robot path (log) · "
                "grey: floor plan · green outline: explored space (paths stay inside) · "
                "green/red dots: start/goal · thick blue: planned path · "
                "black: the dropped robot (drag it) · orange: its scan and the estimate*"
            )
            self.show_points = gui.add_checkbox("Sonar points", True)
            self.color_nodes = gui.add_checkbox("Colour points by node", False)
            self.show_ellipses = gui.add_checkbox("Node ellipses", True)
            self.show_polygons = gui.add_checkbox("Path polygons", True)
            self.show_path = gui.add_checkbox("Robot path (log)", True)
            self.show_walls = gui.add_checkbox("Floor plan", True)
            self.show_explored = gui.add_checkbox("Explored space", True)

        with gui.add_folder("Files"):
            self.upload_action = gui.add_dropdown(
                "Upload does", ("add to map", "localize this scan")
            )
            self.upload = gui.add_upload_button(
                f"Upload log or scan (≤ {MAX_UPLOAD_BYTES // (1024 * 1024)} MB)",
                icon=viser.Icon.UPLOAD,
                hint="CARMEN/ROS/native logs or point files; parsed by hecmap.logs",
            )
            self.save_map = gui.add_button("Download map", icon=viser.Icon.DOWNLOAD)
            self.save_geojson = gui.add_button(
                "Download polygons (GeoJSON)", icon=viser.Icon.DOWNLOAD
            )
        self.texts["pick"] = gui.add_markdown("")

        self.marker = self.server.scene.add_transform_controls(
            "/robot",
            scale=0.8,
            disable_sliders=True,
            translation_limits=((-1e3, 1e3), (-1e3, 1e3), (0.0, 0.0)),
            depth_test=False,
            visible=False,
        )
        self.server.scene.add_line_segments(
            "/robot/glyph",
            draw.robot_segments((0.0, 0.0, 0.0), 0.2, 0.01),
            (30, 30, 30),
            thickness=0.03,
        )
        self._wire()

    # -- wiring --------------------------------------------------------------------------------
    def _wire(self) -> None:
        app, s = self.app, self.app.session

        @self.controls.on_click
        def _(event: viser.GuiEvent) -> None:
            what, cid = self.controls.value, _cid(event)
            if what == "Play":
                app.post(lambda: s.set_playing(True), "play", cid)
            elif what == "Pause":
                app.post(lambda: s.set_playing(False), "pause", cid)
            elif what == "Step":

                def step() -> None:
                    s.set_playing(False)
                    s.step()

                app.post(step, "step", cid)
            elif what == "Reset":
                params = TrainParams(
                    int(self.n_nodes.value),
                    int(self.epochs.value),
                    float(self.alpha.value),
                    int(self.seed.value),
                )
                app.post(lambda: s.reset(params), "reset", cid)

        @self.speed.on_update
        def _(event: viser.GuiEvent) -> None:
            app.post(lambda: s.set_speed(float(self.speed.value)), "speed", _cid(event), "speed")

        @self.confidence.on_update
        def _(event: viser.GuiEvent) -> None:
            app.post(
                lambda: s.set_confidence(round(float(self.confidence.value), 2)),
                "replan",
                _cid(event),
                key="confidence",
            )

        @self.radius.on_update
        def _(event: viser.GuiEvent) -> None:
            app.post(
                lambda: s.set_robot_radius(float(self.radius.value)), "radius", _cid(event), "r"
            )

        @self.pick_plan.on_click
        def _(event: viser.GuiEvent) -> None:
            app.post(lambda: s.pick("start"), "plan", _cid(event))

        @self.drop.on_click
        def _(event: viser.GuiEvent) -> None:
            app.post(lambda: s.pick("robot"), "drop robot", _cid(event))

        for widget, attr in (
            (self.offset_xy, "offset_xy"),
            (self.offset_deg, "offset_deg"),
            (self.global_search, "global_search"),
        ):
            widget.on_update(self._setter(attr, widget))

        @self.server.scene.on_click()
        def _(event: viser.SceneClickEvent) -> None:
            xy = draw.ray_ground_point(event.ray_origin, event.ray_direction)
            if xy is None:
                return
            cid = event.client_id
            app.post(lambda: s.click(xy, cid), "click", cid)

        @self.marker.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.phase != "end":
                return
            pos, wxyz = np.asarray(self.marker.position), np.asarray(self.marker.wxyz)
            pose = [float(pos[0]), float(pos[1]), draw.yaw_from_wxyz(wxyz)]
            app.post(lambda: s.drop_robot(pose, event.client_id), "localize", event.client_id)

        for box, name in (
            (self.show_points, "points"),
            (self.show_ellipses, "ellipses"),
            (self.show_polygons, "polygons"),
            (self.show_path, "robot_path"),
            (self.show_walls, "walls"),
            (self.show_explored, "explored"),
        ):
            box.on_update(self._toggler(name, box))

        @self.color_nodes.on_update
        def _(event: viser.GuiEvent) -> None:
            on = bool(self.color_nodes.value)
            app.post(lambda: s.set_color_by_node(on), "colour points", _cid(event))

        @self.upload.on_upload
        def _(event: viser.GuiEvent) -> None:
            f = self.upload.value
            app.upload(f.name, f.content, str(self.upload_action.value), _cid(event))

        @self.save_map.on_click
        def _(event: viser.GuiEvent) -> None:
            cid = _cid(event)
            app.post(lambda: s.download_map(cid), "download map", cid)

        @self.save_geojson.on_click
        def _(event: viser.GuiEvent) -> None:
            cid = _cid(event)
            app.post(lambda: s.download_polygons(cid), "download polygons", cid)

        self._guard_uploads()

    def _setter(self, attr: str, widget: Any) -> Any:
        app, s = self.app, self.app.session

        def cb(event: viser.GuiEvent) -> None:
            value = widget.value
            app.post(lambda: setattr(s.state, attr, value), attr, _cid(event), key=attr)

        return cb

    def _toggler(self, name: str, box: Any) -> Any:
        app, s = self.app, self.app.session

        def cb(event: viser.GuiEvent) -> None:
            on = bool(box.value)
            app.post(lambda: s.canvas.show(name, on), f"show {name}", _cid(event))

        return cb

    def _guard_uploads(self) -> None:
        """Refuse an oversized upload as soon as its size is announced, before it is buffered.

        viser keeps every part of an upload in memory until the last one arrives; it announces
        the size first (``FileTransferStartUpload``). A handler registered after viser's own drops
        the transfer's buffer right away when the size is over the limit, so the parts that follow
        are discarded on arrival. This uses viser internals; if they change, the size is still
        checked after the upload completes (``Inspector.upload``). An upload within the limit
        starts the parser process (:class:`app.upload.UploadParser`) if it is not running yet.
        """
        try:
            from viser import _messages

            ws = self.server._websock_server
            uploads = self.server.gui._current_file_upload_states
        except AttributeError:
            return

        def guard(client_id: int, message: Any) -> None:
            if message.size_bytes <= MAX_UPLOAD_BYTES:
                self.app.parser.warm()  # start the parser process while the parts arrive
                return
            uploads.pop(message.transfer_uuid, None)
            self.app.canvas.notify(
                "Upload refused",
                f"{message.size_bytes / 1e6:.1f} MB is over the "
                f"{MAX_UPLOAD_BYTES // (1024 * 1024)} MB limit; the map is unchanged.",
                client_id,
                True,
            )

        ws.register_handler(_messages.FileTransferStartUpload, guard)

    # -- updates from the worker ---------------------------------------------------------------
    def set_text(self, key: str, value: str) -> None:
        h = self.texts.get(key)
        if h is not None and h.content != value:
            h.content = value

    def set_training(
        self, progress: float, epochs: list[int], errors: list[float], nodes: list[int]
    ) -> None:
        self.progress.value = float(min(max(progress, 0.0), 100.0))
        if not epochs:  # uPlot needs at least one sample to draw later updates
            self.plot.data = _EMPTY_PLOT
            return
        self.plot.data = (
            np.asarray(epochs, dtype=np.float64),
            np.asarray(errors, dtype=np.float64),
            np.asarray(nodes, dtype=np.float64),
        )

    def sync_from_state(self, st: AppState) -> None:
        """Show the state's parameters in the widgets (after a load)."""
        self.n_nodes.value = st.params.n_nodes
        self.epochs.value = st.params.epochs
        self.alpha.value = st.params.alpha
        self.seed.value = st.params.seed
        if st.floor is None:
            self.show_walls.value = False
            self.show_walls.disabled = True


def _cid(event: Any) -> int | None:
    return getattr(event, "client_id", None)
