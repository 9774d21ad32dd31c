"""Every analytic path: P, Ṗ, P̈ consistent (central differences), geometry as documented, bad input refused."""
import functools
import math

import numpy as np
import pytest

from delta_core.errors import InputError
from delta_core.trajectory import (Circle, Dwell, Ellipse, Harmonic, Helix, Line, PickAndPlace, PointToPoint,
                                   Sequence, reference, plane_basis)

H = 1e-5  # central-difference step [s]: truncation ~h²·|P'''| ≈ 1e-10·|P'''|


@functools.lru_cache(maxsize=1)
def _paths():
    return {
        "circle": Circle((0.01, -0.02, -0.7), 0.3, 1.0, phase=0.3),
        "circle tilted": Circle((0.0, 0.0, -0.6), 0.1, 0.7, normal=(0.3, -0.2, 1.0)),
        "circle normal x": Circle((0.0, 0.0, -0.6), 0.1, 0.7, normal=(1.0, 0.0, 0.0)),
        "ellipse": Ellipse((0.0, 0.0, -0.7), 0.2, 0.1, 2.0, phase=-1.0, normal=(0.0, 1.0, 1.0)),
        "helix": Helix((0.0, 0.0, -0.7), 0.1, 1.5, pitch_m=-0.02, phase=0.5),
        "harmonic": Harmonic((0.0, 0.1, -0.3), ((0, 2.0, 0.1, -0.2), (2, 0.5, 0.0, 0.3), (0, 7.0, 0.01, 0.0))),
        "line": Line((0.0, 0.0, -0.7), (0.1, -0.05, -0.65), 0.8),
        "p2p quintic": PointToPoint((0.0, 0.0, -0.7), (0.01, 0.0, -0.7), 1.0, 10.0),
        "p2p trapezoid": PointToPoint((0.0, 0.0, -0.7), (0.2, 0.1, -0.6), 0.5, 5.0),
        "p2p triangular trapezoid": PointToPoint((0, 0, -0.7), (0.05, 0, -0.7), 2.0, 3.0, profile="trapezoid"),
        "pick and place": PickAndPlace((-0.15, 0.0, -0.7), cycles=2, dwell_s=0.05),
        "ref 3rus": reference("3rus"),
        "ref 3pus": reference("3pus", period=3.0),
        "ref li-xu": reference("3rus-li-xu", period=2.0),
        "ref staicu": reference("3rus-staicu"),
        "sequence": Sequence((Line((0, 0, -0.7), (0.1, 0, -0.7), 0.5), Dwell((0.1, 0, -0.7), 0.2),
                              Line((0.1, 0, -0.7), (0.1, 0.1, -0.68), 0.4))),
    }


def _times(path):
    T = path.duration if path.duration is not None else 2.0 * (getattr(path, "period", None) or 2.0)
    # interior points plus a few off the grid; avoid landing within H of a profile breakpoint by
    # using irrational-ish offsets (breakpoints of piecewise laws are where jerk may jump)
    return np.linspace(-0.05 * T, 1.05 * T, 157) + 1e-3 * math.sqrt(2.0)


@pytest.mark.parametrize("name", list(_paths()))
def test_derivatives_match_central_differences(name):
    path = _paths()[name]
    t = _times(path)
    P, dP, ddP = path.evaluate(t)
    Pp, dPp, _ = path.evaluate(t + H)
    Pm, dPm, _ = path.evaluate(t - H)
    v_fd = (Pp - Pm) / (2 * H)
    a_fd = (dPp - dPm) / (2 * H)
    v_scale = max(1.0, np.abs(dP).max())
    a_scale = max(1.0, np.abs(ddP).max())
    # piecewise laws: a window of ±H around a jerk step costs O(H·jerk) in a_fd only there
    assert np.abs(v_fd - dP).max() <= 1e-7 * v_scale
    err_a = np.abs(a_fd - ddP).max(axis=1)
    assert np.quantile(err_a, 0.97) <= 1e-6 * a_scale
    assert err_a.max() <= 1e-3 * a_scale


