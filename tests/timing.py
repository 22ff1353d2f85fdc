"""Time limits that hold on a loaded machine.

The suite runs on 2-core machines shared with other jobs, where wall-clock limits flake (a 10 ms
read was measured taking 1 s there). So a reader is timed in CPU seconds of this process
(``time.process_time``: other processes' load does not count), against a linear scan of the same
bytes timed the same way in the same run, and the best of three tries counts (a real regression
is slow every time). That still catches what these limits are for: a parser that goes quadratic,
or retries, on hostile input (measured idle: every reader within 20x the scan; a quadratic parse
of 2 MB is thousands of times it).
"""

from __future__ import annotations

import time
from collections.abc import Callable

#: A reader may take this many times a plain split of its input (measured: at most ~17x).
MAX_RATIO = 100.0
#: Below this many CPU seconds timer and cache noise dominate: never a failure.
NOISE_FLOOR_S = 0.25
TRIES = 3


def cpu_seconds(fn: Callable[[], object]) -> float:
    """CPU seconds this process spends in ``fn()``."""
    t0 = time.process_time()
    fn()
    return time.process_time() - t0


def scan_seconds(data: bytes) -> float:
    """The best of 3 timings of a linear pass over ``data`` (decode and split on whitespace)."""
    return min(cpu_seconds(lambda: data.decode("latin-1").split()) for _ in range(3))


def assert_linear_time(read: Callable[[], object], data: bytes, what: str) -> None:
    """``read()`` (which reads ``data``; it must handle the errors it expects) takes at most
    :data:`MAX_RATIO` times a linear scan of ``data``, in the best of :data:`TRIES` tries."""
    tries = []
    for _ in range(TRIES):
        limit = max(MAX_RATIO * scan_seconds(data), NOISE_FLOOR_S)
        tries.append(cpu_seconds(read))
        if tries[-1] <= limit:
            return
    raise AssertionError(
        f"{what}: {min(tries):.3f} CPU s at best of {TRIES} for {len(data) / 2**20:.2f} MB, more "
        f"than {MAX_RATIO:.0f}x a linear scan of the same bytes ({limit:.3f} s)"
    )
