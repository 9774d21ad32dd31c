"""Quintic/cubic/linear interpolation between trajectory points (no ROS)."""
import numpy as np
import pytest

from delta_ros.interpolation import PiecewiseSpline

NS = 1_000_000_000


def _poly(c, t):
    x = sum(ck * t ** k for k, ck in enumerate(c))
    dx = sum(k * ck * t ** (k - 1) for k, ck in enumerate(c) if k)
    ddx = sum(k * (k - 1) * ck * t ** (k - 2) for k, ck in enumerate(c) if k > 1)
    return x, dx, ddx


def test_quintic_reproduces_a_quintic_polynomial_between_two_knots():
    rng = np.random.default_rng(1)
    c = rng.normal(size=(6, 3))
    T = 0.37
    knots = [_poly(c, 0.0), _poly(c, T)]
    sp = PiecewiseSpline([0, int(T * NS)], [k[0] for k in knots], [k[1] for k in knots],
                         [k[2] for k in knots])
    for t in np.linspace(0, T, 23)[:-1]:
        x, dx, ddx = sp.evaluate(int(round(t * NS)))
        ex = _poly(c, round(t * NS) / NS)
        np.testing.assert_allclose(x, ex[0], atol=1e-12)
        np.testing.assert_allclose(dx, ex[1], atol=1e-10)
        np.testing.assert_allclose(ddx, ex[2], atol=1e-8)


def test_values_at_knots_are_the_knots_exactly_and_the_spline_is_c2():
    t = np.arange(0, 11) * 1_000_000
    rng = np.random.default_rng(2)
    q, dq, ddq = rng.normal(size=(3, 11, 3))
    sp = PiecewiseSpline(t, q, dq, ddq)
    for i in range(10):
        x, dx, ddx = sp.evaluate(int(t[i]))
        assert np.array_equal(x, q[i]) and np.array_equal(dx, dq[i]) and np.array_equal(ddx, ddq[i])
        left = sp.evaluate(int(t[i + 1]) - 1)        # 1 ns before the next knot
        np.testing.assert_allclose(left[0], q[i + 1], atol=1e-5)
        np.testing.assert_allclose(left[1], dq[i + 1], atol=1e-2)


def test_after_the_last_point_the_last_position_is_held_at_rest():
    sp = PiecewiseSpline([0, NS], [[0.0, 0, 0], [1.0, 2, 3]], [[0.0] * 3, [1.0] * 3], [[0.0] * 3] * 2)
    x, dx, ddx = sp.evaluate(5 * NS)
    assert x.tolist() == [1.0, 2.0, 3.0] and not dx.any() and not ddx.any()
    x, dx, ddx = sp.evaluate(NS)                     # the last point itself keeps its rates
    assert x.tolist() == [1.0, 2.0, 3.0] and dx.tolist() == [1.0] * 3


def test_a_late_first_point_is_reached_from_the_start_state():
    sp = PiecewiseSpline([NS], [[1.0, 1.0, 1.0]], [[0.0] * 3], [[0.0] * 3],
                         start=([0.0] * 3, [0.0] * 3, [0.0] * 3))
    assert sp.evaluate(0)[0].tolist() == [0.0] * 3
    np.testing.assert_allclose(sp.evaluate(NS // 2)[0], 0.5)     # symmetric quintic
    assert sp.evaluate(NS)[0].tolist() == [1.0] * 3


@pytest.mark.parametrize("rates, order", [((None, None), 1), (("v", None), 3), (("v", "a"), 5)])
def test_order_follows_the_fields_present(rates, order):
    t = [0, NS, 2 * NS]
    q = [[0.0] * 3, [1.0] * 3, [4.0] * 3]
    v = [[0.0] * 3, [2.0] * 3, [4.0] * 3]
    sp = PiecewiseSpline(t, q, v if rates[0] else None, v if rates[1] else None)
    assert sp.order == order
    if order == 1:
        np.testing.assert_allclose(sp.evaluate(3 * NS // 2)[0], 2.5)
    if order == 3:       # q = t² is reproduced exactly by the cubic
        np.testing.assert_allclose(sp.evaluate(3 * NS // 2)[0], 2.25)
        np.testing.assert_allclose(sp.evaluate(3 * NS // 2)[1], 3.0)


def test_bad_knots_are_refused():
    with pytest.raises(ValueError, match="increase strictly"):
        PiecewiseSpline([0, 0], [[0.0] * 3, [1.0] * 3])
    with pytest.raises(ValueError, match="N >= 1"):
        PiecewiseSpline([], np.zeros((0, 3)))
