"""Each control law produces the closed-loop error dynamics it is designed for (theory §6).

With the design model equal to the plant, the torque u of each controller,
fed to the plant's forward dynamics (Plant.acceleration — the per-leg
inverse-dynamics route, not the controllers' compiled M̄, C̄, ḡ kernel), must
give at that instant:

  PD   (4.19):  ë = −K_D ė − K_P e
  PID  (4.27):  ë = −K_D ė − K_P e − K_I ∫e
  SMC  (4.52):  M̄ v̇ + C̄ v = −K_PD v − K_S sgn(v),           v = ė + Λe
  RBF  (4.67):  M̄ v̇ + C̄ v = −K v − γ (2/π)arctan(v) + (1+η) W σ(v)

with ë = q̈ − q̈ᵈ, v̇ = ë + Λė, and M̄, C̄ from ``mixed_matrices`` (numpy route).
Also: the PID integral is ∫e dt, and the RBF weights move as ẇ_i = −η σ_i v
(one update checked by hand), are inspectable in ``state`` and reset to zero.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.control import JointMeasurement, JointTarget, load_gains, make_controller
from delta_core.dynamics.reduced import mixed_matrices
from delta_core.kinematics import inverse_kinematics
from delta_core.sim import Plant

START = {"3rus": (0.31, -0.01, -0.695), "3pus": (-0.04, -0.01, -0.495)}
CASES = [(n, m) for n in ("3rus", "3pus") for m in (1, 2)]


def _states(name, n=3, seed=0):
    """Measured and desired joint states near the start of the §6 circle (errors of a few mrad/mm)."""
    d = load_robot(name)
    rng = np.random.default_rng(seed)
    w = 2 * np.pi
    t = np.linspace(0.0, 0.6, n)
    rho, z, sx = (0.3, -0.7, 1.0) if name == "3rus" else (0.05, -0.5, -1.0)
    P = np.stack((sx * rho * np.cos(w * t), rho * np.sin(w * t), z + 0 * t), 1)
    dP = np.stack((-sx * rho * w * np.sin(w * t), rho * w * np.cos(w * t), 0 * t), 1)
    ddP = np.stack((-sx * rho * w * w * np.cos(w * t), -rho * w * w * np.sin(w * t), 0 * t), 1)
    ik = inverse_kinematics(d, P, dP, ddP)
    unit = 1.0 if name == "3rus" else 0.1
    q = ik.q + rng.normal(scale=0.01 * unit, size=ik.q.shape)
    dq = ik.dq + rng.normal(scale=0.2 * unit, size=ik.q.shape)
    return d, JointTarget(ik.q, ik.dq, ik.ddq), JointMeasurement(q, dq)


def _closed_loop(name, model, controller, gains="text", t=0.0, ctl=None):
    d, des, mea = _states(name)
    ctl = make_controller(controller, d, model, gains) if ctl is None else ctl
    u = ctl.update(t, des, mea)
    ddq = Plant(d, model=model).acceleration(t, mea.q, mea.dq, u)
    e, de, dde = mea.q - des.q, mea.dq - des.dq, ddq - des.ddq
    return d, ctl, des, mea, u, e, de, dde


@pytest.mark.parametrize("name,model", CASES)
def test_pd_gives_the_linear_error_equation(name, model):
    d, ctl, *_, u, e, de, dde = _closed_loop(name, model, "pd")
    g = ctl.gains
    expected = -g.kd * de - g.kp * e
    np.testing.assert_allclose(dde, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    assert np.abs(expected).max() > 1.0        # non-trivial errors


@pytest.mark.parametrize("name,model", CASES)
def test_pid_adds_minus_ki_times_the_integral(name, model):
    d, des, mea = _states(name)
    ctl = make_controller("pid", d, model, "text")
    ctl.update(0.0, des, mea)
    ctl.update(0.01, des, mea)                     # integral = e · 0.01 now
    d, ctl, des, mea, u, e, de, dde = _closed_loop(name, model, "pid", t=0.02, ctl=ctl)
    g = ctl.gains
    I = ctl.state["integral"]
    np.testing.assert_allclose(I, 0.02 * e, rtol=1e-12, atol=0)
    expected = -g.kd * de - g.kp * e - g.ki * I
    np.testing.assert_allclose(dde, expected, rtol=0, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("name,model", CASES)
@pytest.mark.parametrize("switching", ("arctan", "sign"))
def test_smc_gives_the_sliding_variable_dynamics(name, model, switching):
    d = load_robot(name)
    gains = dict(k_pd=20, k_s=20, lam=10, switching=switching)
    d, ctl, des, mea, u, e, de, dde = _closed_loop(name, model, "smc", gains=gains)
    g = ctl.gains
    v = de + g.lam * e
    dv = dde + g.lam * de
    M, C, _ = mixed_matrices(d, model, mea.q, mea.dq)
    lhs = np.einsum("nij,nj->ni", M, dv) + np.einsum("nij,nj->ni", C, v)
    sw = np.sign(v) if switching == "sign" else (2 / np.pi) * np.arctan(v)
    rhs = -g.k_pd * v - g.k_s * sw
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * np.abs(rhs).max())


@pytest.mark.parametrize("name,model", CASES)
def test_rbf_smc_gives_the_sliding_variable_dynamics_with_the_network(name, model):
    d, des, mea = _states(name)
    ctl = make_controller("rbf-smc", d, model, "text")
    ctl.update(0.0, des, mea)
    ctl.update(0.05, des, mea)                     # now W ≠ 0
    W = ctl.state["W"]
    assert np.abs(W).max() > 0
    d, ctl, des, mea, u, e, de, dde = _closed_loop(name, model, "rbf-smc", t=0.1, ctl=ctl)
    g = ctl.gains
    v = de + g.lam * e
    dv = dde + g.lam * de
    sig = np.exp(-((v - g.c) ** 2) / g.chi ** 2)
    M, C, _ = mixed_matrices(d, model, mea.q, mea.dq)
    lhs = np.einsum("nij,nj->ni", M, dv) + np.einsum("nij,nj->ni", C, v)
    rhs = -g.k * v - g.gamma * (2 / np.pi) * np.arctan(v) + (1 + g.eta) * np.einsum("nij,nj->ni", W, sig)
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * np.abs(rhs).max())
    # the network term is really there
    assert np.abs((1 + g.eta) * np.einsum("nij,nj->ni", W, sig)).max() > 1e-6


# --------------------------------------------------------------------------- PID integral
def test_pid_integral_is_the_time_integral_of_the_error():
    """e(t) = a sin ωt sampled at 1 kHz: ∫e = a (1 − cos ωt)/ω to the rectangle rule's O(dt)."""
    d = load_robot("3rus")
    ctl = make_controller("pid", d, 1, "text")
    q_des = inverse_kinematics(d, np.array((0.0, 0.0, -0.7))).q
    a = np.array([0.01, -0.02, 0.005])
    omega = 3.0
    dt = 1e-3
    z = np.zeros(3)
    for k in range(1001):
        t = k * dt
        e = a * np.sin(omega * t)
        ctl.update(t, JointTarget(q_des, z, z), JointMeasurement(q_des + e, a * omega * np.cos(omega * t)))
    I = ctl.state["integral"][0]
    exact = a * (1 - np.cos(omega * 1.0)) / omega
    # rectangle rule with the right end point: error ≤ ½ dt · max|e| · (number of monotone pieces)
    np.testing.assert_allclose(I, exact, rtol=0, atol=dt * np.abs(a).max())
    assert np.abs(I).max() > 100 * dt * np.abs(a).max()
    ctl.reset()
    np.testing.assert_array_equal(ctl.state["integral"], 0.0)


