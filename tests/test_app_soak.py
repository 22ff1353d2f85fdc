"""Load on the inspector: 5 websocket clients at once, then big uploads while training plays.

A short version (10 s) of ``benchmarks/bench_soak.py`` (60 s there): a real inspector on
127.0.0.1, five clients speaking viser's websocket protocol dragging the confidence slider,
stepping and playing training, planning, localizing and toggling the view, all at once.
"""

from __future__ import annotations

import pytest

from benchmarks.bench_soak import SoakResult, soak

pytestmark = pytest.mark.slow

SOAK_SECONDS = 10.0


def gap_limit(result: SoakResult) -> float:
    """The longest wait for an update a watcher may see during an upload: 0.5 s, or 4x the
    longest gap seen in the same run just before the uploads when the machine is loaded
    (measured: 0.18-0.21 s during the 20 MB parse, 0.54 s before it on a busy machine; a parse
    holding the GIL: 0.7-1.4 s)."""
    return max(0.5, 4.0 * result.gap_before)


@pytest.fixture(scope="module")
def result() -> SoakResult:
    return soak(seconds=SOAK_SECONDS, upload_mb=20.0)


def test_the_load_really_happened(result: SoakResult) -> None:
    # Counts of a 10 s run, so paced by the clock: measured idle 384 slider moves, 73 steps,
    # 13 plans, 12 localizations, 28 view changes, >= 316 frames per client; the bounds are about
    # a quarter of that, room for a loaded machine, and still far from "nothing happened".
    a = result.actions
    assert a.get("slider moves", 0) >= 100
    assert a.get("training: Step", 0) >= 20
    assert a.get("plans", 0) >= 3 and a.get("localizations", 0) >= 3
    assert a.get("view changes", 0) >= 7
    assert min(result.frames.values()) > 50  # every client kept receiving updates


def test_no_exception_in_the_server(result: SoakResult) -> None:
    assert result.server_errors == []
    assert result.worker_alive


def test_every_client_shows_the_same_state(result: SoakResult) -> None:
    assert result.same_state, "\n".join(result.state_diffs[:10])


def test_memory_is_flat(result: SoakResult) -> None:
    # Not a timing: under load fewer actions run, so a leak shows less, never more. Measured
    # +0.6 % over the last 5/6 of the run; 10 % (13 MB) leaves room for allocator noise.
    assert abs(result.rss_growth) <= 0.10, (
        f"RSS {result.rss_warm / 1e6:.0f} MB -> {result.rss_end / 1e6:.0f} MB"
    )


def test_oversized_upload_is_refused_at_once_without_a_stall(result: SoakResult) -> None:
    big = next(u for u in result.uploads if u["file"] == "oversized.txt")
    bad = next(u for u in result.uploads if u["file"] == "big-bad-points.txt")
    assert big["refused"], big["notification"]
    # "At once": far sooner than a file of about the same size that is received and parsed in
    # the same run (measured 0.05 s vs 3 s; both stretch alike on a loaded machine).
    assert big["seconds"] < 0.5 * bad["seconds"], (big["seconds"], bad["seconds"])
    assert big["max gap s"] < gap_limit(result)


def test_bad_20_mb_upload_is_rejected_and_the_map_kept(result: SoakResult) -> None:
    bad = next(u for u in result.uploads if u["file"] == "big-bad-points.txt")
    assert bad["MB"] >= 19.9
    assert bad["refused"], bad["notification"]
    assert "big-bad-points.txt" in bad["notification"]
    assert result.map_unchanged


def test_frame_rate_stays_steady_during_a_20_mb_upload(result: SoakResult) -> None:
    """The upload is parsed in the parser process (``app.upload``), not on a server thread.

    From the first part sent until the rejection arrives, a watching client sees at least half
    the epoch rate it saw just before in the same run, and never waits longer than
    :func:`gap_limit` for an update (measured: ~100 % and 0.1-0.2 s, also with both cores kept
    busy by two other processes; when the parse ran on a thread of the server and held the GIL: a
    fifth of the rate, gaps of 0.7 to 1.4 s). Half, not 80 %: on a loaded 2-core machine the
    parser process itself takes a core from the server, which the window before did not have to
    share.
    """
    bad = next(u for u in result.uploads if u["file"] == "big-bad-points.txt")
    assert result.rate_before > 5.0
    assert bad["refused"] and bad["seconds"] > 0.5  # parsed in full: a real stretch to watch
    assert bad["epochs/s"] >= 0.5 * result.rate_before
    assert bad["max gap s"] < gap_limit(result)
