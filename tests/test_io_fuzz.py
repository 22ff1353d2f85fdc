"""Fuzz the text loaders: random, mutated or truncated input raises LogFormatError, nothing else.

Set ``HECMAP_FUZZ_EXAMPLES`` for a longer run (default 150 examples per test).
"""

from __future__ import annotations

import gzip
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from timing import assert_linear_time

from hecmap.errors import LogFormatError
from hecmap.io import load_log, save_log
from hecmap.log import SonarLog

FUZZ = settings(
    max_examples=int(os.environ.get("HECMAP_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

NAMES = [
    "FLASER", "RLASER", "ROBOTLASER1", "ROBOTLASER2", "RAWLASER1", "RAWLASER3", "SONAR",
    "ODOM", "PARAM", "NEFF", "SYNC", "TRUEPOS", "LASER3", "#", "# hecmap-log 1", "x,y", "BOGUS",
]  # fmt: skip
TOKENS = st.one_of(
    st.sampled_from(["0", "1", "2", "3", "180", "-1", "nan", "inf", "-inf", "1e999", "host",
                     "0.5", "1.5e-3", "x", "²", "١", "1_0", "0x10", "", ",", "#"]),
    st.integers(-5, 400).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=6),
)  # fmt: skip


def _sample_native() -> str:
    n = 6
    log = SonarLog(
        time=np.arange(n, dtype=float),
        scan=np.repeat([0, 1], 3),
        transducer=np.tile([0, 1, 2], 2),
        pose=np.ones((n, 3)),
        range=np.array([1.0, 2.0, math.inf, 0.5, 6.0, 3.0]),
        bearing=np.linspace(0, 1, n),
        offset=np.zeros((n, 2)),
        max_range=6.0,
        beam_width=0.4,
        source="fuzz",
    )
    with tempfile.TemporaryDirectory() as d:
        return save_log(log, Path(d) / "s.log").read_text()


SAMPLES = {
    ".log": _sample_native(),
    ".clf": "\n".join(
        [
            "# CARMEN Logfile",
            "PARAM robot_max_sonar 5.0 h 0",
            "ODOM 0 0 0 0 0 0 0.0 h 0.0",
            "FLASER 4 1.0 2.0 3.0 81.9 0.1 0.2 0.3 0.1 0.2 0.3 1.0 h 1.0",
            "NEFF 3.2",
            "ROBOTLASER1 0 -1.5 3.1 1.0 20 0.01 0 3 1 2 3 1 7 0.1 0 0 0 0 0 0 0 0 0 0 2.0 h 2.0",
            "RAWLASER1 0 -1.5 3.1 1.0 20 0.01 0 2 1 2 0 2.5 h 2.5",
            "SONAR 0.4 2 1.5 7.0 0.1 0.0 0.0 0.0 0.1 1.57 3.0 h 3.0",
            "ODOM 1 0 0.5 0 0 0 4.0 h 4.0",
            "",
        ]
    ),
    ".txt": "x,y\n# points\n1,2\n3.5 -4\n\n5e-1,6\n",
}


def _only_log_format_errors(text_or_bytes: str | bytes, suffix: str) -> None:
    data = text_or_bytes.encode() if isinstance(text_or_bytes, str) else text_or_bytes
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"fuzz{suffix}"
        path.write_bytes(data)
        try:
            log = load_log(path)
        except LogFormatError as exc:
            assert exc.path == str(path)
            assert exc.line is None or exc.line >= 1
            return
        assert isinstance(log, SonarLog)
        assert log.time.shape == log.range.shape
        log.points()


@FUZZ
@given(
    st.lists(
        st.tuples(st.sampled_from(NAMES), st.lists(TOKENS, max_size=12)), min_size=1, max_size=8
    ),
    st.sampled_from(["", ".log", ".clf", ".txt", ".csv"]),
)
def test_random_lines(lines: list[tuple[str, list[str]]], suffix: str) -> None:
    text = "\n".join(" ".join([name, *tokens]) for name, tokens in lines)
    _only_log_format_errors(text, suffix)


@FUZZ
@given(st.sampled_from(sorted(SAMPLES)), st.data())
def test_truncated_and_mutated_samples(suffix: str, data: st.DataObject) -> None:
    text = SAMPLES[suffix]
    cut = data.draw(st.integers(0, len(text)))
    _only_log_format_errors(text[:cut], suffix)
    lines = text.split("\n")
    k = data.draw(st.integers(0, len(lines) - 1))
    tokens = lines[k].split(" ")
    j = data.draw(st.integers(0, max(len(tokens) - 1, 0)))
    action = data.draw(st.sampled_from(["replace", "drop", "duplicate"]))
    if action == "replace":
        tokens[j] = data.draw(TOKENS)
    elif action == "drop":
        del tokens[j]
    else:
        tokens.insert(j, tokens[j] if tokens else "1")
    lines[k] = " ".join(tokens)
    _only_log_format_errors("\n".join(lines), suffix)


@FUZZ
@given(
    st.binary(max_size=400), st.sampled_from(["", ".log", ".txt", ".clf", ".bag", ".mcap", ".db3"])
)
def test_random_bytes(blob: bytes, suffix: str) -> None:
    _only_log_format_errors(blob, suffix)


@FUZZ
@given(st.sampled_from(sorted(SAMPLES)), st.integers(0, 400))
def test_truncated_gzip(suffix: str, cut: int) -> None:
    blob = gzip.compress(SAMPLES[suffix].encode())
    _only_log_format_errors(blob[: min(cut, len(blob))], suffix + ".gz")


def test_samples_themselves_load() -> None:
    with tempfile.TemporaryDirectory() as d:
        for suffix, text in SAMPLES.items():
            path = Path(d) / f"ok{suffix}"
            path.write_text(text)
            assert len(load_log(path)) > 0


@pytest.mark.parametrize("where", ["first", "last"])
def test_time_per_megabyte_is_bounded(tmp_path: Path, where: str) -> None:
    # ~2 MB of FLASER lines with one bad token: found (and named) quickly wherever it is.
    rng = np.random.default_rng(0)
    line = "FLASER 180 " + " ".join(f"{r:.2f}" for r in rng.uniform(0, 10, 180))
    line += " 0 0 0 0 0 0 1.0 host 1.0"
    lines = [line] * 2000
    bad = 0 if where == "first" else len(lines) - 1
    lines[bad] = lines[bad].replace(" 0 0 0 0 0 0 ", " 0 0 zero 0 0 0 ", 1)
    path = tmp_path / "big.log"
    path.write_text("\n".join(lines))
    with pytest.raises(LogFormatError, match="'zero'") as info:
        load_log(path)
    assert info.value.line == bad + 1

    def read() -> None:
        with pytest.raises(LogFormatError):
            load_log(path)

    assert_linear_time(read, path.read_bytes(), f"a 2 MB log with a bad token {where}")
