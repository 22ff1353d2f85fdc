"""The struct decoders of hecmap.io.rosbag agree with rosbags' deserializers on every layout."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hecmap.io.mcap import MessageBuilder
from hecmap.io.rosbag import _fast_laserscan, _fast_pose

FRAMES = st.text(alphabet="abcxyz_/0", max_size=11)  # every length mod 4 and 8
FLOATS = st.floats(-1e3, 1e3, width=32)


def _builders() -> list[MessageBuilder]:
    from rosbags.typesys import Stores, get_typestore

    return [MessageBuilder(), MessageBuilder(get_typestore(Stores.ROS1_NOETIC))]


BUILDERS = _builders()


def _serialize(b: MessageBuilder, msg, msgtype: str) -> tuple[bytes, bool]:
    if b.ros1:
        return b.store.serialize_ros1(msg, msgtype), False
    return b.store.serialize_cdr(msg, msgtype), True


@settings(max_examples=60, deadline=None)
@given(
    ros=st.sampled_from([0, 1]),
    frame=FRAMES,
    t=st.floats(0, 2e9),
    head=st.tuples(FLOATS, FLOATS, FLOATS, FLOATS),
    ranges=st.lists(st.floats(width=32, allow_nan=True), max_size=20),
    intensities=st.integers(0, 5),
)
def test_laserscan(ros, frame, t, head, ranges, intensities) -> None:
    b = BUILDERS[ros]
    msgtype = "sensor_msgs/msg/LaserScan"
    msg = b.T[msgtype](
        header=b.header(t, frame),
        angle_min=head[0],
        angle_max=head[1],
        angle_increment=head[2],
        time_increment=0.0,
        scan_time=0.0,
        range_min=head[3],
        range_max=abs(head[3]) + 1.0,
        ranges=np.asarray(ranges, dtype=np.float32),
        intensities=np.ones(intensities, dtype=np.float32),
    )
    raw, ros2 = _serialize(b, msg, msgtype)
    fast = _fast_laserscan(raw, ros2)
    ref = b.store.deserialize_cdr(raw, msgtype) if ros2 else b.store.deserialize_ros1(raw, msgtype)
    assert fast is not None
    assert fast.header.frame_id == ref.header.frame_id
    assert (fast.header.stamp.sec, fast.header.stamp.nanosec) == (
        ref.header.stamp.sec,
        ref.header.stamp.nanosec,
    )
    assert (fast.angle_min, fast.angle_increment) == (ref.angle_min, ref.angle_increment)
    assert (fast.range_min, fast.range_max) == (ref.range_min, ref.range_max)
    np.testing.assert_array_equal(fast.ranges, ref.ranges)


@settings(max_examples=60, deadline=None)
@given(
    ros=st.sampled_from([0, 1]),
    kind=st.sampled_from(["odom", "stamped", "covariance"]),
    frame=FRAMES,
    child=FRAMES,
    xyyaw=st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-math.pi, math.pi)),
)
def test_pose_messages(ros, kind, frame, child, xyyaw) -> None:
    b = BUILDERS[ros]
    g = "geometry_msgs/msg/"
    x, y, yaw = xyyaw
    if kind == "odom":
        msgtype = "nav_msgs/msg/Odometry"
        msg = b.odometry(1.5, x, y, yaw)
        msg.header.frame_id = frame
        msg.child_frame_id = child
    elif kind == "stamped":
        msgtype = g + "PoseStamped"
        msg = b.T[msgtype](header=b.header(1.5, frame), pose=b.pose(x, y, yaw))
    else:
        msgtype = g + "PoseWithCovarianceStamped"
        msg = b.T[msgtype](
            header=b.header(1.5, frame),
            pose=b.T[g + "PoseWithCovariance"](pose=b.pose(x, y, yaw), covariance=np.zeros(36)),
        )
    raw, ros2 = _serialize(b, msg, msgtype)
    fast = _fast_pose(msgtype)(raw, ros2)
    assert fast is not None and fast.header.frame_id == frame
    q = msg.pose.pose.orientation if kind != "stamped" else msg.pose.orientation
    assert fast.values == (x, y, q.x, q.y, q.z, q.w)
    # Another pose type's bytes never pass for this one (the lengths differ).
    other = "nav_msgs/msg/Odometry" if kind == "stamped" else g + "PoseStamped"
    assert _fast_pose(other)(raw, ros2) is None
