"""ROS 2 (and ROS 1) bags in, Nav2 and MCAP out, on bags written from the real logs."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from ros_bags import MAP_TO_ODOM, MOUNT, RANGE_MOUNTS, time_ordered

from hecmap.errors import LogFormatError
from hecmap.io import load_bag, load_log
from hecmap.log import reading_points


def _same_log(back, source, *, offset=None, atol=2e-5) -> None:
    """``back`` holds ``source``'s readings in time order: ranges as float32, points to ``atol``."""
    want = time_ordered(source)
    assert len(back) == len(want)
    np.testing.assert_array_equal(back.scan, want.scan)
    np.testing.assert_array_equal(back.transducer, want.transducer)
    np.testing.assert_allclose(back.time, want.time, rtol=0, atol=1e-9 * max(1.0, want.time.max()))
    np.testing.assert_array_equal(back.range, want.range.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(back.valid(), want.valid())
    if offset is not None:
        np.testing.assert_allclose(back.offset, np.broadcast_to(offset, back.offset.shape))
    np.testing.assert_allclose(back.points(), want.points(), rtol=0, atol=atol)


@pytest.mark.parametrize("which", ["intel_mcap", "intel_db3", "intel_ros1"])
def test_intel_bags_read_back_the_carmen_log(which, intel_log, request) -> None:
    bag = request.getfixturevalue(which)
    back = load_log(bag)
    assert (back.kind, back.max_range, back.min_range) == ("laser", 40.0, pytest.approx(0.05))
    _same_log(back, intel_log, offset=MOUNT[:2])


def test_ros2_storages_and_ros1_agree_bit_for_bit(intel_mcap, intel_db3, intel_ros1) -> None:
    logs = [load_log(p) for p in (intel_mcap, intel_db3, intel_ros1)]
    for log in logs[1:]:
        for name in ("time", "scan", "transducer", "pose", "range", "bearing", "offset"):
            np.testing.assert_array_equal(getattr(log, name), getattr(logs[0], name), err_msg=name)


def test_lone_mcap_and_db3_files(intel_mcap, intel_db3, tmp_path: Path) -> None:
    folder = load_log(intel_mcap)
    mcap = shutil.copy(next(intel_mcap.glob("*.mcap")), tmp_path / "lone.mcap")
    db3 = shutil.copy(next(intel_db3.glob("*.db3")), tmp_path / "lone.db3")
    for lone in (mcap, db3):
        log = load_log(lone)
        assert log.source == str(lone)
        np.testing.assert_array_equal(log.points(), folder.points())


def test_tf_tree_poses_and_pointcloud_band(intel_tf_cloud, intel_log) -> None:
    with pytest.raises(LogFormatError, match="2 pose topics") as info:
        load_log(intel_tf_cloud)
    message = str(info.value)
    assert "\n" not in message
    for topic in ("/amcl_pose (geometry_msgs/msg/PoseWithCovarianceStamped)", "/pose (", "/tf ("):
        assert topic in message
    want = intel_log.points()  # the cloud holds the valid beams only, in the plane z = 0
    order = np.argsort(intel_log.time[intel_log.valid()], kind="stable")
    for topic in ("/tf", "/pose", "/amcl_pose"):
        log = load_log(intel_tf_cloud, pose_topic=topic)
        assert log.kind == "laser" and len(log) == len(want)  # the z = 0.5 copy is dropped
        np.testing.assert_allclose(log.points(), want[order], rtol=0, atol=2e-5, err_msg=topic)
    tf = load_log(intel_tf_cloud, pose_topic="/tf")
    assert np.isfinite(tf.pose).all()
    assert MAP_TO_ODOM.shape == (3,)


def test_crazyswarm_multiranger_scan_is_the_tof_ring(crazyswarm, rice_log) -> None:
    log = load_log(crazyswarm)
    assert (log.kind, log.beam_width) == ("sonar", pytest.approx(math.radians(27.0)))
    assert log.source == str(crazyswarm)  # the up ranger is not read (the LaserScan is)
    assert (log.n_scans, len(log)) == (3_150, 12_600)
    np.testing.assert_allclose(log.bearing[:4], [-math.pi, -math.pi / 2, 0.0, math.pi / 2])
    # back right front left: the same readings as rice's right front left back, rotated.
    ranges = log.range.reshape(-1, 4)[:, [1, 2, 3, 0]]
    np.testing.assert_array_equal(ranges, rice_log.range.reshape(-1, 4))
    np.testing.assert_allclose(log.pose, rice_log.pose, rtol=0, atol=1e-12)
    assert (log.max_range, log.min_range) == (pytest.approx(3.49), pytest.approx(0.01))


def test_range_topics_with_static_mounts(crazyflie_ranges, rice_log) -> None:
    log = load_bag(crazyflie_ranges, max_range=3.5, min_range=0.05)
    assert "skipped vertical Range topics /down" in log.source
    assert (log.kind, log.n_scans, len(log)) == ("sonar", 3_150, 12_600)
    mounts = np.array(list(RANGE_MOUNTS.values()))
    np.testing.assert_array_equal(log.transducer[:4], [0, 1, 2, 3])
    np.testing.assert_allclose(np.cos(log.bearing[:4]), np.cos(mounts[:, 2]), atol=1e-12)
    np.testing.assert_allclose(np.sin(log.bearing[:4]), np.sin(mounts[:, 2]), atol=1e-12)
    np.testing.assert_allclose(log.offset[:4], mounts[:, :2])
    off = mounts[rice_log.transducer, :2]
    want = reading_points(rice_log.pose, rice_log.range, rice_log.bearing, off)
    np.testing.assert_allclose(log.points(), want[rice_log.valid()], atol=1e-9)


def test_rosbags_convert_of_rice_reads_exactly_as_the_ros1_bag(rice_converted, rice_log) -> None:
    for path in (rice_converted, next(rice_converted.glob("*.mcap"))):
        log = load_log(path)
        for name in ("time", "scan", "transducer", "pose", "range", "bearing", "offset"):
            np.testing.assert_array_equal(getattr(log, name), getattr(rice_log, name))
        np.testing.assert_array_equal(log.points(), rice_log.points())


def test_topic_choice_errors_name_topics_and_types(intel_mcap, intel_log) -> None:
    with pytest.raises(LogFormatError, match=r"topic /odom is nav_msgs/msg/Odometry, not a") as e:
        load_log(intel_mcap, scan_topic="/odom")
    assert "/scan (sensor_msgs/msg/LaserScan)" in str(e.value)
    with pytest.raises(LogFormatError, match=r"no topic '/nope'; pose topics: /odom"):
        load_log(intel_mcap, pose_topic="/nope")
    with pytest.raises(LogFormatError, match="apply to ROS bags only"):
        load_log(shared_log := "room", scan_topic="/scan")
    assert shared_log == "room"
    assert len(load_log(intel_mcap, scan_topic="/scan", pose_topic="/odom")) == len(intel_log)


def test_a_folder_without_metadata_is_refused(tmp_path: Path) -> None:
    with pytest.raises(LogFormatError, match=r"a ROS 2 bag folder holds a metadata\.yaml"):
        load_log(tmp_path)


def test_upload_accepts_a_lone_mcap_and_db3(
    intel_mcap, intel_db3, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tempfile

    from app.upload import parse_upload

    folder = load_log(intel_mcap).points()
    # a temporary folder of this test's own: other processes' uploads do not show up in it
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    before = set(Path(tempfile.gettempdir()).glob("hecmap-upload-*"))
    for bag, name in ((intel_mcap, "intel_0.mcap"), (intel_db3, "intel_0.db3")):
        data = next(bag.glob(f"*{Path(name).suffix}")).read_bytes()
        parsed = parse_upload(name, data, "add to map")
        np.testing.assert_array_equal(parsed.points, folder)
    assert set(Path(tempfile.gettempdir()).glob("hecmap-upload-*")) <= before  # removed again
    cut = next(intel_mcap.glob("*.mcap")).read_bytes()[:5000]
    with pytest.raises(ValueError, match=r"^cut\.mcap: unreadable ROS bag"):
        parse_upload("cut.mcap", cut, "add to map")
