"""The four control laws for ONE robot in compiled code (numba): PD, PID, SMC, RBF-SMC.

The controller classes (``computed_torque``, ``sliding_mode``,
``rbf_sliding_mode``) are the batched numpy reference; the compiled loops
(``sim.compiled_loop``: one robot, many ticks; ``sim.batch_kernel``: N robots
in lock-step) both call ``law`` from here, with the gains packed once by
``pack_gains``.  The same order of operations as the classes, so the two
routes agree to rounding (tests/core/test_sim_compiled_loop.py,
tests/study/test_batch_matches_reference.py):

    PD  (4.18)  u = M̄ (q̈ᵈ − K_D ė − K_P e) + C̄ q̇ + ḡ,  e = q − qᵈ;
    PID (4.26)  the same with − K_I ∫e dt (rectangle rule at the control rate);
    SMC (4.41), (4.45)  v = ė + Λe,
                u = M̄ (q̈ᵈ − Λė) + C̄ (q̇ᵈ − Λe) + ḡ − K_PD v − K_S sgn(v);
    RBF-SMC (4.58)–(4.63)  σ_j = exp(−(v_j − c_j)²/χ_j²),
                u = [SMC feed-forward] − K v − γ (2/π) arctan v + (1 + η) W σ,  W ← W − η dt v σᵀ.
"""
from __future__ import annotations

import math

import numpy as np

from ..jit import njit

CODES = {"pd": 0, "pid": 1, "smc": 2, "rbf-smc": 3}
N_GAINS = 20


def pack_gains(controller: str, gains) -> np.ndarray:
    """Gains object → the flat vector ``law`` reads (layout per controller, N_GAINS numbers).

    pd/pid: kp [0:3], kd [3:6], ki [6:9]; smc: k_pd [0:3], k_s [3:6], Λ [6:9], 1 for sign switching [9];
    rbf-smc: K [0:3], Λ [3:6], χ [6:9], c [9:12], η [12], γ [13].
    """
    g = np.zeros(N_GAINS)
    if controller in ("pd", "pid"):
        g[0:3], g[3:6] = gains.kp, gains.kd
        if controller == "pid":
            g[6:9] = gains.ki
    elif controller == "smc":
        g[0:3], g[3:6], g[6:9] = gains.k_pd, gains.k_s, gains.lam
        g[9] = 1.0 if gains.switching == "sign" else 0.0
    else:
        g[0:3], g[3:6], g[6:9], g[9:12] = gains.k, gains.lam, gains.chi, gains.c
        g[12], g[13] = gains.eta, gains.gamma
    return g


@njit(cache=True)
def law(code, g, M, C, gv, q, dq, qd, dqd, ddqd, dt, I, W, u):
    """u ← τ of one robot from the design terms M̄, C̄, ḡ (4.11) at the measured state.

    code: ``CODES``; g: ``pack_gains``; I: the PID integral (3,) and W: the RBF weights (3, 3),
    both updated in place (the controller's state).
    """
    if code <= 1:
        h0 = C[0, 0] * dq[0] + C[0, 1] * dq[1] + C[0, 2] * dq[2]
        h1 = C[1, 0] * dq[0] + C[1, 1] * dq[1] + C[1, 2] * dq[2]
        h2 = C[2, 0] * dq[0] + C[2, 1] * dq[1] + C[2, 2] * dq[2]
        _computed_torque(code, g, M, (h0, h1, h2), gv, q, dq, qd, dqd, ddqd, dt, I, u)
    else:
        law_h(code, g, M, C, C[0], gv, q, dq, qd, dqd, ddqd, dt, I, W, u)


@njit(cache=True)
def law_h(code, g, M, C, hv, gv, q, dq, qd, dqd, ddqd, dt, I, W, u):
    """``law`` with C̄ q̇ given (hv, e.g. ``dynamics.compiled.terms(full=False)``'s): PD and PID need only
    that product, not C̄ (which is then not read); SMC and RBF-SMC read C̄."""
    if code <= 1:
        _computed_torque(code, g, M, (hv[0], hv[1], hv[2]), gv, q, dq, qd, dqd, ddqd, dt, I, u)
    elif code == 2:
        _smc(g, M, C, gv, q, dq, qd, dqd, ddqd, u)
    else:
        _rbf_smc(g, M, C, gv, q, dq, qd, dqd, ddqd, dt, W, u)


