"""stepper_bridge over DDS and a real pseudo-terminal: lifecycle, streaming, refusals, e-stop.

The board is the hardware package's emulator (its own thread, a real pty,
real pyserial on the host end); the test drives the node only through ROS:
lifecycle services, topics and Trigger services.
"""
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from delta_core import load_robot
from delta_core.kinematics import inverse_kinematics
from delta_ros.convert import joint_trajectory_msg
from delta_ros.diagnostics import values_of
from delta_ros.nodes.stepper_bridge import StepperBridgeNode

from helpers import Driver

hardware = pytest.importorskip("hardware")
pytestmark = pytest.mark.ros
NAMES = ("theta1", "theta2", "theta3")


@pytest.fixture
def emulator():
    desc = load_robot("3rus")
    cfg = hardware.BoardConfig.from_description(desc)
    q = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    home = np.floor(cfg.to_steps(q) + 0.5).astype(int).tolist()
    emu = hardware.Emulator(robot=desc, initial_positions=home).start()
    try:
        yield emu, cfg, q
    finally:
        emu.stop()


@pytest.fixture
def rig(spinner, ros_context, emulator):
    emu, cfg, q_home = emulator
    drv = Driver(ros_context)
    spinner.add(drv.node)
    got = {"states": drv.listen(JointState, "joint_states"),
           "diag": drv.listen(DiagnosticArray, "/diagnostics")}

    def make(**params):
        params.setdefault("port", emu.port)
        # a loaded test machine may delay heartbeats; the watchdog itself is hardware's to test
        params.setdefault("watchdog_s", 1.0)
        node = spinner.add(StepperBridgeNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()]))
        return node

    def transition(tid):
        cli = drv.node.create_client(ChangeState, "/stepper_bridge/change_state")
        spinner.until(cli.service_is_ready, 5.0, "change_state")
        fut = cli.call_async(ChangeState.Request(transition=Transition(id=tid)))
        spinner.until(fut.done, 20.0, f"transition {tid}")
        return fut.result().success

    def state():
        cli = drv.node.create_client(GetState, "/stepper_bridge/get_state")
        spinner.until(cli.service_is_ready, 5.0, "get_state")
        fut = cli.call_async(GetState.Request())
        spinner.until(fut.done, 5.0, "get_state answer")
        return fut.result().current_state.id

    def trigger(name):
        cli = drv.node.create_client(Trigger, f"/stepper_bridge/{name}")
        spinner.until(cli.service_is_ready, 5.0, name)
        fut = cli.call_async(Trigger.Request())
        spinner.until(fut.done, 10.0, f"{name} answer")
        return fut.result()

    def last_diag():
        return values_of(got["diag"][-1].status[0]), got["diag"][-1].status[0]

    return dict(emu=emu, cfg=cfg, q_home=q_home, drv=drv, got=got, make=make, transition=transition,
                state=state, trigger=trigger, last_diag=last_diag)


def _move(q0, q1, T=0.4, n=41):
    s = np.linspace(0, 1, n)
    b = 10 * s**3 - 15 * s**4 + 6 * s**5
    db = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    ddb = (60 * s - 180 * s**2 + 120 * s**3) / T**2
    d = np.asarray(q1) - np.asarray(q0)
    t_ns = np.round(s * T * 1e9).astype(np.int64)
    return joint_trajectory_msg(NAMES, 0, t_ns, q0 + np.outer(b, d), np.outer(db, d), np.outer(ddb, d))


def test_lifecycle_opens_energises_stops_and_closes_the_board(spinner, rig):
    node = rig["make"]()
    assert rig["state"]() == State.PRIMARY_STATE_UNCONFIGURED and node.worker is None
    assert rig["transition"](Transition.TRANSITION_CONFIGURE)
    assert node.worker.board.state == "inactive" and node.worker.board.identity.axes == 3
    assert rig["transition"](Transition.TRANSITION_ACTIVATE)
    spinner.until(lambda: node.worker.status is not None and all(node.worker.status.enabled), 5.0,
                  "drivers energised")
    spinner.until(lambda: rig["got"]["states"], 5.0, "joint_states from the step counters")
    js = rig["got"]["states"][-1]
    steps = np.asarray(rig["emu"].positions_steps)
    np.testing.assert_allclose(js.position, rig["cfg"].to_joint(steps), rtol=0, atol=1e-12)
    assert rig["transition"](Transition.TRANSITION_DEACTIVATE)
    spinner.until(lambda: not any(node.worker.status.enabled), 5.0, "drivers off")
    assert rig["transition"](Transition.TRANSITION_CLEANUP)
    assert node.worker is None and rig["state"]() == State.PRIMARY_STATE_UNCONFIGURED


@pytest.mark.parametrize("port", ["", "/dev/no-such-board"])
def test_configure_fails_cleanly_without_a_board(spinner, rig, port):
    node = rig["make"](port=port)
    assert not rig["transition"](Transition.TRANSITION_CONFIGURE)
    assert rig["state"]() == State.PRIMARY_STATE_UNCONFIGURED and node.worker is None


