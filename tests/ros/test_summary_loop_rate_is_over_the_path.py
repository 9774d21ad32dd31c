"""The summary's loop rate counts the states of the path's span, the window of the missed cycles.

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
