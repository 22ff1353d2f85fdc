"""Hostile files into every reader: only hecmap's documented errors, each naming the file, fast.

Complements the per-module fuzz tests (``test_io_fuzz.py``: random CARMEN/native lines and small
samples; ``test_io_mapfile.py``: map bytes, headers and payloads; ``test_floorplan.py``: random
GeoJSON features) with what they do not feed:

- the *real* logs cut at arbitrary bytes (mid-line, mid-number, mid-UTF-8) and with bytes flipped,
  including the ROS bag (a truncated or corrupted bag must not leak ``rosbags``/``struct`` errors);
- whole files in the wrong encoding (UTF-16/32, Latin-1, a stray BOM), a gzip that is not one,
  gzip around binary junk;
- point files with extreme numbers (1e308, 1e999 = inf, NaN, subnormals);
- ``load_scan`` and ``load_plan`` on random bytes, wrong encodings and absurd numbers;
- time per megabyte of every reader on junk (nothing hangs).

The rule checked everywhere: the reader either returns a valid object (finite points) or raises a
:class:`hecmap.errors.HecmapError` whose message names the file.
"""

from __future__ import annotations

import gzip
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import shared_file
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from timing import assert_linear_time

from hecmap.data import bundled
from hecmap.errors import HecmapError
from hecmap.io import load_log, load_scan
from hecmap.io._text import to_float
from hecmap.io.floorplan import load_plan
from hecmap.io.mapfile import load_map

FUZZ = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
READERS: dict[str, Callable[[Path], Any]] = {
    "load_log": load_log,
    "load_scan": load_scan,
    "load_plan": load_plan,
    "load_map": load_map,
}


def _check(reader: Callable[[Path], Any], path: Path) -> Any:
    """Run ``reader(path)``: a valid result, or a HecmapError naming the file; nothing else."""
    try:
        result = reader(path)
    except HecmapError as exc:
        assert path.name in str(exc), f"error does not name {path.name}: {exc}"
        return None
    _assert_valid(result)
    return result


def _assert_valid(result: Any) -> None:
    points = getattr(result, "points", None)
    if callable(points):  # a SonarLog
        pts = points()
        assert np.isfinite(pts).all()
        assert np.isfinite(result.pose).all()
    elif points is not None:  # a Scan
        assert np.isfinite(np.asarray(points)).all()


def _write(tmp: Path, name: str, data: bytes) -> Path:
    path = tmp / name
    path.write_bytes(data)
    return path


@pytest.fixture(scope="module")
def intel_head() -> bytes:
    """The first ~120 kB of the real intel-lab log, cut at a line end (a valid CARMEN log)."""
    data = shared_file("intel-lab/intel-corrected.log").read_bytes()[:120_000]
    return data[: data.rindex(b"\n") + 1]


@pytest.fixture(scope="module")
def room_log() -> bytes:
    return bundled()["room"].read_bytes()


@pytest.fixture(scope="module")
def plan_text() -> bytes:
    from hecmap.data import bundled_plan

    path = bundled_plan("room")
    assert path is not None
    return path.read_bytes()


def test_valid_inputs_still_load(intel_head: bytes, room_log: bytes, tmp_path: Path) -> None:
    """The fuzz seeds themselves are good files (so the tests below start from real formats)."""
    assert len(load_log(_write(tmp_path, "intel.log", intel_head)).points()) > 1000
    assert len(load_log(_write(tmp_path, "room.log", room_log))) == len(load_log("room"))
    gz = _write(tmp_path, "intel.log.gz", gzip.compress(intel_head))
    assert len(load_log(gz)) == len(load_log(tmp_path / "intel.log"))


# --- real logs, cut and corrupted -------------------------------------------------------------


@FUZZ
@given(cut=st.integers(0, 10**9), suffix=st.sampled_from([".log", ".clf", ""]))
def test_real_carmen_log_cut_anywhere(
    intel_head: bytes, tmp_path: Path, cut: int, suffix: str
) -> None:
    data = intel_head[: cut % (len(intel_head) + 1)]
    _check(load_log, _write(tmp_path, f"intel-cut{suffix}", data))


