"""Soak the inspector: 5 websocket clients at once, then a 20 MB upload under load (issue 8).

A real :class:`app.server.Inspector` runs in this process on 127.0.0.1 (a free port). Five clients
speak viser's own websocket protocol (msgpack messages in, zstd-framed msgpack out, the subprotocol
``viser-v<version>``), the way the browser bundle does, and for ``seconds`` they:

- **slider**: drag the confidence slider back and forth (an update every 20 ms);
- **trainer**: press Step, and now and then Play / Pause, change the speed;
- **planner**: press "Pick start & goal" and click a start and a goal on the floor;
- **localizer**: drag the robot marker to a free-space pose and release it (localize);
- **viewer**: toggle view checkboxes, change the robot radius and the guess offset.

Afterwards every client must hold the same panel state (each client's copy is rebuilt from the
messages it received, plus what it sent itself), equal to the server's; no exception may have been
raised in the server (worker errors, unexpected tracebacks on stderr, asyncio task failures); and
memory (RSS) at the end must be within 10 % of memory after the first sixth of the run.

Then, with training playing at 30 epochs/s and one client watching the epoch counter, another
client uploads a 20 MB file (under the 20 MiB limit, so it is transferred and parsed; its last line
is bad, so it is rejected and the map must stay as it was). The watcher's epoch rate during the
upload is compared with the rate before it. The inspector parses uploads in a process of its own
(:class:`app.upload.UploadParser`), so the parse does not hold the server's GIL; that process's
memory is reported apart (it is not in this process's RSS).

``python -m benchmarks.bench_soak [--quick]``: 60 s of soak (15 s with ``--quick``). The test suite
runs a shorter version (``tests/test_app_soak.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import io
import math
import multiprocessing
import os
import re
import threading
import time
import uuid
from collections import Counter
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks._common import Table, main_for

#: ``python -m benchmarks --quick`` skips this module (a soak is wall time by design);
#: ``--only soak`` runs it.
IN_QUICK_SUITE = False

UPLOAD_PART = 512 * 1024  # bytes per FileTransferPart, as viser's browser client sends them
EPOCH_RE = re.compile(r"Epoch\s+(\d+)")


def rss_bytes(pid: int | str = "self") -> int:
    """Resident set size of a process (this one by default; Linux ``/proc``), in bytes."""
    with open(f"/proc/{pid}/statm", encoding="ascii") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


# --- a minimal viser websocket client -----------------------------------------------------------


class Client:
    """One websocket client: sends viser messages, mirrors the GUI state it is told about."""

    def __init__(self, name: str, url: str) -> None:
        self.name = name
        self.url = url
        self.gui: dict[str, dict[str, Any]] = {}  # uuid -> props
        self.frames = 0
        self.bytes = 0
        self.messages: Counter[str] = Counter()
        self.epochs: list[tuple[float, int]] = []  # (arrival time, epoch shown) of status updates
        self.notifications: list[str] = []
        self.acks: list[tuple[float, int, int]] = []  # (time, transferred, total) upload acks
        self.sent: Counter[str] = Counter()
        self.status_uuid: str | None = None
        self._ws: Any = None
        self._reader: asyncio.Task[None] | None = None

    async def connect(self) -> None:
        import viser
        from websockets.asyncio.client import connect

        self._ws = await connect(
            self.url,
            subprotocols=[f"viser-v{viser.__version__}"],  # type: ignore[list-item]
            max_size=None,
            open_timeout=20,
        )
        self._reader = asyncio.create_task(self._read())
        from viser import _messages as m

        await self.send(
            m.ViewerCameraMessage(
                wxyz=(1.0, 0.0, 0.0, 0.0),
                position=(0.0, 0.0, 10.0),
                fov=1.0,
                near=0.01,
                far=1000.0,
                image_height=720,
                image_width=1280,
                look_at=(0.0, 0.0, 0.0),
                up_direction=(0.0, 0.0, 1.0),
            )
        )

    async def close(self) -> None:
        if self._ws is not None:
            await self._ws.close()
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._reader

    async def send(self, message: Any) -> None:
        import msgspec

        await self._ws.send(msgspec.msgpack.encode(message.as_serializable_dict()))
        self.sent[type(message).__name__] += 1

    async def set_value(self, gui_uuid: str, value: Any) -> None:
        """Change a widget's value as the browser does (and keep the local copy in step)."""
        from viser import _messages as m

        self.gui.setdefault(gui_uuid, {})["value"] = value
        await self.send(m.GuiUpdateMessage(gui_uuid, {"value": value}))

    async def _read(self) -> None:
        import msgspec
        import zstandard

        dctx = zstandard.ZstdDecompressor()
        async for raw in self._ws:
            now = time.perf_counter()
            self.frames += 1
            self.bytes += len(raw)
            size = int.from_bytes(raw[:8], "little")
            csize = int.from_bytes(raw[8:16], "little")
            inner = msgspec.msgpack.decode(dctx.decompress(raw[16 : 16 + csize], size))
            for msg in inner["messages"]:
                self._apply(msg, now)

    def _apply(self, msg: dict[str, Any], now: float) -> None:
        kind = msg.get("type", "")
        self.messages[kind] += 1
        if kind == "GuiUpdateMessage":
            self.gui.setdefault(msg["uuid"], {}).update(msg["updates"])
            if msg["uuid"] == self.status_uuid and "_markdown" in msg["updates"]:
                self._epoch(msg["updates"]["_markdown"], now)
        elif kind == "GuiRemoveMessage":
            self.gui.pop(msg["uuid"], None)
        elif kind.startswith("Gui") and "uuid" in msg and "props" in msg:
            props = dict(msg["props"])
            if "value" in msg:
                props["value"] = msg["value"]
            self.gui.setdefault(msg["uuid"], {}).update(props)
        elif kind == "FileTransferPartAck":
            self.acks.append((now, int(msg["transferred_bytes"]), int(msg["total_bytes"])))
        elif kind in ("NotificationShowMessage", "NotificationUpdateMessage"):
            props = msg.get("props", {})
            self.notifications.append(f"{props.get('title', '')}: {props.get('body', '')}")

    def _epoch(self, content: str, now: float) -> None:
        found = EPOCH_RE.search(str(content))
        if found:
            self.epochs.append((now, int(found.group(1))))

    def values(self, uuids: list[str]) -> dict[str, Any]:
        """The ``value`` / ``content`` of the given widgets as this client sees them."""
        out = {}
        for u in uuids:
            props = self.gui.get(u, {})
            out[u] = props.get("value", props.get("_markdown"))  # markdown travels as _markdown
        return out


