"""What a log reader is (:class:`LogReader`) and what it is handed (:class:`LogFile`).

Opening a log happens here and only here: the name is resolved (a path, or a bundled
environment's name), the first bytes are read, a gzip-compressed file is decompressed (whatever
its name) and its ``.gz`` suffix set aside, and an empty file is refused. The bytes come through
:mod:`hecmap.io._files`: only a regular file is read, and never more than the
:class:`~hecmap.io._files.ReadLimits` allow. A reader then sees the
content as if it had never been compressed; one that needs the file itself (a ROS bag is read in
place, never whole) checks :attr:`LogFile.gzipped`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hecmap.data import resolve_log
from hecmap.errors import LogFormatError
from hecmap.io._files import DEFAULT_LIMITS, GZIP_MAGIC, ReadLimits, read_bounded, read_head
from hecmap.io._text import decode
from hecmap.log import SonarLog

__all__ = ["GZIP_SUFFIXES", "HEAD_BYTES", "LogFile", "LogReader", "open_log"]

#: How many leading bytes a reader's magic and sniff are shown.
HEAD_BYTES = 1 << 16
#: Suffixes of a gzip-compressed file, set aside to find the suffix of what it holds.
GZIP_SUFFIXES = (".gz", ".tgz")


@dataclass(frozen=True, eq=False)
class LogFile:
    """A log file opened for reading.

    Attributes
    ----------
    path : Path
        The file on disk.
    source : str
        What the caller named it (a path or a bundled name): for messages and ``SonarLog.source``.
    suffix : str
        Its last suffix, lower case, after a gzip suffix is set aside (``"z.log.gz"`` -> ``.log``).
    head : bytes
        The first :data:`HEAD_BYTES` bytes of the (decompressed) content.
    gzipped : bool
        Whether the file on disk is gzip-compressed.
    limits : ReadLimits
        How much the content may hold (bytes here, readings in :func:`hecmap.io.load_log`).
    """

    path: Path
    source: str
    suffix: str
    head: bytes
    gzipped: bool
    _content: bytes | None = None  # the decompressed content of a gzipped file
    limits: ReadLimits = DEFAULT_LIMITS

    def data(self) -> bytes:
        """The whole (decompressed) content, at most ``limits.max_bytes``."""
        if self._content is not None:
            return self._content
        return read_bounded(self.path, LogFormatError, self.limits, source=self.source)

    def text(self) -> str:
        """The whole content as UTF-8 text; a :class:`LogFormatError` names the first bad line."""
        return decode(self.data(), self.source)


@dataclass(frozen=True)
class LogReader:
    """One log format: how :func:`hecmap.io.load_log` recognises its files, and reads them.

    A file is matched by ``magic`` (its first bytes, certain), else by its suffix, else by
    ``sniff`` (a guess from the first lines), each step in the registry's order.

    Attributes
    ----------
    name : str
        Short name of the format (``"native"``, ``"carmen"``, ...).
    suffixes : tuple of str
        File suffixes (lower case, with the dot) that mean this format.
    read : callable
        ``read(file, max_range) -> SonarLog``; ``max_range`` (or None for the format's own
        default) is the no-return threshold, for formats that do not record one.
    magic : bytes
        A prefix only this format's files start with (empty: none).
    sniff : callable, optional
        ``sniff(head) -> bool``: whether the first bytes look like this format.
    """

    name: str
    suffixes: tuple[str, ...]
    read: Callable[[LogFile, float | None], SonarLog]
    magic: bytes = b""
    sniff: Callable[[bytes], bool] | None = None


def open_log(path_or_name: str | os.PathLike[str], limits: ReadLimits = DEFAULT_LIMITS) -> LogFile:
    """Open a log for a reader: resolve the name, read the head, decompress gzip, refuse empty.

    Raises
    ------
    LogFormatError
        For a missing file, one that is not a regular file (a FIFO, a device, a socket), one
        that cannot be read (naming the OS error), bad gzip data, content over ``limits``, or an
        empty (or blank) file.
    """
    path = resolve_log(path_or_name)
    source = str(path_or_name)
    suffixes = [s.lower() for s in path.suffixes]
    head = read_head(path, HEAD_BYTES, LogFormatError, source)
    content = None
    gzipped = head[:2] == GZIP_MAGIC
    if gzipped:
        content = read_bounded(path, LogFormatError, limits, source=source)
        head = content[:HEAD_BYTES]
        if suffixes and suffixes[-1] in GZIP_SUFFIXES:
            suffixes = suffixes[:-1]
    suffix = suffixes[-1] if suffixes else ""
    file = LogFile(path, source, suffix, head, gzipped, content, limits)
    if not head.strip() and (len(head) < HEAD_BYTES or not file.data().strip()):
        raise LogFormatError(source, "empty file")
    return file
