"""The compiled part of ``sim.batch``: N closed loops in one call, allocation-free (numba).

``dynamics.compiled.kernel`` builds M̄, C̄, ḡ (4.11) from the same
definitions but allocates ~100 small arrays per call, which costs more than
its arithmetic (≈ 6 µs a call, 5 calls per tick).  These functions compute
the same quantities into a workspace made once per robot (``workspace()``),
with the same steps: closed-form FK → rod angles → Φ_s → R = [E; −Φ_z⁻¹Φ_a]
(3.24) → Ṙ → per body G = J R, Ġ = J̇ R + J Ṙ → M̄, C̄, ḡ.  One LU
factorisation of Φ_z serves both R and Ṙ.  The tests compare the closed
loop built on them with the numpy reference route to ~1e-12 m.

Every compiled function the loop calls lives in THIS file (the three body
accumulators are copied from ``dynamics.compiled``): numba's on-disk cache
is keyed on the defining file only, so a callee in another file could change
without the cached loop being recompiled.
"""
from __future__ import annotations

import math

import numpy as np

try:  # numba is a core dependency; without it the loop runs (slowly) as Python
    from numba import njit
except ImportError:  # pragma: no cover
    def njit(*a, **k):
        return (lambda f: f) if not (a and callable(a[0])) else a[0]

@njit(cache=True)
def workspace():
    """Scratch arrays of one evaluation (made once per robot and reused every stage)."""
    return (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3),          # Mb, Cb, gb
            np.zeros((12, 3)), np.zeros((12, 3)),                     # Rm, dR
            np.zeros((9, 9)), np.zeros((9, 3)), np.zeros(9, np.int64),  # Φ_z (LU), rhs, pivots
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),     # C (sphere centres), dBb, ddBb
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),  # ua ub uaa uab ubb
            np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3),       # a, b, P, dP
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((2, 3)))     # G, dG, (cos α, sin α)


@njit(cache=True)
def set_angles(p, ws):
    cs = ws[22]
    for i in range(3):
        cs[0, i] = math.cos(p[9 + i])
        cs[1, i] = math.sin(p[9 + i])


@njit(cache=True)
def _lu(A, piv, n):
    """In-place LU with partial pivoting (the row swaps recorded in piv); False if singular."""
    for c in range(n):
        k = c
        best = abs(A[c, c])
        for r in range(c + 1, n):
            if abs(A[r, c]) > best:
                best, k = abs(A[r, c]), r
        piv[c] = k
        if best == 0.0:
            return False
        if k != c:
            for j in range(n):
                A[c, j], A[k, j] = A[k, j], A[c, j]
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            f = A[r, c] * inv
            A[r, c] = f
            if f != 0.0:
                for j in range(c + 1, n):
                    A[r, j] -= f * A[c, j]
    return True


@njit(cache=True)
def _lu_solve(A, piv, X, n, m):
    """X ← A⁻¹ X with the factors of ``_lu`` (in place)."""
    for c in range(n):          # the row swaps first (the factors hold the final row order) ...
        k = piv[c]
        if k != c:
            for j in range(m):
                X[c, j], X[k, j] = X[k, j], X[c, j]
    for c in range(n):          # ... then L (unit diagonal), then U
        for r in range(c + 1, n):
            f = A[r, c]
            if f != 0.0:
                for j in range(m):
                    X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        inv = 1.0 / A[c, c]
        for j in range(m):
            acc = X[c, j]
            for k in range(c + 1, n):
                acc -= A[c, k] * X[k, j]
            X[c, j] = acc * inv


