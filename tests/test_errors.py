"""Tests of hecmap.errors: every error type pickles with its fields (it crosses processes)."""

from __future__ import annotations

import copy
import pickle
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

import hecmap.errors as errors
from hecmap.errors import (
    FileError,
    HecmapError,
    LogFormatError,
    MapFileError,
    OutputFileError,
    PlanFormatError,
    shown,
)

CASES = [
    HecmapError("room.map: bad"),
    LogFormatError("a/room.log", "not a number: 'x'", 12),
    LogFormatError(Path("b.bag"), "unreadable ROS bag"),
    FileError("room.map", "truncated file"),
    MapFileError("room.map", "truncated file"),
    PlanFormatError("plan.geojson", "a path must be a LineString", 3),
    PlanFormatError("<geojson text>", "not JSON"),
    OutputFileError("fifo", "is a FIFO (named pipe), not a regular file; not written"),
]
FIELDS = ("args", "path", "line", "feature", "reason")


def _same(a: BaseException, b: BaseException) -> None:
    assert type(a) is type(b) and str(a) == str(b)
    for name in FIELDS:
        assert getattr(a, name, None) == getattr(b, name, None), name


@pytest.mark.parametrize("error", CASES, ids=lambda e: type(e).__name__)
def test_errors_round_trip_through_pickle_with_their_fields(error: HecmapError) -> None:
    error.add_note("while loading the inspector")
    for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
        back = pickle.loads(pickle.dumps(error, protocol))
        _same(back, error)
        assert back.__notes__ == ["while loading the inspector"]
    _same(copy.copy(error), error)
    assert isinstance(pickle.loads(pickle.dumps(error)), ValueError)


def test_every_error_type_is_covered() -> None:
    types = {
        v
        for v in vars(errors).values()
        if isinstance(v, type) and issubclass(v, BaseException) and v.__module__ == errors.__name__
    }
    assert types == {type(e) for e in CASES}


def _raise(path: str) -> None:
    raise LogFormatError(path, "bad header", 2)


def test_an_error_raised_in_a_worker_process_arrives_as_itself() -> None:
    with ProcessPoolExecutor(max_workers=1) as pool:
        future = pool.submit(_raise, "up.log")
        with pytest.raises(LogFormatError) as info:
            future.result()
    assert (info.value.path, info.value.line, info.value.reason) == ("up.log", 2, "bad header")


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("plain.log", "plain.log"),
        ("two\nlines.log", "two\\nlines.log"),
        ("\x1b[31mred.log", "\\x1b[31mred.log"),
        ("bad\udcffbyte.log", "bad\\udcffbyte.log"),
        (b"raw\xff.log", "raw\\xff.log"),
        (Path("tab\there"), "tab\\there"),
    ],
)
def test_names_in_messages_are_escaped_to_one_printable_line(name: object, expected: str) -> None:
    assert shown(name) == expected
    for error in (LogFormatError(name, "bad", 3), MapFileError(name, "bad")):  # type: ignore[arg-type]
        text = str(error)
        assert text.isprintable() and "\n" not in text
        assert error.path == str(name)  # the field keeps the real name
