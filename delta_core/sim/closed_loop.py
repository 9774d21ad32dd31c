"""Closed-loop runs: desired Cartesian path → IK → controller (ZOH) → plant (theory §6).

The controller runs at ``rate_hz`` and its torque is held until the next
tick (zero-order hold); the plant integrates between ticks.  One row of the
result per control tick: the state AT t and the torque applied from t to the
next row (theory §9).  Several robots (a batched Plant, e.g. exact and
perturbed side by side) can share one controller object: every array then
has a case axis after time.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control import JointMeasurement, JointTarget
from ..dynamics.compiled_id import joint_trajectory
from ..errors import InputError
from ..kinematics import inverse_kinematics
from . import compiled_loop as _fast
from .plant import Plant


@dataclass(frozen=True)
class SimulationResult:
    """Recorded run; arrays are (T,) / (T, 3), or (T, K, 3) for K robots in lock-step."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    qd: np.ndarray
    dqd: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    tau: np.ndarray
    residual_f: np.ndarray
    residual_v: np.ndarray
    weights: np.ndarray | None
    wall_time: float
    controller: str
    design_model: int

    def case(self, k: int) -> "SimulationResult":
        """The k-th robot of a lock-step run."""
        pick = lambda a: None if a is None else (a[:, k] if a.ndim >= 3 or (a.ndim == 2 and a.shape[1] != 3) else a)  # noqa: E731
        return SimulationResult(self.t, *(a[:, k] for a in (self.q, self.dq, self.qd, self.dqd, self.x, self.xd, self.tau)),
                                pick(self.residual_f), pick(self.residual_v),
                                None if self.weights is None else self.weights[:, k],
                                self.wall_time, self.controller, self.design_model)

    def summary(self, t_from: float = 1.0) -> dict:
        """Tracking figures over t ≥ t_from (metres / rad or m / N·m or N)."""
        sel = self.t >= t_from - 1e-12
        if not np.any(sel):
            raise InputError("t_from", f"{t_from} s is after the end of the run ({self.t[-1]:.6g} s)")
        ej = np.abs(self.q[sel] - self.qd[sel])
        ep = np.linalg.norm(self.x[sel] - self.xd[sel], axis=-1)
        dtau = np.abs(np.diff(self.tau[sel], axis=0))
        return {
            "max_joint_error": float(ej.max()),
            "rms_joint_error": float(np.sqrt(np.mean(ej ** 2))),
            "max_platform_error": float(ep.max()),
            "rms_platform_error": float(np.sqrt(np.mean(ep ** 2))),
            "final_platform_error": float(ep[-1]),
            "max_abs_torque": float(np.abs(self.tau).max()),
            "max_tick_torque_change": float(dtau.max()) if dtau.size else 0.0,
            "max_constraint_residual": float(max(self.residual_f.max(), self.residual_v.max())),
            "wall_time": float(self.wall_time),
        }


def desired_joints(desc, path, t):
    """(qᵈ, q̇ᵈ, q̈ᵈ, Pᵈ) along a path at times t, by closed-form IK (refuses bad samples)."""
    P, dP, ddP = path.evaluate(np.asarray(t, dtype=float))
    fast = joint_trajectory(desc, P, dP, ddP)     # one compiled call; None: the numpy IK refuses
    if fast is not None:
        return (*fast, np.atleast_2d(P))
    ik = inverse_kinematics(desc, np.atleast_2d(P), np.atleast_2d(dP), np.atleast_2d(ddP))
    return ik.q, ik.dq, ik.ddq, np.atleast_2d(P)


def default_start(desc):
    """The start point P(0) of the robot's scenario (theory §4.3 for the built robots), else None (the path start)."""
    from ..robot import scenario_of
    return scenario_of(desc).start


