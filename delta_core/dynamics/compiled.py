"""Compiled single-state kernel of the mixed-coordinate ODE (numba).

The plant integrates and the controllers evaluate M̄, C̄, ḡ (4.11) once per
stage and tick; with numpy each evaluation costs ~0.5 ms of call overhead on
3×3 arrays.  This module computes the same quantities for ONE state in
compiled loops (≈ 10 µs), from the same definitions:

    closed-form FK → rod angles → Φ_s, R = [E; −Φ_z⁻¹Φ_a] (3.24), ṡ = R q̇,
    Ṙ = [0; −Φ_z⁻¹ Φ̇_s R], body Jacobians J (as model1/model2.bodies), then
    with G = J R and Ġ = J̇ R + J Ṙ per body:
    M̄ = Σ m GᵀG + G_ωᵀ I G_ω,  C̄ = Σ m GᵀĠ + G_ωᵀ(I Ġ_ω − [Iω]× G_ω),  ḡ = Σ m g G_zᵀ,

which equals Rᵀ M R, Rᵀ(M Ṙ + C R), Rᵀ g.  The tests check it against the
numpy routes (``reduced.mixed_matrices`` / ``mixed_terms``) to rounding.
Without numba the callers fall back to those numpy routes.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..jit import HAVE_NUMBA, njit  # noqa: F401  (HAVE_NUMBA re-exported for the benches)
from ..kinematics import family

# the packed parameter vector: where each block starts
ELBOW_CURVE = 30       # 12 numbers: B(q) = c0 + c_lin q + c_cos cos q + c_sin sin q (leg frame)
ACTUATOR_CURVE = 42    # 12 numbers: the actuator's centre of mass, in the same form
N_PACKED = 54


def pack(desc) -> np.ndarray:
    """Description → flat parameter vector for the kernel.

    [spin inertia eᵀ I1 e of the actuator (0: it does not rotate), R, r, L1, L2, m1, m2, mp, g,
    α (3), I1 (9), I2 (9), elbow curve (12), actuator curve (12)]: the family enters only
    as data (its ``curve``, ``actuator_curve`` and spin axis), so the kernel has no family branch.
    """
    fam = family(desc)
    axis = fam.actuator_body(desc, np.zeros(3))[3]
    spin = 0.0 if axis is None else float(axis @ desc.I1_array @ axis)
    return np.concatenate(([spin, desc.R, desc.r, desc.L1, desc.L2, desc.m1, desc.m2, desc.mp, desc.g],
                           desc.alpha, desc.I1_array.ravel(), desc.I2_array.ravel(),
                           fam.curve(desc).ravel(), fam.actuator_curve(desc).ravel()))


@lru_cache(maxsize=32)
def _packed(desc) -> np.ndarray:
    return pack(desc)


def packed(desc) -> np.ndarray:
    """Cached ``pack`` (writable: numba compiles read-only arrays as another type)."""
    return _packed(desc)


@njit(cache=True)
def _mm(A, B):
    # explicit loops: numba's @ calls BLAS, whose fixed cost dominates at these sizes
    n, k = A.shape
    m = B.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for l in range(k):
            a = A[i, l]
            if a != 0.0:
                for j in range(m):
                    out[i, j] += a * B[l, j]
    return out


@njit(cache=True)
def _solve(A, B):
    """A X = B by Gaussian elimination with partial pivoting (n ≤ 9: LAPACK's call cost dominates)."""
    n = A.shape[0]
    M = A.copy()
    X = B.copy()
    m = X.shape[1]
    for c in range(n):
        piv = c
        best = abs(M[c, c])
        for r in range(c + 1, n):
            if abs(M[r, c]) > best:
                best, piv = abs(M[r, c]), r
        if best == 0.0:
            X[:, :] = np.nan
            return X
        if piv != c:
            for j in range(n):
                M[c, j], M[piv, j] = M[piv, j], M[c, j]
            for j in range(m):
                X[c, j], X[piv, j] = X[piv, j], X[c, j]
        inv = 1.0 / M[c, c]
        for r in range(c + 1, n):
            f = M[r, c] * inv
            if f != 0.0:
                for j in range(c, n):
                    M[r, j] -= f * M[c, j]
                for j in range(m):
                    X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / M[c, c]
        for j in range(m):
            acc = X[c, j]
            for k in range(c + 1, n):
                acc -= M[c, k] * X[k, j]
            X[c, j] = acc * inv
    return X


@njit(cache=True)
def _mv(A, x):
    n, k = A.shape
    out = np.zeros(n)
    for i in range(n):
        acc = 0.0
        for l in range(k):
            acc += A[i, l] * x[l]
        out[i] = acc
    return out


@njit(cache=True)
def _dot(a, b):
    acc = 0.0
    for i in range(a.shape[0]):
        acc += a[i] * b[i]
    return acc


@njit(cache=True)
def _acc_trans(Mb, Cb, gb, m, g, G, dG):
    """M̄ += m GᵀG, C̄ += m GᵀĠ, ḡ += m g G_z (in place)."""
    for a in range(3):
        gb[a] += m * g * G[2, a]
        for c in range(3):
            sm, sc = 0.0, 0.0
            for k in range(3):
                sm += G[k, a] * G[k, c]
                sc += G[k, a] * dG[k, c]
            Mb[a, c] += m * sm
            Cb[a, c] += m * sc


@njit(cache=True)
def _acc_point(Mb, Cb, gb, m, g, f, dB, ddB, dqi, i):
    """A point f·B(q_i) moving with joint i only: G = f B' e_iᵀ, Ġ = f B'' q̇_i e_iᵀ."""
    Mb[i, i] += m * f * f * (dB[0] * dB[0] + dB[1] * dB[1] + dB[2] * dB[2])
    Cb[i, i] += m * f * f * (dB[0] * ddB[0] + dB[1] * ddB[1] + dB[2] * ddB[2]) * dqi
    gb[i] += m * g * f * dB[2]


@njit(cache=True)
def _acc_rot(Mb, Cb, I, G, dG, dq):
    """M̄ += GᵀIG, C̄ += Gᵀ(I Ġ − [Iω]× G) with ω = G q̇ (body frame, in place)."""
    w0 = G[0, 0] * dq[0] + G[0, 1] * dq[1] + G[0, 2] * dq[2]
    w1 = G[1, 0] * dq[0] + G[1, 1] * dq[1] + G[1, 2] * dq[2]
    w2 = G[2, 0] * dq[0] + G[2, 1] * dq[1] + G[2, 2] * dq[2]
    v0 = I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2
    v1 = I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2
    v2 = I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2
    for c in range(3):
        # IG, IĠ − v × G (column c)
        ig0 = I[0, 0] * G[0, c] + I[0, 1] * G[1, c] + I[0, 2] * G[2, c]
        ig1 = I[1, 0] * G[0, c] + I[1, 1] * G[1, c] + I[1, 2] * G[2, c]
        ig2 = I[2, 0] * G[0, c] + I[2, 1] * G[1, c] + I[2, 2] * G[2, c]
        x0 = I[0, 0] * dG[0, c] + I[0, 1] * dG[1, c] + I[0, 2] * dG[2, c] - (v1 * G[2, c] - v2 * G[1, c])
        x1 = I[1, 0] * dG[0, c] + I[1, 1] * dG[1, c] + I[1, 2] * dG[2, c] - (v2 * G[0, c] - v0 * G[2, c])
        x2 = I[2, 0] * dG[0, c] + I[2, 1] * dG[1, c] + I[2, 2] * dG[2, c] - (v0 * G[1, c] - v1 * G[0, c])
        for a in range(3):
            Mb[a, c] += G[0, a] * ig0 + G[1, a] * ig1 + G[2, a] * ig2
            Cb[a, c] += G[0, a] * x0 + G[1, a] * x1 + G[2, a] * x2


@njit(cache=True)
def curve_point(p, off, q):
    """A point of a family curve (packed at p[off:off+12]) and its two q-derivatives, leg frame.

    X(q) = c0 + c_lin q + c_cos cos q + c_sin sin q; X' = c_lin − c_cos sin q + c_sin cos q;
    X'' = −c_cos cos q − c_sin sin q (the family modules' ``curve``).
    """
    c, s = math.cos(q), math.sin(q)
    X = np.empty(3)
    dX = np.empty(3)
    ddX = np.empty(3)
    for k in range(3):
        c0, cl, cc, cs = p[off + k], p[off + 3 + k], p[off + 6 + k], p[off + 9 + k]
        X[k] = c0 + cl * q + cc * c + cs * s
        dX[k] = cl - cc * s + cs * c
        ddX[k] = -cc * c - cs * s
    return X, dX, ddX


@njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def kernel(p, model, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) at one state.

    ok is False where FK has no solution; the conditioning measures are those
    of ``kinematics.conditioning`` (max over legs for the active one).
    """
    spin = p[0]
    r, L = p[2], p[4]
    m1, m2, mp, g = p[5], p[6], p[7], p[8]
    I2 = p[21:30].reshape(3, 3)
    Rz = np.zeros((3, 3, 3))
    for i in range(3):
        ca, sa = math.cos(p[9 + i]), math.sin(p[9 + i])
        Rz[i, 0, 0] = ca
        Rz[i, 0, 1] = -sa
        Rz[i, 1, 0] = sa
        Rz[i, 1, 1] = ca
        Rz[i, 2, 2] = 1.0
    B = np.zeros((3, 3))
    dB = np.zeros((3, 3))
    ddB = np.zeros((3, 3))
    C = np.zeros((3, 3))
    dcA = np.zeros((3, 3))
    ddcA = np.zeros((3, 3))
    for i in range(3):
        b0, b1, b2 = curve_point(p, ELBOW_CURVE, q[i])
        B[i], dB[i], ddB[i] = b0, b1, b2
        _, dcA[i], ddcA[i] = curve_point(p, ACTUATOR_CURVE, q[i])
        C[i] = _mv(Rz[i], (b0 - np.array([r, 0.0, 0.0])))
    # three-sphere intersection (equal radii L), working branch below the centres' plane
    ex = C[1] - C[0]
    d = math.sqrt(_dot(ex, ex))
    ex = ex / d
    t3 = C[2] - C[0]
    ii = _dot(ex, t3)
    ey = t3 - ii * ex
    j = math.sqrt(_dot(ey, ey))
    ey = ey / j
    ez = _cross(ex, ey)
    x = d / 2.0
    y = (ii * ii + j * j - 2.0 * ii * x) / (2.0 * j)
    h2 = L * L - x * x - y * y
    n_s = 12 if model == 1 else 6
    Mb = np.zeros((3, 3))
    Cb = np.zeros((3, 3))
    gb = np.zeros(3)
    s = np.zeros(n_s)
    ds = np.zeros(n_s)
    if h2 < 0.0:
        return Mb, Cb, gb, np.zeros((n_s, 3)), s, ds, False, np.inf, np.inf
    sgn = -1.0 if ez[2] > 0 else 1.0
    P = C[0] + x * ex + y * ey + sgn * math.sqrt(h2) * ez
    dBb = np.zeros((3, 3))
    ddBb = np.zeros((3, 3))
    dcAb = np.zeros((3, 3))
    ddcAb = np.zeros((3, 3))
    for i in range(3):
        dBb[i] = _mv(Rz[i], dB[i])
        ddBb[i] = _mv(Rz[i], ddB[i])
        dcAb[i] = _mv(Rz[i], dcA[i])
        ddcAb[i] = _mv(Rz[i], ddcA[i])
    ca_max, cp = _conditioning(P, C, dBb, Rz, L)
    if model == 1:
        a = np.zeros(3)
        b = np.zeros(3)
        for i in range(3):
            u = _mv(Rz[i].T.copy(), P - C[i]) / L
            a[i] = math.atan2(-u[2], u[0])
            b[i] = math.asin(min(1.0, max(-1.0, u[1])))
        # rod direction derivatives in the base frame
        ua = np.zeros((3, 3))
        ub = np.zeros((3, 3))
        uaa = np.zeros((3, 3))
        uab = np.zeros((3, 3))
        ubb = np.zeros((3, 3))
        for i in range(3):
            ca, sa, cb, sb = math.cos(a[i]), math.sin(a[i]), math.cos(b[i]), math.sin(b[i])
            ua[i] = _mv(Rz[i], np.array([-sa * cb, 0.0, -ca * cb]))
            ub[i] = _mv(Rz[i], np.array([-ca * sb, cb, sa * sb]))
            uaa[i] = _mv(Rz[i], np.array([-ca * cb, 0.0, sa * cb]))
            uab[i] = _mv(Rz[i], np.array([sa * sb, 0.0, ca * sb]))
            ubb[i] = _mv(Rz[i], np.array([-ca * cb, -sb, sa * cb]))
        Phi = np.zeros((9, 12))
        for i in range(3):
            for k in range(3):
                Phi[3 * i + k, i] = -dBb[i, k]
                Phi[3 * i + k, 3 + i] = -L * ua[i, k]
                Phi[3 * i + k, 6 + i] = -L * ub[i, k]
                Phi[3 * i + k, 9 + k] = 1.0
        Rm = np.zeros((12, 3))
        Rm[0:3, :] = np.eye(3)
        Rm[3:, :] = -_solve(Phi[:, 3:], Phi[:, 0:3])
        ds = _mv(Rm, dq)
        s[0:3], s[3:6], s[6:9], s[9:12] = q, a, b, P
        da, db = ds[3:6], ds[6:9]
        dPhi = np.zeros((9, 12))
        for i in range(3):
            for k in range(3):
                dPhi[3 * i + k, i] = -ddBb[i, k] * dq[i]
                dPhi[3 * i + k, 3 + i] = -L * (uaa[i, k] * da[i] + uab[i, k] * db[i])
                dPhi[3 * i + k, 6 + i] = -L * (uab[i, k] * da[i] + ubb[i, k] * db[i])
        dR = np.zeros((12, 3))
        dR[3:, :] = -_solve(Phi[:, 3:], _mm(dPhi, Rm))
        # bodies (the Jacobian columns are sparse: write G = J R, Ġ = J̇ R + J Ṙ out)
        hL = 0.5 * L
        G = np.empty((3, 3))
        dG = np.empty((3, 3))
        for i in range(3):
            _acc_point(Mb, Cb, gb, m1, g, 1.0, dcAb[i], ddcAb[i], dq[i], i)
            Mb[i, i] += spin                    # actuator spin about its joint axis (ω = q̇ e)
            for k in range(3):
                for j in range(3):
                    G[k, j] = dBb[i, k] * Rm[i, j] + hL * (ua[i, k] * Rm[3 + i, j] + ub[i, k] * Rm[6 + i, j])
                    dG[k, j] = (ddBb[i, k] * dq[i] * Rm[i, j]
                                + hL * ((uaa[i, k] * da[i] + uab[i, k] * db[i]) * Rm[3 + i, j]
                                        + (uab[i, k] * da[i] + ubb[i, k] * db[i]) * Rm[6 + i, j]
                                        + ua[i, k] * dR[3 + i, j] + ub[i, k] * dR[6 + i, j]))
            _acc_trans(Mb, Cb, gb, m2, g, G, dG)
            sb, cb = math.sin(b[i]), math.cos(b[i])
            for j in range(3):
                G[0, j] = sb * Rm[3 + i, j]
                G[1, j] = cb * Rm[3 + i, j]
                G[2, j] = Rm[6 + i, j]
                dG[0, j] = cb * db[i] * Rm[3 + i, j] + sb * dR[3 + i, j]
                dG[1, j] = -sb * db[i] * Rm[3 + i, j] + cb * dR[3 + i, j]
                dG[2, j] = dR[6 + i, j]
            _acc_rot(Mb, Cb, I2, G, dG, dq)
        _acc_trans(Mb, Cb, gb, mp, g, Rm[9:12], dR[9:12])
        return Mb, Cb, gb, Rm, s, ds, True, ca_max, cp
    # model 2: s = [q, P]; f_i = L² − |w_i|², Φ_P = −2 W
    W = np.zeros((3, 3))
    for i in range(3):
        W[i] = P - C[i]
    Phi = np.zeros((3, 6))
    for i in range(3):
        Phi[i, i] = 2.0 * _dot(W[i], dBb[i])
        Phi[i, 3:6] = -2.0 * W[i]
    Rm = np.zeros((6, 3))
    Rm[0:3, :] = np.eye(3)
    Rm[3:, :] = -_solve(Phi[:, 3:], Phi[:, 0:3])
    ds = _mv(Rm, dq)
    s[0:3], s[3:6] = q, P
    dP = ds[3:6]
    dPhi = np.zeros((3, 6))
    for i in range(3):
        dw = dP - dBb[i] * dq[i]
        dPhi[i, i] = 2.0 * (_dot(dw, dBb[i]) + _dot(W[i], ddBb[i]) * dq[i])
        dPhi[i, 3:6] = -2.0 * dw
    dR = np.zeros((6, 3))
    dR[3:, :] = -_solve(Phi[:, 3:], _mm(dPhi, Rm))
    for i in range(3):
        _acc_point(Mb, Cb, gb, m1, g, 1.0, dcAb[i], ddcAb[i], dq[i], i)
        _acc_point(Mb, Cb, gb, 0.5 * m2, g, 1.0, dBb[i], ddBb[i], dq[i], i)
        Mb[i, i] += spin
    _acc_trans(Mb, Cb, gb, mp + 1.5 * m2, g, Rm[3:6], dR[3:6])
    return Mb, Cb, gb, Rm, s, ds, True, ca_max, cp


@njit(cache=True)
def _conditioning(P, C, dBb, Rz, L):
    """As kinematics.conditioning: max active 1/|cos∠(w, B')|, passive max(cond U, 1/cos b)."""
    U = np.zeros((3, 3))
    ca_max = 1.0
    rep = 1.0
    for i in range(3):
        w = P - C[i]
        nw = math.sqrt(_dot(w, w))
        den = abs(_dot(w, dBb[i]))
        num = nw * math.sqrt(_dot(dBb[i], dBb[i]))
        ca_max = max(ca_max, num / den if den > 0 else np.inf)
        U[i] = w / nw
        uy = _dot(Rz[i][:, 1], w) / L          # leg-frame y component of the rod direction
        cb = math.sqrt(max(0.0, 1.0 - uy * uy))
        rep = max(rep, 1.0 / cb if cb > 0 else np.inf)
    G = _mm(U, U.T.copy())
    # extreme eigenvalues of the symmetric 3×3 G (trigonometric solution)
    p1 = G[0, 1] ** 2 + G[0, 2] ** 2 + G[1, 2] ** 2
    qm = (G[0, 0] + G[1, 1] + G[2, 2]) / 3.0
    d0, d1, d2 = G[0, 0] - qm, G[1, 1] - qm, G[2, 2] - qm
    pp = math.sqrt((d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1) / 6.0)
    if pp == 0.0:
        return ca_max, rep
    b00, b11, b22 = d0 / pp, d1 / pp, d2 / pp
    b01, b02, b12 = G[0, 1] / pp, G[0, 2] / pp, G[1, 2] / pp
    detB = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = math.acos(min(1.0, max(-1.0, detB / 2.0))) / 3.0
    hi = qm + 2.0 * pp * math.cos(phi)
    lo = max(qm + 2.0 * pp * math.cos(phi + 2.0 * math.pi / 3.0), 0.0)
    cu = math.sqrt(hi / lo) if lo > 0 else np.inf
    return ca_max, max(cu, rep)


@njit(cache=True)
def acceleration(p, model, q, dq, tau, scale, d):
    """(q̈, worst conditioning) for one robot: q̈ = (scale M̄)⁻¹ (τ − scale (C̄ q̇ + ḡ) − Rᵀ d).

    d: generalized disturbance in the model's coordinate layout (n,).  q̈ is NaN
    where FK fails; the conditioning is max(active, passive) of the state.
    """
    Mb, Cb, gb, Rm, s, ds, ok, ca, cp = kernel(p, model, q, dq)
    if not ok:
        return np.full(3, np.nan), np.inf
    rhs = (tau - scale * (_mv(Cb, dq) + gb) - _mv(Rm.T.copy(), d)).reshape(3, 1)
    return _solve(scale * Mb, rhs)[:, 0], max(ca, cp)


@njit(cache=True)
def rk4_step(p, model, q, dq, tau, scale, d3, h):
    """One RK4 step of length h with τ held; d3 = d at t, t + h/2, t + h (3, n).

    Returns (q, q̇, worst conditioning over the stages and the end state).
    """
    k1q = dq
    k1v, c1 = acceleration(p, model, q, dq, tau, scale, d3[0])
    k2q = dq + 0.5 * h * k1v
    k2v, c2 = acceleration(p, model, q + 0.5 * h * k1q, k2q, tau, scale, d3[1])
    k3q = dq + 0.5 * h * k2v
    k3v, c3 = acceleration(p, model, q + 0.5 * h * k2q, k3q, tau, scale, d3[1])
    k4q = dq + h * k3v
    k4v, c4 = acceleration(p, model, q + h * k3q, k4q, tau, scale, d3[2])
    qn = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    dqn = dq + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    out = kernel(p, model, qn, dqn)
    worst = max(max(c1, c2), max(c3, c4))
    worst = max(worst, max(out[7], out[8]) if out[6] else np.inf)
    return qn, dqn, worst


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
    r, L = p[2], p[4]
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


def mixed_matrices_single(desc, model: int, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) for one state (q, q̇ of shape (3,))."""
    return kernel(packed(desc), int(model), np.ascontiguousarray(q, dtype=float),
                  np.ascontiguousarray(dq, dtype=float))
