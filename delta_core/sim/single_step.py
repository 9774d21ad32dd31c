"""One plant step of ONE robot in one compiled call, and its model-1 coordinates for display.

``Plant.step`` of one robot on the compiled backend costs ~0.1 ms from
Python (copies, broadcasting, the disturbance rows, one numba call per RK4
step, the checks), and a joint-state publisher then asks the model-1
backend for the rod angles and the platform point (one more kernel call).
A wall-clock simulator at 1 kHz (the ROS simulator node) cannot afford
that, so ``SingleStepper`` does the whole step — every RK4 substep
(``dynamics.compiled.rk4``, the function behind ``Plant.step``'s compiled
route) and the coordinates of the end state — in one numba call.  The terms
of the end state, which RK4 evaluates anyway, are kept for the next step's
first stage (the same numbers a fresh evaluation gives), so a step costs four
evaluations instead of five.

The results equal ``Plant.step`` bit for bit (same functions, same inputs,
same order) and the refusals are the plant's (tests/core/test_sim_single_step.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics import compiled
from ..errors import InputError, SingularityError, check_finite
from ..jit import njit
from .plant import Plant, PlantState

OK, PLANT_SINGULAR, PLANT_NONFINITE = range(3)


@njit(cache=True)
def _start_terms(p, model, q, dq, ws, st):
    """Terms at (q, q̇) in ws: reused when st records that ws already holds them (st[0] = 1)."""
    if st[0] > 0.5 and q[0] == st[3] and q[1] == st[4] and q[2] == st[5] \
            and dq[0] == st[6] and dq[1] == st[7] and dq[2] == st[8]:
        return True, st[1], st[2]
    ok, ca, cp = compiled.terms(p, model, q, dq, ws, True)
    _remember(st, ok, ca, cp, q, dq)
    return ok, ca, cp


@njit(cache=True)
def _remember(st, ok, ca, cp, q, dq):
    st[0] = 1.0 if ok else 0.0
    st[1], st[2] = ca, cp
    for i in range(3):
        st[3 + i], st[6 + i] = q[i], dq[i]


@njit(cache=True)
def step_kernel(p, model, q, dq, tau, scale, D, h, cmax, ws, st, fric, ws1, s, ds):
    """D.shape[0] RK4 steps of length h with τ held, in place on (q, q̇), then s, ṡ of the end state.

    D: the disturbance at each step's stage times (n, 3, n_s), model layout; cmax: the refusal
    threshold of the worst conditioning; ws, st: the plant model's workspace and its warm-start
    record [valid, cond_active, cond_passive, q, q̇]; ws1: a workspace for the model-1
    coordinates of a model-2 plant.  s, ṡ: model-1 layout [q, a, b, P] (zeros where FK fails).
    Returns (status, step index, worst conditioning).
    """
    for j in range(D.shape[0]):
        ok, ca, cp = _start_terms(p, model, q, dq, ws, st)
        if not ok:
            return PLANT_SINGULAR, j, np.inf
        c1 = max(ca, cp)
        worst, ok, ca, cp = compiled.rk4(p, model, q, dq, tau, scale, D[j], fric, 0.0, h, ws, True)
        _remember(st, ok, ca, cp, q, dq)
        if not max(c1, worst) <= cmax:
            return PLANT_SINGULAR, j, max(c1, worst)
        if not math.isfinite(q[0] + q[1] + q[2] + dq[0] + dq[1] + dq[2]):
            st[0] = 0.0
            return PLANT_NONFINITE, j, 0.0
    if model == 1:
        ok, ca, cp = _start_terms(p, 1, q, dq, ws, st)
        w = ws
    else:
        ok, ca, cp = compiled.terms(p, 1, q, dq, ws1, True)
        w = ws1
    if ok:
        compiled.coordinates(p, w, 1, q, dq, s, ds)
    else:
        s[:] = 0.0
        ds[:] = 0.0
    return OK, D.shape[0], 0.0


def eligible(plant) -> bool:
    """True where ``Plant.step`` of this plant takes the compiled route for one robot."""
    return (type(plant) is Plant and plant.method == "rk4" and plant.backend.compiled
            and plant.n_robots == 1)


class SingleStepper:
    """``plant.step`` for one robot in one compiled call, plus the model-1 coordinates.

    ``step(state, tau, dt)`` returns what ``plant.step`` returns (a new PlantState; the
    caller's arrays are not touched) and leaves the end state's model-1 coordinates
    [q, a, b, P] and rates in ``s``, ``ds`` (reused arrays: copy what you keep).
    """

    def __init__(self, plant):
        if not eligible(plant):
            raise InputError("plant", "has no single compiled step (one robot, rk4, numba, no damping "
                             "or friction)")
        self.plant = plant
        self._p = compiled.packed(plant.desc)
        self._model = int(plant.model)
        self._scale = float(np.asarray(plant.scale, dtype=float).reshape(-1)[0])
        self._ws, self._ws1 = compiled.workspace(), compiled.workspace()
        self._st = np.zeros(9)
        self._fric = np.zeros(6)
        self._D = {}                  # zero disturbance arrays by substep count
        self.s, self.ds = np.zeros(12), np.zeros(12)
        self._of = (None, None)       # the state arrays s, ds belong to (the last step's result)

    def step(self, state: PlantState, tau, dt: float) -> PlantState:
        plant = self.plant
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (3,):
            tau = np.broadcast_to(tau, (3,))
        if plant.torque_limit is not None:
            tau = plant.saturate(tau)
        if not math.isfinite(tau[0] + tau[1] + tau[2]):
            check_finite("torque", tau)
        if not (dt > 0 and math.isfinite(dt)):
            raise InputError("dt", f"must be a positive time step, got {dt!r}")
        q = np.array(state.q, dtype=float)
        dq = np.array(state.dq, dtype=float)
        n = plant.substeps
        h = dt / n
        D, times = self._disturbance(state.t, h, n)
        status, j, worst = step_kernel(self._p, self._model, q, dq, np.ascontiguousarray(tau), self._scale, D,
                                       h, plant.max_conditioning, self._ws, self._st, self._fric, self._ws1,
                                       self.s, self.ds)
        self._of = (None, None)
        if status == PLANT_SINGULAR:
            plant.refuse(times[j] + h, 0, 1, worst)
        if status == PLANT_NONFINITE:
            raise SingularityError(f"the plant state became non-finite at t = {times[j] + h:.6g} s "
                                   "(it passed through a singular configuration)")
        self._of = (q, dq)
        return PlantState(times[n], q, dq)

    def coordinates(self, q, dq):
        """(s, ṡ) of a state in the model-1 layout [q, a, b, P] (``s``, ``ds``).

        Free for the arrays of the state ``step`` returned last (its end state's, computed in
        the step; they must not have been changed in place), one compiled call otherwise.
        """
        if q is self._of[0] and dq is self._of[1]:
            return self.s, self.ds
        self._of = (None, None)
        q = np.ascontiguousarray(q, dtype=float)
        dq = np.ascontiguousarray(dq, dtype=float)
        step_kernel(self._p, self._model, q, dq, np.zeros(3), self._scale, self._zeros(0), 1.0,
                    np.inf, self._ws, self._st, self._fric, self._ws1, self.s, self.ds)
        return self.s, self.ds

    def _zeros(self, n):
        D = self._D.get(n)
        if D is None:
            D = self._D[n] = np.zeros((n, 3, self.plant._n))
        return D

    def _disturbance(self, t, h, n):
        """D (n, 3, n_s) at the stage times of each RK4 step, and the steps' start times (n + 1)
        accumulated as the plant's integrator does (t + h + h ...)."""
        times = [float(t)]
        for _ in range(n):
            times.append(times[-1] + h)
        if self.plant.disturbance is None:
            return self._zeros(n), times
        D = np.empty((n, 3, self.plant._n))
        for j in range(n):
            D[j] = self.plant.disturbance_stages(times[j], h, 1)[0]
        return D, times
