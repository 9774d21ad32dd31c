"""Inverse dynamics (3.29) and the multipliers λ checked against physics (theory §4).

* work–energy balance ∫ τ·q̇ dt = ΔT + Δπ on the fast circles (T = 1 s);
* the torque of an independent derivation τ = Rᵀ(M s̈ + C ṡ + g) with M, C ṡ,
  g of the reference bodies (conftest.Ref);
* statics by virtual work (finite differences of π along the active joints)
  and by Newton–Euler on each rod, arm and the platform with the multipliers;
* model 1 vs model 2: equal at rest, ≈ for T = 10 s, different for T = 1 s, the
  difference ∝ 1/T²;
* (2.20) M s̈ + C ṡ + g + Φ_sᵀ λ = [τ_a; 0];
* the Li & Xu and Staicu scenarios run, are smooth and plausible, and are plotted.

Run with ``-s`` to see the measured figures (they go into docs/readme/core-validation.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_simpson, simpson

from delta_core import load_robot
from delta_core.dynamics import (energies, get_model, inverse_dynamics, inverse_dynamics_state, matrices,
                                 projection)
from delta_core.errors import InputError
from delta_core.kinematics import inverse_kinematics

PRESETS = ("3rus", "3pus", "3rus-li-xu", "3rus-staicu")
ZHAT = np.array([0.0, 0.0, 1.0])


def Rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _run(name, model, paths, T=None, n=1001, multipliers=False):
    d = load_robot(name)
    t, P, dP, ddP = paths.reference(name, T=T, n=n)
    return d, t, inverse_dynamics(d, P, dP, ddP, model=model, multipliers=multipliers)


# ----------------------------------------------------------------------------- energy

@pytest.mark.parametrize("name", ["3rus", "3pus"])
@pytest.mark.parametrize("model", [1, 2])
def test_work_energy_balance_on_fast_circle(paths, name, model):
    """∫_{t_a}^{t_b} τ·q̇ dt = ΔT + Δπ to 1e-6 of ∫|τ·q̇| dt, Simpson on 20k samples."""
    d, t, r = _run(name, model, paths, T=1.0, n=20001)
    s, ds, _ = get_model(model).coordinates(d, r.ik)
    T, pi = energies(d, model, s, ds)
    E = T + pi
    power = np.einsum("ni,ni->n", r.tau, r.ik.dq)
    W = cumulative_simpson(power, x=t, initial=0.0)
    worst = 0.0
    for a, b in [(0, 20000), (0, 5000), (2000, 7000), (5000, 16000), (9000, 9800), (13000, 19000), (1, 19999)]:
        if (b - a) % 2:
            b -= 1
        work = simpson(power[a:b + 1], x=t[a:b + 1])
        absw = simpson(np.abs(power[a:b + 1]), x=t[a:b + 1])
        assert absw > 0
        err = abs(work - (E[b] - E[a]))
        assert err <= 1e-6 * absw, (a, b, err, absw)
        # the cumulative route agrees (Simpson from 0)
        assert abs((W[b] - W[a]) - (E[b] - E[a])) <= 1e-6 * absw
        worst = max(worst, err / absw)
    # not vacuous: energy really changes along the way
    assert np.ptp(E) > 1e-3 * simpson(np.abs(power), x=t)
    print(f"\n[energy] {name} model {model}: worst |∫τ·q̇ − ΔE| / ∫|τ·q̇| = {worst:.2e}")


# ----------------------------------------------------------------------------- independent τ

def _independent_tau(ref, d, model, s, ds, dds, Phi):
    """τ_a = Rᵀ(M s̈ + C ṡ + g) with M, C ṡ, g from the reference bodies (not the library)."""
    n = s.size
    M = ref.mass_matrix(d, model, s)
    dM = ref.dM(lambda x: ref.mass_matrix(d, model, x), s, h=1e-4)
    Cs = ref.christoffel_force(dM, ds)
    h = 1e-6
    g = np.array([(ref.potential(d, model, s + h * e) - ref.potential(d, model, s - h * e)) / (2 * h)
                  for e in np.eye(n)])
    R = np.vstack((np.eye(3), -np.linalg.solve(Phi[:, 3:], Phi[:, :3])))
    return R.T @ (M @ dds + Cs + g)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_torque_equals_independent_derivation(ref, paths, name, model):
    T = 1.0 if name in ("3rus", "3pus") else None
    d, t, r = _run(name, model, paths, T=T, n=1001)
    mod = get_model(model)
    s, ds, dds = mod.coordinates(d, r.ik)
    k_max = int(np.argmax(np.abs(r.tau).max(axis=1)))
    for k in sorted({k_max, 137, 611}):
        Phi = mod.constraint_jacobian(d, s[k])[0]
        tau = _independent_tau(ref, d, model, s[k], ds[k], dds[k], Phi)
        np.testing.assert_allclose(r.tau[k], tau, atol=1e-6 * np.abs(tau).max(), rtol=0)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_legs_route_equals_matrix_route(paths, name, model):
    d, _, r = _run(name, model, paths, T=1.0 if name in ("3rus", "3pus") else None, n=101)
    s, ds, dds = get_model(model).coordinates(d, r.ik)
    tl, ll = inverse_dynamics_state(d, model, s, ds, dds, multipliers=True, method="legs")
    tm, lm = inverse_dynamics_state(d, model, s, ds, dds, multipliers=True, method="matrices")
    np.testing.assert_allclose(tl, tm, atol=1e-11 * np.abs(tm).max(), rtol=0)
    np.testing.assert_allclose(ll, lm, atol=1e-11 * np.abs(lm).max(), rtol=0)
    # and R^T(M s̈ + C ṡ + g) with the library's own matrices and projection
    mats = matrices(d, model, s, ds)
    R = projection(d, model, s)
    Q = np.einsum("nij,nj->ni", mats.M, dds) + np.einsum("nij,nj->ni", mats.C, ds) + mats.g
    np.testing.assert_allclose(np.einsum("nji,nj->ni", R, Q), tm, atol=1e-11 * np.abs(tm).max(), rtol=0)


# ----------------------------------------------------------------------------- multipliers (2.20)

@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_multipliers_close_equation_2_20(paths, name, model):
    d, _, r = _run(name, model, paths, T=1.0 if name in ("3rus", "3pus") else None, n=51, multipliers=True)
    s, ds, dds = get_model(model).coordinates(d, r.ik)
    mats = matrices(d, model, s, ds)
    lhs = (np.einsum("nij,nj->ni", mats.M, dds) + np.einsum("nij,nj->ni", mats.C, ds) + mats.g
           + np.einsum("nki,nk->ni", mats.Phi, r.lam))
    rhs = np.zeros_like(lhs)
    rhs[:, :3] = r.tau
    scale = np.abs(mats.g).max() + np.abs(np.einsum("nij,nj->ni", mats.M, dds)).max()
    np.testing.assert_allclose(lhs, rhs, atol=1e-11 * scale, rtol=0)
    assert r.lam.shape == (51, get_model(model).N_CONSTRAINTS)


# ----------------------------------------------------------------------------- statics

def _ref_pose(d, q, P0, model):
    """Independent pose from joints: Newton on |P − C_i| = L2, then the rod angles."""
    A = [Rz(a) for a in d.alpha]
    Bl = [np.array([d.R + d.L1 * math.cos(qi), 0.0, -d.L1 * math.sin(qi)]) if d.family == "rus"
          else np.array([d.R, 0.0, -qi]) for qi in q]
    C = [A[i] @ (Bl[i] - np.array([d.r, 0.0, 0.0])) for i in range(3)]
    P = np.array(P0, float)
    for _ in range(40):
        F = np.array([(P - C[i]) @ (P - C[i]) - d.L2 ** 2 for i in range(3)])
        J = np.array([2 * (P - C[i]) for i in range(3)])
        step = np.linalg.solve(J, -F)
        P = P + step
        if np.linalg.norm(step) < 1e-15:
            break
    if model == 2:
        return np.concatenate((q, P))
    a, b = np.zeros(3), np.zeros(3)
    for i in range(3):
        u = A[i].T @ (P - C[i]) / d.L2
        a[i], b[i] = math.atan2(-u[2], u[0]), math.asin(u[1])
    return np.concatenate((q, a, b, P))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_static_torque_equals_virtual_work(ref, paths, name, model):
    """At rest τ_j = ∂π/∂q_j along the minimal coordinates (virtual work), π of the reference bodies."""
    d = load_robot(name)
    _, Ps, _, _ = paths.reference(name, n=5)
    for P in [np.array(d.home)] + list(Ps[:3]):
        tau = inverse_dynamics(d, P, np.zeros(3), np.zeros(3), model=model).tau
        q = inverse_kinematics(d, P).q
        h = 1e-6
        vw = np.zeros(3)
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            vw[j] = (ref.potential(d, model, _ref_pose(d, q + e, P, model))
                     - ref.potential(d, model, _ref_pose(d, q - e, P, model))) / (2 * h)
        np.testing.assert_allclose(tau, vw, atol=1e-7 * np.abs(vw).max(), rtol=0)


def test_gravity_holding_torque_3rus():
    d = load_robot("3rus")
    t1 = inverse_dynamics(d, np.array([0.0, 0.0, -0.7]), np.zeros(3), np.zeros(3), model=1).tau
    t2 = inverse_dynamics(d, np.array([0.0, 0.0, -0.7]), np.zeros(3), np.zeros(3), model=2).tau
    np.testing.assert_allclose(t1, t1[0], rtol=1e-13)   # symmetry of the three legs
    np.testing.assert_allclose(t2, t1, rtol=1e-12)      # gravity is the same in both models
    assert t1[0] < 0  # θ > 0 swings the arm down: holding the weight up needs τ < 0
    print(f"\n[holding] 3rus at (0, 0, -0.7): tau = {t1[0]:.6f} N·m per joint (models 1 and 2)")


def test_statics_model2_rod_forces_balance_platform_weight(paths):
    """Model 2 at rest: each massless rod carries an axial force 2 λ_i w_i; with the platform's
    weight they balance (solved here as a 3×3 truss), and the arm moments give τ."""
    for name in PRESETS:
        d = load_robot(name)
        Ps = np.vstack((np.array(d.home), paths.reference(name, n=6)[1][:5]))
        r = inverse_dynamics(d, Ps, np.zeros_like(Ps), np.zeros_like(Ps), model=2, multipliers=True)
        for k, P in enumerate(Ps):
            q = r.ik.q[k]
            A = [Rz(a) for a in d.alpha]
            B = [A[i] @ (np.array([d.R + d.L1 * math.cos(q[i]), 0, -d.L1 * math.sin(q[i])]) if d.family == "rus"
                         else np.array([d.R, 0, -q[i]])) for i in range(3)]
            D = [P + A[i] @ np.array([d.r, 0, 0]) for i in range(3)]
            U = np.array([(B[i] - D[i]) / d.L2 for i in range(3)])   # unit, from D towards B
            W = (d.mp + 1.5 * d.m2) * d.g
            tension = np.linalg.solve(U.T, W * ZHAT)                 # Σ t_i û_i = W ẑ
            symmetric = np.allclose(np.diff(np.unwrap(np.sort(np.mod(d.alpha, 2 * np.pi)))), 2 * np.pi / 3)
            if symmetric and np.allclose(P[:2], 0.0):                 # centred: 3 equal pulls
                assert np.all(tension > 0) and np.ptp(tension) < 1e-9 * tension.max()
            # the multipliers are the same rod forces: F_i(on platform) = 2 λ_i (D_i − B_i)
            np.testing.assert_allclose(-2.0 * r.lam[k] * d.L2, tension, rtol=1e-10)
            # arm / slider balance with that force at B (pulling towards D), plus their weights
            for i in range(3):
                Fb = -tension[i] * U[i]
                if d.family == "rus":
                    Apos = A[i] @ np.array([d.R, 0, 0])
                    y = A[i] @ np.array([0.0, 1.0, 0.0])
                    c1 = 0.5 * (Apos + B[i])
                    moment = np.cross(B[i] - Apos, Fb - 0.5 * d.m2 * d.g * ZHAT) \
                        + np.cross(c1 - Apos, -d.m1 * d.g * ZHAT)
                    tau = -y @ moment
                else:
                    # generalized force along d (∂B/∂d = −ẑ): F = −(−ẑ)·(external forces)
                    tau = ZHAT @ (Fb - (d.m1 + 0.5 * d.m2) * d.g * ZHAT)
                assert r.tau[k, i] == pytest.approx(tau, rel=1e-10, abs=1e-12)


def test_statics_model1_newton_euler_per_body(paths):
    """Model 1 at rest, per leg i, with λ_i (3-vector of the leg's three constraints):
    platform: Σ λ_i = −m_p g ẑ; rod i: λ_i at D, m2 g ẑ − λ_i from the arm at B, its weight,
    and no moment about the universal joint's two axes; arm/slider: τ from its balance."""
    for name in PRESETS:
        d = load_robot(name)
        Ps = np.vstack((np.array(d.home), paths.reference(name, n=6)[1][:5]))
        r = inverse_dynamics(d, Ps, np.zeros_like(Ps), np.zeros_like(Ps), model=1, multipliers=True)
        for k, P in enumerate(Ps):
            lam = r.lam[k].reshape(3, 3)
            np.testing.assert_allclose(lam.sum(axis=0), -d.mp * d.g * ZHAT, atol=1e-10 * d.mp * d.g)
            s = r.ik.s[k]
            for i in range(3):
                A = Rz(d.alpha[i])
                q, a, b = s[i], s[3 + i], s[6 + i]
                Bl = (np.array([d.R + d.L1 * math.cos(q), 0, -d.L1 * math.sin(q)]) if d.family == "rus"
                      else np.array([d.R, 0, -q]))
                B = A @ Bl
                D = P + A @ np.array([d.r, 0, 0])
                np.testing.assert_allclose(np.linalg.norm(D - B), d.L2, rtol=1e-12)
                Crod = 0.5 * (B + D)
                Mrod = np.cross(D - B, lam[i]) + np.cross(Crod - B, -d.m2 * d.g * ZHAT)
                axis_a = A @ np.array([0.0, 1.0, 0.0])                                    # ψ (θ) axis
                axis_b = A @ np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0],
                                       [-math.sin(a), 0, math.cos(a)]]) @ ZHAT            # γ axis
                scale = d.L2 * (np.linalg.norm(lam[i]) + d.m2 * d.g)
                assert abs(Mrod @ axis_a) < 1e-10 * scale and abs(Mrod @ axis_b) < 1e-10 * scale
                Fb = lam[i] - d.m2 * d.g * ZHAT                                           # rod on arm, at B
                if d.family == "rus":
                    Apos = A @ np.array([d.R, 0, 0])
                    moment = np.cross(B - Apos, Fb) + np.cross(0.5 * (B - Apos), -d.m1 * d.g * ZHAT)
                    tau = -(A @ np.array([0.0, 1.0, 0.0])) @ moment
                else:
                    tau = ZHAT @ lam[i] - (d.m1 + d.m2) * d.g
                assert r.tau[k, i] == pytest.approx(tau, rel=1e-10, abs=1e-12)


