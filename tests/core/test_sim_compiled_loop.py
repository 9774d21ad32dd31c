"""The compiled closed loop (sim/compiled_loop.py) against the Python tick loop, the reference.

Same path, plant and controller both ways (``simulate(..., compiled_loop=False)``
is the Python loop): the recorded platform path and joints agree to 1e-12 m
(rad), the torques to 1e-9 N·m, the RBF weights and the controller's state
after the run alike, and a run into a singularity is refused with the same
error at the same time.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core.control import make_controller
from delta_core.errors import SingularityError
from delta_core.robot import load_robot
from delta_core.sim import Plant, simulate
from delta_core.sim.compiled_loop import eligible
from delta_core.trajectory.reference import reference

TOL_M = 1e-12
LIMIT = {"3rus": 6.0, "3pus": 4.0}     # N·m / N: saturated at the start, not enough to fall
CASES = [(name, c, m) for name in ("3rus", "3pus") for c, m in
         (("pd", 1), ("pid", 2), ("smc", 1), ("rbf-smc", 2))]


def _both(desc, controller, design, plant, duration=0.2, gains="text"):
    path = reference(desc)
    ref = simulate(desc, make_controller(controller, desc, design, gains), path, duration, plant=plant,
                   compiled_loop=False)
    ctrl = make_controller(controller, desc, design, gains)
    fast = simulate(desc, ctrl, path, duration, plant=plant)
    return ref, fast, ctrl


@pytest.mark.parametrize("name,controller,design", CASES)
def test_compiled_loop_equals_the_python_loop(name, controller, design):
    d = load_robot(name)
    limit = LIMIT[name]
    for plant in (Plant(d), Plant.perturbed(d, torque_limit=limit, substeps=2)):
        assert eligible(make_controller(controller, d, design), plant)
        ref, fast, ctrl = _both(d, controller, design, plant)
        np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=TOL_M)
        np.testing.assert_allclose(fast.q, ref.q, rtol=0, atol=TOL_M)
        np.testing.assert_allclose(fast.dq, ref.dq, rtol=0, atol=1e-10)
        np.testing.assert_allclose(fast.tau, ref.tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(fast.residual_f, ref.residual_f, rtol=0, atol=1e-14)
        assert (fast.weights is None) == (ref.weights is None) == (controller != "rbf-smc")
        if fast.weights is not None:
            np.testing.assert_allclose(fast.weights, ref.weights, rtol=0, atol=1e-12)
            assert np.abs(fast.weights[-1]).max() > 0       # the network did learn something
        assert np.abs(fast.x - fast.xd).max() > 1e-4          # a real transient from the thesis start point
        if plant.torque_limit is not None:
            assert np.abs(fast.tau).max() == pytest.approx(limit)   # saturation was exercised
        ref_ctrl = make_controller(controller, d, design)
        simulate(d, ref_ctrl, reference(d), 0.2, plant=plant, compiled_loop=False)
        assert ctrl.state.keys() == ref_ctrl.state.keys() and ctrl._t_prev == ref_ctrl._t_prev
        for k, v in ctrl.state.items():
            np.testing.assert_allclose(v, ref_ctrl.state[k], rtol=0, atol=1e-12)


def test_the_same_refusal_when_the_robot_falls_into_a_singularity():
    """Torque limited to 1 mN·m the 3RUS falls under gravity and reaches a forward singularity."""
    d = load_robot("3rus")
    errs = []
    for cl in (False, True):
        with pytest.raises(SingularityError) as ei:
            simulate(d, make_controller("pd", d), reference(d), 2.0, plant=Plant(d, torque_limit=1e-3),
                     compiled_loop=cl)
        errs.append(str(ei.value))
    assert errs[0] == errs[1] and "t = 0.414 s" in errs[0]


def test_other_plants_and_controllers_take_the_python_loop():
    d = load_robot("3rus")
    ctrl = make_controller("pd", d)
    assert not eligible(ctrl, Plant(d, method="adaptive"))
    assert not eligible(ctrl, Plant.exact_and_perturbed(d))          # K robots in lock-step
    assert not eligible(ctrl, Plant(d, damping=0.1))
    assert not eligible(ctrl, Plant(d, use_compiled=False))

    class MyPD(type(ctrl)):
        pass
    assert not eligible(MyPD(d), Plant(d))
