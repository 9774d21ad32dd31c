"""delta_ros.cdr: the per-cycle messages written and read as bytes equal rclpy's own (de)serializer."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from delta_ros import cdr
from delta_ros.validation import MessageError

pytestmark = pytest.mark.ros

text = st.text(st.characters(blacklist_characters="\x00"), max_size=12)   # ROS strings are C strings
names_st = st.lists(text, max_size=10)
floats_st = st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=12)
stamps = st.tuples(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))


def _same(a, b):
    """Equal as float64 values, NaN equal to NaN (a NaN must reach the nodes' checks as a NaN)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(stamps, text, names_st, floats_st, floats_st, floats_st)
def test_joint_states_read_and_written_as_rclpy_does(stamp, frame, names, pos, vel, eff):
    msg = JointState(name=names, position=pos, velocity=vel, effort=eff)
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    cache = cdr.NamesCache()
    for _ in range(2):                     # the second read takes the cached names
        sec, nsec, n, p, v, e = cdr.read_joint_state(serialize_message(msg), cache)
        assert (sec, nsec) == stamp and n == names
        assert _same(p, pos) and _same(v, vel) and _same(e, eff)
    w = cdr.JointStateWriter(names, len(pos), len(vel), len(eff), frame)
    back = deserialize_message(w.bytes(*stamp, pos, vel, eff), JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == stamp and back.header.frame_id == frame
    assert back.name == names and _same(back.position, pos) and _same(back.velocity, vel)
    assert _same(back.effort, eff)


def test_a_changed_name_layout_is_read_afresh():
    cache = cdr.NamesCache()
    a = JointState(name=["theta1", "theta2", "theta3"], position=[1.0, 2, 3], velocity=[0.0] * 3)
    b = JointState(name=["theta1", "theta2", "theta4"], position=[1.0, 2, 3], velocity=[0.0] * 3)
    assert cdr.read_joint_state(serialize_message(a), cache)[2] == ["theta1", "theta2", "theta3"]
    assert cdr.read_joint_state(serialize_message(b), cache)[2] == ["theta1", "theta2", "theta4"]


@settings(max_examples=40, deadline=None, derandomize=True)
@given(floats_st, st.lists(text, max_size=3))
def test_float64_arrays_read_and_written_as_rclpy_does(data, labels):
    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=s, size=3, stride=3) for s in labels]
    msg.layout.data_offset = 7
    assert _same(cdr.read_float64_array(serialize_message(msg)), data)
    back = deserialize_message(cdr.Float64ArrayWriter(len(data)).bytes(data), Float64MultiArray)
    assert _same(back.data, data) and back.layout.dim == [] and back.layout.data_offset == 0


@settings(max_examples=30, deadline=None, derandomize=True)
@given(stamps, text, st.tuples(*[st.floats(allow_nan=False)] * 3))
def test_poses_read_and_written_as_rclpy_does(stamp, frame, xyz):
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = xyz
    assert cdr.read_pose_stamped(serialize_message(msg)) == (*stamp, *xyz)
    back = deserialize_message(cdr.PoseStampedWriter(frame).bytes(*stamp, *xyz), PoseStamped)
    assert back.header == msg.header and back.pose.position == msg.pose.position
    assert back.pose.orientation.w == 1.0


@pytest.mark.parametrize("cut", [0, 3, 9, 17, 30])
def test_truncated_or_foreign_bytes_fall_back_to_rclpy_and_are_refused(cut):
    b = serialize_message(JointState(name=["theta1"], position=[math.nan], velocity=[0.0]))
    assert cdr.read_joint_state(b[:cut], cdr.NamesCache()) is None
    assert cdr.read_float64_array(b"\x00\x07\x00\x00" + b[4:]) is None       # another encapsulation
    with pytest.raises(MessageError, match="cannot be deserialized"):
        cdr.joint_state_fields(b[:cut], cdr.NamesCache())
