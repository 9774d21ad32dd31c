"""inverse_kinematics node over DDS: the core's IK for every point, or nothing at all."""
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from delta_core import load_robot
from delta_core.kinematics import inverse_kinematics
from delta_ros.convert import parse_joint_trajectory, platform_trajectory_msg
from delta_ros.diagnostics import values_of
from delta_ros.nodes.inverse_kinematics import InverseKinematicsNode
from delta_ros.qos import latched_qos

from helpers import Driver, sample_circle

pytestmark = pytest.mark.ros


def _setup(spinner, ctx, robot="3rus"):
    node = spinner.add(InverseKinematicsNode(context=ctx, parameter_overrides=[
        Parameter("robot", value=robot)]))
    drv = Driver(ctx)
    spinner.add(drv.node)
    out = drv.listen(JointTrajectory, "joint_trajectory", latched=True)
    diags = drv.listen(DiagnosticArray, "/diagnostics")
    logs = drv.listen(Log, "/rosout", qos=latched_qos())
    pub = drv.publisher(MultiDOFJointTrajectory, "platform_trajectory", latched=True)
    spinner.spin_for(0.2)
    return node, pub, out, diags, logs


@pytest.mark.parametrize("robot, center, radius, sign", [("3rus", (0, 0, -0.7), 0.3, 1.0),
                                                         ("3pus", (0, 0, -0.5), 0.05, -1.0)])
def test_joint_trajectory_equals_the_core_ik_of_every_point(spinner, ros_context, robot, center, radius,
                                                            sign):
    node, pub, out, diags, _ = _setup(spinner, ros_context, robot)
    t, P, dP, ddP = sample_circle(center, radius, 1.0, 1.0, 200, sign_x=sign)
    start = node.get_clock().now().nanoseconds + 1_000_000_000
    pub.publish(platform_trajectory_msg(start, t, P, dP, ddP))
    spinner.until(lambda: out, 5.0, "joint_trajectory")
    desc = load_robot(robot)
    pts = parse_joint_trajectory(out[0], desc.joint_names)
    ik = inverse_kinematics(desc, P, dP, ddP)
    assert list(out[0].joint_names) == list(desc.joint_names)
    assert pts.start_ns == start and np.array_equal(pts.t_ns, t)
    assert np.array_equal(pts.x, ik.q) and np.array_equal(pts.dx, ik.dq) and np.array_equal(pts.ddx, ik.ddq)
    spinner.until(lambda: diags, 2.0, "diagnostic")
    assert diags[-1].status[0].level == DiagnosticStatus.OK


def test_one_unreachable_point_refuses_the_whole_trajectory(spinner, ros_context):
    node, pub, out, diags, logs = _setup(spinner, ros_context)
    t, P, dP, ddP = sample_circle((0, 0, -0.7), 0.3, 1.0, 1.0, 100)
    P[37] = (0.0, 0.0, -1.5)                   # below the reach of the rods
    pub.publish(platform_trajectory_msg(0, t, P, dP, ddP))
    spinner.until(lambda: diags, 5.0, "diagnostic")
    spinner.spin_for(0.3)
    assert out == []                           # nothing partial, nothing at all
    st = diags[-1].status[0]
    assert st.level == DiagnosticStatus.ERROR
    v = values_of(st)
    assert v["sample"] == "37" and v["time_from_start_s"] == "0.37"
    assert "outside the workspace" in st.message and "101 points" in st.message
    spinner.until(lambda: any("refused" in m.msg and "sample 37" in m.msg for m in logs), 3.0, "error log")
    assert node.refusals.total == 1
    # the node keeps running: the next good trajectory goes through
    P[37] = (0.3 * math.cos(2 * math.pi * 0.37), 0.3 * math.sin(2 * math.pi * 0.37), -0.7)
    pub.publish(platform_trajectory_msg(0, t, P, dP, ddP))
    spinner.until(lambda: out, 5.0, "joint_trajectory after a refusal")


def test_a_near_singular_point_is_refused_naming_the_leg(spinner, ros_context):
    node, pub, out, diags, _ = _setup(spinner, ros_context)
    desc = load_robot("3rus")
    # bisect upwards along z from the home pose for the edge of the usable
    # region: the rods approach perpendicularity to the arms' motion there
    from delta_core.errors import SingularityError, UnreachableError
    from delta_core.kinematics import check_pose
    lo, hi = -0.7, 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        try:
            check_pose(desc, np.array([0.0, 0.0, mid]))
            lo = mid
        except UnreachableError:
            hi = mid
        except SingularityError:
            break
    bad = (0.0, 0.0, mid)
    with pytest.raises(SingularityError):
        check_pose(desc, np.array(bad))
    t, P, dP, ddP = sample_circle((0, 0, -0.7), 0.3, 1.0, 0.1, 100)
    P[5] = bad
    pub.publish(platform_trajectory_msg(0, t, P, dP, ddP))
    spinner.until(lambda: diags, 5.0, "diagnostic")
    spinner.spin_for(0.2)
    assert out == []
    st = diags[-1].status[0]
    assert st.level == DiagnosticStatus.ERROR and "singularity" in st.message
    assert values_of(st)["sample"] == "5"


@pytest.mark.parametrize("fault", ["non_finite", "two_joints", "time_order", "frame", "stale"])
def test_malformed_trajectories_are_refused_and_the_node_keeps_running(spinner, ros_context, fault):
    node, pub, out, diags, _ = _setup(spinner, ros_context)
    t, P, dP, ddP = sample_circle((0, 0, -0.7), 0.3, 1.0, 0.1, 100)
    msg = platform_trajectory_msg(0, t, P, dP, ddP)
    if fault == "non_finite":
        msg.points[3].accelerations[0].linear.y = math.nan
    elif fault == "two_joints":
        msg.joint_names = ["platform", "other"]
    elif fault == "time_order":
        msg.points[4].time_from_start = msg.points[2].time_from_start
    elif fault == "frame":
        msg.header.frame_id = "world"
    elif fault == "stale":        # started 10 s ago, 0.1 s long: over
        msg.header.stamp.sec = msg.header.stamp.sec or int(node.get_clock().now().nanoseconds // 10**9) - 10
    pub.publish(msg)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "refusal")
    spinner.spin_for(0.2)
    assert out == []
    assert diags[-1].status[0].level == DiagnosticStatus.ERROR
    pub.publish(platform_trajectory_msg(0, t, P, dP, ddP))
    spinner.until(lambda: out, 5.0, "a good trajectory after the bad one")


def test_an_empty_trajectory_is_passed_on_as_stop(spinner, ros_context):
    node, pub, out, _, _ = _setup(spinner, ros_context)
    pub.publish(MultiDOFJointTrajectory(joint_names=["platform"]))
    spinner.until(lambda: out, 5.0, "empty joint trajectory")
    assert out[0].points == [] and list(out[0].joint_names) == ["theta1", "theta2", "theta3"]
