"""The error types hecmap raises for bad input, one place so callers can catch them all."""

from __future__ import annotations

import os


class HecmapError(ValueError):
    """Base of hecmap's input errors: the message names the file, line or field, and the fault."""


class LogFormatError(HecmapError):
    """A log could not be read. The message names the file, the line (when known) and the fault."""

    def __init__(self, path: str | os.PathLike[str], message: str, line: int | None = None) -> None:
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{self.path}:{line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


class MapFileError(HecmapError):
    """A map file could not be read or written (truncated, foreign, newer version, bad contents)."""

    def __init__(self, path: str | os.PathLike[str], message: str) -> None:
        self.path = str(path)
        self.reason = message
        super().__init__(f"{self.path}: {message}")


#: What the CLI and the inspector report as one line instead of a traceback.
USER_ERRORS: tuple[type[BaseException], ...] = (HecmapError, ValueError, OSError)
