"""The viser scene the features draw on: :class:`ViserCanvas` (see :class:`app.session.Canvas`).

Every layer is one named scene node, updated in place (a new node would make the browser build
a new material and shader), in the style :mod:`app.style` gives it, lit flat by one ambient
light (:func:`flat_lighting`). Line layers are flat meshes of strips
(:func:`app.draw.ribbon_mesh`), the cheapest thing software WebGL draws: every frame redraws
the whole scene, and new geometry reaches the screen only after two frames (a change of
visibility after one: hence the *stills*, pictures kept hidden and switched on,
:meth:`ViserCanvas.still`). The scene is shared by all tabs; each tab's camera is framed
top-down over the map, left of the control panel, until its user moves it.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import viser
import viser.transforms as tf

from app import draw, style

__all__ = ["AMBIENT", "PANEL_PX", "ViserCanvas", "flat_lighting"]

FloatArray = npt.NDArray[np.float64]

#: Width (px) of viser's control panel with ``control_width="large"``, for framing the map.
PANEL_PX = 420

#: The one (ambient) light's intensity: pi shows a mesh's colour as it is (see flat_lighting).
AMBIENT = math.pi

#: A stand-in for an empty mesh (viser needs a triangle): out of sight, and hidden too.
_EMPTY_VERTICES = np.array([[0, 0, 0], [1e-3, 0, 0], [0, 1e-3, 0]], np.float32)
_EMPTY_VERTICES[:, 2] = style.HIDDEN_Z
_EMPTY_FACES = np.array([[0, 1, 2]], np.uint32)


def _near(a: npt.ArrayLike, b: npt.ArrayLike, tol: float = 5e-3) -> bool:
    """Two camera points within ``tol`` metres (the browser echoes poses back in float math)."""
    return bool(np.all(np.abs(np.asarray(a, dtype=np.float64) - np.asarray(b)) <= tol))


def _in_sight(seg: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Segments (N, 2, 3) without the out-of-sight filler (:data:`app.draw.EMPTY_SEGMENTS`)."""
    s = np.asarray(seg, dtype=np.float32).reshape(-1, 2, 3)
    return s[s[:, :, 2].max(axis=1) > style.HIDDEN_Z / 2]


