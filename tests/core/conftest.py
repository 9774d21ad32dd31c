"""Shared helpers of the core tests: an *independent* reference model and test paths.

Nothing here calls ``delta_core.dynamics`` or ``delta_core.kinematics``: the
reference geometry is written again from the thesis's own body definitions
((2.21), (2.24), (2.69), Bảng 2.1) so that the tests compare the lead's
implementation with a second derivation, not with itself.

* ``Ref.com_and_rot(desc, model, s)``: centre-of-mass positions and body
  rotation matrices (base <- body) of every body, plus masses and inertia.
* ``Ref.mass_matrix``: M(s) = Σ m J_Tᵀ J_T + J_Rᵀ I J_R with J_T, J_R from
  central finite differences of the positions and rotation matrices.
* ``Ref.potential`` / ``Ref.kinetic``: π(s) and T(s, ṡ) of the same bodies.
* ``Ref.christoffel_force``: C ṡ from finite-difference ∂M/∂s (Christoffel).

The test paths (reference circles, Li & Xu, Staicu; theory §4) have exact
analytic first and second derivatives.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

H_FD = 1e-6  # central-difference step in rad / m: error ~h² ≈ 1e-12


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _vee(W):
    return np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2.0


class Ref:
    """Independent rigid-body model of both Delta families, models 1 and 2."""

    @staticmethod
    def bodies(desc, model, s):
        """List of (mass, com (3,), rotation (3,3) or None, inertia (3,3) or None)."""
        s = np.asarray(s, float)
        out = []
        I1 = np.array(desc.I1, float)
        I2 = np.array(desc.I2, float)
        h = 0.5 * desc.L2
        for i, al in enumerate(desc.alpha):
            A = Rz(al)
            q = s[i]
            if desc.family == "rus":
                L1 = desc.L1
                arm = A @ np.array([desc.R + 0.5 * L1 * math.cos(q), 0.0, -0.5 * L1 * math.sin(q)])
                out.append((desc.m1, arm, A @ Ry(q), I1))
                B = A @ np.array([desc.R + L1 * math.cos(q), 0.0, -L1 * math.sin(q)])
            else:
                B = A @ np.array([desc.R, 0.0, -q])
                out.append((desc.m1, B, None, None))  # the slider only translates
            if model == 1:
                a, b = s[3 + i], s[6 + i]
                u = np.array([math.cos(a) * math.cos(b), math.sin(b), -math.sin(a) * math.cos(b)])
                out.append((desc.m2, B + h * (A @ u), A @ Ry(a) @ Rz(b), I2))
            else:
                out.append((0.5 * desc.m2, B, None, None))
        P = s[9:12] if model == 1 else s[3:6]
        mp = desc.mp if model == 1 else desc.mp + 1.5 * desc.m2
        out.append((mp, P.copy(), None, None))
        return out

    @staticmethod
    def potential(desc, model, s):
        return sum(m * desc.g * c[2] for m, c, _, _ in Ref.bodies(desc, model, s))

    @staticmethod
    def jacobians(desc, model, s, h=H_FD):
        """Per body (m, J_T (3, n), J_R (3, n) body-frame or None, I)."""
        s = np.asarray(s, float)
        n = s.size
        base = Ref.bodies(desc, model, s)
        plus, minus = [], []
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            plus.append(Ref.bodies(desc, model, s + e))
            minus.append(Ref.bodies(desc, model, s - e))
        out = []
        for j, (m, c, Rm, I) in enumerate(base):
            JT = np.stack([(plus[k][j][1] - minus[k][j][1]) / (2 * h) for k in range(n)], axis=1)
            JR = None
            if Rm is not None:
                JR = np.stack([_vee(Rm.T @ (plus[k][j][2] - minus[k][j][2]) / (2 * h)) for k in range(n)],
                              axis=1)
            out.append((m, JT, JR, I))
        return out

    @staticmethod
    def mass_matrix(desc, model, s):
        n = np.asarray(s).size
        M = np.zeros((n, n))
        for m, JT, JR, I in Ref.jacobians(desc, model, s):
            M += m * JT.T @ JT
            if JR is not None:
                M += JR.T @ I @ JR
        return M

    @staticmethod
    def kinetic(desc, model, s, ds):
        ds = np.asarray(ds, float)
        return 0.5 * ds @ Ref.mass_matrix(desc, model, s) @ ds

    @staticmethod
    def dM(mass_matrix, s, h=1e-5):
        """∂M/∂s_k by central differences, shape (n, n, n) with the last axis k."""
        s = np.asarray(s, float)
        n = s.size
        out = np.zeros((n, n, n))
        for k in range(n):
            e = np.zeros(n)
            e[k] = h
            out[:, :, k] = (mass_matrix(s + e) - mass_matrix(s - e)) / (2 * h)
        return out

    @staticmethod
    def christoffel_force(dM, ds):
        """C ṡ with C_ij = Σ_k ½(∂M_ij/∂s_k + ∂M_ik/∂s_j − ∂M_jk/∂s_i) ṡ_k."""
        Mdot = np.einsum("ijk,k->ij", dM, ds)
        return Mdot @ ds - 0.5 * np.einsum("jki,j,k->i", dM, ds, ds)

    @staticmethod
    def kronecker_C(dM, ds):
        """The thesis's C of (2.31): C = Ṁ − ½ Aᵀ with A_ij = Σ_k ∂M_ik/∂s_j ṡ_k.

        (Khang's Kronecker form; it gives the right C ṡ, but it is *not* the
        Christoffel matrix, so Ṁ − 2C is not skew for it.)
        """
        Mdot = np.einsum("ijk,k->ij", dM, ds)
        A = np.einsum("ikj,k->ij", dM, ds)
        return Mdot - 0.5 * A.T


# --------------------------------------------------------------------------
# Test paths of theory §4 (analytic derivatives).  Each returns t, P, dP, ddP.

def circle(T, n, radius, z, sign_x=1.0, duration=None):
    """P = (sign_x ρ cos ωt, ρ sin ωt, z), ω = 2π/T, n samples on [0, duration]."""
    t = np.linspace(0.0, T if duration is None else duration, n)
    return (t,) + circle_at(t, T, radius, z, sign_x)


def circle_at(t, T, radius, z, sign_x=1.0):
    w = 2.0 * math.pi / T
    c, s = np.cos(w * t), np.sin(w * t)
    z0 = np.zeros_like(t)
    P = np.stack((sign_x * radius * c, radius * s, z + z0), 1)
    dP = np.stack((-sign_x * radius * w * s, radius * w * c, z0), 1)
    ddP = np.stack((-sign_x * radius * w * w * c, -radius * w * w * s, z0), 1)
    return P, dP, ddP


# default period / duration of each preset's reference path (theory §4)
PATH_DURATION = {"3rus": 10.0, "3pus": 10.0, "3rus-li-xu": 4.0, "3rus-staicu": 6.0}


def path_at(name, t, T=None):
    """(P, dP, ddP) of a preset's reference path at times t (array)."""
    t = np.asarray(t, float)
    if name == "3rus":
        return circle_at(t, 10.0 if T is None else T, 0.3, -0.7)
    if name == "3pus":
        return circle_at(t, 10.0 if T is None else T, 0.05, -0.5, sign_x=-1.0)
    if name == "3rus-li-xu":
        # P = (-0.1 sin πt, 0.1 cos πt, -0.29 + 0.05 cos(πt/2)); one full period is 4 s
        p, q = math.pi, math.pi / 2
        P = np.stack((-0.1 * np.sin(p * t), 0.1 * np.cos(p * t), -0.29 + 0.05 * np.cos(q * t)), 1)
        dP = np.stack((-0.1 * p * np.cos(p * t), -0.1 * p * np.sin(p * t), -0.05 * q * np.sin(q * t)), 1)
        ddP = np.stack((0.1 * p * p * np.sin(p * t), -0.1 * p * p * np.cos(p * t),
                        -0.05 * q * q * np.cos(q * t)), 1)
        return P, dP, ddP
    if name == "3rus-staicu":
        # Staicu's z_S = 0.3331 + 0.07 cos(πt/3) above the base, mirrored: z = -z_S
        # (the preset's documented mapping z_ours = -z_Staicu); one period is 6 s.
        w = math.pi / 3
        c, s = np.cos(w * t), np.sin(w * t)
        P = np.stack((0.03 * s, 0.05 * (1 - c), -(0.3331 + 0.07 * c)), 1)
        dP = np.stack((0.03 * w * c, 0.05 * w * s, 0.07 * w * s), 1)
        ddP = np.stack((-0.03 * w * w * s, 0.05 * w * w * c, 0.07 * w * w * c), 1)
        return P, dP, ddP
    raise KeyError(name)


def reference_path(name, T=None, n=2001):
    """t, P, dP, ddP of a preset's reference path over one period (T: the circles' period)."""
    dur = (T if T is not None else PATH_DURATION[name]) if name in ("3rus", "3pus") else PATH_DURATION[name]
    t = np.linspace(0.0, dur, n)
    return (t,) + path_at(name, t, T)


@pytest.fixture(scope="session")
def ref():
    return Ref


@pytest.fixture(scope="session")
def paths():
    class _Paths:
        circle = staticmethod(circle)
        reference = staticmethod(reference_path)
        at = staticmethod(path_at)
    return _Paths


@pytest.fixture
def plot_dir(tmp_path):
    """Where tests write their PNGs: tmp_path, or $DELTA_VALIDATION_PLOTS if set."""
    d = os.environ.get("DELTA_VALIDATION_PLOTS")
    if d:
        p = Path(d)
        p.mkdir(parents=True, exist_ok=True)
        return p
    return tmp_path
