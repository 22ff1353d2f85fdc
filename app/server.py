"""The viser side: a :class:`ViserCanvas` the session draws on, and the :class:`Inspector` that
ties server, panel, worker and session together.

Everything the page shows is shared by all connected tabs (server-level scene and GUI), and
every change goes through the one worker, so two tabs see the same map and never race.
"""

from __future__ import annotations

import math
import sys
import threading
import traceback
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import draw
from app.session import Session
from app.state import MAX_UPLOAD_BYTES
from app.upload import ParsedUpload, ParseOutcome, UploadParser, safe_display_name
from app.worker import Command, Worker
from hecmap.errors import USER_ERRORS

__all__ = ["Inspector", "ViserCanvas"]

FloatArray = npt.NDArray[np.float64]

#: Width (px) of viser's control panel with ``control_width="large"``, for framing the map.
PANEL_PX = 420


def _near(a: npt.ArrayLike, b: npt.ArrayLike, tol: float = 5e-3) -> bool:
    """Two camera points within ``tol`` metres (the browser echoes poses back in float math)."""
    return bool(np.all(np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b)) <= tol))


class ViserCanvas:
    """Draws on a viser server's shared scene and panel (see :class:`app.session.Canvas`)."""

    def __init__(self, server: viser.ViserServer, gui: Any) -> None:
        self.server = server
        self.gui = gui  # app.gui.Panel
        self._handles: dict[str, Any] = {}
        self._visible: dict[str, bool] = {}
        self._lock = threading.Lock()
        self.texts: dict[str, str] = {}
        self._marker: Any = None
        # Per tab: the camera pose this canvas last set, and the window size it was fitted to.
        self._framed: dict[int, tuple[FloatArray, FloatArray, tuple[int, int]]] = {}

    # -- scene nodes ---------------------------------------------------------------------------
    def _visible_of(self, name: str) -> bool:
        return self._visible.get(name, True)

    def segments(
        self, name: str, seg: npt.NDArray[np.float32], color: tuple[int, int, int], width: float
    ) -> None:
        if seg.shape[0] == 0:
            seg = draw.EMPTY_SEGMENTS
        h = self._handles.get(name)
        rgb = np.asarray(color, dtype=np.uint8)
        if isinstance(h, viser.LineSegmentsHandle):
            # Update in place: a new node would make the browser build a new material/shader.
            with self.server.atomic():
                h.points = seg
                h.colors = rgb
                if h.thickness != width:
                    h.thickness = width
            return
        self._handles[name] = self.server.scene.add_line_segments(
            f"/{name}", seg, rgb, thickness=width, visible=self._visible_of(name)
        )

    def points(self, name: str, xyz: npt.NDArray[np.float32], colors: Any, size: float) -> None:
        c = np.asarray(colors, dtype=np.uint8)
        h = self._handles.get(name)
        if isinstance(h, viser.PointCloudHandle) and h.points.shape == xyz.shape:
            with self.server.atomic():
                h.points = xyz.astype(np.float32)
                h.colors = c
                h.point_size = size
            return
        self._handles[name] = self.server.scene.add_point_cloud(
            f"/{name}",
            xyz.astype(np.float32),
            c,
            point_size=size,
            point_shape="circle",
            precision="float32",
            point_shading="flat",
            visible=self._visible_of(name),
        )

    def mesh(
        self,
        name: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        color: tuple[int, int, int],
        opacity: float,
    ) -> None:
        empty = faces.shape[0] == 0
        h = self._handles.get(name)
        if empty:
            # Keep the node (and its compiled material) and just hide it.
            if h is not None:
                h.visible = False
                h._hecmap_empty = True
                return
            vertices = np.array([[0, 0, -1e3], [1e-3, 0, -1e3], [0, 1e-3, -1e3]], np.float32)
            faces = np.array([[0, 1, 2]], np.uint32)
        if isinstance(h, viser.MeshHandle):
            # Update in place: a new node would make the browser build a new material/shader.
            with self.server.atomic():
                h.vertices = vertices.astype(np.float32)
                h.faces = faces.astype(np.uint32)
                if tuple(h.color) != tuple(color):
                    h.color = color
                if h.opacity != opacity:
                    h.opacity = opacity
                h.visible = self._visible_of(name)
            h._hecmap_empty = False  # type: ignore[attr-defined]
            return
        h = self.server.scene.add_mesh_simple(
            f"/{name}",
            vertices,
            faces,
            color=color,
            opacity=opacity,
            side="double",
            # toon3, not standard: the PBR material with its environment light costs software
            # WebGL (headless chromium, VMs) a full second per frame when it fills the screen.
            material="toon3",
            cast_shadow=False,
            receive_shadow=False,
            visible=self._visible_of(name) and not empty,
        )
        h._hecmap_empty = empty  # type: ignore[attr-defined]
        self._handles[name] = h

    def show(self, name: str, visible: bool) -> None:
        self._visible[name] = bool(visible)
        h = self._handles.get(name)
        if h is not None:
            h.visible = bool(visible) and not getattr(h, "_hecmap_empty", False)

    def count(self, name: str) -> int:
        """Number of drawn primitives of a node (segments, points or triangles); for tests."""
        h = self._handles.get(name)
        if h is None or (not h.visible and getattr(h, "_hecmap_empty", False)):
            return 0
        if isinstance(h, viser.LineSegmentsHandle):
            pts = np.asarray(h.points)
            return 0 if pts.shape[0] == 1 and pts[0, 0, 2] < -100 else int(pts.shape[0])
        if isinstance(h, viser.PointCloudHandle):
            pts = np.asarray(h.points)
            return int((pts[:, 2] > -100).sum())
        if isinstance(h, viser.MeshHandle):
            return 0 if getattr(h, "_hecmap_empty", False) else int(np.asarray(h.faces).shape[0])
        return 0

    # -- the panel -----------------------------------------------------------------------------
    def text(self, key: str, value: str) -> None:
        self.texts[key] = value
        self.gui.set_text(key, value)

    def training(
        self, progress: float, epochs: list[int], errors: list[float], nodes: list[int]
    ) -> None:
        self.gui.set_training(progress, epochs, errors, nodes)

    def marker(self, pose: FloatArray) -> None:
        if self._marker is None:
            return
        with self.server.atomic():
            self._marker.position = (float(pose[0]), float(pose[1]), 0.0)
            self._marker.wxyz = draw.wxyz_from_yaw(float(pose[2]))
            self._marker.visible = True

    def attach_marker(self, handle: Any) -> None:
        self._marker = handle

    def frame(self, bounds: tuple[float, float, float, float]) -> None:
        """Grid with a metre scale under the map, and every camera top-down over it."""
        # A grid of line segments (viser's shader grid costs a full-screen pass per frame, which
        # software WebGL cannot afford): 1 m lines, and lighter 0.5 m lines.
        minor, major = draw.grid_segments(bounds, 0.5, -0.002)
        self.segments("grid_minor", minor, (232, 232, 232), 0.008)
        self.segments("grid", major, (200, 200, 200), 0.012)
        # Metre labels just outside the map's bottom and left edges (every 1, 2, 5 or 10 m).
        bx0, by0, bx1, by1 = (float(b) for b in bounds)
        span = max(bx1 - bx0, by1 - by0)
        every = 1 if span <= 16 else 2 if span <= 32 else 5 if span <= 80 else 10
        for name in [n for n in list(self._handles) if n.startswith("scale_")]:
            self._handles.pop(name).remove()
        xs = np.arange(math.ceil(bx0 / every) * every, bx1 + 1e-9, every)
        ys = np.arange(math.ceil(by0 / every) * every, by1 + 1e-9, every)
        for i, x in enumerate(xs):
            self._handles[f"scale_x{i}"] = self.server.scene.add_label(
                f"/scale_x{i}",
                f"{x:g} m",
                position=(float(x), by0 - 0.12, 0.0),
                anchor="top-center",
                font_screen_scale=0.8,
            )
        for i, y in enumerate(ys):
            self._handles[f"scale_y{i}"] = self.server.scene.add_label(
                f"/scale_y{i}",
                f"{y:g} m",
                position=(bx0 - 0.12, float(y), 0.0),
                anchor="center-right",
                font_screen_scale=0.8,
            )
        self.bounds = bounds
        # The "Reset View" pose, and what a new tab starts from before its own framing arrives.
        cam = self.server.initial_camera
        position, look_at, up = draw.camera_for_bounds(draw.labelled_bounds(bounds), cam.fov)
        cam.position = tuple(position)
        cam.look_at = tuple(look_at)
        cam.up = tuple(up)
        for client in self.server.get_clients().values():
            self.frame_client(client)

    def _view_for(self, cam: viser.CameraHandle) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The top-down view of the map for one tab's window, left of the control panel."""
        aspect = cam.aspect if cam.image_height > 0 and cam.aspect > 0 else 1.6
        return draw.camera_for_bounds(
            draw.labelled_bounds(self.bounds),
            cam.fov,
            aspect,
            draw.panel_fraction(cam.image_width, PANEL_PX),
        )

    def frame_client(self, client: viser.ClientHandle) -> None:
        """Point one tab's camera top-down at the map, fitted to its window."""
        if getattr(self, "bounds", None) is None:
            return
        cam = client.camera
        position, look_at, up = self._view_for(cam)
        with self._lock:
            self._framed[client.client_id] = (
                position,
                look_at,
                (cam.image_width, cam.image_height),
            )
        with client.atomic():
            cam.up_direction = tuple(up)
            cam.position = tuple(position)
            cam.look_at = tuple(look_at)

    def watch_camera(self, client: viser.ClientHandle) -> None:
        """Keep a tab framed until its user takes the camera.

        The browser applies the server's initial camera some time after it connects (a React
        effect), which can undo the tab's own framing; and the window can be resized. So on each
        camera update the tab is re-framed if its camera sits at the initial ("Reset View") pose,
        or still at the pose this canvas last gave it while the window size changed. A camera the
        user has moved is left alone.
        """
        client.camera.on_update(lambda cam: self._on_camera(client, cam))

    def forget_client(self, client: viser.ClientHandle) -> None:
        with self._lock:
            self._framed.pop(client.client_id, None)

    def _on_camera(self, client: viser.ClientHandle, cam: viser.CameraHandle) -> None:
        if getattr(self, "bounds", None) is None:
            return
        pos, look = np.asarray(cam.position), np.asarray(cam.look_at)
        with self._lock:
            last = self._framed.get(client.client_id)
        init = self.server.initial_camera
        at_initial = _near(pos, init.position) and _near(look, init.look_at)
        size = (cam.image_width, cam.image_height)
        resized_untouched = (
            last is not None and size != last[2] and _near(pos, last[0]) and _near(look, last[1])
        )
        if not (at_initial or resized_untouched):
            return
        want, want_look, _ = self._view_for(cam)
        if _near(pos, want) and _near(look, want_look):
            return
        self.frame_client(client)

    def notify(self, title: str, body: str, client_id: int | None, error: bool) -> None:
        clients = self.server.get_clients()
        targets = [clients[client_id]] if client_id in clients else list(clients.values())
        for client in targets:
            client.add_notification(
                title,
                body,
                color="red" if error else "blue",
                auto_close_seconds=12.0 if error else 5.0,
                with_close_button=True,
            )
        self.last_notification = (title, body, error)

    def download(self, client_id: int | None, filename: str, content: bytes) -> None:
        clients = self.server.get_clients()
        targets = [clients[client_id]] if client_id in clients else list(clients.values())
        for client in targets:
            client.send_file_download(filename, content, save_immediately=True)


