"""Many closed-loop runs in one compiled call (numba): the study engine.

``simulate`` (closed_loop.py) is the reference: a Python loop over ticks that
calls the controller object and ``Plant.step``.  For studies of thousands of
perturbed plants its per-tick Python overhead dominates, so this module runs
N robots along one desired joint trajectory in a single compiled call:

    per tick:  measurement (+ noise, optional one-tick delay)
               → control law on the *design* model (PD (4.18), PID (4.26),
                 SMC (4.45), RBF-SMC (4.58)–(4.63), same code paths as the
                 controller classes)
               → saturation → RK4 of M̄ q̈ = τ − s·(C̄ q̇ + ḡ) − Rᵀd − τ_f(q̇)
                 (4.12) on each robot's own (perturbed) description
               → record (errors, peak torque) or the whole trajectory.

Each robot may have its own description (masses, inertia, payload), M/C/g
scale, joint friction τ_f = b q̇ + f_c tanh(q̇ / v_c), disturbance amplitude
(times the thesis's d(t), ``plant.spec_disturbance``), torque limit,
controller, gains and design model.  A robot that diverges (the controller or
the plant meets a singular or near-singular configuration, a non-finite
state, or the platform error exceeds ``diverge_error``) is frozen and its
tick and reason recorded; the others go on.

The tests check the trajectories against ``simulate`` with ``Plant`` on the
numpy route to ~1e-12 m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control import load_gains
from ..dynamics import compiled
from ..dynamics.compiled import _mv, _solve, kernel, njit
from ..errors import InputError

CONTROLLER_CODES = {"pd": 0, "pid": 1, "smc": 2, "rbf-smc": 3}
N_GAINS = 20
REASONS = ("", "controller: singular or near-singular measured configuration",
           "controller: non-finite torque",
           "plant: singular or near-singular configuration",
           "plant: non-finite state", "platform error above the divergence bound")
FRICTION_SPEED = 1e-3   # rad/s (m/s): v_c of the smooth Coulomb term tanh(q̇ / v_c)


def pack_gains(controller: str, gains) -> np.ndarray:
    """Gains object → the kernel's flat vector (layout per controller, see ``_law``)."""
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


@dataclass(frozen=True)
class BatchCase:
    """One robot of a batch: its plant, controller and measurement."""

    plant_desc: object            # perturbed description the plant integrates
    controller: str = "smc"
    gains: object = "text"        # set name, file, mapping or gains object
    design_model: int = 1
    scale: float = 1.0            # M, C, g of the plant × scale (the thesis's 1.2)
    viscous: tuple = (0.0, 0.0, 0.0)     # b [N·m·s/rad or N·s/m]
    coulomb: tuple = (0.0, 0.0, 0.0)     # f_c [N·m or N]
    disturbance: float = 0.0      # × the thesis's d(t)
    torque_limit: float = math.inf
    noise_q: float = 0.0          # std of the measurement noise on q
    noise_dq: float = 0.0         # ... and on q̇
    delay: bool = False           # the controller sees the previous tick's measurement
    seed: int = 0                 # measurement noise stream


@dataclass(frozen=True)
class BatchResult:
    """Per robot: errors over t ≥ t_from, peak torque, divergence; trajectories if recorded."""

    max_platform_error: np.ndarray
    rms_platform_error: np.ndarray
    max_abs_torque: np.ndarray
    max_command: np.ndarray       # peak |τ| the controller asked for over t ≥ t_from (before saturation)
    diverged: np.ndarray
    t_diverged: np.ndarray        # NaN where the run did not diverge
    reason: tuple
    t: np.ndarray
    q: np.ndarray | None = None   # (N, T, 3)
    dq: np.ndarray | None = None
    tau: np.ndarray | None = None
    x: np.ndarray | None = None   # platform (N, T, 3)


def noise_stream(case: BatchCase, n: int) -> np.ndarray:
    """(n, 6) measurement noise of one run, from its own seed (re-runs give the same numbers)."""
    if case.noise_q == 0 and case.noise_dq == 0:
        return np.zeros((n, 6))
    z = np.random.default_rng(case.seed).standard_normal((n, 6))
    z[:, :3] *= case.noise_q
    z[:, 3:] *= case.noise_dq
    return z