@FUZZ
@given(
    flips=st.lists(st.tuples(st.integers(0, 10**9), st.integers(0, 255)), min_size=1, max_size=8)
)
def test_real_carmen_log_with_flipped_bytes(
    intel_head: bytes, tmp_path: Path, flips: list[tuple[int, int]]
) -> None:
    data = bytearray(intel_head)
    for where, value in flips:
        data[where % len(data)] = value
    _check(load_log, _write(tmp_path, "intel-flipped.log", bytes(data)))


@FUZZ
@given(cut=st.integers(0, 10**9), flips=st.lists(st.integers(0, 10**9), max_size=4))
def test_native_log_cut_and_flipped(
    room_log: bytes, tmp_path: Path, cut: int, flips: list[int]
) -> None:
    data = bytearray(room_log[: cut % (len(room_log) + 1)])
    for where in flips:
        if data:
            data[where % len(data)] ^= 0x5A
    path = _write(tmp_path, "room-broken.log", bytes(data))
    _check(load_log, path)
    _check(load_scan, path)


BAG_CUTS = [0, 13, 100, 4096, 4097, 65_536, 200_000, 400_000, 700_000, 751_503]


@pytest.mark.parametrize("cut", BAG_CUTS)
def test_real_bag_truncated(tmp_path: Path, cut: int) -> None:
    data = shared_file("crazyflie-multiranger/rice.bag").read_bytes()
    path = _write(tmp_path, "rice-cut.bag", data[:cut])
    assert_linear_time(lambda: _check(load_log, path), data[:cut], f"rice.bag cut at {cut}")


@pytest.mark.parametrize("seed", range(6))
def test_real_bag_with_corrupted_bytes(tmp_path: Path, seed: int) -> None:
    data = bytearray(shared_file("crazyflie-multiranger/rice.bag").read_bytes())
    rng = np.random.default_rng(seed)
    # Corrupt a run of bytes in the header/index region (seeds 0-2) or inside the data (3-5).
    start = int(rng.integers(0, 8192)) if seed < 3 else int(rng.integers(8192, len(data) - 64))
    data[start : start + 32] = rng.bytes(32)
    _check(load_log, _write(tmp_path, "rice-corrupt.bag", bytes(data)))


# --- encodings and fake compression -------------------------------------------------------------


@pytest.mark.parametrize("encoding", ["utf-16", "utf-16-le", "utf-32", "utf-8-sig", "cp1252"])
@pytest.mark.parametrize("reader", ["load_log", "load_scan", "load_plan"])
def test_wrong_encodings(
    room_log: bytes, plan_text: bytes, tmp_path: Path, encoding: str, reader: str
) -> None:
    source = plan_text if reader == "load_plan" else room_log
    text = source.decode("utf-8").replace("room", "salle résumé ✓" if encoding != "cp1252" else "é")
    suffix = ".geojson" if reader == "load_plan" else ".log"
    data = text.encode(encoding, errors="replace")
    _check(READERS[reader], _write(tmp_path, f"encoded-{encoding}{suffix}", data))


@pytest.mark.parametrize(
    ("name", "make"),
    [
        ("plain-text-named.log.gz", lambda raw: raw),
        ("magic-then-junk.log.gz", lambda raw: b"\x1f\x8b\x08\x00" + raw[:500]),
        ("magic-only.log", lambda raw: b"\x1f\x8b"),
        ("gzip-of-junk.log.gz", lambda raw: gzip.compress(np.random.default_rng(1).bytes(9000))),
        ("gzip-of-gzip.log.gz", lambda raw: gzip.compress(gzip.compress(raw))),
        ("gzip-cut.log.gz", lambda raw: gzip.compress(raw)[:-9]),
        ("gzip-bad-crc.log.gz", lambda raw: gzip.compress(raw)[:-8] + b"\0" * 8),
    ],
)
@pytest.mark.parametrize("reader", ["load_log", "load_scan", "load_map", "load_plan"])
def test_gzip_that_is_not_one(
    room_log: bytes, tmp_path: Path, name: str, make: Callable[[bytes], bytes], reader: str
) -> None:
    path = _write(tmp_path, name, make(room_log))
    result = _check(READERS[reader], path)
    if name == "plain-text-named.log.gz" and reader == "load_log":
        assert result is not None  # content sniffing: a plain log with a .gz name still loads