def test_a_joint_trajectory_is_streamed_and_every_step_executed(spinner, rig):
    node = rig["make"](autostart=True, home_on_activate=True)
    assert node.active
    q0 = rig["q_home"]
    q1 = q0 + np.array([0.05, -0.04, 0.03])
    rig["drv"].publisher(JointTrajectory, "joint_trajectory", latched=True).publish(_move(q0, q1))
    spinner.until(node.finished, 15.0, "the move to finish")
    assert node.worker.last_error == ""
    target = np.floor(rig["cfg"].to_steps(q1) + 0.5).astype(int)
    assert np.array_equal(rig["emu"].positions_steps, target)
    assert node.steps_commanded == node.steps_executed > 0
    n0 = len(rig["got"]["diag"])
    spinner.until(lambda: len(rig["got"]["diag"]) > n0, 3.0, "diagnostics")
    v, st = rig["last_diag"]()
    assert v["steps_commanded"] == v["steps_executed"] == str(node.steps_commanded)
    assert v["fault"] == "NONE" and "retransmits" in v and "queue_depth" in v


def test_a_trajectory_beyond_the_joint_limits_is_refused_before_anything_moves(spinner, rig):
    node = rig["make"](autostart=True, home_on_activate=True)
    q0 = rig["q_home"]
    q1 = q0 + np.array([0.0, 0.0, 3.0])               # past the 1.75 rad limit
    before = rig["emu"].positions_steps
    rig["drv"].publisher(JointTrajectory, "joint_trajectory", latched=True).publish(_move(q0, q1))
    spinner.until(lambda: node.worker.refused == 1, 10.0, "the refusal")
    assert "nothing sent" in node.worker.last_error and "limit" in node.worker.last_error
    spinner.spin_for(0.3)
    assert rig["emu"].positions_steps == before and node.steps_commanded == 0


def test_estop_stops_at_once_latches_and_clear_fault_resumes(spinner, rig):
    node = rig["make"](autostart=True, home_on_activate=True)
    q0 = rig["q_home"]
    q1 = q0 + np.array([0.3, 0.3, 0.3])
    rig["drv"].publisher(JointTrajectory, "joint_trajectory", latched=True).publish(_move(q0, q1, T=2.0))
    spinner.until(lambda: node.worker.status is not None and node.worker.status.moving, 10.0, "moving")
    r = rig["trigger"]("estop")
    assert r.success
    spinner.until(lambda: node.worker.status.fault == "ESTOP", 5.0, "the latched fault")
    p1 = rig["emu"].positions_steps
    spinner.spin_for(0.3)
    assert rig["emu"].positions_steps == p1                       # no more pulses
    target = np.floor(rig["cfg"].to_steps(q1) + 0.5).astype(int)
    assert not np.array_equal(p1, target)                         # it did stop short
    assert rig["trigger"]("clear_fault").success
    spinner.until(lambda: node.worker.status.fault == "NONE", 5.0, "fault cleared")
    assert rig["trigger"]("home").success
    home = np.floor(rig["cfg"].to_steps(q0) + 0.5).astype(int)
    assert np.array_equal(rig["emu"].positions_steps, home)


def test_position_targets_are_streamed_as_rest_to_rest_moves(spinner, rig):
    node = rig["make"](autostart=True, home_on_activate=True, target_time_s=0.3)
    spinner.until(lambda: node.worker.status is not None, 5.0, "status")
    q1 = rig["q_home"] + np.array([-0.02, 0.02, 0.01])
    m = Float64MultiArray()
    m.data = q1.tolist()
    rig["drv"].publisher(Float64MultiArray, "position_commands").publish(m)
    spinner.until(lambda: node.worker.trajectories_done == 1 and node.worker.idle, 10.0, "the move")
    assert node.worker.last_error == ""
    assert np.array_equal(rig["emu"].positions_steps,
                          np.floor(rig["cfg"].to_steps(q1) + 0.5).astype(int))


@pytest.mark.parametrize("start", ["where the move ends", "elsewhere"])
def test_a_trajectory_sent_during_a_move_runs_after_it(spinner, rig, start):
    # it is planned from where the move ends, not from the axes' position on the way (which
    # the board has left by the time it streams: the clean-clone suite had that refusal)
    node = rig["make"](autostart=True, home_on_activate=True, approach_time_s=0.3)
    q0 = rig["q_home"]
    q1 = q0 + np.array([0.1, 0.1, 0.1])
    q2 = q1 if start == "where the move ends" else q1 + np.array([0.02, -0.01, 0.0])
    pub = rig["drv"].publisher(JointTrajectory, "joint_trajectory", latched=True)
    pub.publish(_move(q0, q1, T=1.0))
    spinner.until(lambda: node.worker.status is not None and node.worker.status.moving, 10.0, "moving")
    pub.publish(_move(q2, q0))
    spinner.until(lambda: node.worker.trajectories_done == 2 and node.worker.idle, 15.0, "both moves")
    assert node.worker.refused == 0 and node.worker.last_error == ""
    assert np.array_equal(rig["emu"].positions_steps,
                          np.floor(rig["cfg"].to_steps(q0) + 0.5).astype(int))
    assert node.steps_commanded == node.steps_executed > 0