# ----------------------------------------------------------------------------- model 1 vs 2

@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_model1_vs_model2_slow_and_fast(paths, plot_dir, name):
    """T = 10 s: max|τ| within 1 %; T = 1 s: more than 5 % apart (1 kHz sampling, theory §4)."""
    from delta_core.plots import plot_torque_comparison

    out = {}
    scen = {}
    for T in (10.0, 1.0):
        d, t, r1 = _run(name, 1, paths, T=T, n=int(1000 * T) + 1)
        _, _, r2 = _run(name, 2, paths, T=T, n=int(1000 * T) + 1)
        m1, m2 = np.abs(r1.tau).max(), np.abs(r2.tau).max()
        out[T] = (m1, m2)
        scen[f"T = {T:g} s"] = (t, {"model 1": r1, "model 2": r2})
        print(f"\n[models] {name} T = {T:g} s: max|tau| model 1 = {m1:.4f}, model 2 = {m2:.4f} "
              f"(rel. diff {abs(m1 - m2) / m1:.2%}); dtau model 1 = {np.round(r1.spread, 4)}, "
              f"model 2 = {np.round(r2.spread, 4)}")
    slow, fast = out[10.0], out[1.0]
    assert abs(slow[0] - slow[1]) / slow[0] < 0.01
    assert abs(fast[0] - fast[1]) / fast[0] > 0.05
    png = plot_torque_comparison(scen, plot_dir / f"models_{name}.png", desc=load_robot(name))
    assert png.exists() and png.stat().st_size > 10_000


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_model_difference_is_inertial_and_scales_as_inverse_T_squared(paths, name):
    diffs = {}
    for T in (1.0, 2.0, 5.0):
        _, _, r1 = _run(name, 1, paths, T=T, n=401)   # same phases for every T
        _, _, r2 = _run(name, 2, paths, T=T, n=401)
        diffs[T] = (r1.tau - r2.tau) * T * T
    ref_d = diffs[1.0]
    assert np.abs(ref_d).max() > 0.05
    for T in (2.0, 5.0):
        np.testing.assert_allclose(diffs[T], ref_d, atol=1e-10 * np.abs(ref_d).max(), rtol=0)
    # at rest the two models give the same torques
    d = load_robot(name)
    _, P, _, _ = paths.reference(name, n=9)
    z = np.zeros_like(P)
    np.testing.assert_allclose(inverse_dynamics(d, P, z, z, model=1).tau, inverse_dynamics(d, P, z, z, model=2).tau,
                               rtol=1e-11, atol=1e-13)