@njit(cache=True)
def solve3(M, b, out):
    """out ← M⁻¹ b for a 3×3 M (Gaussian elimination with partial pivoting, no allocation)."""
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], \
        M[2, 0], M[2, 1], M[2, 2]
    b0, b1, b2 = b[0], b[1], b[2]
    # pivot column 0
    if abs(a10) > abs(a00) and abs(a10) >= abs(a20):
        a00, a01, a02, a10, a11, a12, b0, b1 = a10, a11, a12, a00, a01, a02, b1, b0
    elif abs(a20) > abs(a00):
        a00, a01, a02, a20, a21, a22, b0, b2 = a20, a21, a22, a00, a01, a02, b2, b0
    f1, f2 = a10 / a00, a20 / a00
    a11 -= f1 * a01
    a12 -= f1 * a02
    b1 -= f1 * b0
    a21 -= f2 * a01
    a22 -= f2 * a02
    b2 -= f2 * b0
    if abs(a21) > abs(a11):
        a11, a12, a21, a22, b1, b2 = a21, a22, a11, a12, b2, b1
    f = a21 / a11
    a22 -= f * a12
    b2 -= f * b1
    x2 = b2 / a22
    x1 = (b1 - a12 * x2) / a11
    out[0] = (b0 - a01 * x1 - a02 * x2) / a00
    out[1] = x1
    out[2] = x2


@njit(cache=True)
def terms(p, model, q, dq, ws):
    """Fill ws with M̄, C̄, ḡ, R (and P) at (q, q̇); returns (ok, cond_active, cond_passive).

    The same quantities as ``compiled.kernel`` (see there and reduced.mixed_terms).
    """
    Mb, Cb, gb, Rm, dR, Az, X, piv, C, dBb, ddBb, ua, ub, uaa, uab, ubb, a, b, P, dP, G, dG, cs = ws
    rus = p[0] > 0.5
    R, r, L1, L = p[1], p[2], p[3], p[4]
    m1, m2, mp, g = p[5], p[6], p[7], p[8]
    for i in range(3):
        ca, sa = cs[0, i], cs[1, i]
        if rus:
            c, s = math.cos(q[i]), math.sin(q[i])
            bx, bz, dbx, dbz, ddbx, ddbz = R + L1 * c, -L1 * s, -L1 * s, -L1 * c, -L1 * c, L1 * s
        else:
            bx, bz, dbx, dbz, ddbx, ddbz = R, -q[i], 0.0, -1.0, 0.0, 0.0
        C[i, 0], C[i, 1], C[i, 2] = ca * (bx - r), sa * (bx - r), bz
        dBb[i, 0], dBb[i, 1], dBb[i, 2] = ca * dbx, sa * dbx, dbz
        ddBb[i, 0], ddBb[i, 1], ddBb[i, 2] = ca * ddbx, sa * ddbx, ddbz
    # three-sphere intersection (equal radii L), the working branch below the centres' plane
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
    if h2 < 0.0:
        return False, np.inf, np.inf
    sg = (-1.0 if ez2 > 0 else 1.0) * math.sqrt(h2)
    P[0] = C[0, 0] + x * ex0 + y * ey0 + sg * ez0
    P[1] = C[0, 1] + x * ex1 + y * ey1 + sg * ez1
    P[2] = C[0, 2] + x * ex2 + y * ey2 + sg * ez2
    cact, cpas = _conditioning(P, C, dBb, cs, L, G)
    Mb[:, :] = 0.0
    Cb[:, :] = 0.0
    gb[:] = 0.0
    if model == 1:
        _model1(p, rus, L, m1, m2, mp, g, q, dq, ws)
    else:
        _model2(p, rus, m1, m2, mp, g, dq, ws)
    return True, cact, cpas


