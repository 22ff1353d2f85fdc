"""Tests of hecmap.io.points: point files read exactly, sniffed without a suffix, bad lines."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fakes import assert_same, write

from hecmap.errors import LogFormatError
from hecmap.io import load_log, save_log


def test_point_files_load_exactly(tmp_path: Path) -> None:
    path = write(
        tmp_path / "pts.csv", "x,y\n# a comment\n1.5,2\n\n-3 4.25  # trailing\n1e-3,-0.0\n"
    )
    log = load_log(path)
    assert log.kind == "points"
    assert log.min_range == -math.inf and log.max_range == math.inf
    np.testing.assert_array_equal(log.points(), [[1.5, 2.0], [-3.0, 4.25], [1e-3, 0.0]])
    np.testing.assert_array_equal(log.pose, 0.0)
    np.testing.assert_array_equal(log.range, 0.0)
    # a points log survives the native format too
    assert_same(load_log(save_log(log, tmp_path / "pts.log")), log)


def test_point_file_sniffed_without_extension(tmp_path: Path) -> None:
    np.testing.assert_array_equal(
        load_log(write(tmp_path / "p", "1 2\n3 4\n")).points(), [[1, 2], [3, 4]]
    )


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("1 2\n3 4 5\n", "too many fields", 2),
        ("1 2\n3\n", "too few fields", 2),
        ("x y\n1 2\n3 y\n", "not a number: 'y'", 3),
        ("1 2\ninf 3\n", "non-finite", 2),
        ("x y\n# only a header\n", "no points", None),
        ("", "empty file", None),
    ],
)
def test_point_file_errors(tmp_path: Path, text, message, line) -> None:
    with pytest.raises(LogFormatError, match=message) as info:
        load_log(write(tmp_path / "p.txt", text))
    assert info.value.line == line
