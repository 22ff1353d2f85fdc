"""Tests of the log-reader registry (hecmap.io): magic, then suffix, then sniff; gzip; uploads."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from fakes import assert_same, random_log, write

from hecmap.errors import LogFormatError
from hecmap.io import READERS, SUFFIXES, load_log, load_scan, open_log, reader_for, save_log
from hecmap.io._reader import GZIP_SUFFIXES, HEAD_BYTES

CARMEN = "ODOM 0 0 0 0 0 0 0.5 h 0.5\nFLASER 2 1.0 2.0 0 0 0 0 0 0 1.0 h 1.0\n"
POINTS = "x,y\n1,2\n3,4\n"
BAG_HEAD = b"#ROSBAG V2.0\nE\x00\x00\x00"  # the magic line, then binary records


def native_text(tmp_path: Path) -> str:
    return save_log(random_log(12, seed=4), tmp_path / "sample.log").read_text()


def sample(name: str, tmp_path: Path) -> bytes:
    """A file of each registered format that :func:`reader_for` must recognise."""
    if name == "native":
        return native_text(tmp_path).encode()
    if name == "rosbag":
        return BAG_HEAD
    return {"carmen": CARMEN, "points": POINTS}[name].encode()


def reader_name(path: Path) -> str:
    return reader_for(open_log(path)).name


def test_registry_is_well_formed() -> None:
    names = [r.name for r in READERS]
    assert names == ["native", "rosbag", "carmen", "points"]
    claimed = [s for r in READERS for s in r.suffixes]
    assert len(claimed) == len(set(claimed)), "two readers claim one suffix"
    assert all(s.startswith(".") and s == s.lower() for s in claimed)
    for r in READERS:
        assert r.magic or r.sniff is not None, f"{r.name} can only be found by its suffix"
    assert SUFFIXES == tuple(sorted({*claimed, *GZIP_SUFFIXES}))


@pytest.mark.parametrize("reader", READERS, ids=lambda r: r.name)
def test_each_reader_claims_its_suffixes_and_its_content(reader, tmp_path: Path) -> None:
    data = sample(reader.name, tmp_path)
    for suffix in reader.suffixes:
        assert reader_name(_put(tmp_path / f"a{suffix}", data)) == reader.name
        assert reader_name(_put(tmp_path / f"a{suffix.upper()}", data)) == reader.name
    # without a suffix, or with one nobody claims, the magic or the sniff finds it
    for name in ("noext", "a.dat", "a.hlog", "a.sonar"):
        assert reader_name(_put(tmp_path / name, data)) == reader.name
    if reader.magic:
        assert data.startswith(reader.magic)
    else:
        assert reader.sniff is not None and reader.sniff(data)
        earlier = READERS[: READERS.index(reader)]
        assert not any(other.sniff(data) for other in earlier if other.sniff is not None)


def test_magic_wins_over_suffix(tmp_path: Path) -> None:
    text = native_text(tmp_path)
    # The bundled environments are native logs with CARMEN's suffix.
    for name in ("room.log", "room.clf", "room.txt", "room.bag"):
        assert reader_name(write(tmp_path / name, text)) == "native"
    assert reader_name(_put(tmp_path / "bag.txt", BAG_HEAD)) == "rosbag"
    assert_same(load_log(write(tmp_path / "x.csv", text)), random_log(12, seed=4))


def test_suffix_wins_over_sniff(tmp_path: Path) -> None:
    assert reader_name(write(tmp_path / "odom.txt", CARMEN)) == "points"
    with pytest.raises(LogFormatError, match="too many fields"):
        load_log(tmp_path / "odom.txt")
    assert reader_name(write(tmp_path / "pts.log", POINTS)) == "carmen"
    with pytest.raises(LogFormatError, match="unknown CARMEN message 'x,y'"):
        load_log(tmp_path / "pts.log")


def test_unknown_suffix_falls_back_to_sniffing(tmp_path: Path) -> None:
    assert len(load_log(write(tmp_path / "scan.dat", CARMEN))) == 2
    np.testing.assert_array_equal(
        load_log(write(tmp_path / "pts.hlog", POINTS)).points(), [[1, 2], [3, 4]]
    )
    # the first data line decides, after comments and blank lines
    assert reader_name(write(tmp_path / "c", "# a comment\n\n" + CARMEN)) == "carmen"
    with pytest.raises(LogFormatError, match=r"unrecognised log format \(first word 'hello'\)"):
        load_log(write(tmp_path / "what.dat", "# header\nhello world 42\n"))


def test_gzip_is_undone_once_whatever_the_name(tmp_path: Path) -> None:
    text = native_text(tmp_path)
    for name in ("n.log.gz", "n.gz", "n.log", "n"):
        path = _put(tmp_path / name, gzip.compress(text.encode()))
        file = open_log(path)
        assert file.gzipped and file.head.startswith(b"# hecmap-log")
        assert_same(load_log(path), random_log(12, seed=4))
    assert open_log(tmp_path / "n.log.gz").suffix == ".log"
    pts = _put(tmp_path / "p.csv.gz", gzip.compress(POINTS.encode()))
    assert reader_name(pts) == "points" and open_log(pts).suffix == ".csv"
    bag = _put(tmp_path / "b.bag.gz", gzip.compress(BAG_HEAD))
    with pytest.raises(LogFormatError, match="gzip-compressed ROS bags are not supported"):
        load_log(bag)


def test_head_is_the_first_bytes_and_blank_files_are_empty(tmp_path: Path) -> None:
    big = write(tmp_path / "big.txt", "1 2\n" * (HEAD_BYTES // 2))
    assert len(open_log(big).head) == HEAD_BYTES
    assert len(load_log(big)) == HEAD_BYTES // 2  # and the reader reads it all
    for name, data in (("e.log", b""), ("e.bag", b""), ("b.txt", b" \n\t\n" * HEAD_BYTES)):
        with pytest.raises(LogFormatError, match="empty file"):
            load_log(_put(tmp_path / name, data))
    with pytest.raises(LogFormatError, match="empty file"):
        load_log(_put(tmp_path / "e.log.gz", gzip.compress(b"\n\n")))


def test_wrong_encoding_and_bad_gzip(tmp_path: Path) -> None:
    path = tmp_path / "latin.log"
    path.write_bytes(b"ODOM 0 0 0 0 0 0 1 h 1\nPARAM name caf\xe9 h 1\n")
    with pytest.raises(LogFormatError, match="not UTF-8") as info:
        load_log(path)
    assert info.value.line == 2
    unknown = _put(tmp_path / "latin.dat", b"\xe9t\xe9 1 2 3\n")
    with pytest.raises(LogFormatError, match="not UTF-8"):
        load_log(unknown)
    gz = tmp_path / "broken.log.gz"
    gz.write_bytes(gzip.compress(b"FLASER 1 1 0 0 0 0 0 0 1 h 1")[:-6])
    with pytest.raises(LogFormatError, match="bad gzip"):
        load_log(gz)
    with pytest.raises(LogFormatError, match="empty file"):
        load_log(write(tmp_path / "blank.log", "  \n\n"))
    with pytest.raises(LogFormatError, match="unrecognised log format"):
        load_log(write(tmp_path / "what", "hello world 42\n"))


def test_load_scan_walks_the_same_registry(tmp_path: Path) -> None:
    scan = load_scan(write(tmp_path / "s.dat", "0.5 1\n2 -1\n"))
    assert np.isnan(scan.pose).all() and scan.points.shape == (2, 2)


def test_upload_keeps_exactly_the_registry_suffixes() -> None:
    import shutil

    from app import upload

    assert upload._ALLOWED_SUFFIXES == SUFFIXES
    for suffix in SUFFIXES:
        path = upload._write_private(f"scan{suffix}", b"1 2\n")
        try:
            assert path.name == f"upload{suffix}"
        finally:
            shutil.rmtree(path.parent)
    for name, kept in (("a.log.gz", "upload.log.gz"), ("a.hlog", "upload"), ("a.sonar", "upload")):
        path = upload._write_private(name, b"1 2\n")
        try:
            assert path.name == kept
        finally:
            shutil.rmtree(path.parent)


def _put(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path