def run_setup(desc, path, duration, rate_hz, P0):
    """Shared by every closed-loop harness: the tick grid, the desired joints, the start point.

    Returns (dt, n, t, qᵈ, q̇ᵈ, q̈ᵈ, Pᵈ, P0); the whole path is refused before anything moves.
    """
    if not (duration > 0 and rate_hz > 0 and np.isfinite(duration) and np.isfinite(rate_hz)):
        raise InputError("duration/rate", f"must be positive, got {duration!r} s at {rate_hz!r} Hz")
    dt = 1.0 / rate_hz
    n = int(round(duration * rate_hz)) + 1
    t = np.arange(n) * dt
    qd, dqd, ddqd, Pd = desired_joints(desc, path, t)
    if P0 is None:
        P0 = default_start(desc)
        P0 = Pd[0] if P0 is None else P0
    return dt, n, t, qd, dqd, ddqd, Pd, P0


def simulate(desc, controller, path, duration: float, rate_hz: float = 1000.0, P0=None,
             plant=None, progress: Callable[[float], None] | None = None,
             compiled_loop: bool = True) -> SimulationResult:
    """Run ``controller`` on ``plant`` (default: exact model 1) along ``path``.

    The desired joint trajectory is computed up front (the whole path is
    refused if any sample is unreachable or near-singular, before anything
    moves).  ``P0``: the plant's start point, at rest (default: the robot's
    scenario, theory §4.3).  ``plant`` is any object with the plant interface
    (``Plant``, ``sim.baumgarte.BaumgartePlant``; see ``sim.plant``): one loop
    drives both.  ``compiled_loop``: run the ticks in compiled code where that
    computes the same (``sim.compiled_loop.eligible``); False: the Python tick
    loop below, the reference.
    """
    plant = Plant(desc) if plant is None else plant
    dt, n, t, qd, dqd, ddqd, Pd, P0 = run_setup(desc, path, duration, rate_hz, P0)
    if compiled_loop and _fast.eligible(controller, plant):
        q0 = plant.initial_state(P0).q
        return _fast.simulate_ticks(desc, controller, plant, t, qd, dqd, ddqd, Pd, q0, progress)
    K = plant.n_robots
    state = plant.start(P0)
    controller.reset()
    states, TAU, W = [], [], []
    wall0 = time.perf_counter()
    for k in range(n):
        tk = t[k]
        state = plant.at(state, tk)      # the clock of record, not a float sum
        q, dq = plant.joints(state)
        tau = controller.update(tk, JointTarget(qd[k], dqd[k], ddqd[k]), JointMeasurement(q, dq))
        if tau.shape != q.shape:
            tau = np.broadcast_to(tau, q.shape)
        states.append(state)     # plants return new arrays from step: no copies needed
        TAU.append(plant.saturate(tau))
        logged = controller.logged()
        if "W" in logged:
            W.append(np.broadcast_to(logged["W"], (K, 3, 3)).copy())
        if k + 1 < n:
            state = plant.step(state, tau, dt)
        if progress is not None and (k % 100 == 0 or k + 1 == n):
            progress((k + 1) / n)
    wall = time.perf_counter() - wall0
    # dependent coordinates of every recorded state at once (batched closed form)
    S, DS = plant.observe(plant.batch(states), batched=True)
    rf, rv = plant.residuals(S, DS)
    RF, RV = rf.reshape(n, K).max(axis=1), rv.reshape(n, K).max(axis=1)
    S, DS = S.reshape(n, K, -1), DS.reshape(n, K, -1)
    X = S[..., -3:]
    Q, DQ = S[..., 0:3], DS[..., 0:3]
    sq = lambda a: np.asarray(a)[:, 0] if K == 1 else np.asarray(a)  # noqa: E731
    rep = lambda a: a if K == 1 else np.repeat(a[:, None, :], K, axis=1)  # noqa: E731
    return SimulationResult(t, sq(Q), sq(DQ), rep(qd), rep(dqd), sq(X), rep(Pd), sq(TAU),
                            RF, RV, sq(W) if W else None, wall,
                            controller.name, controller.design_model)
