"""Pinocchio as a third, independent inverse-dynamics engine of model 1 (issue 11).

``bench/pinocchio_model.py`` writes each robot again as Pinocchio kinematic
trees (three legs and the platform) with three loop closures, from the
description's numbers alone; its constrained inverse dynamics (rnea, the
closure Jacobian, one 12×12 solve) must give the core's actuator torques
along every preset's reference path to 1e-9 N·m.  Pinocchio also checks the
core's kinematics: the closures hold at the core's s, ṡ, s̈ in position,
velocity and acceleration.
"""
from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="needs Pinocchio: pip install pin")

from bench import pinocchio_model as pm  # noqa: E402
from delta_core.dynamics import inverse_dynamics, inverse_dynamics_point  # noqa: E402
from delta_core.robot import load_robot  # noqa: E402
from delta_core.trajectory.reference import reference, reference_period  # noqa: E402

TOL_NM = 1e-9
N_SAMPLES = 60


def _path(desc, period=None):
    T = reference_period(desc) if period is None else period
    t = np.linspace(0.0, T, N_SAMPLES, endpoint=False)
    return reference(desc, period).evaluate(t)


def _pinocchio_tau(desc, ik, robot=None):
    robot = pm.build(desc) if robot is None else robot
    data = robot.model.createData()
    out, closure = [], np.zeros(3)
    for k in range(len(ik.s)):
        q, v, a = pm.from_core(robot, ik.s[k], ik.ds[k], ik.dds[k])
        out.append(pm.constrained_inverse_dynamics(robot, data, q, v, a))
        closure = np.maximum(closure, [np.abs(e).max() for e in pm.closure_errors(robot, data, q, v, a)])
    return np.array(out), closure


@pytest.mark.parametrize("name,period", [("3rus", 1.0), ("3rus", 10.0), ("3pus", 1.0), ("3pus", 10.0),
                                         ("3rus-li-xu", None), ("3rus-staicu", None)])
def test_pinocchio_torques_equal_the_core_along_the_reference_path(name, period):
    desc = load_robot(name)
    res = inverse_dynamics(desc, *_path(desc, period), model=1)
    tau, closure = _pinocchio_tau(desc, res.ik)
    # Pinocchio's own kinematics: the core's states close every loop (m, m/s, m/s²)
    assert closure[0] < 1e-12 and closure[1] < 1e-11 and closure[2] < 1e-10, closure
    assert np.abs(res.tau).max() > 0.5            # a real load, not a trivially small one
    np.testing.assert_allclose(tau, res.tau, rtol=0, atol=TOL_NM)


def test_compiled_single_sample_route_equals_pinocchio():
    desc = load_robot("3rus")
    P, dP, ddP = _path(desc, 1.0)
    res = inverse_dynamics(desc, P, dP, ddP, model=1)
    tau, _ = _pinocchio_tau(desc, res.ik)
    point = np.array([inverse_dynamics_point(desc, P[k], dP[k], ddP[k]) for k in range(len(P))])
    np.testing.assert_allclose(point, tau, rtol=0, atol=TOL_NM)


def test_the_crosscheck_discriminates_a_wrong_description():
    """A 50 g payload the core does not know about moves Pinocchio's torques far beyond the tolerance."""
    desc = load_robot("3rus")
    res = inverse_dynamics(desc, *_path(desc, 1.0), model=1)
    heavier = pm.build(desc.with_(mp=desc.mp + 0.05))
    tau, _ = _pinocchio_tau(desc, res.ik, heavier)
    assert np.abs(tau - res.tau).max() > 1e3 * TOL_NM
