"""The mixed-coordinate ODE of ONE state in compiled code (numba), written once for every compiled route.

The plant integrates and the controllers evaluate M̄, C̄, ḡ (4.11) once per
stage and tick; with numpy each evaluation costs ~0.5 ms of call overhead on
3×3 arrays.  ``terms`` computes the same quantities for one state into a
workspace made once (``workspace``), allocation-free, from the same
definitions as the numpy reference (``kinematics``, ``model1``/``model2``
bodies, ``reduced.mixed_matrices``):

    closed-form FK (``kinematics.compiled.sphere_fk``) → rod angles → Φ_s
    (2.18)/(2.49) → R = [E; −Φ_z⁻¹Φ_a] (3.24), ṡ = R q̇ (4.8) →
    Ṙ = [0; −Φ_z⁻¹ Φ̇_s R] (one LU of Φ_z for both) → body Jacobians J (as
    model1/model2.bodies), then with G = J R and Ġ = J̇ R + J Ṙ per body:
    M̄ = Σ m GᵀG + G_ωᵀ I G_ω,  C̄ = Σ m GᵀĠ + G_ωᵀ(I Ġ_ω − [Iω]× G_ω),  ḡ = Σ m g G_zᵀ,

which equals Rᵀ M R, Rᵀ(M Ṙ + C R), Rᵀ g.  On top of it, once:
``accelerate`` (q̈ of (4.12) with disturbance and joint friction) and
``rk4`` (one classical RK4 step that reuses the start state's terms).  Every
compiled route calls these: ``kernel``/``acceleration``/``rk4_step`` (one
state from Python: the plant's and the controllers' backend),
``sim.compiled_loop`` (one robot, many ticks) and ``sim.batch_kernel`` (N
robots).  The tests check them against the numpy routes to rounding.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import HAVE_NUMBA, njit  # noqa: F401  (HAVE_NUMBA re-exported for the benches)
from ..kinematics import compiled as kc
from ..kinematics.compiled import (ACTUATOR_CURVE, ELBOW_CURVE, N_PACKED, conditioning, curve_point,  # noqa: F401
                                   leg_ik_curve, leg_vectors, pack, packed, sphere_fk, to_base)

# the workspace of one evaluation (``workspace()``), by index
(W_MB, W_CB, W_GB, W_RM, W_DR, W_AZ, W_X, W_PIV, W_C, W_DBB, W_DDBB, W_DCA, W_DDCA, W_UA, W_UB, W_UAA, W_UAB,
 W_UBB, W_P, W_DP, W_G, W_DG, W_DAB, W_RK, W_MS, W_RHS, W_H, W_SCB, W_V) = range(29)


@njit(cache=True)
def workspace():
    """Scratch arrays of one evaluation (made once per robot and reused every stage)."""
    return (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3),            # M̄, C̄, ḡ
            np.zeros((12, 3)), np.zeros((12, 3)),                       # R, Ṙ (model 2: the first 6 rows)
            np.zeros((9, 9)), np.zeros((9, 3)), np.zeros(9, np.int64),  # Φ_z (LU), right-hand sides, pivots
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),       # sphere centres C, B', B'' (base)
            np.zeros((3, 3)), np.zeros((3, 3)),                         # actuator CoM c', c'' (base)
            np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)),  # u_a .. u_bb
            np.zeros(3), np.zeros(3),                                   # P, Ṗ
            np.zeros((3, 3)), np.zeros((3, 3)),                         # G, Ġ of one body
            np.zeros((2, 3)), np.zeros((8, 3)),                         # ȧ, ḃ; the RK4 stage vectors
            np.zeros((3, 3)), np.zeros(3),                              # s M̄ and the right-hand side of (4.12)
            np.zeros(3), np.zeros((2, 3)),                              # C̄ q̇; sin b_i, cos b_i
            np.zeros(3))                                                # (unused since the velocity product
                                                                        # passes scalars; kept: the indices stay)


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
        if not best > 0.0:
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
def _acc_trans(Mb, Cb, gb, m, g, G, dG, r0):
    """M̄ += m GᵀG, C̄ += m GᵀĠ, ḡ += m g G_z (a translating body; in place); G, Ġ = rows r0..r0+2 of G, dG.

    (Rows of the arrays given, not views of them: a view costs a reference count each time.)
    """
    for a in range(3):
        gb[a] += m * g * G[r0 + 2, a]
        for c in range(3):
            sm, sc = 0.0, 0.0
            for k in range(3):
                sm += G[r0 + k, a] * G[r0 + k, c]
                sc += G[r0 + k, a] * dG[r0 + k, c]
            Mb[a, c] += m * sm
            Cb[a, c] += m * sc


@njit(cache=True)
def _acc_point(Mb, Cb, gb, m, g, dB, ddB, dqi, i):
    """A point moving with joint i only (velocity B' q̇_i = row i of dB times q̇_i): G = B' e_iᵀ, Ġ = B'' q̇_i e_iᵀ."""
    Mb[i, i] += m * (dB[i, 0] * dB[i, 0] + dB[i, 1] * dB[i, 1] + dB[i, 2] * dB[i, 2])
    Cb[i, i] += m * (dB[i, 0] * ddB[i, 0] + dB[i, 1] * ddB[i, 1] + dB[i, 2] * ddB[i, 2]) * dqi
    gb[i] += m * g * dB[i, 2]


@njit(cache=True)
def _spin(I, G, dq):
    """ω = G q̇ and I ω of a rotating body (body frame)."""
    w0 = G[0, 0] * dq[0] + G[0, 1] * dq[1] + G[0, 2] * dq[2]
    w1 = G[1, 0] * dq[0] + G[1, 1] * dq[1] + G[1, 2] * dq[2]
    w2 = G[2, 0] * dq[0] + G[2, 1] * dq[1] + G[2, 2] * dq[2]
    v0 = I[0, 0] * w0 + I[0, 1] * w1 + I[0, 2] * w2
    v1 = I[1, 0] * w0 + I[1, 1] * w1 + I[1, 2] * w2
    v2 = I[2, 0] * w0 + I[2, 1] * w1 + I[2, 2] * w2
    return w0, w1, w2, v0, v1, v2


@njit(cache=True)
def _acc_rot(Mb, Cb, I, G, dG, dq):
    """M̄ += GᵀIG, C̄ += Gᵀ(I Ġ − [Iω]× G) with ω = G q̇ (body frame, in place)."""
    w0, w1, w2, v0, v1, v2 = _spin(I, G, dq)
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
def terms(p, model, q, dq, ws, full):
    """Fill ws with M̄, C̄, ḡ, C̄ q̇, R, Ṙ (and P, the rod angles) at (q, q̇); returns (ok, cond_active, cond_passive).

    full=False: C̄ q̇ without C̄ and Ṙ (model 1; what the plant's RK4 stages need): from
    s̈₀ = Ṙ q̇ = −Φ_z⁻¹ Φ̇_s ṡ and per body Ġ q̇ = J̇ ṡ + J s̈₀, a third cheaper.  ok is False where
    FK has no solution or Φ_z is singular (ws then holds no usable terms); the conditioning
    measures are those of ``kinematics.conditioning`` (max over legs for the active one).
    """
    leg_vectors(p, q, ws[W_C], ws[W_DBB], ws[W_DDBB], ws[W_DCA], ws[W_DDCA])
    if not sphere_fk(ws[W_C], p[kc.L2], ws[W_P]):
        return False, np.inf, np.inf
    cact, cpas = conditioning(p, ws[W_P], ws[W_C], ws[W_DBB])
    Mb, Cb, gb, hv = ws[W_MB], ws[W_CB], ws[W_GB], ws[W_H]
    Mb[:, :] = 0.0
    Cb[:, :] = 0.0
    gb[:] = 0.0
    hv[:] = 0.0
    full = full or model == 2                # model 2's C̄ is cheap: always the matrix
    ok = _model1(p, q, dq, ws, full) if model == 1 else _model2(p, dq, ws)
    if ok and full:
        for i in range(3):
            hv[i] = Cb[i, 0] * dq[0] + Cb[i, 1] * dq[1] + Cb[i, 2] * dq[2]
    return ok, cact, cpas


@njit(cache=True, inline="always")
def _rod_direction(p, ws, i):
    """u = A_z(α_i)ᵀ(P − C_i)/L2 = (cos a cos b, sin b, −sin a cos b) of leg i, leg frame (kinematics.passive_angles)."""
    L = p[kc.L2]
    P, C = ws[W_P], ws[W_C]
    ca, sa = p[kc.COS_ALPHA + i], p[kc.SIN_ALPHA + i]
    w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
    return (ca * w0 + sa * w1) / L, (-sa * w0 + ca * w1) / L, w2 / L


@njit(cache=True, inline="always")
def _rod_angles(p, ws):
    """sin/cos of the rod angles a_i, b_i from u (no atan2/asin: the dynamics need only these) and u's
    partials ∂u/∂a, ∂u/∂b, ∂²u (kinematics.rod_direction), base frame; the angles: ``coordinates``."""
    scb = ws[W_SCB]
    for i in range(3):
        u0, u1, u2 = _rod_direction(p, ws, i)
        rho = math.sqrt(u0 * u0 + u2 * u2)           # cos b (b ∈ [−π/2, π/2])
        cA, sA, cB, sB = u0 / rho, -u2 / rho, rho, min(1.0, max(-1.0, u1))
        scb[0, i], scb[1, i] = sB, cB
        # ∂u/∂a, ∂u/∂b and the second partials (kinematics.rod_direction)
        to_base(p, i, -sA * cB, 0.0, -cA * cB, ws[W_UA], i)
        to_base(p, i, -cA * sB, cB, sA * sB, ws[W_UB], i)
        to_base(p, i, -cA * cB, 0.0, sA * cB, ws[W_UAA], i)
        to_base(p, i, sA * sB, 0.0, cA * sB, ws[W_UAB], i)
        to_base(p, i, -cA * cB, -sB, sA * cB, ws[W_UBB], i)


@njit(cache=True, inline="always")
def _model1(p, q, dq, ws, full):
    """Model 1 (12 coordinates, rods rigid): R, Ṙ from Φ_s of (2.18), then the bodies of model1.bodies."""
    L = p[kc.L2]
    _rod_angles(p, ws)
    Rm, dR, X = ws[W_RM], ws[W_DR], ws[W_X]
    dBb, ddBb, uaa, uab, ubb = ws[W_DBB], ws[W_DDBB], ws[W_UAA], ws[W_UAB], ws[W_UBB]
    X[:, :] = 0.0                           # −Φ_a (9×3): R's dependent rows are Φ_z⁻¹ of it
    for i in range(3):
        for k in range(3):
            X[3 * i + k, i] = dBb[i, k]
    if not _rods_solve(p, ws, X, 3):
        return False
    Rm[:, :] = 0.0
    for i in range(3):
        Rm[i, i] = 1.0
    for row in range(9):
        for c in range(3):
            Rm[3 + row, c] = X[row, c]
    da, db = ws[W_DAB][0], ws[W_DAB][1]
    for i in range(3):
        da[i] = Rm[3 + i, 0] * dq[0] + Rm[3 + i, 1] * dq[1] + Rm[3 + i, 2] * dq[2]
        db[i] = Rm[6 + i, 0] * dq[0] + Rm[6 + i, 1] * dq[1] + Rm[6 + i, 2] * dq[2]
    if not full:
        _velocity_product1(p, dq, da, db, ws)
        return True
    # Ṙ = −Φ_z⁻¹ (Φ̇_s R)
    for i in range(3):
        for k in range(3):
            row = 3 * i + k
            c_q = -ddBb[i, k] * dq[i]
            c_a = -L * (uaa[i, k] * da[i] + uab[i, k] * db[i])
            c_b = -L * (uab[i, k] * da[i] + ubb[i, k] * db[i])
            for c in range(3):
                X[row, c] = -(c_q * Rm[i, c] + c_a * Rm[3 + i, c] + c_b * Rm[6 + i, c])
    _rods_solve(p, ws, X, 3)
    dR[:, :] = 0.0
    for row in range(9):
        for c in range(3):
            dR[3 + row, c] = X[row, c]
    _bodies1(p, dq, da, db, ws)
    return True


@njit(cache=True, inline="always")
def _rods_solve(p, ws, X, m):
    """X ← Φ_z⁻¹ X (m columns) for model 1's Φ_z: unknowns [a_i, b_i, P], rows of leg i P − L2(u_a a_i + u_b b_i).

    The closed form of its block structure, instead of a 9×9 LU: u_i ⟂ u_a, u_b gives u_i·P = u_i·x_i,
    a 3×3 system in the rod directions (rows u_i = (P − C_i)/L2, solved by cofactors), then
    a_i = u_a·(P − x_i)/(L2 cos² b_i) and b_i = u_b·(P − x_i)/L2 (u_a ⟂ u_b, |u_a| = cos b_i, |u_b| = 1).
    False where the rods are coplanar (det = 0) or a rod lies along its leg's y axis (cos b_i = 0).
    """
    L = p[kc.L2]
    P, C, ua, ub, scb = ws[W_P], ws[W_C], ws[W_UA], ws[W_UB], ws[W_SCB]
    a0, a1, a2 = (P[0] - C[0, 0]) / L, (P[1] - C[0, 1]) / L, (P[2] - C[0, 2]) / L
    b0, b1, b2 = (P[0] - C[1, 0]) / L, (P[1] - C[1, 1]) / L, (P[2] - C[1, 2]) / L
    c0, c1, c2 = (P[0] - C[2, 0]) / L, (P[1] - C[2, 1]) / L, (P[2] - C[2, 2]) / L
    bc0, bc1, bc2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0      # u_2 × u_3
    ca0, ca1, ca2 = c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0      # u_3 × u_1
    ab0, ab1, ab2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0      # u_1 × u_2
    det = a0 * bc0 + a1 * bc1 + a2 * bc2
    if det == 0.0 or scb[1, 0] == 0.0 or scb[1, 1] == 0.0 or scb[1, 2] == 0.0:
        return False
    for c in range(m):                      # all nine inputs read before the outputs overwrite them
        x00, x01, x02 = X[0, c], X[1, c], X[2, c]
        x10, x11, x12 = X[3, c], X[4, c], X[5, c]
        x20, x21, x22 = X[6, c], X[7, c], X[8, c]
        y0 = a0 * x00 + a1 * x01 + a2 * x02
        y1 = b0 * x10 + b1 * x11 + b2 * x12
        y2 = c0 * x20 + c1 * x21 + c2 * x22
        p0 = (y0 * bc0 + y1 * ca0 + y2 * ab0) / det
        p1 = (y0 * bc1 + y1 * ca1 + y2 * ab1) / det
        p2 = (y0 * bc2 + y1 * ca2 + y2 * ab2) / det
        X[6, c], X[7, c], X[8, c] = p0, p1, p2
        _rod_rates(ua, ub, scb, L, 0, p0 - x00, p1 - x01, p2 - x02, X, c)
        _rod_rates(ua, ub, scb, L, 1, p0 - x10, p1 - x11, p2 - x12, X, c)
        _rod_rates(ua, ub, scb, L, 2, p0 - x20, p1 - x21, p2 - x22, X, c)
    return True


@njit(cache=True)
def _rod_rates(ua, ub, scb, L, i, d0, d1, d2, X, c):
    """Rows a_i, b_i of ``_rods_solve``'s column c from d = P − x_i."""
    cb = scb[1, i]
    X[i, c] = (ua[i, 0] * d0 + ua[i, 1] * d1 + ua[i, 2] * d2) / (L * cb * cb)
    X[3 + i, c] = (ub[i, 0] * d0 + ub[i, 1] * d1 + ub[i, 2] * d2) / L


@njit(cache=True, inline="always")
def _bodies1(p, dq, da, db, ws):
    """M̄, C̄, ḡ of model 1's bodies: actuators, rods (CoM B + L2/2 u, ω = (ȧ sb, ȧ cb, ḃ)), platform."""
    m1, m2, mp, g, hL = p[kc.M1], p[kc.M2], p[kc.MP], p[kc.GRAV], 0.5 * p[kc.L2]
    Mb, Cb, gb, Rm, dR, G, dG = ws[W_MB], ws[W_CB], ws[W_GB], ws[W_RM], ws[W_DR], ws[W_G], ws[W_DG]
    dBb, ddBb, ua, ub, uaa, uab, ubb = ws[W_DBB], ws[W_DDBB], ws[W_UA], ws[W_UB], ws[W_UAA], ws[W_UAB], ws[W_UBB]
    I2 = p[kc.I2_AT:kc.I2_AT + 9].reshape(3, 3)
    for i in range(3):
        _acc_point(Mb, Cb, gb, m1, g, ws[W_DCA], ws[W_DDCA], dq[i], i)
        Mb[i, i] += p[kc.SPIN]                 # actuator spin about its joint axis (ω = q̇ e)
        # the rod's CoM: the Jacobian columns are sparse, so G = J R and Ġ = J̇ R + J Ṙ written out
        for k in range(3):
            for j in range(3):
                G[k, j] = dBb[i, k] * Rm[i, j] + hL * (ua[i, k] * Rm[3 + i, j] + ub[i, k] * Rm[6 + i, j])
                dG[k, j] = (ddBb[i, k] * dq[i] * Rm[i, j]
                            + hL * ((uaa[i, k] * da[i] + uab[i, k] * db[i]) * Rm[3 + i, j]
                                    + (uab[i, k] * da[i] + ubb[i, k] * db[i]) * Rm[6 + i, j]
                                    + ua[i, k] * dR[3 + i, j] + ub[i, k] * dR[6 + i, j]))
        _acc_trans(Mb, Cb, gb, m2, g, G, dG, 0)
        sb, cb = ws[W_SCB][0, i], ws[W_SCB][1, i]
        for j in range(3):
            G[0, j] = sb * Rm[3 + i, j]
            G[1, j] = cb * Rm[3 + i, j]
            G[2, j] = Rm[6 + i, j]
            dG[0, j] = cb * db[i] * Rm[3 + i, j] + sb * dR[3 + i, j]
            dG[1, j] = -sb * db[i] * Rm[3 + i, j] + cb * dR[3 + i, j]
            dG[2, j] = dR[6 + i, j]
        _acc_rot(Mb, Cb, I2, G, dG, dq)
    _acc_trans(Mb, Cb, gb, mp, g, Rm, dR, 9)


@njit(cache=True, inline="always")
def _velocity_product1(p, dq, da, db, ws):
    """M̄, ḡ and C̄ q̇ of model 1 without Ṙ: s̈₀ = −Φ_z⁻¹ Φ̇_s ṡ, then per body m Gᵀ(Ġ q̇) and the Euler term.

    Each body's G (by columns) and Ġ q̇ are scalars passed on, not arrays: no array views or stores
    in the loop (each view costs a reference count; the values are the same).
    """
    L, m1, m2, mp, g, hL = p[kc.L2], p[kc.M1], p[kc.M2], p[kc.MP], p[kc.GRAV], 0.5 * p[kc.L2]
    Mb, gb, hv, Rm, X = ws[W_MB], ws[W_GB], ws[W_H], ws[W_RM], ws[W_X]
    dBb, ddBb, ua, ub, uaa, uab, ubb = ws[W_DBB], ws[W_DDBB], ws[W_UA], ws[W_UB], ws[W_UAA], ws[W_UAB], ws[W_UBB]
    dca, ddca, scb = ws[W_DCA], ws[W_DDCA], ws[W_SCB]
    for i in range(3):                      # Φ̇_s ṡ, leg i rows x, y, z (its columns q_i, a_i, b_i)
        for k in range(3):
            X[3 * i + k, 0] = (ddBb[i, k] * dq[i] * dq[i] + L * (uaa[i, k] * da[i] + uab[i, k] * db[i]) * da[i]
                               + L * (uab[i, k] * da[i] + ubb[i, k] * db[i]) * db[i])
    _rods_solve(p, ws, X, 1)                # column 0: s̈₀ of [a, b, P]
    for i in range(3):
        dda, ddb = X[i, 0], X[3 + i, 0]
        Mb[i, i] += m1 * (dca[i, 0] * dca[i, 0] + dca[i, 1] * dca[i, 1] + dca[i, 2] * dca[i, 2]) + p[kc.SPIN]
        hv[i] += m1 * (dca[i, 0] * ddca[i, 0] + dca[i, 1] * ddca[i, 1] + dca[i, 2] * ddca[i, 2]) * dq[i] * dq[i]
        gb[i] += m1 * g * dca[i, 2]
        # the rod's CoM B + L2/2 u: G = J R (column j: _rod_col) and Ġ q̇ = J̇ ṡ + J s̈₀
        v0 = _rod_acc(ddBb, ua, ub, uaa, uab, ubb, hL, dq, da, db, dda, ddb, i, 0)
        v1 = _rod_acc(ddBb, ua, ub, uaa, uab, ubb, hL, dq, da, db, dda, ddb, i, 1)
        v2 = _rod_acc(ddBb, ua, ub, uaa, uab, ubb, hL, dq, da, db, dda, ddb, i, 2)
        _trans_h(Mb, gb, hv, m2, g, _rod_col(dBb, ua, ub, Rm, hL, i, 0), _rod_col(dBb, ua, ub, Rm, hL, i, 1),
                 _rod_col(dBb, ua, ub, Rm, hL, i, 2), (v0, v1, v2))
        sb, cb = scb[0, i], scb[1, i]       # the rod's body-frame ω = (ȧ sb, ȧ cb, ḃ)
        _rot_h(Mb, hv, p, kc.I2_AT, (sb * Rm[3 + i, 0], cb * Rm[3 + i, 0], Rm[6 + i, 0]),
               (sb * Rm[3 + i, 1], cb * Rm[3 + i, 1], Rm[6 + i, 1]), (sb * Rm[3 + i, 2], cb * Rm[3 + i, 2], Rm[6 + i, 2]),
               (cb * db[i] * da[i] + sb * dda, -sb * db[i] * da[i] + cb * dda, ddb), dq)
    _trans_h(Mb, gb, hv, mp, g, (Rm[9, 0], Rm[10, 0], Rm[11, 0]), (Rm[9, 1], Rm[10, 1], Rm[11, 1]),
             (Rm[9, 2], Rm[10, 2], Rm[11, 2]), (X[6, 0], X[7, 0], X[8, 0]))


@njit(cache=True, inline="always")
def _rod_col(dBb, ua, ub, Rm, hL, i, j):
    """Column j of the rod CoM's G = J R of leg i (as _bodies1's G[:, j])."""
    return (dBb[i, 0] * Rm[i, j] + hL * (ua[i, 0] * Rm[3 + i, j] + ub[i, 0] * Rm[6 + i, j]),
            dBb[i, 1] * Rm[i, j] + hL * (ua[i, 1] * Rm[3 + i, j] + ub[i, 1] * Rm[6 + i, j]),
            dBb[i, 2] * Rm[i, j] + hL * (ua[i, 2] * Rm[3 + i, j] + ub[i, 2] * Rm[6 + i, j]))


@njit(cache=True, inline="always")
def _rod_acc(ddBb, ua, ub, uaa, uab, ubb, hL, dq, da, db, dda, ddb, i, k):
    """Component k of the rod CoM's Ġ q̇ = J̇ ṡ + J s̈₀ of leg i."""
    return (ddBb[i, k] * dq[i] * dq[i]
            + hL * ((uaa[i, k] * da[i] + uab[i, k] * db[i]) * da[i]
                    + (uab[i, k] * da[i] + ubb[i, k] * db[i]) * db[i] + ua[i, k] * dda + ub[i, k] * ddb))


@njit(cache=True, inline="always")
def _trans_h(Mb, gb, hv, m, g, x0, x1, x2, vv):
    """M̄ += m GᵀG, C̄ q̇ += m Gᵀ v, ḡ += m g G_z of a translating body with G's columns x0, x1, x2 (v = Ġ q̇)."""
    gb[0] += m * g * x0[2]
    gb[1] += m * g * x1[2]
    gb[2] += m * g * x2[2]
    hv[0] += m * _dot(x0, vv)
    hv[1] += m * _dot(x1, vv)
    hv[2] += m * _dot(x2, vv)
    _add_sym(Mb, m * _dot(x0, x0), m * _dot(x0, x1), m * _dot(x0, x2), m * _dot(x1, x1), m * _dot(x1, x2),
             m * _dot(x2, x2))


@njit(cache=True, inline="always")
def _rot_h(Mb, hv, p, o, x0, x1, x2, aa, dq):
    """M̄ += GᵀIG, C̄ q̇ += Gᵀ(I α₀ + ω × Iω), ω = G q̇, α₀ = Ġ q̇ (body frame; I = p[o:o+9] row-major, G by columns)."""
    w0 = x0[0] * dq[0] + x1[0] * dq[1] + x2[0] * dq[2]
    w1 = x0[1] * dq[0] + x1[1] * dq[1] + x2[1] * dq[2]
    w2 = x0[2] * dq[0] + x1[2] * dq[1] + x2[2] * dq[2]
    r0, r1, r2 = (p[o], p[o + 1], p[o + 2]), (p[o + 3], p[o + 4], p[o + 5]), (p[o + 6], p[o + 7], p[o + 8])
    v0 = r0[0] * w0 + r0[1] * w1 + r0[2] * w2
    v1 = r1[0] * w0 + r1[1] * w1 + r1[2] * w2
    v2 = r2[0] * w0 + r2[1] * w1 + r2[2] * w2
    t = (_dot(r0, aa) + (w1 * v2 - w2 * v1), _dot(r1, aa) + (w2 * v0 - w0 * v2), _dot(r2, aa) + (w0 * v1 - w1 * v0))
    ig0 = (_dot(r0, x0), _dot(r1, x0), _dot(r2, x0))      # I G, column by column
    ig1 = (_dot(r0, x1), _dot(r1, x1), _dot(r2, x1))
    ig2 = (_dot(r0, x2), _dot(r1, x2), _dot(r2, x2))
    hv[0] += _dot(x0, t)
    hv[1] += _dot(x1, t)
    hv[2] += _dot(x2, t)
    Mb[0, 0] += _dot(x0, ig0)
    Mb[1, 0] += _dot(x1, ig0)
    Mb[2, 0] += _dot(x2, ig0)
    Mb[0, 1] += _dot(x0, ig1)
    Mb[1, 1] += _dot(x1, ig1)
    Mb[2, 1] += _dot(x2, ig1)
    Mb[0, 2] += _dot(x0, ig2)
    Mb[1, 2] += _dot(x1, ig2)
    Mb[2, 2] += _dot(x2, ig2)


@njit(cache=True, inline="always")
def _dot(x, y):
    return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]


@njit(cache=True, inline="always")
def _add_sym(Mb, i00, i01, i02, i11, i12, i22):
    """M̄ += a symmetric increment (the lower entries are the upper ones: m x_a·x_c = m x_c·x_a exactly)."""
    Mb[0, 0] += i00
    Mb[0, 1] += i01
    Mb[0, 2] += i02
    Mb[1, 0] += i01
    Mb[1, 1] += i11
    Mb[1, 2] += i12
    Mb[2, 0] += i02
    Mb[2, 1] += i12
    Mb[2, 2] += i22


@njit(cache=True, inline="always")
def _model2(p, dq, ws):
    """Model 2 (s = [q, P]): f_i = L2² − |w_i|² (2.49), Φ_P = −2W, Φ_q = diag(2 w_i·B'_i); bodies of model2."""
    Rm, dR, Az, X, piv, C, P, dP = ws[W_RM], ws[W_DR], ws[W_AZ], ws[W_X], ws[W_PIV], ws[W_C], ws[W_P], ws[W_DP]
    dBb, ddBb = ws[W_DBB], ws[W_DDBB]
    for i in range(3):                      # R_P = −Φ_P⁻¹ Φ_q
        for k in range(3):
            Az[i, k] = -2.0 * (P[k] - C[i, k])
            X[i, k] = 0.0
        X[i, i] = -2.0 * ((P[0] - C[i, 0]) * dBb[i, 0] + (P[1] - C[i, 1]) * dBb[i, 1] + (P[2] - C[i, 2]) * dBb[i, 2])
    if not _lu(Az, piv, 3):
        return False
    _lu_solve(Az, piv, X, 3, 3)
    Rm[:, :] = 0.0
    for i in range(3):
        Rm[i, i] = 1.0
        for c in range(3):
            Rm[3 + i, c] = X[i, c]
    for k in range(3):
        dP[k] = Rm[3 + k, 0] * dq[0] + Rm[3 + k, 1] * dq[1] + Rm[3 + k, 2] * dq[2]
    for i in range(3):                      # Ṙ_P = −Φ_P⁻¹ (Φ̇_s R), ẇ_i = Ṗ − B'_i q̇_i
        w0, w1, w2 = P[0] - C[i, 0], P[1] - C[i, 1], P[2] - C[i, 2]
        dw0, dw1, dw2 = dP[0] - dBb[i, 0] * dq[i], dP[1] - dBb[i, 1] * dq[i], dP[2] - dBb[i, 2] * dq[i]
        phq = 2.0 * (dw0 * dBb[i, 0] + dw1 * dBb[i, 1] + dw2 * dBb[i, 2]
                     + (w0 * ddBb[i, 0] + w1 * ddBb[i, 1] + w2 * ddBb[i, 2]) * dq[i])
        for c in range(3):
            acc = phq * Rm[i, c]
            acc += -2.0 * dw0 * Rm[3, c]
            acc += -2.0 * dw1 * Rm[4, c]
            acc += -2.0 * dw2 * Rm[5, c]
            X[i, c] = -acc
    _lu_solve(Az, piv, X, 3, 3)
    dR[:, :] = 0.0
    for i in range(3):
        for c in range(3):
            dR[3 + i, c] = X[i, c]
    m1, m2, mp, g = p[kc.M1], p[kc.M2], p[kc.MP], p[kc.GRAV]
    Mb, Cb, gb = ws[W_MB], ws[W_CB], ws[W_GB]
    for i in range(3):                      # actuators, the rods' B-end halves; the platform with the D halves
        _acc_point(Mb, Cb, gb, m1, g, ws[W_DCA], ws[W_DDCA], dq[i], i)
        _acc_point(Mb, Cb, gb, 0.5 * m2, g, dBb, ddBb, dq[i], i)
        Mb[i, i] += p[kc.SPIN]
    _acc_trans(Mb, Cb, gb, mp + 1.5 * m2, g, Rm, dR, 3)
    return True


@njit(cache=True)
def coordinates(p, ws, model, q, dq, s, ds):
    """s, ṡ = R q̇ (4.8) in the model's layout (model 1: [q, a, b, P]; model 2: [q, P]) from filled terms.

    a = atan2(−u_z, u_x), b = asin(u_y) as ``kinematics.passive_angles``.
    """
    n = s.shape[0]
    Rm = ws[W_RM]
    for j in range(n):
        ds[j] = Rm[j, 0] * dq[0] + Rm[j, 1] * dq[1] + Rm[j, 2] * dq[2]
    for i in range(3):
        s[i] = q[i]
        s[n - 3 + i] = ws[W_P][i]
        if model == 1:
            u0, u1, u2 = _rod_direction(p, ws, i)
            s[3 + i] = math.atan2(-u2, u0)
            s[6 + i] = math.asin(min(1.0, max(-1.0, u1)))


@njit(cache=True, inline="always")
def accelerate(ws, dq, tau, scale, d, fric, vc, out):
    """out ← q̈ = (s M̄)⁻¹ (τ − s (C̄ q̇ + ḡ) − Rᵀ d − b q̇ − f_c tanh(q̇ / v_c)) (4.12), from ws's terms.

    (ws's C̄ q̇ belongs to the q̇ of its ``terms`` call, which is the q̇ given here.)

    d: the generalized disturbance in the model's layout (n,); fric = [b (3), f_c (3)], v_c > 0
    (v_c ≤ 0: no friction term).
    """
    Mb, gb, hv, Rm = ws[W_MB], ws[W_GB], ws[W_H], ws[W_RM]
    rhs, Ms = ws[W_RHS], ws[W_MS]
    for i in range(3):
        dist = 0.0
        for j in range(d.shape[0]):
            dist += Rm[j, i] * d[j]
        acc = tau[i] - scale * (hv[i] + gb[i]) - dist
        if vc > 0.0:
            acc -= fric[i] * dq[i] + fric[3 + i] * math.tanh(dq[i] / vc)
        rhs[i] = acc
        for j in range(3):
            Ms[i, j] = scale * Mb[i, j]
    solve3(Ms, rhs, out)


@njit(cache=True)
def rk4(p, model, q, dq, tau, scale, d3, fric, vc, h, ws, full_end):
    """One classical RK4 step of length h with τ held, in place on (q, q̇); d3 = d at t, t + h/2, t + h.

    ws must hold the terms at the start state (the controller's, or the previous step's end), so a
    step costs four evaluations (the three inner ones without C̄, ``terms(full=False)``); on return
    it holds those of the end state (with C̄ if ``full_end``: a controller's next terms).  Returns (the worst
    conditioning over the three later stages and the end state (∞ where one has no terms), and
    the end state's ``terms`` result (ok, cond_active, cond_passive)).
    """
    sc = ws[W_RK]
    k1, k2, k3, k4, qs, dqs, m2, m3 = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6], sc[7]
    accelerate(ws, dq, tau, scale, d3[0], fric, vc, k1)
    for i in range(3):
        qs[i], dqs[i] = q[i] + 0.5 * h * dq[i], dq[i] + 0.5 * h * k1[i]
    ok, ca, cp = terms(p, model, qs, dqs, ws, False)
    worst = max(ca, cp) if ok else np.inf
    accelerate(ws, dqs, tau, scale, d3[1], fric, vc, k2)
    for i in range(3):
        m2[i] = dqs[i]                                  # k2q
        qs[i], dqs[i] = q[i] + 0.5 * h * m2[i], dq[i] + 0.5 * h * k2[i]
    ok, ca, cp = terms(p, model, qs, dqs, ws, False)
    worst = max(worst, max(ca, cp) if ok else np.inf)
    accelerate(ws, dqs, tau, scale, d3[1], fric, vc, k3)
    for i in range(3):
        m3[i] = dqs[i]                                  # k3q
        qs[i], dqs[i] = q[i] + h * m3[i], dq[i] + h * k3[i]
    ok, ca, cp = terms(p, model, qs, dqs, ws, False)
    worst = max(worst, max(ca, cp) if ok else np.inf)
    accelerate(ws, dqs, tau, scale, d3[2], fric, vc, k4)
    for i in range(3):                                  # k1q = q̇, k4q = dqs
        qn = q[i] + h / 6.0 * (dq[i] + 2.0 * m2[i] + 2.0 * m3[i] + dqs[i])
        dq[i] = dq[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        q[i] = qn
    ok, ca, cp = terms(p, model, q, dq, ws, full_end)
    return max(worst, max(ca, cp) if ok else np.inf), ok, ca, cp


@njit(cache=True)
def kernel(p, model, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) at one state (fresh arrays).

    ok is False where FK fails; the conditioning measures are those of ``kinematics.conditioning``.
    """
    ws = workspace()
    n = 12 if model == 1 else 6
    s, ds = np.zeros(n), np.zeros(n)
    ok, ca, cp = terms(p, model, q, dq, ws, True)
    if not ok:
        return ws[W_MB], ws[W_CB], ws[W_GB], np.zeros((n, 3)), s, ds, False, np.inf, np.inf
    coordinates(p, ws, model, q, dq, s, ds)
    return ws[W_MB], ws[W_CB], ws[W_GB], ws[W_RM][:n].copy(), s, ds, True, ca, cp


@njit(cache=True)
def acceleration(p, model, q, dq, tau, scale, d):
    """(q̈, worst conditioning) for one robot: q̈ = (scale M̄)⁻¹ (τ − scale (C̄ q̇ + ḡ) − Rᵀ d).

    d: generalized disturbance in the model's coordinate layout (n,).  q̈ is NaN
    where FK fails; the conditioning is max(active, passive) of the state.
    """
    ws = workspace()
    out = np.full(3, np.nan)
    ok, ca, cp = terms(p, model, q, dq, ws, True)
    if not ok:
        return out, np.inf
    accelerate(ws, dq, tau, scale, d, np.zeros(6), 0.0, out)
    return out, max(ca, cp)


@njit(cache=True)
def rk4_step(p, model, q, dq, tau, scale, d3, h):
    """One RK4 step of length h with τ held (``rk4``); d3 = d at t, t + h/2, t + h (3, n).

    Returns (q, q̇, worst conditioning over the stages and the end state).
    """
    ws = workspace()
    qn, dqn = q.copy(), dq.copy()
    ok, ca, cp = terms(p, model, qn, dqn, ws, True)
    c1 = max(ca, cp) if ok else np.inf
    if not ok:
        return np.full(3, np.nan), np.full(3, np.nan), np.inf
    worst = rk4(p, model, qn, dqn, tau, scale, d3, np.zeros(6), 0.0, h, ws, True)[0]
    return qn, dqn, max(c1, worst)


def mixed_matrices_single(desc, model: int, q, dq):
    """(M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) for one state (q, q̇ of shape (3,))."""
    return kernel(packed(desc), int(model), np.ascontiguousarray(q, dtype=float),
                  np.ascontiguousarray(dq, dtype=float))
