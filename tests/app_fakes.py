"""Test doubles and probes for the inspector: a panel, a canvas, a post, and what a scene shows.

- :class:`FakeGui` stands in for viser's ``server.gui``: it makes handles that remember their
  label, value or content and the callbacks a feature wired, so a test can press a button or
  type into a box (``gui["Run"].click("Step")``, ``gui["Epochs"].set(5)``).
- :class:`Recorder` is a :class:`app.session.Canvas` that keeps the latest of every layer.
- :func:`run_now` is a ``post`` that runs the command at once (errors propagate to the test);
  :func:`built` puts every feature on those three; :func:`model_refuses` is the model's own
  message for bad parameters (the panel shows it as is).
- :func:`drawn` and :class:`Notifications` read what a real :class:`app.canvas.ViserCanvas`
  put on the scene and told the tabs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from app.features import Features


@dataclass
class FakeEvent:
    client_id: int | None = None


@dataclass
class FakeFile:
    name: str
    content: bytes


class FakeHandle:
    """One panel element. Setting ``value`` calls its update callbacks when it changes, as
    viser's handles do (also for a value set by the server)."""

    def __init__(self, kind: str, label: str | None, folder: str | None, **props: Any) -> None:
        self.kind, self.label, self.folder = kind, label, folder
        self.content: str = props.pop("content", "")
        self._value = props.pop("value", None)
        self.props = props
        self.disabled = False
        self.data: Any = props.get("data")
        self._click: list[Callable[[Any], None]] = []
        self._update: list[Callable[[Any], None]] = []
        self._upload: list[Callable[[Any], None]] = []
        self._trigger: list[Callable[[Any], None]] = []
        self.closed = False

    def on_trigger(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        self._trigger.append(fn)
        return fn

    def trigger(self, client_id: int | None = 1) -> None:
        """The user presses the command's key."""
        for fn in self._trigger:
            fn(FakeEvent(client_id))

    def close(self) -> None:
        """A modal's close."""
        self.closed = True

    def __enter__(self) -> FakeHandle:
        return self

    def __exit__(self, *_: Any) -> None:
        pass

    def on_click(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        self._click.append(fn)
        return fn

    def on_update(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        self._update.append(fn)
        return fn

    def on_upload(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        self._upload.append(fn)
        return fn

    @property
    def value(self) -> Any:
        return self._value

    @value.setter
    def value(self, value: Any) -> None:
        self.set(value, None)

    def set(self, value: Any, client_id: int | None = 1) -> None:
        """The user (tab ``client_id``) changes the value."""
        if value == self._value:
            return
        self._value = value
        for fn in self._update:
            fn(FakeEvent(client_id))

    def click(self, option: str | None = None, client_id: int | None = 1) -> None:
        """The user presses the button (or the ``option`` of a button group)."""
        if option is not None:
            assert option in self.props["options"], option
            self._value = option
        for fn in self._click:
            fn(FakeEvent(client_id))

    def upload(self, name: str, content: bytes, client_id: int | None = 1) -> None:
        self._value = FakeFile(name, content)
        for fn in self._upload:
            fn(FakeEvent(client_id))


class FakeGui:
    """The parts of viser's ``GuiApi`` the features use; ``gui[label]`` finds a labelled handle."""

    def __init__(self) -> None:
        self.handles: list[FakeHandle] = []
        self.folders: list[str] = []
        self._open: list[str] = []

    def __getitem__(self, label: str) -> FakeHandle:
        (found,) = [h for h in self.handles if h.label == label]
        return found

    def texts(self) -> list[str]:
        """Every markdown's content, in page order."""
        return [h.content for h in self.handles if h.kind == "markdown"]

    def _add(self, kind: str, label: str | None = None, **props: Any) -> FakeHandle:
        h = FakeHandle(kind, label, self._open[0] if self._open else None, **props)
        self.handles.append(h)
        return h

    def configure_theme(self, **_: Any) -> None:
        pass

    @contextlib.contextmanager
    def add_folder(self, label: str, **_: Any) -> Iterator[None]:
        self.folders.append(label)
        self._open.append(label)
        try:
            yield
        finally:
            self._open.pop()

    def add_markdown(self, content: str, **_: Any) -> FakeHandle:
        return self._add("markdown", content=content)

    def add_progress_bar(self, value: float, **_: Any) -> FakeHandle:
        return self._add("progress", value=value)

    def add_uplot(self, data: Any, **_: Any) -> FakeHandle:
        return self._add("uplot", data=data)

    def add_button(self, label: str, **_: Any) -> FakeHandle:
        return self._add("button", label)

    def add_upload_button(self, label: str, **_: Any) -> FakeHandle:
        return self._add("upload", label)

    def add_button_group(self, label: str, options: Any, **_: Any) -> FakeHandle:
        return self._add("buttons", label, options=tuple(options), value=options[0])

    def add_slider(
        self, label: str, min: float, max: float, step: float, initial_value: float, **_: Any
    ) -> FakeHandle:
        return self._add("slider", label, value=initial_value, min=min, max=max, step=step)

    def add_number(
        self,
        label: str,
        initial_value: float,
        min: float | None = None,
        max: float | None = None,
        step: float | None = None,
        **_: Any,
    ) -> FakeHandle:
        return self._add("number", label, value=initial_value, min=min, max=max, step=step)

    def add_checkbox(self, label: str, initial_value: bool, **_: Any) -> FakeHandle:
        return self._add("checkbox", label, value=initial_value)

    def add_dropdown(self, label: str, options: Any, **_: Any) -> FakeHandle:
        return self._add("dropdown", label, options=tuple(options), value=options[0])

    def add_command(self, label: str, **props: Any) -> FakeHandle:
        return self._add("command", label, **props)

    def command(self, hotkey: str) -> FakeHandle:
        """The command bound to ``hotkey``."""
        (found,) = [h for h in self.handles if h.kind == "command" and h.props["hotkey"] == hotkey]
        return found

    def add_modal(self, title: str, **_: Any) -> FakeHandle:
        return self._add("modal", title)


class Recorder:
    """A Canvas that keeps the latest of everything drawn (sentinel "empty" entries dropped)."""

    def __init__(self) -> None:
        self.nodes: dict[str, Any] = {}
        self.paints: dict[str, Any] = {}
        self.visible: dict[str, bool] = {}
        self.held: dict[str, bool] = {}
        self.stills: dict[str, dict[str, Any]] = {}  # still -> layer -> its segments or points
        self.still_group: dict[str, str] = {}
        self.shown_stills: dict[str, str] = {}  # group -> the still it shows
        self.still_instead: dict[str, tuple[str, ...]] = {}  # group -> layers it stands in for
        self.notes: list[tuple[str, str, int | None, bool]] = []
        self.downloads: list[tuple[int | None, str, bytes]] = []
        self.robot_pose: Any = None
        self.bounds: Any = None
        self.release_robot: Callable[[Any, int | None], None] | None = None

    def segments(self, name: str, seg: Any, paint: Any) -> None:
        self.nodes[name] = seg[seg[:, 0, 2] > -100] if seg.shape[0] else seg
        self.paints[name] = paint

    def points(self, name: str, xyz: Any, paint: Any, colors: Any = None) -> None:
        self.nodes[name] = xyz[xyz[:, 2] > -100]
        self.nodes[name + ".colors"] = np.asarray(paint.color if colors is None else colors)
        self.paints[name] = paint

    def mesh(self, name: str, vertices: Any, faces: Any, paint: Any) -> None:
        self.nodes[name] = faces
        self.paints[name] = paint

    def labels(self, name: str, texts: Any, xyz: Any) -> None:
        self.nodes[f"labels:{name}"] = list(zip(texts, np.asarray(xyz).tolist(), strict=True))

    def show(self, name: str, visible: bool) -> None:
        self.visible[name] = visible

    def hold(self, names: Any, held: bool) -> None:
        for name in names:
            self.held[name] = held

    def still(self, name: str, layers: Any, group: str = "") -> None:
        self.drop_stills([name])
        self.stills[name] = {
            k: data[data[..., 2].min(axis=-1) > -100] if data.ndim == 3 else data[data[:, 2] > -100]
            for k, (data, _paint) in layers.items()
        }
        self.still_group[name] = group

    def show_still(self, name: str | None, instead_of: Any = (), group: str = "") -> None:
        if name is not None:
            if name not in self.stills:
                raise KeyError(name)
            group = self.still_group[name]
        self.hold(self.still_instead.pop(group, ()), False)
        self.shown_stills.pop(group, None)
        if name is not None:
            self.shown_stills[group], self.still_instead[group] = name, tuple(instead_of)
            self.hold(instead_of, True)

    @property
    def still_shown(self) -> str | None:
        """The default group's still shown (the replayed epoch's)."""
        return self.shown_stills.get("")

    def drop_stills(self, names: Any = None) -> None:
        for name in list(self.stills) if names is None else names:
            group = self.still_group.pop(name, "")
            if self.shown_stills.get(group) == name:
                self.show_still(None, group=group)
            self.stills.pop(name, None)

    def frame(self, bounds: Any) -> None:
        self.bounds = bounds

    def add_robot(self, on_release: Callable[[Any, int | None], None]) -> None:
        self.release_robot = on_release

    def show_robot(self, pose: Any) -> None:
        self.robot_pose = pose

    def notify(self, title: str, body: str, client_id: int | None, error: bool) -> None:
        self.notes.append((title, body, client_id, error))

    def download(self, client_id: int | None, filename: str, content: bytes) -> None:
        self.downloads.append((client_id, filename, content))

    def snapshot(self, timeline: Any = (), seconds: float = 0.1) -> bytes:
        """What a scene file would hold: the layers' names and sizes, then each timeline frame's
        (a stand-in, not viser's); the frames are kept in ``timeline``."""
        self.timeline = list(timeline)
        now = sorted(
            (k, int(np.asarray(v).size)) for k, v in self.nodes.items() if k[:7] != "labels:"
        )
        frames = [sorted((k, int(np.asarray(v).size)) for k, v in f.items()) for f in self.timeline]
        return repr((now, seconds, frames)).encode()

    def count(self, name: str) -> int:
        return int(self.nodes[name].shape[0])

    def showing(self, name: str) -> int:
        """:meth:`count` of what the page shows for a layer: a shown still's, while one stands
        in for it."""
        for still in self.shown_stills.values():
            if name in self.still_instead.get(self.still_group[still], ()):
                return int(self.stills[still][name].shape[0]) if name in self.stills[still] else 0
        return self.count(name)


def run_now(
    fn: Callable[[], Any], label: str, client_id: int | None = None, key: str | None = None
) -> Future[Any]:
    """A ``post`` that runs the command at once, on the caller's thread."""
    future: Future[Any] = Future()
    future.set_result(fn())
    return future


def built(source: str | None = "room", **load: Any) -> tuple[Features, Recorder, FakeGui]:
    """Every feature on a :class:`Recorder` and a :class:`FakeGui`, with ``source`` loaded."""
    rec, gui = Recorder(), FakeGui()
    features = Features(rec)
    features.build(gui, run_now)
    if source is not None:
        features.files.load(source, **load)
    return features, rec, gui


def model_refuses(**params: object) -> str:
    """The model's own message for parameters it refuses (what the panel must show as is)."""
    from hecmap.model import HECKohonen

    try:
        HECKohonen(**params).validate()  # type: ignore[arg-type]
    except ValueError as exc:
        return str(exc)
    raise AssertionError(f"the model accepts {params}")


# --- probes of a real viser scene ---------------------------------------------------------------


def drawn(canvas: Any, name: str) -> int:
    """Primitives a :class:`app.canvas.ViserCanvas` layer shows (segments, points, triangles):
    0 when the layer is hidden or holds only viser's out-of-sight placeholder. While a still
    stands in for the layer (:meth:`~app.canvas.ViserCanvas.show_still`), the still's."""
    shown = canvas.shown_stills.values() if hasattr(canvas, "still_layers") else ()
    for still in shown:
        h = canvas.still_layers(still).get(name)
        if isinstance(h, viser.PointCloudHandle):
            return int(np.asarray(h.points).shape[0]) if h.visible else 0
        if h is not None:
            return int(np.asarray(h.faces).shape[0] // 2) if h.visible else 0
    h = canvas.handles.get(name)
    if h is None or not h.visible:
        return 0
    if name in canvas.lines:  # a line layer (a mesh of strips): its segments
        return int(canvas.lines[name].shape[0])
    if isinstance(h, viser.LineSegmentsHandle):
        pts = np.asarray(h.points)
        return 0 if pts.shape[0] == 1 and pts[0, 0, 2] < -100 else int(pts.shape[0])
    if isinstance(h, viser.PointCloudHandle):
        return int((np.asarray(h.points)[:, 2] > -100).sum())
    if isinstance(h, viser.MeshHandle):
        return int(np.asarray(h.faces).shape[0])
    return 0


class Notifications:
    """Every notification a canvas sends, recorded as ``(title, body, client_id, error)``."""

    def __init__(self, canvas: Any) -> None:
        self.sent: list[tuple[str, str, int | None, bool]] = []
        send = canvas.notify

        def notify(title: str, body: str, client_id: int | None, error: bool) -> None:
            self.sent.append((title, body, client_id, error))
            send(title, body, client_id, error)

        canvas.notify = notify

    @property
    def last(self) -> tuple[str, str, int | None, bool]:
        return self.sent[-1]

    def titled(self, title: str) -> list[str]:
        """The bodies of the notifications with this title."""
        return [body for t, body, _, _ in self.sent if t == title]

    def errors(self) -> list[str]:
        """``"title: body"`` of every error notification."""
        return [f"{t}: {body}" for t, body, _, error in self.sent if error]


def read_viser(content: bytes) -> tuple[float, list[tuple[float, dict[str, Any]]]]:
    """A ``.viser`` scene file read back: ``(duration s, [(time s, message), ...])``, array
    fields as flat numpy arrays.

    The format viser's serializer writes (``viser.infra._infra.StateSerializer.serialize``): an
    8-byte little-endian size, then zstd of [8-byte msgpack length, msgpack {durationSeconds,
    messages, binaryBufferLengths, ...}, the binary buffers, each 8-byte aligned]; an array field
    is a placeholder ``{"__binary_index": i, "dtype": ...}`` into those buffers.
    """
    import msgspec
    import zstandard

    size = int.from_bytes(content[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(content[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    doc = msgspec.msgpack.decode(inner[8 : 8 + n])
    buffers, at = [], 8 + n
    for length in doc["binaryBufferLengths"]:
        at += (8 - at % 8) % 8
        buffers.append(inner[at : at + length])
        at += length

    def resolve(value: Any) -> Any:
        if isinstance(value, dict):
            if "__binary_index" in value:
                return np.frombuffer(buffers[value["__binary_index"]], dtype=value["dtype"])
            return {k: resolve(v) for k, v in value.items()}
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return value

    return float(doc["durationSeconds"]), [(float(t), resolve(m)) for t, m in doc["messages"]]
