"""The planner's torque check by the compiled joint-space route against the numpy reference route.

``check_torques(..., compiled=True)`` (the default) evaluates τ = M̄ q̈ + C̄ q̇ + ḡ and
τ_g = ḡ in one compiled call; the reference maps the joint motion to the platform
(FK, J_P) and runs the core's inverse dynamics.  Same torques (1e-9 N·m, N) on the
dense grid of both robots' fast circles, the same needed time scale, and rows the
compiled route cannot vouch for (near-singular) go to the reference, which refuses them.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core.dynamics.compiled_id import joint_torques_and_gravity
from delta_core.errors import KinematicsError
from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from delta_core.trajectory.reference import reference
from hardware.axis import BoardConfig
from hardware.feasibility import check_torques
from hardware.joint_trajectory import JointTrajectory


@pytest.mark.parametrize("name", ("3rus", "3pus"))
def test_compiled_torque_check_equals_the_reference_route(name):
    d = load_robot(name)
    t = np.linspace(0.0, 1.0, 201)
    ik = inverse_kinematics(d, *reference(d, 1.0).evaluate(t))
    tt, q, dq, ddq = JointTrajectory(t, ik.q, ik.dq, ik.ddq).dense()
    budget = BoardConfig.from_description(d).torque_limits
    ref = check_torques(d, budget * 100, tt, q, dq, ddq, compiled=False)
    fast = check_torques(d, budget * 100, tt, q, dq, ddq)
    np.testing.assert_allclose(fast[0], ref[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast[1], ref[1], rtol=0, atol=1e-9)
    assert fast[2] == ref[2]
    assert np.abs(ref[0]).max() > 0.5
    limits = 0.9 * np.abs(ref[0]).max(axis=0)       # below the peak: refused (3RUS: with a time scale)
    errs = []
    for compiled in (False, True):
        with pytest.raises(Exception) as ei:
            check_torques(d, limits, tt, q, dq, ddq, compiled=compiled)
        errs.append(ei.value)
    assert type(errs[0]) is type(errs[1]) and str(errs[0]) == str(errs[1])
    if name == "3rus":       # gravity alone fits: a time scale would do (3PUS: holding the weight does not)
        assert errs[1].scale == pytest.approx(errs[0].scale, rel=1e-12) and errs[1].scale > 1
    else:
        assert errs[0].scale is None and errs[1].scale is None


def test_rows_it_cannot_vouch_for_go_to_the_reference_route():
    d = load_robot("3rus")
    q = np.array([[0.1, 0.2, 0.3], [1.9, 1.9, 1.9]])          # the second: beyond the joint limit 1.75
    z = np.zeros_like(q)
    assert joint_torques_and_gravity(d, q[:1], z[:1], z[:1]) is not None
    assert joint_torques_and_gravity(d, q, z, z) is None       # -> the numpy route decides
    args = (d, np.full(3, 1e3), np.arange(2.0), q, z, z)
    for a, b in zip(check_torques(*args), check_torques(*args, compiled=False)):
        np.testing.assert_array_equal(a, b)
    bad = q.copy()
    bad[1] = (0.0, 2.9, 0.0)                                    # no platform position: refused
    with pytest.raises(KinematicsError):
        check_torques(d, np.full(3, 1e3), np.arange(2.0), bad, z, z)
