"""Model 2 (massless rods, m2/2 lumped at each end; 6 coordinates) against first principles.

Bảng 2.1: M is constant and C = 0.  The constant M is derived here directly:
an arm about its fixed pivot (I_A = I_yy + m1 (L1/2)², parallel axes) plus
the half rod m2/2 at the elbow (m2/2 L1²); a slider m1 + m2/2; the platform
mp + 3 m2/2.  g = ∂π/∂s of the same point masses.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import energies, get_model, matrices, projection
from delta_core.kinematics import inverse_kinematics

PRESETS = ("3rus", "3pus", "3rus-li-xu", "3rus-staicu")
MODEL = 2


def _states(paths, name, n=9):
    d = load_robot(name)
    _, P, dP, ddP = paths.reference(name, T=1.0, n=n) if name in ("3rus", "3pus") else paths.reference(name, n=n)
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, dds = get_model(MODEL).coordinates(d, ik)
    return d, s, ds, dds


def _expected_M(d):
    if d.family == "rus":
        I_pivot = d.I1[1][1] + d.m1 * (0.5 * d.L1) ** 2   # arm about A (parallel-axis theorem)
        act = I_pivot + 0.5 * d.m2 * d.L1 ** 2
    else:
        act = d.m1 + 0.5 * d.m2
    plat = d.mp + 1.5 * d.m2
    return np.diag([act] * 3 + [plat] * 3)


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_constant_and_from_first_principles(paths, name):
    d, s, ds, _ = _states(paths, name)
    mats = matrices(d, MODEL, s, ds)
    expected = _expected_M(d)
    for M in mats.M:
        np.testing.assert_allclose(M, expected, atol=1e-14 * expected.max(), rtol=0)
    assert np.linalg.eigvalsh(expected).min() > 0


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_equals_independent_derivation(ref, paths, name):
    d, s, _, _ = _states(paths, name, n=3)
    for sk in s:
        Mref = ref.mass_matrix(d, MODEL, sk)
        M = matrices(d, MODEL, sk, np.zeros(6)).M[0]
        np.testing.assert_allclose(M, Mref, atol=1e-8 * np.abs(Mref).max(), rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_coriolis_is_zero(paths, name):
    d, s, ds, _ = _states(paths, name)
    assert np.abs(ds).max() > 0.1  # the fast path really moves
    mats = matrices(d, MODEL, s, ds)
    # zero up to rounding (an arm point's J_Tᵀ J̇_T is 0 analytically: ∂c/∂θ ⟂ ∂²c/∂θ²)
    assert np.abs(mats.C).max() <= 1e-14 * np.abs(mats.M).max() * np.abs(ds).max()


@pytest.mark.parametrize("name", PRESETS)
def test_gravity_is_gradient_of_potential_and_first_principles(ref, paths, name):
    d, s, _, _ = _states(paths, name, n=4)
    h = 1e-6
    for sk in s:
        g = matrices(d, MODEL, sk, np.zeros(6)).g[0]
        pi = lambda x: energies(d, MODEL, x, np.zeros(6))[1][0]  # noqa: E731
        gfd = np.array([(pi(sk + h * e) - pi(sk - h * e)) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(g, gfd, atol=1e-7 * np.abs(gfd).max(), rtol=0)
        assert abs(pi(sk) - ref.potential(d, MODEL, sk)) < 1e-12 * (1 + abs(pi(sk)))
        # closed form: platform row (mp + 3 m2/2) g; actuator rows
        assert g[5] == pytest.approx((d.mp + 1.5 * d.m2) * d.g, rel=1e-14)
        np.testing.assert_allclose(g[3:5], 0.0, atol=1e-15)
        if d.family == "rus":
            np.testing.assert_allclose(g[:3], -(0.5 * d.m1 + 0.5 * d.m2) * d.g * d.L1 * np.cos(sk[:3]), rtol=1e-13)
        else:
            np.testing.assert_allclose(g[:3], -(d.m1 + 0.5 * d.m2) * d.g, rtol=1e-14)


@pytest.mark.parametrize("name", PRESETS)
def test_kinetic_energy(paths, name):
    d, s, ds, _ = _states(paths, name)
    T, _ = energies(d, MODEL, s, ds)
    M = _expected_M(d)
    np.testing.assert_allclose(T, 0.5 * np.einsum("ni,ij,nj->n", ds, M, ds), rtol=1e-13)


@pytest.mark.parametrize("name", PRESETS)
def test_reduced_inertia_spd(paths, name):
    d, s, ds, _ = _states(paths, name)
    R = projection(d, MODEL, s)
    Mbar = np.swapaxes(R, 1, 2) @ matrices(d, MODEL, s, ds).M @ R
    np.testing.assert_allclose(Mbar, np.swapaxes(Mbar, 1, 2), atol=1e-13 * np.abs(Mbar).max(), rtol=0)
    assert np.linalg.eigvalsh(Mbar).min() > 0


@pytest.mark.parametrize("name", PRESETS)
def test_same_gravity_potential_as_model1(paths, name):
    """Lumping m2/2 at each rod end keeps the rod's centre of mass: π (and so the static
    torques) of the two models are identical on the constraint manifold."""
    d = load_robot(name)
    _, P, _, _ = paths.reference(name, n=11)
    ik = inverse_kinematics(d, P)
    s1 = ik.s
    s2 = get_model(2).coordinates(d, ik)[0]
    _, pi1 = energies(d, 1, s1, np.zeros_like(s1))
    _, pi2 = energies(d, 2, s2, np.zeros_like(s2))
    np.testing.assert_allclose(pi1, pi2, atol=1e-12 * np.abs(pi1).max(), rtol=0)
