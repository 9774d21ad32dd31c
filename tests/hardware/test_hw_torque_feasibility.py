"""The torque check: joint-space route to the core's inverse dynamics, and the time-scaling law.

* joint states -> (P, Ṗ, P̈) -> τ equals the core's τ computed from the
  analytic platform circle directly;
* the holding torque of the 3RUS at (0, 0, -0.7) is the thesis's -2.7428 N·m;
* τ(k) = τ_g + (τ(1) - τ_g)/k² holds exactly for a trajectory slowed k times
  (evaluated independently on the circle of period k·T).
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core.dynamics import inverse_dynamics
from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from hardware.feasibility import gravity_torques, joint_torques, platform_motion, required_scale

from hw_helpers import platform_circle


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_joint_space_route_matches_the_platform_route(name):
    robot = load_robot(name)
    t = np.linspace(0, 1, 301)
    P, dP, ddP = platform_circle(name, t)
    ref = inverse_dynamics(robot, P, dP, ddP, model=1)
    ik = ref.ik
    P2, dP2, ddP2 = platform_motion(robot, ik.q, ik.dq, ik.ddq)
    assert np.allclose(P2, P, atol=1e-12) and np.allclose(dP2, dP, atol=1e-10)
    assert np.allclose(ddP2, ddP, atol=1e-8)
    tau = joint_torques(robot, ik.q, ik.dq, ik.ddq)
    assert np.allclose(tau, ref.tau, rtol=1e-9, atol=1e-9)


def test_holding_torque_of_the_3rus_at_home():
    robot = load_robot("3rus")
    q = inverse_kinematics(robot, np.array([0.0, 0.0, -0.7])).q
    tau = gravity_torques(robot, q[None])[0]
    assert np.allclose(tau, -2.7428, atol=5e-4)


def test_time_scaling_law_is_exact():
    robot = load_robot("3rus")
    T, k = 0.4, 1.7
    t = np.linspace(0, T, 201)
    ik = inverse_kinematics(robot, *platform_circle("3rus", t, T))
    tau1 = joint_torques(robot, ik.q, ik.dq, ik.ddq)
    tau_g = gravity_torques(robot, ik.q)
    # the slowed trajectory is the circle of period kT, sampled at the same path points
    ref = inverse_dynamics(robot, *platform_circle("3rus", k * t, k * T), model=1).tau
    assert np.allclose(tau_g + (tau1 - tau_g) / k ** 2, ref, rtol=1e-9, atol=1e-9)
    limits = np.full(3, np.abs(ref).max())
    assert required_scale(tau1, tau_g, limits) == pytest.approx(k, rel=1e-6)
    assert required_scale(tau1, tau_g, np.full(3, 0.5)) == float("inf")
