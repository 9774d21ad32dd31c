"""The mixed-coordinate ODE in the active joints (theory §6, (4.8)–(4.12)).

    M̄(q) q̈ + C̄(q, q̇) q̇ + ḡ(q) + d̄ = τ_a,
    M̄ = Rᵀ M R,  C̄ = Rᵀ (M Ṙ + C R),  ḡ = Rᵀ g,  d̄ = Rᵀ d,              (4.11)
    ṡ = R q̇ (4.8),  s̈ = R q̈ + Ṙ q̇ (4.9).

The dependent coordinates come from the closed-form kinematics (FK by sphere
intersection, rod angles from the rod vectors), so a state (q, q̇) always
satisfies f(s) = 0 and Φ_s ṡ = 0 to rounding: there is no drift to stabilise.

Two routes, checked against each other in the tests:
- ``mixed_matrices``: M̄, C̄, ḡ as matrices from M, C, g, R, Ṙ (the controllers
  need C̄ as a matrix, e.g. C̄ q̇ᵈ in (4.45));
- ``mixed_terms``: M̄ and h = C̄ q̇ + ḡ from the per-leg inverse dynamics at
  five accelerations, without forming 12×12 matrices (the plant's hot path).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import (family, forward_kinematics, leg_rotations, passive_angles, platform_acceleration0,
                          rod_vectors)
from . import inverse_dynamics_state, matrices, projection, projection_dot


@dataclass(frozen=True)
class MixedState:
    """Full coordinates of a batch of active-joint states (model layout)."""

    s: np.ndarray       # (N, n)
    ds: np.ndarray      # (N, n)
    dds0: np.ndarray    # (N, n): s̈ at q̈ = 0, i.e. Ṙ q̇
    R: np.ndarray       # (N, n, 3): ∂s/∂q_a
    P: np.ndarray       # (N, 3)


def _platform_jacobian(desc, q, P):
    """J_P = ∂P/∂q (N, 3, 3) from w_i·Ṗ = (w_i·B'_i) q̇_i."""
    Rz = leg_rotations(desc)
    _, dB, ddB = family(desc).elbow(desc, q)
    w = rod_vectors(desc, q, P)
    dBb = np.einsum("lij,nlj->nli", Rz, dB)
    ddBb = np.einsum("lij,nlj->nli", Rz, ddB)
    diag = np.einsum("nli,nli->nl", w, dBb)
    JP = np.linalg.solve(w, diag[:, :, None] * np.eye(3))
    return JP, w, dBb, ddBb


def mixed_state(desc, model: int, q, dq) -> MixedState:
    """s, ṡ, Ṙq̇ and R at active-joint states (N, 3) by closed-form kinematics."""
    q, dq = np.atleast_2d(q), np.atleast_2d(dq)
    N = q.shape[0]
    P = forward_kinematics(desc, q, check=False)
    JP, w, dBb, ddBb = _platform_jacobian(desc, q, P)
    dP = np.einsum("nij,nj->ni", JP, dq)
    ddP0 = platform_acceleration0(w, dBb, ddBb, dq, dP)
    if int(model) == 2:
        s = np.concatenate((q, P), 1)
        ds = np.concatenate((dq, dP), 1)
        dds0 = np.concatenate((np.zeros_like(q), ddP0), 1)
        R = np.concatenate((np.broadcast_to(np.eye(3), (N, 3, 3)), JP), 1)
        return MixedState(s, ds, dds0, R, P)
    # model 1: rod angles and their rates; R's columns are s̈ at q̇ = 0, q̈ = e_j
    qq = np.repeat(q, 4, axis=0)
    PP = np.repeat(P, 4, axis=0)
    eye = np.tile(np.vstack((np.zeros(3), np.eye(3))), (N, 1))
    dq4 = np.where(eye.any(1, keepdims=True), 0.0, np.repeat(dq, 4, axis=0))
    dP4 = np.where(eye.any(1, keepdims=True), 0.0, np.repeat(dP, 4, axis=0))
    ddP4 = np.concatenate((ddP0[:, None, :], np.swapaxes(JP, 1, 2)), 1).reshape(-1, 3)
    a, b, da, db, dda, ddb = passive_angles(desc, qq, PP, dq4, dP4, eye, ddP4)
    a, b, da, db = a[0::4], b[0::4], da[0::4], db[0::4]
    s = np.concatenate((q, a, b, P), 1)
    ds = np.concatenate((dq, da, db, dP), 1)
    dds0 = np.concatenate((np.zeros_like(q), dda[0::4], ddb[0::4], ddP0), 1)
    cols = np.concatenate((eye, dda, ddb, ddP4), 1).reshape(N, 4, 12)[:, 1:, :]
    return MixedState(s, ds, dds0, np.swapaxes(cols, 1, 2), P)


def mixed_terms(desc, model: int, q, dq, st: MixedState | None = None):
    """(M̄, h, ḡ) with h = C̄ q̇ + ḡ, from five per-leg inverse-dynamics evaluations.

    τ(s, ṡ, Ṙq̇) = h;  τ(s, 0, R e_j) − τ(s, 0, 0) = M̄ e_j;  τ(s, 0, 0) = ḡ.
    """
    q, dq = np.atleast_2d(q), np.atleast_2d(dq)
    st = mixed_state(desc, model, q, dq) if st is None else st
    N, n = st.s.shape
    S = np.repeat(st.s, 5, axis=0)
    dS = np.zeros((N, 5, n))
    dS[:, 0] = st.ds
    ddS = np.zeros((N, 5, n))
    ddS[:, 0] = st.dds0
    ddS[:, 1:4] = np.swapaxes(st.R, 1, 2)
    tau = inverse_dynamics_state(desc, model, S, dS.reshape(-1, n), ddS.reshape(-1, n)).reshape(N, 5, 3)
    g = tau[:, 4]
    Mbar = np.swapaxes(tau[:, 1:4] - g[:, None, :], 1, 2)
    return Mbar, tau[:, 0], g


def mixed_matrices(desc, model: int, q, dq):
    """(M̄, C̄, ḡ) of (4.11) as matrices, (N, 3, 3), (N, 3, 3), (N, 3)."""
    q, dq = np.atleast_2d(q), np.atleast_2d(dq)
    st = mixed_state(desc, model, q, dq)
    mt = matrices(desc, model, st.s, st.ds)
    R = projection(desc, model, st.s, mt.Phi)
    dR = projection_dot(desc, model, st.s, st.ds, R, mt.Phi)
    Rt = np.swapaxes(R, 1, 2)
    Mbar = Rt @ mt.M @ R
    Cbar = Rt @ (mt.M @ dR + mt.C @ R)
    gbar = np.einsum("nki,nk->ni", R, mt.g)
    return Mbar, Cbar, gbar
