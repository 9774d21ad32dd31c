"""The loop-closure constraints of both formulations, with their Jacobians (theory §2, §3).

Written once here and used by the IK residual, the Newton IK (§3.1.3), the
dynamics (``dynamics.model1`` / ``model2`` re-export them) and both plants.

Rigid rods (model 1, 12 coordinates s = [q | a | b | P], nine constraints,
eqs. (2.18) / (2.67)), leg i, rows x, y, z:

    f_leg i = P − A_z(α_i) (B_i(q_i) + L2 u(a_i, b_i) − (r, 0, 0)) = 0

Minimal (model 2, 6 coordinates s = [q | P], three constraints (2.49)/(2.84)):

    f_i = L2² − |P + A_z(α_i)((r, 0, 0) − B_i(q_i))|² = 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .frames import family, leg_rotations, rod_direction


# -- rigid rods (model 1) ----------------------------------------------------------------

def split_rods(s):
    """(q, a, b, P) of 12-coordinate states (N, 12)."""
    return s[:, 0:3], s[:, 3:6], s[:, 6:9], s[:, 9:12]


def rod_constraints(desc, s):
    """f(s), (N, 9), eqs. (2.18) / (2.67)."""
    s = np.atleast_2d(s)
    q, a, b, P = split_rods(s)
    Rz = leg_rotations(desc)
    B, _, _ = family(desc).elbow(desc, q)
    u = rod_direction(a, b)[0]
    v = B + desc.L2 * u - np.array([desc.r, 0.0, 0.0])
    f = P[:, None, :] - np.einsum("lij,nlj->nli", Rz, v)
    return f.reshape(-1, 9)


def rod_columns(desc, q, a, b, dq=None, da=None, db=None):
    """Per-leg base-frame vectors (N, 3legs, 3) used by Φ and the rod bodies."""
    Rz = leg_rotations(desc)
    B, dB, ddB = family(desc).elbow(desc, q)
    u, ua, ub, uaa, uab, ubb = rod_direction(a, b)
    rot = lambda v: np.einsum("lij,nlj->nli", Rz, v)  # noqa: E731
    out = dict(dB=rot(dB), ua=rot(ua), ub=rot(ub), B=rot(B), u=rot(u))
    if dq is not None:
        out["ddB_dq"] = rot(ddB * dq[..., None])
        out["dua"] = rot(uaa * da[..., None] + uab * db[..., None])
        out["dub"] = rot(uab * da[..., None] + ubb * db[..., None])
    return out


def _scatter_legs(N, cq, ca, cb, P_block):
    """Assemble (N, 9, 12) from per-leg columns (N, 3, 3) and a P block."""
    J = np.zeros((N, 3, 3, 12))
    legs = np.arange(3)
    J[:, legs, :, legs] = np.moveaxis(cq, 1, 0)
    J[:, legs, :, 3 + legs] = np.moveaxis(ca, 1, 0)
    J[:, legs, :, 6 + legs] = np.moveaxis(cb, 1, 0)
    if P_block is not None:
        J[:, :, :, 9:12] = P_block
    return J.reshape(N, 9, 12)


def rod_constraint_jacobian(desc, s):
    """Φ_s = ∂f/∂s, (N, 9, 12)."""
    s = np.atleast_2d(s)
    q, a, b, _ = split_rods(s)
    c = rod_columns(desc, q, a, b)
    L = desc.L2
    return _scatter_legs(s.shape[0], -c["dB"], -L * c["ua"], -L * c["ub"], np.eye(3))


def rod_constraint_jacobian_dot(desc, s, ds):
    """Φ̇_s = dΦ_s/dt along ṡ, (N, 9, 12)."""
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    q, a, b, _ = split_rods(s)
    dq, da, db, _ = split_rods(ds)
    c = rod_columns(desc, q, a, b, dq, da, db)
    L = desc.L2
    return _scatter_legs(s.shape[0], -c["ddB_dq"], -L * c["dua"], -L * c["dub"], None)


# -- minimal (model 2) ---------------------------------------------------------------------

def minimal_rods(desc, s):
    """w_i = P + A_z(α_i)((r, 0, 0) − B_i) and the base-frame B'_i, B''_i of states (N, 6)."""
    q, P = s[:, 0:3], s[:, 3:6]
    Rz = leg_rotations(desc)
    B, dB, ddB = family(desc).elbow(desc, q)
    rot = lambda v: np.einsum("lij,nlj->nli", Rz, v)  # noqa: E731
    w = P[:, None, :] + rot(np.array([desc.r, 0.0, 0.0]) - B)
    return w, rot(dB), rot(ddB)


def minimal_constraints(desc, s):
    """f(s), (N, 3), eqs. (2.49)/(2.84)."""
    s = np.atleast_2d(s)
    w, _, _ = minimal_rods(desc, s)
    return desc.L2 ** 2 - np.einsum("nli,nli->nl", w, w)


def minimal_constraint_jacobian(desc, s):
    """Φ_s, (N, 3, 6): ∂f_i/∂q_i = 2 w_i·B'_i, ∂f_i/∂P = −2 w_iᵀ."""
    s = np.atleast_2d(s)
    w, dB, _ = minimal_rods(desc, s)
    N = s.shape[0]
    J = np.zeros((N, 3, 6))
    legs = np.arange(3)
    J[:, legs, legs] = 2.0 * np.einsum("nli,nli->nl", w, dB)
    J[:, :, 3:6] = -2.0 * w
    return J


def minimal_constraint_jacobian_dot(desc, s, ds):
    """Φ̇_s along ṡ, (N, 3, 6), with ẇ_i = Ṗ − B'_i q̇_i."""
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    w, dB, ddB = minimal_rods(desc, s)
    dq, dP = ds[:, 0:3], ds[:, 3:6]
    dw = dP[:, None, :] - dB * dq[..., None]
    N = s.shape[0]
    J = np.zeros((N, 3, 6))
    legs = np.arange(3)
    J[:, legs, legs] = 2.0 * (np.einsum("nli,nli->nl", dw, dB) + np.einsum("nli,nli->nl", w, ddB) * dq)
    J[:, :, 3:6] = -2.0 * dw
    return J


# -- the two layouts ---------------------------------------------------------------------

@dataclass(frozen=True)
class Layout:
    """A coordinate layout and its constraint functions (model 1: 12 coordinates; model 2: 6)."""

    n_coords: int
    n_constraints: int
    constraints: Callable
    constraint_jacobian: Callable
    constraint_jacobian_dot: Callable

    @property
    def platform(self) -> slice:
        """The platform point P is the last three coordinates in both layouts."""
        return slice(self.n_coords - 3, self.n_coords)


LAYOUTS = {
    1: Layout(12, 9, rod_constraints, rod_constraint_jacobian, rod_constraint_jacobian_dot),
    2: Layout(6, 3, minimal_constraints, minimal_constraint_jacobian, minimal_constraint_jacobian_dot),
}
