"""Reference paths of theory §4: the printed formulas, the period as a time scale, reachability, fallback."""
import math

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.errors import InputError, KinematicsError
from delta_core.kinematics import check_pose, inverse_kinematics
from delta_core.trajectory import largest_circle_radius, reference, reference_period, sample

PI = math.pi


def spec(name, t, T=None):
    """P(t) exactly as printed in theory §4 (Staicu's z mirrored: z_ours = -z_Staicu)."""
    if name == "3rus":
        T = 1.0 if T is None else T
        return np.c_[0.3 * np.cos(2 * PI * t / T), 0.3 * np.sin(2 * PI * t / T), -0.7 + 0 * t]
    if name == "3pus":
        T = 1.0 if T is None else T
        return np.c_[-0.05 * np.cos(2 * PI * t / T), 0.05 * np.sin(2 * PI * t / T), -0.5 + 0 * t]
    k = 1.0 if T is None else {"3rus-li-xu": 4.0, "3rus-staicu": 6.0}[name] / T
    u = k * t
    if name == "3rus-li-xu":
        return np.c_[-0.1 * np.sin(PI * u), 0.1 * np.cos(PI * u), -0.29 + 0.05 * np.cos(PI * u / 2)]
    return np.c_[0.03 * np.sin(PI * u / 3), 0.05 * (1 - np.cos(PI * u / 3)), -(0.3331 + 0.07 * np.cos(PI * u / 3))]


NAMES = ["3rus", "3pus", "3rus-li-xu", "3rus-staicu"]
TIMES = np.array([0.0, 0.1, 0.25, 0.5, 1.0, 1.7, 3.0, 4.4, 5.9])


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("T", [None, 10.0, 0.8])
def test_positions_match_the_printed_formulas(name, T):
    P = reference(name, period=T).evaluate(TIMES)[0]
    # phases up to ~50 rad are formed in a different order than in ``spec``: a few ulps of 50
    np.testing.assert_allclose(P, spec(name, TIMES, T), rtol=0, atol=5e-15)


@pytest.mark.parametrize("name", NAMES)
def test_derivatives_match_differences_of_the_printed_formulas(name):
    h = 1e-5
    t = TIMES + 0.013
    _, dP, ddP = reference(name).evaluate(t)
    v = (spec(name, t + h) - spec(name, t - h)) / (2 * h)
    a = (spec(name, t + h) - 2 * spec(name, t) + spec(name, t - h)) / (h * h)
    np.testing.assert_allclose(dP, v, rtol=0, atol=1e-8)  # truncation h^2/6 |P'''| = 1.2e-9
    np.testing.assert_allclose(ddP, a, rtol=0, atol=2e-5)


def test_default_periods_and_the_path_period_attribute():
    assert [reference_period(n) for n in NAMES] == [1.0, 1.0, 4.0, 6.0]
    for n in NAMES:
        path = reference(n)
        assert path.duration is None and path.period == reference_period(n)
        P0 = path.evaluate(0.0)[0]
        np.testing.assert_allclose(path.evaluate(path.period)[0], P0, atol=1e-15)  # closed curve
    assert reference("3rus-li-xu", period=2.0).period == 2.0


@pytest.mark.parametrize("name", ["3rus-li-xu", "3rus-staicu", "3rus"])
def test_period_rescales_time_and_the_derivatives(name):
    T0 = reference_period(name)
    k = 2.5
    fast = reference(name, period=T0 / k)
    slow = reference(name)
    t = TIMES / k
    Pf, dPf, ddPf = fast.evaluate(t)
    Ps, dPs, ddPs = slow.evaluate(k * t)
    np.testing.assert_allclose(Pf, Ps, atol=1e-15)
    np.testing.assert_allclose(dPf, k * dPs, atol=1e-14)
    np.testing.assert_allclose(ddPf, k * k * ddPs, atol=1e-13)


@pytest.mark.parametrize("name", NAMES)
def test_every_reference_path_is_reachable_by_its_robot(name):
    desc = load_robot(name)
    path = reference(desc)
    tr = sample(path, path.period, 200.0)
    ik = inverse_kinematics(desc, tr.P, tr.dP, tr.ddP)
    assert ik.residual.max() < 1e-12


def test_a_user_robot_without_a_scenario_gets_a_reachable_circle_about_home(tmp_path):
    f = tmp_path / "mine.yaml"
    f.write_text("preset: 3pus\nname: my-pus\nL2: 0.3\nhome: [0.0, 0.01, -0.45]\n")
    desc = load_robot(str(f))
    path = reference(str(f))
    assert path.period == reference_period(desc) == 10.0
    np.testing.assert_allclose(path.center, desc.home, atol=0)
    rmax = largest_circle_radius(desc, desc.home)
    assert path.radius == pytest.approx(0.5 * rmax)
    check_pose(desc, sample(path, 10.0, 20.0).P)
    ring = np.linspace(0, 2 * PI, 64, endpoint=False)
    big = np.array(desc.home) + 1.01 * rmax * np.c_[np.cos(ring), np.sin(ring), 0 * ring]
    with pytest.raises(KinematicsError):
        check_pose(desc, big)  # the radius search is tight (1 % larger fails)
    assert reference(desc, period=3.0).period == 3.0


def test_a_yaml_built_on_a_preset_keeps_its_scenario(tmp_path):
    f = tmp_path / "heavy.yaml"
    f.write_text("preset: 3rus\nmp: 1.5\n")
    assert reference(str(f)) == reference("3rus")


@pytest.mark.parametrize("robot, period, match", [
    (42, None, "robot"),
    ("3rus", 0.0, "period"),
    ("3rus", -1.0, "period"),
    ("3rus-li-xu", math.nan, "period"),
])
def test_bad_arguments_are_refused(robot, period, match):
    with pytest.raises(InputError, match=match):
        reference(robot, period=period)
