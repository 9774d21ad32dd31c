"""Trajectory messages <-> arrays (message objects are the real rosidl types)."""
import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from delta_ros.convert import (joint_trajectory_msg, parse_joint_trajectory, parse_platform_trajectory,
                               platform_trajectory_msg, time_msg)
from delta_ros.validation import MessageError

NAMES = ("theta1", "theta2", "theta3")


def _wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def test_joint_trajectory_round_trips_exactly_through_the_wire_format():
    rng = np.random.default_rng(0)
    t = np.arange(5, dtype=np.int64) * 1_000_000 + 3
    q, dq, ddq = rng.normal(size=(3, 5, 3))
    msg = _wire(joint_trajectory_msg(NAMES, 12_000_000_007, t, q, dq, ddq))
    pts = parse_joint_trajectory(msg, NAMES)
    assert pts.start_ns == 12_000_000_007 and pts.t_ns.tolist() == t.tolist()
    assert np.array_equal(pts.x, q) and np.array_equal(pts.dx, dq) and np.array_equal(pts.ddx, ddq)


def test_joints_in_another_order_are_reordered_by_name():
    msg = joint_trajectory_msg(("theta3", "theta1", "theta2"), 0, [0], [[3.0, 1.0, 2.0]])
    assert parse_joint_trajectory(msg, NAMES).x.tolist() == [[1.0, 2.0, 3.0]]


def test_platform_trajectory_round_trips_exactly():
    rng = np.random.default_rng(1)
    P, dP, ddP = rng.normal(size=(3, 4, 3))
    t = [0, 10, 20, 30]
    pts = parse_platform_trajectory(_wire(platform_trajectory_msg(5, t, P, dP, ddP)))
    assert np.array_equal(pts.x, P) and np.array_equal(pts.dx, dP) and np.array_equal(pts.ddx, ddP)
    assert pts.frame_id == "base" and pts.end_ns == 35
    pts = parse_platform_trajectory(platform_trajectory_msg(0, t, P))
    assert pts.dx is None and pts.ddx is None


def _bad_joint(kind):
    msg = joint_trajectory_msg(NAMES, 0, [0, 1000, 2000], np.zeros((3, 3)), np.zeros((3, 3)))
    if kind == "names":
        msg.joint_names = ["theta1", "theta2", "q3"]
    elif kind == "length":
        msg.points[1].positions = [0.0, 0.0]
    elif kind == "finite":
        msg.points[2].velocities = [0.0, math.nan, 0.0]
    elif kind == "order":
        msg.points[2].time_from_start = msg.points[1].time_from_start
    elif kind == "mixed":
        msg.points[1].velocities = []
    return msg


@pytest.mark.parametrize("kind, fragment", [
    ("names", "missing joint"), ("length", r"points\[1\].positions: must have 3 values"),
    ("finite", r"points\[2\].velocities: value 1 is not finite"),
    ("order", r"points\[2\].time_from_start: must increase"),
    ("mixed", r"points\[1\].velocities: is empty while other points"),
])
def test_bad_joint_trajectories_are_refused_naming_the_point(kind, fragment):
    with pytest.raises(MessageError, match=fragment):
        parse_joint_trajectory(_bad_joint(kind), NAMES)


def test_bad_platform_trajectories_are_refused_naming_the_point():
    msg = platform_trajectory_msg(0, [0, 1], np.zeros((2, 3)))
    msg.points[1].transforms[0].translation.z = math.inf
    with pytest.raises(MessageError, match=r"points\[1\].transforms\[0\].translation: is not finite"):
        parse_platform_trajectory(msg)
    msg = platform_trajectory_msg(0, [0, 1], np.zeros((2, 3)))
    msg.joint_names = ["a", "b"]
    with pytest.raises(MessageError, match="exactly one joint"):
        parse_platform_trajectory(msg)
    msg = platform_trajectory_msg(0, [0, 1], np.zeros((2, 3)))
    msg.points[0].transforms = []
    with pytest.raises(MessageError, match="must hold 1 transform"):
        parse_platform_trajectory(msg)


def test_an_empty_trajectory_parses_as_empty():
    assert parse_joint_trajectory(JointTrajectory(joint_names=list(NAMES)), NAMES).empty
    m = MultiDOFJointTrajectory(joint_names=["platform"])
    assert parse_platform_trajectory(m).empty


def test_times_are_exact_nanoseconds_and_never_negative():
    assert (time_msg(1_999_999_999).sec, time_msg(1_999_999_999).nanosec) == (1, 999_999_999)
    with pytest.raises(ValueError):
        time_msg(-1)
