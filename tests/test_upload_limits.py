"""The upload parser process is capped in memory and time (issue 17, class 4).

A file that needs more memory than :data:`app.upload.PARSER_MEMORY` gets a MemoryError inside
the parser process (``RLIMIT_AS``), one that takes longer than :data:`app.upload.PARSER_SECONDS`
is killed by the server; either way the upload is refused with one message naming the file, and
the next upload gets a fresh parser process.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import pytest

from app.upload import ParseOutcome, UploadParser, _processes

T = TypeVar("T")


def _wait(pred: Callable[[], T], timeout: float = 60.0) -> T:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = pred()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError("timed out")


def _parse(parser: UploadParser, name: str, content: bytes) -> ParseOutcome:
    got: list[ParseOutcome] = []
    parser.submit(name, content, "add to map", got.append)
    return _wait(lambda: got)[0]


def _points(n: int, seed: int = 0) -> bytes:
    rows = np.random.default_rng(seed).uniform(0.0, 8.0, size=(n, 2))
    return (("%.4f %.4f\n" * n) % tuple(rows.ravel().tolist())).encode()


SMALL = _points(200)


@pytest.fixture
def children() -> Any:
    before = {p.pid for p in multiprocessing.active_children()}
    yield
    _wait(lambda: not [p for p in multiprocessing.active_children() if p.pid not in before], 20)


@pytest.mark.usefixtures("children")
def test_a_parse_over_the_memory_cap_is_refused_and_the_next_one_works() -> None:
    parser = UploadParser(memory=64 * 1024 * 1024)  # a 64 MB budget; the file needs ~250 MB
    try:
        out = _parse(parser, "huge.txt", _points(1_200_000, 1))
        assert out.parsed is None and out.message.startswith("huge.txt: ")
        assert "memory" in out.message and "refused" in out.message and "\n" not in out.message
        ok = _parse(parser, "small.txt", SMALL)
        assert ok.parsed is not None and ok.parsed.points.shape == (200, 2)
    finally:
        parser.close()


@pytest.mark.usefixtures("children")
def test_a_parse_over_the_time_cap_is_killed_and_the_next_one_works() -> None:
    parser = UploadParser(seconds=0.2)
    try:
        _parse(parser, "warm.txt", SMALL)  # the process is up: only the parse is timed below
        t0 = time.monotonic()
        out = _parse(parser, "slow.txt", _points(1_300_000, 2))  # ~2 s of parsing
        assert time.monotonic() - t0 < 5.0
        assert out.parsed is None and out.message == "slow.txt: parsing took over 0.2 s; refused"
        parser.seconds = 60.0
        ok = _parse(parser, "small.txt", SMALL)
        assert ok.parsed is not None
    finally:
        parser.close()


@pytest.mark.usefixtures("children")
def test_close_waits_for_the_parser_process_to_exit() -> None:
    parser = UploadParser()
    _parse(parser, "small.txt", SMALL)
    assert parser._pool is not None
    procs = _processes(parser._pool)
    assert procs and all(p.is_alive() for p in procs)
    parser.close()
    assert not [p for p in procs if p.is_alive()]


# ------------------------------------------------------------------- inflated size and readings
def _gz(payload: bytes, members: int = 1) -> bytes:
    import gzip

    return b"".join(gzip.compress(payload, 9) for _ in range(members))


@pytest.mark.usefixtures("children")
def test_uploads_are_bounded_when_inflated_and_in_readings() -> None:
    """The reported uploads: a 58 KB .gz added 4,980,736 points, a 935 KB one 33 million."""
    from app.upload import UPLOAD_LIMITS

    parser = UploadParser()
    try:
        line = b"1.0 2.0\n"
        bomb = _gz(line * (UPLOAD_LIMITS.max_bytes // len(line) + 1))  # just over, ~100 KB
        assert len(bomb) < 200_000
        out = _parse(parser, "bomb.txt.gz", bomb)
        assert out.parsed is None
        assert (
            out.message
            == "bomb.txt.gz: inflates to more than the 32 MB limit on one input; refused"
        )
        many = _gz(b"1 2\n" * (UPLOAD_LIMITS.max_readings + 1))  # 8 MB inflated: under 32 MB
        out = _parse(parser, "many.txt.gz", many)
        assert out.parsed is None
        assert "2,000,001 readings is over the 2,000,000 limit; refused" in out.message
        ok = _parse(parser, "ok.txt.gz", _gz(SMALL))
        assert ok.parsed is not None and ok.parsed.points.shape == (200, 2)
    finally:
        parser.close()


def test_the_private_copy_is_owner_only_and_removed(
    tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What the README says: one private temporary file (0600 in a 0700 folder), then gone."""
    import os
    import stat
    import tempfile

    import app.upload as upload

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = upload._write_private("x.txt", SMALL)
    try:
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        assert stat.S_IMODE(os.stat(path.parent).st_mode) == 0o700
        assert path.read_bytes() == SMALL
    finally:
        import shutil

        shutil.rmtree(path.parent)
    upload.parse_upload("y.txt", SMALL, "add to map")
    assert list(tmp_path.iterdir()) == []
