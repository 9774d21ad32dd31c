"""Integrators of the minimal-coordinate plant as small strategy objects (theory §5).

An integrator advances the active-joint state (q, q̇) of K robots by one
control period dt with the effort τ held (zero-order hold):
``advance(plant, t, q, dq, tau, dt) -> (q, q̇, t)``.  It asks the plant only
for ``acceleration`` (q̈ of (4.12), numpy, batched), ``check_states``
(refuse near-singular states) and, for the compiled route, its backend's
``rk4_step``.  ``Plant(method="rk4" | "adaptive")`` picks one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SingularityError


@dataclass(frozen=True)
class RK4:
    """Classical fixed-step RK4, ``substeps`` steps per control period.

    On a compiled backend one numba call does a whole step of one robot
    (4 kernel evaluations + the refusal measure); the numpy route does the same
    scheme on the batch.
    """

    substeps: int = 1

    def __post_init__(self):
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InputError("substeps", f"must be an integer >= 1, got {self.substeps!r}")

    def advance(self, plant, t, q, dq, tau, dt):
        if plant.backend.compiled:
            return self._compiled(plant, t, q, dq, tau, dt)
        return self._numpy(plant, t, q, dq, tau, dt)

    def _compiled(self, plant, t, q, dq, tau, dt):
        """RK4 in the compiled kernel, robot by robot (same scheme as the numpy route)."""
        K = q.shape[0]
        scale = np.broadcast_to(np.asarray(plant.scale, dtype=float), (K,))
        h = dt / self.substeps
        step = plant.backend.rk4_step
        for _ in range(self.substeps):
            d3 = plant.disturbance_stages(t, h, K)
            for k in range(K):
                q[k], dq[k], worst = step(q[k], dq[k], np.ascontiguousarray(tau[k]), float(scale[k]),
                                          np.ascontiguousarray(d3[k]), h)
                if not worst <= plant.max_conditioning:
                    plant.refuse(t + h, k, K, worst)
            t = t + h
            if not math.isfinite(q.sum() + dq.sum()):
                raise SingularityError(f"the plant state became non-finite at t = {t:.6g} s "
                                       "(it passed through a singular configuration)")
        return q, dq, t

    def _numpy(self, plant, t, q, dq, tau, dt):
        h = dt / self.substeps
        acc = plant.acceleration
        for _ in range(self.substeps):
            k1q, k1v = dq, acc(t, q, dq, tau)
            k2q, k2v = dq + 0.5 * h * k1v, acc(t + 0.5 * h, q + 0.5 * h * k1q, dq + 0.5 * h * k1v, tau)
            k3q, k3v = dq + 0.5 * h * k2v, acc(t + 0.5 * h, q + 0.5 * h * k2q, dq + 0.5 * h * k2v, tau)
            k4q, k4v = dq + h * k3v, acc(t + h, q + h * k3q, dq + h * k3v, tau)
            q = q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            t = t + h
            plant.check_states(t, q, dq)
        return q, dq, t


@dataclass(frozen=True)
class Adaptive:
    """scipy's DOP853 with ``rtol`` / ``atol`` over each control period (numpy route)."""

    rtol: float = 1e-10
    atol: float = 1e-12
    max_evaluations: int = 200_000

    def advance(self, plant, t, q, dq, tau, dt):
        from scipy.integrate import solve_ivp
        K = q.shape[0]
        evals = [0]

        def rhs(tt, y):
            yy = y.reshape(2, K, 3)
            # refuse the approach to a singularity at once: the adaptive step would
            # otherwise shrink without end
            plant.check_states(tt, yy[0], yy[1])
            evals[0] += 1
            if evals[0] > self.max_evaluations:
                raise SingularityError(f"adaptive integration stalled at t = {tt:.6g} s "
                                       f"(more than {self.max_evaluations} evaluations in one step)")
            return np.concatenate((yy[1], plant.acceleration(tt, yy[0], yy[1], tau))).ravel()

        try:
            sol = solve_ivp(rhs, (t, t + dt), np.concatenate((q, dq)).ravel(), method="DOP853",
                            rtol=self.rtol, atol=self.atol)
        except np.linalg.LinAlgError:
            raise SingularityError(f"the plant reached a singular configuration near t = {t:.6g} s") from None
        if not sol.success:
            raise SingularityError(f"integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        y = sol.y[:, -1].reshape(2, K, 3)
        return y[0], y[1], t + dt