@pytest.mark.parametrize("name", list(_paths()))
def test_scalar_and_batch_evaluation_agree(name):
    path = _paths()[name]
    t = _times(path)[::31]
    P, dP, ddP = path.evaluate(t)
    assert P.shape == dP.shape == ddP.shape == (t.size, 3)
    for k, tk in enumerate(t):
        p, v, a = path.evaluate(float(tk))
        assert p.shape == v.shape == a.shape == (3,)
        np.testing.assert_array_equal(p, P[k])
        np.testing.assert_array_equal(v, dP[k])
        np.testing.assert_array_equal(a, ddP[k])


def test_circle_formula_default_plane_and_clockwise_with_negative_normal():
    t = np.array([0.0, 0.1, 0.37, 0.9])
    w = 2 * math.pi / 0.9
    P, dP, ddP = Circle((0.1, 0.2, -0.5), 0.05, 0.9).evaluate(t)
    np.testing.assert_allclose(P, np.c_[0.1 + 0.05 * np.cos(w * t), 0.2 + 0.05 * np.sin(w * t), -0.5 + 0 * t],
                               rtol=0, atol=1e-16)
    np.testing.assert_allclose(np.linalg.norm(ddP, axis=1), 0.05 * w * w, rtol=1e-14)
    # normal -z: e1 = x, e2 = -y (clockwise seen from above)
    e1, e2, n = plane_basis((0.0, 0.0, -2.0))
    np.testing.assert_array_equal(e1, [1, 0, 0])
    np.testing.assert_array_equal(e2, [0, -1, 0])
    np.testing.assert_array_equal(n, [0, 0, -1])
    P = Circle((0, 0, 0), 1.0, 1.0, normal=(0, 0, -1)).evaluate(0.25)[0]
    np.testing.assert_allclose(P, [0, -1, 0], atol=1e-15)


def test_tilted_circle_lies_in_its_plane_at_constant_radius():
    n = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    c = np.array([0.0, 0.0, -0.6])
    P, dP, _ = Circle(c, 0.1, 0.7, normal=n).evaluate(np.linspace(0, 0.7, 50))
    np.testing.assert_allclose((P - c) @ n, 0.0, atol=1e-16)
    np.testing.assert_allclose(np.linalg.norm(P - c, axis=1), 0.1, rtol=1e-14)
    # counter-clockwise about n: (P - c) × Ṗ is along +n
    assert np.all(np.cross(P - c, dP) @ n > 0)


def test_ellipse_semi_axes_and_helix_rise_per_turn():
    P = Ellipse((0, 0, -0.7), 0.2, 0.1, 2.0).evaluate(np.array([0.0, 0.5]))[0]
    np.testing.assert_allclose(P, [[0.2, 0, -0.7], [0, 0.1, -0.7]], atol=1e-16)
    h = Helix((0, 0, -0.7), 0.1, 1.5, pitch_m=0.02)
    P0, P1 = h.evaluate(0.0)[0], h.evaluate(1.5)[0]
    np.testing.assert_allclose(P1 - P0, [0, 0, 0.02], atol=1e-15)
    assert h.duration is None and h.period == 1.5


def test_line_is_a_quintic_with_rest_at_both_ends_and_holds_outside():
    p0, p1 = np.array([0.0, 0.0, -0.7]), np.array([0.1, -0.05, -0.65])
    line = Line(p0, p1, 0.8)
    for t, p in ((0.0, p0), (0.8, p1), (-1.0, p0), (5.0, p1)):
        P, dP, ddP = line.evaluate(t)
        np.testing.assert_allclose(P, p, atol=1e-16)
        np.testing.assert_array_equal(dP, 0.0)
        np.testing.assert_array_equal(ddP, 0.0)
    P = line.evaluate(0.4)[0]  # midpoint at half time (symmetric law)
    np.testing.assert_allclose(P, 0.5 * (p0 + p1), atol=1e-16)
    # straight: every point on the segment
    P = line.evaluate(np.linspace(0, 0.8, 33))[0]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    off = (P - p0) - np.outer((P - p0) @ u, u)
    assert np.abs(off).max() < 1e-16


