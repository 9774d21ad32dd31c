"""The thesis's literal plant: the Baumgarte-stabilised DAE of appendix "xvdot" (theory §5).

State: the n redundant coordinates s and their rates ṡ of model 1 (n = 12,
24 states) or model 2 (n = 6).  At every evaluation, like the Matlab::

    R  = [E; −Φ_z⁻¹ Φ_a]                      (dense inverse, as in the code)
    D  = [Rᵀ M; Φ_s]
    s̈  = D⁻¹ [Rᵀ(τ − C ṡ − g − d);  −Φ̇_s ṡ − 2α Φ_s ṡ − β² f]

with τ = [τ_a; 0] (so Rᵀτ = τ_a), α = 1/0.001, β = √2/0.001 for the exact
plant and α = 40, β = 40√2 for the perturbed one (M, C, g × 1.2 and the
disturbance d).  The constraint rows make f obey f̈ + 2α ḟ + β² f = 0, so f
and Φ_s ṡ = ḟ do not stay zero: they follow the integration error, damped
with time constant 1/α.  That drift is what ``constraint_residual`` reports
(the minimal-coordinate ``Plant`` has none by construction).

Integrated by scipy's ``solve_ivp`` between control ticks (the thesis used
ode45; ``method`` may be any solve_ivp method: "RK45", "DOP853", "LSODA",
"Radau", ...).  It implements the plant interface of ``sim.plant`` (``start``,
``joints``, ``step``, ``saturate``, ``batch``, ``observe``, ``residuals``) on its
2n-coordinate state, so ``sim.closed_loop.simulate`` drives it as it drives
``Plant``; ``simulate`` here only changes the default plant.

This module is the reference the faster plant is measured against, not the
production plant: it is kept deliberately literal (dense matrices, np.linalg.inv).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..dynamics import energies, get_model, matrices
from ..dynamics.reduced import mixed_state
from ..errors import InputError, SingularityError, check_finite
from ..kinematics import conditioning, inverse_kinematics
from . import closed_loop
from .closed_loop import SimulationResult
from .plant import PlantState, spec_disturbance, torque_limits

# thesis constants (appendix xvdot / xvdot_error)
ALPHA_EXACT = 1.0 / 0.001
BETA_EXACT = math.sqrt(2.0) / 0.001
ALPHA_PERTURBED = 40.0
BETA_PERTURBED = 40.0 * math.sqrt(2.0)
METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


@dataclass(frozen=True)
class BaumgarteState:
    """Time, redundant coordinates s and rates ṡ ((n,) or (K, n)); ``nfev``: RHS evaluations so far."""

    t: float
    s: np.ndarray
    ds: np.ndarray
    nfev: int = 0

    @property
    def q(self) -> np.ndarray:
        """Active joints (the first three coordinates in both models)."""
        return self.s[..., 0:3]

    @property
    def dq(self) -> np.ndarray:
        return self.ds[..., 0:3]


@dataclass(frozen=True)
class BaumgartePlant:
    """Model-1 (or model-2) DAE with Baumgarte stabilisation, integrated by solve_ivp.

    ``scale`` multiplies M, C and g (1.2 in the thesis's perturbed case);
    ``disturbance(t)`` returns a generalized force in the model-1 layout (12
    entries, like ``Plant``); ``torque_limit`` saturates τ_a.
    """

    desc: object
    model: int = 1
    scale: float = 1.0
    disturbance: Callable[[float], np.ndarray] | None = None
    torque_limit: np.ndarray | None = None
    alpha: float = ALPHA_EXACT
    beta: float = BETA_EXACT
    method: str = "RK45"
    rtol: float = 1e-8
    atol: float = 1e-10
    max_evaluations: int = 20000   # per step: beyond this the integration is not progressing

    def __post_init__(self):
        get_model(self.model)
        for name in ("scale", "alpha", "beta", "rtol", "atol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(name, f"must be a positive number, got {v!r}")
        if not (isinstance(self.max_evaluations, int) and self.max_evaluations > 0):
            raise InputError("max_evaluations", f"must be a positive integer, got {self.max_evaluations!r}")
        if self.method not in METHODS:
            raise InputError("method", f"must be one of {METHODS}, got {self.method!r}")
        object.__setattr__(self, "torque_limit", torque_limits(self.torque_limit))

    @classmethod
    def perturbed(cls, desc, scale: float = 1.2, **kw) -> "BaumgartePlant":
        """xvdot_error: M, C, g × 1.2, the thesis's disturbance, α = 40, β = 40√2."""
        kw.setdefault("alpha", ALPHA_PERTURBED)
        kw.setdefault("beta", BETA_PERTURBED)
        return cls(desc, scale=scale, disturbance=spec_disturbance(desc), **kw)

    @property
    def n_coords(self) -> int:
        return get_model(self.model).N_COORDS

    # -- states ---------------------------------------------------------------
    def initial_state(self, P0, t0: float = 0.0) -> BaumgarteState:
        """At rest at platform point P0, coordinates from the closed-form IK (refused if unreachable)."""
        P0 = np.asarray(P0, dtype=float)
        ik = inverse_kinematics(self.desc, np.atleast_2d(P0))
        s, _, _ = get_model(self.model).coordinates(self.desc, ik)
        s = s[0] if P0.ndim == 1 else s
        return BaumgarteState(float(t0), np.array(s, dtype=float), np.zeros_like(s))

    def from_plant_state(self, state: PlantState) -> BaumgarteState:
        """The same robot state in redundant coordinates (closed-form, f = 0, Φṡ = 0)."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        single = np.ndim(state.q) == 1
        return BaumgarteState(float(state.t), st.s[0] if single else st.s, st.ds[0] if single else st.ds)

    # -- the plant interface driven by sim.closed_loop.simulate ---------------
    n_robots = 1

    def start(self, P0) -> BaumgarteState:
        """The robot at rest at P0, state rows (1, n)."""
        return self.initial_state(np.atleast_2d(np.asarray(P0, dtype=float)))

    def joints(self, state: BaumgarteState):
        """(q, q̇) the controller measures: the first three coordinates and rates."""
        return state.q, state.dq

    def at(self, state: BaumgarteState, t: float) -> BaumgarteState:
        """The same state on the clock of record t."""
        return replace(state, t=float(t))

    def batch(self, states) -> BaumgarteState:
        """Recorded states as one batch (T·K, n)."""
        n = self.n_coords
        return BaumgarteState(0.0, np.asarray([st.s for st in states]).reshape(-1, n),
                              np.asarray([st.ds for st in states]).reshape(-1, n))

    def observe(self, state: BaumgarteState, batched: bool = False):
        """(s, ṡ) (K, n): they are the state here (drift included)."""
        return np.atleast_2d(state.s), np.atleast_2d(state.ds)

    def residuals(self, s, ds):
        """Per-sample drift (max |f(s)|, max |Φ_s ṡ|) of states (N, n), batched."""
        mod = get_model(self.model)
        f = np.abs(mod.constraints(self.desc, s)).max(axis=-1)
        v = np.abs(np.einsum("nij,nj->ni", mod.constraint_jacobian(self.desc, s), ds)).max(axis=-1)
        return f, v

    def platform(self, state: BaumgarteState) -> np.ndarray:
        """The platform centre is a state coordinate here (the last three)."""
        return np.array(state.s[..., -3:])

    def constraint_residual(self, state: BaumgarteState):
        """(max |f(s)|, max |Φ_s ṡ|): the drift the stabilisation leaves."""
        f, v = self.residuals(*self.observe(state))
        return float(f.max()), float(v.max())

    def energy(self, state: BaumgarteState):
        """T + π of the nominal model at the (possibly drifted) state."""
        T, V = energies(self.desc, self.model, np.atleast_2d(state.s), np.atleast_2d(state.ds))
        E = T + V
        return E[0] if np.ndim(state.s) == 1 else E

    def check_configuration(self, state: BaumgarteState) -> None:
        """Refuse states at or near a singular configuration (same thresholds as the Plant).

        The Matlab has no such check: near Φ_z singular (a rod along its leg's
        y axis, cos γ → 0) or a forward singularity, D⁻¹ blows up and ode45
        crawls; here that is a SingularityError naming the time.
        """
        s = np.atleast_2d(state.s)
        q, P = s[:, 0:3], s[:, -3:]
        act, pas = conditioning(self.desc, q, P)
        if self.model == 1:
            with np.errstate(divide="ignore"):
                pas = np.maximum(pas, 1.0 / np.abs(np.cos(s[:, 6:9])).min(axis=1))
        if not (np.all(act <= self.desc.max_cond_active) and np.all(pas <= self.desc.max_cond_passive)):
            leg = int(np.argmax(act.max(axis=0))) if np.any(act > self.desc.max_cond_active) else None
            raise SingularityError(f"the literal plant is at or near a singular configuration at "
                                   f"t = {state.t:.6g} s (conditioning: active {act.max():.3g}, "
                                   f"passive {pas.max():.3g})", None, P[0], leg)

    # -- dynamics ---------------------------------------------------------------
    def acceleration(self, t: float, s, ds, tau) -> np.ndarray:
        """s̈ of xvdot at a batch of states (K, n), τ_a (K, 3)."""
        mod = get_model(self.model)
        mt = matrices(self.desc, self.model, s, ds)
        M, C, g, Phi = self.scale * mt.M, self.scale * mt.C, self.scale * mt.g, mt.Phi
        dPhi = mod.constraint_jacobian_dot(self.desc, s, ds)
        f = mod.constraints(self.desc, s)
        try:
            Rz = -np.linalg.inv(Phi[:, :, 3:]) @ Phi[:, :, :3]
        except np.linalg.LinAlgError:
            raise SingularityError(f"Φ_z is singular at t = {t:.6g} s (passive singularity)") from None
        K = s.shape[0]
        R = np.concatenate((np.broadcast_to(np.eye(3), (K, 3, 3)), Rz), axis=1)
        Rt = np.swapaxes(R, 1, 2)
        p1 = -np.einsum("kij,kj->ki", C, ds) - g
        p1[:, :3] += tau                                    # τ = [τ_a; 0]
        if self.disturbance is not None:
            d = np.asarray(self.disturbance(t), dtype=float)
            if d.shape[-1] != 12:
                raise InputError("disturbance", f"must return 12 entries (model-1 layout), got {d.shape}")
            if self.model == 2:
                d = d[..., np.r_[0:3, 9:12]]
            p1 = p1 - d
        Phids = np.einsum("kij,kj->ki", Phi, ds)
        p3 = -np.einsum("kij,kj->ki", dPhi, ds) - 2.0 * self.alpha * Phids - self.beta ** 2 * f
        D = np.concatenate((Rt @ M, Phi), axis=1)
        rhs = np.concatenate((np.einsum("kji,kj->ki", R, p1), p3), axis=1)
        try:
            Dinv = np.linalg.inv(D)
        except np.linalg.LinAlgError:
            raise SingularityError(f"D = [RᵀM; Φ_s] is singular at t = {t:.6g} s") from None
        return np.einsum("kij,kj->ki", Dinv, rhs)

    def saturate(self, tau):
        if self.torque_limit is None:
            return tau
        return np.clip(tau, -self.torque_limit, self.torque_limit)

    def step(self, state: BaumgarteState, tau, dt: float) -> BaumgarteState:
        """Advance by dt with τ_a held (zero-order hold): one solve_ivp call."""
        single = np.ndim(state.s) == 1
        s, ds = np.atleast_2d(state.s).astype(float), np.atleast_2d(state.ds).astype(float)
        K, n = s.shape
        tau = self.saturate(np.broadcast_to(np.asarray(tau, dtype=float), (K, 3)))
        check_finite("torque", tau)
        if not (dt > 0 and np.isfinite(dt)):
            raise InputError("dt", f"must be a positive time step, got {dt!r}")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(ds))):
            raise InputError("state", "contains a non-finite value")
        self.check_configuration(state)
        count = [0]

        def rhs(tt, y):
            count[0] += 1
            if count[0] > self.max_evaluations:
                raise SingularityError(f"the integration from t = {state.t:.6g} s needed more than "
                                       f"{self.max_evaluations} evaluations for a {dt:.3g} s step "
                                       "(too stiff for the method, or tolerances too tight)")
            yy = y.reshape(2, K, n)
            with np.errstate(all="ignore"):
                dds = self.acceleration(tt, yy[0], yy[1], tau)
            if not (np.all(np.isfinite(dds)) and np.all(np.isfinite(y))):
                raise SingularityError(f"the DAE became non-finite at t = {tt:.6g} s "
                                       "(singular configuration or unstable integration)")
            return np.concatenate((yy[1], dds)).ravel()

        sol = solve_ivp(rhs, (state.t, state.t + dt), np.concatenate((s, ds)).ravel(),
                        method=self.method, rtol=self.rtol, atol=self.atol)
        if not sol.success:
            raise SingularityError(f"integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        y = sol.y[:, -1].reshape(2, K, n)
        if not np.all(np.isfinite(y)):
            raise SingularityError(f"the DAE state became non-finite at t = {state.t + dt:.6g} s")
        return BaumgarteState(state.t + dt, y[0, 0] if single else y[0], y[1, 0] if single else y[1],
                              state.nfev + int(sol.nfev))


def simulate(desc, controller, path, duration: float, rate_hz: float = 1000.0, P0=None,
             plant: BaumgartePlant | None = None,
             progress: Callable[[float], None] | None = None) -> SimulationResult:
    """The ZOH closed loop of ``sim.closed_loop.simulate`` on the literal plant (one robot).

    The same loop (it drives any plant of the interface), the same rows (the
    state at t and the torque held from t to the next tick), the same
    ``SimulationResult``; ``plant`` defaults to the exact model-1 DAE.
    ``result.weights`` is None unless the controller logs "W".
    """
    return closed_loop.simulate(desc, controller, path, duration, rate_hz, P0,
                                BaumgartePlant(desc) if plant is None else plant, progress)