def run_batch(desc, cases, path, duration: float, rate_hz: float = 1000.0, t_from: float = 1.0,
              P0=None, diverge_error: float = math.inf, record: bool = False) -> BatchResult:
    """Run ``cases`` (BatchCase) along ``path`` in lock-step; ``desc`` is the design (nominal) robot."""
    from .closed_loop import run_setup
    from .plant import Plant

    if not cases:
        raise InputError("cases", "need at least one run")
    if not t_from <= duration:
        raise InputError("t_from", f"{t_from!r} s is after the end of the run ({duration!r} s)")
    dt, n, t, qd, dqd, ddqd, Pd, P0 = run_setup(desc, path, duration, rate_hz, P0)
    q0 = Plant(desc).initial_state(P0).q
    N = len(cases)
    pp = np.stack([compiled.pack(c.plant_desc) for c in cases])
    ctrl = np.array([CONTROLLER_CODES[c.controller] for c in cases], dtype=np.int64)
    G = np.stack([pack_gains(c.controller, load_gains(c.controller, desc, c.design_model, c.gains)) for c in cases])
    dm = np.array([int(c.design_model) for c in cases], dtype=np.int64)
    fam = 1.0 / 3.0 if desc.family == "pus" else 1.0
    par = np.array([[c.scale, c.disturbance * fam, c.torque_limit, 1.0 if c.delay else 0.0] for c in cases])
    fric = np.array([np.r_[np.broadcast_to(c.viscous, 3), np.broadcast_to(c.coulomb, 3)] for c in cases], dtype=float)
    noise = np.stack([noise_stream(c, n) for c in cases])
    lim = np.array([desc.max_cond_active, desc.max_cond_passive, max(desc.max_cond_active, desc.max_cond_passive),
                    t_from - 1e-12, diverge_error, FRICTION_SPEED])
    nrec = n if record else 1
    Q, DQ, TAU, X = (np.zeros((N, nrec, 3)) for _ in range(4))
    out = np.zeros((N, 7))
    _run(compiled.packed(desc), pp, dm, ctrl, G, par, fric, noise, t, qd, dqd, ddqd, Pd, q0, lim, dt,
         record, Q, DQ, TAU, X, out)
    div = out[:, 4] > 0
    reason = tuple(REASONS[int(r)] for r in out[:, 6])
    rec = dict(q=Q, dq=DQ, tau=TAU, x=X) if record else {}
    return BatchResult(out[:, 0], out[:, 1], out[:, 2], out[:, 3], div, np.where(div, out[:, 5], np.nan),
                       reason, t, **rec)


@njit(cache=True)
def _stage(p, q, dq):
    """(M̄, C̄, ḡ, R, P, worst conditioning, ok) of the model-1 plant at one state."""
    Mb, Cb, gb, Rm, s, ds, ok, ca, cp = kernel(p, 1, q, dq)
    return Mb, Cb, gb, Rm, s[9:12].copy(), max(ca, cp), ok


@njit(cache=True)
def _qdd(Mb, Cb, gb, Rm, dq, tau, scale, dvec, fric, vc):
    """q̈ = (s M̄)⁻¹ (τ − s (C̄ q̇ + ḡ) − Rᵀ d − b q̇ − f_c tanh(q̇ / v_c)) (4.12)."""
    rhs = np.zeros((3, 1))
    for i in range(3):
        acc = tau[i] - scale * (Cb[i, 0] * dq[0] + Cb[i, 1] * dq[1] + Cb[i, 2] * dq[2] + gb[i])
        for j in range(12):
            acc -= Rm[j, i] * dvec[j]
        acc -= fric[i] * dq[i] + fric[3 + i] * math.tanh(dq[i] / vc)
        rhs[i, 0] = acc
    x = _solve(scale * Mb, rhs)
    return x[:, 0].copy()


@njit(cache=True)
def _accel(p, q, dq, tau, scale, dvec, fric, vc):
    """(q̈, worst conditioning, ok) at one RK4 stage."""
    Mb, Cb, gb, Rm, P, worst, ok = _stage(p, q, dq)
    if not ok:
        return np.zeros(3), np.inf, False
    return _qdd(Mb, Cb, gb, Rm, dq, tau, scale, dvec, fric, vc), worst, True


@njit(cache=True)
def _dist(amp, t, dvec):
    s, c = math.sin(20.0 * t), math.cos(20.0 * t)
    for j in range(6):
        dvec[2 * j] = amp * s
        dvec[2 * j + 1] = amp * c


@njit(cache=True)
def _law(code, g, W, I, M, C, gv, q, dq, qd, dqd, ddqd, dt):
    """τ of one robot (controller state I (PID integral) and W (RBF weights) updated in place)."""
    e = q - qd
    de = dq - dqd
    if code <= 1:                                           # PD (4.18) / PID (4.26)
        a = ddqd - g[3:6] * de - g[0:3] * e
        if code == 1:
            for i in range(3):
                I[i] += e[i] * dt
            a = a - g[6:9] * I
        return _mv(M, a) + _mv(C, dq) + gv
    lam = g[6:9] if code == 2 else g[3:6]
    v = de + lam * e
    ff = _mv(M, ddqd - lam * de) + _mv(C, dqd - lam * e) + gv
    if code == 2:                                           # SMC (4.45)
        if g[9] > 0.5:
            sw = np.sign(v)
        else:
            sw = np.empty(3)
            for i in range(3):
                sw[i] = (2.0 / math.pi) * math.atan(v[i])
        return ff - g[0:3] * v - g[3:6] * sw
    sig = np.empty(3)                                       # RBF-SMC (4.58)–(4.63)
    for j in range(3):
        sig[j] = math.exp(-((v[j] - g[9 + j]) ** 2) / g[6 + j] ** 2)
    u = np.empty(3)
    for i in range(3):
        ws = W[i, 0] * sig[0] + W[i, 1] * sig[1] + W[i, 2] * sig[2]
        u[i] = ff[i] - g[i] * v[i] - g[13] * (2.0 / math.pi) * math.atan(v[i]) + (1.0 + g[12]) * ws
    for i in range(3):
        for j in range(3):
            W[i, j] -= g[12] * dt * v[i] * sig[j]
    return u


