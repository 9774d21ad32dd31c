"""The compiled part of ``sim.batch``: N closed loops in one call (numba).

Per robot and tick, with the equations written once elsewhere:

* the measured state (noise, optional one-tick delay) → the design model's
  M̄, C̄, ḡ (4.11) by ``dynamics.compiled.terms`` on the nominal description
  (PD and PID need C̄ q̇ only, not C̄; where the controller sees the plant's own
  state and model — same description, model 1, no noise, no delay — the plant's
  terms at that state are the controller's, computed once);
* the control law ``control.laws.law`` (PD (4.18), PID (4.26), SMC (4.45),
  RBF-SMC (4.58)–(4.63));
* saturation → one RK4 step ``dynamics.compiled.rk4`` of
  M̄ q̈ = τ − s·(C̄ q̇ + ḡ) − Rᵀd − τ_f(q̇) (4.12) on the robot's own
  (perturbed) description, the start state's terms reused from the end of the
  previous step;
* the record (errors, peak torque) or the whole trajectory.

A robot's packed description is ``kinematics.compiled.pack``'s (the family
enters as data); numba's cache of this file follows edits of those callees
through ``delta_core.jit``.  The tests compare the trajectories with the
numpy reference route to ~1e-12 m.
"""
from __future__ import annotations

import math

import numpy as np

from ..control import laws
from ..dynamics import compiled
from ..jit import njit


@njit(cache=True)
def _dist(amp, sc, dvec):
    """d(t) = a [sin 20t, cos 20t, …] (12 entries, model-1 layout) (§4.3, ``plant.spec_disturbance``); sc = (sin, cos)."""
    s, c = amp * sc[0], amp * sc[1]
    for j in range(6):
        dvec[2 * j] = s
        dvec[2 * j + 1] = c


@njit(cache=True)
def _same(a, b):
    """Two packed descriptions equal entry for entry."""
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True)
def _quiet(noise_r):
    """No measurement noise in this run (every entry zero)."""
    for k in range(noise_r.shape[0]):
        for j in range(6):
            if noise_r[k, j] != 0.0:
                return False
    return True


@njit(cache=True)
def run(pn, pp, dm, ctrl, G, par, fric, noise, t, qd, dqd, ddqd, Pd, q0, lim, h,
        record, Q, DQ, TAU, X, out):
    """N robots (rows of pp) along one desired joint path; results into ``out`` (N, 7) and the records.

    pn: the nominal (design) description, pp: each robot's plant description (``pack``); dm, ctrl, G:
    design model, controller code and gains per robot; par: [scale, disturbance amplitude, torque limit,
    delay]; fric: [b (3), f_c (3)]; noise: (N, T, 6); lim: [max_cond_active, max_cond_passive, plant's
    max conditioning, t_from, divergence bound, v_c].
    """
    N = pp.shape[0]
    n = t.shape[0]
    d3 = np.zeros((3, 12))
    SC = np.empty((n, 3, 2))                 # sin, cos of 20 t at the RK4 stage times t, t + h/2, t + h (all robots)
    for k in range(n):
        for j, tj in enumerate((t[k], t[k] + 0.5 * h, t[k] + h)):
            SC[k, j, 0], SC[k, j, 1] = math.sin(20.0 * tj), math.cos(20.0 * tj)
    wsp, wsd = compiled.workspace(), compiled.workspace()
    q, dq, qprev, dqprev, qm, dqm = np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3)
    tau, u = np.zeros(3), np.zeros(3)
    I, W = np.zeros(3), np.zeros((3, 3))
    P = wsp[compiled.W_P]
    for r in range(N):
        p, g, fr = pp[r], G[r], fric[r]
        scale, amp, tl, delay = par[r, 0], par[r, 1], par[r, 2], par[r, 3] > 0.5
        vc = lim[5]
        # the controller sees exactly the plant's state and model: its terms are the plant's
        shared = dm[r] == 1 and not delay and _same(pn, p) and _quiet(noise[r])
        full_c = ctrl[r] >= 2                # SMC, RBF-SMC read C̄; PD, PID only C̄ q̇
        ws_c = wsp if shared else wsd
        for i in range(3):
            q[i], dq[i], I[i] = q0[i], 0.0, 0.0
            qprev[i], dqprev[i] = q0[i], 0.0
            for j in range(3):
                W[i, j] = 0.0
        emax, esq, ecount, tmax, cmax = 0.0, 0.0, 0, 0.0, 0.0
        why = 0
        kdiv = -1
        ok, ca, cp = compiled.terms(p, 1, q, dq, wsp, shared and full_c)   # the plant needs C̄ q̇ only
        worst = max(ca, cp) if ok else np.inf
        for k in range(n):
            # (q, dq) is the state at t[k]; wsp holds its plant terms (RK4's first stage) and P
            if not worst <= lim[2]:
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
            if shared:                       # the plant's terms at this state (ok: the check above)
                okc = ok
            else:
                kk = k - 1 if (delay and k > 0) else k
                for i in range(3):
                    if delay and k > 0:
                        qm[i], dqm[i] = qprev[i] + noise[r, kk, i], dqprev[i] + noise[r, kk, 3 + i]
                    else:
                        qm[i], dqm[i] = q[i] + noise[r, kk, i], dq[i] + noise[r, kk, 3 + i]
                okc, ca, cp = compiled.terms(pn, dm[r], qm, dqm, wsd, full_c)
            if not (okc and ca <= lim[0] and cp <= lim[1]):
                why, kdiv = 1, k
                break
            dtc = 0.0 if k == 0 else t[k] - t[k - 1]
            laws.law_h(ctrl[r], g, ws_c[compiled.W_MB], ws_c[compiled.W_CB], ws_c[compiled.W_H],
                       ws_c[compiled.W_GB], qm if not shared else q, dqm if not shared else dq, qd[k], dqd[k],
                       ddqd[k], dtc, I, W, u)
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
            _dist(amp, SC[k, 0], d3[0])
            _dist(amp, SC[k, 1], d3[1])
            _dist(amp, SC[k, 2], d3[2])
            worst, ok, ca, cp = compiled.rk4(p, 1, q, dq, tau, scale, d3, fr, vc, h, wsp, shared and full_c)
            if not math.isfinite(q[0] + q[1] + q[2] + dq[0] + dq[1] + dq[2]):
                why, kdiv = 4, k + 1
                break
        out[r, 0] = emax
        out[r, 1] = math.sqrt(esq / ecount) if ecount > 0 else 0.0
        out[r, 2] = tmax
        out[r, 3] = cmax
        out[r, 4] = 1.0 if kdiv >= 0 else 0.0
        out[r, 5] = t[kdiv] if kdiv >= 0 else 0.0
        out[r, 6] = why
