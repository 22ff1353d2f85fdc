"""One worker thread that owns the model and runs every command in the order it was posted.

viser runs plain ``def`` GUI callbacks on a 32-thread pool, so two clicks (or every step of a
slider drag, or two browser tabs) can call into the app at the same time. The inspector never
lets them touch the model: a callback only *posts* a command here, and this one thread runs the
commands one after another. Commands posted with the same ``key`` coalesce: while one is waiting,
a newer one replaces it (latest wins), which is how a slider drag turns into one replan per
worker turn instead of one per pixel. An exception in a command is handed to ``on_error`` (the
app turns it into a notification) and the loop goes on with the next command.

Between commands the worker calls ``idle()``, which returns how long it may sleep before the
next call (``None``: until a command arrives). Training playback and animations live there.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Command", "Worker"]


@dataclass
class Command:
    """A unit of work: ``fn()`` with a label, the client that asked and a future for its result."""

    fn: Callable[[], Any]
    label: str
    client_id: int | None = None
    key: str | None = None
    future: Future[Any] = field(default_factory=Future)


class Worker:
    """The single thread that runs the inspector's commands in order.

    Parameters
    ----------
    on_error : callable(exc, command)
        Called (on the worker thread) with any exception a command or ``idle`` raised; its own
        exceptions are printed and swallowed, so nothing can stop the loop.
    idle : callable() -> float | None, optional
        Called whenever the queue is empty; returns the seconds to wait before calling it again
        (``None`` waits for the next command). Runs on the worker thread, like the commands.
    name : str
        Thread name (shows in tracebacks and ``py-spy``).
    """

    def __init__(
        self,
        on_error: Callable[[BaseException, Command | None], None],
        idle: Callable[[], float | None] | None = None,
        name: str = "hecmap-worker",
    ) -> None:
        self._on_error = on_error
        self._idle = idle
        self._queue: deque[Command] = deque()
        self._keyed: dict[str, Command] = {}
        self._cond = threading.Condition()
        self._stop = False
        self._woken = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    # -- posting ---------------------------------------------------------------------------
    def post(
        self,
        fn: Callable[[], Any],
        label: str = "",
        *,
        client_id: int | None = None,
        key: str | None = None,
    ) -> Future[Any]:
        """Queue ``fn`` to run on the worker; returns a future for its result.

        With a ``key``, a command of the same key still waiting in the queue is replaced by this
        one (its future is cancelled): only the newest runs.
        """
        cmd = Command(fn, label or getattr(fn, "__name__", "command"), client_id, key)
        with self._cond:
            if self._stop:
                cmd.future.cancel()
                return cmd.future
            if key is not None and key in self._keyed:
                old = self._keyed[key]
                old.fn, old.label, old.client_id = cmd.fn, cmd.label, cmd.client_id
                # The waiting command now runs the newest function; share its future.
                cmd.future = old.future
                return old.future
            if key is not None:
                self._keyed[key] = cmd
            self._queue.append(cmd)
            self._cond.notify()
        return cmd.future

    def call(self, fn: Callable[[], Any], timeout: float | None = 30.0) -> Any:
        """Run ``fn`` on the worker and wait for its result (at once, on the worker itself)."""
        if threading.current_thread() is self._thread:
            return fn()
        return self.post(fn, "call").result(timeout)

    def wake(self) -> None:
        """Call ``idle`` again now (e.g. after Play was pressed)."""
        with self._cond:
            self._woken = True
            self._cond.notify()

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Finish the running command, drop the rest and end the thread."""
        with self._cond:
            self._stop = True
            pending = list(self._queue)
            self._queue.clear()
            self._keyed.clear()
            self._cond.notify()
        for cmd in pending:
            cmd.future.cancel()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def pending(self) -> int:
        """Number of commands waiting."""
        with self._cond:
            return len(self._queue)

    # -- the loop --------------------------------------------------------------------------
    def _report(self, exc: BaseException, cmd: Command | None) -> None:
        try:
            self._on_error(exc, cmd)
        except Exception:  # the error reporter itself failed: print, never die
            traceback.print_exc()

    def _run(self) -> None:
        next_idle: float | None = time.perf_counter()  # when idle() is due; None: not until woken
        while True:
            with self._cond:
                while not self._stop and not self._queue and not self._woken:
                    if next_idle is None:
                        self._cond.wait()
                        continue
                    remaining = next_idle - time.perf_counter()
                    if remaining <= 0.0:
                        break
                    self._cond.wait(remaining)
                if self._stop:
                    return
                self._woken = False
                cmd = self._queue.popleft() if self._queue else None
                if cmd is not None and cmd.key is not None:
                    self._keyed.pop(cmd.key, None)
            if cmd is not None:
                if cmd.future.set_running_or_notify_cancel():
                    self._execute(cmd)
                # A command may change what idle wants (Play, a new animation): ask it now.
                next_idle = time.perf_counter()
                continue
            if self._idle is None:
                next_idle = None
                continue
            try:
                wait = self._idle()
            except Exception as exc:
                self._report(exc, None)
                wait = None
            next_idle = None if wait is None else time.perf_counter() + max(0.0, wait)

    def _execute(self, cmd: Command) -> None:
        try:
            result = cmd.fn()
        except Exception as exc:
            cmd.future.set_exception(exc)
            self._report(exc, cmd)
        else:
            cmd.future.set_result(result)