@njit(cache=True)
def _model1(p, rus, L, m1, m2, mp, g, q, dq, ws):
    Mb, Cb, gb, Rm, dR, Az, X, piv, C, dBb, ddBb, ua, ub, uaa, uab, ubb, a, b, P, dP, G, dG, cs = ws
    for i in range(3):
        ca, sa = cs[0, i], cs[1, i]
        w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
        u0, u1, u2 = (ca * w0 + sa * w1) / L, (-sa * w0 + ca * w1) / L, w2 / L
        a[i] = math.atan2(-u2, u0)
        b[i] = math.asin(min(1.0, max(-1.0, u1)))
        cA, sA, cB, sB = math.cos(a[i]), math.sin(a[i]), math.cos(b[i]), math.sin(b[i])
        _rot(ua, i, ca, sa, -sA * cB, 0.0, -cA * cB)
        _rot(ub, i, ca, sa, -cA * sB, cB, sA * sB)
        _rot(uaa, i, ca, sa, -cA * cB, 0.0, sA * cB)
        _rot(uab, i, ca, sa, sA * sB, 0.0, cA * sB)
        _rot(ubb, i, ca, sa, -cA * cB, -sB, sA * cB)
    # Φ_z (9×9, columns a1..a3, b1..b3, P) and −Φ_a (9×3) as the right-hand side
    Az[:, :] = 0.0
    X[:, :] = 0.0
    for i in range(3):
        for k in range(3):
            row = 3 * i + k
            X[row, i] = dBb[i, k]
            Az[row, i] = -L * ua[i, k]
            Az[row, 3 + i] = -L * ub[i, k]
            Az[row, 6 + k] = 1.0
    if not _lu(Az, piv, 9):
        return
    _lu_solve(Az, piv, X, 9, 3)
    Rm[:, :] = 0.0
    for i in range(3):
        Rm[i, i] = 1.0
    for row in range(9):
        for c in range(3):
            Rm[3 + row, c] = X[row, c]
    da0, da1, da2 = _mv3r(Rm, 3, dq)
    db0, db1, db2 = _mv3r(Rm, 6, dq)
    dA = (da0, da1, da2)
    dBt = (db0, db1, db2)
    # Ṙ: −Φ_z⁻¹ (Φ̇_s R)
    for i in range(3):
        dai, dbi = dA[i], dBt[i]
        for k in range(3):
            row = 3 * i + k
            c_q = -ddBb[i, k] * dq[i]
            c_a = -L * (uaa[i, k] * dai + uab[i, k] * dbi)
            c_b = -L * (uab[i, k] * dai + ubb[i, k] * dbi)
            for c in range(3):
                X[row, c] = -(c_q * Rm[i, c] + c_a * Rm[3 + i, c] + c_b * Rm[6 + i, c])
    _lu_solve(Az, piv, X, 9, 3)
    dR[:, :] = 0.0
    for row in range(9):
        for c in range(3):
            dR[3 + row, c] = X[row, c]
    hL = 0.5 * L
    f = 0.5 if rus else 1.0
    I1yy = p[12 + 4]
    I2 = p[21:30].reshape(3, 3)
    for i in range(3):
        dai, dbi = dA[i], dBt[i]
        _acc_point(Mb, Cb, gb, m1, g, f, dBb[i], ddBb[i], dq[i], i)
        if rus:
            Mb[i, i] += I1yy
        for k in range(3):
            for jj in range(3):
                G[k, jj] = dBb[i, k] * Rm[i, jj] + hL * (ua[i, k] * Rm[3 + i, jj] + ub[i, k] * Rm[6 + i, jj])
                dG[k, jj] = (ddBb[i, k] * dq[i] * Rm[i, jj]
                             + hL * ((uaa[i, k] * dai + uab[i, k] * dbi) * Rm[3 + i, jj]
                                     + (uab[i, k] * dai + ubb[i, k] * dbi) * Rm[6 + i, jj]
                                     + ua[i, k] * dR[3 + i, jj] + ub[i, k] * dR[6 + i, jj]))
        _acc_trans(Mb, Cb, gb, m2, g, G, dG)
        sb, cb = math.sin(b[i]), math.cos(b[i])
        for jj in range(3):
            G[0, jj] = sb * Rm[3 + i, jj]
            G[1, jj] = cb * Rm[3 + i, jj]
            G[2, jj] = Rm[6 + i, jj]
            dG[0, jj] = cb * dbi * Rm[3 + i, jj] + sb * dR[3 + i, jj]
            dG[1, jj] = -sb * dbi * Rm[3 + i, jj] + cb * dR[3 + i, jj]
            dG[2, jj] = dR[6 + i, jj]
        _acc_rot(Mb, Cb, I2, G, dG, dq)
    _acc_trans(Mb, Cb, gb, mp, g, Rm[9:12], dR[9:12])


