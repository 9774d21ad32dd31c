"""The 25-305-25 mm pick-and-place cycle: geometry, blended corners, limits, reachability (scaled when needed)."""
import numpy as np
import pytest

from delta_core import load_robot
from delta_core.errors import InputError, KinematicsError
from delta_core.kinematics import check_pose, inverse_kinematics
from delta_core.trajectory import PickAndPlace, sample

PICK = (-0.1525, 0.0, -0.7)


@pytest.fixture(scope="module")
def cycle():
    return PickAndPlace(PICK)


def _dense(path, n=40001):
    t = np.linspace(0.0, path.duration, n)
    return (t,) + path.evaluate(t)


def test_standard_geometry_25_up_305_across_and_back(cycle):
    t, P, dP, ddP = _dense(cycle)
    z0 = PICK[2]
    assert P[:, 2].max() - z0 == pytest.approx(0.025, abs=1e-15)
    assert P[:, 2].min() - z0 == pytest.approx(0.0, abs=1e-15)
    assert P[:, 0].max() - PICK[0] == pytest.approx(0.305, abs=1e-15)
    assert P[:, 0].min() == pytest.approx(PICK[0], abs=1e-15)
    np.testing.assert_array_equal(P[:, 1], 0.0)  # stays in the vertical plane through the stroke
    # starts and ends at rest at the pick point, passes the place point at rest half way
    for tk, p in ((0.0, PICK), (cycle.cycle_time, PICK), (cycle.cycle_time / 2, cycle.place)):
        Pk, dPk, ddPk = cycle.evaluate(tk)
        np.testing.assert_allclose(Pk, p, atol=1e-15)
        assert np.abs(dPk).max() < 1e-15 and np.abs(ddPk).max() < 1e-12
    np.testing.assert_allclose(cycle.place, (PICK[0] + 0.305, 0.0, PICK[2]), atol=1e-16)
    # the vertical moves are vertical near the pick/place points (lift before moving across)
    low = P[:, 2] < z0 + 0.005
    near_pick = low & (P[:, 0] < PICK[0] + 0.1)
    assert np.abs(P[near_pick, 0] - PICK[0]).max() < 2e-3


def test_limits_hold_and_bind(cycle):
    _, _, dP, ddP = _dense(cycle)
    v = np.linalg.norm(dP, axis=1).max()
    a = np.linalg.norm(ddP, axis=1).max()
    assert v <= cycle.v_max and a <= cycle.a_max
    # time-optimal-ish: the uniform slow-down leaves the binding limit reached within 1e-6
    assert max(v / cycle.v_max, a / cycle.a_max) > 1 - 1e-6
    assert cycle.time_scale > 1.0  # blending alone would have exceeded |a|max


def test_blending_cuts_the_corners_and_saves_time():
    sharp = PickAndPlace(PICK, blend=0.0)
    smooth = PickAndPlace(PICK, blend=0.5)
    assert sharp.time_scale == 1.0
    corner = np.array([PICK[0], 0.0, PICK[2] + 0.025])
    d_sharp = np.linalg.norm(_dense(sharp)[1] - corner, axis=1).min()
    d_smooth = np.linalg.norm(_dense(smooth)[1] - corner, axis=1).min()
    assert d_sharp < 1e-9 and d_smooth > 1e-3
    assert smooth.cycle_time < sharp.cycle_time
    _, _, dP, ddP = _dense(sharp)
    assert np.linalg.norm(ddP, axis=1).max() <= sharp.a_max * (1 + 1e-12)


def test_dwell_and_repeated_cycles_are_periodic():
    p = PickAndPlace(PICK, dwell_s=0.1, cycles=3)
    assert p.duration == pytest.approx(3 * p.cycle_time)
    t = np.linspace(0.0, p.cycle_time, 777)
    a = p.evaluate(t)
    b = p.evaluate(t + 2 * p.cycle_time)
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, atol=1e-12)
    # at rest at the place point during the dwell
    half = (p.cycle_time - 2 * 0.1) / 2
    P, dP, _ = p.evaluate(np.linspace(half, half + 0.1, 11))
    np.testing.assert_allclose(P, np.tile(p.place, (11, 1)), atol=1e-15)
    assert np.abs(dP).max() < 1e-15
    # after the last cycle it holds the pick point
    np.testing.assert_allclose(p.evaluate(p.duration + 1.0)[0], PICK, atol=0)


