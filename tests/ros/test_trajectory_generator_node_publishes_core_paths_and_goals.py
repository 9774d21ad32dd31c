"""trajectory_generator node over DDS: the core's paths sampled exactly; goals; start/stop."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from delta_core import load_robot
from delta_core.trajectory.reference import reference
from delta_ros.convert import parse_platform_trajectory
from delta_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
from delta_ros.params import ParameterError

from helpers import Driver

pytestmark = pytest.mark.ros


@pytest.fixture
def rig(spinner, ros_context):
    def make(**params):
        drv = Driver(ros_context)
        spinner.add(drv.node)
        got = drv.listen(MultiDOFJointTrajectory, "platform_trajectory", latched=True)
        node = spinner.add(TrajectoryGeneratorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()]))
        return node, drv, got
    return make


@pytest.mark.parametrize("robot", ["3rus", "3pus", "3rus-li-xu"])
def test_the_reference_path_is_sampled_exactly_at_k_over_rate(spinner, rig, robot):
    node, drv, got = rig(robot=robot, sample_rate_hz=200.0)
    spinner.until(lambda: got, 5.0, "the trajectory")
    pts = parse_platform_trajectory(got[0])
    path = reference(load_robot(robot))
    T = path.period
    assert pts.t_ns.size == round(T * 200) + 1
    assert np.array_equal(pts.t_ns, np.arange(pts.t_ns.size) * 5_000_000)
    P, dP, ddP = path.evaluate(np.arange(pts.t_ns.size) / 200.0)
    assert np.array_equal(pts.x, P) and np.array_equal(pts.dx, dP) and np.array_equal(pts.ddx, ddP)
    assert pts.frame_id == "base" and list(got[0].joint_names) == ["platform"]
    assert pts.start_ns > 0                                  # wall clock: the start time


def test_long_runs_go_out_in_overlapping_windows_that_join_exactly(spinner, rig):
    node, drv, got = rig(sample_rate_hz=100.0, duration_s=0.6, window_s=0.2, lead_s=0.1)
    spinner.until(lambda: len(got) == 3, 10.0, "three windows")
    spinner.spin_for(0.3)
    assert len(got) == 3
    parts = [parse_platform_trajectory(m) for m in got]
    starts = [p.start_ns - parts[0].start_ns for p in parts]
    assert starts == [0, 200_000_000, 400_000_000]
    for a, b in zip(parts, parts[1:]):           # the shared boundary point is the same
        assert np.array_equal(a.x[-1], b.x[0]) and np.array_equal(a.dx[-1], b.dx[0])
    P = np.vstack([parts[0].x] + [p.x[1:] for p in parts[1:]])
    ref, _, _ = reference(load_robot("3rus")).evaluate(np.arange(61) / 100.0)
    assert np.array_equal(P, ref)


def test_a_goal_becomes_a_limited_straight_move_from_the_current_position(spinner, rig):
    node, drv, got = rig(path="point_to_point", start=[0.0, 0.0, -0.7], end=[0.0, 0.0, -0.7001],
                         max_velocity_m_s=0.1, max_acceleration_m_s2=1.0, sample_rate_hz=500.0)
    spinner.until(lambda: got, 5.0, "the first (tiny) move")
    spinner.spin_for(0.1)
    goal = PointStamped()
    goal.header.frame_id = "base"
    goal.point.x, goal.point.y, goal.point.z = 0.1, -0.05, -0.75
    drv.publisher(PointStamped, "platform_goal").publish(goal)
    spinner.until(lambda: len(got) == 2, 5.0, "the move to the goal")
    pts = parse_platform_trajectory(got[1])
    np.testing.assert_allclose(pts.x[0], [0.0, 0.0, -0.7001], atol=1e-12)
    np.testing.assert_allclose(pts.x[-1], [0.1, -0.05, -0.75], atol=1e-12)
    speed = np.linalg.norm(pts.dx, axis=1)
    acc = np.linalg.norm(pts.ddx, axis=1)
    assert speed.max() <= 0.1 * (1 + 1e-9) and acc.max() <= 1.0 * (1 + 1e-9)
    assert speed.max() > 0.05                     # it is not needlessly slow either
    d = pts.x[-1] - pts.x[0]                       # straight: every point on the segment
    u = (pts.x - pts.x[0]) - np.outer((pts.x - pts.x[0]) @ d / (d @ d), d)
    assert np.abs(u).max() < 1e-12
    assert np.abs(pts.dx[0]).max() == 0.0 and np.abs(pts.dx[-1]).max() < 1e-12
    # stamped 0, "start on receipt": the controller starts it at its own clock (a stamp from this
    # node's clock, behind a lock-step controller's, would put the move's start in its past)
    assert pts.start_ns == 0


def test_a_goal_sent_during_a_move_waits_for_its_end_and_starts_there(spinner, rig):
    node, drv, got = rig(autostart=False, max_velocity_m_s=0.2, max_acceleration_m_s2=2.0,
                         sample_rate_hz=500.0, goal_hold_s=0.05)
    pub = drv.publisher(PointStamped, "platform_goal")
    t_sent = node.get_clock().now().nanoseconds
    for xyz in ((0.1, 0.0, -0.7), (0.1, 0.0, -0.78)):
        goal = PointStamped()
        goal.header.frame_id = "base"
        goal.point.x, goal.point.y, goal.point.z = xyz
        pub.publish(goal)
        spinner.until(lambda: len(got) >= 1, 5.0, "the first move")
    spinner.until(lambda: len(got) == 2, 5.0, "the second move, after the first")
    waited = (node.get_clock().now().nanoseconds - t_sent) * 1e-9
    first, second = (parse_platform_trajectory(m) for m in got)
    assert first.start_ns == second.start_ns == 0
    assert waited >= first.t_ns[-1] * 1e-9 + 0.05         # the first's duration, then the hold
    np.testing.assert_array_equal(second.x[0], first.x[-1])    # from where the first ends, at rest
    np.testing.assert_allclose(second.x[-1], [0.1, 0.0, -0.78], atol=1e-12)
    assert np.abs(second.dx[0]).max() == 0.0


def test_a_goal_during_an_endless_path_is_refused(spinner, rig):
    node, drv, got = rig(sample_rate_hz=100.0, window_s=0.1, forever=True)
    spinner.until(lambda: got, 5.0, "the endless path")
    goal = PointStamped()
    goal.header.frame_id = "base"
    goal.point.x, goal.point.y, goal.point.z = 0.05, 0.0, -0.75
    drv.publisher(PointStamped, "platform_goal").publish(goal)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "the refusal")
    assert "~/stop" in node.refusals.last["platform_goal"]


@pytest.mark.parametrize("point, frame, fragment", [
    ((0.0, 0.0, -2.0), "base", "outside the workspace"),
    ((0.0, math.nan, -0.7), "base", "not finite"),
    ((0.0, 0.0, -0.7), "world", "expected 'base'"),
])
def test_bad_goals_are_refused_and_nothing_is_published(spinner, rig, point, frame, fragment):
    node, drv, got = rig()
    spinner.until(lambda: got, 5.0, "the reference path")
    goal = PointStamped()
    goal.header.frame_id = frame
    goal.point.x, goal.point.y, goal.point.z = point
    drv.publisher(PointStamped, "platform_goal").publish(goal)
    spinner.until(lambda: node.refusals.total == 1, 5.0, "the refusal")
    assert fragment in node.refusals.last["platform_goal"]
    spinner.spin_for(0.2)
    assert len(got) == 1


def test_stop_publishes_the_empty_trajectory_and_start_begins_again(spinner, rig):
    node, drv, got = rig(autostart=False)
    spinner.spin_for(0.2)
    assert got == []
    calls = {n: drv.node.create_client(Trigger, f"/trajectory_generator/{n}") for n in ("start", "stop")}
    for name, expect in (("start", 1), ("stop", 2)):
        spinner.until(calls[name].service_is_ready, 5.0, f"~/{name}")
        fut = calls[name].call_async(Trigger.Request())
        spinner.until(fut.done, 5.0, f"~/{name} answer")
        assert fut.result().success
        spinner.until(lambda: len(got) == expect, 5.0, f"trajectory after ~/{name}")
    assert len(got[0].points) > 0 and got[1].points == []


@pytest.mark.parametrize("params, fragment", [
    ({"path": "line"}, "end"),
    ({"sample_rate_hz": 3.0}, "whole-nanosecond"),
    ({"window_s": 0.2, "lead_s": 0.3}, "shorter than window_s"),
    ({"path": "circle", "radius_m": 0.9}, "outside"),
])
def test_bad_parameters_are_refused_at_start(ros_context, params, fragment):
    with pytest.raises(ParameterError, match=fragment):
        TrajectoryGeneratorNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])


def test_forever_streams_window_after_window_until_stop(spinner, rig):
    node, drv, got = rig(sample_rate_hz=100.0, window_s=0.1, lead_s=0.05, forever=True)
    spinner.until(lambda: len(got) >= 6, 10.0, "six windows of an endless path")
    parts = [parse_platform_trajectory(m) for m in got]
    assert all(np.array_equal(a.x[-1], b.x[0]) for a, b in zip(parts, parts[1:]))
    T = reference(load_robot("3rus")).period
    assert (parts[-1].start_ns - parts[0].start_ns) * 1e-9 >= 0.5 - 1e-9 and T == 1.0