@njit(cache=True)
def _model2(p, rus, m1, m2, mp, g, dq, ws):
    """s = [q, P]: f_i = L² − |w_i|², Φ_P = −2W (as compiled.kernel's model-2 branch)."""
    Mb, Cb, gb, Rm, dR, Az, X, piv, C, dBb, ddBb, ua, ub, uaa, uab, ubb, a, b, P, dP, G, dG, cs = ws
    # Φ_P = −2 W (3×3) and Φ_q = diag(2 w_i·B'_i): R_P = −Φ_P⁻¹ Φ_q
    for i in range(3):
        for k in range(3):
            Az[i, k] = -2.0 * (P[k] - C[i, k])
            X[i, k] = 0.0
        X[i, i] = -2.0 * ((P[0] - C[i, 0]) * dBb[i, 0] + (P[1] - C[i, 1]) * dBb[i, 1] + (P[2] - C[i, 2]) * dBb[i, 2])
    if not _lu(Az, piv, 3):
        return
    _lu_solve(Az, piv, X, 3, 3)
    Rm[:, :] = 0.0
    for i in range(3):
        Rm[i, i] = 1.0
        for c in range(3):
            Rm[3 + i, c] = X[i, c]
    for k in range(3):
        dP[k] = Rm[3 + k, 0] * dq[0] + Rm[3 + k, 1] * dq[1] + Rm[3 + k, 2] * dq[2]
    for i in range(3):
        w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
        dw0, dw1, dw2 = dP[0] - dBb[i, 0] * dq[i], dP[1] - dBb[i, 1] * dq[i], dP[2] - dBb[i, 2] * dq[i]
        phq = 2.0 * (dw0 * dBb[i, 0] + dw1 * dBb[i, 1] + dw2 * dBb[i, 2]
                     + (w0 * ddBb[i, 0] + w1 * ddBb[i, 1] + w2 * ddBb[i, 2]) * dq[i])
        dwv = (dw0, dw1, dw2)
        for c in range(3):
            acc = phq * Rm[i, c]
            for k in range(3):
                acc += -2.0 * dwv[k] * Rm[3 + k, c]
            X[i, c] = -acc
    _lu_solve(Az, piv, X, 3, 3)
    dR[:, :] = 0.0
    for i in range(3):
        for c in range(3):
            dR[3 + i, c] = X[i, c]
    f = 0.5 if rus else 1.0
    for i in range(3):
        _acc_point(Mb, Cb, gb, m1, g, f, dBb[i], ddBb[i], dq[i], i)
        _acc_point(Mb, Cb, gb, 0.5 * m2, g, 1.0, dBb[i], ddBb[i], dq[i], i)
        if rus:
            Mb[i, i] += p[12 + 4]
    _acc_trans(Mb, Cb, gb, mp + 1.5 * m2, g, Rm[3:6], dR[3:6])


@njit(cache=True)
def _rot(out, i, ca, sa, vx, vy, vz):
    out[i, 0] = ca * vx - sa * vy
    out[i, 1] = sa * vx + ca * vy
    out[i, 2] = vz


@njit(cache=True)
def _mv3r(A, r0, x):
    return (A[r0, 0] * x[0] + A[r0, 1] * x[1] + A[r0, 2] * x[2],
            A[r0 + 1, 0] * x[0] + A[r0 + 1, 1] * x[1] + A[r0 + 1, 2] * x[2],
            A[r0 + 2, 0] * x[0] + A[r0 + 2, 1] * x[1] + A[r0 + 2, 2] * x[2])


