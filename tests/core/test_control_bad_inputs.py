"""Controllers refuse bad input with typed errors naming what and where; they never output NaN.

* non-finite or badly shaped measured/desired arrays → InputError naming the
  argument (and the sample of a batch);
* non-finite or backwards time → InputError;
* a measured configuration at or near a singularity → SingularityError: the
  3RUS inverse singularity (rod perpendicular to the arm's motion) is located
  here independently from the geometry of theory §1, and a 3PUS joint vector
  for which no platform position exists;
* random joint vectors over (and beyond) the joint range: a finite torque or a typed
  error, never NaN.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from delta_core import load_robot
from delta_core.control import CONTROLLERS, JointMeasurement, JointTarget, make_controller
from delta_core.errors import DeltaError, InputError, SingularityError
from delta_core.kinematics import inverse_kinematics

Z = np.zeros(3)


def _home(d):
    return inverse_kinematics(d, np.array(d.home)).q


def rus_inverse_singular_angle(d):
    """θ with all three arms at the 3RUS inverse singularity, platform on the axis.

    Leg frame, symmetric pose: B = (R + L1 cos θ, 0, −L1 sin θ), D = (r, 0, z),
    ∂B/∂θ = L1 (−sin θ, 0, −cos θ); singular when (D − B)·∂B/∂θ = 0 with
    |D − B| = L2 and the platform below the elbows.
    """
    a0 = d.R - d.r

    def f(th):
        a = a0 + d.L1 * np.cos(th)
        return np.sin(th) * a + np.cos(th) * np.sqrt(d.L2 ** 2 - a * a)

    return brentq(f, -1.5, 0.0, xtol=1e-15)


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("field", ("measured.q", "measured.dq", "desired.q", "desired.dq", "desired.ddq"))
@pytest.mark.parametrize("bad", (np.nan, np.inf, -np.inf))
def test_non_finite_inputs_are_refused_by_name(controller, field, bad):
    d = load_robot("3rus")
    q = _home(d)
    arrays = {"measured.q": q.copy(), "measured.dq": Z.copy(), "desired.q": q.copy(),
              "desired.dq": Z.copy(), "desired.ddq": Z.copy()}
    arrays[field][1] = bad
    ctl = make_controller(controller, d)
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        ctl.update(0.0, JointTarget(arrays["desired.q"], arrays["desired.dq"], arrays["desired.ddq"]),
                   JointMeasurement(arrays["measured.q"], arrays["measured.dq"]))


def test_non_finite_sample_of_a_batch_is_named():
    d = load_robot("3rus")
    q = np.tile(_home(d), (4, 1))
    q[2, 0] = np.nan
    ctl = make_controller("smc", d)
    with pytest.raises(InputError) as exc:
        ctl.update(0.0, JointTarget(_home(d), Z, Z), JointMeasurement(q, np.zeros((4, 3))))
    assert exc.value.what == "measured.q" and exc.value.sample == 2


def test_badly_shaped_inputs_are_refused():
    d = load_robot("3rus")
    ctl = make_controller("pd", d)
    q = _home(d)
    with pytest.raises(InputError, match="shape"):
        ctl.update(0.0, JointTarget(q, Z, Z), JointMeasurement(q[:2], Z[:2]))
    with pytest.raises(InputError, match="measured.dq"):
        ctl.update(0.0, JointTarget(q, Z, Z), JointMeasurement(np.tile(q, (3, 1)), np.zeros((2, 3))))


def test_bad_time_is_refused_and_reset_restarts_the_clock():
    d = load_robot("3rus")
    ctl = make_controller("pid", d)
    q = _home(d)
    args = (JointTarget(q, Z, Z), JointMeasurement(q, Z))
    with pytest.raises(InputError, match="t"):
        ctl.update(float("nan"), *args)
    ctl.update(1.0, *args)
    with pytest.raises(InputError, match="backwards"):
        ctl.update(0.5, *args)
    ctl.reset()
    ctl.update(0.5, *args)


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("offset", (0.0, 1e-6, 1e-4))
def test_singular_measured_configuration_raises(controller, offset):
    d = load_robot("3rus")
    th = rus_inverse_singular_angle(d)
    assert d.joint_limits[0] < th < d.joint_limits[1]   # reachable: only the singularity stops it
    q = np.full(3, th + offset)
    ctl = make_controller(controller, d)
    with pytest.raises(SingularityError):
        ctl.update(0.0, JointTarget(q, Z, Z), JointMeasurement(q, Z))
    # 0.05 rad away it is an ordinary pose
    q_ok = np.full(3, th + 0.05)
    ctl.reset()
    assert np.all(np.isfinite(ctl.update(0.0, JointTarget(q_ok, Z, Z), JointMeasurement(q_ok, Z))))


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_configuration_without_a_platform_position_raises(controller):
    d = load_robot("3pus")
    q = np.array([0.05, 0.6, 0.05])       # slider offsets far beyond 2 l: the legs cannot meet
    ctl = make_controller(controller, d)
    with pytest.raises(SingularityError):
        ctl.update(0.0, JointTarget(q, Z, Z), JointMeasurement(q, Z))


def test_singular_sample_of_a_batch_is_named():
    d = load_robot("3rus")
    th = rus_inverse_singular_angle(d)
    q = np.tile(np.full(3, th + 0.05), (3, 1))
    q[1] = th
    ctl = make_controller("pd", d)
    with pytest.raises(SingularityError) as exc:
        ctl.update(0.0, JointTarget(q[0], Z, Z), JointMeasurement(q, np.zeros((3, 3))))
    assert exc.value.sample == 1


@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_never_a_nan_torque_over_the_joint_range(name, controller):
    d = load_robot(name)
    rng = np.random.default_rng(7)
    lo, hi = d.joint_limits
    # measurements may lie beyond the joint limits: widen the range by a third of it each side
    lo, hi = lo - (hi - lo) / 3.0, hi + (hi - lo) / 3.0
    ctl = make_controller(controller, d, 1)
    q_des = _home(d)
    finite = refused = 0
    for k in range(150):
        q = rng.uniform(lo, hi, 3)
        dq = rng.normal(scale=1.0 if name == "3rus" else 0.1, size=3)
        try:
            tau = ctl.update(k * 1e-3, JointTarget(q_des, Z, Z), JointMeasurement(q, dq))
        except DeltaError:
            refused += 1
            continue
        assert np.all(np.isfinite(tau)), (q, dq, tau)
        finite += 1
    assert finite > 0 and refused > 0     # both kinds of configuration were met
