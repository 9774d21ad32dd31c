"""controller node over DDS: the core's control law on interpolated targets; bad input refused."""
import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from delta_core import load_robot
from delta_core.control import JointMeasurement, JointTarget, make_controller
from delta_core.kinematics import inverse_kinematics
from delta_ros.convert import joint_trajectory_msg, time_msg
from delta_ros.interpolation import PiecewiseSpline
from delta_ros.nodes.controller import ControllerNode

from helpers import Driver, sample_circle

pytestmark = pytest.mark.ros
NAMES = ("theta1", "theta2", "theta3")
MS = 1_000_000
# The node's default law is the core's compiled update (one numba call): the same terms and law as
# the controller object, in another order of operations, so equal to rounding only (~1e-16 of
# |τ| measured; 1e-12 leaves room for unlucky cancellations and is far below any physical
# effect, ~1e-11 N·m).  The Python controller object stays the reference, and with
# compiled_law:=false the node runs it itself and must equal it bit for bit.
RTOL = 1e-12


def _same(a, tau, exact=False) -> bool:
    a, tau = np.asarray(a, dtype=float), np.asarray(tau, dtype=float)
    if exact:
        return np.array_equal(a, tau)
    return a.shape == tau.shape and float(np.max(np.abs(a - tau))) <= RTOL * float(np.max(np.abs(tau)))


def _state(t_ns, q, dq, names=NAMES, extra=0):
    js = JointState(name=list(names) + [f"psi{i}" for i in range(1, extra + 1)],
                    position=list(q) + [0.1] * extra, velocity=list(dq) + [0.0] * extra)
    js.header.stamp = time_msg(t_ns)
    return js


@pytest.fixture
def rig(spinner, ros_context):
    def make(**params):
        params.setdefault("max_state_age_s", 0.0)    # a loaded machine must not make states stale
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        node = spinner.add(ControllerNode(context=ros_context, parameter_overrides=overrides))
        drv = Driver(ros_context)
        spinner.add(drv.node)
        efforts = drv.listen(Float64MultiArray, "effort_commands")
        errors = drv.listen(JointState, "tracking_error")
        traj = drv.publisher(JointTrajectory, "joint_trajectory", latched=True)
        states = drv.publisher(JointState, "joint_states")
        spinner.spin_for(0.2)
        return node, traj, states, efforts, errors
    return make


def _circle_joints(robot="3rus", n_ms=3000):
    desc = load_robot(robot)
    t, P, dP, ddP = sample_circle((0, 0, -0.7), 0.3, 1.0, n_ms * 1e-3, 1000)
    ik = inverse_kinematics(desc, P, dP, ddP)
    return desc, t, ik


@pytest.mark.parametrize("compiled", [True, False])
def test_commands_equal_the_core_controller_on_the_interpolated_target(spinner, rig, compiled):
    node, traj, states, efforts, errors = rig(controller="smc", design_model=2, gains="tuned",
                                              compiled_law=compiled)
    desc, t, ik = _circle_joints()
    start = node.get_clock().now().nanoseconds
    # every 5th point only: the controller has to interpolate between them
    traj.publish(joint_trajectory_msg(NAMES, start, t[::5], ik.q[::5], ik.dq[::5], ik.ddq[::5]))
    spinner.spin_for(0.2)
    ref = make_controller("smc", desc, 2, "tuned")
    spline = PiecewiseSpline(t[::5], ik.q[::5], ik.dq[::5], ik.ddq[::5])
    rng = np.random.default_rng(3)
    expected = []
    for k in range(0, 12):
        t_ns = start + k * 3 * MS                       # off the knots for most k
        q = ik.q[3 * k] + rng.normal(scale=1e-3, size=3)
        dq = ik.dq[3 * k] + rng.normal(scale=1e-2, size=3)
        qd, dqd, ddqd = spline.evaluate(k * 3 * MS)
        expected.append((ref.update(k * 3e-3, JointTarget(qd, dqd, ddqd), JointMeasurement(q, dq)),
                         q - qd, dq - dqd))
        states.publish(_state(t_ns, q, dq, extra=3))   # passive joints in the message are fine
        spinner.until(lambda: len(efforts) == k + 1, 5.0, f"command {k}")
    for k, (tau, e, de) in enumerate(expected):
        assert _same(efforts[k].data, tau, exact=not compiled), (k, np.array(efforts[k].data) - tau)
    spinner.until(lambda: len(errors) == 12, 2.0, "tracking errors")
    for k, (tau, e, de) in enumerate(expected):
        assert list(errors[k].name) == list(NAMES)
        np.testing.assert_allclose(errors[k].position, e, rtol=0, atol=1e-15)
        np.testing.assert_allclose(errors[k].velocity, de, rtol=0, atol=1e-15)
        assert np.array_equal(errors[k].effort, efforts[k].data)    # the very command
    assert node.refusals.total == 0


