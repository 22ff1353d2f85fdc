"""Atomic file writes: a reader sees the old file or the whole new one, never half of one.

What the target may be (checked before anything is written):

* missing or a regular file: the bytes go to a temporary file beside it, are fsynced and renamed
  over it (the atomic case);
* a symlink: followed, and the file it points to is written as above (the link itself stays);
* a character device (``/dev/null``, a terminal): written to directly, as ``>`` in a shell would;
  it is never renamed over;
* a folder, a FIFO, a socket or a block device: refused with :class:`OutputFileError`, nothing
  written.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from hecmap.errors import OutputFileError

__all__ = ["atomic_write", "check_target"]

#: Kinds of existing file that are refused, by the ``stat`` test that recognises them.
_REFUSED = (
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISBLK, "a block device"),
)


def check_target(path: str | os.PathLike[str]) -> tuple[Path, bool]:
    """Where a write to ``path`` lands: ``(real path, is a character device)``.

    Symlinks are followed (a dangling one names the file to create). Raises
    :class:`OutputFileError` for a folder, FIFO, socket or block device.
    """
    real = Path(os.path.realpath(path))
    try:
        mode = os.stat(real).st_mode
    except FileNotFoundError:
        return real, False
    except OSError:  # unreadable metadata: let the write itself report it
        return real, False
    for test, kind in _REFUSED:
        if test(mode):
            where = "" if real == Path(os.path.abspath(path)) else f" (it points to {real})"
            raise OutputFileError(path, f"is {kind}, not a regular file{where}; not written")
    return real, stat.S_ISCHR(mode)


def atomic_write(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``path``.

    The bytes go to a temporary file in the destination's folder, are flushed and fsynced, then
    :func:`os.replace` moves them over the destination and the folder is fsynced so the rename is
    durable. The new file keeps the old file's mode (else a normal file's ``0666`` minus the
    umask, not ``mkstemp``'s private ``0600``). On any failure or interrupt the temporary file is
    removed, the old file is left untouched and the exception propagates (``OSError`` for I/O
    faults). See the module docstring for symlinks and special files.
    """
    target, device = check_target(path)
    if device:
        with open(target, "wb", buffering=0) as fh:
            fh.write(data)
        return Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.chmod(tmp, _file_mode(target))
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_folder(target.parent)
    return Path(path)


def _file_mode(target: Path) -> int:
    """Mode for the new file: the old file's if there is one, else 0666 minus the umask.

    The umask is read from ``/proc/self/status`` (``os.umask`` can only be read by setting it,
    which races with other threads); elsewhere the common 022 is assumed.
    """
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except OSError:
        pass
    umask = 0o022
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    umask = int(line.split()[1], 8)
                    break
    except (OSError, ValueError):
        pass
    return 0o666 & ~umask


def _fsync_folder(folder: Path) -> None:
    """Make the rename durable (POSIX); silently skipped where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
