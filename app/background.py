"""The log's explored space, computed in a child process once the first epoch is on the page.

A log's explored space (:func:`hecmap.explored.swept_area`, the union of every reading's beam
sectors) costs seconds of CPU on a large log, and nothing needs it for the first drawn epoch:
only planning (which stays inside it), its layer on the scene and the map file do. So a newly
loaded log is shown and trained at once, and :class:`ExploredJob` computes its explored space
in its own spawned process (:class:`app.upload.ChildProcess`: capped in memory and time, off the
server's GIL, so every tab keeps its frame rate), started when the first epoch has been drawn or
:data:`START_AFTER_SECONDS` after the log was shown, whichever comes first. Until it arrives the
source line says so, planning treats unknown space as free (its plan text says so too), and the
map cannot be downloaded; when it arrives the layer is drawn and the path replanned.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from app.upload import PARSER_MEMORY, ChildProcess

__all__ = ["EXPLORED_SECONDS", "START_AFTER_SECONDS", "ExploredJob", "explored_of"]

#: The longest an explored space may take in the child process (s); a slower one is given up.
EXPLORED_SECONDS = 300.0
#: With no epoch drawn, the job starts this long (s) after the log was shown.
START_AFTER_SECONDS = 1.0


def explored_of(log: Any) -> Any:
    """The explored space of ``log`` (runs in the child process): a shapely region or None."""
    from hecmap.explored import swept_area

    try:
        return swept_area(log)
    except MemoryError:  # the child's memory cap: say so rather than "the process stopped"
        raise RuntimeError("needs more memory than background jobs may use") from None


class ExploredJob:
    """One log's explored space at a time, computed in a child process.

    :meth:`expect` names the log whose explored space is wanted (abandoning any earlier one);
    :meth:`start` (first drawn epoch) or :meth:`tick` (the delay ran out) starts it; ``done(log,
    region, message)`` is then called on a thread of the pool, ``message`` saying why the region
    is None when it failed ("" otherwise). Only the worker thread calls these methods.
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
        self._due = 0.0

    @property
    def waiting(self) -> bool:
        """Whether a log's job is expected but not started yet."""
        return self._log is not None

    def expect(self, log: Any, delay: float = START_AFTER_SECONDS) -> None:
        """``log``'s explored space is wanted: started by :meth:`start`, or in ``delay`` s."""
        self.process.cancel()  # the previous log's, if it still runs: nobody wants it now
        self._log, self._due = log, time.perf_counter() + delay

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

        self.process.run(explored_of, (log,), lambda region: self._done(log, region, ""), failed)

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
