"""Fast inverse dynamics (3.29) by legs: Newton–Euler forces, multipliers in closed form.

Mathematically the same as ``inverse_dynamics_state`` (Q = M s̈ + C ṡ + g,
Φ_zᵀ λ = −Q_z, τ_a = Q_a + Φ_aᵀ λ) but it never forms the 12×12 matrices or
the 9×9 solve: Q is accumulated body by body from centre-of-mass
accelerations, and the structure of Φ_z is used to eliminate λ.

Model 1, leg i (base frame, ũ = A_z(α_i) u etc.): the rows of Φ_z are
−L ũ_a (column a_i), −L ũ_b (column b_i) and E (columns of P).  Since
{ũ_a/|ũ_a|, ũ_b, ũ} is orthogonal (|ũ_a| = cos b, |ũ_b| = 1), the leg's
multiplier is λ_i = (Q_ai/L) ũ_a/cos²b + (Q_bi/L) ũ_b + μ_i ũ, where the rod
forces μ solve the 3×3 platform balance Σ μ_i ũ_i = −Q_P − Σ(...) .
Model 2: Φ_z = −2 W (rows w_i), so Σ 2 λ_i w_i = Q_P.
"""
from __future__ import annotations

import numpy as np

from ..kinematics import cross, family, leg_rotations, rod_direction, vec3


def _solve_columns(U, r):
    """Solve Σ_i μ_i U[:, i, :] = r for μ (N, 3) by Cramer's rule (U rows are the vectors)."""
    u1, u2, u3 = U[:, 0], U[:, 1], U[:, 2]
    c23, c31, c12 = cross(u2, u3), cross(u3, u1), cross(u1, u2)
    det = (u1 * c23).sum(-1)
    return vec3((r * c23).sum(-1), (r * c31).sum(-1), (r * c12).sum(-1)) / det[:, None]


def _actuator(desc, fam, Rz, q, dq, ddq):
    """Generalized force of the three actuator bodies on their own joints, (N, 3)."""
    c, dc, ddc, axis = fam.actuator_body(desc, q)
    acc = np.einsum("lij,nlj->nli", Rz, dc * ddq[..., None] + ddc * (dq * dq)[..., None])
    acc[..., 2] += desc.g
    Qq = desc.m1 * np.einsum("lij,nlj,nli->nl", Rz, dc, acc)
    if axis is not None:
        # ω = q̇ e (fixed axis in the body): e·(I e q̈ + e × I e q̇²) = (eᵀ I e) q̈
        Qq = Qq + float(axis @ desc.I1_array @ axis) * ddq
    return Qq


def model1_tau(desc, s, ds, dds, multipliers=False):
    """τ_a of model 1 at states (N, 12); with λ (N, 9) in the leg-row order of (2.18)."""
    fam = family(desc)
    Rz = leg_rotations(desc)
    rot = lambda v: np.einsum("lij,nlj->nli", Rz, v)  # noqa: E731
    q, a, b, P = s[:, 0:3], s[:, 3:6], s[:, 6:9], s[:, 9:12]
    dq, da, db = ds[:, 0:3], ds[:, 3:6], ds[:, 6:9]
    ddq, dda, ddb, ddP = dds[:, 0:3], dds[:, 3:6], dds[:, 6:9], dds[:, 9:12]
    L, h = desc.L2, 0.5 * desc.L2
    _, dB, ddB = fam.elbow(desc, q)
    u, ua, ub, uaa, uab, ubb = rod_direction(a, b)
    # rod centre-of-mass acceleration (leg frame), then base frame + gravity
    acc_leg = (dB * ddq[..., None] + ddB * (dq * dq)[..., None]
               + h * (ua * dda[..., None] + ub * ddb[..., None] + uaa * (da * da)[..., None]
                      + 2.0 * uab * (da * db)[..., None] + ubb * (db * db)[..., None]))
    F = desc.m2 * acc_leg
    F[..., 2] += desc.m2 * desc.g  # z is shared by leg and base frames
    Qq = np.einsum("nli,nli->nl", dB, F) + _actuator(desc, fam, Rz, q, dq, ddq)
    Qa = h * np.einsum("nli,nli->nl", ua, F)
    Qb = h * np.einsum("nli,nli->nl", ub, F)
    # rod rotation, body frame: ω = (ȧ sb, ȧ cb, ḃ)
    sb, cb = np.sin(b), np.cos(b)
    w = vec3(da * sb, da * cb, db)
    al = vec3(dda * sb + da * db * cb, dda * cb - da * db * sb, ddb)
    I2 = desc.I2_array
    Iw = w @ I2.T
    tq = al @ I2.T + cross(w, Iw)
    Qa = Qa + sb * tq[..., 0] + cb * tq[..., 1]
    Qb = Qb + tq[..., 2]
    QP = desc.mp * ddP
    QP[:, 2] += desc.mp * desc.g
    # eliminate λ leg by leg (module docstring)
    ua_b, ub_b, u_b, dB_b = rot(ua), rot(ub), rot(u), rot(dB)
    known = (Qa / (L * cb * cb))[..., None] * ua_b + (Qb / L)[..., None] * ub_b
    mu = _solve_columns(u_b, -QP - known.sum(axis=1))
    lam = known + mu[..., None] * u_b
    tau = Qq - np.einsum("nli,nli->nl", dB_b, lam)
    return (tau, lam.reshape(-1, 9)) if multipliers else tau


def model2_tau(desc, s, ds, dds, multipliers=False):
    """τ_a of model 2 at states (N, 6); with λ (N, 3)."""
    fam = family(desc)
    Rz = leg_rotations(desc)
    q, P = s[:, 0:3], s[:, 3:6]
    dq, ddq, ddP = ds[:, 0:3], dds[:, 0:3], dds[:, 3:6]
    B, dB, ddB = fam.elbow(desc, q)
    hm = 0.5 * desc.m2
    acc = np.einsum("lij,nlj->nli", Rz, dB * ddq[..., None] + ddB * (dq * dq)[..., None])
    acc[..., 2] += desc.g
    dB_b = np.einsum("lij,nlj->nli", Rz, dB)
    Qq = hm * np.einsum("nli,nli->nl", dB_b, acc) + _actuator(desc, fam, Rz, q, dq, ddq)
    mP = desc.mp + 1.5 * desc.m2
    QP = mP * ddP
    QP[:, 2] += mP * desc.g
    w = P[:, None, :] + np.einsum("lij,nlj->nli", Rz, np.array([desc.r, 0.0, 0.0]) - B)
    lam = 0.5 * _solve_columns(w, QP)
    tau = Qq + 2.0 * np.einsum("nli,nli->nl", w, dB_b) * lam
    return (tau, lam) if multipliers else tau