@njit(cache=True)
def _conditioning(P, C, dBb, cs, L, U):
    """As compiled._conditioning (U: a 3×3 scratch array)."""
    ca_max = 1.0
    rep = 1.0
    for i in range(3):
        w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
        nw = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        den = abs(w0 * dBb[i, 0] + w1 * dBb[i, 1] + w2 * dBb[i, 2])
        num = nw * math.sqrt(dBb[i, 0] ** 2 + dBb[i, 1] ** 2 + dBb[i, 2] ** 2)
        ca_max = max(ca_max, num / den if den > 0 else np.inf)
        U[i, 0], U[i, 1], U[i, 2] = w0 / nw, w1 / nw, w2 / nw
        uy = (-cs[1, i] * w0 + cs[0, i] * w1) / L
        cb = math.sqrt(max(0.0, 1.0 - uy * uy))
        rep = max(rep, 1.0 / cb if cb > 0 else np.inf)
    g00 = U[0, 0] ** 2 + U[0, 1] ** 2 + U[0, 2] ** 2
    g11 = U[1, 0] ** 2 + U[1, 1] ** 2 + U[1, 2] ** 2
    g22 = U[2, 0] ** 2 + U[2, 1] ** 2 + U[2, 2] ** 2
    g01 = U[0, 0] * U[1, 0] + U[0, 1] * U[1, 1] + U[0, 2] * U[1, 2]
    g02 = U[0, 0] * U[2, 0] + U[0, 1] * U[2, 1] + U[0, 2] * U[2, 2]
    g12 = U[1, 0] * U[2, 0] + U[1, 1] * U[2, 1] + U[1, 2] * U[2, 2]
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
def _qdd(ws, dq, tau, scale, dvec, fric, vc, rhs, M, out):
    """out ← q̈ = (s M̄)⁻¹ (τ − s (C̄ q̇ + ḡ) − Rᵀ d − b q̇ − f_c tanh(q̇ / v_c)) (4.12), from ws's terms."""
    Mb, Cb, gb, Rm = ws[0], ws[1], ws[2], ws[3]
    for i in range(3):
        acc = tau[i] - scale * (Cb[i, 0] * dq[0] + Cb[i, 1] * dq[1] + Cb[i, 2] * dq[2] + gb[i])
        for j in range(12):
            acc -= Rm[j, i] * dvec[j]
        acc -= fric[i] * dq[i] + fric[3 + i] * math.tanh(dq[i] / vc)
        rhs[i] = acc
        for j in range(3):
            M[i, j] = scale * Mb[i, j]
    solve3(M, rhs, out)


@njit(cache=True)
def _dist(amp, t, dvec):
    s, c = math.sin(20.0 * t), math.cos(20.0 * t)
    for j in range(6):
        dvec[2 * j] = amp * s
        dvec[2 * j + 1] = amp * c