# ----------------------------------------------------------------------------- validation scenarios

def _smooth(tau, t, harmonics, omega):
    """No spikes: |Δ²τ|/Δt² below the curvature of a signal made of ≤ `harmonics` harmonics of ω."""
    h = t[1] - t[0]
    d2 = np.abs(np.diff(tau, 2, axis=0)).max() / h ** 2
    return d2 <= (harmonics * omega) ** 2 * np.abs(tau).max()


@pytest.mark.parametrize("name,omega", [("3rus-li-xu", math.pi / 2), ("3rus-staicu", math.pi / 3)])
def test_validation_scenarios_run_and_are_plotted(paths, plot_dir, name, omega):
    from delta_core.plots import plot_torques

    d = load_robot(name)
    t, P, dP, ddP = paths.reference(name, n=2001)
    res = {f"model {m}": inverse_dynamics(d, P, dP, ddP, model=m) for m in (1, 2)}
    static = inverse_dynamics(d, P, np.zeros_like(P), np.zeros_like(P), model=1).tau
    for label, r in res.items():
        assert np.all(np.isfinite(r.tau)) and r.ik.residual.max() < 1e-12
        assert _smooth(r.tau, t, 12, omega)
        # a slow path: the torques stay near the static ones (gravity dominates)
        assert np.abs(r.tau - static).max() < 0.3 * np.abs(static).max()
        assert 0.5 * np.abs(static).max() < np.abs(r.tau).max() < 2.0 * np.abs(static).max()
        print(f"\n[{name}] {label}: max|tau| = {np.round(r.max_abs, 4)} N·m, dtau = {np.round(r.spread, 4)}")
    png = plot_torques(res, t, plot_dir / f"torques_{name}.png", desc=d)
    assert png.exists() and png.stat().st_size > 10_000


