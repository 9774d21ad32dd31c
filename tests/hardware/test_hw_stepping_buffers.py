"""The planner's reused memory (hardware/stepping_buffers.py): a plan that is alive keeps its arrays.

Later plans on the same and on other threads must not write into the step times of a plan
someone still holds; once it is dropped its memory serves the next plan.
"""
from __future__ import annotations

import threading

import numpy as np

from hardware.planner import plan
from hardware.stepping_buffers import BufferPool

from hw_helpers import CLOCK_HZ, circle_trajectory, config_for, rest_to_rest_circle


def test_a_kept_plan_is_not_overwritten_by_later_plans():
    _, fast = circle_trajectory("3rus")
    _, slow = rest_to_rest_circle("3rus", 2.0)
    cfg = config_for("3rus")
    kept = plan(fast, cfg, clock_hz=CLOCK_HZ)
    copies = [(a.times.copy(), a.dirs.copy()) for a in kept.ideal]
    others = []
    threads = [threading.Thread(target=lambda: others.append(plan(slow, cfg, clock_hz=CLOCK_HZ))) for _ in range(2)]
    for th in threads:
        th.start()
    for _ in range(3):
        plan(slow, cfg, clock_hz=CLOCK_HZ)           # dropped at once: its memory is free again
    for th in threads:
        th.join()
    for a, (t, d) in zip(kept.ideal, copies):
        assert np.array_equal(a.times, t) and np.array_equal(a.dirs, d)
    again = plan(fast, cfg, clock_hz=CLOCK_HZ)
    for a, b in zip(kept.ideal, again.ideal):
        assert np.array_equal(a.times, b.times) and not np.shares_memory(a.times, b.times)


def test_the_pool_hands_out_only_unreferenced_pairs():
    pool = BufferPool(keep=2)
    assert pool.take() is None
    t, d = np.empty(10), np.empty(10, np.int8)
    pool.adopt(t, d)
    assert pool.take() is None                         # t and d are still referenced here
    del t, d
    tv, dv = pool.take()
    assert tv.size == 10 and pool.take() is None       # the views hold the pair
    del tv, dv
    assert pool.take() is not None
