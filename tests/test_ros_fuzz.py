"""Hostile ROS 2 bags into load_log: one documented error naming the file, never a hang or a
traceback. Truncated and corrupted MCAP files, sqlite files that are not bags, metadata.yaml files
naming missing files, and topics whose messages are not of their declared type."""

from __future__ import annotations

import shutil
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hecmap.errors import LogFormatError
from hecmap.io import load_log, load_scan
from hecmap.io.mcap import MessageBuilder, write_bag

FUZZ = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _refused(path: Path, **topics: str) -> LogFormatError:
    """load_log(path) either reads (finite points) or raises one LogFormatError naming the file."""
    t0 = time.perf_counter()
    try:
        log = load_log(path, **topics)
    except LogFormatError as exc:
        assert path.name in str(exc) and "\n" not in str(exc), str(exc)
        assert time.perf_counter() - t0 < 10.0
        return exc
    assert np.isfinite(log.points()).all()
    raise AssertionError(f"{path.name} was read, expected a refusal")


def _lone_mcap(bag: Path, tmp_path: Path) -> bytes:
    return next(bag.glob("*.mcap")).read_bytes()


@pytest.mark.parametrize("fraction", [0.0, 0.001, 0.01, 0.1, 0.33, 0.5, 0.9, 0.999])
def test_truncated_mcap(intel_mcap: Path, tmp_path: Path, fraction: float) -> None:
    data = _lone_mcap(intel_mcap, tmp_path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    t0 = time.perf_counter()
    try:
        log = load_log(cut)
    except LogFormatError as exc:
        assert "cut.mcap" in str(exc)
    else:  # a cut inside the summary section can still leave every message readable
        assert np.isfinite(log.points()).all()
    assert time.perf_counter() - t0 < 10.0


@FUZZ
@given(start=st.integers(0, 10**9), junk=st.binary(min_size=1, max_size=64))
def test_corrupted_mcap(intel_mcap: Path, tmp_path: Path, start: int, junk: bytes) -> None:
    data = bytearray(_lone_mcap(intel_mcap, tmp_path))
    at = start % len(data)
    data[at : at + len(junk)] = junk
    path = tmp_path / "corrupt.mcap"
    path.write_bytes(bytes(data))
    try:
        log = load_log(path)
    except LogFormatError as exc:
        assert "corrupt.mcap" in str(exc)
    else:
        assert log.points().ndim == 2


def test_sqlite_file_that_is_not_a_bag(tmp_path: Path) -> None:
    path = tmp_path / "notes.db3"
    with sqlite3.connect(path) as db:
        db.execute("create table notes (id integer primary key, text text)")
        db.execute("insert into notes (text) values ('not a bag')")
    db.close()
    exc = _refused(path)
    assert "unreadable ROS bag" in str(exc)
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    _refused(junk)


def test_metadata_naming_missing_files(intel_db3: Path, tmp_path: Path) -> None:
    bag = Path(shutil.copytree(intel_db3, tmp_path / "bag"))
    next(bag.glob("*.db3")).unlink()
    _refused(bag)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2\n")
    _refused(bag)
    (bag / "metadata.yaml").write_text("just: a mapping\n")
    _refused(bag)


def test_wrong_types_on_the_chosen_topic(tmp_path: Path) -> None:
    b = MessageBuilder()
    odom = b.odometry(1.0, 0.0, 0.0, 0.0)
    raw = b.store.serialize_cdr(odom, "nav_msgs/msg/Odometry")
    from rosbags.rosbag2 import StoragePlugin, Writer

    path = tmp_path / "liar"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=b.store)
        pose = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=b.store)
        writer.write(pose, 1_000_000_000, raw)
        writer.write(scan, 1_000_000_000, raw[:40])  # Odometry bytes under a LaserScan label
    exc = _refused(path)
    assert "/scan" in str(exc)
    # The choice names a topic of the wrong kind: refused before reading.
    exc = _refused(path, scan_topic="/odom")
    assert "not a LaserScan" in str(exc) and "/scan (sensor_msgs/msg/LaserScan)" in str(exc)
    with pytest.raises(LogFormatError, match="liar"):
        load_scan(path, pose_topic="/scan")


def test_empty_and_topicless_bags(tmp_path: Path) -> None:
    path = write_bag(tmp_path / "empty", [], "mcap")
    _refused(path)
    b = MessageBuilder()
    only_odom = [("/odom", "nav_msgs/msg/Odometry", 0, b.odometry(0.0, 0.0, 0.0, 0.0))]
    exc = _refused(write_bag(tmp_path / "odom_only", only_odom, "sqlite3"))
    assert "/odom (nav_msgs/msg/Odometry)" in str(exc)
