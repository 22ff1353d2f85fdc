"""Reading an input file, bounded: the one open path every reader in :mod:`hecmap.io` goes
through (logs via :func:`hecmap.io.open_log`, map files, floor plans).

* Only a regular file is read. A FIFO, a character or block device (a symlink to ``/dev/zero``
  or ``/dev/urandom``), a socket or a folder is refused before a byte is read: the file is opened
  with ``O_NONBLOCK`` (so a FIFO cannot block the open) and checked with ``fstat`` on the open
  descriptor (so a name swapped between a check and the open cannot slip through).
* At most :attr:`ReadLimits.max_bytes` are read; a gzip stream is inflated incrementally and
  refused as soon as it passes the same bound, so a 3 MB file that inflates to 2 GiB costs
  ``max_bytes``, not 2 GiB.
* Every ``OSError`` (``EIO`` from ``/proc/self/mem``, ``EACCES``, ...) becomes the reader's own
  error type, naming the file.
"""

from __future__ import annotations

import os
import stat
import zlib
from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "DEFAULT_LIMITS",
    "GZIP_MAGIC",
    "ReadLimits",
    "check_readings",
    "read_bounded",
    "read_head",
    "regular_file",
]

#: Makes the reader's error: ``(path, message) -> exception`` (LogFormatError, MapFileError, ...).
ErrorFactory = Callable[[str, str], Exception]

GZIP_MAGIC = b"\x1f\x8b"
_CHUNK = 1 << 20

#: Kinds of file that are never read, by the ``stat`` test that recognises them.
_NOT_READ = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


@dataclass(frozen=True)
class ReadLimits:
    """How much one input may hold.

    max_bytes
        Bytes of a file's contents, after decompression (512 MiB by default: 50 times the
        largest real log used here, and about 6 GB of memory while a text log is parsed).
    max_readings
        Range readings (points) one log may hold (40 million by default, what 512 MiB of the
        shortest point lines holds).
    """

    max_bytes: int = 512 * 1024 * 1024
    max_readings: int = 40_000_000

    def __post_init__(self) -> None:
        if self.max_bytes < 1 or self.max_readings < 1:
            raise ValueError(f"limits must be positive, got {self}")


#: What the library and the CLI accept (the inspector's uploads use stricter ones).
DEFAULT_LIMITS = ReadLimits()


def _mb(n: int) -> str:
    return f"{n / (1024 * 1024):g} MB"


def regular_file(
    path: str | os.PathLike[str], error: ErrorFactory, source: str = "", what: str = "file"
) -> int:
    """Open ``path`` for reading if it is a regular file; returns the descriptor.

    Raises ``error(source, message)`` for anything else, or for any ``OSError`` (the message
    names the fault; ``source`` defaults to ``path``, ``what`` names the kind of file)."""
    where = source or str(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(where, f"no such {what}") from None
    except OSError as exc:  # a socket cannot be opened at all (ENXIO): say what it is
        try:
            _refuse_kind(os.stat(path).st_mode, path, error, where, what)
        except OSError:
            pass
        raise error(where, f"cannot open: {exc.strerror or exc}") from None
    try:
        _refuse_kind(os.fstat(fd).st_mode, path, error, where, what)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def _refuse_kind(
    mode: int, path: str | os.PathLike[str], error: ErrorFactory, where: str, what: str
) -> None:
    """Raise the reader's error if ``mode`` is not a regular file's."""
    if stat.S_ISDIR(mode):
        raise error(where, f"is a folder, not a {what}")
    for test, kind in _NOT_READ:
        if test(mode):
            real = os.path.realpath(path)
            via = f" (it points to {real})" if real != os.path.abspath(path) else ""
            raise error(where, f"is {kind}, not a regular file{via}; not read")


def read_bounded(
    path: str | os.PathLike[str],
    error: ErrorFactory,
    limits: ReadLimits = DEFAULT_LIMITS,
    *,
    source: str = "",
    what: str = "file",
    inflate: bool = True,
) -> bytes:
    """The contents of the regular file ``path``, gunzipped when they start with the gzip magic
    (and ``inflate``), refused beyond ``limits.max_bytes`` either way."""
    where = source or str(path)
    limit = limits.max_bytes
    fd = regular_file(path, error, where, what)
    try:
        with os.fdopen(fd, "rb", buffering=0) as fh:
            parts: list[bytes] = []
            got = 0
            while got <= limit:  # in chunks: read(n) would reserve n bytes up front
                part = fh.read(min(_CHUNK << 4, limit + 1 - got))
                if not part:
                    break
                parts.append(part)
                got += len(part)
            raw = b"".join(parts)
    except OSError as exc:
        raise error(where, f"cannot read: {exc.strerror or exc}") from None
    if len(raw) > limit:
        raise error(where, f"larger than the {_mb(limit)} limit on one input; refused")
    if inflate and raw[:2] == GZIP_MAGIC:
        return _gunzip(raw, limit, error, where)
    return raw


def _gunzip(data: bytes, limit: int, error: ErrorFactory, where: str) -> bytes:
    """Inflate every gzip member of ``data``, refusing more than ``limit`` bytes in all.

    Two passes: the first only counts the inflated bytes (memory of one chunk), so a bomb is
    refused having cost a few seconds of CPU and no memory; the second keeps them."""
    _inflate(data, limit, error, where, keep=False)
    return b"".join(_inflate(data, limit, error, where, keep=True))


def _inflate(data: bytes, limit: int, error: ErrorFactory, where: str, keep: bool) -> list[bytes]:
    out: list[bytes] = []
    total = 0
    rest = data
    try:
        while rest:
            z = zlib.decompressobj(16 + zlib.MAX_WBITS)
            tail = rest
            while True:
                chunk = z.decompress(tail, min(_CHUNK, limit + 1 - total))
                total += len(chunk)
                if total > limit:
                    raise error(
                        where, f"inflates to more than the {_mb(limit)} limit on one input; refused"
                    )
                if keep:
                    out.append(chunk)
                tail = z.unconsumed_tail
                if z.eof or (not tail and not chunk):
                    break
            if not z.eof:
                raise error(where, "bad gzip data: the compressed stream ends early")
            rest = z.unused_data.lstrip(b"\x00")  # members may be followed by zero padding
            if rest and rest[:2] != GZIP_MAGIC:
                raise error(where, "bad gzip data: trailing garbage after the compressed data")
    except zlib.error as exc:
        raise error(where, f"bad gzip data: {exc}") from None
    return out


def read_head(
    path: str | os.PathLike[str], n: int, error: ErrorFactory, source: str = "", what: str = "file"
) -> bytes:
    """The first ``n`` bytes of the regular file ``path`` (refusing anything else, as above)."""
    where = source or str(path)
    fd = regular_file(path, error, where, what)
    try:
        with os.fdopen(fd, "rb", buffering=0) as fh:
            return fh.read(n)
    except OSError as exc:
        raise error(where, f"cannot read: {exc.strerror or exc}") from None


def check_readings(n: int, error: ErrorFactory, where: str, limits: ReadLimits) -> None:
    """Refuse a log of more than ``limits.max_readings`` readings."""
    if n > limits.max_readings:
        raise error(where, f"{n:,} readings is over the {limits.max_readings:,} limit; refused")