def _facing_up(vertices: npt.ArrayLike, faces: npt.ArrayLike) -> npt.NDArray[np.uint32]:
    """Triangles ``faces`` (F, 3) of ``vertices`` (V, 3), each wound counter-clockwise seen
    from above (the clockwise ones flipped)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.array(faces, dtype=np.uint32).reshape(-1, 3)
    a, b, c = v[f[:, 0], :2], v[f[:, 1], :2], v[f[:, 2], :2]
    cw = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) < 0
    f[cw] = f[cw][:, ::-1]
    return f


def flat_lighting(scene: viser.SceneApi) -> None:
    """Light ``scene`` so every mesh shows its own colour flat, at the least cost per pixel.

    The map is flat and seen from above: viser's default lights (two directional lights with
    shadow cascades) and its environment map only shade it, and every pixel of every layer
    pays for them in software WebGL. One white ambient light of intensity pi instead (three.js's
    diffuse term divides by pi) gives each toon mesh exactly its colour, with no light loop."""
    scene.configure_environment_map(hdri=None)
    scene.configure_default_lights(enabled=False)
    scene.add_light_ambient("/ambient", intensity=AMBIENT)


class ViserCanvas:
    """Draws on a viser server's shared scene; frames each tab's camera; talks to tabs.

    ``handles`` maps each layer's name to its scene node.
    """

    def __init__(self, server: viser.ViserServer) -> None:
        self.server = server
        flat_lighting(server.scene)
        self.handles: dict[str, Any] = {}
        self.lines: dict[str, npt.NDArray[np.float32]] = {}  # line layers: the segments shown
        self._widths: dict[str, float] = {}  # line layers: their strips' width (m)
        self.robot: viser.TransformControlsHandle | None = None
        self.bounds: tuple[float, float, float, float] | None = None
        self._labels: dict[str, list[viser.LabelHandle]] = {}  # label groups, by name
        self._visible: dict[str, bool] = {}  # what the View folder asked for
        self._empty: set[str] = set()  # meshes with nothing to fill: kept, but hidden
        self._held: set[str] = set()  # layers a feature keeps out of sight for now (hold)
        self._stills: dict[str, dict[str, Any]] = {}  # still -> layer -> mesh (or cloud)
        self._still_group: dict[str, str] = {}  # still -> its group
        self._still_shown: dict[str, str] = {}  # group -> the still it shows
        self._still_instead: dict[str, tuple[str, ...]] = {}  # group -> layers it stands in for
        self._lock = threading.Lock()
        # Per tab: the camera pose this canvas last set, and the window size it was fitted to.
        self._framed: dict[int, tuple[FloatArray, FloatArray, tuple[int, int]]] = {}

    # -- layers --------------------------------------------------------------------------------
    def _visible_of(self, name: str) -> bool:
        return self._visible.get(name, True) and name not in self._empty | self._held

    def segments(self, name: str, seg: npt.NDArray[np.float32], paint: style.Lines) -> None:
        """Line segments (N, 2, 3) as one flat mesh of ``paint.width`` (m) wide strips
        (:func:`app.draw.ribbon_mesh`): software WebGL draws two triangles a segment several
        times faster than viser's line segments. :attr:`lines` keeps the segments shown."""
        seg = _in_sight(seg)
        self.lines[name] = seg
        self._widths[name] = paint.width
        vertices, faces = draw.ribbon_mesh(seg, paint.width)
        self._mesh(name, vertices, faces, paint.color, None)

    def points(
        self, name: str, xyz: npt.NDArray[np.float32], paint: style.Dots, colors: Any = None
    ) -> None:
        c = np.asarray(paint.color if colors is None else colors, dtype=np.uint8)
        h = self.handles.get(name)
        if isinstance(h, viser.PointCloudHandle) and h.points.shape == xyz.shape:
            with self.server.atomic():
                h.points = xyz.astype(np.float32)
                h.colors = c
                h.point_size = paint.size
            return
        self.handles[name] = self._add_points(f"/{name}", xyz, c, paint, self._visible_of(name))

    def _add_points(
        self, path: str, xyz: npt.ArrayLike, colors: Any, paint: style.Dots, visible: bool
    ) -> viser.PointCloudHandle:
        """A new point cloud node of the scene in the style ``paint`` (flat, float32)."""
        return self.server.scene.add_point_cloud(
            path,
            np.asarray(xyz, dtype=np.float32),
            colors,
            point_size=paint.size,
            point_shape="circle" if paint.round else "square",
            precision="float32",
            point_shading="flat",
            visible=visible,
        )

    def mesh(
        self,
        name: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        paint: style.Fill,
    ) -> None:
        self._mesh(name, vertices, faces, paint.color, paint.opacity)

    def _mesh(
        self,
        name: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        color: style.RGB,
        opacity: float | None,
    ) -> None:
        """One flat mesh layer, updated in place; ``opacity`` None: opaque.

        three.js draws a see-through double-sided mesh twice (back faces, then front), so a
        see-through layer has its triangles turned to face up (+z, the top-down camera) and is
        drawn front side only: one blended pass over its area, not two.
        """
        h = self.handles.get(name)
        side: Literal["front", "double"] = "double" if opacity is None else "front"
        if opacity is not None and faces.shape[0]:
            faces = _facing_up(vertices, faces)
        if faces.shape[0] == 0:
            # Keep the node (and its compiled material) and just hide it.
            self._empty.add(name)
            if h is not None:
                h.visible = False
                return
            vertices, faces = _EMPTY_VERTICES, _EMPTY_FACES
        else:
            self._empty.discard(name)
        if isinstance(h, viser.MeshHandle):
            with self.server.atomic():
                h.vertices = vertices.astype(np.float32)
                h.faces = faces.astype(np.uint32)
                if tuple(h.color) != tuple(color):
                    h.color = color
                if h.opacity != opacity:
                    h.opacity = opacity
                h.visible = self._visible_of(name)
            return
        self.handles[name] = self._add_mesh(
            f"/{name}", vertices, faces, color, opacity, side, self._visible_of(name)
        )

    def _add_mesh(
        self,
        path: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        color: style.RGB,
        opacity: float | None,
        side: Literal["front", "double"],
        visible: bool,
    ) -> viser.MeshHandle:
        """A new flat mesh node of the scene: toon-shaded, casting and receiving no shadow."""
        return self.server.scene.add_mesh_simple(
            path,
            vertices,
            faces,
            color=color,
            opacity=opacity,
            side=side,
            # toon3, not standard: the PBR material with its environment light costs software
            # WebGL (headless chromium, VMs) a full second per frame when it fills the screen.
            material="toon3",
            cast_shadow=False,
            receive_shadow=False,
            visible=visible,
        )

    def labels(self, name: str, texts: Sequence[str], xyz: npt.NDArray[np.float32]) -> None:
        """One text label per row of ``xyz (n, 3)``, replacing the group ``name``'s previous
        labels (existing ones are moved and re-texted in place, the surplus removed)."""
        group = self._labels.setdefault(name, [])
        with self.server.atomic():
            for i, (text, at) in enumerate(zip(texts, np.asarray(xyz, np.float64), strict=True)):
                pos = (float(at[0]), float(at[1]), float(at[2]))
                if i < len(group):
                    group[i].text, group[i].position = text, pos
                    continue
                group.append(
                    self.server.scene.add_label(
                        f"/{name}/{i}",
                        text,
                        position=pos,
                        anchor="center-center",
                        font_screen_scale=style.LABEL_FONT,
                    )
                )
            while len(group) > len(texts):
                group.pop().remove()

    def show(self, name: str, visible: bool) -> None:
        self._visible[name] = bool(visible)
        h = self.handles.get(name)
        if h is not None:
            h.visible = self._visible_of(name)

    def hold(self, names: Sequence[str], held: bool) -> None:
        """Keep layers out of sight (``held``) or let them show again, apart from what the
        *View* folder asks for (:meth:`show`); a held layer is still updated when drawn."""
        with self.server.atomic():
            for name in names:
                (self._held.add if held else self._held.discard)(name)
                h = self.handles.get(name)
                if h is not None and h.visible != self._visible_of(name):
                    h.visible = self._visible_of(name)

    # -- stills: pictures kept out of sight, shown by a visibility switch ----------------------
    def still(
        self,
        name: str,
        layers: Mapping[str, tuple[npt.NDArray[np.float32], style.Lines | style.Dots]],
        group: str = "",
    ) -> None:
        """Keep a picture ``name`` of layers (layer -> its line segments and :class:`Lines`
        style, or its points (N, 3) and :class:`Dots` style), built now and hidden, to be shown
        at once by :meth:`show_still` (replacing a still of that name). A ``group`` shows one
        still at a time (the epochs replayed, the selected node: each its own group).

        The page applies a change of visibility in the frame that receives it, while new
        geometry is drawn only one frame later (viser hands it to React, which commits it after
        that frame): in software WebGL a still costs one frame less to show than redrawing the
        layers it stands in for. Its meshes stay in every tab's memory until dropped."""
        with self.server.atomic():
            self.drop_stills([name])  # (shown, it is shown no more)
            meshes: dict[str, Any] = {}
            for layer, (data, paint) in layers.items():
                path = f"/stills/{name}/{layer}"
                if isinstance(paint, style.Dots):
                    xyz = np.asarray(data, dtype=np.float32).reshape(-1, 3)
                    xyz = xyz[xyz[:, 2] > style.HIDDEN_Z / 2]
                    if xyz.shape[0]:
                        c = np.asarray(paint.color, dtype=np.uint8)
                        meshes[layer] = self._add_points(path, xyz, c, paint, False)
                    continue
                vertices, faces = draw.ribbon_mesh(_in_sight(data), paint.width)
                if faces.shape[0] == 0:
                    continue
                meshes[layer] = self._add_mesh(
                    path, vertices, faces, paint.color, None, "double", False
                )
            self._stills[name] = meshes
            self._still_group[name] = group

    @property
    def stills(self) -> tuple[str, ...]:
        """The stills kept, by name."""
        return tuple(self._stills)

    @property
    def still_shown(self) -> str | None:
        """The still of the default group (``""``) shown now, if any."""
        return self._still_shown.get("")

    @property
    def shown_stills(self) -> Mapping[str, str]:
        """The stills shown now, by group."""
        return dict(self._still_shown)

    def still_layers(self, name: str) -> Mapping[str, Any]:
        """The scene nodes of the still ``name``, by layer (a layer with nothing to draw has
        none): meshes of strips for line layers, point clouds for points."""
        return dict(self._stills[name])

    def show_still(self, name: str | None, instead_of: Sequence[str] = (), group: str = "") -> None:
        """Show the still ``name`` in place of the layers ``instead_of`` (held out of sight
        while it shows, see :meth:`hold`), hiding the one its group showed before; None: no
        still of ``group``, and the layers it stood in for show again. One batch: the page
        switches in one frame."""
        if name is not None:
            if name not in self._stills:
                raise KeyError(f"no still named {name!r}")
            group = self._still_group[name]
        with self.server.atomic():
            was = self._still_shown.get(group)
            if was in self._stills and was != name:
                for h in self._stills[was].values():
                    h.visible = False
            released = [n for n in self._still_instead.get(group, ()) if n not in instead_of]
            self.hold(released, False)
            if name is None:
                self._still_shown.pop(group, None)
                self._still_instead.pop(group, None)
                return
            self._still_shown[group], self._still_instead[group] = name, tuple(instead_of)
            self.hold(self._still_instead[group], True)
            for h in self._stills[name].values():
                if not h.visible:
                    h.visible = True

    def drop_stills(self, names: Sequence[str] | None = None) -> None:
        """Remove the stills ``names`` (None: all) from every tab; a shown one is shown no more
        and the layers it stood in for come back."""
        with self.server.atomic():
            for name in list(self._stills) if names is None else names:
                group = self._still_group.pop(name, "")
                if name == self._still_shown.get(group):
                    self.show_still(None, group=group)
                for h in self._stills.pop(name, {}).values():
                    h.remove()

    # -- the draggable robot -------------------------------------------------------------------
    def add_robot(self, on_release: Callable[[FloatArray, int | None], None]) -> None:
        """The robot marker (hidden until :meth:`show_robot`): drag it, and on release
        ``on_release(pose, client_id)`` runs (on a viser thread) with its pose ``(x, y, yaw)``."""
        robot = self.server.scene.add_transform_controls(
            "/robot",
            scale=style.MARKER_SCALE,
            disable_sliders=True,
            translation_limits=((-1e3, 1e3), (-1e3, 1e3), (0.0, 0.0)),
            depth_test=False,
            visible=False,
        )
        self.server.scene.add_line_segments(
            "/robot/glyph",
            draw.robot_segments((0.0, 0.0, 0.0), style.ROBOT_RADIUS, style.ROBOT.z),
            style.ROBOT.color,
            thickness=style.ROBOT.width,
        )

        @robot.on_update
        def _(event: viser.TransformControlsEvent) -> None:
            if event.phase != "end":
                return
            x, y, _z = (float(v) for v in robot.position)
            yaw = float(tf.SO3(np.asarray(robot.wxyz, dtype=np.float64)).compute_yaw_radians())
            on_release(np.array([x, y, yaw]), event.client_id)

        self.robot = robot

    def show_robot(self, pose: FloatArray) -> None:
        if self.robot is None:
            return
        with self.server.atomic():
            self.robot.position = (float(pose[0]), float(pose[1]), 0.0)
            self.robot.wxyz = tf.SO3.from_z_radians(float(pose[2])).wxyz
            self.robot.visible = True

    # -- the camera ----------------------------------------------------------------------------
    def frame(self, bounds: tuple[float, float, float, float]) -> None:
        """Grid with a metre scale under the map, and every camera top-down over it."""
        # A grid of line segments (viser's shader grid costs a full-screen pass per frame, which
        # software WebGL cannot afford): 1 m lines, and lighter 0.5 m lines.
        minor, major = draw.grid_segments(bounds, 0.5, style.GRID.z)
        self.segments("grid_minor", minor, style.GRID_MINOR)
        self.segments("grid", major, style.GRID)
        # Metre labels just outside the map's bottom and left edges (every 1, 2, 5 or 10 m).
        bx0, by0, bx1, by1 = (float(b) for b in bounds)
        span = max(bx1 - bx0, by1 - by0)
        every = 1 if span <= 16 else 2 if span <= 32 else 5 if span <= 80 else 10
        for name in [n for n in list(self.handles) if n.startswith("scale_")]:
            self.handles.pop(name).remove()
        xs = np.arange(math.ceil(bx0 / every) * every, bx1 + 1e-9, every)
        ys = np.arange(math.ceil(by0 / every) * every, by1 + 1e-9, every)
        for i, x in enumerate(xs):
            self.handles[f"scale_x{i}"] = self.server.scene.add_label(
                f"/scale_x{i}",
                f"{x:g} m",
                position=(float(x), by0 - style.LABEL_OFFSET, 0.0),
                anchor="top-center",
                font_screen_scale=style.LABEL_FONT,
            )
        for i, y in enumerate(ys):
            self.handles[f"scale_y{i}"] = self.server.scene.add_label(
                f"/scale_y{i}",
                f"{y:g} m",
                position=(bx0 - style.LABEL_OFFSET, float(y), 0.0),
                anchor="center-right",
                font_screen_scale=style.LABEL_FONT,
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
        """The top-down view of the map for one tab's window, left of the control panel (above
        it on a phone)."""
        assert self.bounds is not None
        aspect = cam.aspect if cam.image_height > 0 and cam.aspect > 0 else 1.6
        below = draw.phone_panel_fraction(cam.image_width, cam.image_height)
        return draw.camera_for_bounds(
            draw.labelled_bounds(self.bounds),
            cam.fov,
            aspect,
            0.0 if below else draw.panel_fraction(cam.image_width, PANEL_PX),
            below,
        )

    def frame_client(self, client: viser.ClientHandle) -> None:
        """Point one tab's camera top-down at the map, fitted to its window."""
        if self.bounds is None:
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
        if self.bounds is None:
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

    # -- messages to tabs ----------------------------------------------------------------------
    def _targets(self, client_id: int | None) -> list[viser.ClientHandle]:
        """The tab ``client_id``, or every tab when it is unknown (a server-side command)."""
        clients = self.server.get_clients()
        return [clients[client_id]] if client_id in clients else list(clients.values())

    def notify(self, title: str, body: str, client_id: int | None, error: bool) -> None:
        for client in self._targets(client_id):
            client.add_notification(
                title,
                body,
                color="red" if error else "blue",
                auto_close_seconds=12.0 if error else 5.0,
                with_close_button=True,
            )

    def snapshot(self, timeline: Sequence[Mapping[str, Any]] = (), seconds: float = 0.1) -> bytes:
        """The scene as a ``.viser`` file (viser's scene serializer): as it is now, then each
        frame of ``timeline`` (line layer name -> line segments) ``seconds`` apart, which
        viser's player steps through on its timeline; it ends on the scene as it is now.

        The frames are written into the file only, never sent to a tab: each is the update
        message a layer's handle would send (``SceneNodeUpdateMessage``), inserted through the
        serializer's ``_insert_message`` (viser internals, like :mod:`app.upload_notices`).
        """
        from viser import _messages

        serializer = self._serializer_without_stills()

        def insert(name: str, seg: npt.NDArray[np.float32]) -> None:
            vertices, faces = draw.ribbon_mesh(_in_sight(seg), self._widths[name])
            if faces.shape[0] == 0:
                vertices, faces = _EMPTY_VERTICES, _EMPTY_FACES
            update = {"vertices": vertices, "faces": faces}
            serializer._insert_message(
                _messages.SceneNodeUpdateMessage(self.handles[name].name, update)
            )

        if timeline:
            now: dict[str, npt.NDArray[np.float32]] = {}
            for frame in timeline:
                for name, seg in frame.items():
                    if name not in self.lines or name not in self.handles:
                        continue
                    now.setdefault(name, self.lines[name])
                    insert(name, seg)
                serializer.insert_sleep(seconds)
            for name, seg in now.items():  # the end: the scene as it is
                insert(name, seg)
        return bytes(serializer.serialize())

    def _serializer_without_stills(self) -> Any:
        """viser's scene serializer (``get_scene_serializer``, the same recipe) without the
        stills: they are out of sight, and a file of every kept epoch's still would be
        megabytes larger than the map it shows (the timeline carries the epochs anyway)."""
        ws = getattr(self.server, "_websock_server", None)
        buffer = getattr(ws, "_broadcast_buffer", None)
        if ws is None or buffer is None:  # another viser: the scene as it is, stills and all
            return self.server.get_scene_serializer()

        def keep(message: Any) -> bool:
            name = str(getattr(message, "name", ""))
            return bool(message.include_in_scene_serialization) and not name.startswith("/stills/")

        with ws._record_lock:
            serializer = ws.get_message_serializer(filter=keep)
            with buffer.buffer_lock:
                messages = list(buffer.message_from_id.values())
            for message in messages:
                serializer._insert_message(message)
        return serializer

    def download(self, client_id: int | None, filename: str, content: bytes) -> None:
        for client in self._targets(client_id):
            client.send_file_download(filename, content, save_immediately=True)
