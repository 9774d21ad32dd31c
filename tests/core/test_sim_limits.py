"""Joint-range excursions of a simulated run (delta_core.sim.limits), checked against free fall."""
from __future__ import annotations

import math

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.compare import reference_path
from delta_core.control import make_controller
from delta_core.control.base import Controller
from delta_core.errors import InputError
from delta_core.sim import simulate
from delta_core.sim.limits import joint_limit_excursions


class Limp(Controller):
    """Drives nothing: the robot falls under gravity."""

    name = "limp"

    def update(self, t, desired, measured):
        return np.zeros(3)


def test_a_limp_3pus_falls_off_its_rails_when_free_fall_says():
    # vertical sliders, no torque, at rest: the whole mechanism translates down at g
    # (the constraints need no force for a rigid translation), so leg i leaves
    # its range at t* = sqrt(2 (high - d_i(0)) / g)
    desc = load_robot("3pus")
    res = simulate(desc, Limp(desc), reference_path(desc, None), 0.3, 1000.0)
    ex = joint_limit_excursions(desc, res.t, res.q)
    hi = desc.joint_limits[1]
    assert [(e.leg, e.side, e.limit) for e in ex] == [(1, "high", hi), (2, "high", hi), (3, "high", hi)]
    for e in ex:
        d0 = res.q[0, e.leg - 1]
        t_star = math.sqrt(2 * (hi - d0) / desc.g)
        assert t_star <= e.t_first < t_star + 1e-3 + 1e-12     # the first recorded tick after the crossing
        assert e.t_last == pytest.approx(0.3)
        assert e.extreme == pytest.approx(d0 + desc.g * 0.3 ** 2 / 2, abs=1e-9)
        assert e.ticks == int(round((0.3 - e.t_first) * 1000)) + 1
        assert "leg %d outside its range" % e.leg in e.describe("m")


def test_a_tracking_run_stays_inside_and_lock_step_cases_are_named():
    desc = load_robot("3rus")
    res = simulate(desc, make_controller("pd", desc, 1, "text"), reference_path(desc, None), 0.2, 1000.0)
    assert joint_limit_excursions(desc, res.t, res.q) == ()
    q = np.repeat(res.q[:, None, :], 2, axis=1)
    lo, hi = desc.joint_limits
    q[50:60, 1, 2] = lo - 0.1                    # robot 1, leg 3, ten ticks below
    (e,) = joint_limit_excursions(desc, res.t, q)
    assert (e.case, e.leg, e.side, e.ticks) == (1, 3, "low", 10)
    assert e.t_first == pytest.approx(res.t[50]) and e.extreme == pytest.approx(lo - 0.1)


def test_badly_shaped_joints_are_refused_by_name():
    desc = load_robot("3rus")
    with pytest.raises(InputError, match="q"):
        joint_limit_excursions(desc, np.zeros(4), np.zeros((5, 3)))


def test_the_tick_by_tick_tracker_reports_what_the_whole_run_gives():
    from delta_core.sim.limits import ExcursionTracker
    desc = load_robot("3pus")
    res = simulate(desc, Limp(desc), reference_path(desc, None), 0.3, 1000.0)
    q = res.q.copy()
    lo = desc.joint_limits[0]
    q[100:120, 1] = lo - 0.01 * np.arange(20)       # leg 2 below its rail for 20 ticks as well
    tr = ExcursionTracker(desc)
    firsts = [(k, new) for k in range(res.t.size) if (new := tr.update(res.t[k], q[k]))]
    assert tr.excursions() == joint_limit_excursions(desc, res.t, q)
    assert {leg_side for _, new in firsts for leg_side in new} == {(1, "high"), (2, "high"), (3, "high"),
                                                                   (2, "low")}
    assert all(len(new) >= 1 for _, new in firsts) and firsts[0][0] > 0