class Inspector:
    """A running inspector: viser server + panel + worker + session.

    Parameters
    ----------
    source : str
        A bundled environment name (``"room"``, ``"floor"``) or a log path.
    map_path : str, optional
        A saved map to start from instead of training from scratch.
    host, port : str, int
        Where to listen; loopback by default (anyone who can reach the port controls the app).

    Notes
    -----
    Uploads are parsed in a spawned child process (:class:`app.upload.UploadParser`). As with
    any ``multiprocessing`` spawn, a script that starts an inspector must do so under
    ``if __name__ == "__main__":``: the child imports the script's main module (``python -m
    app``, ``hecmap-inspector`` and pytest are fine); without the guard the child runs the
    script's code again.
    """

    def __init__(
        self,
        source: str = "room",
        map_path: str | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        emulate: bool = True,
        verbose: bool = False,
    ) -> None:
        from app.gui import Panel

        self.server = viser.ViserServer(host=host, port=port, label="hecmap", verbose=verbose)
        self.server.scene.set_up_direction("+z")
        self.panel = Panel(self)
        self.canvas = ViserCanvas(self.server, self.panel)
        self.session = Session(self.canvas)
        self.worker = Worker(self._on_error, idle=self.session.tick)
        self.parser = UploadParser()  # its process starts with the first upload
        self.errors: list[str] = []
        self.panel.build()
        self.canvas.attach_marker(self.panel.marker)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self.canvas.forget_client)
        self.worker.start()
        try:
            self.worker.call(lambda: self.session.load(source, map_path, emulate), timeout=300)
        except BaseException:
            self.close()  # a bad log or map: stop the server before reporting it
            raise
        self.panel.sync_from_state(self.session.state)

    # -- lifecycle -----------------------------------------------------------------------------
    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "localhost" if host in ("127.0.0.1", "::1", "localhost") else host
        return f"http://{shown}:{self.server.get_port()}"

    def close(self) -> None:
        self.worker.stop()
        self.parser.close()
        self.server.stop()

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # viser reports a client connected on its first camera message, so the window size is
        # known here; the watcher re-frames once the browser has applied the initial camera.
        self.canvas.watch_camera(client)
        self.canvas.frame_client(client)

    # -- commands ------------------------------------------------------------------------------
    def post(self, fn: Any, label: str, client_id: int | None = None, key: str | None = None):
        """Run ``fn`` on the worker; errors become a notification to ``client_id``."""
        return self.worker.post(fn, label, client_id=client_id, key=key)

    def _on_error(self, exc: BaseException, cmd: Command | None) -> None:
        label = cmd.label if cmd is not None else "background task"
        client_id = cmd.client_id if cmd is not None else None
        self.errors.append(f"{label}: {exc}")
        if not isinstance(exc, USER_ERRORS):
            traceback.print_exception(exc, file=sys.stderr)
        message = str(exc) or type(exc).__name__
        self.canvas.notify(f"{label.capitalize()} failed", message, client_id, True)

    def upload(self, name: str, content: bytes, action: str, client_id: int | None) -> None:
        """Parse an upload in the parser process, then apply it on the worker.

        Runs on a viser callback thread and returns at once: the bytes are written to a private
        file and parsed by :class:`app.upload.UploadParser`, so the page keeps updating for every
        client meanwhile. A refused or rejected file leaves the map and the scene untouched.
        """
        display = safe_display_name(name)
        if len(content) > MAX_UPLOAD_BYTES:
            self.canvas.notify(
                "Upload refused",
                f"{display}: {len(content) / 1e6:.1f} MB is over the "
                f"{MAX_UPLOAD_BYTES // (1024 * 1024)} MB limit; the map is unchanged.",
                client_id,
                True,
            )
            return

        def done(outcome: ParseOutcome) -> None:
            parsed = outcome.parsed
            if parsed is None:
                if outcome.bug:  # a parser bug, not the file's fault: keep its traceback
                    print(outcome.bug, file=sys.stderr)
                self.errors.append(f"upload: {outcome.message}")
                self.canvas.notify(
                    "Upload rejected", f"{outcome.message} (the map is unchanged)", client_id, True
                )
                return
            self.post(lambda: self._apply(parsed, client_id), "upload", client_id)

        try:
            self.parser.submit(name, content, action, done)
        except ValueError as exc:  # empty, unknown action, cannot be stored
            self.errors.append(f"upload: {exc}")
            self.canvas.notify("Upload rejected", f"{exc} (the map is unchanged)", client_id, True)

    def _apply(self, parsed: ParsedUpload, client_id: int | None) -> None:
        self.session.apply_upload(parsed, client_id)
        self.panel.sync_from_state(self.session.state)
