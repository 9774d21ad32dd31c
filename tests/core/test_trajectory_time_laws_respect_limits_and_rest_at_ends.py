"""Quintic scaling and limited point-to-point moves: end conditions, exact limits, optimal-ish durations."""
import math

import numpy as np
import pytest

from delta_core.errors import InputError
from delta_core.trajectory import LimitedMove, PointToPoint, QuinticScaling, smoothstep5


def test_smoothstep_boundary_values_and_peaks():
    s, ds, dds = smoothstep5(np.array([0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(s, [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(ds[[0, 2]], 0.0)
    np.testing.assert_array_equal(dds, [0.0, 0.0, 0.0])
    assert ds[1] == 15 / 8
    tau = np.linspace(0, 1, 200001)
    _, ds, dds = smoothstep5(tau)
    assert abs(ds.max() - 15 / 8) < 1e-12
    assert abs(np.abs(dds).max() - 10 / math.sqrt(3)) < 1e-8
    s, ds, dds = smoothstep5(np.array([-1.0, 2.0]))  # held outside
    np.testing.assert_array_equal(s, [0.0, 1.0])
    np.testing.assert_array_equal(ds, 0.0)
    np.testing.assert_array_equal(dds, 0.0)


def test_quintic_scaling_rates_scale_with_duration():
    q = QuinticScaling(2.0)
    s, ds, dds = q.evaluate(np.array([0.0, 1.0, 2.0]))
    np.testing.assert_array_equal(s, [0.0, 0.5, 1.0])
    assert ds[1] == 15 / 8 / 2.0
    assert ds[0] == ds[2] == 0 and dds[0] == dds[2] == 0


CASES = [  # distance, v_max, a_max
    (0.01, 1.0, 10.0),    # short: acceleration-limited
    (0.305, 1.0, 10.0),   # the pick-and-place stroke: speed-limited
    (0.025, 0.2, 50.0),   # speed-limited quintic region
    (1.0, 0.5, 0.5),
    (2.0, 3.0, 1.0),      # triangular trapezoid
]


@pytest.mark.parametrize("profile", ["quintic", "trapezoid", "auto"])
@pytest.mark.parametrize("D, v, a", CASES)
def test_move_rests_at_both_ends_and_keeps_its_limits(D, v, a, profile):
    m = LimitedMove(D, v, a, profile)
    T = m.duration
    s, sd, sdd = m.evaluate(np.array([0.0, T]))
    np.testing.assert_allclose(s, [0.0, D], rtol=0, atol=1e-15 * max(1, D))
    np.testing.assert_array_equal(sd, 0.0)
    np.testing.assert_array_equal(sdd, 0.0)
    t = np.linspace(0.0, T, 100001)
    s, sd, sdd = m.evaluate(t)
    assert sd.max() <= v * (1 + 1e-12)
    assert np.abs(sdd).max() <= a * (1 + 1e-12)
    assert np.all(np.diff(s) >= 0) and np.all(sd >= 0)  # never backs up
    # the limit that binds is reached (the duration is the shortest for this shape)
    assert max(sd.max() / v, np.abs(sdd).max() / a) > 1 - 1e-6
    # continuity across the piecewise law's breakpoints (velocity and acceleration)
    assert np.abs(np.diff(sd)).max() < 1.01 * a * (t[1] - t[0])
    # acceleration continuous: steps bounded by the peak jerk (quintic 60 D/T³, ramps (10/√3) V/T_a²)
    jerk = 60 * D / T ** 3 if m.kind == "quintic" else 10 / math.sqrt(3) * m.peak_v / m.ramp_s ** 2
    assert np.abs(np.diff(sdd)).max() <= 1.001 * jerk * (t[1] - t[0])


@pytest.mark.parametrize("D, v, a", CASES)
def test_durations_follow_the_documented_formulas_and_auto_picks_the_faster(D, v, a):
    q = LimitedMove(D, v, a, "quintic")
    tr = LimitedMove(D, v, a, "trapezoid")
    assert q.duration == pytest.approx(max(15 * D / (8 * v), math.sqrt(10 * D / (math.sqrt(3) * a))), rel=1e-15)
    V = min(v, math.sqrt(8 * D * a / 15))
    assert tr.duration == pytest.approx(D / V + 15 * V / (8 * a), rel=1e-14)
    auto = LimitedMove(D, v, a)
    assert auto.duration == min(q.duration, tr.duration)
    # no smooth profile beats bang-bang / bang-coast-bang
    tb = 2 * math.sqrt(D / a) if D < v * v / a else D / v + v / a
    assert auto.duration >= tb


def test_auto_crossover_at_15_over_7():
    v, a = 1.0, 1.0
    below = LimitedMove(15 / 7 * 0.99, v, a)
    above = LimitedMove(15 / 7 * 1.01, v, a)
    assert below.kind == "quintic" and above.kind == "trapezoid"


def test_point_to_point_moves_along_the_segment_with_vector_limits():
    p0, p1 = np.array([0.05, -0.02, -0.72]), np.array([-0.1, 0.12, -0.65])
    m = PointToPoint(p0, p1, 0.8, 6.0)
    t = np.linspace(-0.1, m.duration + 0.1, 20001)
    P, dP, ddP = m.evaluate(t)
    assert np.linalg.norm(dP, axis=1).max() <= 0.8 * (1 + 1e-12)
    assert np.linalg.norm(ddP, axis=1).max() <= 6.0 * (1 + 1e-12)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    assert np.abs(np.cross(P - p0, u)).max() < 1e-16
    np.testing.assert_allclose(P[0], p0, atol=0)
    np.testing.assert_allclose(P[-1], p1, atol=1e-16)
    assert m.evaluate(m.duration)[1].tolist() == [0, 0, 0]


def test_zero_length_move_has_zero_duration_and_stays_put():
    m = PointToPoint((0.0, 0.0, -0.7), (0.0, 0.0, -0.7), 1.0, 1.0)
    assert m.duration == 0.0
    P, dP, ddP = m.evaluate(np.array([-1.0, 0.0, 1.0]))
    np.testing.assert_array_equal(P, [[0, 0, -0.7]] * 3)
    assert not dP.any() and not ddP.any()


@pytest.mark.parametrize("args, match", [
    ((-0.1, 1.0, 1.0), "distance_m"),
    ((0.1, 0.0, 1.0), "v_max"),
    ((0.1, 1.0, math.nan), "a_max"),
    ((0.1, True, 1.0), "v_max"),
])
def test_bad_limits_are_refused(args, match):
    with pytest.raises(InputError, match=match):
        LimitedMove(*args)
    with pytest.raises(InputError, match="duration"):
        QuinticScaling(0.0)