@njit(cache=True)
def _law(code, g, W, I, ws, q, dq, qd, dqd, ddqd, dt, u):
    """u ← τ of one robot from the design terms in ws (PID integral I and RBF weights W updated in place)."""
    M, C, gv = ws[0], ws[1], ws[2]
    e0, e1, e2 = q[0] - qd[0], q[1] - qd[1], q[2] - qd[2]
    e = (e0, e1, e2)
    de = (dq[0] - dqd[0], dq[1] - dqd[1], dq[2] - dqd[2])
    if code <= 1:                                           # PD (4.18) / PID (4.26)
        if code == 1:
            for i in range(3):
                I[i] += e[i] * dt
        a = (ddqd[0] - g[3] * de[0] - g[0] * e[0] - g[6] * I[0] * (code == 1),
             ddqd[1] - g[4] * de[1] - g[1] * e[1] - g[7] * I[1] * (code == 1),
             ddqd[2] - g[5] * de[2] - g[2] * e[2] - g[8] * I[2] * (code == 1))
        for i in range(3):
            u[i] = (M[i, 0] * a[0] + M[i, 1] * a[1] + M[i, 2] * a[2]
                    + C[i, 0] * dq[0] + C[i, 1] * dq[1] + C[i, 2] * dq[2] + gv[i])
        return
    o = 6 if code == 2 else 3                               # Λ's offset in g
    v = (de[0] + g[o] * e[0], de[1] + g[o + 1] * e[1], de[2] + g[o + 2] * e[2])
    a = (ddqd[0] - g[o] * de[0], ddqd[1] - g[o + 1] * de[1], ddqd[2] - g[o + 2] * de[2])
    b = (dqd[0] - g[o] * e[0], dqd[1] - g[o + 1] * e[1], dqd[2] - g[o + 2] * e[2])
    for i in range(3):
        u[i] = (M[i, 0] * a[0] + M[i, 1] * a[1] + M[i, 2] * a[2]
                + C[i, 0] * b[0] + C[i, 1] * b[1] + C[i, 2] * b[2] + gv[i])
    if code == 2:                                           # SMC (4.45)
        for i in range(3):
            sw = (1.0 if v[i] > 0 else (-1.0 if v[i] < 0 else 0.0)) if g[9] > 0.5 else (2.0 / math.pi) * math.atan(v[i])
            u[i] = u[i] - g[i] * v[i] - g[3 + i] * sw
        return
    sig = (math.exp(-((v[0] - g[9]) ** 2) / g[6] ** 2), math.exp(-((v[1] - g[10]) ** 2) / g[7] ** 2),
           math.exp(-((v[2] - g[11]) ** 2) / g[8] ** 2))   # RBF-SMC (4.58)–(4.63)
    for i in range(3):
        ws_ = W[i, 0] * sig[0] + W[i, 1] * sig[1] + W[i, 2] * sig[2]
        u[i] = u[i] - g[i] * v[i] - g[13] * (2.0 / math.pi) * math.atan(v[i]) + (1.0 + g[12]) * ws_
    for i in range(3):
        for j in range(3):
            W[i, j] -= g[12] * dt * v[i] * sig[j]


