"""Many closed-loop runs in one compiled call (numba): the study engine.

``simulate`` (closed_loop.py) is the reference: a Python loop over ticks that
calls the controller object and ``Plant.step``.  For studies of thousands of
perturbed plants its per-tick Python overhead dominates, so this module runs
N robots along one desired joint trajectory in a single compiled call:

    per tick:  measurement (+ noise, optional one-tick delay)
               → control law on the *design* model (PD (4.18), PID (4.26),
                 SMC (4.45), RBF-SMC (4.58)–(4.63): ``control.laws``, the
                 compiled form of the controller classes)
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
from ..control.laws import CODES as CONTROLLER_CODES
from ..control.laws import pack_gains
from ..errors import InputError
from ..kinematics.compiled import pack
from ..robot import scenario_of
from .batch_kernel import run as _run
REASONS = ("", "controller: singular or near-singular measured configuration",
           "controller: non-finite torque",
           "plant: singular or near-singular configuration",
           "plant: non-finite state", "platform error above the divergence bound")
FRICTION_SPEED = 1e-3   # rad/s (m/s): v_c of the smooth Coulomb term tanh(q̇ / v_c)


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
    pp = np.stack([pack(c.plant_desc) for c in cases])
    ctrl = np.array([CONTROLLER_CODES[c.controller] for c in cases], dtype=np.int64)
    G = np.stack([pack_gains(c.controller, load_gains(c.controller, desc, c.design_model, c.gains)) for c in cases])
    dm = np.array([int(c.design_model) for c in cases], dtype=np.int64)
    fam = scenario_of(desc).disturbance        # the robot's d(t) amplitude (1 for the 3RUS, 1/3 for the 3PUS)
    par = np.array([[c.scale, c.disturbance * fam, c.torque_limit, 1.0 if c.delay else 0.0] for c in cases])
    fric = np.array([np.r_[np.broadcast_to(c.viscous, 3), np.broadcast_to(c.coulomb, 3)] for c in cases], dtype=float)
    noise = np.stack([noise_stream(c, n) for c in cases])
    lim = np.array([desc.max_cond_active, desc.max_cond_passive, max(desc.max_cond_active, desc.max_cond_passive),
                    t_from - 1e-12, diverge_error, FRICTION_SPEED])
    nrec = n if record else 1
    Q, DQ, TAU, X = (np.zeros((N, nrec, 3)) for _ in range(4))
    out = np.zeros((N, 7))
    _run(pack(desc), pp, dm, ctrl, G, par, fric, noise, t, qd, dqd, ddqd, Pd, q0, lim, dt,
         record, Q, DQ, TAU, X, out)
    div = out[:, 4] > 0
    reason = tuple(REASONS[int(r)] for r in out[:, 6])
    rec = dict(q=Q, dq=DQ, tau=TAU, x=X) if record else {}
    return BatchResult(out[:, 0], out[:, 1], out[:, 2], out[:, 3], div, np.where(div, out[:, 5], np.nan),
                       reason, t, **rec)