def test_other_direction_is_a_rotated_copy():
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    p = PickAndPlace(PICK, direction=(2.0, 2.0, 0.0))
    np.testing.assert_allclose(np.array(p.direction), d, atol=1e-16)
    q = PickAndPlace(PICK)
    t = np.linspace(0, q.duration, 301)
    P, _, _ = p.evaluate(t)
    Q, _, _ = q.evaluate(t)
    np.testing.assert_allclose((P - PICK)[:, :2], np.outer((Q - PICK)[:, 0], d[:2]), atol=1e-15)


def test_3rus_full_size_cycle_is_reachable_through_ik():
    desc = load_robot("3rus")
    p = PickAndPlace.for_robot(desc)
    assert p.scale == 1.0 and p.width_m == 0.305 and p.height_m == 0.025
    np.testing.assert_allclose(p.pick, np.array(desc.home) - [0.1525, 0, 0], atol=1e-16)
    tr = sample(p, rate_hz=500)
    ik = inverse_kinematics(desc, tr.P, tr.dP, tr.ddP)  # raises if any sample is unusable
    assert ik.residual.max() < 1e-12


@pytest.mark.parametrize("name", ["3pus", "3rus-staicu"])
def test_smaller_workspaces_get_a_scaled_cycle_that_is_reachable(name):
    desc = load_robot(name)
    home = np.array(desc.home)
    full = PickAndPlace(tuple(home - [0.1525, 0, 0]))
    with pytest.raises(KinematicsError):
        check_pose(desc, full.evaluate(np.linspace(0, full.cycle_time, 400))[0])
    p = PickAndPlace.for_robot(desc)
    assert 0.1 < p.scale < 1.0
    assert p.height_m / p.width_m == pytest.approx(25 / 305, rel=1e-12)
    tr = sample(p, rate_hz=500)
    ik = inverse_kinematics(desc, tr.P, tr.dP, tr.ddP)
    assert ik.residual.max() < 1e-12
    # margin 0.9 below the largest reachable factor: a 12 % larger cycle no longer fits
    big = PickAndPlace(tuple(home - 0.5 * 1.12 * p.width_m * np.array([1, 0, 0])), height_m=1.12 * p.height_m,
                       width_m=1.12 * p.width_m)
    with pytest.raises(KinematicsError):
        check_pose(desc, big.evaluate(np.linspace(0, big.cycle_time, 400))[0])


@pytest.mark.parametrize("kw, match", [
    (dict(blend=1.5), "blend"),
    (dict(blend=-0.1), "blend"),
    (dict(direction=(1.0, 0.0, 0.1)), "direction"),
    (dict(direction=(0.0, 0.0, 0.0)), "direction"),
    (dict(cycles=0), "cycles"),
    (dict(cycles=1.5), "cycles"),
    (dict(v_max=0.0), "v_max"),
    (dict(a_max=float("inf")), "a_max"),
    (dict(height_m=-0.01), "height_m"),
    (dict(dwell_s=-1.0), "dwell_s"),
    (dict(width_m=0.01, blend=1.0), "blend"),  # descent would start before the lift ends
])
def test_bad_parameters_are_refused(kw, match):
    with pytest.raises(InputError, match=match):
        PickAndPlace(PICK, **kw)


def test_for_robot_refuses_bad_arguments():
    desc = load_robot("3rus")
    with pytest.raises(InputError, match="margin"):
        PickAndPlace.for_robot(desc, margin=0.0)
    with pytest.raises(InputError, match="width_m"):
        PickAndPlace.for_robot(desc, width_m=0.1)
    with pytest.raises(InputError, match="direction"):
        PickAndPlace.for_robot(desc, direction=(0, 0, 1))
