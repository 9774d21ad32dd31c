"""Model 2: massless rods with m2/2 lumped at each end (theory §2, Bảng 2.1).

Coordinates (6) s = [q1 q2 q3 | x_P y_P z_P]; three constraints (2.49)/(2.84)

    f_i = L2² − |P + A_z(α_i)((r, 0, 0) − B_i(q_i))|² = 0.

The B-end half of each rod rides on the arm tip (3RUS) or the slider (3PUS);
the D-ends join the platform, whose mass becomes mp + 3 m2/2.  M is constant
and C = 0 (both follow from the bodies; the tests check it).

Discrepancies with the printed entries: (2.53) prints m_b I_1² for m_b l_1²;
the constraints of (2.56) start with l_1², l_3² where l_2² is meant; the
gravity term of z_P in (2.86) and in its g(s) has the wrong sign (up to ~8 N
on the 3PUS reference circle when used literally).
"""
from __future__ import annotations

import numpy as np

from ..kinematics import family, leg_rotations
from ..kinematics.constraints import (minimal_constraint_jacobian, minimal_constraint_jacobian_dot,
                                      minimal_constraints)
from .bodies import Bodies

N_COORDS = 6
N_CONSTRAINTS = 3
ACTIVE = slice(0, 3)
DEPENDENT = slice(3, 6)
PLATFORM = slice(3, 6)


# the constraint equations live with the kinematics; the model exposes them under its own names
constraints = minimal_constraints
constraint_jacobian = minimal_constraint_jacobian
constraint_jacobian_dot = minimal_constraint_jacobian_dot


def bodies(desc, s, ds) -> Bodies:
    """3 actuators, 3 rod half-masses at B_i, the platform with the other halves."""
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    N = s.shape[0]
    q, P = s[:, 0:3], s[:, 3:6]
    dq = ds[:, 0:3]
    fam = family(desc)
    Rz = leg_rotations(desc)
    rot = lambda v: np.einsum("lij,nlj->nli", Rz, v)  # noqa: E731
    legs = np.arange(3)
    B, dB, ddB = fam.elbow(desc, q)
    cA, dcA, ddcA, axis = fam.actuator_body(desc, q)
    JT = np.zeros((N, 7, 3, 6))
    dJT = np.zeros((N, 7, 3, 6))
    JT[:, legs, :, legs] = np.moveaxis(rot(dcA), 1, 0)
    dJT[:, legs, :, legs] = np.moveaxis(rot(ddcA * dq[..., None]), 1, 0)
    JT[:, 3 + legs, :, legs] = np.moveaxis(rot(dB), 1, 0)
    dJT[:, 3 + legs, :, legs] = np.moveaxis(rot(ddB * dq[..., None]), 1, 0)
    JT[:, 6, :, 3:6] = np.eye(3)
    z_com = np.concatenate((rot(cA)[..., 2], rot(B)[..., 2], P[:, 2:3]), axis=1)
    m = np.array([desc.m1] * 3 + [0.5 * desc.m2] * 3 + [desc.mp + 1.5 * desc.m2])
    if axis is not None:
        JR = np.zeros((N, 3, 3, 6))
        JR[:, legs, :, legs] = axis
        I = np.array([desc.I1_array] * 3)
    else:
        JR = np.zeros((N, 0, 3, 6))
        I = np.zeros((0, 3, 3))
    return Bodies(m, JT, dJT, z_com, I, JR, np.zeros_like(JR), desc.g)


def coordinates(desc, ik) -> tuple:
    """(s, ṡ, s̈) of model 2 from an IKResult: active joints and platform."""
    pick = np.r_[0:3, 9:12]
    return ik.s[..., pick], ik.ds[..., pick], ik.dds[..., pick]