# ----------------------------------------------------------------------------- inputs

def test_batch_and_single_agree(paths):
    for name in ("3rus", "3pus"):
        d = load_robot(name)
        _, P, dP, ddP = paths.reference(name, T=1.0, n=6)
        for model in (1, 2):
            b = inverse_dynamics(d, P, dP, ddP, model=model, multipliers=True)
            for k in range(6):
                one = inverse_dynamics(d, P[k], dP[k], ddP[k], model=model, multipliers=True)
                assert one.tau.shape == (3,)
                np.testing.assert_allclose(one.tau, b.tau[k], rtol=1e-12, atol=1e-14)
                np.testing.assert_allclose(one.lam, b.lam[k], rtol=1e-12, atol=1e-14)


def test_inverse_dynamics_bad_inputs(paths):
    d = load_robot("3rus")
    _, P, dP, ddP = paths.reference("3rus", T=1.0, n=8)
    bad = ddP.copy()
    bad[5, 2] = np.nan
    with pytest.raises(InputError) as ei:
        inverse_dynamics(d, P, dP, bad)
    assert ei.value.sample == 5
    for model in (0, 3, "x", None):
        with pytest.raises(InputError):
            inverse_dynamics(d, P, dP, ddP, model=model)
    with pytest.raises(InputError):
        inverse_dynamics(d, P, dP[:4], ddP)
    r = inverse_dynamics(d, P, dP, ddP)
    assert r.lam is None and np.all(np.isfinite(r.tau))
