"""Message checks and the throttled refusal log, seen on /rosout by another node."""
import math

import pytest
import rclpy
from rcl_interfaces.msg import Log
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

from builtin_interfaces.msg import Time
from delta_ros.validation import (MessageError, Refusals, check_age, float_array, joint_indices,
                                  stamp_ns)


def test_joint_names_are_matched_by_name_and_faults_named():
    assert joint_indices(["a1", "theta2", "theta1", "theta3"], ("theta1", "theta2", "theta3")).tolist() == [2, 1, 3]
    with pytest.raises(MessageError, match=r"missing joint\(s\) \['theta3'\]") as e:
        joint_indices(["theta1", "theta2"], ("theta1", "theta2", "theta3"))
    assert e.value.kind == "names"
    with pytest.raises(MessageError, match="duplicate"):
        joint_indices(["theta1", "theta1", "theta2", "theta3"], ("theta1", "theta2", "theta3"))
    with pytest.raises(MessageError, match="unexpected"):
        joint_indices(["theta1", "theta2", "theta3", "x"], ("theta1", "theta2", "theta3"), exact=True)


def test_lengths_and_non_finite_values_are_refused_with_the_index():
    with pytest.raises(MessageError, match="must have 3 values, got 2") as e:
        float_array([1.0, 2.0], 3, "position")
    assert e.value.kind == "length"
    with pytest.raises(MessageError, match=r"value 1 is not finite") as e:
        float_array([1.0, math.inf, 2.0], 3, "velocity")
    assert e.value.kind == "finite"
    assert float_array([], 3, "effort", allow_empty=True) is None
    assert float_array([1, 2, 3], 3, "x").dtype == float


def test_stale_stamps_are_refused():
    t = Time(sec=10, nanosec=500)
    assert stamp_ns(t) == 10_000_000_500
    check_age(stamp_ns(t), stamp_ns(t) + 99_000_000, 0.1)
    with pytest.raises(MessageError, match="stale") as e:
        check_age(stamp_ns(t), stamp_ns(t) + 101_000_000, 0.1)
    assert e.value.kind == "stamp"
    check_age(0, 10**18, 0.0)          # 0 disables the check


def test_refusals_are_logged_once_per_throttle_interval_per_kind(spinner, ros_context):
    node = spinner.add(rclpy.create_node("refuser", context=ros_context))
    listener = spinner.add(rclpy.create_node("listener", context=ros_context))
    logs = []
    qos = QoSProfile(depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
                     durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    listener.create_subscription(Log, "/rosout", lambda m: logs.append(m), qos)
    spinner.spin_for(0.3)
    r = Refusals(node, throttle_s=30.0)
    for _ in range(5):
        r.refuse("joint_states", MessageError("position", "must have 3 values", "length"))
    r.refuse("joint_states", MessageError("velocity", "value 0 is not finite", "finite"))
    r.refuse("effort_commands", "bad data")
    spinner.until(lambda: len([m for m in logs if "refused" in m.msg]) >= 3, 5.0, "three logs")
    spinner.spin_for(0.3)
    mine = [m for m in logs if "refused" in m.msg]
    assert len(mine) == 3, [m.msg for m in mine]          # 5 'length' faults logged once
    assert all(m.level == Log.ERROR for m in mine)
    assert r.counts["joint_states"] == 6 and r.counts["effort_commands"] == 1
    assert r.total == 7
    assert any("must have 3 values" in m.msg for m in mine)
    assert any("not finite" in m.msg for m in mine)
