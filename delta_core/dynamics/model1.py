"""Model 1: each parallelogram is one uniform rigid rod (theory §2).

Coordinates (12, thesis order) s = [q1 q2 q3 | a1 a2 a3 | b1 b2 b3 | x_P y_P z_P]
with q the active joints (θ: 3RUS, d: 3PUS), a the rod angle about y (ψ for
the 3RUS, θ for the 3PUS) and b = γ the rod angle about z.  Nine constraints,
three per leg (legs 1..3 in order, rows x, y, z), eqs. (2.18) / (2.67):

    f_leg i = P − A_z(α_i) (B_i(q_i) + L2 u(a_i, b_i) − (r, 0, 0)) = 0

which, written out, is exactly the printed f_{k+1..k+3} (written once, in
``kinematics.constraints``).  Bodies: the three
actuators (arm θ with inertia I1, or slider), the three rods (mass m2, centre
at B_i + L2/2 u, inertia I2 in the rod frame R_y(a) R_z(b), body-frame
ω = (ȧ sin b, ȧ cos b, ḃ) (2.27)/(2.71)) and the platform (mp, translating).

Discrepancies with the printed closed-form entries (checked against the
derivation here, see tests/core/test_dynamics_printed.py): (2.30)/(2.32)
print m_21, L_b, L_3, m_23 and "L1 L1" where m2, L1, L2 belong; the γ1 row of
(2.39) has I_x21 where I_z21 belongs; the 3PUS g4–g9 of (2.77) have the wrong
sign with respect to the potential (2.76), which itself reads −½ m_i g d_i for
−m1 g d_i; the 3PUS text gives u_A1B1 = [−d1 0 0]ᵀ for [0 0 −d1]ᵀ and lists
the platform coordinates as [x z z] in (2.68).
"""
from __future__ import annotations

import numpy as np

from ..kinematics import family, leg_rotations
from ..kinematics.constraints import (rod_columns, rod_constraint_jacobian, rod_constraint_jacobian_dot,
                                      rod_constraints, split_rods)
from .bodies import Bodies

N_COORDS = 12
N_CONSTRAINTS = 9
ACTIVE = slice(0, 3)
DEPENDENT = slice(3, 12)
PLATFORM = slice(9, 12)


# the constraint equations live with the kinematics; the model exposes them under its own names
constraints = rod_constraints
constraint_jacobian = rod_constraint_jacobian
constraint_jacobian_dot = rod_constraint_jacobian_dot
_split = split_rods


def bodies(desc, s, ds) -> Bodies:
    """Body Jacobians of model 1 at (s, ṡ): 3 actuators, 3 rods, the platform."""
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    N = s.shape[0]
    q, a, b, P = _split(s)
    dq, da, db, _ = _split(ds)
    fam = family(desc)
    Rz = leg_rotations(desc)
    rot = lambda v: np.einsum("lij,nlj->nli", Rz, v)  # noqa: E731
    legs = np.arange(3)
    c = rod_columns(desc, q, a, b, dq, da, db)
    h = 0.5 * desc.L2
    # translating points: actuator CoM (3), rod CoM (3), platform (1)
    JT = np.zeros((N, 7, 3, 12))
    dJT = np.zeros((N, 7, 3, 12))
    cA, dcA, ddcA, axis = fam.actuator_body(desc, q)
    JT[:, legs, :, legs] = np.moveaxis(rot(dcA), 1, 0)
    dJT[:, legs, :, legs] = np.moveaxis(rot(ddcA * dq[..., None]), 1, 0)
    JT[:, 3 + legs, :, legs] = np.moveaxis(c["dB"], 1, 0)
    JT[:, 3 + legs, :, 3 + legs] = np.moveaxis(h * c["ua"], 1, 0)
    JT[:, 3 + legs, :, 6 + legs] = np.moveaxis(h * c["ub"], 1, 0)
    dJT[:, 3 + legs, :, legs] = np.moveaxis(c["ddB_dq"], 1, 0)
    dJT[:, 3 + legs, :, 3 + legs] = np.moveaxis(h * c["dua"], 1, 0)
    dJT[:, 3 + legs, :, 6 + legs] = np.moveaxis(h * c["dub"], 1, 0)
    JT[:, 6, :, 9:12] = np.eye(3)
    z_com = np.concatenate((rot(cA)[..., 2], (c["B"] + h * c["u"])[..., 2], P[:, 2:3]), axis=1)
    m = np.array([desc.m1] * 3 + [desc.m2] * 3 + [desc.mp])
    # rotating bodies: rods (3) and, for the 3RUS, arms (3)
    sb, cb = np.sin(b), np.cos(b)
    nr = 6 if axis is not None else 3
    JR = np.zeros((N, nr, 3, 12))
    dJR = np.zeros((N, nr, 3, 12))
    JR[:, legs, 0, 3 + legs] = sb
    JR[:, legs, 1, 3 + legs] = cb
    JR[:, legs, 2, 6 + legs] = 1.0
    dJR[:, legs, 0, 3 + legs] = cb * db
    dJR[:, legs, 1, 3 + legs] = -sb * db
    I = [desc.I2_array] * 3
    if axis is not None:
        JR[:, 3 + legs, :, legs] = axis
        I += [desc.I1_array] * 3
    return Bodies(m, JT, dJT, z_com, np.array(I), JR, dJR, desc.g)


def coordinates(desc, ik) -> tuple:
    """(s, ṡ, s̈) of model 1 from an IKResult (they are its native layout)."""
    return ik.s, ik.ds, ik.dds
