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

try:  # numba is a core dependency, but keep the suite usable where it is missing
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def njit(*a, **k):
        return (lambda f: f) if not (a and callable(a[0])) else a[0]


def pack(desc) -> np.ndarray:
    """Description → flat parameter vector for the kernel (see ``_unpack`` order)."""
    return np.concatenate(([1.0 if desc.family == "rus" else 0.0, desc.R, desc.r, desc.L1, desc.L2,
                            desc.m1, desc.m2, desc.mp, desc.g], desc.alpha,
                           desc.I1_array.ravel(), desc.I2_array.ravel()))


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
def _elbow(rus, R, L1, q):
    if rus:
        c, s = math.cos(q), math.sin(q)
        return (np.array([R + L1 * c, 0.0, -L1 * s]), np.array([-L1 * s, 0.0, -L1 * c]),
                np.array([-L1 * c, 0.0, L1 * s]))
    return np.array([R, 0.0, -q]), np.array([0.0, 0.0, -1.0]), np.zeros(3)


@njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@njit(cache=True)
def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@njit(cache=True)
def kernel(p, model, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) at one state.

    ok is False where FK has no solution; the conditioning measures are those
    of ``kinematics.conditioning`` (max over legs for the active one).
    """
    rus = p[0] > 0.5
    R, r, L1, L = p[1], p[2], p[3], p[4]
    m1, m2, mp, g = p[5], p[6], p[7], p[8]
    I1 = p[12:21].reshape(3, 3)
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
    for i in range(3):
        b0, b1, b2 = _elbow(rus, R, L1, q[i])
        B[i], dB[i], ddB[i] = b0, b1, b2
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
    for i in range(3):
        dBb[i] = _mv(Rz[i], dB[i])
        ddBb[i] = _mv(Rz[i], ddB[i])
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
        # bodies: arm/slider i, rod i, platform (translation); rods (+ arms) rotation
        hL = 0.5 * L
        for i in range(3):
            # actuator centre of mass: rus arm midpoint, pus slider = B
            J = np.zeros((3, 12))
            dJ = np.zeros((3, 12))
            f = 0.5 if rus else 1.0
            J[:, i] = f * dBb[i]
            dJ[:, i] = f * ddBb[i] * dq[i]
            G = _mm(J, Rm)
            dG = _mm(dJ, Rm) + _mm(J, dR)
            Mb += m1 * _mm(G.T.copy(), G)
            Cb += m1 * _mm(G.T.copy(), dG)
            gb += m1 * g * G[2]
            # rod centre of mass B + L/2 u
            J = np.zeros((3, 12))
            dJ = np.zeros((3, 12))
            J[:, i] = dBb[i]
            J[:, 3 + i] = hL * ua[i]
            J[:, 6 + i] = hL * ub[i]
            dJ[:, i] = ddBb[i] * dq[i]
            dJ[:, 3 + i] = hL * (uaa[i] * da[i] + uab[i] * db[i])
            dJ[:, 6 + i] = hL * (uab[i] * da[i] + ubb[i] * db[i])
            G = _mm(J, Rm)
            dG = _mm(dJ, Rm) + _mm(J, dR)
            Mb += m2 * _mm(G.T.copy(), G)
            Cb += m2 * _mm(G.T.copy(), dG)
            gb += m2 * g * G[2]
            # rod rotation, body frame ω = (ȧ sin b, ȧ cos b, ḃ)
            sb, cb = math.sin(b[i]), math.cos(b[i])
            JR = np.zeros((3, 12))
            dJR = np.zeros((3, 12))
            JR[0, 3 + i] = sb
            JR[1, 3 + i] = cb
            JR[2, 6 + i] = 1.0
            dJR[0, 3 + i] = cb * db[i]
            dJR[1, 3 + i] = -sb * db[i]
            GR = _mm(JR, Rm)
            dGR = _mm(dJR, Rm) + _mm(JR, dR)
            w = _mv(GR, dq)
            Mb += _mm(GR.T.copy(), _mm(I2, GR))
            Cb += _mm(GR.T.copy(), _mm(I2, dGR) - _mm(_skew(_mv(I2, w)), GR))
            if rus:
                JR = np.zeros((3, 12))
                JR[1, i] = 1.0
                GR = _mm(JR, Rm)
                dGR = _mm(JR, dR)
                w = _mv(GR, dq)
                Mb += _mm(GR.T.copy(), _mm(I1, GR))
                Cb += _mm(GR.T.copy(), _mm(I1, dGR) - _mm(_skew(_mv(I1, w)), GR))
        J = np.zeros((3, 12))
        J[:, 9:12] = np.eye(3)
        G = _mm(J, Rm)
        dG = _mm(J, dR)
        Mb += mp * _mm(G.T.copy(), G)
        Cb += mp * _mm(G.T.copy(), dG)
        gb += mp * g * G[2]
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
        for mass, f in ((m1, 0.5 if rus else 1.0), (0.5 * m2, 1.0)):
            J = np.zeros((3, 6))
            dJ = np.zeros((3, 6))
            J[:, i] = f * dBb[i]
            dJ[:, i] = f * ddBb[i] * dq[i]
            G = _mm(J, Rm)
            dG = _mm(dJ, Rm) + _mm(J, dR)
            Mb += mass * _mm(G.T.copy(), G)
            Cb += mass * _mm(G.T.copy(), dG)
            gb += mass * g * G[2]
        if rus:
            JR = np.zeros((3, 6))
            JR[1, i] = 1.0
            GR = _mm(JR, Rm)
            dGR = _mm(JR, dR)
            w = _mv(GR, dq)
            Mb += _mm(GR.T.copy(), _mm(I1, GR))
            Cb += _mm(GR.T.copy(), _mm(I1, dGR) - _mm(_skew(_mv(I1, w)), GR))
    J = np.zeros((3, 6))
    J[:, 3:6] = np.eye(3)
    G = _mm(J, Rm)
    dG = _mm(J, dR)
    mP = mp + 1.5 * m2
    Mb += mP * _mm(G.T.copy(), G)
    Cb += mP * _mm(G.T.copy(), dG)
    gb += mP * g * G[2]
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
    """q̈ = (scale M̄)⁻¹ (τ − scale (C̄ q̇ + ḡ) − Rᵀ d) for one robot; NaNs where FK fails.

    d: generalized disturbance in the model's coordinate layout (n,).
    """
    Mb, Cb, gb, Rm, s, ds, ok, ca, cp = kernel(p, model, q, dq)
    if not ok:
        return np.full(3, np.nan)
    rhs = (tau - scale * (_mv(Cb, dq) + gb) - _mv(Rm.T.copy(), d)).reshape(3, 1)
    return _solve(scale * Mb, rhs)[:, 0]


@njit(cache=True)
def rk4_step(p, model, q, dq, tau, scale, d3, h):
    """One RK4 step of length h with τ held; d3 = d at t, t + h/2, t + h (3, n)."""
    k1q = dq
    k1v = acceleration(p, model, q, dq, tau, scale, d3[0])
    k2q = dq + 0.5 * h * k1v
    k2v = acceleration(p, model, q + 0.5 * h * k1q, k2q, tau, scale, d3[1])
    k3q = dq + 0.5 * h * k2v
    k3v = acceleration(p, model, q + 0.5 * h * k2q, k3q, tau, scale, d3[1])
    k4q = dq + h * k3v
    k4v = acceleration(p, model, q + h * k3q, k4q, tau, scale, d3[2])
    qn = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    dqn = dq + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return qn, dqn


def mixed_matrices_single(desc, model: int, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) for one state (q, q̇ of shape (3,))."""
    return kernel(packed(desc), int(model), np.ascontiguousarray(q, dtype=float),
                  np.ascontiguousarray(dq, dtype=float))


