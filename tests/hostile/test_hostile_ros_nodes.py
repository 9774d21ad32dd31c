"""The five nodes against hostile parameters and messages, over real DDS (loopback).

A refused SetParameters keeps the node running with its old values, and its
reason names the problem without quoting a file; a target outside the joint
limits and a joint state stamped far in the future are refused alone; the
bridge refuses a lifecycle transition by id before configure instead of
dying in rclpy.
"""
from __future__ import annotations

import numpy as np
import pytest
import rclpy
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from delta_core import load_robot
from delta_core.kinematics import inverse_kinematics
from delta_ros.convert import joint_trajectory_msg, time_msg
from delta_ros.nodes.controller import ControllerNode
from delta_ros.nodes.inverse_kinematics import InverseKinematicsNode
from delta_ros.nodes.simulator import SimulatorNode
from delta_ros.nodes.stepper_bridge import StepperBridgeNode
from delta_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
from hostile_cli import assert_refused, run_cases
from hostile_files import secret_free
from ros_fixtures import Driver, ros_context, ros_domain, spinner  # noqa: F401 -- fixtures

pytestmark = pytest.mark.ros
NAMES = ("theta1", "theta2", "theta3")
MS = 1_000_000
ROBOT_FILES = ("fifo", "dev_zero", "directory", "secret_lines", "secret_yaml", "secret_bad_yaml",
               "alias_bomb", "binary", "huge_integer", "long_list", "duplicate_key", "missing")
NODES = {"controller": (ControllerNode, dict(max_state_age_s=0.0)),
         "inverse_kinematics": (InverseKinematicsNode, {}),
         "simulator": (SimulatorNode, dict(clock="sim")),
         "trajectory_generator": (TrajectoryGeneratorNode, dict(autostart=False)),
         "stepper_bridge": (StepperBridgeNode, {})}


def _set(spinner, client, params):
    fut = client.set_parameters(params)
    spinner.until(fut.done, 20.0, "set_parameters")
    return fut.result().results


@pytest.mark.parametrize("name", sorted(NODES))
def test_a_node_refuses_hostile_parameter_sets_and_keeps_running(spinner, ros_context, hostile, name):
    cls, params = NODES[name]
    node = spinner.add(cls(context=ros_context, parameter_overrides=[Parameter(k, value=v)
                                                                       for k, v in params.items()]))
    probe = spinner.add(rclpy.create_node("probe", context=ros_context))
    client = AsyncParameterClient(probe, cls.NAME)
    spinner.until(client.services_are_ready, 10.0, "parameter services")
    # the loader's cases are all tried on the controller; the other nodes get one of each kind
    files = ROBOT_FILES if name == "controller" else ("fifo", "secret_lines", "alias_bomb", "huge_integer")
    sets = [[Parameter("robot", value=hostile[c])] for c in files]
    if name == "controller":
        sets += [[Parameter("gains", value=hostile[c])] for c in ROBOT_FILES]
        sets += [[Parameter("pd.kp", value=[1e308 * 10.0])], [Parameter("robot", value="x" * 100_000)]]
    if name == "trajectory_generator":
        sets += [[Parameter("duration_s", value=1e6)], [Parameter("duration_s", value=1e300)]]
    before = dict(node.params.values)
    for ps in sets:
        (res,) = _set(spinner, client, ps)[:1]
        assert not res.successful, ps
        assert res.reason and secret_free(res.reason) and len(res.reason) <= 400, res.reason
        assert node.params.values == before and node.get_parameter("robot").value == before["robot"]
    # still alive and still accepting a good set (another robot file: the same robot, cheap to build)
    good = hostile["good_robot"]
    assert all(r.successful for r in _set(spinner, client, [Parameter("robot", value=good)]))
    assert node.params["robot"] == good


