"""The error types hecmap raises for bad input, one place so callers can catch them all.

Each keeps its fields (``path``, ``reason`` and the ``line`` or ``feature`` when known) and
pickles with them, so an error can cross a process boundary (the inspector parses uploads in a
worker process) and still be caught and read as itself.
"""

from __future__ import annotations

import os
from typing import Any


def shown(text: object) -> str:
    """``text`` as it may appear in a one-line message: control and other non-printable
    characters escaped (a newline becomes ``\\n``, ESC ``\\x1b``, an undecodable byte of a file
    name ``\\udcff``), so a hostile file name can neither break the line nor drive the terminal."""
    s = os.fspath(text) if isinstance(text, os.PathLike) else text
    s = s.decode("utf-8", "backslashreplace") if isinstance(s, bytes) else str(s)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in s)


class HecmapError(ValueError):
    """Base of hecmap's input errors: the message names the file, line or field, and the fault."""


class LogFormatError(HecmapError):
    """A log could not be read. The message names the file, the line (when known) and the fault."""

    def __init__(self, path: str | os.PathLike[str], message: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{shown(self.path)}:{line}" if line is not None else shown(self.path)
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.line), self.__dict__)


class FileError(HecmapError):
    """A fault of one file, shown as ``path: reason`` (``path`` and ``reason`` kept, picklable)."""

    def __init__(self, path: str | os.PathLike[str], message: str) -> None:
        self.path = str(path)
        self.reason = message
        super().__init__(f"{shown(self.path)}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason), self.__dict__)


class MapFileError(FileError):
    """A map file could not be read or written (truncated, foreign, newer version, bad contents)."""


class OutputFileError(FileError):
    """An output hecmap will not write: a folder, FIFO, socket or block device, or the input."""


class PlanFormatError(HecmapError):
    """A floor plan could not be read. The message names the file, the feature and the fault."""

    def __init__(
        self, path: str | os.PathLike[str], message: str, feature: int | None = None
    ) -> None:
        self.path = str(path)
        self.feature = feature
        self.reason = message
        where = shown(self.path) + (f": feature {feature}" if feature is not None else "")
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.reason, self.feature), self.__dict__)


#: What the CLI and the inspector report as one line instead of a traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (HecmapError, ValueError, OSError)