# --- the soak -----------------------------------------------------------------------------------


@dataclass
class SoakResult:
    """What one soak measured (see the module docstring)."""

    seconds: float
    clients: int
    actions: dict[str, int]
    frames: dict[str, int]
    server_errors: list[str]
    worker_alive: bool
    same_state: bool
    state_diffs: list[str]
    rss_warm: int
    rss_end: int
    rate_before: float = math.nan  # epochs/s a watcher sees while training plays, no upload
    gap_before: float = math.nan  # longest time (s) without an epoch update in that window
    uploads: list[dict[str, Any]] = field(default_factory=list)  # one per upload phase
    map_unchanged: bool = False
    parser_rss: int = 0  # bytes resident in the upload parser process(es) after the uploads
    notes: list[str] = field(default_factory=list)

    @property
    def rss_growth(self) -> float:
        return self.rss_end / self.rss_warm - 1.0


class _Loop:
    """An asyncio loop on a background thread, for the clients."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.errors: list[str] = []
        self.loop.set_exception_handler(lambda _, ctx: self.errors.append(str(ctx.get("message"))))
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    def run(self, coro: Awaitable[Any], timeout: float) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)  # type: ignore[arg-type]

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


async def _gather(*coros: Awaitable[Any]) -> list[Any]:
    return list(await asyncio.gather(*coros, return_exceptions=True))


def _uuid(handle: Any) -> str:
    return str(handle._impl.uuid)


def _free_poses(app: Any, n: int, seed: int) -> np.ndarray:
    """``n`` poses in free space (floor plan) or near the log's poses."""
    rng = np.random.default_rng(seed)
    data = app.features.session.data
    if data.floor is not None:
        from shapely.geometry import Point

        xmin, ymin, xmax, ymax = data.floor.bounds
        out = []
        free = data.floor.free.buffer(-0.3)
        while len(out) < n:
            x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
            if free.contains(Point(x, y)):
                out.append((x, y, rng.uniform(-math.pi, math.pi)))
        return np.asarray(out)
    poses = np.asarray(data.scan_poses)
    return poses[rng.integers(0, len(poses), n)]


