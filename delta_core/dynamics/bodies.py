"""Rigid bodies in generalized coordinates and the matrices built from them (theory §2).

A model (``model1``, ``model2``) describes its bodies by the Jacobians of
their centres of mass ``J_T = ∂r_C/∂s`` (base frame) and of their body-frame
angular velocities ``J_R = ∂ω/∂ṡ``, with the time derivatives ``J̇_T, J̇_R``
along the motion.  From those alone:

    M(s)    = Σ m J_Tᵀ J_T + J_Rᵀ I J_R                       (2.4)
    C(s, ṡ) = Σ m J_Tᵀ J̇_T + J_Rᵀ (I J̇_R − [I ω]× J_R)         (≡ (2.5))
    g(s)    = (∂π/∂s)ᵀ = Σ m g J_Tᵀ ẑ

The translational part of C is exactly the Christoffel form (2.5); the
rotational part uses the body-frame Euler term ω × Iω = −[Iω]× ω, which gives
the same C ṡ as the Christoffel form and keeps Ṁ − 2C skew-symmetric
(Ṁ − 2C = Σ m (J̇_TᵀJ_T − J_TᵀJ̇_T) + J̇_RᵀIJ_R − J_RᵀIJ̇_R + 2J_Rᵀ[Iω]×J_R).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bodies:
    """Stacked body Jacobians at a batch of states (N samples, n coordinates).

    JT, dJT: (N, nt, 3, n) for nt translating mass points (centres of mass);
    m: (nt,); JR, dJR: (N, nr, 3, n) body-frame angular-velocity Jacobians;
    I: (nr, 3, 3) inertia about the centre of mass in the body frame; z_com:
    (N, nt) heights for the potential; g: gravitational acceleration.
    """

    m: np.ndarray
    JT: np.ndarray
    dJT: np.ndarray
    z_com: np.ndarray
    I: np.ndarray
    JR: np.ndarray
    dJR: np.ndarray
    g: float


def _skew(v):
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack((np.stack((z, -w, y), -1), np.stack((w, z, -x), -1), np.stack((-y, x, z), -1)), -2)


def mass_matrix(b: Bodies) -> np.ndarray:
    """M(s) (2.4), (N, n, n), symmetric positive semi-definite."""
    M = np.einsum("t,ntki,ntkj->nij", b.m, b.JT, b.JT)
    if b.JR.shape[1]:
        M = M + np.einsum("nrki,rkl,nrlj->nij", b.JR, b.I, b.JR)
    return M


def coriolis_matrix(b: Bodies, ds) -> np.ndarray:
    """C(s, ṡ) with C ṡ the velocity-product forces and Ṁ − 2C skew, (N, n, n)."""
    C = np.einsum("t,ntki,ntkj->nij", b.m, b.JT, b.dJT)
    if b.JR.shape[1]:
        w = np.einsum("nrkj,nj->nrk", b.JR, ds)
        Iw = np.einsum("rkl,nrl->nrk", b.I, w)
        A = np.einsum("rkl,nrlj->nrkj", b.I, b.dJR) - np.einsum("nrkl,nrlj->nrkj", _skew(Iw), b.JR)
        C = C + np.einsum("nrki,nrkj->nij", b.JR, A)
    return C


def gravity_vector(b: Bodies) -> np.ndarray:
    """g(s) = (∂π/∂s)ᵀ with π = Σ m g z_C, (N, n)."""
    return b.g * np.einsum("t,nti->ni", b.m, b.JT[:, :, 2, :])


def potential_energy(b: Bodies) -> np.ndarray:
    return b.g * np.einsum("t,nt->n", b.m, b.z_com)


def kinetic_energy(b: Bodies, ds) -> np.ndarray:
    v = np.einsum("ntkj,nj->ntk", b.JT, ds)
    T = 0.5 * np.einsum("t,ntk,ntk->n", b.m, v, v)
    if b.JR.shape[1]:
        w = np.einsum("nrkj,nj->nrk", b.JR, ds)
        T = T + 0.5 * np.einsum("nrk,rkl,nrl->n", w, b.I, w)
    return T


def generalized_force(b: Bodies, ds, dds) -> np.ndarray:
    """Q = M s̈ + C ṡ + g without forming M or C: Newton–Euler per body, projected.

    Q = Σ J_Tᵀ m (J_T s̈ + J̇_T ṡ + g ẑ) + J_Rᵀ (I(J_R s̈ + J̇_R ṡ) + ω × Iω).
    """
    a = np.einsum("ntkj,nj->ntk", b.JT, dds) + np.einsum("ntkj,nj->ntk", b.dJT, ds)
    a[..., 2] += b.g
    Q = np.einsum("ntki,t,ntk->ni", b.JT, b.m, a)
    if b.JR.shape[1]:
        w = np.einsum("nrkj,nj->nrk", b.JR, ds)
        al = np.einsum("nrkj,nj->nrk", b.JR, dds) + np.einsum("nrkj,nj->nrk", b.dJR, ds)
        Iw = np.einsum("rkl,nrl->nrk", b.I, w)
        tq = np.einsum("rkl,nrl->nrk", b.I, al) + np.cross(w, Iw)
        Q = Q + np.einsum("nrki,nrk->ni", b.JR, tq)
    return Q
