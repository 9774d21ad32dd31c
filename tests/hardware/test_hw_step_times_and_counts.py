"""Joint targets -> steps: carried fractions, exact counts, step times in the window.

Every check re-derives its reference independently of the planner:
* the step ticks are re-simulated from the wire items with the board's
  integer arithmetic, chained from segment to segment;
* each ideal crossing is checked by the sign of x(t ± 1 ns) - level on the
  interpolant, and the number of crossings by dense sampling of round(x);
* the rounded target comes from the joint values alone.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.joint_trajectory import JointTrajectory
from hardware.planner import plan

from hw_helpers import CLOCK_HZ, circle_trajectory, config_for

EARLY_S = 25e-6


def replay(plan_, axis):
    """Step ticks and directions re-simulated from the wire items (board arithmetic)."""
    a = plan_.axes[axis]
    anchor = a.start_anchor
    ticks, dirs = [], []
    for h, count, interval, add in a.items():
        k, neg, _ = P.split_head(h)
        assert k == axis and P.segment_valid(count, interval, add)
        t = P.segment_ticks(anchor, count, interval, add)
        ticks.append(t)
        dirs.append(np.full(count, -1 if neg else 1))
        anchor = int(t[-1])
    if not ticks:
        return np.zeros(0, np.int64), np.zeros(0, int)
    return np.concatenate(ticks), np.concatenate(dirs)


def check_plan(pl, traj, config, min_spacing):
    coeffs = traj.coefficients()
    spu = config.steps_per_unit
    for j in range(3):
        ticks, dirs = replay(pl, j)
        ist = pl.ideal[j]
        x0 = float(traj.q[0, j] * spu[j])
        x1 = float(traj.q[-1, j] * spu[j])
        # exact count: the net pulses are the rounded target, nothing dropped
        assert int(dirs.sum()) == math.floor(x1 + 0.5) - math.floor(x0 + 0.5)
        assert ticks.size == ist.times.size == pl.steps_commanded[j]
        assert np.array_equal(dirs, ist.dirs)
        if not ticks.size:
            continue
        # crossings are where the interpolant passes the half-integer levels
        pos = math.floor(x0 + 0.5) + np.concatenate(([0], np.cumsum(dirs)[:-1]))
        level = pos + 0.5 * dirs
        eps = 1e-9
        before = traj.evaluate(ist.times - eps, coeffs)[0][:, j] * spu[j] - level
        after = traj.evaluate(ist.times + eps, coeffs)[0][:, j] * spu[j] - level
        assert np.all(dirs * before <= 1e-9) and np.all(dirs * after >= -1e-9)
        # never late, at most 25 µs early (board ticks vs ideal ticks)
        ideal = (ist.times - traj.t[0]) * CLOCK_HZ
        err = ticks - ideal
        assert err.max() <= 0.0
        assert err.min() >= -EARLY_S * CLOCK_HZ
        # pulse spacing above the board's limit (the first step follows the start tick)
        assert np.diff(ticks).min(initial=10 ** 9) >= min_spacing
        # dense sampling sees the same number of level changes
        tt = np.linspace(traj.t[0], traj.t[-1], 200_001)
        n = np.floor(traj.evaluate(tt, coeffs)[0][:, j] * spu[j] + 0.5)
        assert int(np.abs(np.diff(n)).sum()) <= ticks.size
        assert int(np.diff(n).sum()) == int(dirs.sum())


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_reference_circle_plan_is_exact_and_in_window(name):
    robot, traj = circle_trajectory(name)
    cfg = config_for(name)
    pl = plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot)
    min_sp = P.min_step_spacing_ticks(CLOCK_HZ, cfg.axes[0].max_step_rate_hz)
    check_plan(pl, traj, cfg, min_sp)
    assert pl.max_late_us <= 0.0 < pl.max_early_us <= 25.0
    # a whole period returns to the start: zero net steps, but many pulses
    assert pl.net_steps == (0, 0, 0) and min(pl.steps_commanded) > 20_000


def smooth_trajectories():
    """Random sums of sines per axis, sampled with or without rates."""
    @st.composite
    def build(draw):
        T = draw(st.floats(0.05, 1.5))
        n = draw(st.integers(2, 400))
        t = np.linspace(0.0, T, n)
        q0 = np.array([draw(st.floats(-0.5, 0.5)) for _ in range(3)])
        amp = np.array([[draw(st.floats(-0.05, 0.05)) for _ in range(3)] for _ in range(2)])
        w = np.array([draw(st.floats(0.5, 12.0)) for _ in range(2)])
        ph = np.array([draw(st.floats(0, 6.3)) for _ in range(2)])
        arg = w[:, None] * t[None, :] + ph[:, None]                # (2, n)
        q = q0 + np.einsum("kj,kn->nj", amp, np.sin(arg))
        dq = np.einsum("kj,kn->nj", amp * w[:, None], np.cos(arg))
        ddq = -np.einsum("kj,kn->nj", amp * (w ** 2)[:, None], np.sin(arg))
        kind = draw(st.sampled_from(["q", "q+dq", "q+dq+ddq"]))
        if n < 4 and kind == "q":
            kind = "q+dq"
        return JointTrajectory(t, q, dq if kind != "q" else None, ddq if kind == "q+dq+ddq" else None)
    return build()


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(smooth_trajectories())
def test_random_smooth_trajectories_plan_exactly(traj):
    cfg = BoardConfig().with_axes(max_step_rate_hz=250e3, max_accel_steps_s2=1e9)
    try:
        pl = plan(traj, cfg, clock_hz=CLOCK_HZ)
    except Exception as exc:        # only a typed refusal is acceptable
        from hardware.errors import RefusedError
        assert isinstance(exc, RefusedError), exc
        return
    check_plan(pl, traj, cfg, P.min_step_spacing_ticks(CLOCK_HZ, 250e3))


def test_fractions_carry_across_consecutive_trajectories():
    """Two halves planned one after the other land on the same step as the whole."""
    _, traj = circle_trajectory("3rus")
    cfg = config_for("3rus")
    whole = plan(traj, cfg, clock_hz=CLOCK_HZ)
    k = 437
    a = JointTrajectory(traj.t[:k + 1], traj.q[:k + 1], traj.dq[:k + 1], traj.ddq[:k + 1])
    b = JointTrajectory(traj.t[k:], traj.q[k:], traj.dq[k:], traj.ddq[k:])
    pa = plan(a, cfg, clock_hz=CLOCK_HZ)
    pb = plan(b, cfg, clock_hz=CLOCK_HZ, start_positions=pa.end_positions)
    assert pb.end_positions == whole.end_positions
    for j in range(3):
        assert pa.net_steps[j] + pb.net_steps[j] == whole.net_steps[j]
        assert pa.steps_commanded[j] + pb.steps_commanded[j] == whole.steps_commanded[j]
        # the ideal crossings of the halves are the crossings of the whole
        both = np.concatenate((pa.ideal[j].times, pb.ideal[j].times))
        assert np.allclose(both, whole.ideal[j].times, rtol=0, atol=1e-12)


def test_half_step_targets_round_consistently():
    """Targets on and next to a half-integer step land where round-half-up says."""
    cfg = BoardConfig()
    spu = cfg.steps_per_unit[0]
    for target_steps in (10.5, 10.4999999, -3.5, -3.5000001, 0.0, 7.0):
        q1 = np.full(3, target_steps / spu)
        traj = JointTrajectory.min_jerk(np.zeros(3), q1, 0.5)
        pl = plan(traj, cfg, clock_hz=CLOCK_HZ, start_positions=(0, 0, 0))
        want = math.floor(q1[0] * spu + 0.5)
        assert pl.end_positions == (want,) * 3
        assert pl.net_steps == (want,) * 3
