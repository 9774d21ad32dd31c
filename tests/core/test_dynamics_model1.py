"""Model 1 (rigid rods, 12 coordinates) against an independent derivation (theory §2).

The reference (``conftest.Ref``) rebuilds every body's centre of mass and
rotation matrix from the thesis's definitions (2.21), (2.24), (2.69) and forms
M = Σ m J_Tᵀ J_T + J_Rᵀ I J_R with finite-difference Jacobians; π from the
heights.  Checked here: M equal to the reference, symmetric positive
definite (and Rᵀ M R), Ṁ − 2C skew, C ṡ = Christoffel form of finite-difference
∂M/∂s, g = ∂π/∂s, T = ½ ṡᵀ M ṡ, and the energies() of the library.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import energies, get_model, matrices, projection
from delta_core.kinematics import inverse_kinematics

PRESETS = ("3rus", "3pus", "3rus-li-xu", "3rus-staicu")
MODEL = 1


def _states(paths, name, n=7, T=1.0):
    """Model-1 states (s, ṡ, s̈) along a preset's reference path (fast circle for the built robots)."""
    d = load_robot(name)
    _, P, dP, ddP = paths.reference(name, T=T, n=n) if name in ("3rus", "3pus") else paths.reference(name, n=n)
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, dds = get_model(MODEL).coordinates(d, ik)
    return d, s, ds, dds