def test_without_a_trajectory_it_holds_the_position_it_found(spinner, rig):
    node, traj, states, efforts, errors = rig()
    desc = load_robot("3rus")
    q0 = inverse_kinematics(desc, np.array([0.05, 0.0, -0.7])).q
    now = node.get_clock().now().nanoseconds
    states.publish(_state(now, q0, np.zeros(3)))
    spinner.until(lambda: efforts, 5.0, "a holding command")
    ref = make_controller("pd", desc, 1, "text")
    tau = ref.update(0.0, JointTarget(q0, np.zeros(3), np.zeros(3)), JointMeasurement(q0, np.zeros(3)))
    assert _same(efforts[0].data, tau)                    # gravity compensation at zero error
    assert np.all(np.abs(tau) > 0.5)


def test_the_tracking_error_goes_out_after_the_command_and_not_from_a_destroyed_node(spinner, rig):
    # on the wall clock the error is an executor task (the plant's callback runs first in one
    # process); a task still queued when its node is destroyed publishes nothing and raises nothing
    node, traj, states, efforts, errors = rig()
    q0 = inverse_kinematics(load_robot("3rus"), np.array([0.05, 0.0, -0.7])).q
    now = node.get_clock().now().nanoseconds
    node._on_state(_state(now, q0, np.zeros(3)))          # as the executor calls it
    assert len(spinner.executor._tasks) == 1              # the command is out, the error queued
    spinner.until(lambda: efforts and errors, 5.0, "the command and its tracking error")
    assert np.array_equal(errors[0].effort, efforts[0].data)
    node._on_state(_state(now + MS, q0, np.zeros(3)))
    spinner.executor.remove_node(node)
    spinner.nodes.remove(node)
    node.destroy_node()
    spinner.until(lambda: len(efforts) == 2, 5.0, "the second command")
    spinner.spin_for(0.3)                                  # runs the orphaned task
    assert len(errors) == 1 and not spinner.executor._tasks


def test_without_hold_it_waits_and_answers_when_the_trajectory_arrives(spinner, rig):
    node, traj, states, efforts, _ = rig(hold_without_trajectory=False)
    desc, t, ik = _circle_joints()
    now = node.get_clock().now().nanoseconds
    states.publish(_state(now, ik.q[0], ik.dq[0]))
    spinner.spin_for(0.3)
    assert efforts == []
    traj.publish(joint_trajectory_msg(NAMES, now, t, ik.q, ik.dq, ik.ddq))
    spinner.until(lambda: efforts, 5.0, "the answer to the waiting state")
    ref = make_controller("pd", desc, 1, "text")
    assert _same(efforts[0].data, ref.update(0.0, JointTarget(ik.q[0], ik.dq[0], ik.ddq[0]),
                                             JointMeasurement(ik.q[0], ik.dq[0])))


def test_a_new_trajectory_replaces_the_old_from_its_start_and_an_empty_one_holds(spinner, rig):
    node, traj, states, efforts, errors = rig()
    desc, t, ik = _circle_joints()
    now = node.get_clock().now().nanoseconds
    traj.publish(joint_trajectory_msg(NAMES, now, t, ik.q, ik.dq, ik.ddq))
    spinner.until(lambda: len(node.trajectory_starts_ns) == 1, 10.0, "the first trajectory")
    # the second one starts 20 ms later at a different place
    q2 = ik.q + 0.01
    traj.publish(joint_trajectory_msg(NAMES, now + 20 * MS, t, q2, ik.dq, ik.ddq))
    # (a loaded machine may take longer than a fixed wait to process a 3000-point trajectory)
    spinner.until(lambda: len(node.trajectory_starts_ns) == 2, 10.0, "the second trajectory")
    for k, t_ns in enumerate((now + 10 * MS, now + 30 * MS)):
        states.publish(_state(t_ns, ik.q[0], np.zeros(3)))
        spinner.until(lambda: len(errors) == k + 1, 5.0, "error")
    np.testing.assert_allclose(-np.array(errors[0].position), ik.q[10] - ik.q[0], atol=1e-15)
    np.testing.assert_allclose(-np.array(errors[1].position), q2[10] - ik.q[0], atol=1e-15)
    traj.publish(JointTrajectory(joint_names=list(NAMES)))            # stop
    spinner.spin_for(0.2)
    states.publish(_state(now + 40 * MS, ik.q[0], np.zeros(3)))
    spinner.until(lambda: len(errors) == 3, 5.0, "error after stop")
    # holding the desired position at the stop (the second trajectory at 30 ms... held)
    assert np.all(np.array(errors[2].velocity) == 0.0)