def test_node_start_up_with_hostile_input_is_one_line_exit_2(ros_domain, hostile):
    cases = [["node", "controller", "--ros-args", "-p", f"robot:={hostile[c]}"]
             for c in ("directory", "fifo", "secret_lines", "alias_bomb")]
    cases += [["node", "inverse_kinematics", "--ros-args", "--params-file", hostile[c]]
              for c in ("missing", "directory", "fifo", "dev_zero")]
    cases += [["node", "controller", "--ros-args", "-p", f"gains:={hostile['secret_yaml']}"],
              ["node", "trajectory_generator", "--ros-args", "-p", "sample_rate_hz:=20000.0",
               "-p", "duration_s:=100000.0"],
              ["run", "sim", "--duration", "1e9", "--quiet"], ["run", "sim", "--rate", "1e300", "--quiet"],
              ["run", "sim", "--robot", hostile["directory"], "--duration", "0.2", "--quiet"],
              ["run", "sim", "--gains", hostile["secret_lines"], "--duration", "0.2", "--quiet"]]
    for r in run_cases("delta_ros.cli", cases, timeout=120):
        assert_refused(r)
        assert secret_free(r["stderr"]), r["stderr"]


def _state(t_ns, q):
    js = JointState(name=list(NAMES), position=list(q), velocity=[0.0] * 3)
    js.header.stamp = time_msg(t_ns)
    return js


def test_the_controller_refuses_targets_outside_the_limits_and_a_future_stamp_alone(spinner, ros_context):
    node = spinner.add(ControllerNode(context=ros_context, parameter_overrides=[
        Parameter("max_state_age_s", value=0.0)]))
    drv = Driver(ros_context)
    spinner.add(drv.node)
    efforts = drv.listen(Float64MultiArray, "effort_commands")
    traj = drv.publisher(JointTrajectory, "joint_trajectory", latched=True)
    states = drv.publisher(JointState, "joint_states")
    spinner.spin_for(0.3)
    desc = load_robot("3rus")
    q0 = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    now = node.get_clock().now().nanoseconds
    far = np.tile(q0, (3, 1))
    far[1:, 0] = 3.0                     # theta1 = 3 rad: beyond the 1.75 rad limit
    traj.publish(joint_trajectory_msg(NAMES, now, np.array([0, 100, 200]) * MS, far))
    spinner.until(lambda: node.refusals.counts["joint_trajectory"] == 1, 10.0, "trajectory refused")
    assert "joint limits" in node.refusals.last["joint_trajectory"]
    assert not node.trajectory_starts_ns
    # states: good, one far in the future, good again -> two commands, one refusal
    states.publish(_state(now, q0))
    spinner.until(lambda: len(efforts) == 1, 10.0, "first command")
    states.publish(_state(now + 10 ** 6 * 10 ** 9, q0))
    spinner.until(lambda: node.refusals.counts["joint_states"] == 1, 10.0, "future state refused")
    assert "ahead of the node clock" in node.refusals.last["joint_states"]
    for k in range(1, 4):
        states.publish(_state(now + k * MS, q0))
        spinner.until(lambda: len(efforts) == k + 1, 10.0, f"command {k} after the bad stamp")
    assert node.refusals.counts["joint_states"] == 1
    # holding the position found: no torque chases the refused target
    assert np.abs(np.array(efforts[-1].data)).max() < 50.0


def test_the_bridge_refuses_a_transition_its_state_lacks_and_keeps_running(spinner, ros_context):
    """(Its targets beyond the joint limits are refused by the planner before anything moves:
    tests/ros/test_stepper_bridge_lifecycle_drives_the_board_emulator.py.)"""
    spinner.add(StepperBridgeNode(context=ros_context))
    drv = Driver(ros_context)
    spinner.add(drv.node)
    change = drv.node.create_client(ChangeState, "/stepper_bridge/change_state")
    get = drv.node.create_client(GetState, "/stepper_bridge/get_state")
    spinner.until(lambda: change.service_is_ready() and get.service_is_ready(), 10.0, "lifecycle services")
    for tid in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE, 99):
        fut = change.call_async(ChangeState.Request(transition=Transition(id=tid)))
        spinner.until(fut.done, 10.0, f"transition {tid} answered")
        assert fut.result().success is False
    fut = get.call_async(GetState.Request())
    spinner.until(fut.done, 10.0, "get_state answered (the node is alive)")
    assert fut.result().current_state.id == State.PRIMARY_STATE_UNCONFIGURED
