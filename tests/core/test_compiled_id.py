"""The compiled IK + inverse dynamics (one numba call per sample or batch) against the numpy route.

The numpy route (``inverse_dynamics``: kinematics + newton_euler) is the
reference, itself checked against the matrix form (3.29) and Pinocchio.  The
compiled one must give the same torques (1e-12 N·m) and refuse exactly the
same samples with the same typed error (type, message, sample, leg).
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core.dynamics import compiled_id, inverse_dynamics, inverse_dynamics_point
from delta_core.errors import InputError, KinematicsError
from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot, preset_names
from delta_core.trajectory.reference import reference, reference_period

TOL_NM = 1e-12


def _outcome(f):
    try:
        return f()
    except (KinematicsError, InputError) as exc:
        return exc


def _same(a, b, rtol=0.0):
    if isinstance(a, Exception) or isinstance(b, Exception):
        assert type(a) is type(b), (a, b)
        assert str(a) == str(b) and getattr(a, "leg", None) == getattr(b, "leg", None)
        return type(a).__name__
    np.testing.assert_allclose(a, b, rtol=rtol, atol=TOL_NM)
    return "ok"


@pytest.mark.parametrize("name", preset_names())
@pytest.mark.parametrize("model", (1, 2))
def test_torques_equal_the_numpy_route_along_the_reference_path(name, model):
    d = load_robot(name)
    t = np.linspace(0.0, reference_period(d), 200)
    P, dP, ddP = reference(d).evaluate(t)
    ref = inverse_dynamics(d, P, dP, ddP, model=model).tau
    np.testing.assert_allclose(compiled_id.inverse_dynamics_torques(d, P, dP, ddP, model), ref,
                               rtol=0, atol=TOL_NM)
    one = np.array([inverse_dynamics_point(d, P[k], dP[k], ddP[k], model) for k in range(0, 200, 7)])
    np.testing.assert_allclose(one, ref[::7], rtol=0, atol=TOL_NM)


def _boundary(d, direction, steps=30):
    """The last accepted and the first refused pose along a ray from home (numpy route's verdict)."""
    home = np.array(d.home)
    lo, hi = 0.0, 2.0 * (d.L1 + d.L2 + d.R)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok = not isinstance(_outcome(lambda: inverse_dynamics(d, home + mid * direction, 0 * home, 0 * home)),
                            Exception)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return home + lo * direction, home + hi * direction


@pytest.mark.parametrize("name", ("3rus", "3pus", "3rus-li-xu"))
def test_same_refusals_as_the_numpy_route_in_and_at_the_edge_of_the_workspace(name):
    """Random poses inside, beyond and just either side of the workspace boundary: accepted or refused alike."""
    d = load_robot(name)
    rng = np.random.default_rng(7)
    reach = d.L1 + d.L2 + d.R
    P = list(np.array(d.home) + rng.uniform(-1.0, 1.0, (60, 3)) * np.array([reach, reach, 0.8 * reach]))
    for u in rng.normal(size=(24, 3)):
        P.extend(_boundary(d, u / np.linalg.norm(u)))
    dP, ddP = rng.normal(0.0, 0.5, (len(P), 3)), rng.normal(0.0, 5.0, (len(P), 3))
    kinds = set()
    for k in range(len(P)):
        ref = _outcome(lambda: inverse_dynamics(d, P[k], dP[k], ddP[k]).tau)
        # at the singular edge (conditioning up to the 1e3 thresholds, torques up to 1e8 N·m)
        # rounding is amplified: there the torques agree to 1e-7 relative
        kinds.add(_same(_outcome(lambda: inverse_dynamics_point(d, P[k], dP[k], ddP[k])), ref, 1e-7))
    assert {"ok", "UnreachableError", "SingularityError"} <= kinds, kinds


def test_named_refusals_single_and_batched():
    d = load_robot("3rus")
    t = np.linspace(0.0, 1.0, 20)
    P, dP, ddP = reference(d).evaluate(t)
    for bad in ((0.0, 0.0, -2.0), (0.6, 0.0, -0.7)):        # beyond reach; θ over its limit
        Pb = P.copy()
        Pb[7] = bad
        e_ref = _outcome(lambda: inverse_dynamics(d, Pb, dP, ddP))
        e = _outcome(lambda: compiled_id.inverse_dynamics_torques(d, Pb, dP, ddP))
        assert _same(e, e_ref) == "UnreachableError" and e.sample == e_ref.sample == 7
    li = load_robot("3rus-li-xu")                             # the other assembly mode
    up = np.array([0.04452938211821462, 0.03847816368360531, -0.007664742120425727])
    e = _outcome(lambda: inverse_dynamics_point(li, up, 0 * up, 0 * up))
    assert _same(e, _outcome(lambda: inverse_dynamics(li, up, 0 * up, 0 * up).tau)) == "UnreachableError"
    assert "assembly" in str(e)
    nan = dP.copy()
    nan[5, 2] = np.nan
    e = _outcome(lambda: compiled_id.inverse_dynamics_torques(d, P, nan, ddP))
    assert isinstance(e, InputError) and e.what == "velocity" and e.sample == 5
    e = _outcome(lambda: inverse_dynamics_point(d, P[0], dP[0], [0.0, np.inf, 0.0]))
    assert isinstance(e, InputError) and e.what == "acceleration"
    for bad_model in (0, 3, "x"):
        assert isinstance(_outcome(lambda: inverse_dynamics_point(d, P[0], dP[0], ddP[0], bad_model)), InputError)
    assert isinstance(_outcome(lambda: inverse_dynamics_point(d, P[:2], dP[0], ddP[0])), InputError)


@pytest.mark.parametrize("name", preset_names())
def test_joint_trajectory_equals_the_numpy_ik(name):
    d = load_robot(name)
    t = np.linspace(0.0, reference_period(d), 300)
    P, dP, ddP = reference(d).evaluate(t)
    ik = inverse_kinematics(d, P, dP, ddP)
    q, dq, ddq = compiled_id.joint_trajectory(d, P, dP, ddP)
    for a, b in ((q, ik.q), (dq, ik.dq), (ddq, ik.ddq)):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12)
    bad = P.copy()
    bad[17] = (0.0, 0.0, -5.0)
    assert compiled_id.joint_trajectory(d, bad, dP, ddP) is None          # the numpy IK decides (and names 17)
