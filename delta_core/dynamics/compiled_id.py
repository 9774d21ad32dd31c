"""IK + inverse dynamics of platform samples in ONE compiled call (numba): one sample or a batch.

The same algorithm as the numpy reference route ``inverse_dynamics`` (theory §3,
§4), written for one sample in scalar loops so that a single platform sample
costs a few µs instead of the ~50 µs of numpy call overhead:

* closed-form leg IK (``compiled.leg_ik_curve``: the joints of
  ``kinematics.rus/pus.leg_ik`` from the family's curve data), the refusals of
  ``kinematics._check`` in the same order (reach, joint limits, assembly
  mode, active then passive conditioning; the conditioning measure is
  ``kinematics.compiled.conditioning``, as ``kinematics.conditioning``);
* joint rates (3.4)/(3.6) in the minimal form (``kinematics.compiled.joint_rates``), the rod angles and their
  rates by exact differentiation (``kinematics.passive_angles``);
* τ_a = Rᵀ(M s̈ + C ṡ + g) (3.29) by legs without forming the matrices, as
  ``newton_euler.model1_tau`` / ``model2_tau``: Newton–Euler forces per body,
  the multipliers eliminated in closed form (Cramer on the rods' directions).

The numpy route stays the tested reference (tests/core/test_compiled_id.py:
equal to 1e-12 N·m and the same refusals on every preset).
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..errors import InputError, SingularityError, UnreachableError
from ..jit import HAVE_NUMBA, njit
from ..kinematics.compiled import (ACTUATOR_CURVE, COS_ALPHA, ELBOW_CURVE, N_PACKED, SIN_ALPHA,  # noqa: F401
                                   active_conditioning, conditioning, curve_point, joint_rates, leg_ik_curve,
                                   pack, to_base)
from . import compiled

OK, REACH, LIMITS, ASSEMBLY, ACTIVE, PASSIVE, NONFINITE = range(7)
# scratch rows of the (N_WORK, 3, 3) work array (leg, xyz)
_B, _DB, _DDB, _C, _W, _DBB, _DDBB = range(7)
N_WORK = 7


LIMITS_AT = N_PACKED          # p[LIMITS_AT:+4] = joint limits low, high, max_cond_active, max_cond_passive


@lru_cache(maxsize=32)
def _params(desc) -> np.ndarray:
    lo, hi = desc.joint_limits
    return np.concatenate((pack(desc), [lo, hi, desc.max_cond_active, desc.max_cond_passive]))


@njit(cache=True)
def _d3(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def _legs(p, P, q, work):
    """Leg IK and the per-leg vectors (base frame) into ``work``; (code, leg, value)."""
    r = p[2]
    lo, hi = p[LIMITS_AT], p[LIMITS_AT + 1]
    wleg = -1
    for i in range(3):
        qi, margin = leg_ik_curve(p, p[9 + i], P)       # the family enters as curve data only
        if margin < 0 and wleg < 0:
            wleg = i
        q[i] = qi
        B, dB, ddB = curve_point(p, ELBOW_CURVE, qi)
        for k in range(3):
            work[_B, i, k], work[_DB, i, k], work[_DDB, i, k] = B[k], dB[k], ddB[k]
        to_base(p, i, B[0] - r, B[1], B[2], work[_C], i)
        for k in range(3):
            work[_W, i, k] = P[k] - work[_C, i, k]
        to_base(p, i, dB[0], dB[1], dB[2], work[_DBB], i)
        to_base(p, i, ddB[0], ddB[1], ddB[2], work[_DDBB], i)
    if wleg >= 0:
        return REACH, wleg, 0.0
    for i in range(3):
        if q[i] < lo or q[i] > hi:
            return LIMITS, i, q[i]
    return OK, -1, 0.0


@njit(cache=True)
def _checks(p, P, work):
    """Assembly mode and conditioning of a reachable pose within its limits; (code, leg, value)."""
    C = work[_C]
    n0 = (C[1, 1] - C[0, 1]) * (C[2, 2] - C[0, 2]) - (C[1, 2] - C[0, 2]) * (C[2, 1] - C[0, 1])
    n1 = (C[1, 2] - C[0, 2]) * (C[2, 0] - C[0, 0]) - (C[1, 0] - C[0, 0]) * (C[2, 2] - C[0, 2])
    n2 = (C[1, 0] - C[0, 0]) * (C[2, 1] - C[0, 1]) - (C[1, 1] - C[0, 1]) * (C[2, 0] - C[0, 0])
    up = -1.0 if n2 < 0 else 1.0
    if up * ((P[0] - C[0, 0]) * n0 + (P[1] - C[0, 1]) * n1 + (P[2] - C[0, 2]) * n2) >= 0:
        return ASSEMBLY, -1, 0.0
    ca_max, cp = conditioning(p, P, C, work[_DBB])
    if not (ca_max <= p[LIMITS_AT + 2]):
        W, dBb = work[_W], work[_DBB]
        for i in range(3):
            act = active_conditioning(W[i, 0], W[i, 1], W[i, 2], dBb[i])
            if not (act <= p[LIMITS_AT + 2]):
                return ACTIVE, i, act
    if not (cp <= p[LIMITS_AT + 3]):
        return PASSIVE, -1, cp
    return OK, -1, 0.0


@njit(cache=True)
def _actuator_force(p, q, i, dq, ddq):
    """Generalized force of actuator i on its own joint (as newton_euler._actuator).

    The actuator's centre of mass and its spin inertia come from the packed
    family data (``compiled.pack``): no family branch here.
    """
    m1, g = p[5], p[8]
    _, dc, ddc = curve_point(p, ACTUATOR_CURVE, q[i])
    Q = 0.0
    for k in range(3):     # c'·(c' q̈ + c'' q̇² + g ẑ): a rotation about z keeps dot products and z
        Q += dc[k] * (dc[k] * ddq[i] + ddc[k] * dq[i] * dq[i] + (g if k == 2 else 0.0))
    return m1 * Q + p[0] * ddq[i]                  # p[0]: spin inertia eᵀ I1 e about the joint axis


@njit(cache=True)
def _cramer(U, r, out):
    """Solve Σ_i μ_i U[i] = r (as newton_euler._solve_columns)."""
    u1, u2, u3 = U[0], U[1], U[2]
    c23 = (u2[1] * u3[2] - u2[2] * u3[1], u2[2] * u3[0] - u2[0] * u3[2], u2[0] * u3[1] - u2[1] * u3[0])
    c31 = (u3[1] * u1[2] - u3[2] * u1[1], u3[2] * u1[0] - u3[0] * u1[2], u3[0] * u1[1] - u3[1] * u1[0])
    c12 = (u1[1] * u2[2] - u1[2] * u2[1], u1[2] * u2[0] - u1[0] * u2[2], u1[0] * u2[1] - u1[1] * u2[0])
    det = u1[0] * c23[0] + u1[1] * c23[1] + u1[2] * c23[2]
    out[0] = (r[0] * c23[0] + r[1] * c23[1] + r[2] * c23[2]) / det
    out[1] = (r[0] * c31[0] + r[1] * c31[1] + r[2] * c31[2]) / det
    out[2] = (r[0] * c12[0] + r[1] * c12[1] + r[2] * c12[2]) / det


@njit(cache=True)
def _tau_model1(p, P, dP, ddP, work, q, dq, ddq, tau):
    """(3.29) of model 1 by legs (newton_euler.model1_tau), rod angles as kinematics.passive_angles."""
    r, L, m2, mp, g = p[2], p[4], p[6], p[7], p[8]
    h = 0.5 * L
    I2 = p[21:30]
    Ub = np.empty((3, 3))
    Qq = np.empty(3)
    Qa = np.empty(3)
    Qb = np.empty(3)
    cbs = np.empty(3)
    Uab = np.empty((3, 3))
    Ubb = np.empty((3, 3))
    for i in range(3):
        ca, sa = p[COS_ALPHA + i], p[SIN_ALPHA + i]
        B, dB, ddB = work[_B, i], work[_DB, i], work[_DDB, i]
        # u = (D' − B)/L in the leg frame and its rates
        ux = (ca * P[0] + sa * P[1] + r - B[0]) / L
        uy = (-sa * P[0] + ca * P[1] - B[1]) / L
        uz = (P[2] - B[2]) / L
        a = math.atan2(-uz, ux)
        b = math.asin(min(1.0, max(-1.0, uy)))
        rho2 = ux * ux + uz * uz
        cbr = math.sqrt(rho2)
        du0 = (ca * dP[0] + sa * dP[1] - dB[0] * dq[i]) / L
        du1 = (-sa * dP[0] + ca * dP[1] - dB[1] * dq[i]) / L
        du2 = (dP[2] - dB[2] * dq[i]) / L
        da = (uz * du0 - ux * du2) / rho2
        db = du1 / cbr
        q2 = dq[i] * dq[i]
        ddu0 = (ca * ddP[0] + sa * ddP[1] - ddB[0] * q2 - dB[0] * ddq[i]) / L
        ddu1 = (-sa * ddP[0] + ca * ddP[1] - ddB[1] * q2 - dB[1] * ddq[i]) / L
        ddu2 = (ddP[2] - ddB[2] * q2 - dB[2] * ddq[i]) / L
        dda = ((uz * ddu0 - ux * ddu2) - 2.0 * da * (ux * du0 + uz * du2)) / rho2
        ddb = (ddu1 + uy * db * db) / cbr
        # rod direction and its partials at (a, b) (kinematics.rod_direction)
        cA, sA, cB, sB = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        cacb, sacb, casb, sasb = cA * cB, sA * cB, cA * sB, sA * sB
        u = (cacb, sB, -sacb)
        ua = (-sacb, 0.0, -cacb)
        ub = (-casb, cB, sasb)
        uaa = (-cacb, 0.0, sacb)
        uab = (sasb, 0.0, casb)
        ubb = (-cacb, -sB, sacb)
        F = np.empty(3)
        for k in range(3):
            F[k] = m2 * (dB[k] * ddq[i] + ddB[k] * q2
                         + h * (ua[k] * dda + ub[k] * ddb + uaa[k] * da * da
                                + 2.0 * uab[k] * da * db + ubb[k] * db * db))
        F[2] += m2 * g
        Qq[i] = dB[0] * F[0] + dB[1] * F[1] + dB[2] * F[2] + _actuator_force(p, q, i, dq, ddq)
        qa = h * (ua[0] * F[0] + ua[1] * F[1] + ua[2] * F[2])
        qb = h * (ub[0] * F[0] + ub[1] * F[1] + ub[2] * F[2])
        # rod rotation in its body frame: ω = (ȧ sb, ȧ cb, ḃ)
        w0, w1, w2 = da * sB, da * cB, db
        al0, al1, al2 = dda * sB + da * db * cB, dda * cB - da * db * sB, ddb
        Iw0 = I2[0] * w0 + I2[1] * w1 + I2[2] * w2
        Iw1 = I2[3] * w0 + I2[4] * w1 + I2[5] * w2
        Iw2 = I2[6] * w0 + I2[7] * w1 + I2[8] * w2
        t0 = I2[0] * al0 + I2[1] * al1 + I2[2] * al2 + (w1 * Iw2 - w2 * Iw1)
        t1 = I2[3] * al0 + I2[4] * al1 + I2[5] * al2 + (w2 * Iw0 - w0 * Iw2)
        t2 = I2[6] * al0 + I2[7] * al1 + I2[8] * al2 + (w0 * Iw1 - w1 * Iw0)
        Qa[i] = qa + sB * t0 + cB * t1
        Qb[i] = qb + t2
        cbs[i] = cB
        to_base(p, i, u[0], u[1], u[2], Ub, i)
        to_base(p, i, ua[0], ua[1], ua[2], Uab, i)
        to_base(p, i, ub[0], ub[1], ub[2], Ubb, i)
    rhs = np.empty(3)
    for k in range(3):
        acc = 0.0
        for i in range(3):
            acc += Qa[i] / (L * cbs[i] * cbs[i]) * Uab[i, k] + Qb[i] / L * Ubb[i, k]
        rhs[k] = -mp * ddP[k] - acc
    rhs[2] -= mp * g
    mu = np.empty(3)
    _cramer(Ub, rhs, mu)
    dBb = work[_DBB]
    for i in range(3):
        lam_dot = 0.0
        for k in range(3):
            lam = Qa[i] / (L * cbs[i] * cbs[i]) * Uab[i, k] + Qb[i] / L * Ubb[i, k] + mu[i] * Ub[i, k]
            lam_dot += dBb[i, k] * lam
        tau[i] = Qq[i] - lam_dot


@njit(cache=True)
def _tau_model2(p, ddP, work, q, dq, ddq, tau):
    """(3.29) of model 2 by legs (newton_euler.model2_tau)."""
    m2, mp, g = p[6], p[7], p[8]
    hm = 0.5 * m2
    dBb, ddBb = work[_DBB], work[_DDBB]
    Qq = np.empty(3)
    for i in range(3):
        q2 = dq[i] * dq[i]
        acc = 0.0
        for k in range(3):
            acc += dBb[i, k] * (dBb[i, k] * ddq[i] + ddBb[i, k] * q2 + (g if k == 2 else 0.0))
        Qq[i] = hm * acc + _actuator_force(p, q, i, dq, ddq)
    mP = mp + 1.5 * m2
    QP = np.empty(3)
    for k in range(3):
        QP[k] = mP * ddP[k]
    QP[2] += mP * g
    lam = np.empty(3)
    _cramer(work[_W], QP, lam)
    for i in range(3):
        tau[i] = Qq[i] + _d3(work[_W, i], dBb[i]) * lam[i]   # 2 (w·B') λ/2


@njit(cache=True)
def _one(p, model, P, dP, ddP, work, q, dq, ddq, tau):
    for k in range(3):
        if not (math.isfinite(P[k]) and math.isfinite(dP[k]) and math.isfinite(ddP[k])):
            which = 0.0 if not math.isfinite(P[k]) else (1.0 if not math.isfinite(dP[k]) else 2.0)
            return NONFINITE, -1, which
    code, leg, val = _legs(p, P, q, work)
    if code != OK:
        return code, leg, val
    code, leg, val = _checks(p, P, work)
    if code != OK:
        return code, leg, val
    joint_rates(work[_W], work[_DBB], work[_DDBB], dP, ddP, dq, ddq)
    if model == 1:
        _tau_model1(p, P, dP, ddP, work, q, dq, ddq, tau)
    else:
        _tau_model2(p, ddP, work, q, dq, ddq, tau)
    return OK, -1, 0.0


@njit(cache=True)
def point(p, model, P, dP, ddP):
    """(τ (3,), code, leg, value) of one platform sample."""
    work = np.empty((N_WORK, 3, 3))
    q, dq, ddq, tau = np.empty(3), np.empty(3), np.empty(3), np.zeros(3)
    code, leg, val = _one(p, model, P, dP, ddP, work, q, dq, ddq, tau)
    return tau, code, leg, val


@njit(cache=True)
def batch(p, model, P, dP, ddP, tau):
    """τ of N samples into ``tau`` (N, 3); (first bad sample or −1, code, leg, value)."""
    work = np.empty((N_WORK, 3, 3))
    q, dq, ddq = np.empty(3), np.empty(3), np.empty(3)
    for n in range(P.shape[0]):
        code, leg, val = _one(p, model, P[n], dP[n], ddP[n], work, q, dq, ddq, tau[n])
        if code != OK:
            return n, code, leg, val
    return -1, OK, -1, 0.0


@njit(cache=True)
def joint_batch(p, model, Q, dQ, ddQ, tau, tau_g):
    """τ = M̄ q̈ + C̄ q̇ + ḡ (4.12) and ḡ at joint states (N, 3), by the compiled kernel.

    Returns the first row the route does not vouch for — FK fails, the pose is near-singular,
    or the closed-form IK of the platform point does not give the joints back (other branch,
    joint limits) — where the caller takes the numpy route (and its refusal); −1 when all pass.
    """
    work = np.empty((N_WORK, 3, 3))
    qik = np.empty(3)
    for n in range(Q.shape[0]):
        Mb, Cb, gb, _, s, _, ok, ca, cp = compiled.kernel(p, model, Q[n], dQ[n])
        if not ok:
            return n
        P = s[s.shape[0] - 3:]
        code, _, _ = _legs(p, P, qik, work)
        if code != OK:
            return n
        for i in range(3):
            if not abs(qik[i] - Q[n, i]) <= 1e-9:
                return n
        code, _, _ = _checks(p, P, work)
        if code != OK:
            return n
        for i in range(3):
            tau[n, i] = (Mb[i, 0] * ddQ[n, 0] + Mb[i, 1] * ddQ[n, 1] + Mb[i, 2] * ddQ[n, 2]
                         + Cb[i, 0] * dQ[n, 0] + Cb[i, 1] * dQ[n, 1] + Cb[i, 2] * dQ[n, 2] + gb[i])
            tau_g[n, i] = gb[i]
    return -1


def joint_torques_and_gravity(desc, q, dq, ddq, model: int = 1):
    """(τ, τ_g) (N, 3) of joint states by one compiled call, or None where the numpy route must decide.

    τ is the inverse dynamics of the joint motion, τ_g = ḡ(q) the torque that holds the pose;
    equal to ``inverse_dynamics`` of the platform motion to rounding (tests/hardware/
    test_feasibility_compiled.py).  None: a row is near-singular or off the IK's branch.
    """
    if not HAVE_NUMBA:
        return None
    Q, dQ, ddQ = (np.ascontiguousarray(np.atleast_2d(a), dtype=float) for a in (q, dq, ddq))
    if not (Q.shape == dQ.shape == ddQ.shape and Q.ndim == 2 and Q.shape[1] == 3) or not (
            np.isfinite(Q).all() and np.isfinite(dQ).all() and np.isfinite(ddQ).all()):
        return None
    tau, tau_g = np.empty(Q.shape), np.empty(Q.shape)
    if joint_batch(_params(desc), _model(model), Q, dQ, ddQ, tau, tau_g) >= 0:
        return None
    return tau, tau_g


@njit(cache=True)
def joints_batch(p, P, dP, ddP, Q, DQ, DDQ):
    """q, q̇, q̈ (3.4)/(3.6) of N platform samples into Q, DQ, DDQ; the first refused sample or −1."""
    work = np.empty((N_WORK, 3, 3))
    for n in range(P.shape[0]):
        for k in range(3):
            if not (math.isfinite(P[n, k]) and math.isfinite(dP[n, k]) and math.isfinite(ddP[n, k])):
                return n
        code, _, _ = _legs(p, P[n], Q[n], work)
        if code != OK:
            return n
        code, _, _ = _checks(p, P[n], work)
        if code != OK:
            return n
        joint_rates(work[_W], work[_DBB], work[_DDBB], dP[n], ddP[n], DQ[n], DDQ[n])
    return -1


def joint_trajectory(desc, P, dP, ddP):
    """(q, q̇, q̈) (N, 3) of a platform trajectory (N, 3) in one compiled call, or None where a
    sample is refused (the caller's numpy IK then raises the typed error naming it)."""
    if not HAVE_NUMBA:
        return None
    P, dP, ddP = (np.ascontiguousarray(np.atleast_2d(a), dtype=float) for a in (P, dP, ddP))
    if not (P.shape == dP.shape == ddP.shape and P.ndim == 2 and P.shape[1] == 3):
        return None
    Q, DQ, DDQ = np.empty(P.shape), np.empty(P.shape), np.empty(P.shape)
    if joints_batch(_params(desc), P, dP, ddP, Q, DQ, DDQ) >= 0:
        return None
    return Q, DQ, DDQ


_NAMES = ("point", "velocity", "acceleration")


def _raise(desc, code, leg, val, P, sample):
    """The refusal of ``kinematics._check`` (same types, wording and fields)."""
    leg = None if leg < 0 else int(leg)
    if code == NONFINITE:
        raise InputError(_NAMES[int(val)], "contains a non-finite value", sample)
    lo, hi = desc.joint_limits
    if code == REACH:
        raise UnreachableError("target is outside the workspace (the rod cannot reach)", sample, P, leg)
    if code == LIMITS:
        raise UnreachableError(f"joint {val:.6g} {desc.joint_unit} is outside the joint limits "
                               f"[{lo:.6g}, {hi:.6g}]", sample, P, leg)
    if code == ASSEMBLY:
        raise UnreachableError("pose is in the other assembly mode (platform above the plane of the "
                               "rods' elbow ends); forward kinematics would not return it", sample, P)
    if code == ACTIVE:
        raise SingularityError(f"near an inverse (active-joint) singularity: conditioning "
                               f"{val:.4g} > {desc.max_cond_active:.4g}", sample, P, leg)
    raise SingularityError(f"near a forward (passive) singularity: conditioning "
                           f"{val:.4g} > {desc.max_cond_passive:.4g}", sample, P)


def _model(model) -> int:
    if model == 1 or model == 2:      # the common case without the registry look-up
        return int(model)
    from . import get_model           # its refusal for anything else
    return 1 if get_model(model).__name__.endswith("model1") else 2


def _vec(name, x, shape):
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise InputError(name, f"must have shape {shape}, got {np.shape(x)}")
    return a


def inverse_dynamics_point(desc, P, dP, ddP, model: int = 1) -> np.ndarray:
    """τ_a (3,) of ONE platform sample in one compiled call; the refusals of ``inverse_dynamics``."""
    P, dP, ddP = _vec("point", P, (3,)), _vec("velocity", dP, (3,)), _vec("acceleration", ddP, (3,))
    tau, code, leg, val = point(_params(desc), _model(model), P, dP, ddP)
    if code != OK:
        _raise(desc, code, leg, val, P, None)
    return tau


def inverse_dynamics_torques(desc, P, dP, ddP, model: int = 1) -> np.ndarray:
    """τ_a (N, 3) of a platform trajectory (N, 3) in one compiled call: torques only, no IKResult.

    The refusals of ``inverse_dynamics`` name the first bad sample.
    """
    P = np.ascontiguousarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise InputError("point", f"must have shape (N, 3), got {P.shape}")
    dP = np.ascontiguousarray(_vec("velocity", dP, P.shape))
    ddP = np.ascontiguousarray(_vec("acceleration", ddP, P.shape))
    tau = np.zeros((P.shape[0], 3))
    n, code, leg, val = batch(_params(desc), _model(model), P, dP, ddP, tau)
    if code != OK:
        _raise(desc, code, leg, val, P[n], int(n))
    return tau


__all__ = ["HAVE_NUMBA", "inverse_dynamics_point", "inverse_dynamics_torques", "point", "batch"]
