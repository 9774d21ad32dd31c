"""The planner's compiled kernels (hardware/stepping_kernels.py) against its numpy route, the reference.

``plan(..., compiled=True)`` (the default) must give the reference's plan
exactly: the same ideal step times and directions bit for bit, the same
segments (heads, counts, intervals, adds, anchors) and so the same board
ticks — on both robots' fast circles (with the torque check), at rest-to-rest
circles (direction reversals and slow stretches: the bracketed Newton path),
on random smooth trajectories, and the same refusal (type and text) where the
reference refuses.  The step-level kernels are also compared directly,
including non-default compression parameters and a source of ticks.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from delta_core.jit import HAVE_NUMBA
from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.errors import RefusedError
from hardware.planner import TimeScaledWarning, plan
from hardware.stepping import compress_axis, ideal_steps

from hw_helpers import CLOCK_HZ, circle_trajectory, config_for, rest_to_rest_circle
from test_hw_step_times_and_counts import smooth_trajectories

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba is not installed (pip install numba)")

SEGMENT_FIELDS = ("heads", "counts", "intervals", "adds", "anchors", "dirs", "exec_ticks", "ideal_ticks")


def assert_same_segments(a, b):
    assert a.start_anchor == b.start_anchor
    for f in SEGMENT_FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype, f
        assert np.array_equal(x, y), f"{f} differs at {np.flatnonzero(x != y)[:5] if x.shape == y.shape else 'shape'}"


def assert_same_plan(fast, ref):
    assert (fast.time_scale, fast.start_positions, fast.end_positions) == (ref.time_scale, ref.start_positions,
                                                                          ref.end_positions)
    for a, b in zip(fast.ideal, ref.ideal):
        assert a.times.dtype == b.times.dtype and np.array_equal(a.times, b.times)   # bit for bit
        assert np.array_equal(a.dirs, b.dirs) and a.dirs.dtype == b.dirs.dtype
        assert (a.x_start, a.x_end, a.x_min, a.x_max, a.t_min, a.t_max) == (b.x_start, b.x_end, b.x_min, b.x_max,
                                                                            b.t_min, b.t_max)
    for a, b in zip(fast.axes, ref.axes):
        assert_same_segments(a, b)


def both(traj, cfg, **kw):
    """(fast, reference) plans, or the two refusals."""
    out = []
    for compiled in (True, False):
        try:
            out.append(plan(traj, cfg, clock_hz=CLOCK_HZ, compiled=compiled, **kw))
        except RefusedError as exc:
            out.append(exc)
    return out


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_fast_circles_plan_exactly_as_the_reference(name):
    robot, traj = circle_trajectory(name)
    fast, ref = both(traj, config_for(name), robot=robot)
    assert_same_plan(fast, ref)
    assert sum(fast.steps_commanded) > 60_000 and min(fast.n_segments) > 50


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_rest_to_rest_circles_take_the_same_newton_path(name):
    """Starting and ending at rest: slow stretches where the single Newton step does not settle."""
    robot, traj = rest_to_rest_circle(name, 2.0)
    fast, ref = both(traj, config_for(name), robot=robot)
    assert_same_plan(fast, ref)


def test_time_scaled_plans_are_the_references():
    """Above the pulse limit with time_scale=True: slowed down by the same factor, the same plan."""
    robot, traj = circle_trajectory("3pus")
    with pytest.warns(TimeScaledWarning):
        fast, ref = both(traj, config_for("3pus", max_step_rate_hz=150e3), robot=robot, time_scale=True)
    assert fast.time_scale > 1.4
    assert_same_plan(fast, ref)


@settings(max_examples=20, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(smooth_trajectories())
def test_random_smooth_trajectories_plan_exactly_as_the_reference(traj):
    cfg = BoardConfig().with_axes(max_step_rate_hz=250e3, max_accel_steps_s2=1e9)
    fast, ref = both(traj, cfg)
    if isinstance(ref, RefusedError):
        assert type(fast) is type(ref) and str(fast) == str(ref)
    else:
        assert_same_plan(fast, ref)


def test_refusals_are_the_references():
    """Too fast for the pulse limit: the same typed refusal, the same sample, time and axis."""
    robot, traj = circle_trajectory("3pus")
    fast, ref = both(traj, config_for("3pus", max_step_rate_hz=150e3), robot=robot)
    assert isinstance(ref, RefusedError) and type(fast) is type(ref)
    assert str(fast) == str(ref) and "joint" in str(ref) and "sample" in str(ref)
    fast, ref = both(traj.scaled(0.2), config_for("3pus"))      # five times faster
    assert isinstance(ref, RefusedError) and str(fast) == str(ref)


@pytest.mark.parametrize("kw", [{}, dict(merge_rounds=3), dict(parities=(1, 0)), dict(est_gain=1.0),
                                dict(frac_bits=10), dict(fit="ls")])
def test_compression_parameters(kw):
    """compress_axis on a ticks array: the compiled route (fit="mid") or its fallback equals the reference."""
    _, traj = circle_trajectory("3rus")
    cfg = config_for("3rus")
    ist = ideal_steps(traj.t, traj.coefficients()[:, 1], cfg.steps_per_unit[1], traj.q[:, 1])
    T = (ist.times - traj.t[0]) * CLOCK_HZ
    E = 25e-6 * CLOCK_HZ
    sp = P.min_step_spacing_ticks(CLOCK_HZ, cfg.axes[1].max_step_rate_hz)
    fast = compress_axis(1, T, ist.dirs, E, sp, **kw)
    ref = compress_axis(1, T, ist.dirs, E, sp, compiled=False, **kw)
    assert_same_segments(fast, ref)
    assert fast.n_segments > 10


def test_short_and_empty_axes():
    """Fewer than four steps (no third difference), one step, none: the same as the reference."""
    for ticks in (np.array([]), np.array([1234.7]), np.array([100.2, 5000.9, 7000.1])):
        dirs = np.ones(ticks.size, np.int8)
        fast = compress_axis(0, ticks, dirs, 250.0, 40)
        assert_same_segments(fast, compress_axis(0, ticks, dirs, 250.0, 40, compiled=False))


def test_more_segments_than_the_first_buffer_holds():
    """Direction changes every two steps: a segment a run, more than the kernel's first buffer."""
    K = 3000
    ticks = np.arange(K) * 1000.0 + 0.3
    dirs = np.where(np.arange(K) // 2 % 2 == 0, 1, -1).astype(np.int8)
    fast = compress_axis(2, ticks, dirs, 250.0, 40)
    assert fast.n_segments >= K // 2
    assert_same_segments(fast, compress_axis(2, ticks, dirs, 250.0, 40, compiled=False))


WITHOUT_NUMBA = r"""
import sys
sys.modules["numba"] = None                     # import numba now raises ImportError
sys.path.insert(0, sys.argv[1])
from delta_core.jit import HAVE_NUMBA
from hw_helpers import circle_trajectory, config_for
from hardware.planner import plan
from test_hw_planner_compiled import digest
assert not HAVE_NUMBA
robot, traj = circle_trajectory("3pus")
print(digest(plan(traj, config_for("3pus"), clock_hz=10_000_000, robot=robot)))
"""


def digest(pl) -> str:
    h = hashlib.sha256()
    for ist, a in zip(pl.ideal, pl.axes):
        for arr in (ist.times, ist.dirs) + tuple(getattr(a, f) for f in SEGMENT_FIELDS):
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def test_without_numba_the_numpy_route_plans_the_same():
    """A process where numba cannot be imported plans with numpy alone: the same plan, byte for byte."""
    here = Path(__file__).parent
    env = dict(os.environ, PYTHONPATH=f"{here.parents[1]}{os.pathsep}{here}")
    r = subprocess.run([sys.executable, "-c", WITHOUT_NUMBA, str(here.parents[1])], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    robot, traj = circle_trajectory("3pus")
    assert r.stdout.strip() == digest(plan(traj, config_for("3pus"), clock_hz=CLOCK_HZ, robot=robot))


def test_cube_root_kernel_equals_the_reference_and_libm():
    """The chunk estimate's cube root: the kernel's bit for bit the numpy route's, both ~1 ulp of libm's."""
    from hardware import stepping_kernels as K
    from hardware.stepping import cube_root
    x = np.r_[0.0, 1e-320, 1e-300, 3e-5, 1.0, 8.0, 27.0, 1e300, np.inf,
              np.exp(np.random.default_rng(3).uniform(-700, 700, 5000))]
    ref = cube_root(x)
    xx, got = x.copy(), np.empty_like(x)
    K.cube_roots(xx, got, x.size)
    assert np.array_equal(got, ref)
    clipped = np.clip(x, 1e-300, 1e300)
    assert np.max(np.abs(ref / np.cbrt(clipped) - 1)) < 4e-15
    assert ref[5] == 2.0 and ref[6] == 3.0


def test_monotone_split_kernel_equals_the_reference():
    """Which knot intervals are monotone (and dx/ds's coefficients): the kernel's equal the numpy route's,
    on the fast circles (two split pieces each on the 3PUS) and on flat and sign-changing pieces."""
    from hardware import stepping_kernels as K
    from hardware.stepping import _classify
    _, traj = circle_trajectory("3pus")
    rng = np.random.default_rng(4)
    cx = np.concatenate([traj.coefficients()[:, j] * 1e4 for j in range(3)] +
                        [np.zeros((2, 6)), np.full((1, 6), 1e-18), rng.normal(size=(400, 6))])
    d_ref, mono_ref = _classify(cx)
    d, mono = np.empty((cx.shape[0], 5)), np.empty(cx.shape[0], np.bool_)
    K.monotone(np.ascontiguousarray(cx), d, mono)
    assert np.array_equal(d, d_ref) and np.array_equal(mono, mono_ref)
    assert 0 < (~mono).sum() < cx.shape[0] and mono[3000:3003].all()
