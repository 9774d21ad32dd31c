"""The kinematics of ONE state for compiled code (numba): the family as data, no allocation.

The batched numpy functions of this package (``kinematics.__init__``) are the
tested reference; every compiled kernel of the suite (``dynamics.compiled``,
``dynamics.compiled_id``, ``sim.compiled_loop``, ``sim.batch_kernel``) takes
these single-state forms from here, so that each equation is written once in
compiled form:

* ``pack``: a description as one flat vector ``p`` (layout below); the family
  enters only as data (its ``curve``, ``actuator_curve`` and spin axis), so
  no compiled code branches on the family;
* ``curve_point``: a point of a family curve and its q-derivatives;
* ``leg_vectors``: the sphere centres C_i = A_z(α_i)(B_i(q_i) − (r, 0, 0)),
  B'_i, B''_i and the actuator's c'_i, c''_i in the base frame;
* ``sphere_fk``: closed-form forward kinematics (three-sphere intersection,
  the working branch, as ``forward_kinematics``);
* ``conditioning``: the measures of ``conditioning`` (max over legs for the
  active one);
* ``leg_ik_curve``: the closed-form joint of one leg (the families' ``leg_ik``);
* ``joint_rates``: q̇, q̈ by (3.4)/(3.6) in the minimal form (``joint_rates``).

tests/core/test_families.py, test_compiled_id.py and test_dynamics_reduced.py
check them against the numpy reference.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..jit import njit
from .frames import family

# the packed parameter vector: where each block starts
SPIN, R_BASE, R_PLAT, L1, L2, M1, M2, MP, GRAV = range(9)   # scalars (SPIN: eᵀ I1 e, 0 if it does not turn)
ALPHA = 9              # 3 leg angles α_i
I1_AT, I2_AT = 12, 21  # 9 numbers each (row-major)
ELBOW_CURVE = 30       # 12 numbers: B(q) = c0 + c_lin q + c_cos cos q + c_sin sin q (leg frame)
ACTUATOR_CURVE = 42    # 12 numbers: the actuator's centre of mass, in the same form
COS_ALPHA, SIN_ALPHA = 54, 57   # cos α_i, sin α_i (3 each): the leg rotations A_z(α_i)
N_PACKED = 60


def pack(desc) -> np.ndarray:
    """Description → flat parameter vector for the compiled kernels (layout: the constants above)."""
    fam = family(desc)
    axis = fam.actuator_body(desc, np.zeros(3))[3]
    spin = 0.0 if axis is None else float(axis @ desc.I1_array @ axis)
    alpha = [float(a) for a in desc.alpha]
    return np.concatenate(([spin, desc.R, desc.r, desc.L1, desc.L2, desc.m1, desc.m2, desc.mp, desc.g],
                           alpha, desc.I1_array.ravel(), desc.I2_array.ravel(),
                           fam.curve(desc).ravel(), fam.actuator_curve(desc).ravel(),
                           [math.cos(a) for a in alpha], [math.sin(a) for a in alpha]))


@lru_cache(maxsize=32)
def _packed(desc) -> np.ndarray:
    return pack(desc)


def packed(desc) -> np.ndarray:
    """Cached ``pack`` (writable: numba compiles read-only arrays as another type)."""
    return _packed(desc)


@njit(cache=True)
def _curve_k(p, off, k, q, c, s):
    """Component k of a family curve X(q) = c0 + c_lin q + c_cos cos q + c_sin sin q and of X', X''."""
    c0, cl, cc, cs = p[off + k], p[off + 3 + k], p[off + 6 + k], p[off + 9 + k]
    return c0 + cl * q + cc * c + cs * s, cl - cc * s + cs * c, -cc * c - cs * s


@njit(cache=True)
def curve_point(p, off, q):
    """A point of a family curve (packed at p[off:off+12]) and its two q-derivatives, leg frame.

    X(q) = c0 + c_lin q + c_cos cos q + c_sin sin q; X' = c_lin − c_cos sin q + c_sin cos q;
    X'' = −c_cos cos q − c_sin sin q (the family modules' ``curve``).
    """
    c, s = math.cos(q), math.sin(q)
    X, dX, ddX = np.empty(3), np.empty(3), np.empty(3)
    for k in range(3):
        X[k], dX[k], ddX[k] = _curve_k(p, off, k, q, c, s)
    return X, dX, ddX


@njit(cache=True)
def to_base(p, i, v0, v1, v2, out, row):
    """out[row] ← A_z(α_i) v: a leg-frame vector of leg i in the base frame."""
    ca, sa = p[COS_ALPHA + i], p[SIN_ALPHA + i]
    out[row, 0] = ca * v0 - sa * v1
    out[row, 1] = sa * v0 + ca * v1
    out[row, 2] = v2