# --- numbers -------------------------------------------------------------------------------------

EXTREME = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["1e308", "-1e308", "1e999", "-1e999", "nan", "NaN", "inf", "5e-324", "0x10"]),
)


@FUZZ
@given(rows=st.lists(st.tuples(EXTREME, EXTREME), min_size=1, max_size=30))
@example(rows=[("0x10", "0x10"), (0.0, 0.0)])  # found by hypothesis: a header, then a point
def test_point_files_with_extreme_numbers(tmp_path: Path, rows: list[tuple[Any, Any]]) -> None:
    text = "".join(f"{x} {y}\n" for x, y in rows)
    path = _write(tmp_path, "extreme.txt", text.encode())
    log = _check(load_log, path)
    if log is not None:  # every value was a finite number: the points are those numbers
        if all(to_float(str(v)) is None for v in rows[0]):
            rows = rows[1:]  # a first line of two words ("0x10 0x10") is the allowed header
        expected = np.array([[float(x), float(y)] for x, y in rows])
        assert np.isfinite(expected).all()
        np.testing.assert_array_equal(log.points(), expected)
    _check(load_scan, path)


@FUZZ
@given(value=EXTREME, field=st.integers(0, 9), line=st.integers(0, 200))
def test_native_log_field_with_extreme_number(
    room_log: bytes, tmp_path: Path, value: Any, field: int, line: int
) -> None:
    lines = room_log.decode().splitlines(keepends=True)
    body = [i for i, ln in enumerate(lines) if not ln.startswith("#")]
    k = body[line % len(body)]
    tokens = lines[k].split()
    tokens[field % len(tokens)] = str(value)
    lines[k] = " ".join(tokens) + "\n"
    _check(load_log, _write(tmp_path, "room-extreme.log", "".join(lines).encode()))


@FUZZ
@given(value=EXTREME, which=st.integers(0, 10**6))
def test_plan_coordinate_with_extreme_number(
    plan_text: bytes, tmp_path: Path, value: Any, which: int
) -> None:
    import re

    text = plan_text.decode()
    numbers = list(re.finditer(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?", text))
    m = numbers[which % len(numbers)]
    token = value if isinstance(value, str) else json.dumps(value)
    path = _write(
        tmp_path, "plan-extreme.geojson", (text[: m.start()] + token + text[m.end() :]).encode()
    )
    plan = _check(load_plan, path)
    if plan is not None:
        assert all(math.isfinite(v) for v in plan.bounds)


def test_plan_nested_too_deeply(tmp_path: Path) -> None:
    _check(load_plan, _write(tmp_path, "deep.geojson", b"[" * 200_000 + b"]" * 200_000))


# --- random bytes and time per megabyte ----------------------------------------------------------


@FUZZ
@given(
    blob=st.binary(max_size=2000),
    reader=st.sampled_from(sorted(READERS)),
    suffix=st.sampled_from(["", ".log", ".txt", ".bag", ".geojson", ".hecmap", ".gz", ".json"]),
)
def test_random_bytes_into_every_reader(
    tmp_path: Path, blob: bytes, reader: str, suffix: str
) -> None:
    _check(READERS[reader], _write(tmp_path, f"random{suffix}", blob))


JUNK_MB = 2


@pytest.mark.parametrize("reader", sorted(READERS))
@pytest.mark.parametrize("kind", ["random-bytes", "numeric-lines", "one-long-line"])
def test_time_per_megabyte_is_bounded(tmp_path: Path, reader: str, kind: str) -> None:
    rng = np.random.default_rng(3)
    size = JUNK_MB << 20
    if kind == "random-bytes":
        data = rng.bytes(size)
    elif kind == "numeric-lines":  # looks like a point file until the very last line
        rows = rng.uniform(-50, 50, size=(size // 24, 2))
        data = ("".join(f"{x:.6f} {y:.6f}\n" for x, y in rows) + "1.0 oops\n").encode()
    else:
        data = b"1" * size
    path = _write(tmp_path, f"junk-{kind}.{'geojson' if reader == 'load_plan' else 'txt'}", data)
    assert_linear_time(lambda: _check(READERS[reader], path), data, f"{reader} on {kind}")