@pytest.mark.parametrize("fault, fragment", [
    ("names", "missing joint"), ("length", "must have 3 values"), ("nan", "not finite"),
    ("stale", "stale"), ("zero", "zero"), ("backwards", "went backwards"),
])
def test_bad_joint_states_are_refused_and_the_node_keeps_running(spinner, rig, fault, fragment):
    # only the stale case needs a tight age limit (a loaded machine delays the others)
    node, traj, states, efforts, _ = rig(max_state_age_s=0.5 if fault == "stale" else 0.0)
    desc, t, ik = _circle_joints()
    now = node.get_clock().now().nanoseconds
    traj.publish(joint_trajectory_msg(NAMES, now, t, ik.q, ik.dq, ik.ddq))
    spinner.spin_for(0.1)
    if fault == "backwards":
        states.publish(_state(now + 5 * MS, ik.q[0], ik.dq[0]))
        spinner.until(lambda: efforts, 5.0, "first command")
    bad = _state(now, ik.q[0], ik.dq[0])
    if fault == "names":
        bad.name = ["theta1", "theta2", "q3"]
    elif fault == "length":
        bad.velocity = [0.0, 0.0]
    elif fault == "nan":
        bad.position = [0.1, math.nan, 0.2]
    elif fault == "stale":
        bad.header.stamp = time_msg(now - 2_000_000_000)
    elif fault == "zero":
        bad.header.stamp = time_msg(0)
    n0 = len(efforts)
    states.publish(bad)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "the refusal")
    assert fragment in node.refusals.last["joint_states"]
    spinner.spin_for(0.1)
    assert len(efforts) == n0
    states.publish(_state(node.get_clock().now().nanoseconds, ik.q[1], ik.dq[1]))
    spinner.until(lambda: len(efforts) == n0 + 1, 5.0, "a command after the refusal")


def test_bad_trajectories_are_refused_and_the_previous_one_kept(spinner, rig):
    node, traj, states, efforts, errors = rig()
    desc, t, ik = _circle_joints()
    now = node.get_clock().now().nanoseconds
    traj.publish(joint_trajectory_msg(NAMES, now, t, ik.q, ik.dq, ik.ddq))
    spinner.spin_for(0.2)
    bad = joint_trajectory_msg(("d1", "d2", "d3"), now, t, ik.q + 1, ik.dq, ik.ddq)
    traj.publish(bad)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "first refusal")   # (latched: depth 1)
    stale = joint_trajectory_msg(NAMES, now - 5_000_000_000, t, ik.q + 1, ik.dq, ik.ddq)
    traj.publish(stale)
    spinner.until(lambda: node.refusals.total == 2, 5.0, "two refusals")
    states.publish(_state(now + 10 * MS, ik.q[10], ik.dq[10]))
    spinner.until(lambda: errors, 5.0, "error")
    assert np.abs(errors[0].position).max() < 1e-15       # still the first trajectory


def test_controller_and_gains_are_parameters_validated_on_set(spinner, rig, ros_context):
    node, *_ = rig()
    import rclpy
    probe = spinner.add(rclpy.create_node("probe", context=ros_context))
    client = AsyncParameterClient(probe, "controller")
    spinner.until(client.services_are_ready, 5.0, "parameter services")

    def set_(*params):
        fut = client.set_parameters(list(params))
        spinner.until(fut.done, 5.0, "set")
        return fut.result().results

    def set_together(*params):
        fut = client.set_parameters_atomically(list(params))
        spinner.until(fut.done, 5.0, "set atomically")
        return fut.result().result

    (r,) = set_(Parameter("pd.kp", value=[2000.0]))
    assert r.successful and np.all(node.cfg.controller.gains.kp == 2000.0)
    (r,) = set_(Parameter("pd.kd", value=[-1.0]))
    assert not r.successful and "non-negative" in r.reason
    assert np.all(node.cfg.controller.gains.kd == 100.0)              # old value kept
    r = set_together(Parameter("controller", value="pid"), Parameter("pid.ki", value=[1e9]))
    assert not r.successful and "Hurwitz" in r.reason                 # kd·kp − ki ≤ 0
    assert node.cfg.controller.name == "pd" and node.get_parameter("controller").value == "pd"
    r = set_together(Parameter("controller", value="rbf-smc"), Parameter("design_model", value=2))
    assert r.successful
    assert node.cfg.controller.name == "rbf-smc" and node.cfg.controller.design_model == 2
    (r,) = set_(Parameter("gains", value="/no/such/gains.yaml"))
    assert not r.successful and "neither a gain set" in r.reason