@njit(cache=True)
def _computed_torque(code, g, M, h, gv, q, dq, qd, dqd, ddqd, dt, I, u):
    """PD (4.18) / PID (4.26): u = M̄ a + C̄ q̇ + ḡ with a the commanded acceleration of each joint (h = C̄ q̇)."""
    a0 = _commanded(code, g, 0, q, dq, qd, dqd, ddqd, dt, I)
    a1 = _commanded(code, g, 1, q, dq, qd, dqd, ddqd, dt, I)
    a2 = _commanded(code, g, 2, q, dq, qd, dqd, ddqd, dt, I)
    for i in range(3):
        u[i] = (M[i, 0] * a0 + M[i, 1] * a1 + M[i, 2] * a2) + h[i] + gv[i]


@njit(cache=True)
def _commanded(code, g, i, q, dq, qd, dqd, ddqd, dt, I):
    """q̈ᵈ_i − k_D ė_i − k_P e_i [− k_I ∫e_i dt] (the integral of joint i advanced here)."""
    e, de = q[i] - qd[i], dq[i] - dqd[i]
    acc = -g[3 + i] * de - g[i] * e
    if code == 1:
        I[i] = I[i] + e * dt
        acc = acc - g[6 + i] * I[i]
    return ddqd[i] + acc


@njit(cache=True)
def _feedforward(lam, M, C, gv, q, dq, qd, dqd, ddqd, u):
    """u ← M̄ (q̈ᵈ − Λė) + C̄ (q̇ᵈ − Λe) + ḡ; returns v = ė + Λe (4.41): the part SMC and RBF-SMC share."""
    e0, e1, e2 = q[0] - qd[0], q[1] - qd[1], q[2] - qd[2]
    d0, d1, d2 = dq[0] - dqd[0], dq[1] - dqd[1], dq[2] - dqd[2]
    a0, a1, a2 = ddqd[0] - lam[0] * d0, ddqd[1] - lam[1] * d1, ddqd[2] - lam[2] * d2
    b0, b1, b2 = dqd[0] - lam[0] * e0, dqd[1] - lam[1] * e1, dqd[2] - lam[2] * e2
    for i in range(3):
        u[i] = (M[i, 0] * a0 + M[i, 1] * a1 + M[i, 2] * a2) + (C[i, 0] * b0 + C[i, 1] * b1 + C[i, 2] * b2) + gv[i]
    return d0 + lam[0] * e0, d1 + lam[1] * e1, d2 + lam[2] * e2


@njit(cache=True)
def _smc(g, M, C, gv, q, dq, qd, dqd, ddqd, u):
    """SMC (4.45): sgn = sign, or (2/π) arctan against chattering."""
    v = _feedforward(g[6:9], M, C, gv, q, dq, qd, dqd, ddqd, u)
    for i in range(3):
        sw = (1.0 if v[i] > 0 else (-1.0 if v[i] < 0 else 0.0)) if g[9] > 0.5 else (2.0 / np.pi) * math.atan(v[i])
        u[i] = u[i] - g[i] * v[i] - g[3 + i] * sw


@njit(cache=True)
def _rbf_smc(g, M, C, gv, q, dq, qd, dqd, ddqd, dt, W, u):
    """RBF-SMC (4.58)–(4.63): the network's output and its weights' Euler step at the control rate."""
    v = _feedforward(g[3:6], M, C, gv, q, dq, qd, dqd, ddqd, u)
    eta, gamma = g[12], g[13]
    sig = (math.exp(-((v[0] - g[9]) ** 2) / g[6] ** 2), math.exp(-((v[1] - g[10]) ** 2) / g[7] ** 2),
           math.exp(-((v[2] - g[11]) ** 2) / g[8] ** 2))
    for i in range(3):
        h = W[i, 0] * sig[0] + W[i, 1] * sig[1] + W[i, 2] * sig[2]
        u[i] = u[i] - g[i] * v[i] - gamma * (2.0 / np.pi) * math.atan(v[i]) + (1.0 + eta) * h
    for i in range(3):
        for j in range(3):
            W[i, j] = W[i, j] - eta * dt * v[i] * sig[j]
