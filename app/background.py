"""The log's explored space and carved returns, computed in a child process off the page.

A log's explored space (:func:`hecmap.explored.swept_area`, the union of every reading's beam
sectors) costs seconds of CPU on a large log, and so does carving its returns on their arcs
(:func:`hecmap.arcs.carved_points`, against that same union); nothing needs them for the first
drawn epoch. So a newly loaded log is shown and trained at once (on its axis returns), and
:class:`ExploredJob` computes them in its own spawned process (:class:`app.upload.ChildProcess`:
capped in memory and time, off the server's GIL, so every tab keeps its frame rate), started
when the first epoch has been drawn or :data:`START_AFTER_SECONDS` after the log was shown,
whichever comes first. Until it arrives the source line says so, planning treats unknown space
as free (its plan text says so too), and the map cannot be downloaded; when it arrives the layer
is drawn, the path replanned, and a wide-beam log's training starts again on the carved returns.

Once a map is trained, the same job computes the log's explored space again with every fan
stopped at the map's grazing surfaces (``surfaces``, as :func:`hecmap.explored.attach` does for
``hecmap train``): the uncut fans pass through walls met edge-on.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

from app.upload import PARSER_MEMORY, ChildProcess

__all__ = [
    "EXPLORED_SECONDS",
    "START_AFTER_SECONDS",
    "ExploredJob",
    "LogSpace",
    "explored_of",
]

#: The longest an explored space may take in the child process (s); a slower one is given up.
EXPLORED_SECONDS = 300.0
#: With no epoch drawn, the job starts this long (s) after the log was shown.
START_AFTER_SECONDS = 1.0


class LogSpace(NamedTuple):
    """What :func:`explored_of` computed: the explored space (a shapely region or None), the
    log's returns carved on their arcs (``(M, 2)``, rows of ``log.points()``) or None when not
    asked for, and whether the fans were stopped at a map's surfaces."""

    explored: Any
    carved: Any = None
    stopped: bool = False


def explored_of(log: Any, carve: bool = False, surfaces: Any = None) -> LogSpace:
    """The explored space of ``log`` (runs in the child process), its fans stopped at the
    grazing surfaces of ``surfaces`` (a map's nodes) when given; with ``carve`` also its returns
    carved against its uncut fans (:func:`hecmap.arcs.training_points`, as ``hecmap train``)."""
    from hecmap.arcs import training_points
    from hecmap.explored import swept_area

    try:
        region = swept_area(log, surfaces=surfaces)
        carved = None
        if carve:
            seen = region if surfaces is None else swept_area(log)
            points, did = training_points(log, True, seen)
            carved = points if did else None
        return LogSpace(region, carved, surfaces is not None)
    except MemoryError:  # the child's memory cap: say so rather than "the process stopped"
        raise RuntimeError("needs more memory than background jobs may use") from None


class ExploredJob:
    """One log's explored space (and carved returns) at a time, computed in a child process.

    :meth:`expect` names the log whose explored space is wanted (abandoning any earlier one);
    :meth:`start` (first drawn epoch) or :meth:`tick` (the delay ran out) starts it; ``done(log,
    space, message)`` is then called on a thread of the pool, ``space`` a :class:`LogSpace`, or
    None when it failed and ``message`` says why ("" otherwise). Only the worker thread calls
    these methods.
    """

    def __init__(
        self,
        done: Callable[[Any, Any, str], None],
        seconds: float = EXPLORED_SECONDS,
        memory: int = PARSER_MEMORY,
    ) -> None:
        self._done = done
        self.process = ChildProcess(memory, seconds, role="explored space")
        self._log: Any = None  # the log waiting to start (None: nothing waiting)
        self._args: tuple[bool, Any] = (False, None)  # its explored_of's carve and surfaces
        self._due = 0.0

    @property
    def waiting(self) -> bool:
        """Whether a log's job is expected but not started yet."""
        return self._log is not None

    def expect(
        self,
        log: Any,
        delay: float = START_AFTER_SECONDS,
        *,
        carve: bool = False,
        surfaces: Any = None,
    ) -> None:
        """``log``'s explored space is wanted (:func:`explored_of`'s ``carve`` and
        ``surfaces``): started by :meth:`start`, or in ``delay`` s."""
        self.process.cancel()  # the previous log's, if it still runs: nobody wants it now
        self._log, self._due = log, time.perf_counter() + delay
        self._args = (bool(carve), surfaces)

    def forget(self) -> None:
        """Nothing is wanted any more (a map file brought its own explored space)."""
        self.process.cancel()
        self._log = None

    def start(self) -> None:
        """Start the waiting job now (nothing happens when none is waiting)."""
        log, self._log = self._log, None
        if log is None:
            return

        def failed(kind: str, detail: str, _tb: str) -> None:
            self._done(log, None, detail)

        args = (log, *self._args)
        self.process.run(explored_of, args, lambda space: self._done(log, space, ""), failed)

    def tick(self) -> float | None:
        """The worker's idle hook: start the waiting job when its delay has run out."""
        if self._log is None:
            return None
        wait = self._due - time.perf_counter()
        if wait > 0:
            return wait
        self.start()
        return None

    def close(self) -> None:
        self._log = None
        self.process.close()
