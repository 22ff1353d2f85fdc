"""Tests of hecmap.io.native: the exact round trip, atomic saves, bad input named by line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fakes import FIELDS, assert_same, random_log, write
from hypothesis import given, settings
from hypothesis import strategies as st

from hecmap.errors import LogFormatError
from hecmap.io import load_log, save_log
from hecmap.io.native import NATIVE_MAGIC
from hecmap.log import SonarLog


def test_native_round_trip_is_exact(tmp_path: Path) -> None:
    log = random_log(500)
    log.pose[0, 0] = -0.0
    log.range[1] = 1e-300
    log.range[2] = 0.1 + 0.2
    path = save_log(log, tmp_path / "a.log")
    text = path.read_text()
    assert text.startswith(NATIVE_MAGIC + "\n")
    assert "0.30000000000000004" in text  # shortest round-trip repr, human-readable
    assert_same(load_log(path), log)


def test_native_round_trip_source_with_quotes_and_newlines(tmp_path: Path) -> None:
    log = random_log(5)
    odd = SonarLog(
        **{
            **{f: getattr(log, f) for f in FIELDS},
            "max_range": math.inf,
            "min_range": -math.inf,
            "beam_width": 0.0,
            "source": 'a "b"\nc ü',
            "kind": "laser",
        }
    )
    back = load_log(save_log(odd, tmp_path / "odd.log"))
    assert_same(back, odd)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=False, allow_infinity=False),
            st.floats(allow_nan=False, allow_infinity=False),
            st.floats(min_value=0.0, allow_nan=False),
        ),
        min_size=0,
        max_size=20,
    )
)
def test_native_round_trip_property(tmp_path_factory: pytest.TempPathFactory, rows) -> None:
    n = len(rows)
    arr = np.array(rows, dtype=np.float64).reshape(n, 3)
    log = SonarLog(
        time=arr[:, 0].copy(),
        scan=np.arange(n, dtype=np.int64),
        transducer=np.zeros(n, dtype=np.int64),
        pose=arr[:, [0, 1, 0]].copy(),
        range=arr[:, 2].copy(),
        bearing=arr[:, 1].copy(),
        offset=arr[:, :2].copy(),
        max_range=6.5,
    )
    path = tmp_path_factory.mktemp("rt") / "p.log"
    assert_same(load_log(save_log(log, path)), log)


def test_save_log_is_atomic_and_leaves_no_temp_files(tmp_path: Path) -> None:
    target = tmp_path / "x.log"
    save_log(random_log(10), target)
    before = target.read_bytes()
    bad = random_log(10)
    bad.pose[3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite pose"):
        save_log(bad, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.log"]


@pytest.mark.parametrize(
    ("edit", "message", "line"),
    [
        (lambda t: t.replace(NATIVE_MAGIC, "# hecmap-log 9"), "version '9' is not supported", 1),
        (lambda t: t.replace("# kind sonar", "# kind radar"), "kind must be one of", 2),
        (lambda t: t.replace("# max_range 6.0", "# max_range six"), "not a number", 4),
        (lambda t: t.replace("# beam_width", "# beam_wide"), "unknown header key", 6),
        (lambda t: t.replace('# source "test"\n', ""), "'source' missing", 6),
        (lambda t: t.replace('# source "test"', "# source test"), "JSON string", 3),
        (lambda t: t.replace("offset_x offset_y", "offset_x"), "columns must be", 7),
        (lambda t: t + "1 2 3\n", "too few fields", 12),
        (lambda t: t + "1 0 0 0 0 0 1 0 0 0 9\n", "too many fields", 12),
        (lambda t: t + "1 0 0 x 0 0 1 0 0 0\n", "not a number: 'x'", 12),
        (lambda t: t + "1 0 0 nan 0 0 1 0 0 0\n", "non-finite", 12),
        (lambda t: t + "1 0.5 0 0 0 0 1 0 0 0\n", "scan index", 12),
        (lambda t: t + "1 0 -1 0 0 0 1 0 0 0\n", "transducer index", 12),
    ],
)
def test_native_bad_input_names_line_and_fault(tmp_path: Path, edit, message, line) -> None:
    text = save_log(random_log(4), tmp_path / "good.log").read_text()
    path = write(tmp_path / "bad.log", edit(text))
    with pytest.raises(LogFormatError, match=message) as info:
        load_log(path)
    assert info.value.line == line
    assert str(path) in str(info.value)
