"""Uploads: a browser's file, checked, written once to a private file, parsed in its own process.

Parsing 20 MB of text is seconds of pure-Python work that holds the GIL; on a thread of the
server it would freeze the page for every client. So the inspector hands each upload to an
:class:`UploadParser`: one spawned worker process (created on the first upload, or when one is
announced) that runs :func:`parse_file`, a pure top-level function, and sends back a picklable
:class:`ParseOutcome` with plain numpy arrays. The server process only writes the bytes to a
private temporary file (the one copy it makes) and, later, applies the result on the app's
worker thread, which stays the only owner of the model.

The library's errors do not cross a process boundary (``LogFormatError`` and ``MapFileError``
take ``(path, message)`` in ``__init__`` and cannot be unpickled), so :func:`parse_file` never
raises: a bad file comes back as ``ParseOutcome(message=...)`` naming the user's file, and a bug
in a parser as ``ParseOutcome(message=..., bug=<traceback>)``.

Nothing here imports viser; the child process imports this module, ``hecmap`` and (as every
``multiprocessing`` spawn does) the main module of the program, which must therefore keep its
work under ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import re
import shutil
import signal
import tempfile
import threading
import traceback
import unicodedata
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hecmap.io import SUFFIXES, ReadLimits

FloatArray = npt.NDArray[np.float64]

#: Uploads larger than this are refused (stated on the upload button).
MAX_UPLOAD_BYTES = 20 * 1024 * 1024

__all__ = [
    "ACTIONS",
    "MAX_UPLOAD_BYTES",
    "PARSER_MEMORY",
    "PARSER_SECONDS",
    "UPLOAD_LIMITS",
    "WHOLE_LOG_ACTIONS",
    "ChildProcess",
    "ParseOutcome",
    "ParsedUpload",
    "UploadParser",
    "check_upload",
    "parse_file",
    "parse_upload",
    "safe_display_name",
]

#: What an upload can be used for (the "Upload does" dropdown).
ACTIONS = (
    "add to map",
    "localize this scan",
    "train a new map from this log",
    "track this log through the map",
)
#: The actions that need the whole log (its poses and times, not only its points).
WHOLE_LOG_ACTIONS = ("train a new map from this log", "track this log through the map")

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")
#: The suffixes the library's log readers claim, plus gzip's (``hecmap.io.SUFFIXES``).
_ALLOWED_SUFFIXES = SUFFIXES
#: Errors a loader raises for a bad file (the library's ``LogFormatError`` is a ``ValueError``).
_FILE_ERRORS = (ValueError, OSError, EOFError, KeyError, IndexError)
#: Address space the parser process may use beyond what it holds when idle (bytes): a file that
#: needs more gets a MemoryError in the parser, never the server's memory.
PARSER_MEMORY = 1536 * 1024 * 1024
#: What one upload may hold once inflated: stricter than the library's default (512 MB, 40
#: million readings), and enough for the largest real log used here (fr079: 9.5 MB, 1.7 million).
UPLOAD_LIMITS = ReadLimits(max_bytes=32 * 1024 * 1024, max_readings=2_000_000)
#: Wall time one parse may take (seconds); a slower one is killed and the upload refused.
PARSER_SECONDS = 60.0


def safe_display_name(name: str) -> str:
    """A browser-given file name made harmless for messages and temporary files.

    Drops any directory part (``../``, ``C:\\``), control and non-ASCII characters, and anything
    but letters, digits, ``.``, ``_`` and ``-``; never empty, never hidden, at most 80 characters.
    """
    base = re.split(r"[\\/]", str(name))[-1]
    base = unicodedata.normalize("NFKD", base).encode("ascii", "ignore").decode("ascii")
    base = "".join(c for c in base if c.isprintable())
    base = _SAFE.sub("_", base).strip("._") or "upload"
    return base[-80:]


@dataclass(frozen=True, eq=False)
class ParsedUpload:
    """An uploaded file, parsed by the library.

    ``points (M, 2)``: the world points of its valid readings (``action == "add to map"``),
    carved on their arcs for a wide-beam log (:func:`hecmap.arcs.training_points`), its axis
    points then ``axis_points`` (for a map of axis returns);
    ``scan``: a :class:`hecmap.log.Scan` (``action == "localize this scan"``), with its readings
    as ``log`` when they have beams (a map of carved returns carves them);
    ``log``: the whole :class:`hecmap.log.SonarLog` (``"train a new map from this log"``,
    ``"track this log through the map"``).
    """

    name: str
    action: str
    points: FloatArray | None = None
    axis_points: FloatArray | None = None  # the same readings on their beam axes, when carved
    scan: Any = None
    log: Any = None
    explored: Any = None  # the space the upload's beams swept (None for point files)
    emulated: bool = False  # ``log`` is sonar emulated from the uploaded laser log


@dataclass(frozen=True, eq=False)
class ParseOutcome:
    """What :func:`parse_file` sends back: the parsed upload, or why there is none.

    ``message`` (when ``parsed`` is None) names the user's file and the fault, never the
    temporary path; ``bug`` is a traceback when a parser failed in a way a file should not cause.
    """

    parsed: ParsedUpload | None
    message: str = ""
    bug: str = ""


def check_upload(name: str, size: int, action: str) -> str:
    """Refuse an upload before any work: empty, over :data:`MAX_UPLOAD_BYTES`, unknown action.

    Returns the safe display name; raises ``ValueError`` naming it.
    """
    display = safe_display_name(name)
    if size == 0:
        raise ValueError(f"{display}: empty file")
    if size > MAX_UPLOAD_BYTES:
        raise ValueError(
            f"{display}: {size / 1e6:.1f} MB is over the "
            f"{MAX_UPLOAD_BYTES // (1024 * 1024)} MB upload limit"
        )
    if action not in ACTIONS:
        raise ValueError(f"unknown upload action {action!r}")
    return display


def _write_private(display: str, content: bytes) -> Path:
    """Write ``content`` once into a fresh private directory (mode 0700, from ``mkdtemp``) as a
    file of mode 0600, under a name of our own making.

    Only the sanitized, known suffix of the user's name survives (the loaders sniff formats from
    it). Returns the file; the caller removes its parent directory.
    """
    suffixes = "".join(s for s in Path(display).suffixes[-2:] if s.lower() in _ALLOWED_SUFFIXES)
    tmp = Path(tempfile.mkdtemp(prefix="hecmap-upload-"))
    path = tmp / f"upload{suffixes.lower()}"
    try:
        fd = os.open(
            path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o600
        )
        with os.fdopen(fd, "wb") as fh:
            fh.write(content)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def parse_file(
    path: str, display: str, action: str, emulate: bool = False, surfaces: Any = None
) -> ParseOutcome:
    """Parse the private upload file ``path`` with the library's loaders; never raises.

    ``action == "add to map"``: :func:`hecmap.io.load_log`, keeping only the world points of the
    valid readings (all the map update needs: 2 of the 10 numbers a reading has, so a fifth of
    the log crosses back to the server process; twice that for a wide-beam log, carved and on
    the axis), and the space its beams swept, the fans stopped at the grazing surfaces of
    ``surfaces`` (the current map's nodes, as :func:`hecmap.explored.attach` does) when given;
    ``"localize this scan"``: :func:`hecmap.io.load_scan`'s scan and the readings;
    ``"train a new map from this log"``
    and ``"track this log through the map"``: the whole log, a laser log turned into sonar
    when ``emulate`` (here, so that a fiftieth of fr079's 138 MB crosses back to the server).
    All within :data:`UPLOAD_LIMITS`. Runs in the parser process.
    """
    from hecmap.io import load_log, log_as_scan

    try:
        if action == "add to map":
            from hecmap.arcs import training_points
            from hecmap.explored import swept_area

            log = load_log(path, limits=UPLOAD_LIMITS)
            axis = np.ascontiguousarray(log.points(), dtype=np.float64)
            if axis.shape[0] == 0:
                raise ValueError("no valid readings in the file")
            fans = swept_area(log)  # carving places returns against the uncut fans
            points, carved = (axis, False) if fans is None else training_points(log, seen=fans)
            explored = (
                fans if surfaces is None or fans is None else swept_area(log, surfaces=surfaces)
            )
            return ParseOutcome(
                ParsedUpload(
                    display,
                    action,
                    points=np.ascontiguousarray(points, dtype=np.float64),
                    axis_points=axis if carved else None,
                    explored=explored,
                )
            )
        if action == "localize this scan":
            from hecmap.arcs import carves

            log = load_log(path, limits=UPLOAD_LIMITS)
            scan = log_as_scan(log, path)
            if scan.points.shape[0] < 3:
                raise ValueError(f"only {scan.points.shape[0]} valid points, need at least 3")
            # its readings too, when they have beams: a map of carved returns carves them
            window = log if carves(log, True) else None
            return ParseOutcome(ParsedUpload(display, action, scan=scan, log=window))
        if action in WHOLE_LOG_ACTIONS:
            log = load_log(path, limits=UPLOAD_LIMITS)
            if log.points().shape[0] == 0:
                raise ValueError("no valid readings in the file")
            emulated = emulate and log.kind == "laser"
            if emulated:
                from hecmap.sonar import emulate_sonar

                log = emulate_sonar(log)
            return ParseOutcome(ParsedUpload(display, action, log=log, emulated=emulated))
        return ParseOutcome(None, f"unknown upload action {action!r}")
    except _FILE_ERRORS as exc:
        return ParseOutcome(None, _user_message(exc, path, display))
    except MemoryError:  # the parser process's memory cap (see _parser_setup)
        return ParseOutcome(None, f"{display}: needs more memory than uploads may use; refused")
    except Exception as exc:  # a parser bug: report it, with the traceback, as a rejection
        return ParseOutcome(None, _user_message(exc, path, display), traceback.format_exc())


def _user_message(exc: BaseException, path: str, display: str) -> str:
    message = str(exc) or type(exc).__name__
    message = message.replace(str(path), display).replace(str(Path(path).parent), "")
    return message if message.startswith(display) else f"{display}: {message}"


def parse_upload(
    name: str, content: bytes, action: str, emulate: bool = False, surfaces: Any = None
) -> ParsedUpload:
    """Parse an upload in this process (what :class:`UploadParser` does in its own).

    Raises ``ValueError`` naming the user's file, never the temporary path.
    """
    display = check_upload(name, len(content), action)
    path = _write_private(display, content)
    try:
        outcome = parse_file(str(path), display, action, emulate, surfaces)
    finally:
        shutil.rmtree(path.parent, ignore_errors=True)
    if outcome.parsed is None:
        raise ValueError(outcome.message)
    return outcome.parsed


def _warm() -> None:
    """Import the loaders in the parser process, so the first upload does not wait for it
    (and the explored space's, with the map's nodes an added log's fans stop at)."""
    import hecmap.explored
    import hecmap.io
    import hecmap.nodes  # noqa: F401


def _vm_bytes() -> int | None:
    """This process's address-space size (Linux ``/proc``), or None where unknown."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmSize:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


def _parser_setup(parent: int, memory: int) -> None:
    """Run first in the parser process: die with the server, leave Ctrl+C to it, cap memory.

    * ``PR_SET_PDEATHSIG`` (Linux): the kernel kills this process when the server dies, even by
      ``kill -9``, so a parser is never orphaned; if the server is already gone, exit now.
    * SIGINT is ignored: Ctrl+C reaches the whole process group and the server, which owns the
      shutdown, stops this process itself.
    * ``RLIMIT_AS`` = the idle size + ``memory``: a hostile file fails here with MemoryError.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with contextlib.suppress(OSError, AttributeError, TypeError):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    if os.getppid() != parent:
        os._exit(0)
    with contextlib.suppress(ImportError, OSError, ValueError):
        import resource

        idle = _vm_bytes()
        if idle is not None:
            cap = idle + memory
            hard = resource.getrlimit(resource.RLIMIT_AS)[1]
            if hard != resource.RLIM_INFINITY:
                cap = min(cap, hard)
            resource.setrlimit(resource.RLIMIT_AS, (cap, hard))


class ChildProcess:
    """One spawned process that runs jobs, one at a time, off the server process.

    The process is started on first use (:meth:`warm` or :meth:`run`) and stopped by
    :meth:`close`; it is capped in memory (``memory`` bytes beyond its idle size) and each job
    in time (``seconds``: a slower one is killed). If it dies (out of memory on a hostile file,
    a crash in an extension), the job in flight fails and the next one starts a fresh process.
    """

    def __init__(
        self, memory: int = PARSER_MEMORY, seconds: float = PARSER_SECONDS, role: str = "child"
    ) -> None:
        self.role = role  # what its messages call it
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._closed = False
        self.memory = memory
        self.seconds = seconds
        # The newest job: its future and its "abandoned" flag (see cancel).
        self._job: tuple[Future[Any], threading.Event] | None = None

    def _executor(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._closed:
                raise RuntimeError("the child process is closed")
            if self._pool is not None and not _healthy(self._pool):
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None
            if self._pool is None:
                # spawn, not fork: the server process runs threads (viser, the worker).
                ctx = multiprocessing.get_context("spawn")
                self._pool = ProcessPoolExecutor(
                    max_workers=1,
                    mp_context=ctx,
                    initializer=_parser_setup,
                    initargs=(os.getpid(), self.memory),
                )
            return self._pool

    def warm(self) -> None:
        """Start the process now (a job is coming) if it is not running."""
        with self._lock:
            started = self._pool is not None or self._closed
        if not started:
            self._executor().submit(_warm)

    def run(
        self,
        fn: Callable[..., Any],
        args: tuple[Any, ...],
        done: Callable[[Any], None],
        failed: Callable[[str, str, str], None],
        cleanup: Callable[[], None] | None = None,
    ) -> None:
        """Run ``fn(*args)`` (a picklable top-level function) in the process.

        Later, on a thread of the pool, either ``done(result)`` or ``failed(kind, detail,
        traceback)`` is called, ``kind`` being ``"expired"`` (over :attr:`seconds`; the process
        is killed), ``"died"`` (the process stopped) or ``"error"`` (``fn`` raised); neither
        once :meth:`close` has been called. ``cleanup()`` runs first, whatever happened.
        """
        try:
            try:
                pool = self._executor()
                future = pool.submit(fn, *args)
            except BrokenProcessPool:  # the process died while idle: start a fresh one
                self._discard(pool)
                pool = self._executor()
                future = pool.submit(fn, *args)
        except BaseException:
            if cleanup is not None:
                cleanup()
            raise
        expired, cancelled = threading.Event(), threading.Event()
        self._job = (future, cancelled)

        def expire() -> None:  # the time cap: kill the job, the next one gets a new process
            if not future.done():
                expired.set()
                self._discard(pool, kill=True)

        timer = threading.Timer(self.seconds, expire)
        timer.daemon = True
        timer.start()

        def finished(f: Future[Any]) -> None:
            timer.cancel()
            if cleanup is not None:
                cleanup()
            if f.cancelled() or self._closed or cancelled.is_set():
                return  # closed or abandoned before or while it ran: nobody is waiting
            exc = f.exception()
            if exc is None:
                done(f.result())
            elif expired.is_set():
                failed("expired", f"took over {self.seconds:g} s", "")
            elif isinstance(exc, BrokenProcessPool):
                self._discard(pool)
                failed("died", f"the {self.role} process stopped ({exc})", "")
            else:
                tb = "".join(traceback.format_exception(exc))
                failed("error", str(exc) or type(exc).__name__, tb)

        future.add_done_callback(finished)

    def _discard(self, pool: ProcessPoolExecutor, kill: bool = False) -> None:
        with self._lock:
            if self._pool is pool:
                self._pool = None
        processes = _processes(pool)
        if kill:
            for p in processes:
                with contextlib.suppress(OSError, ValueError):
                    p.kill()
        pool.shutdown(wait=False, cancel_futures=True)

    def cancel(self) -> None:
        """Abandon the newest job: neither of its callbacks will be called, and if it is still
        running its process is killed (the next job starts a fresh one)."""
        job, self._job = self._job, None
        if job is None:
            return
        future, cancelled = job
        cancelled.set()
        with self._lock:
            pool = self._pool
        if pool is not None and not future.done():
            self._discard(pool, kill=True)

    def close(self) -> None:
        """Cancel queued jobs and stop the process (a job in progress is killed); returns
        once it has exited (at most a few seconds)."""
        with self._lock:
            self._closed = True
            pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = _processes(pool)
        manager = getattr(pool, "_executor_manager_thread", None)  # shutdown() forgets both
        pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=3.0)
            if p.is_alive():
                p.kill()
                p.join(timeout=1.0)
        # Wait for the pool's manager thread too: at interpreter exit concurrent.futures wakes
        # every manager thread still registered, and one that closes its wake-up pipe meanwhile
        # makes that call fail ("Bad file descriptor" printed on the way out; CPython 3.11).
        if manager is not None:
            manager.join(timeout=3.0)


class UploadParser(ChildProcess):
    """The process that parses uploads (:func:`parse_file`), one at a time, off the server."""

    def __init__(self, memory: int = PARSER_MEMORY, seconds: float = PARSER_SECONDS) -> None:
        super().__init__(memory, seconds, role="parser")

    def submit(
        self,
        name: str,
        content: bytes,
        action: str,
        done: Callable[[ParseOutcome], None],
        emulate: bool = False,
        surfaces: Any = None,
    ) -> None:
        """Check ``content``, write it to a private file, and parse it in the parser process
        (:func:`parse_file`, with ``emulate`` and ``surfaces``).

        Raises ``ValueError`` at once for an empty or oversized file, an unknown action, or a
        file that cannot be written (nothing is started then). Otherwise ``done(outcome)`` is
        called later on a thread of the pool; the private file is removed before that.
        """
        display = check_upload(name, len(content), action)
        try:
            path = _write_private(display, content)
        except OSError as exc:
            raise ValueError(f"{display}: could not be stored for parsing ({exc})") from None

        def failed(kind: str, detail: str, tb: str) -> None:
            if kind == "expired":
                done(ParseOutcome(None, f"{display}: parsing {detail}; refused"))
            else:
                done(ParseOutcome(None, f"{display}: {detail}", tb))

        self.run(
            parse_file,
            (str(path), display, action, emulate, surfaces),
            done,
            failed,
            lambda: shutil.rmtree(path.parent, ignore_errors=True),
        )


def _processes(pool: ProcessPoolExecutor) -> list[Any]:
    """The pool's worker processes. Before Python 3.14 (``terminate_workers()``) only the pool's
    private table holds them; if that ever goes, the checks that use it are skipped."""
    return list((getattr(pool, "_processes", None) or {}).values())


def _healthy(pool: ProcessPoolExecutor) -> bool:
    """False when the pool is known broken or a worker died while idle (the pool notices that
    only later, and would fail the next upload it is given)."""
    return not getattr(pool, "_broken", False) and all(p.is_alive() for p in _processes(pool))