@njit(cache=True)
def run(pn, pp, dm, ctrl, G, par, fric, noise, t, qd, dqd, ddqd, Pd, q0, lim, h,
         record, Q, DQ, TAU, X, out):
    N = pp.shape[0]
    n = t.shape[0]
    d1, d2, d3 = np.zeros(12), np.zeros(12), np.zeros(12)
    wsp, wsd = workspace(), workspace()
    q, dq, qn, dqn = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    qprev, dqprev, qm, dqm = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    qs, dqs = np.zeros(3), np.zeros(3)
    k1, k2, k3, k4 = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    tau, u, rhs, Ms = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros((3, 3))
    I, W = np.zeros(3), np.zeros((3, 3))
    P = wsp[18]
    for r in range(N):
        p = pp[r]
        set_angles(p, wsp)
        set_angles(pn, wsd)
        scale, amp, tl, delay = par[r, 0], par[r, 1], par[r, 2], par[r, 3] > 0.5
        fr = fric[r]
        vc = lim[5]
        for i in range(3):
            q[i], dq[i], I[i] = q0[i], 0.0, 0.0
            qprev[i], dqprev[i] = q0[i], 0.0
            for j in range(3):
                W[i, j] = 0.0
        emax, esq, ecount, tmax, cmax = 0.0, 0.0, 0, 0.0, 0.0
        why = 0
        kdiv = -1
        ok, ca, cp = terms(p, 1, q, dq, wsp)
        worst = max(ca, cp)
        for k in range(n):
            # (q, dq) is the state at t[k]; wsp holds its plant terms (RK4's first stage) and P
            if not (ok and worst <= lim[2]):
                why, kdiv = 3, k
                break
            err = math.sqrt((P[0] - Pd[k, 0]) ** 2 + (P[1] - Pd[k, 1]) ** 2 + (P[2] - Pd[k, 2]) ** 2)
            if t[k] >= lim[3]:
                emax = max(emax, err)
                esq += err * err
                ecount += 1
            if err > lim[4]:
                why, kdiv = 5, k
                break
            kk = k - 1 if (delay and k > 0) else k
            for i in range(3):
                if delay and k > 0:
                    qm[i], dqm[i] = qprev[i] + noise[r, kk, i], dqprev[i] + noise[r, kk, 3 + i]
                else:
                    qm[i], dqm[i] = q[i] + noise[r, kk, i], dq[i] + noise[r, kk, 3 + i]
            okc, ca, cp = terms(pn, dm[r], qm, dqm, wsd)
            if not (okc and ca <= lim[0] and cp <= lim[1]):
                why, kdiv = 1, k
                break
            dtc = 0.0 if k == 0 else t[k] - t[k - 1]
            _law(ctrl[r], G[r], W, I, wsd, qm, dqm, qd[k], dqd[k], ddqd[k], dtc, u)
            if not math.isfinite(u[0] + u[1] + u[2]):
                why, kdiv = 2, k
                break
            for i in range(3):
                if t[k] >= lim[3]:
                    cmax = max(cmax, abs(u[i]))
                tau[i] = min(max(u[i], -tl), tl)
                tmax = max(tmax, abs(tau[i]))
            if record:
                for i in range(3):
                    Q[r, k, i], DQ[r, k, i], TAU[r, k, i], X[r, k, i] = q[i], dq[i], tau[i], P[i]
            if k + 1 == n:
                break
            for i in range(3):
                qprev[i], dqprev[i] = q[i], dq[i]
            # RK4 as Plant.step: τ held, the disturbance at t, t + h/2, t + h
            tk = t[k]
            _dist(amp, tk, d1)
            _dist(amp, tk + 0.5 * h, d2)
            _dist(amp, tk + h, d3)
            _qdd(wsp, dq, tau, scale, d1, fr, vc, rhs, Ms, k1)
            for i in range(3):
                qs[i], dqs[i] = q[i] + 0.5 * h * dq[i], dq[i] + 0.5 * h * k1[i]
            o2, ca, cp = terms(p, 1, qs, dqs, wsp)
            worst = max(ca, cp)
            _qdd(wsp, dqs, tau, scale, d2, fr, vc, rhs, Ms, k2)
            for i in range(3):
                qn[i], dqn[i] = dqs[i], 0.0            # keep k2q = dqs
                qs[i], dqs[i] = q[i] + 0.5 * h * qn[i], dq[i] + 0.5 * h * k2[i]
            o3, ca, cp = terms(p, 1, qs, dqs, wsp)
            worst = max(worst, max(ca, cp))
            _qdd(wsp, dqs, tau, scale, d2, fr, vc, rhs, Ms, k3)
            for i in range(3):
                dqn[i] = dqs[i]                        # k3q
                qs[i], dqs[i] = q[i] + h * dqn[i], dq[i] + h * k3[i]
            o4, ca, cp = terms(p, 1, qs, dqs, wsp)
            worst = max(worst, max(ca, cp))
            _qdd(wsp, dqs, tau, scale, d3, fr, vc, rhs, Ms, k4)
            fin = 0.0
            for i in range(3):
                # k1q = dq, k2q = qn, k3q = dqn, k4q = dqs
                qnew = q[i] + h / 6.0 * (dq[i] + 2.0 * qn[i] + 2.0 * dqn[i] + dqs[i])
                dqnew = dq[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                q[i], dq[i] = qnew, dqnew
                fin += qnew + dqnew
            if not math.isfinite(fin):
                why, kdiv = 4, k + 1
                break
            ok1, ca, cp = terms(p, 1, q, dq, wsp)
            worst = max(worst, max(ca, cp))
            ok = ok1 and o2 and o3 and o4
        out[r, 0] = emax
        out[r, 1] = math.sqrt(esq / ecount) if ecount > 0 else 0.0
        out[r, 2] = tmax
        out[r, 3] = cmax
        out[r, 4] = 1.0 if kdiv >= 0 else 0.0
        out[r, 5] = t[kdiv] if kdiv >= 0 else 0.0
        out[r, 6] = why
