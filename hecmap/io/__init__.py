"""File formats: one module each, and the registry of log readers that :func:`load_log` walks.

Logs (each module registers one :class:`LogReader`):

* :mod:`~hecmap.io.native` — hecmap's own text log (read and :func:`save_log`);
* :mod:`~hecmap.io.rosbag` — ROS 1 and ROS 2 bags (:func:`load_bag`; a ROS 2 bag folder is
  read whole, not through the registry);
* :mod:`~hecmap.io.carmen` — CARMEN logs (:func:`load_carmen`);
* :mod:`~hecmap.io.points` — plain point files.

Other files: :mod:`~hecmap.io.mapfile` (trained maps), :mod:`~hecmap.io.floorplan` (GeoJSON
floor plans), :mod:`~hecmap.io.exports` (GeoJSON polygons, GLB meshes, the Nav2 map pair),
:mod:`~hecmap.io.mcap` (ROS messages of a map and a log, MCAP and bag writing). The formats are
specified in ``docs/formats.md``.

:func:`load_log` opens the file (a gzip-compressed one is decompressed, whatever its name), then
asks the readers of :data:`READERS` in order: first for a ``magic`` its first bytes start with,
then for its suffix, then for a ``sniff`` of its first lines. A magic is certain and wins over a
suffix: the bundled ``sonar.log`` files are native logs with CARMEN's ``.log`` suffix. A new log
format is one new module with a ``READER``, added to :data:`READERS`.
"""

from __future__ import annotations

import os

import numpy as np

from hecmap.data import resolve_log
from hecmap.errors import LogFormatError
from hecmap.io import carmen, native, points, rosbag
from hecmap.io._files import DEFAULT_LIMITS, ReadLimits, check_readings
from hecmap.io._reader import GZIP_SUFFIXES, LogFile, LogReader, open_log
from hecmap.io._text import first_word
from hecmap.io.carmen import load_carmen
from hecmap.io.native import save_log
from hecmap.io.rosbag import load_bag
from hecmap.log import Scan, SonarLog, scan_from_log

__all__ = [
    "DEFAULT_LIMITS",
    "READERS",
    "SUFFIXES",
    "LogFile",
    "LogReader",
    "ReadLimits",
    "load_bag",
    "load_carmen",
    "load_log",
    "load_scan",
    "log_as_scan",
    "open_log",
    "reader_for",
    "save_log",
]

#: The log readers, in the order they are asked (magics, suffixes and sniffs each in this order).
READERS: tuple[LogReader, ...] = (native.READER, rosbag.READER, carmen.READER, points.READER)
#: Every file suffix a log reader claims, plus gzip's: what an upload may be called.
SUFFIXES: tuple[str, ...] = tuple(
    sorted({s for reader in READERS for s in reader.suffixes} | set(GZIP_SUFFIXES))
)


def reader_for(file: LogFile) -> LogReader:
    """The reader of an opened log: by magic, else by suffix, else by sniff.

    Raises
    ------
    LogFormatError
        When no reader claims the file (the message quotes its first word).
    """
    for reader in READERS:
        if reader.magic and file.head.startswith(reader.magic):
            return reader
    for reader in READERS:
        if file.suffix in reader.suffixes:
            return reader
    for reader in READERS:
        if reader.sniff is not None and reader.sniff(file.head):
            return reader
    word = first_word(file.text())  # a file that is not text fails here, naming the line
    raise LogFormatError(file.source, f"unrecognised log format (first word {word[:40]!r})")


def load_log(
    path_or_name: str | os.PathLike[str],
    *,
    max_range: float | None = None,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> SonarLog:
    """Load a range log of any supported format (see the module docstring for how it is found).

    Parameters
    ----------
    path_or_name : path or str
        A file, or the name of a bundled environment (:func:`hecmap.data.bundled`).
    max_range : float, optional
        CARMEN laser and ROS logs only: readings at or beyond it count as no return. Default: the
        reader's own (CARMEN laser 40 m, see :func:`load_carmen`; ROS the message's
        ``range_max``). Ignored for native and point files, which carry their own.
    scan_topic, pose_topic : str, optional
        ROS bags only: the topics to read when a bag has several (:func:`load_bag`); given for
        any other format, an error.
    limits : ReadLimits
        The most a log may hold: bytes of (decompressed) content and readings. The default,
        :data:`DEFAULT_LIMITS`, is 512 MB and 40 million readings; the inspector's uploads use
        stricter ones.

    Raises
    ------
    LogFormatError
        For a missing file, one that is not a regular file, an unknown format, content over
        ``limits``, or any fault in the contents (with the line).
    """
    folder = resolve_log(path_or_name)
    try:
        is_folder = folder.is_dir()
    except OSError:  # a name too long, a symlink loop: open_log names the error
        is_folder = False
    if is_folder:  # a ROS 2 bag folder (resolve_log refuses any other folder)
        log = load_bag(
            folder,
            max_range=max_range,
            scan_topic=scan_topic,
            pose_topic=pose_topic,
            source=str(path_or_name),
        )
        check_readings(len(log), LogFormatError, str(path_or_name), limits)
        return log
    file = open_log(path_or_name, limits)
    reader = reader_for(file)
    if reader is rosbag.READER:
        log = rosbag.read_file(file, max_range, scan_topic, pose_topic)
    elif scan_topic is not None or pose_topic is not None:
        raise LogFormatError(file.source, "scan and pose topics apply to ROS bags only")
    else:
        log = reader.read(file, max_range)
    check_readings(len(log), LogFormatError, file.source, limits)
    return log


def load_scan(
    path: str | os.PathLike[str],
    *,
    scan_topic: str | None = None,
    pose_topic: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    carve: bool = False,
) -> Scan:
    """A :class:`Scan` from a file: a point file's points are taken as robot-frame points (pose
    unknown, NaN); any other log gives :func:`scan_from_log` over the whole log (its wide-beam
    returns placed on their arcs with ``carve``, for a map fitted on carved returns). The topics
    choose among a ROS bag's scans and poses (:func:`load_log`)."""
    log = load_log(path, scan_topic=scan_topic, pose_topic=pose_topic, limits=limits)
    return log_as_scan(log, path, carve=carve)


def log_as_scan(log: SonarLog, path: str | os.PathLike[str], *, carve: bool = False) -> Scan:
    """The :class:`Scan` :func:`load_scan` makes of ``log``, read from ``path`` (named in the
    error when the log has no readings)."""
    if len(log) == 0:
        raise LogFormatError(path, "no readings: a scan needs at least one")
    if log.kind == "points":
        return Scan(points=log.points(), pose=np.full(3, np.nan), source=log.source)
    return scan_from_log(log, 0, log.n_scans, carve=carve)