@njit(cache=True, inline="always")
def leg_vectors(p, q, C, dBb, ddBb, dcAb, ddcAb):
    """Per leg i (rows): C_i, B'_i, B''_i, c'_i, c''_i in the base frame (B: the elbow, c: the actuator's CoM).

    C_i = A_z(α_i)(B_i(q_i) − (r, 0, 0)) is the centre of the sphere |P − C_i| = L2 the platform lies on.
    """
    r = p[R_PLAT]
    for i in range(3):
        c, s = math.cos(q[i]), math.sin(q[i])
        b0, db0, ddb0 = _curve_k(p, ELBOW_CURVE, 0, q[i], c, s)
        b1, db1, ddb1 = _curve_k(p, ELBOW_CURVE, 1, q[i], c, s)
        b2, db2, ddb2 = _curve_k(p, ELBOW_CURVE, 2, q[i], c, s)
        to_base(p, i, b0 - r, b1, b2, C, i)
        to_base(p, i, db0, db1, db2, dBb, i)
        to_base(p, i, ddb0, ddb1, ddb2, ddBb, i)
        _, a0, aa0 = _curve_k(p, ACTUATOR_CURVE, 0, q[i], c, s)
        _, a1, aa1 = _curve_k(p, ACTUATOR_CURVE, 1, q[i], c, s)
        _, a2, aa2 = _curve_k(p, ACTUATOR_CURVE, 2, q[i], c, s)
        to_base(p, i, a0, a1, a2, dcAb, i)
        to_base(p, i, aa0, aa1, aa2, ddcAb, i)


@njit(cache=True, inline="always")
def sphere_fk(C, L, P):
    """P ← the intersection of the spheres |P − C_i| = L below the centres' plane; False if they do not meet.

    The closed form of ``forward_kinematics`` (equal radii L2; the working assembly mode).
    """
    ex0, ex1, ex2 = C[1, 0] - C[0, 0], C[1, 1] - C[0, 1], C[1, 2] - C[0, 2]
    d = math.sqrt(ex0 * ex0 + ex1 * ex1 + ex2 * ex2)
    ex0, ex1, ex2 = ex0 / d, ex1 / d, ex2 / d
    t0, t1, t2 = C[2, 0] - C[0, 0], C[2, 1] - C[0, 1], C[2, 2] - C[0, 2]
    ii = ex0 * t0 + ex1 * t1 + ex2 * t2
    ey0, ey1, ey2 = t0 - ii * ex0, t1 - ii * ex1, t2 - ii * ex2
    j = math.sqrt(ey0 * ey0 + ey1 * ey1 + ey2 * ey2)
    ey0, ey1, ey2 = ey0 / j, ey1 / j, ey2 / j
    ez0, ez1, ez2 = ex1 * ey2 - ex2 * ey1, ex2 * ey0 - ex0 * ey2, ex0 * ey1 - ex1 * ey0
    x = d / 2.0
    y = (ii * ii + j * j - 2.0 * ii * x) / (2.0 * j)
    h2 = L * L - x * x - y * y
    if not h2 >= 0.0:
        return False
    sg = (-1.0 if ez2 > 0 else 1.0) * math.sqrt(h2)
    P[0] = C[0, 0] + x * ex0 + y * ey0 + sg * ez0
    P[1] = C[0, 1] + x * ex1 + y * ey1 + sg * ez1
    P[2] = C[0, 2] + x * ex2 + y * ey2 + sg * ez2
    return True


@njit(cache=True)
def active_conditioning(w0, w1, w2, dB):
    """1/|cos∠(w, B')| = |w||B'| / |w·B'| of one leg (∞ where the rod is perpendicular to the actuator's motion)."""
    den = abs(w0 * dB[0] + w1 * dB[1] + w2 * dB[2])
    num = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2) * math.sqrt(dB[0] ** 2 + dB[1] ** 2 + dB[2] ** 2)
    return num / den if den > 0 else np.inf


@njit(cache=True, inline="always")
def _leg_direction(p, P, C, dBb, i):
    """Leg i: the unit rod direction w/|w| (base frame), its active measure and 1/cos b_i."""
    w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
    act = active_conditioning(w0, w1, w2, dBb[i])
    nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
    uy = (-p[SIN_ALPHA + i] * w0 + p[COS_ALPHA + i] * w1) / p[L2]     # leg-frame y of the rod direction
    cb = math.sqrt(max(0.0, 1.0 - uy * uy))
    return w0 / nw, w1 / nw, w2 / nw, act, (1.0 / cb if cb > 0 else np.inf)


