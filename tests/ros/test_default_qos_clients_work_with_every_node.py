"""A plain rclpy client with the default QoS (``create_publisher(T, topic, 10)``, what ``ros2
topic pub`` and rclcpp use: reliable, volatile) talks to every node, on every topic a user may
publish on, and hears every node with a default-QoS subscription — no "incompatible QoS" event.

The client is its own DDS participant (its own rclpy Context), as another program would be.
"""
import time

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.context import Context
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from delta_core import load_robot
from delta_core.kinematics import inverse_kinematics
from delta_ros.convert import joint_trajectory_msg, parse_joint_trajectory, platform_trajectory_msg, time_msg
from delta_ros.nodes.controller import ControllerNode
from delta_ros.nodes.inverse_kinematics import InverseKinematicsNode
from delta_ros.nodes.simulator import SimulatorNode
from delta_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
from delta_ros.validation import stamp_ns

from helpers import sample_circle

pytestmark = pytest.mark.ros
NAMES = ("theta1", "theta2", "theta3")


class UserClient:
    """Default QoS (depth 10) everywhere; records any incompatible-QoS event it sees."""

    def __init__(self, domain_id, spinner):
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("user_client", context=self.ctx)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.spinner = spinner
        self.incompatible = []

    def pub(self, msg_type, topic):
        ev = PublisherEventCallbacks(incompatible_qos=lambda e: self.incompatible.append((topic, e)))
        return self.node.create_publisher(msg_type, topic, 10, event_callbacks=ev)

    def sub(self, msg_type, topic):
        got = []
        ev = SubscriptionEventCallbacks(incompatible_qos=lambda e: self.incompatible.append((topic, e)))
        self.node.create_subscription(msg_type, topic, got.append, 10, event_callbacks=ev)
        return got

    def until(self, pred, timeout, what):
        end = time.monotonic() + timeout
        while not pred():
            assert time.monotonic() < end, f"timed out after {timeout} s waiting for {what}"
            self.spinner.executor.spin_once(timeout_sec=0.005)
            self.executor.spin_once(timeout_sec=0.005)

    def publish_when_matched(self, pub, msg, what):
        self.until(lambda: pub.get_subscription_count() >= 1, 10.0, f"{what} to match")
        pub.publish(msg)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def user(ros_domain, spinner):
    u = UserClient(ros_domain, spinner)
    try:
        yield u
    finally:
        assert u.incompatible == [], f"incompatible QoS: {u.incompatible}"
        u.close()


def _node(spinner, ctx, cls, **params):
    return spinner.add(cls(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                             for k, v in params.items()]))


def test_platform_goal_in_platform_trajectory_out(spinner, ros_context, user):
    _node(spinner, ros_context, TrajectoryGeneratorNode, autostart=False, sample_rate_hz=200.0)
    out = user.sub(MultiDOFJointTrajectory, "platform_trajectory")
    goal = PointStamped()
    goal.header.frame_id = "base"
    goal.point.x, goal.point.y, goal.point.z = 0.05, 0.0, -0.75
    user.until(lambda: user.node.count_publishers("platform_trajectory") >= 1, 10.0, "the generator")
    user.publish_when_matched(user.pub(PointStamped, "platform_goal"), goal, "platform_goal")
    user.until(lambda: out, 10.0, "the move to the goal")
    last = out[0].points[-1].transforms[0].translation
    assert (last.x, last.y, last.z) == pytest.approx((0.05, 0.0, -0.75), abs=1e-12)


def test_platform_trajectory_in_joint_trajectory_out(spinner, ros_context, user):
    _node(spinner, ros_context, InverseKinematicsNode)
    out = user.sub(JointTrajectory, "joint_trajectory")
    t, P, dP, ddP = sample_circle((0, 0, -0.7), 0.1, 1.0, 0.2, 100)
    msg = platform_trajectory_msg(0, t, P, dP, ddP)
    user.publish_when_matched(user.pub(MultiDOFJointTrajectory, "platform_trajectory"), msg,
                              "platform_trajectory")
    user.until(lambda: out, 10.0, "the joint trajectory")
    pts = parse_joint_trajectory(out[0], NAMES)
    assert np.array_equal(pts.x, inverse_kinematics(load_robot("3rus"), P, dP, ddP).q)


