"""The mixed-coordinate ODE (4.11)–(4.12) in the three active joints, both models, both robots.

M̄ q̈ + C̄ q̇ + ḡ = τ_a is the Lagrange equation of L(q, q̇) = ½ q̇ᵀ M̄(q) q̇ − π(q).
Checked here against physics rather than against the code's own formulas:

* M̄ is symmetric positive definite, and ½ q̇ᵀ M̄ q̇ is the kinetic energy of the
  bodies of the independent reference model (conftest.Ref) at the same state;
* ḡ = ∂π/∂q by finite differences of the reference potential π(s(q));
* M̄̇ − 2C̄ is skew-symmetric, M̄̇ by finite differences of M̄ along a motion;
* C̄ q̇ = M̄̇ q̇ − ½ ∂(q̇ᵀ M̄ q̇)/∂q (the Lagrange/Christoffel form, from M̄ alone);
* h = C̄ q̇ + ḡ of ``mixed_terms`` (per-leg route) equals the matrices of
  ``mixed_matrices``;
* along a fast trajectory, the torque of ``inverse_dynamics`` (3.29) equals
  M̄ q̈ + C̄ q̇ + ḡ.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import inverse_dynamics
from delta_core.dynamics.reduced import mixed_matrices, mixed_state, mixed_terms

ROBOTS = ("3rus", "3pus")
MODELS = (1, 2)
CASES = [(n, m) for n in ROBOTS for m in MODELS]


def _trajectory(paths, name, n=6, T=1.0):
    """(q, q̇, q̈) at n samples of the robot's fast (T = 1 s) reference circle, by IK."""
    from delta_core.kinematics import inverse_kinematics

    d = load_robot(name)
    _, P, dP, ddP = paths.reference(name, T=T, n=n + 1)
    ik = inverse_kinematics(d, P[:-1], dP[:-1], ddP[:-1])
    return d, ik.q, ik.dq, ik.ddq, (P[:-1], dP[:-1], ddP[:-1])


def _Mbar(d, model, q):
    q = np.atleast_2d(q)
    return mixed_matrices(d, model, q, np.zeros_like(q))[0]


@pytest.mark.parametrize("name,model", CASES)
def test_reduced_inertia_is_spd_and_is_the_kinetic_energy_of_the_bodies(ref, paths, name, model):
    d, q, dq, _, _ = _trajectory(paths, name)
    M, _, _ = mixed_matrices(d, model, q, dq)
    sym = np.abs(M - np.swapaxes(M, 1, 2)).max() / np.abs(M).max()
    assert sym < 1e-12, f"M̄ not symmetric: {sym:.3g}"
    eig = np.linalg.eigvalsh(M)
    assert eig.min() > 0, f"M̄ not positive definite: smallest eigenvalue {eig.min():.3g}"
    st = mixed_state(d, model, q, dq)
    for k in range(q.shape[0]):
        T_ref = ref.kinetic(d, model, st.s[k], st.ds[k])
        T_bar = 0.5 * dq[k] @ M[k] @ dq[k]
        assert T_bar == pytest.approx(T_ref, rel=1e-8), (k, T_bar, T_ref)


@pytest.mark.parametrize("name,model", CASES)
def test_reduced_gravity_is_the_gradient_of_the_potential(ref, paths, name, model):
    d, q, dq, _, _ = _trajectory(paths, name, n=3)
    _, _, g = mixed_matrices(d, model, q, dq)
    h = 1e-6
    for k in range(q.shape[0]):
        grad = np.zeros(3)
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            sp = mixed_state(d, model, q[k] + e, np.zeros(3)).s[0]
            sm = mixed_state(d, model, q[k] - e, np.zeros(3)).s[0]
            grad[j] = (ref.potential(d, model, sp) - ref.potential(d, model, sm)) / (2 * h)
        np.testing.assert_allclose(g[k], grad, rtol=0, atol=1e-7 * np.abs(grad).max())