def _mass(d):
    return lambda s: matrices(d, MODEL, s, np.zeros_like(s)).M[0]


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_equals_independent_derivation(ref, paths, name):
    d, s, ds, _ = _states(paths, name, n=4)
    for sk in s:
        M = matrices(d, MODEL, sk, np.zeros(12)).M[0]
        Mref = ref.mass_matrix(d, MODEL, sk)
        np.testing.assert_allclose(M, Mref, atol=1e-8 * np.abs(Mref).max(), rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_symmetric_positive_definite(paths, name):
    d, s, ds, _ = _states(paths, name, n=25)
    mats = matrices(d, MODEL, s, ds)
    M = mats.M
    np.testing.assert_allclose(M, np.swapaxes(M, 1, 2), atol=1e-15 * np.abs(M).max(), rtol=0)
    eig = np.linalg.eigvalsh(M)
    assert eig.min() > 1e-9 * eig.max(), "M(s) of the 12 coordinates must be positive definite"
    # the reduced (joint-space) inertia M̄ = Rᵀ M R (4.11) is SPD as well
    R = projection(d, MODEL, s)
    Mbar = np.swapaxes(R, 1, 2) @ M @ R
    np.testing.assert_allclose(Mbar, np.swapaxes(Mbar, 1, 2), atol=1e-13 * np.abs(Mbar).max(), rtol=0)
    assert np.linalg.eigvalsh(Mbar).min() > 0


@pytest.mark.parametrize("name", PRESETS)
def test_mass_matrix_positive_along_random_directions(paths, name):
    """ṡᵀ M ṡ = 2T > 0 for random ṡ; and the physical kinetic energy is 0 only for ṡ = 0."""
    d, s, _, _ = _states(paths, name, n=5)
    rng = np.random.default_rng(1)
    for sk in s:
        M = matrices(d, MODEL, sk, np.zeros(12)).M[0]
        v = rng.normal(size=(200, 12))
        assert np.all(np.einsum("ni,ij,nj->n", v, M, v) > 0)


@pytest.mark.parametrize("name", PRESETS)
def test_Mdot_minus_2C_is_skew(paths, name):
    d, s, ds, _ = _states(paths, name, n=6)
    h = 1e-6
    M = _mass(d)
    for sk, dsk in zip(s, ds):
        C = matrices(d, MODEL, sk, dsk).C[0]
        Mdot = (M(sk + h * dsk) - M(sk - h * dsk)) / (2 * h)
        N = Mdot - 2 * C
        scale = max(np.abs(Mdot).max(), np.abs(C).max())
        assert np.abs(N + N.T).max() < 1e-9 * max(scale, 1.0)
        # not vacuous: C is not zero on the fast circle
        assert np.abs(C).max() > 1e-3 * np.abs(M(sk)).max() * np.abs(dsk).max()


@pytest.mark.parametrize("name", PRESETS)
def test_C_sdot_equals_christoffel_form(ref, paths, name):
    """C ṡ = Ṁ ṡ − ½ ∂(ṡᵀMṡ)/∂s (2.5) with ∂M/∂s by finite differences of the library's M
    and of the independent M."""
    d, s, ds, _ = _states(paths, name, n=3)
    for sk, dsk in zip(s, ds):
        Cs = matrices(d, MODEL, sk, dsk).C[0] @ dsk
        dM = ref.dM(_mass(d), sk, h=1e-5)
        cf = ref.christoffel_force(dM, dsk)
        np.testing.assert_allclose(Cs, cf, atol=1e-8 * np.abs(cf).max(), rtol=0)
        dMref = ref.dM(lambda x: ref.mass_matrix(d, MODEL, x), sk, h=1e-4)
        cref = ref.christoffel_force(dMref, dsk)
        np.testing.assert_allclose(Cs, cref, atol=1e-5 * np.abs(cref).max(), rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_gravity_is_gradient_of_potential(ref, paths, name):
    d, s, ds, _ = _states(paths, name, n=4)
    h = 1e-6
    for sk in s:
        g = matrices(d, MODEL, sk, np.zeros(12)).g[0]
        pi = lambda x: energies(d, MODEL, x, np.zeros(12))[1][0]  # noqa: E731
        gfd = np.array([(pi(sk + h * e) - pi(sk - h * e)) / (2 * h) for e in np.eye(12)])
        np.testing.assert_allclose(g, gfd, atol=1e-7 * np.abs(gfd).max(), rtol=0)
        # and the library's potential is the independent one (same zero level: the base plane)
        assert abs(pi(sk) - ref.potential(d, MODEL, sk)) < 1e-12 * (1 + abs(ref.potential(d, MODEL, sk)))


@pytest.mark.parametrize("name", PRESETS)
def test_kinetic_energy_is_half_sdot_M_sdot_and_independent(ref, paths, name):
    d, s, ds, _ = _states(paths, name, n=4)
    T, _ = energies(d, MODEL, s, ds)
    M = matrices(d, MODEL, s, ds).M
    np.testing.assert_allclose(T, 0.5 * np.einsum("ni,nij,nj->n", ds, M, ds), rtol=1e-13)
    for k in range(len(s)):
        Tref = ref.kinetic(d, MODEL, s[k], ds[k])
        assert abs(T[k] - Tref) < 1e-8 * Tref


def test_rod_inertia_enters_only_through_its_transverse_axes():
    """A spin of the rod about its own axis is no coordinate: changing I2_xx alone leaves
    M unchanged only where the body-frame ω has no x component, i.e. for γ = 0 (ω_x = ψ̇ sin γ)."""
    d = load_robot("3rus")
    d2 = d.with_(I2=((0.01, 0, 0), (0, d.I2[1][1], 0), (0, 0, d.I2[2][2])))
    s = inverse_kinematics(d, np.array([0.3, 0.0, -0.7])).s  # leg 1 has γ1 = 0 here
    dM = matrices(d2, MODEL, s, np.zeros(12)).M[0] - matrices(d, MODEL, s, np.zeros(12)).M[0]
    assert abs(dM[3, 3]) < 1e-15                      # ψ1 row: γ1 = 0
    assert abs(dM[4, 4] - 0.01 * np.sin(s[7]) ** 2) < 1e-15  # ψ2 row: I_x sin²γ2
    assert np.count_nonzero(np.abs(dM) > 1e-15) == 2


def test_batch_and_single_matrices_agree(paths):
    d, s, ds, _ = _states(paths, "3pus", n=5)
    b = matrices(d, MODEL, s, ds)
    for k in range(5):
        one = matrices(d, MODEL, s[k], ds[k])
        for f in ("M", "C", "g", "Phi"):
            np.testing.assert_allclose(getattr(one, f)[0], getattr(b, f)[k], atol=1e-15, rtol=1e-14)
