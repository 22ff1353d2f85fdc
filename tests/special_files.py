"""Special files for tests, made inside the test's own temporary folder (never under ``/dev``).

:func:`special_file` makes one of ``KINDS`` for the duration of a ``with`` block and checks on
the way out that nothing was written into it. Device nodes need ``mknod`` (root or CAP_MKNOD):
where that is not allowed, or the filesystem ignores devices (``nodev``), the test is skipped
with the reason.
"""

from __future__ import annotations

import os
import socket
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

KINDS = ("char", "block", "fifo", "socket", "folder")


def mknod_or_skip(path: Path, kind: int, device: tuple[int, int]) -> None:
    """``mknod`` a device node, or skip the test saying why it cannot be made."""
    try:
        os.mknod(path, 0o600 | kind, os.makedev(*device))
    except (PermissionError, AttributeError) as exc:
        pytest.skip(f"cannot create device nodes here ({exc}); needs root / CAP_MKNOD")


@contextmanager
def special_file(kind: str, path: Path) -> Iterator[None]:
    """A special file of ``kind`` at ``path``.

    ``char`` has the null device's numbers (1, 3): harmless to read or write if the code under
    test regressed. ``block`` (7, 0) must be refused unopened. ``fifo`` has a non-blocking reader
    end held here, so a writer that wrongly opens it cannot block the test (a reader still would,
    with no writer). ``folder`` holds one file, which must be all it holds afterwards.
    """
    if kind == "char":
        mknod_or_skip(path, stat.S_IFCHR, (1, 3))
        try:
            with open(path, "wb") as fh:
                fh.write(b"probe")
        except PermissionError as exc:
            pytest.skip(f"device nodes cannot be opened on this filesystem (nodev?): {exc}")
        yield
    elif kind == "block":
        mknod_or_skip(path, stat.S_IFBLK, (7, 0))
        yield
    elif kind == "fifo":
        os.mkfifo(path)
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        try:
            yield
            try:
                leaked = os.read(fd, 1 << 16)
            except BlockingIOError:
                leaked = b""
            assert leaked == b"", "something wrote into the FIFO"
        finally:
            os.close(fd)
    elif kind == "socket":
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(str(path))
            yield
        finally:
            sock.close()
    elif kind == "folder":
        path.mkdir()
        (path / "keep").write_text("x")
        yield
        assert [p.name for p in path.iterdir()] == ["keep"]
    else:  # pragma: no cover
        raise AssertionError(kind)
