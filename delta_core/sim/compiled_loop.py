"""The closed loop in compiled code: control law + all RK4 stages + the record, many ticks per call.

``closed_loop.simulate`` drives any controller and plant tick by tick from
Python; that loop is the reference.  For the common case — a ``Plant`` of one
robot integrated by fixed-step RK4 and one of the four built-in controllers
(PD, PID, SMC, RBF-SMC) — this module runs the same ticks inside one numba
function, with the same equations taken from the same places:

* the design model's M̄, C̄, ḡ (4.11) and the plant's RK4 step are
  ``dynamics.compiled.terms`` and ``rk4``, the functions behind the backend's
  ``kernel`` and ``rk4_step`` that ``Controller.model_terms`` and the plant's
  ``integrators.RK4`` call;
* the control laws are ``control.laws.law`` (PD/PID (4.18)/(4.26), SMC
  (4.41)/(4.45), RBF-SMC (4.58)–(4.63)), the compiled form of the controller
  classes, in the same order of operations;
* the refusals (singular measured state, non-finite torque, plant through a
  singular configuration) are the reference's, with the same messages.

The disturbance d(t) (a Python callable) is evaluated up front at the RK4
stage times.  Trajectories equal the reference route's to 1e-12 m
(tests/core/test_sim_compiled_loop.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..control import laws
from ..dynamics import compiled
from ..errors import SingularityError
from ..jit import njit

LAWS = laws.CODES
OK, DESIGN_SINGULAR, TORQUE_NONFINITE, PLANT_SINGULAR, PLANT_NONFINITE = range(5)
BLOCK = 100     # ticks per call when a progress callback wants to be told


def eligible(controller, plant) -> bool:
    """True where the compiled loop computes exactly what the Python loop would."""
    from ..control import REGISTRY
    from .plant import Plant
    # plant.backend.compiled: numba present, asked for, and no numpy-only term (damping, friction)
    return (type(plant) is Plant and plant.method == "rk4" and plant.backend.compiled
            and plant.n_robots == 1
            and type(controller) is REGISTRY.get(getattr(controller, "name", None)))


@njit(cache=True)
def run(p, design, model, law, G, lim, k0, k1, t, qd, dqd, ddqd, D, scale, substeps, dt, st, I, W,
        Q, DQ, TAU, WREC, S, DS):
    """Ticks k0 ≤ k < k1; state st = [q, q̇, t_prev, first] carried between calls.

    Returns (code, tick, a, b, P (3,), has P): code OK or the refusal at ``tick`` with its figures.
    lim = [max_cond_active, max_cond_passive, has torque limit, τ_max (3)].  S, DS: the plant
    model's coordinates of every recorded state (from the terms the tick evaluates anyway).
    """
    q = st[0:3].copy()
    dq = st[3:6].copy()
    tau = np.empty(3)
    tsat = np.empty(3)
    P = np.zeros(3)
    fric = np.zeros(6)
    n = t.shape[0]
    max_cond = max(lim[0], lim[1])
    h = dt / substeps
    wsp = compiled.workspace()                       # the plant model at the current state
    wsd = wsp if design == model else compiled.workspace()
    okp, cap, cpp = compiled.terms(p, model, q, dq, wsp, True)
    for k in range(k0, k1):
        tk = t[k]
        dtc = 0.0 if st[7] > 0.5 else tk - st[6]
        st[6], st[7] = tk, 0.0
        if design == model:                          # the design terms are the plant's at this state
            ok, ca, cp = okp, cap, cpp
        else:
            ok, ca, cp = compiled.terms(p, design, q, dq, wsd, True)
        if not (ok and ca <= lim[0] and cp <= lim[1]):
            if ok:
                P[:] = wsd[compiled.W_P]
            return DESIGN_SINGULAR, k, ca, cp, P, 1.0 if ok else 0.0
        laws.law(law, G, wsd[compiled.W_MB], wsd[compiled.W_CB], wsd[compiled.W_GB], q, dq, qd[k], dqd[k],
                 ddqd[k], dtc, I, W, tau)
        if not math.isfinite(tau[0] + tau[1] + tau[2]):
            return TORQUE_NONFINITE, k, 0.0, 0.0, P, 0.0
        for i in range(3):
            tsat[i] = min(max(tau[i], -lim[3 + i]), lim[3 + i]) if lim[2] > 0.5 else tau[i]
            Q[k, i], DQ[k, i], TAU[k, i] = q[i], dq[i], tsat[i]
        WREC[k] = W
        compiled.coordinates(p, wsp, model, q, dq, S[k], DS[k])
        if k + 1 < n:
            tt = tk
            for j in range(substeps):
                c1 = max(cap, cpp) if okp else np.inf
                worst, okp, cap, cpp = compiled.rk4(p, model, q, dq, tsat, scale, D[k, j], fric, 0.0, h, wsp,
                                                   True)
                worst = max(c1, worst)
                if not worst <= max_cond:
                    return PLANT_SINGULAR, k, tt + h, worst, P, 0.0
                tt = tt + h
                if not math.isfinite(q[0] + q[1] + q[2] + dq[0] + dq[1] + dq[2]):
                    return PLANT_NONFINITE, k, tt, 0.0, P, 0.0
    st[0:3], st[3:6] = q, dq
    return OK, k1, 0.0, 0.0, P, 0.0


def _disturbance(plant, t, dt):
    """d at the RK4 stage times of every tick, in the plant's layout: (n, substeps, 3, n_s).

    The same times as ``integrators.RK4`` (t + c h, t advanced by h per substep), the same
    layout as ``Plant.disturbance_rows``; d is called directly (its shape checked once).
    """
    n, m = t.size, plant.substeps
    D = np.zeros((n, m, 3, plant._n))
    if plant.disturbance is None or n < 2:
        return D
    plant.disturbance_rows(float(t[0]), 1)           # the shape check and its refusal
    cols = np.r_[0:3, 9:12] if plant.model == 2 else np.arange(12)
    d = plant.disturbance
    h = dt / m
    rows = np.empty((n - 1, m, 3, 12))
    at_times = getattr(d, "at_times", None)
    if at_times is not None:                         # the same values, in one numpy call
        tt = np.array(t[:-1], dtype=float)
        for j in range(m):
            for c, frac in enumerate((0.0, 0.5, 1.0)):
                rows[:, j, c] = at_times(tt + frac * h)
            tt = tt + h
        D[:-1] = rows[..., cols]
        return D
    for k in range(n - 1):
        tt = t[k]
        for j in range(m):
            rows[k, j, 0], rows[k, j, 1], rows[k, j, 2] = d(tt), d(tt + 0.5 * h), d(tt + h)
            tt = tt + h
    D[:-1] = rows[..., cols]
    return D


def _refuse(desc, plant, code, k, a, b, P, has_P):
    if code == DESIGN_SINGULAR:
        raise SingularityError("measured configuration is singular or near-singular "
                               f"(conditioning {a:.3g} active, {b:.3g} passive); "
                               "no torque can be computed", None, P.copy() if has_P else None)
    if code == TORQUE_NONFINITE:
        raise SingularityError("controller produced a non-finite torque")
    if code == PLANT_SINGULAR:
        plant.refuse(a, 0, 1, b)
    raise SingularityError(f"the plant state became non-finite at t = {a:.6g} s "
                           "(it passed through a singular configuration)")


def run_ticks(desc, controller, plant, t, qd, dqd, ddqd, q0, progress=None):
    """The tick loop of ``simulate`` for one robot: (Q, DQ, TAU, W or None, S, DS), each (n, ...)."""
    n = t.size
    dt = float(t[1] - t[0]) if n > 1 else 1.0
    lim = np.zeros(6)
    lim[0], lim[1] = desc.max_cond_active, desc.max_cond_passive
    if plant.torque_limit is not None:
        lim[2], lim[3:6] = 1.0, plant.torque_limit
    D = _disturbance(plant, t, dt)
    st = np.zeros(8)
    st[0:3], st[7] = q0, 1.0
    I = np.zeros(3)
    W = np.zeros((3, 3))
    Q, DQ, TAU, WREC = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3))
    S, DS = np.empty((n, plant._n)), np.empty((n, plant._n))
    controller.reset()
    p = compiled.packed(desc)
    G = laws.pack_gains(controller.name, controller.gains)
    law = LAWS[controller.name]
    qd, dqd, ddqd = (np.ascontiguousarray(a, dtype=float) for a in (qd, dqd, ddqd))
    step = n if progress is None else BLOCK
    for k0 in range(0, n, step):
        k1 = min(n, k0 + step)
        code, k, a, b, P, has_P = run(p, controller.design_model, plant.model, law, G, lim, k0, k1, t, qd, dqd,
                                      ddqd, D, float(plant.scale), plant.substeps, dt, st, I, W, Q, DQ, TAU, WREC,
                                      S, DS)
        if code != OK:
            _sync(controller, law, st, I, W)
            _refuse(desc, plant, code, k, a, b, P, has_P)
        if progress is not None:
            progress(k1 / n)
    _sync(controller, law, st, I, W)
    return Q, DQ, TAU, (WREC if law == 3 else None), S, DS


def _sync(controller, law, st, I, W):
    """Leave the controller object as the Python loop would (clock, integral, weights)."""
    state = {"integral": I[None].copy()} if law == 1 else ({"W": W[None].copy()} if law == 3 else {})
    controller.restore(None if st[7] > 0.5 else float(st[6]), **state)


def simulate_ticks(desc, controller, plant, t, qd, dqd, ddqd, Pd, q0, progress=None):
    """``closed_loop.simulate`` from its set-up on: the compiled ticks, then the same record."""
    import time

    from .closed_loop import SimulationResult
    wall0 = time.perf_counter()
    Q, DQ, TAU, W, S, DS = run_ticks(desc, controller, plant, t, qd, dqd, ddqd, q0, progress)
    wall = time.perf_counter() - wall0
    rf, rv = plant.residuals(S, DS)
    return SimulationResult(t, Q, DQ, qd, dqd, S[:, -3:], Pd, TAU, rf, rv, W, wall,
                            controller.name, controller.design_model)
