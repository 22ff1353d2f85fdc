"""A map file's stored parameters are checked at load (issue 17, class 7), and what is saved
always loads (class 2).

A file from anywhere may carry ``update_epochs=10**9`` (``update`` would run for ever),
``random_state=-1`` (``update`` would fail) or ``bin_size=1e-300`` (cell indices overflow). The
property: a map file whose stored parameters were tampered with either fails to load with one
``MapFileError`` naming the file, or loads and then ``update`` runs in bounded time.
"""

from __future__ import annotations

import json
import struct
import time
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecmap.errors import MapFileError
from hecmap.io.mapfile import MAGIC, decode_map, encode_map, save_map
from hecmap.model import HECKohonen

X = np.random.default_rng(0).normal(size=(400, 2)) * [2.0, 0.3]


@pytest.fixture(scope="module")
def good() -> bytes:
    return encode_map(HECKohonen(random_state=0, epochs=20).fit(X), source="test")


def _with_params(data: bytes, **changes: Any) -> bytes:
    """The map file ``data`` with its stored parameters changed (the checksum rewritten)."""
    body = zlib.decompress(data[len(MAGIC) :])
    (n,) = struct.unpack("<I", body[:4])
    header = json.loads(body[4 : 4 + n])
    header["params"].update(changes)
    head = json.dumps(header).encode()
    return MAGIC + zlib.compress(struct.pack("<I", len(head)) + head + body[4 + n :])


REPORTED = [
    {"update_epochs": 10**9},
    {"random_state": -1},
    {"bin_size": 1e-300},
    {"eps": 1e200},
    {"split_radius": 1e300},
    {"eps": 1e-300},
    {"chunk_size": 0},
    {"retained_per_node": -5},
    {"law": "nonsense"},
    {"n_nodes": True},
]


@pytest.mark.parametrize("change", REPORTED, ids=lambda c: next(iter(c)))
def test_absurd_stored_parameters_are_refused_at_load(good: bytes, change: dict[str, Any]) -> None:
    with pytest.raises(MapFileError) as info:
        decode_map(_with_params(good, **change), "tampered.map")
    message = str(info.value)
    assert message.startswith("tampered.map: ") and "\n" not in message
    assert next(iter(change)) in message


VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.sampled_from([0, 1, 2, 3, 10, 10**5, 10**5 + 1, 2**31, 2**40]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e-300, 1e-100, 1e-12, 1e-4, 0.01, 0.5, 1.0, 1e10, 1e300]),
    st.text(max_size=5),
)
NUMERIC = [
    "n_nodes", "epochs", "rho_step", "rho_min", "eps", "learning_rate", "neighbours",
    "neighbour_rate", "neighbourhood_epochs", "alpha", "split_radius", "maturity",
    "ks_min_points", "ks_max_points", "max_nodes", "prune_below", "retained_per_node",
    "update_epochs", "chunk_size", "bin_size", "random_state",
]  # fmt: skip


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(changes=st.dictionaries(st.sampled_from(NUMERIC), VALUES, min_size=1, max_size=3))
def test_tampered_parameters_are_refused_or_the_map_updates(
    good: bytes, changes: dict[str, Any]
) -> None:
    try:
        model = decode_map(_with_params(good, **changes), "tampered.map")
    except MapFileError as exc:
        assert str(exc).startswith("tampered.map: ") and "\n" not in str(exc)
        return
    t0 = time.perf_counter()
    try:
        model.update(X[:50] + 0.1)
    except ValueError as exc:  # e.g. a span the stored eps cannot square: one clean error
        assert "\n" not in str(exc)
    assert time.perf_counter() - t0 < 30.0, changes


@pytest.mark.parametrize("change", REPORTED, ids=lambda c: next(iter(c)))
def test_a_model_that_would_not_load_is_not_saved(change: dict[str, Any], tmp_path: Path) -> None:
    model = HECKohonen(random_state=0, epochs=5).fit(X)
    target = save_map(model, tmp_path / "m.map")
    before = target.read_bytes()
    for name, value in change.items():
        setattr(model, name, value)
    with pytest.raises(MapFileError, match="not written: this model cannot be saved") as info:
        save_map(model, target)
    assert str(info.value).startswith(str(target))
    assert target.read_bytes() == before  # the last good file is kept
