"""control.single.CompiledUpdate: one compiled call per update, equal to the controller object to rounding.

The controller classes (numpy) are the reference; the compiled update runs the same
design terms and the same law (``laws.law``) in another order of operations, so the two
agree to rounding (measured ~1e-16 of |τ|; checked at 1e-12), their internal states
(PID integral, RBF weights) too, and they refuse the same inputs with the same errors.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.control import CONTROLLERS, JointMeasurement, JointTarget, make_controller
from delta_core.control.single import CompiledUpdate
from delta_core.errors import InputError, SingularityError
from delta_core.jit import HAVE_NUMBA
from delta_core.kinematics import inverse_kinematics
from delta_core.sim import default_start

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="needs numba (pip install numba)")


def _targets(desc, n, rng):
    """A short wobble about the start point, measured with noise: (t, target, measurement) per tick."""
    t = np.arange(n) * 1e-3
    P = np.array(default_start(desc)) + 0.02 * np.c_[np.sin(7 * t), np.cos(5 * t), 0.3 * np.sin(3 * t)]
    ik = inverse_kinematics(desc, P, 0.02 * np.c_[7 * np.cos(7 * t), -5 * np.sin(5 * t), np.cos(3 * t)],
                            np.zeros_like(P))
    for k in range(n):
        q = ik.q[k] + rng.normal(scale=2e-3, size=3)
        dq = ik.dq[k] + rng.normal(scale=2e-2, size=3)
        yield t[k], JointTarget(ik.q[k], ik.dq[k], ik.ddq[k]), JointMeasurement(q, dq)


@pytest.mark.parametrize("robot", ["3rus", "3pus"])
@pytest.mark.parametrize("design", [1, 2])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_updates_equal_the_controller_object_to_rounding(robot, design, name):
    desc = load_robot(robot)
    ref = make_controller(name, desc, design, "text")
    fast = CompiledUpdate(make_controller(name, desc, design, "text"))
    rng = np.random.default_rng(7)
    for t, target, meas in _targets(desc, 60, rng):
        a = ref.update(t, target, meas)
        b = fast.update(t, target, meas)
        assert b.shape == (3,) and np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(a)), (t, a - b)
    for key, v in ref.state.items():
        np.testing.assert_allclose(fast.state[key], v, rtol=1e-12, atol=1e-15)
    fast.reset()
    ref.reset()
    t, target, meas = next(_targets(desc, 1, rng))
    assert np.max(np.abs(fast.update(t, target, meas) - ref.update(t, target, meas))) < 1e-9


def test_bad_inputs_get_the_controllers_errors():
    desc = load_robot("3rus")
    fast = CompiledUpdate(make_controller("pid", desc))
    q = inverse_kinematics(desc, np.array(desc.home)).q
    z = np.zeros(3)
    bad = q.copy()
    bad[1] = np.nan
    with pytest.raises(InputError, match=r"measured\.q"):
        fast.update(0.0, JointTarget(q, z, z), JointMeasurement(bad, z))
    with pytest.raises(InputError, match=r"desired\.ddq"):
        fast.update(0.0, JointTarget(q, z, np.ones(2)), JointMeasurement(q, z))
    fast.update(1.0, JointTarget(q, z, z), JointMeasurement(q, z))
    with pytest.raises(InputError, match="went backwards"):
        fast.update(0.5, JointTarget(q, z, z), JointMeasurement(q, z))
    assert np.all(fast.state["integral"] == 0)          # nothing refused was integrated
    # the legs of this 3PUS cannot meet (no platform position): the same refusal as the object's
    d = load_robot("3pus")
    far = np.array([0.05, 0.6, 0.05])
    errors = []
    for ctl in (make_controller("pid", d), CompiledUpdate(make_controller("pid", d))):
        with pytest.raises(SingularityError) as exc:
            ctl.update(0.0, JointTarget(far, z, z), JointMeasurement(far, z))
        errors.append(str(exc.value))
    assert errors[0] == errors[1]
