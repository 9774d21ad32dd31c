"""simulator node over DDS: states equal the core's Plant step by step; commands checked."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from delta_core import load_robot
from delta_core.sim import Plant, PlantState, default_start
from delta_ros.nodes.simulator import SimulatorNode
from delta_ros.params import ParameterError
from delta_ros.validation import stamp_ns

from helpers import Driver

pytestmark = pytest.mark.ros


@pytest.fixture
def rig(spinner, ros_context):
    def make(**params):
        drv = Driver(ros_context)
        spinner.add(drv.node)
        got = {"states": drv.listen(JointState, "joint_states"),
               "poses": drv.listen(PoseStamped, "platform_pose"),
               "clock": drv.listen(Clock, "/clock"),
               "markers": drv.listen(MarkerArray, "robot_markers")}
        cmd = drv.publisher(Float64MultiArray, "effort_commands")
        params.setdefault("clock", "sim")
        node = spinner.add(SimulatorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()]))
        return node, cmd, got
    return make


def _send(cmd, tau):
    m = Float64MultiArray()
    m.data = [float(x) for x in tau]
    cmd.publish(m)


@pytest.mark.parametrize("robot, perturbed", [("3rus", False), ("3pus", True)])
def test_each_command_advances_the_core_plant_by_one_period_exactly(spinner, rig, robot, perturbed):
    node, cmd, got = rig(robot=robot, perturbed=perturbed, rate_hz=500.0, resend_period_s=5.0)
    desc = load_robot(robot)
    plant = Plant.perturbed(desc) if perturbed else Plant(desc)
    st = plant.initial_state(default_start(desc))
    spinner.until(lambda: got["states"] and got["poses"] and got["clock"], 5.0, "the first state")
    rng = np.random.default_rng(0)
    g = -2.7 if robot == "3rus" else 10.0
    for k in range(5):
        js = got["states"][-1]
        assert stamp_ns(js.header.stamp) == k * 2_000_000
        assert js.name[:3] == list(desc.joint_names) and len(js.name) == 9
        assert np.array_equal(js.position[:3], st.q) and np.array_equal(js.velocity[:3], st.dq)
        s, ds = plant.coordinates(st)
        np.testing.assert_allclose(js.position[3:9], s[3:9], rtol=0, atol=1e-12)   # passive joints
        pose = got["poses"][-1].pose.position
        np.testing.assert_allclose([pose.x, pose.y, pose.z], plant.platform(st), rtol=0, atol=1e-15)
        assert stamp_ns(got["clock"][-1].clock) == k * 2_000_000
        tau = g + rng.normal(scale=0.5, size=3)
        n = len(got["states"])
        _send(cmd, tau)
        spinner.until(lambda: len(got["states"]) == len(got["poses"]) == len(got["clock"]) == n + 1,
                      5.0, f"state {k + 1}")
        st = plant.step(PlantState(k * 0.002, st.q, st.dq), tau, 0.002)
        assert list(got["states"][-1].effort[:3]) == list(tau)       # the applied effort
    assert node.cycles == 5 and node.refusals.total == 0


@pytest.mark.parametrize("data, fragment", [([1.0, 2.0], "must have 3 values"),
                                            ([1.0, math.inf, 0.0], "not finite"), ([], "must have 3")])
def test_bad_commands_are_refused_without_stepping(spinner, rig, data, fragment):
    node, cmd, got = rig()
    spinner.until(lambda: got["states"], 5.0, "the first state")
    m = Float64MultiArray()
    m.data = data
    cmd.publish(m)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "the refusal")
    assert fragment in node.refusals.last["effort_commands"]
    assert node.k == 0
    _send(cmd, [-2.7] * 3)
    spinner.until(lambda: node.k == 1, 5.0, "a step after the refusal")


def test_a_state_nobody_answered_is_sent_again_with_the_same_stamp(spinner, rig):
    node, cmd, got = rig(resend_period_s=0.05)
    spinner.until(lambda: len(got["states"]) >= 3, 5.0, "re-sent states")
    assert {stamp_ns(m.header.stamp) for m in got["states"]} == {0}
    assert node.k == 0


def test_the_run_stops_after_duration(spinner, rig):
    node, cmd, got = rig(duration_s=0.003)
    spinner.until(lambda: got["states"], 5.0, "the first state")
    for k in range(3):
        _send(cmd, [-2.7] * 3)
        spinner.until(lambda: node.k == k + 1, 5.0, "step")
    assert node.done
    _send(cmd, [-2.7] * 3)           # the answer to the final state: ignored, no refusal
    spinner.spin_for(0.2)
    assert node.k == 3 and node.refusals.total == 0


def test_wall_clock_steps_on_its_own_and_counts_missed_cycles(spinner, rig):
    node, cmd, got = rig(clock="wall", rate_hz=100.0, duration_s=0.2)
    spinner.until(lambda: node.done, 10.0, "20 wall-clock periods")
    assert node.cycles == 20 and node.missed == 20          # nobody sent a command
    spinner.spin_for(0.1)
    t = np.array([stamp_ns(m.header.stamp) for m in got["states"]])
    # whole periods apart; a late tick steps every period that passed (real time goes on)
    assert np.all(np.diff(t) % 10_000_000 == 0) and t[-1] - t[0] == 20 * 10_000_000
    assert len(t) + node.overrun_steps == 21


def test_markers_show_rigid_links_of_the_right_lengths(spinner, rig):
    node, cmd, got = rig(marker_rate_hz=100.0)
    spinner.until(lambda: got["markers"], 5.0, "markers")
    desc = load_robot("3rus")
    m = {mk.id: mk for mk in got["markers"][0].markers}
    arms = np.array([[p.x, p.y, p.z] for p in m[1].points]).reshape(3, 2, 3)
    rods = np.array([[p.x, p.y, p.z] for p in m[2].points]).reshape(3, 2, 3)
    np.testing.assert_allclose(np.linalg.norm(arms[:, 1] - arms[:, 0], axis=1), desc.L1, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rods[:, 1] - rods[:, 0], axis=1), desc.L2, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(arms[:, 0, :2], axis=1), desc.R, atol=1e-12)


@pytest.mark.parametrize("params, fragment", [
    ({"initial_position": [0.0, 0.0, -2.0]}, "outside the workspace"),
    ({"rate_hz": 3.0}, "whole-nanosecond"),
    ({"clock": "gps"}, "must be one of"),
])
def test_bad_parameters_are_refused_at_start(ros_context, params, fragment):
    with pytest.raises(ParameterError, match=fragment):
        SimulatorNode(context=ros_context, parameter_overrides=[Parameter(k, value=v)
                                                                for k, v in params.items()])


def test_sliders_run_off_their_rails_are_reported_when_free_fall_says(spinner, rig):
    # no torque: the 3PUS translates down at g; leg i passes its high limit at
    # t* = sqrt(2 (high - d_i(0)) / g) — the plant has no end stops, the node says so
    import json

    from diagnostic_msgs.msg import DiagnosticArray

    from delta_core.sim.limits import joint_limit_excursions
    from delta_ros.diagnostics import values_of
    node, cmd, got = rig(robot="3pus", rate_hz=1000.0, duration_s=0.3, resend_period_s=5.0)
    listener = Driver(node.context, name="diag_listener")
    spinner.add(listener.node)
    diag = listener.listen(DiagnosticArray, "/diagnostics", qos=10)
    desc = load_robot("3pus")
    spinner.until(lambda: got["states"], 5.0, "the first state")
    for k in range(300):
        _send(cmd, [0.0] * 3)
        spinner.until(lambda: node.k == k + 1, 5.0, f"step {k + 1}")
    spinner.until(lambda: len(got["states"]) == 301, 5.0, "the last state")
    t = np.array([stamp_ns(m.header.stamp) for m in got["states"]]) * 1e-9
    q = np.array([m.position[:3] for m in got["states"]])
    ex = node.excursions.excursions()
    assert ex == joint_limit_excursions(desc, t, q)
    hi = desc.joint_limits[1]
    assert [(e.leg, e.side) for e in ex] == [(1, "high"), (2, "high"), (3, "high")]
    for e in ex:
        t_star = math.sqrt(2 * (hi - q[0, e.leg - 1]) / desc.g)
        assert t_star <= e.t_first < t_star + 1e-3 + 1e-12 and e.t_last == pytest.approx(0.3)
    spinner.until(lambda: any(values_of(s).get("joint_limit_excursions", "[]") != "[]"
                              for a in diag for s in a.status), 5.0, "the excursions in /diagnostics")
    last = [values_of(s) for a in diag for s in a.status if s.name == node.get_fully_qualified_name()][-1]
    assert json.loads(last["joint_limit_excursions"]) == [e.as_dict() for e in ex]