def test_pid_integrates_each_robot_of_a_batch_separately():
    d = load_robot("3rus")
    ctl = make_controller("pid", d, 1, "text")
    q_des = inverse_kinematics(d, np.array((0.0, 0.0, -0.7))).q
    z = np.zeros((2, 3))
    e = np.array([[0.01, 0.0, 0.0], [0.0, -0.02, 0.0]])
    for k in range(11):
        ctl.update(k * 1e-3, JointTarget(q_des, z[0], z[0]), JointMeasurement(q_des + e, z))
    np.testing.assert_allclose(ctl.state["integral"], 10e-3 * e, rtol=1e-12)


# --------------------------------------------------------------------------- RBF weights
def test_rbf_weight_update_by_hand():
    d = load_robot("3rus")
    g = load_gains("rbf-smc", d, 1, "text")
    ctl = make_controller("rbf-smc", d, 1, "text")
    assert ctl.state["W"].shape[-2:] == (3, 3)
    np.testing.assert_array_equal(ctl.state["W"], 0.0)
    q_des = inverse_kinematics(d, np.array((0.0, 0.0, -0.7))).q
    z = np.zeros(3)
    e = np.array([0.02, -0.01, 0.005])
    de = np.array([0.1, 0.3, -0.2])
    des, mea = JointTarget(q_des, z, z), JointMeasurement(q_des + e, de)
    ctl.update(0.0, des, mea)                    # first call: no elapsed time, no learning
    np.testing.assert_array_equal(ctl.state["W"], 0.0)
    u_fresh = ctl.update(0.002, des, mea)        # W was 0 when this torque was computed
    # by hand: v = ė + Λe, σ_j = exp(−(v_j − c_j)²/χ_j²), column i of W: −η σ_i v · dt
    v = de + 10.0 * e
    sig = np.exp(-((v - np.array([0.01, 0.02, 0.03])) ** 2) / np.array([1.0, 2.0, 3.0]) ** 2)
    W = np.zeros((3, 3))
    for i in range(3):
        W[:, i] = -1.1 * sig[i] * v * 0.002
    np.testing.assert_allclose(ctl.state["W"].reshape(3, 3), W, rtol=1e-12, atol=0)
    assert g.eta == 1.1
    # the learned weights enter the torque as (1 + η) W σ at the same state
    u_next = ctl.update(0.004, des, mea)
    np.testing.assert_allclose(u_next - u_fresh, (1 + 1.1) * W @ sig, rtol=1e-9, atol=1e-12)
    # state is a copy: editing it does not touch the controller
    snap = ctl.state
    snap["W"][...] = 99.0
    assert np.abs(ctl.state["W"]).max() < 1.0
    ctl.reset()
    np.testing.assert_array_equal(ctl.state["W"], 0.0)
