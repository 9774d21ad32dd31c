"""The run summary: the loop rate over the path's span (the window of the missed cycles), and the
joint-range excursions warned in its text.

A wall-clock run holds the robot while the trajectory is prepared; preparing it stalls a
one-process loop, whose catch-up steps publish one state each.  Over the whole run the rate
read ~956 states/s at 1 kHz with 0.01 % missed cycles in the path's window.
"""
from types import SimpleNamespace

import numpy as np
import pytest

from delta_ros.runner.summary import _loop_rate


def _observed(period_s=1e-3, hold_s=0.5, stall_s=0.2, path_s=2.0):
    """States at 1 kHz: a hold with one stall (the ticks in it caught up by one state), then the path."""
    t_ns = np.arange(int((hold_s + path_s) / period_s) + 1, dtype=np.int64) * int(period_s * 1e9)
    wall = t_ns * 1e-9
    in_stall = (wall > 0.1) & (wall < 0.1 + stall_s)
    keep = ~in_stall
    origin = int(hold_s * 1e9)
    return SimpleNamespace(pose_t=t_ns[keep].tolist(), pose_wall=(wall[keep] + 100.0).tolist(),
                           origin_ns=origin, end_ns=origin + int(path_s * 1e9))


def test_the_rate_is_that_of_the_path_not_of_the_hold_before_it():
    m = _observed()
    assert _loop_rate(m) == pytest.approx(1000.0, rel=1e-9)
    whole = (len(m.pose_t) - 1) / (m.pose_wall[-1] - m.pose_wall[0])
    assert whole < 930.0                        # what the whole-run figure said


def test_a_stall_inside_the_path_lowers_it():
    m = _observed()
    m.origin_ns = 0                             # the stall is now inside the window
    assert _loop_rate(m) == pytest.approx((len(m.pose_t) - 1) / 2.5, rel=1e-9)


def test_no_rate_without_two_states():
    assert _loop_rate(SimpleNamespace(pose_t=[5], pose_wall=[1.0], origin_ns=None, end_ns=None)) is None
    assert _loop_rate(SimpleNamespace(pose_t=[], pose_wall=[], origin_ns=0, end_ns=10)) is None


def test_joint_range_excursions_are_warned_in_the_text_summary():
    from delta_ros.runner.summary import format_summary
    s = dict(mode="sim", robot="3pus", controller="pd", design_model=1, gains="text", perturbed=False,
             clock="sim", rate_hz=1000.0, duration_s=0.3, processes=False, t_from_s=0.1,
             max_platform_error=1e-3, rms_platform_error=1e-4, max_joint_error=1e-3, rms_joint_error=1e-4,
             cycles=300, wall_time_s=0.5, loop_rate_hz=600.0, missed_cycles=0, steps_commanded=None,
             joint_limit_excursions=[dict(case=0, leg=2, side="high", limit=0.6, t_first=0.253,
                                          t_last=0.3, extreme=0.7299, ticks=48)])
    text = format_summary(s)
    assert ("warning: leg 2 outside its range from t = 0.253 s to 0.3 s (48 ticks): q = 0.7299 m > 0.6 m"
            in text) and "no end stops" in text


def test_a_child_simulators_excursions_come_from_its_diagnostics():
    import json

    from delta_core import load_robot
    from delta_core.sim.limits import ExcursionTracker
    from delta_ros import diagnostics as dg
    from delta_ros.runner.summary import _excursions
    tr = ExcursionTracker(load_robot("3rus"))
    tr.update(0.5, [0.0, 3.0, 0.0])
    tr.update(0.501, [0.0, 3.1, -3.0])
    sent = [e.as_dict() for e in tr.excursions()]
    st = dg.status("/simulator", dg.OK, "done", joint_limit_excursions=json.dumps(sent))
    assert _excursions(None, st) == sent and [(d["leg"], d["side"], d["ticks"]) for d in sent] == \
        [(2, "high", 2), (3, "low", 1)]
    assert _excursions(None, None) == [] and _excursions(None, dg.status("/simulator", dg.OK, "running")) == []