@njit(cache=True)
def _leg_ik(rus, R, r, L1, L, alpha, P):
    """Closed-form joint of one leg (same branches as kinematics.rus/pus.leg_ik); (q, margin)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    ex = ca * P[0] + sa * P[1] + r - R          # e = D' − (R, 0, 0) in the leg frame
    ey = -sa * P[0] + ca * P[1]
    ez = P[2]
    if rus:
        rho = math.hypot(ex, ez)
        k = (ex * ex + ey * ey + ez * ez + L1 * L1 - L * L) / (2.0 * L1)
        if rho == 0.0:
            return 0.0, -1.0
        ratio = k / rho
        q = -math.atan2(ez, ex) - math.acos(min(1.0, max(-1.0, ratio)))
        q = (q + math.pi) % (2.0 * math.pi) - math.pi
        return q, 1.0 - abs(ratio)
    h2 = L * L - ex * ex - ey * ey
    return -ez - math.sqrt(max(h2, 0.0)), h2 / (L * L)


@njit(cache=True)
def inverse_dynamics_single(p, model, P, dP, ddP):
    """(τ, q, q̇, q̈, margin, cond_active, cond_passive) of one platform sample.

    IK in closed form, rates by (3.4)/(3.6) in the minimal form, then
    τ = M̄ q̈ + C̄ q̇ + ḡ (4.12) — equal to (3.29) at an exact state.
    """
    rus = p[0] > 0.5
    R, r, L1, L = p[1], p[2], p[3], p[4]
    q = np.zeros(3)
    margin = 1.0
    for i in range(3):
        q[i], m = _leg_ik(rus, R, r, L1, L, p[9 + i], P)
        margin = min(margin, m)
    dq = np.zeros(3)
    ddq = np.zeros(3)
    for i in range(3):
        ca, sa = math.cos(p[9 + i]), math.sin(p[9 + i])
        b0, b1, b2 = _elbow(rus, R, L1, q[i])
        Bb = np.array([ca * (b0[0] - r) - sa * b0[1], sa * (b0[0] - r) + ca * b0[1], b0[2]])
        dBb = np.array([ca * b1[0] - sa * b1[1], sa * b1[0] + ca * b1[1], b1[2]])
        ddBb = np.array([ca * b2[0] - sa * b2[1], sa * b2[0] + ca * b2[1], b2[2]])
        w = P - Bb
        den = _dot(w, dBb)
        dq[i] = _dot(w, dP) / den
        dw = dP - dBb * dq[i]
        ddq[i] = (_dot(w, ddP) + _dot(dw, dw) - _dot(w, ddBb) * dq[i] * dq[i]) / den
    Mb, Cb, gb, Rm, s, ds, ok, cact, cpas = kernel(p, model, q, dq)
    tau = _mv(Mb, ddq) + _mv(Cb, dq) + gb
    return tau, q, dq, ddq, margin if ok else -1.0, cact, cpas