async def _every(period: float, until: float, action: Callable[[int], Awaitable[None]]) -> int:
    i = 0
    while time.perf_counter() < until:
        await action(i)
        i += 1
        await asyncio.sleep(period)
    return i


async def _drive(app: Any, clients: list[Client], seconds: float, poses: np.ndarray) -> Counter:
    import viser.transforms as tf
    from viser import _messages as m

    f = app.features
    until = time.perf_counter() + seconds
    actions: Counter[str] = Counter()
    slider, trainer, planner, localizer, viewer = clients
    conf = _uuid(f.planning.confidence)

    async def drag(i: int) -> None:
        await slider.set_value(conf, round(0.5 + 0.49 * abs(math.sin(i / 25.0)), 2))
        actions["slider moves"] += 1

    async def train(i: int) -> None:
        what = "Step" if i % 10 else ("Play" if (i // 10) % 2 == 0 else "Pause")
        await trainer.send(m.GuiUpdateMessage(_uuid(f.training.controls), {"value": what}))
        if i % 15 == 7:
            await trainer.set_value(_uuid(f.training.speed), float(10 + (i % 50)))
        actions[f"training: {what}"] += 1

    async def plan(i: int) -> None:
        a, b = poses[i % len(poses)], poses[(i + 3) % len(poses)]
        await planner.send(m.GuiUpdateMessage(_uuid(f.planning.pick_plan), {"value": True}))
        await asyncio.sleep(0.05)
        for p in (a, b):
            await planner.send(
                m.ScenePointerMessage(
                    event_type="click",
                    ray_origin=(float(p[0]), float(p[1]), 10.0),
                    ray_direction=(0.0, 0.0, -1.0),
                    screen_pos=((0.5, 0.5),),
                    modifier=None,
                )
            )
            await asyncio.sleep(0.05)
        actions["plans"] += 1

    async def localize(i: int) -> None:
        p = poses[(i * 7 + 1) % len(poses)]
        name = app.canvas.robot.name
        wxyz = tuple(float(q) for q in tf.SO3.from_z_radians(float(p[2])).wxyz)
        await localizer.send(m.TransformControlsDragStartMessage(name))
        await localizer.send(
            m.TransformControlsUpdateMessage(name, wxyz, (float(p[0]), float(p[1]), 0.0))
        )
        await localizer.send(m.TransformControlsDragEndMessage(name))
        actions["localizations"] += 1

    async def view(i: int) -> None:
        shown = f.view.shown
        boxes = [shown["points"], shown["ellipses"], shown["polygons"], f.view.color_nodes]
        box = boxes[i % len(boxes)]
        await viewer.set_value(_uuid(box), bool((i // len(boxes)) % 2))
        if i % 5 == 0:
            await viewer.set_value(_uuid(f.planning.radius), round(0.05 * (i % 4), 2))
            await viewer.set_value(_uuid(f.localize.offset_xy), round(0.1 + 0.05 * (i % 6), 2))
        actions["view changes"] += 1

    await asyncio.gather(
        _every(0.02, until, drag),
        _every(0.1, until, train),
        _every(0.5, until, plan),
        _every(0.7, until, localize),
        _every(0.3, until, view),
    )
    return actions


async def _settle(app: Any, clients: list[Client]) -> None:
    """Pause training, let the last commands and broadcasts drain."""
    from viser import _messages as m

    training = app.features.training
    await clients[1].send(m.GuiUpdateMessage(_uuid(training.controls), {"value": "Pause"}))
    for _ in range(100):
        await asyncio.sleep(0.1)
        if app.worker.pending() == 0 and not training.state.playing:
            break
    await asyncio.sleep(1.5)


def _compare(app: Any, clients: list[Client]) -> tuple[bool, list[str]]:
    """Do all clients show the server's panel (texts, slider, checkboxes, numbers)?"""
    f = app.features
    texts = {
        "source": f.session.source_text,
        "status": f.training.status,
        "training_hint": f.training.hint,
        "map": f.planning.map_text,
        "relaxed": f.planning.relaxed_text,
        "plan": f.planning.plan_text,
        "pick": f.session.pick_text,
        "localize": f.localize.text,
    }
    widgets = {
        **{f"text:{k}": h for k, h in texts.items()},
        "confidence": f.planning.confidence,
        "speed": f.training.speed,
        "radius": f.planning.radius,
        "offset_xy": f.localize.offset_xy,
        "show_points": f.view.shown["points"],
        "show_ellipses": f.view.shown["ellipses"],
        "show_polygons": f.view.shown["polygons"],
        "color_nodes": f.view.color_nodes,
        "progress": f.training.progress,
    }
    diffs = []
    for label, handle in widgets.items():
        u = _uuid(handle)
        server = handle.content if label.startswith("text:") else handle.value
        for c in clients:
            seen = c.values([u])[u]
            same = (
                math.isclose(float(seen), float(server), rel_tol=1e-9, abs_tol=1e-9)
                if isinstance(server, (int, float))
                and not isinstance(server, bool)
                and isinstance(seen, (int, float))
                else seen == server
            )
            if not same:
                diffs.append(f"{c.name} shows {label} = {seen!r}, server has {server!r}")
    return not diffs, diffs


def _bad_upload(size: int) -> bytes:
    """A ``size``-byte point file whose last line is not a point: parsed in full, then refused."""
    rng = np.random.default_rng(11)
    rows = rng.uniform(0.0, 8.0, size=(size // 14 + 1, 2))  # "x.xxxx y.yyyy\n": 14 bytes
    body = (("%.4f %.4f\n" * len(rows)) % tuple(rows.ravel().tolist())).encode()
    tail = b"this is not a point\n"
    return body[: size - len(tail)] + tail


async def _upload(client: Client, upload_uuid: str, name: str, content: bytes) -> None:
    from viser import _messages as m

    transfer = str(uuid.uuid4())
    parts = max(1, math.ceil(len(content) / UPLOAD_PART))
    await client.send(
        m.FileTransferStartUpload(upload_uuid, transfer, name, "text/plain", parts, len(content))
    )
    for i in range(parts):
        chunk = content[i * UPLOAD_PART : (i + 1) * UPLOAD_PART]
        await client.send(m.FileTransferPart(upload_uuid, transfer, i, chunk))
        await asyncio.sleep(0)  # let the reader and the server breathe, as a browser would


def _rate(epochs: list[tuple[float, int]], t0: float, t1: float) -> tuple[float, float]:
    """Epochs per second shown over [t0, t1], and the longest time without an update (s).

    The epoch shown at a time is the last one received by then, so short windows count the
    epochs that advanced inside them (0 when nothing arrived).
    """
    if t1 <= t0:
        return 0.0, 0.0
    ts = np.array([t for t, _ in epochs])
    es = np.array([e for _, e in epochs])

    def shown(t: float) -> int:
        i = int(np.searchsorted(ts, t, side="right")) - 1
        return int(es[i]) if i >= 0 else 0

    inside = ts[(ts >= t0) & (ts <= t1)]
    gaps = np.diff(np.concatenate(([t0], inside, [t1])))
    return (shown(t1) - shown(t0)) / (t1 - t0), float(gaps.max())


def soak(seconds: float = 60.0, upload_mb: float = 20.0, source: str = "room") -> SoakResult:
    """Run the soak and the upload-under-load measurement; see the module docstring."""
    from app.server import Inspector
    from benchmarks._browser import free_port
    from hecmap.errors import USER_ERRORS

    stderr = io.StringIO()
    loop = _Loop()
    port = free_port()
    with contextlib.redirect_stderr(stderr):
        app = Inspector(source, host="127.0.0.1", port=port)
    unexpected: list[str] = []
    original = app._on_error

    def on_error(exc: BaseException, cmd: Any) -> None:
        if not isinstance(exc, USER_ERRORS):
            unexpected.append(f"{type(exc).__name__}: {exc}")
        original(exc, cmd)

    app.worker._on_error = on_error
    refusals: list[str] = []  # what the user was told failed: commands and rejected uploads
    notify = app.canvas.notify

    def counting(title: str, body: str, client_id: int | None, error: bool) -> None:
        if title.endswith(" failed") or title == "Upload rejected":
            refusals.append(f"{title}: {body}")
        notify(title, body, client_id, error)

    app.canvas.notify = counting
    names = ["slider", "trainer", "planner", "localizer", "viewer"]
    clients = [Client(n, f"ws://127.0.0.1:{port}") for n in names]
    status = _uuid(app.features.training.status)
    for c in clients:
        c.status_uuid = status
    try:
        with contextlib.redirect_stderr(stderr):
            loop.run(_gather(*(c.connect() for c in clients)), 60)
            time.sleep(1.0)
            poses = _free_poses(app, 40, seed=5)
            warm_part = seconds / 6.0
            loop.run(_drive(app, clients, warm_part, poses), warm_part + 60)
            gc.collect()
            rss_warm = rss_bytes()
            actions = loop.run(_drive(app, clients, seconds - warm_part, poses), seconds + 60)
            loop.run(_settle(app, clients), 60)
            gc.collect()
            rss_end = rss_bytes()
            same, diffs = _compare(app, clients)
            result = SoakResult(
                seconds=seconds,
                clients=len(clients),
                actions=dict(actions),
                frames={c.name: c.frames for c in clients},
                server_errors=[],
                worker_alive=app.worker.alive,
                same_state=same,
                state_diffs=diffs,
                rss_warm=rss_warm,
                rss_end=rss_end,
            )
            _measure_upload(app, clients, loop, result, upload_mb)
    finally:
        with contextlib.redirect_stderr(stderr):
            loop.run(_gather(*(c.close() for c in clients)), 30)
            app.close()
            loop.close()
    log = stderr.getvalue()
    result.server_errors = unexpected + loop.errors
    if "Traceback" in log:
        result.server_errors.append("traceback on stderr: " + log[log.index("Traceback") :][:2000])
    result.notes.append(f"user-facing errors shown as notifications: {len(refusals)}")
    return result


def _measure_upload(
    app: Any, clients: list[Client], loop: _Loop, result: SoakResult, upload_mb: float
) -> None:
    """Epoch rate a watcher sees while training plays: alone, then during two uploads.

    1. an oversized file (21 MiB, over the 20 MiB limit): refused when its size is announced;
    2. a ``upload_mb`` MB point file whose last line is bad: transferred, parsed, rejected.
    Each upload is split into its transfer (until the server acknowledged the last part) and
    the rest (parse, until the rejection notification arrives).
    """
    from viser import _messages as m

    from app.upload import MAX_UPLOAD_BYTES

    f = app.features
    watcher, uploader = clients[0], clients[4]
    points_before = app.worker.call(lambda: len(f.session.data.points))
    files = [  # made up front, so the clients' event loop stays free during the measurement
        ("oversized.txt", b"0 0\n" * ((MAX_UPLOAD_BYTES + (1 << 20)) // 4)),
        ("big-bad-points.txt", _bad_upload(int(upload_mb * 1e6))),
    ]

    async def one(name: str, content: bytes) -> dict[str, Any]:
        n_notes, n_acks = len(uploader.notifications), len(uploader.acks)
        t1 = time.perf_counter()
        await _upload(uploader, _uuid(f.files.upload_button), name, content)
        sent = time.perf_counter()
        t_ack = math.nan
        for _ in range(1200):  # until the refusal / rejection arrives (60 s at most)
            acks = uploader.acks[n_acks:]
            if acks and acks[-1][1] >= acks[-1][2] and math.isnan(t_ack):
                t_ack = acks[-1][0]
            if len(uploader.notifications) > n_notes:
                break
            await asyncio.sleep(0.05)
        t2 = time.perf_counter()
        note = " / ".join(uploader.notifications[n_notes:])
        transfer_end = t_ack if not math.isnan(t_ack) else sent
        rate_all, gap_all = _rate(watcher.epochs, t1, t2)
        rate_xfer, gap_xfer = _rate(watcher.epochs, t1, min(transfer_end, t2))
        rate_rest, gap_rest = _rate(watcher.epochs, min(transfer_end, t2), t2)
        await asyncio.sleep(1.0)
        return {
            "file": name,
            "MB": len(content) / 1e6,
            "seconds": t2 - t1,
            "transfer s": transfer_end - t1,
            "epochs/s": rate_all,
            "epochs/s in transfer": rate_xfer,
            "epochs/s after transfer": rate_rest,
            "max gap s": gap_all,
            "max gap in transfer s": gap_xfer,
            "max gap after transfer s": gap_rest,
            "refused": ("refused" in note.lower() or "rejected" in note.lower()),
            "notification": note[:160],
        }

    async def run() -> tuple[float, float, list[dict[str, Any]]]:
        # A long training run to watch (through the worker, as the Reset button does).
        app.worker.call(lambda: f.training.reset({"epochs": 10_000}), timeout=60)
        await watcher.set_value(_uuid(f.training.speed), 30.0)
        await watcher.send(m.GuiUpdateMessage(_uuid(f.training.controls), {"value": "Play"}))
        await asyncio.sleep(1.0)
        t0 = time.perf_counter()
        await asyncio.sleep(3.0)
        before, gap_before = _rate(watcher.epochs, t0, time.perf_counter())
        phases = [await one(name, content) for name, content in files]
        await watcher.send(m.GuiUpdateMessage(_uuid(f.training.controls), {"value": "Pause"}))
        await asyncio.sleep(0.5)
        return before, gap_before, phases

    result.rate_before, result.gap_before, result.uploads = loop.run(run(), 300)
    # The inspector parses uploads in a child process; its memory is not in this one's RSS.
    result.parser_rss = sum(rss_bytes(p.pid) for p in multiprocessing.active_children())
    # Reset + Play retrained the map, but the rejected uploads must not have been merged into it.
    result.map_unchanged = app.worker.call(lambda: len(f.session.data.points)) == points_before


def run(quick: bool, data: Path) -> list[Table]:
    seconds = 15.0 if quick else 60.0
    r = soak(seconds=seconds)
    t = Table(
        f"Soak: 5 websocket clients for {seconds:.0f} s, then a 20 MB upload while training plays",
        ["measure", "value", "target"],
    )
    t.add("clients", r.clients, "5")
    for k, v in sorted(r.actions.items()):
        t.add(f"actions: {k}", v, "")
    t.add("frames received (min over clients)", min(r.frames.values()), "")
    t.add("server exceptions", len(r.server_errors), "0")
    t.add("worker alive", r.worker_alive, "True")
    t.add("all clients show the server's panel", r.same_state, "True")
    t.add("RSS after first sixth (MB)", r.rss_warm / 1e6, "")
    t.add("RSS at end (MB)", r.rss_end / 1e6, "")
    t.add("RSS growth", f"{100 * r.rss_growth:+.1f}%", "within ±10%")
    t.add(
        "bad uploads refused, map kept",
        r.map_unchanged and all(u["refused"] for u in r.uploads),
        "True",
    )
    t.add("epochs/s shown while training plays at 30/s, no upload", r.rate_before, "")
    t.add("longest gap between epoch updates then (s)", f"{r.gap_before:.2f}", "")

    def per_s(rate: float, window: float) -> str:  # a rate over less than 0.5 s says nothing
        return f"{rate:.1f}" if window >= 0.5 else f"n/a ({window:.2f} s)"

    for u in r.uploads:
        f = f"{u['file']} ({u['MB']:.1f} MB)"
        xfer, rest = u["transfer s"], u["seconds"] - u["transfer s"]
        t.add(
            f"{f}: seconds until refused (transfer)",
            f"{u['seconds']:.1f} ({u['transfer s']:.1f})",
            "",
        )
        t.add(
            f"{f}: epochs/s / longest gap (s), first part sent to refusal",
            f"{per_s(u['epochs/s'], u['seconds'])} / {u['max gap s']:.2f}",
            ">= 80% of no-upload rate / < 0.5",
        )
        t.add(
            f"{f}: epochs/s during transfer / after",
            f"{per_s(u['epochs/s in transfer'], xfer)} / "
            f"{per_s(u['epochs/s after transfer'], rest)}",
            ">= 80% of no-upload rate",
        )
        t.add(
            f"{f}: longest gap between epoch updates, transfer / after (s)",
            f"{u['max gap in transfer s']:.2f} / {u['max gap after transfer s']:.2f}",
            "< 0.5",
        )
    t.add("RSS of the upload parser process after the uploads (MB)", r.parser_rss / 1e6, "")
    t.notes += r.state_diffs[:5] + r.server_errors[:5] + r.notes
    return [t]


if __name__ == "__main__":
    main_for(run)