def test_sequence_joins_segments_and_refuses_jumps():
    a = Line((0, 0, -0.7), (0.1, 0, -0.7), 0.5)
    b = Line((0.1, 0, -0.7), (0.1, 0.1, -0.7), 0.5)
    seq = Sequence((a, b))
    assert seq.duration == 1.0
    np.testing.assert_allclose(seq.evaluate(0.75)[0], b.evaluate(0.25)[0], atol=0)
    with pytest.raises(InputError, match=r"segments\[1\].*starts at"):
        Sequence((a, Line((0.2, 0, -0.7), (0.1, 0.1, -0.7), 0.5)))
    with pytest.raises(InputError, match=r"segments\[1\].*velocity"):
        Sequence((a, Circle((0.0, 0.0, -0.7), 0.1, 1.0)))  # circle starts at (0.1, 0, z) moving
    with pytest.raises(InputError, match=r"segments\[0\].*no finite duration"):
        Sequence((Circle((0, 0, -0.7), 0.1, 1.0), a))
    with pytest.raises(InputError, match="at least one"):
        Sequence(())


@pytest.mark.parametrize("make, match", [
    (lambda: Circle((0, 0), 0.1, 1.0), "center"),
    (lambda: Circle((0, 0, math.nan), 0.1, 1.0), "center"),
    (lambda: Circle((0, 0, 0), 0.0, 1.0), "radius"),
    (lambda: Circle((0, 0, 0), 0.1, -1.0), "period"),
    (lambda: Circle((0, 0, 0), 0.1, math.inf), "period"),
    (lambda: Circle((0, 0, 0), 0.1, 1.0, normal=(0, 0, 0)), "normal"),
    (lambda: Circle((0, 0, 0), 0.1, 1.0, phase="x"), "phase"),
    (lambda: Ellipse((0, 0, 0), 0.1, -0.1, 1.0), "b"),
    (lambda: Helix((0, 0, 0), 0.1, 1.0, math.nan), "pitch_m"),
    (lambda: Line((0, 0, 0), (1, 1, 1), 0.0), "duration"),
    (lambda: Line((0, 0, 0), "abc", 1.0), "p1"),
    (lambda: PointToPoint((0, 0, 0), (1, 0, 0), 0.0, 1.0), "v_max"),
    (lambda: PointToPoint((0, 0, 0), (1, 0, 0), 1.0, -2.0), "a_max"),
    (lambda: PointToPoint((0, 0, 0), (1, 0, 0), 1.0, 2.0, profile="bang"), "profile"),
    (lambda: Harmonic((0, 0, 0), ((3, 1.0, 0.1, 0.0),)), "axis"),
    (lambda: Harmonic((0, 0, 0), ((0, 1.0),)), r"terms\[0\]"),
    (lambda: Dwell((0, 0, 0), -1.0), "duration"),
])
def test_bad_parameters_raise_input_error_naming_the_field(make, match):
    with pytest.raises(InputError, match=match):
        make()


def test_bad_times_are_refused_naming_the_sample():
    c = Circle((0, 0, -0.7), 0.1, 1.0)
    with pytest.raises(InputError, match=r"sample 2"):
        c.evaluate(np.array([0.0, 0.1, math.nan]))
    with pytest.raises(InputError, match="non-finite"):
        c.evaluate(math.inf)
    with pytest.raises(InputError, match="1-D"):
        c.evaluate(np.zeros((2, 2)))


def test_paths_are_immutable_values():
    c = Circle((0, 0, -0.7), 0.1, 1.0)
    with pytest.raises(AttributeError):
        c.radius = 0.2
    assert c == Circle([0.0, 0.0, -0.7], 0.1, 1.0)
    assert hash(c) == hash(Circle((0, 0, -0.7), 0.1, 1.0))