def test_joint_trajectory_and_joint_states_in_effort_commands_out(spinner, ros_context, user):
    # without a trajectory it answers nothing: a command proves both topics got through
    node = _node(spinner, ros_context, ControllerNode, hold_without_trajectory=False,
                 max_state_age_s=0.0)
    efforts = user.sub(Float64MultiArray, "effort_commands")
    errors = user.sub(JointState, "tracking_error")
    desc = load_robot("3rus")
    q = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    now = node.get_clock().now().nanoseconds
    traj = joint_trajectory_msg(NAMES, now, np.array([0, 10**9]), np.vstack([q, q]))
    user.publish_when_matched(user.pub(JointTrajectory, "joint_trajectory"), traj, "joint_trajectory")
    user.until(lambda: node.trajectory_starts_ns, 10.0, "the controller to take the trajectory")
    js = JointState(name=list(NAMES), position=q.tolist(), velocity=[0.0] * 3)
    js.header.stamp = time_msg(now + 1_000_000)
    user.publish_when_matched(user.pub(JointState, "joint_states"), js, "joint_states")
    user.until(lambda: efforts and errors, 10.0, "the command")
    assert np.abs(errors[0].position).max() == 0.0 and len(efforts[0].data) == 3


def test_effort_commands_in_joint_states_out(spinner, ros_context, user):
    _node(spinner, ros_context, SimulatorNode, clock="sim", rate_hz=500.0, resend_period_s=0.05)
    states = user.sub(JointState, "joint_states")
    user.until(lambda: states, 10.0, "the first state")
    cmd = Float64MultiArray()
    cmd.data = [-2.7, -2.7, -2.7]
    user.publish_when_matched(user.pub(Float64MultiArray, "effort_commands"), cmd, "effort_commands")
    user.until(lambda: any(stamp_ns(s.header.stamp) == 2_000_000 for s in states), 10.0, "state 1")


def test_joint_trajectory_and_position_commands_move_the_stepper_bridge(spinner, ros_context, user):
    pytest.importorskip("hardware")
    from delta_ros.nodes.stepper_bridge import StepperBridgeNode
    from delta_ros.runner.processes import EmulatorProcess
    desc = load_robot("3rus")
    q0 = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    # the board in its own process (at the home pose), as the runner has it: in this process its
    # replies would wait for the GIL behind the test's spinning, and a loaded machine stretches
    # that past the link's loss timeout
    emu = EmulatorProcess("3rus")
    try:
        node = _node(spinner, ros_context, StepperBridgeNode, port=emu.port, autostart=True,
                     home_on_activate=True, watchdog_s=1.0, target_time_s=0.2)
        states = user.sub(JointState, "joint_states")
        user.until(lambda: states, 10.0, "the bridge's joint states")
        q1 = q0 + 0.02
        cmd = Float64MultiArray()
        cmd.data = q1.tolist()
        user.publish_when_matched(user.pub(Float64MultiArray, "position_commands"), cmd,
                                  "position_commands")
        user.until(lambda: np.abs(np.array(states[-1].position[:3]) - q1).max() < 1e-3, 15.0,
                   "the move to the target")
        n0 = node.steps_commanded
        traj = joint_trajectory_msg(NAMES, 0, np.array([0, 300_000_000]), np.vstack([q1, q0]))
        user.publish_when_matched(user.pub(JointTrajectory, "joint_trajectory"), traj, "joint_trajectory")
        user.until(lambda: np.abs(np.array(states[-1].position[:3]) - q0).max() < 1e-3, 15.0,
                   "the trajectory back home")
        assert node.steps_commanded > n0
    finally:
        emu.stop()
