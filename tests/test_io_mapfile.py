"""The map file: exact round trips, clear errors on bad files, and atomic writes under faults."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import textwrap
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from timing import assert_linear_time

from hecmap.errors import MapFileError
from hecmap.io import mapfile
from hecmap.io.mapfile import (
    MAGIC,
    MAP_FORMAT,
    MAP_FORMAT_VERSION,
    decode_map,
    encode_map,
    load_map,
    read_header,
    save_map,
)
from hecmap.model import EuclideanKohonen, HECKohonen

LEARNED = ("means_", "covariances_", "counts_", "retained_points_", "retained_labels_")


def _blobs(d: int = 2, n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = np.array([[0.0] * d, [4.0] + [0.0] * (d - 1), [0.0, 4.0] + [1.0] * (d - 2)])
    scale = np.array([1.0, 0.2] + [0.5] * (d - 2))
    return np.concatenate([c + rng.normal(size=(n // 3, d)) * scale for c in centres])


@pytest.fixture(scope="module")
def model() -> HECKohonen:
    return HECKohonen(n_nodes=3, epochs=25, random_state=1).fit(_blobs())


def _body(data: bytes) -> tuple[dict, bytes]:
    body = zlib.decompress(data[len(MAGIC) :])
    (n,) = struct.unpack("<I", body[:4])
    return json.loads(body[4 : 4 + n]), body[4 + n :]


def _pack(header: dict, payload: bytes) -> bytes:
    head = json.dumps(header).encode()
    return MAGIC + zlib.compress(struct.pack("<I", len(head)) + head + payload)


def _assert_same(a: HECKohonen, b: HECKohonen) -> None:
    for name in LEARNED:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert np.array_equal(x, y), name
    assert a.get_params() == b.get_params()
    assert (a.n_epochs_, a.rho_, a.n_features_in_) == (b.n_epochs_, b.rho_, b.n_features_in_)


# ------------------------------------------------------------------------- round trips
def test_round_trip_is_exact(model: HECKohonen, tmp_path: Path) -> None:
    path = save_map(model, tmp_path / "m.hecmap", source="blobs", extra={"note": "t"})
    loaded = load_map(path)
    assert type(loaded) is HECKohonen
    _assert_same(model, loaded)
    X = _blobs(seed=5)
    assert np.array_equal(model.predict(X), loaded.predict(X))
    assert np.array_equal(model.score_samples(X), loaded.score_samples(X))
    assert loaded.history_ == []


def test_round_trip_3d_and_euclidean(tmp_path: Path) -> None:
    m3 = HECKohonen(n_nodes=2, epochs=15, random_state=0).fit(_blobs(d=3))
    _assert_same(m3, load_map(save_map(m3, tmp_path / "a.hecmap")))
    eu = EuclideanKohonen(n_nodes=12, epochs=10, random_state=0).fit(_blobs())
    back = load_map(save_map(eu, tmp_path / "b.hecmap"))
    assert type(back) is EuclideanKohonen
    _assert_same(eu, back)
    assert np.array_equal(eu.score_samples(_blobs()), back.score_samples(_blobs()))


def test_loaded_map_keeps_learning(model: HECKohonen, tmp_path: Path) -> None:
    loaded = load_map(save_map(model, tmp_path / "m.hecmap"))
    loaded.update(_blobs(seed=9)[:50] + 0.1)
    assert np.all(np.isfinite(loaded.means_))


def test_header_holds_provenance(model: HECKohonen, tmp_path: Path) -> None:
    path = save_map(model, tmp_path / "m.hecmap", source="room", extra={"seconds": 1.5})
    head = read_header(path)
    assert head["format"] == MAP_FORMAT and head["version"] == MAP_FORMAT_VERSION
    assert head["source"] == "room" and head["extra"] == {"seconds": 1.5}
    assert head["n_nodes"] == model.means_.shape[0] and head["n_features"] == 2
    assert head["params"]["random_state"] == 1 and head["model"] == "HECKohonen"
    assert head["date"].endswith("Z") and head["hecmap"]


def test_without_retained_points_is_smaller(model: HECKohonen) -> None:
    full, nodes = encode_map(model), encode_map(model, retained=False)
    assert len(nodes) < len(full)
    back = decode_map(nodes)
    assert back.retained_points_.shape == (0, 2) and back.retained_labels_.shape == (0,)
    assert np.array_equal(back.means_, model.means_)


def test_generator_random_state_is_not_stored(tmp_path: Path) -> None:
    m = HECKohonen(n_nodes=2, epochs=3, random_state=np.random.default_rng(0)).fit(_blobs())
    head = read_header(save_map(m, tmp_path / "g.hecmap"))
    assert head["params"]["random_state"] is None
    assert head["params_not_stored"] == ["random_state"]


def test_unfitted_model_and_bad_extra_refused(model: HECKohonen, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="fitted"):
        save_map(HECKohonen(), tmp_path / "x.hecmap")
    with pytest.raises(ValueError, match="JSON"):
        save_map(model, tmp_path / "x.hecmap", extra={"x": object()})
    assert not (tmp_path / "x.hecmap").exists()


# ------------------------------------------------------------------------- bad files
def test_missing_folder_and_empty(tmp_path: Path) -> None:
    with pytest.raises(MapFileError, match="no such map file"):
        load_map(tmp_path / "nope.hecmap")
    with pytest.raises(MapFileError, match="folder"):
        load_map(tmp_path)
    (tmp_path / "e").write_bytes(b"")
    with pytest.raises(MapFileError, match="empty file"):
        load_map(tmp_path / "e")


def test_foreign_files(tmp_path: Path) -> None:
    np.savez(tmp_path / "x.npz", means=np.zeros((2, 2)))
    with pytest.raises(MapFileError, match="zip/npz") as exc:
        load_map(tmp_path / "x.npz")
    assert str(tmp_path / "x.npz") in str(exc.value)
    (tmp_path / "t.log").write_text("SONAR 1 2 3\n")
    with pytest.raises(MapFileError, match="not a hecmap map file"):
        load_map(tmp_path / "t.log")


def test_every_truncation_is_refused(model: HECKohonen, tmp_path: Path) -> None:
    data = encode_map(model)
    path = tmp_path / "cut.hecmap"
    for n in sorted(set(np.linspace(0, len(data) - 1, 60).astype(int)) | {1, 7, 8, 9}):
        path.write_bytes(data[:n])
        with pytest.raises(MapFileError) as exc:
            load_map(path)
        assert str(path) in str(exc.value)


def test_trailing_garbage_refused(model: HECKohonen) -> None:
    with pytest.raises(MapFileError, match="unexpected bytes"):
        decode_map(encode_map(model) + b"xx")


def test_wrong_format_name_and_newer_version(model: HECKohonen) -> None:
    head, payload = _body(encode_map(model))
    with pytest.raises(MapFileError, match="format 'other'"):
        decode_map(_pack({**head, "format": "other"}, payload))
    with pytest.raises(MapFileError, match=r"newer hecmap.*upgrade"):
        decode_map(_pack({**head, "version": MAP_FORMAT_VERSION + 1, "hecmap": "9.0"}, payload))
    with pytest.raises(MapFileError, match="version"):
        decode_map(_pack({**head, "version": "1"}, payload))


def _with(model: HECKohonen, **attrs: np.ndarray) -> bytes:
    """A hostile file: the map with ``attrs`` replaced, encoded without the save-time check."""
    clone = decode_map(encode_map(model))
    for name, value in attrs.items():
        setattr(clone, name, value)
    return mapfile._encode(clone)


def test_content_checks_name_field_and_node(model: HECKohonen) -> None:
    k = model.means_.shape[0]
    means = model.means_.copy()
    means[1, 0] = np.nan
    with pytest.raises(MapFileError, match=r"'means_' holds NaN or inf \(node 1\)"):
        decode_map(_with(model, means_=means))
    cov = model.covariances_.copy()
    cov[k - 1] = -np.eye(2)
    with pytest.raises(MapFileError, match=f"not positive-definite at node {k - 1}"):
        decode_map(_with(model, covariances_=cov))
    cov = model.covariances_.copy()
    cov[0, 0, 1] += 1.0
    with pytest.raises(MapFileError, match="not symmetric at node 0"):
        decode_map(_with(model, covariances_=cov))
    with pytest.raises(MapFileError, match=r"'covariances_' has shape"):
        decode_map(_with(model, covariances_=model.covariances_[:, :1, :1].copy()))
    counts = model.counts_.copy()
    counts[0] = -1
    with pytest.raises(MapFileError, match="negative at node 0"):
        decode_map(_with(model, counts_=counts))
    labels = model.retained_labels_.copy()
    labels[0] = k
    with pytest.raises(MapFileError, match="retained_labels_"):
        decode_map(_with(model, retained_labels_=labels))
    with pytest.raises(MapFileError, match="rho_"):
        decode_map(_with(model, rho_=2.0))


def test_bad_parameters_refused(model: HECKohonen) -> None:
    head, payload = _body(encode_map(model))
    with pytest.raises(MapFileError, match="training parameters"):
        decode_map(_pack({**head, "params": {**head["params"], "bogus": 1}}, payload))
    with pytest.raises(MapFileError, match="training parameters"):
        decode_map(_pack({**head, "params": {**head["params"], "eps": -1.0}}, payload))


def test_huge_declared_shape_does_not_allocate(model: HECKohonen) -> None:
    head, payload = _body(encode_map(model))
    head["arrays"][0]["shape"] = [2**30, 2**30 - 1]
    with pytest.raises(MapFileError, match="refused"):
        decode_map(_pack(head, payload))


def test_compression_bomb_and_big_noise_fail_fast(model: HECKohonen) -> None:
    """A small file inflating to 128 MiB, or megabytes of noise, are refused in bounded time."""
    head, payload = _body(encode_map(model))
    bomb_stream = zlib.compressobj(1)
    head_bytes = json.dumps(head).encode()
    parts = [bomb_stream.compress(struct.pack("<I", len(head_bytes)) + head_bytes + payload)]
    zeros = bytes(1 << 20)
    parts += [bomb_stream.compress(zeros) for _ in range(128)]
    bomb = MAGIC + b"".join(parts) + bomb_stream.flush()
    assert len(bomb) < 2 << 20
    noise = MAGIC + np.random.default_rng(0).bytes(4 << 20)
    big_header = MAGIC + zlib.compress(struct.pack("<I", 1 << 30) + b"{" * 1000)
    for blob, message in (
        (bomb, "unexpected bytes"),
        (noise, "corrupt|bad map header"),
        (big_header, "declares"),
    ):

        def read(blob: bytes = blob, message: str = message) -> None:
            with pytest.raises(MapFileError, match=message):
                decode_map(blob)

        assert_linear_time(read, blob, f"decode_map ({message})")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=600))
def test_fuzz_random_bytes(data: bytes) -> None:
    for blob in (data, MAGIC + data, MAGIC + zlib.compress(data)):
        with pytest.raises(MapFileError):
            decode_map(blob)


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**40), 2**40)
    | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=6,
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_fuzz_header_and_payload(model: HECKohonen, data: st.DataObject) -> None:
    """Mutated headers and payloads (past the checksum) raise MapFileError or load a valid map."""
    head, payload = _body(encode_map(model))
    kind = data.draw(st.sampled_from(["top", "array", "param", "attr", "payload"]))
    if kind == "top":
        head[data.draw(st.sampled_from(sorted(head)))] = data.draw(_JSON)
    elif kind == "array":
        entry = data.draw(st.sampled_from(head["arrays"]))
        entry[data.draw(st.sampled_from(["name", "dtype", "shape", "offset"]))] = data.draw(_JSON)
    elif kind == "param":
        head["params"][data.draw(st.sampled_from(sorted(head["params"])))] = data.draw(_JSON)
    elif kind == "attr":
        head["attributes"][data.draw(st.sampled_from(sorted(head["attributes"])))] = data.draw(
            _JSON
        )
    else:
        raw = bytearray(payload)
        pos = data.draw(st.integers(0, len(raw) - 1))
        raw[pos : pos + 8] = data.draw(st.binary(min_size=1, max_size=8))
        payload = bytes(raw)
    try:
        loaded = decode_map(_pack(head, payload))
    except MapFileError:
        return
    assert np.all(np.isfinite(loaded.means_))
    assert np.all(np.linalg.eigvalsh(loaded.covariances_) > 0)


# ------------------------------------------------------------------------- atomic writes
def test_failed_replace_keeps_old_file(
    model: HECKohonen, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_map(model, tmp_path / "m.hecmap", source="old")
    before = path.read_bytes()
    other = HECKohonen(n_nodes=2, epochs=3, random_state=4).fit(_blobs(seed=3))

    def boom(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(mapfile.os, "replace", boom)
    with pytest.raises(MapFileError, match="No space left") as exc:
        save_map(other, path, source="new")
    assert str(path) in str(exc.value)
    assert path.read_bytes() == before
    assert read_header(path)["source"] == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.hecmap"]  # temp removed


def test_failed_write_keeps_old_file(
    model: HECKohonen, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_map(model, tmp_path / "m.hecmap")
    before = path.read_bytes()

    def fail_fsync(fd: int) -> None:
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(mapfile.os, "fsync", fail_fsync)
    with pytest.raises(MapFileError, match="Input/output"):
        save_map(model, path, source="new")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.hecmap"]


def test_interrupt_mid_write_keeps_old_file(
    model: HECKohonen, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = save_map(model, tmp_path / "m.hecmap")
    before = path.read_bytes()

    def interrupt(fd: int) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(mapfile.os, "fsync", interrupt)
    with pytest.raises(KeyboardInterrupt):
        save_map(model, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.hecmap"]


def test_save_into_folder_or_missing_folder(model: HECKohonen, tmp_path: Path) -> None:
    with pytest.raises(MapFileError, match="folder"):
        save_map(model, tmp_path)
    with pytest.raises(MapFileError, match="could not write"):
        save_map(model, tmp_path / "no" / "such" / "m.hecmap")


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX signals")
def test_process_killed_mid_save_keeps_old_file(model: HECKohonen, tmp_path: Path) -> None:
    """A real kill -9 after the new bytes are written but before the rename."""
    path = save_map(model, tmp_path / "m.hecmap", source="old")
    before = path.read_bytes()
    script = textwrap.dedent(
        f"""
        import os, sys, time
        import numpy as np
        from hecmap.io import mapfile
        from hecmap.model import HECKohonen
        X = np.random.default_rng(0).normal(size=(300, 2))
        m = HECKohonen(n_nodes=2, epochs=3, random_state=0).fit(X)
        def stall(fd):
            print("writing", flush=True)
            time.sleep(60)
        mapfile.os.fsync = stall
        mapfile.save_map(m, {str(path)!r}, source="new")
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.strip() == "writing", proc.stderr.read() if proc.stderr else ""
        tmp = [p for p in tmp_path.iterdir() if p.name != "m.hecmap"]
        assert len(tmp) == 1 and tmp[0].stat().st_size > 0  # the half-done save exists
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    time.sleep(0.05)
    assert path.read_bytes() == before
    loaded = load_map(path)
    assert read_header(path)["source"] == "old"
    _assert_same(model, loaded)


@pytest.mark.skipif(os.name != "posix", reason="POSIX file modes")
def test_saved_file_has_a_normal_mode(model: HECKohonen, tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = save_map(model, tmp_path / "m.map")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600
    path.chmod(0o600)
    save_map(model, path)
    assert path.stat().st_mode & 0o777 == 0o600  # a replaced file keeps its mode
