"""Start order does not matter: a wall-clock simulator holds (brakes on, no integration) until
a controller's first command; either node can be restarted; ~/reset runs a stopped plant again.

The first test is the user's case: ``delta-ros node simulator --ros-args -p clock:=wall``
started alone as its own process, a controller 3 s later.
"""
import os
import signal
import subprocess
import sys

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from delta_core import load_robot
from delta_core.sim import default_start
from delta_ros.nodes.controller import ControllerNode
from delta_ros.nodes.simulator import SimulatorNode

from helpers import Driver

pytestmark = pytest.mark.ros
P0 = np.array(default_start(load_robot("3rus")))


def _controller(ctx):
    # a loaded machine delays states: only really old ones are refused
    return ControllerNode(context=ctx, parameter_overrides=[Parameter("max_state_age_s", value=5.0)])


def _simulator(ctx, **params):
    params = {"clock": "wall", "rate_hz": 200.0, "command_timeout_s": 0.3, **params}
    return SimulatorNode(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _stamp_ns(m):
    return m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec


def _pos(p):
    return np.array([p.pose.position.x, p.pose.position.y, p.pose.position.z])


@pytest.fixture
def watch(spinner, ros_context):
    drv = Driver(ros_context)
    spinner.add(drv.node)
    return {"poses": drv.listen(PoseStamped, "platform_pose"), "states": drv.listen(JointState, "joint_states"),
            "node": drv.node}


def _holds(spinner, watch, seconds=1.0, tol=1e-3):
    """The platform stays within ``tol`` of P0 over the next ``seconds`` (states keep coming)."""
    n0 = len(watch["poses"])
    spinner.spin_for(seconds)
    new = watch["poses"][n0:]
    assert len(new) >= 5, f"only {len(new)} states in {seconds} s"
    dev = max(np.linalg.norm(_pos(p) - P0) for p in new)
    assert dev < tol, f"the platform moved {dev:.3g} m from its start"


def test_simulator_process_started_alone_holds_then_a_controller_3_s_later_takes_over(
        spinner, ros_context, watch):
    proc = subprocess.Popen([sys.executable, "-m", "delta_ros.cli", "node", "simulator", "--ros-args",
                             "-p", "clock:=wall", "-p", "rate_hz:=200.0"], env=dict(os.environ),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        spinner.until(lambda: watch["poses"], 30.0, "the simulator's first state")
        spinner.spin_for(3.0)
        # under zero torque it would have fallen into a singular configuration in ~0.4 s
        assert all(np.linalg.norm(_pos(p) - P0) < 1e-12 for p in watch["poses"])
        assert all(max(map(abs, s.velocity)) == 0.0 for s in watch["states"])
        stamps = [p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in watch["poses"]]
        assert stamps[-1] - stamps[0] > 2.0              # time went on while it held
        spinner.add(_controller(ros_context))
        spinner.until(lambda: any(max(map(abs, s.effort[:3])) > 0 for s in watch["states"][-5:]),
                      15.0, "the controller's commands to reach the plant")
        _holds(spinner, watch)
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=10)[0].decode()
    assert "brakes released" in out and "plant stopped" not in out


def test_controller_first_then_the_simulator(spinner, ros_context, watch):
    spinner.add(_controller(ros_context))
    spinner.spin_for(1.0)
    sim = spinner.add(_simulator(ros_context))
    spinner.until(lambda: not sim.braked, 10.0, "the first command")
    _holds(spinner, watch)
    assert sim.last_error == ""


def test_a_restarted_controller_or_simulator_picks_up_again(spinner, ros_context, watch):
    ctrl = spinner.add(_controller(ros_context))
    sim = spinner.add(_simulator(ros_context))
    spinner.until(lambda: not sim.braked, 10.0, "the first command")
    _holds(spinner, watch, 0.5)
    # the controller goes away: after command_timeout_s the brakes come on, the plant is at rest
    spinner.executor.remove_node(ctrl)
    spinner.nodes.remove(ctrl)
    ctrl.destroy_node()
    spinner.until(lambda: sim.braked, 5.0, "the brakes")
    n0 = len(watch["states"])
    spinner.spin_for(0.5)
    assert all(max(map(abs, s.velocity)) == 0.0 for s in watch["states"][n0 + 1:])
    spinner.add(_controller(ros_context))
    spinner.until(lambda: not sim.braked, 10.0, "the new controller's first command")
    _holds(spinner, watch, 0.5)
    # the simulator goes away and a new one comes up: the controller holds that one too
    spinner.executor.remove_node(sim)
    spinner.nodes.remove(sim)
    sim.destroy_node()
    spinner.spin_for(0.5)
    sim2 = spinner.add(_simulator(ros_context))
    spinner.until(lambda: not sim2.braked, 10.0, "a command to the new simulator")
    _holds(spinner, watch, 0.5)
    assert sim2.last_error == ""


def test_reset_runs_a_plant_that_stopped_on_a_core_error_again(spinner, ros_context, watch):
    sim = spinner.add(_simulator(ros_context, command_timeout_s=0.0))
    drv = Driver(ros_context, "pusher")
    spinner.add(drv.node)
    spinner.until(lambda: watch["poses"], 10.0, "the first state")
    push = Float64MultiArray()
    push.data = [60.0, 60.0, 60.0]                  # far more than gravity: it runs away
    drv.publisher(Float64MultiArray, "effort_commands").publish(push)
    spinner.until(lambda: sim.done, 20.0, "the plant to stop on a core error")
    assert "singular" in sim.last_error and not sim.running
    cli = watch["node"].create_client(Trigger, "/simulator/reset")
    spinner.until(cli.service_is_ready, 5.0, "~/reset")
    fut = cli.call_async(Trigger.Request())
    spinner.until(fut.done, 5.0, "the reset")
    assert fut.result().success and "running" in fut.result().message
    assert sim.running and sim.braked and not sim.done and sim.last_error == ""
    t_reset = sim.get_clock().now().nanoseconds
    spinner.spin_for(0.5)
    after = [p for p in watch["poses"] if _stamp_ns(p) >= t_reset]
    assert len(after) >= 5 and all(np.linalg.norm(_pos(p) - P0) < 1e-12 for p in after)