@njit(cache=True, inline="always")
def conditioning(p, P, C, dBb):
    """(max over legs of the active measure, passive measure) as ``kinematics.conditioning``.

    passive = max(cond U, max_i 1/cos b_i) with U the unit rod directions (rows): cond U = sqrt of
    the extreme eigenvalues' ratio of the symmetric U Uᵀ (trigonometric solution of the cubic).
    """
    u00, u01, u02, a0, r0 = _leg_direction(p, P, C, dBb, 0)
    u10, u11, u12, a1, r1 = _leg_direction(p, P, C, dBb, 1)
    u20, u21, u22, a2, r2 = _leg_direction(p, P, C, dBb, 2)
    ca_max = max(1.0, max(a0, max(a1, a2)))
    rep = max(1.0, max(r0, max(r1, r2)))
    g00 = u00 ** 2 + u01 ** 2 + u02 ** 2
    g11 = u10 ** 2 + u11 ** 2 + u12 ** 2
    g22 = u20 ** 2 + u21 ** 2 + u22 ** 2
    g01 = u00 * u10 + u01 * u11 + u02 * u12
    g02 = u00 * u20 + u01 * u21 + u02 * u22
    g12 = u10 * u20 + u11 * u21 + u12 * u22
    p1 = g01 ** 2 + g02 ** 2 + g12 ** 2
    qm = (g00 + g11 + g22) / 3.0
    d0, d1, d2 = g00 - qm, g11 - qm, g22 - qm
    pp = math.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0)
    if pp == 0.0:
        return ca_max, rep
    b00, b11, b22 = d0 / pp, d1 / pp, d2 / pp
    b01, b02, b12 = g01 / pp, g02 / pp, g12 / pp
    detB = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = math.acos(min(1.0, max(-1.0, detB / 2.0))) / 3.0
    hi = qm + 2.0 * pp * math.cos(phi)
    lo = max(qm + 2.0 * pp * math.cos(phi + 2.0 * math.pi / 3.0), 0.0)
    cu = math.sqrt(hi / lo) if lo > 0 else np.inf
    return ca_max, max(cu, rep)


@njit(cache=True)
def leg_ik_curve(p, alpha, P):
    """Closed-form joint of one leg from the family's curve data: (q, margin) at platform point P.

    With d = D' − c0 (leg frame) the rod closes |d − (B(q) − c0)| = L2.  The
    actuated point moves on a circle (c_lin = 0, c_cos ⟂ c_sin of equal
    length: a rotary arm) or on a line (c_cos = c_sin = 0, |c_lin| = 1: a
    slider); both have two roots and the families take the smaller one:
    circle  d·c_cos cos q + d·c_sin sin q = K, K = (|d|² + |c_cos|² − L2²)/2,
            q = atan2(d·c_sin, d·c_cos) − acos(K/ρ), margin 1 − |K/ρ|;
    line    q = d·c_lin − sqrt((d·c_lin)² − |d|² + L2²), margin = disc/L2².
    The same joints as the family modules' ``leg_ik`` (tests/core/test_families.py).
    """
    off = ELBOW_CURVE
    r, L = p[R_PLAT], p[L2]
    ca, sa = math.cos(alpha), math.sin(alpha)
    d0 = ca * P[0] + sa * P[1] + r - p[off]
    d1 = -sa * P[0] + ca * P[1] - p[off + 1]
    d2 = P[2] - p[off + 2]
    dd = d0 * d0 + d1 * d1 + d2 * d2
    l0, l1, l2 = p[off + 3], p[off + 4], p[off + 5]
    if l0 == 0.0 and l1 == 0.0 and l2 == 0.0:     # a circle
        A = d0 * p[off + 6] + d1 * p[off + 7] + d2 * p[off + 8]
        Bs = d0 * p[off + 9] + d1 * p[off + 10] + d2 * p[off + 11]
        rr = p[off + 6] ** 2 + p[off + 7] ** 2 + p[off + 8] ** 2
        rho = math.hypot(A, Bs)
        if rho == 0.0:
            return 0.0, -1.0
        ratio = 0.5 * (dd + rr - L * L) / rho
        q = math.atan2(Bs, A) - math.acos(min(1.0, max(-1.0, ratio)))
        q = (q + math.pi) % (2.0 * math.pi) - math.pi
        return q, 1.0 - abs(ratio)
    du = d0 * l0 + d1 * l1 + d2 * l2                   # a line
    disc = du * du - dd + L * L
    return du - math.sqrt(max(disc, 0.0)), disc / (L * L)


@njit(cache=True)
def _d3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def joint_rates(W, dBb, ddBb, dP, ddP, dq, ddq):
    """q̇, q̈ (3.4)/(3.6) in the minimal form (as ``kinematics.joint_rates``), W the rods w_i = P − C_i (rows).

    q̇_i = (w_i·Ṗ)/(w_i·B'_i), q̈_i = (w_i·P̈ + |ẇ_i|² − w_i·B''_i q̇_i²)/(w_i·B'_i), ẇ_i = Ṗ − B'_i q̇_i.
    """
    for i in range(3):
        den = _d3(W[i], dBb[i])
        dq[i] = _d3(W[i], dP) / den
        dw0 = dP[0] - dBb[i, 0] * dq[i]
        dw1 = dP[1] - dBb[i, 1] * dq[i]
        dw2 = dP[2] - dBb[i, 2] * dq[i]
        ddq[i] = (_d3(W[i], ddP) + dw0 * dw0 + dw1 * dw1 + dw2 * dw2 - _d3(W[i], ddBb[i]) * dq[i] * dq[i]) / den