@njit(cache=True)
def _run(pn, pp, dm, ctrl, G, par, fric, noise, t, qd, dqd, ddqd, Pd, q0, lim, h,
         record, Q, DQ, TAU, X, out):
    N = pp.shape[0]
    n = t.shape[0]
    d1 = np.zeros(12)
    d2 = np.zeros(12)
    d3 = np.zeros(12)
    for r in range(N):
        p = pp[r]
        scale, amp, tl, delay = par[r, 0], par[r, 1], par[r, 2], par[r, 3] > 0.5
        fr = fric[r]
        q = q0.copy()
        dq = np.zeros(3)
        qprev = q.copy()
        dqprev = dq.copy()
        I = np.zeros(3)
        W = np.zeros((3, 3))
        emax, esq, ecount, tmax, cmax = 0.0, 0.0, 0, 0.0, 0.0
        why = 0
        kdiv = -1
        Mb, Cb, gb, Rm, P, worst, ok = _stage(p, q, dq)
        for k in range(n):
            # (q, dq) is the state at t[k]; Mb.. P its plant terms (computed once: RK4's first stage)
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
            if delay and k > 0:
                qm = qprev + noise[r, k - 1, 0:3]
                dqm = dqprev + noise[r, k - 1, 3:6]
            else:
                qm = q + noise[r, k, 0:3]
                dqm = dq + noise[r, k, 3:6]
            M, C, gv, _, s, _, okc, ca, cp = kernel(pn, dm[r], qm, dqm)
            if not (okc and ca <= lim[0] and cp <= lim[1]):
                why, kdiv = 1, k
                break
            dtc = 0.0 if k == 0 else t[k] - t[k - 1]
            u = _law(ctrl[r], G[r], W, I, M, C, gv, qm, dqm, qd[k], dqd[k], ddqd[k], dtc)
            if not math.isfinite(u[0] + u[1] + u[2]):
                why, kdiv = 2, k
                break
            tau = np.empty(3)
            for i in range(3):
                if t[k] >= lim[3]:
                    cmax = max(cmax, abs(u[i]))
                tau[i] = min(max(u[i], -tl), tl)
                tmax = max(tmax, abs(tau[i]))
            if record:
                Q[r, k], DQ[r, k], TAU[r, k], X[r, k] = q, dq, tau, P
            if k + 1 == n:
                break
            qprev, dqprev = q, dq
            # RK4 as Plant.step: τ held, the disturbance at t, t + h/2, t + h
            tk = t[k]
            _dist(amp, tk, d1)
            _dist(amp, tk + 0.5 * h, d2)
            _dist(amp, tk + h, d3)
            k1v = _qdd(Mb, Cb, gb, Rm, dq, tau, scale, d1, fr, lim[5])
            k2q = dq + 0.5 * h * k1v
            k2v, c2, o2 = _accel(p, q + 0.5 * h * dq, k2q, tau, scale, d2, fr, lim[5])
            k3q = dq + 0.5 * h * k2v
            k3v, c3, o3 = _accel(p, q + 0.5 * h * k2q, k3q, tau, scale, d2, fr, lim[5])
            k4q = dq + h * k3v
            k4v, c4, o4 = _accel(p, q + h * k3q, k4q, tau, scale, d3, fr, lim[5])
            qn = q + h / 6.0 * (dq + 2.0 * k2q + 2.0 * k3q + k4q)
            dqn = dq + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            if not math.isfinite(qn[0] + qn[1] + qn[2] + dqn[0] + dqn[1] + dqn[2]):
                why, kdiv = 4, k + 1
                break
            q, dq = qn, dqn
            Mb, Cb, gb, Rm, P, worst, ok = _stage(p, q, dq)
            worst = max(worst, max(c2, max(c3, c4)))
            ok = ok and o2 and o3 and o4
        out[r, 0] = emax
        out[r, 1] = math.sqrt(esq / ecount) if ecount > 0 else 0.0
        out[r, 2] = tmax
        out[r, 3] = cmax
        out[r, 4] = 1.0 if kdiv >= 0 else 0.0
        out[r, 5] = t[kdiv] if kdiv >= 0 else 0.0
        out[r, 6] = why
