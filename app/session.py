"""What the inspector's features share, and how they hear about each other's changes.

Each feature (:mod:`app.features`) owns its state, its panel folder and its commands. What more
than one of them reads lives here, in one :class:`Session`: the loaded log (:class:`LoadedData`),
the current map (the model and its :class:`~hecmap.nodes.Nodes`), the confidence and the armed
scene click. A feature that changes one of these emits a :class:`Signal`; the features that
depend on it connect to that signal, so no feature reaches into another. (Only *Files* calls
other features, through their public commands: it hands the loaded log to *Training*, a
scan to *Localize*, a log to track to *Tracking*, and asks *Planning* for its polygons;
*Replay* pauses *Training* while it shows a past epoch, *Tracking* pauses it and shows the map
it learned through it, and *Keys* posts *Training*'s and *Tracking*'s commands.)

Only the worker thread (:mod:`app.worker`) runs commands, emits signals or reads a session, so
nothing here needs a lock. The GUI side sees the session only through a :data:`Post` callable.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Generic, Literal, Protocol, TypeVar

import numpy as np
import numpy.typing as npt

from app import draw, style
from app.upload import safe_display_name
from hecmap.nodes import Nodes

FloatArray = npt.NDArray[np.float64]
T = TypeVar("T")

__all__ = [
    "Canvas",
    "LoadedData",
    "MapChange",
    "Post",
    "Session",
    "Signal",
    "client_of",
    "one_batch",
    "show_text",
]


class Canvas(Protocol):
    """Where the features draw: the shared 3-D scene, named nodes, and messages to a tab.

    :class:`app.canvas.ViserCanvas` draws on a viser server; the unit tests record instead.
    """

    def segments(self, name: str, seg: npt.NDArray[np.float32], paint: style.Lines) -> None: ...
    def points(
        self, name: str, xyz: npt.NDArray[np.float32], paint: style.Dots, colors: Any = None
    ) -> None: ...
    def mesh(
        self,
        name: str,
        vertices: npt.NDArray[np.float32],
        faces: npt.NDArray[np.uint32],
        paint: style.Fill,
    ) -> None: ...
    def labels(self, name: str, texts: Sequence[str], xyz: npt.NDArray[np.float32]) -> None: ...
    def show(self, name: str, visible: bool) -> None: ...
    def hold(self, names: Sequence[str], held: bool) -> None: ...
    def still(
        self,
        name: str,
        layers: Mapping[str, tuple[npt.NDArray[np.float32], style.Lines | style.Dots]],
        group: str = "",
    ) -> None: ...
    def show_still(
        self, name: str | None, instead_of: Sequence[str] = (), group: str = ""
    ) -> None: ...
    def drop_stills(self, names: Sequence[str] | None = None) -> None: ...
    def frame(self, bounds: tuple[float, float, float, float]) -> None: ...
    def add_robot(self, on_release: Callable[[FloatArray, int | None], None]) -> None: ...
    def show_robot(self, pose: FloatArray) -> None: ...
    def notify(self, title: str, body: str, client_id: int | None, error: bool) -> None: ...
    def download(self, client_id: int | None, filename: str, content: bytes) -> None: ...
    def snapshot(
        self, timeline: Sequence[Mapping[str, Any]] = (), seconds: float = 0.1
    ) -> bytes: ...


class Post(Protocol):
    """Queue ``fn`` on the worker (see :meth:`app.worker.Worker.post`); errors become a
    notification to ``client_id``. Commands with the same ``key`` coalesce (latest wins)."""

    def __call__(
        self,
        fn: Callable[[], Any],
        label: str,
        client_id: int | None = None,
        key: str | None = None,
    ) -> Any: ...


class Signal(Generic[T]):
    """Callbacks run in the order they were connected, on the thread that emits."""

    def __init__(self) -> None:
        self._callbacks: list[Callable[[T], None]] = []

    def connect(self, callback: Callable[[T], None]) -> None:
        self._callbacks.append(callback)

    def emit(self, value: T) -> None:
        for callback in self._callbacks:
            callback(value)


@dataclass(frozen=True)
class MapChange:
    """What happened to the map: ``"cleared"`` (Reset: no map), ``"epoch"`` (one more epoch,
    redrawn; more may follow at once while ``playing``) or ``"settled"`` (no epoch is coming:
    training ended or paused, a map was loaded or updated). Followers catch up at once on
    ``"settled"`` and may defer work on ``"epoch"``."""

    kind: Literal["cleared", "epoch", "settled"]
    playing: bool = False


@dataclass
class LoadedData:
    """The log the map learns from, in world-frame metres.

    ``points (N, 2)``: every valid reading, plus those of the uploads added to the map
    (``uploaded_points`` of them, from ``uploads`` files); ``scan_poses (S, 3)``: the robot's
    pose at each scan; ``floor``: the bundled environment's floor plan, or None;
    ``bounds``: ``(xmin, ymin, xmax, ymax)`` of the points and the floor plan.
    """

    source: str = ""
    log: Any = None  # hecmap.log.SonarLog
    emulated: bool = False  # sonar emulated from a laser log
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    scan_poses: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    floor: Any = None  # hecmap.floorplan.FloorPlan
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)
    uploads: int = 0
    uploaded_points: int = 0
    explored: Any = None  # the space the log's beams swept (hecmap.explored), grown by uploads
    explored_pending: bool = False  # still being computed (app.background), or given up
    explored_note: str = ""  # why there is none, when computing it failed
    added_explored: Any = None  # the part of ``explored`` the uploads added
    returns: str = "axis"  # how ``points`` place the log's returns: "axis", "carved" (on their
    # arcs, hecmap.arcs: a wide-beam log's default) or "carving" (axis until the carving arrives)

    @property
    def robot_path(self) -> FloatArray:
        return self.scan_poses[:, :2]

    @property
    def drawn(self) -> slice:
        """Which of :attr:`points` the scene shows (all up to ``style.MAX_DRAWN_POINTS``)."""
        return draw.thinned(self.points.shape[0], style.MAX_DRAWN_POINTS)

    def describe(self) -> str:
        """The panel's source line:
        ``**room** · sonar · 2959 points · 188 scans · floor plan · returns carved``."""
        kind = "sonar emulated from laser" if self.emulated else getattr(self.log, "kind", "log")
        plan = "floor plan" if self.floor is not None else "no floor plan"
        n = self.uploads
        added = f" ({self.uploaded_points} from {n} upload{'s' if n > 1 else ''})" if n else ""
        shown = self.points[self.drawn].shape[0]
        if shown < self.points.shape[0]:
            added += f" ({shown} drawn)"
        returns = {"carved": " · returns carved", "carving": " · carving returns…"}
        explored = returns.get(self.returns, "")
        if self.explored_pending:
            explored += " · explored space: computing…"
        elif self.explored_note:
            explored += f" · no explored space ({self.explored_note})"
        return (
            f"**{safe_display_name(self.source)}** · {kind} · {self.points.shape[0]} points"
            f"{added} · {self.scan_poses.shape[0]} scans · {plan}{explored}"
        )


@dataclass(frozen=True)
class _Pick:
    hint: str
    on_click: Callable[[FloatArray, int | None], None]


class Session:
    """The state the features share and the signals they talk through (worker thread only).

    Attributes
    ----------
    canvas : Canvas
        The scene every feature draws on.
    data : LoadedData
        The loaded log (set by the *Files* feature).
    model : HECKohonen or None
        The model being trained (owned by the *Training* feature; others only read it).
    nodes : Nodes or None
        The current map: the nodes after the latest epoch; None before the first.
    confidence : float
        The contour probability of the ellipses and the path polygons (*Planning*'s slider).
    pick_mode : str or None
        What the next click on the floor does (``"start"``, ``"goal"``, ``"robot"``).
    """

    def __init__(self, canvas: Canvas) -> None:
        self.canvas = canvas
        self.data = LoadedData()
        self.model: Any = None
        self.nodes: Nodes | None = None
        self.confidence = 0.9
        self.pick_mode: str | None = None
        self.data_changed: Signal[LoadedData] = Signal()
        self.map_changed: Signal[MapChange] = Signal()
        self.confidence_changed: Signal[float] = Signal()
        self.pick_changed: Signal[str | None] = Signal()
        self.floor_clicked: Signal[FloatArray] = Signal()  # a click with nothing armed
        self.epoch_done: Signal[Any] = Signal()  # every epoch's EpochStats, drawn or not
        self.explored_changed: Signal[Any] = Signal()  # the log's explored space arrived
        self._picks: dict[str, _Pick] = {}
        self._tickers: list[Callable[[], float | None]] = []
        self.source_text: Any = None  # the panel's source line and pick hint, once built
        self.pick_text: Any = None

    @property
    def n_nodes(self) -> int:
        return 0 if self.nodes is None else self.nodes.n_nodes

    @property
    def fitted(self) -> bool:
        """Whether the model has learned something (true after its first epoch)."""
        return self.model is not None and getattr(self.model, "means_", None) is not None

    # -- the loaded log ------------------------------------------------------------------------
    def set_data(self, data: LoadedData) -> None:
        """Show ``data``: its points, the robot's path, the floor plan, the source line."""
        self.data = data
        c = self.canvas
        c.points("points", draw.lift(data.points[data.drawn], style.POINTS.z), style.POINTS)
        path = data.robot_path
        path = path[draw.thinned(path.shape[0], style.MAX_PATH_SEGMENTS)]
        if path.shape[0] and not np.array_equal(path[-1], data.robot_path[-1]):
            path = np.concatenate((path, data.robot_path[-1:]))  # it ends where the log ends
        c.segments("robot_path", draw.polyline_segments(path, style.ROBOT_PATH.z), style.ROBOT_PATH)
        if data.floor is not None:
            c.segments(
                "walls", draw.wall_segments(data.floor.segments(), style.WALLS.z), style.WALLS
            )
        else:
            c.segments("walls", draw.EMPTY_SEGMENTS, style.WALLS)
            c.show("walls", False)
        c.segments(
            "explored", draw.region_segments(data.explored, style.EXPLORED.z), style.EXPLORED
        )
        show_text(self.source_text, data.describe())
        self.data_changed.emit(data)

    def set_explored(self, region: Any, note: str = "") -> None:
        """The log's explored space has arrived (computed after the log was shown): draw it and
        tell the followers (planning replans inside it). ``note``: why ``region`` is None."""
        self.data = replace(self.data, explored=region, explored_pending=False, explored_note=note)
        self.canvas.segments(
            "explored", draw.region_segments(region, style.EXPLORED.z), style.EXPLORED
        )
        show_text(self.source_text, self.data.describe())
        self.explored_changed.emit(region)

    # -- the armed scene click -----------------------------------------------------------------
    def add_pick(
        self, mode: str, hint: str, on_click: Callable[[FloatArray, int | None], None]
    ) -> None:
        """Let :meth:`pick` arm ``mode``: ``hint`` shows under the panel, ``on_click(xy, client)``
        runs on the next click on the floor."""
        self._picks[mode] = _Pick(hint, on_click)

    def pick(self, mode: str | None) -> None:
        """Arm the next click on the floor for ``mode`` (None: a click does nothing)."""
        if mode is not None and mode not in self._picks:
            raise ValueError(f"unknown pick mode {mode!r}")
        self.pick_mode = mode
        show_text(self.pick_text, "" if mode is None else self._picks[mode].hint)
        self.pick_changed.emit(mode)

    def click(self, xy: npt.ArrayLike, client_id: int | None = None) -> None:
        """A click on the floor at ``xy``: runs what the armed mode does; with nothing armed,
        emits :attr:`floor_clicked` (the node inspector selects the node there)."""
        armed = self._picks.get(self.pick_mode) if self.pick_mode is not None else None
        at = np.asarray(xy, dtype=np.float64).reshape(2)
        if armed is not None:
            armed.on_click(at, client_id)
        else:
            self.floor_clicked.emit(at)

    # -- time ----------------------------------------------------------------------------------
    def add_ticker(self, tick: Callable[[], float | None]) -> None:
        """Call ``tick()`` whenever the worker is idle; it returns the seconds until it wants to
        run again (None: not until a command has run)."""
        self._tickers.append(tick)

    def tick(self) -> float | None:
        """The worker's idle hook: every ticker in turn; the soonest wait they ask for."""
        waits = [w for w in (tick() for tick in self._tickers) if w is not None]
        return min(waits) if waits else None


def one_batch(canvas: Canvas) -> contextlib.AbstractContextManager[None]:
    """Group every scene and panel message sent inside it into one window for the page.

    Each canvas call is atomic on its own, so one command's layers and texts would reach the
    page in several windows, and the page (software WebGL in headless chromium) renders a frame
    of ~200 ms between two of them: the rest then waits for it. In one window they are applied
    together, before the next frame. (A canvas without a viser ``server``: no grouping.)
    """
    server = getattr(canvas, "server", None)
    return server.atomic() if server is not None else contextlib.nullcontext()


def show_text(handle: Any, value: str) -> None:
    """Set a markdown handle's text, sending nothing when it is unchanged (or not built)."""
    if handle is not None and handle.content != value:
        handle.content = value


def client_of(event: Any) -> int | None:
    """The id of the tab a GUI event came from (None for server-side events)."""
    return getattr(event, "client_id", None)
