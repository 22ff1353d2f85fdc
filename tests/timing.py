"""Time limits that hold on a loaded machine: a reader's time is compared with a linear scan of
the same bytes measured in the same run, not with an absolute number of seconds.

On the 2-core machines the suite runs on (shared with other jobs) absolute limits flake; a ratio
to work done in the same moment does not, and still catches what the limits are for: a parser
that goes quadratic, or retries, on hostile input (measured idle: every reader within 20x the
scan; a quadratic parse of 2 MB is thousands of times it).
"""

from __future__ import annotations

import time

#: A reader may take this many times a plain split of its input (measured: at most ~17x).
MAX_RATIO = 100.0
#: Below this many seconds timing noise (scheduling, page faults) dominates: never a failure.
NOISE_FLOOR_S = 0.25


def scan_seconds(data: bytes) -> float:
    """The best of 3 timings of a linear pass over ``data`` (decode and split on whitespace)."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        data.decode("latin-1").split()
        best = min(best, time.perf_counter() - t0)
    return best


def assert_linear_time(seconds: float, data: bytes, what: str) -> None:
    """``seconds`` spent reading ``data`` are within :data:`MAX_RATIO` of a linear scan of it."""
    limit = max(MAX_RATIO * scan_seconds(data), NOISE_FLOOR_S)
    assert seconds <= limit, (
        f"{what}: {seconds:.3f} s for {len(data) / 2**20:.2f} MB, more than {MAX_RATIO:.0f}x a "
        f"linear scan of the same bytes ({limit:.3f} s)"
    )