def _Mbar_dot(d, model, q, dq, h=1e-3):
    """dM̄/dt along q(t) = q + t q̇ at t = 0: Richardson-extrapolated central differences (O(h⁴))."""
    def D(hh):
        return (_Mbar(d, model, q + hh * dq) - _Mbar(d, model, q - hh * dq)) / (2 * hh)
    return (4.0 * D(h / 2) - D(h)) / 3.0


@pytest.mark.parametrize("name,model", CASES)
def test_Mbar_dot_minus_2_Cbar_is_skew_symmetric(paths, name, model):
    d, q, dq, _, _ = _trajectory(paths, name)
    _, C, _ = mixed_matrices(d, model, q, dq)
    worst = 0.0
    for k in range(q.shape[0]):
        Md = _Mbar_dot(d, model, q[k:k + 1], dq[k:k + 1])[0]
        S = Md - 2.0 * C[k]
        scale = max(np.abs(Md).max(), np.abs(C[k]).max())
        worst = max(worst, np.abs(S + S.T).max() / scale)
        # not vacuous: the derivative is sizeable on the fast circle
        assert np.abs(Md).max() > 1e-3 * np.abs(_Mbar(d, model, q[k])).max()
    # measured ≤ 7e-12 (rounding of the differences; h = 1e-3 s with Richardson)
    assert worst < 1e-9, f"M̄̇ − 2C̄ symmetric part relative {worst:.3g}"


@pytest.mark.parametrize("name,model", CASES)
def test_Cbar_qdot_is_the_christoffel_term_of_Mbar(paths, name, model):
    """C̄ q̇ = M̄̇ q̇ − ½ ∂(q̇ᵀ M̄ q̇)/∂q: the velocity terms follow from M̄(q) alone."""
    d, q, dq, _, _ = _trajectory(paths, name, n=4)
    _, C, _ = mixed_matrices(d, model, q, dq)
    h = 1e-5
    for k in range(q.shape[0]):
        Md = _Mbar_dot(d, model, q[k:k + 1], dq[k:k + 1])[0]
        grad = np.zeros(3)
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            grad[j] = (dq[k] @ (_Mbar(d, model, q[k] + e)[0] - _Mbar(d, model, q[k] - e)[0]) @ dq[k]) / (2 * h)
        expected = Md @ dq[k] - 0.5 * grad
        got = C[k] @ dq[k]
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-7 * np.abs(expected).max())


@pytest.mark.parametrize("name,model", CASES)
def test_mixed_terms_equal_mixed_matrices(paths, name, model):
    d, q, dq, _, _ = _trajectory(paths, name)
    M, C, g = mixed_matrices(d, model, q, dq)
    M2, h2, g2 = mixed_terms(d, model, q, dq)
    scale = np.abs(M).max()
    np.testing.assert_allclose(M2, M, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(g2, g, rtol=0, atol=1e-12 * np.abs(g).max())
    h = np.einsum("nij,nj->ni", C, dq) + g
    np.testing.assert_allclose(h2, h, rtol=0, atol=1e-12 * np.abs(h).max())


@pytest.mark.parametrize("name,model", CASES)
def test_reduced_ode_reproduces_inverse_dynamics(paths, name, model):
    """τ of (3.29) along the fast circle = M̄ q̈ + C̄ q̇ + ḡ (4.12) with the IK's q, q̇, q̈."""
    d, q, dq, ddq, (P, dP, ddP) = _trajectory(paths, name, n=12)
    tau = inverse_dynamics(d, P, dP, ddP, model=model).tau
    M, C, g = mixed_matrices(d, model, q, dq)
    tau_bar = np.einsum("nij,nj->ni", M, ddq) + np.einsum("nij,nj->ni", C, dq) + g
    np.testing.assert_allclose(tau_bar, tau, rtol=0, atol=1e-10 * np.abs(tau).max())
    # the inertial part matters on this path (else the check would only see gravity)
    assert np.abs(tau - g).max() > 0.05 * np.abs(tau).max()
