"""The simulated robot (SPEC §5): forward dynamics in the three active joints.

The plant integrates the mixed-coordinate ODE M̄(q) q̈ = τ − h(q, q̇) − d̄
(4.12), h = C̄ q̇ + ḡ, on the state (q, q̇) only; the dependent coordinates
(rod angles, platform) are recovered in closed form at every evaluation.
So f(s) = 0 and Φ_s ṡ = 0 hold to rounding by construction (the drift is
still measured and reported), unlike the Baumgarte-stabilised 12-coordinate
DAE of the thesis (``sim.baumgarte``), which is kept as the literal reference.

A plant may be perturbed — M, C and g scaled by ``scale`` (1.2 in the thesis)
— and disturbed by an additive generalized force d(t) in the model-1 layout
(12 entries), and may saturate its actuators at ``torque_limit``.
Everything is batched: q, q̇ of shape (K, 3) run K robots in lock-step.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import math

import numpy as np

from ..dynamics import compiled, energies, get_model
from ..dynamics.reduced import mixed_state, mixed_terms
from ..errors import InputError, SingularityError, check_finite
from ..kinematics import check_pose, conditioning


def spec_disturbance(desc) -> Callable[[float], np.ndarray]:
    """d(t) = [sin 20t, cos 20t, sin 20t, cos 20t, …] (12 entries; ×1/3 for the 3PUS) (§4.3)."""
    amp = 1.0 / 3.0 if desc.family == "pus" else 1.0
    ms = amp * np.tile([1.0, 0.0], 6)
    mc = amp * np.tile([0.0, 1.0], 6)

    def d(t: float) -> np.ndarray:
        return math.sin(20.0 * t) * ms + math.cos(20.0 * t) * mc

    # the same values at many times at once, for the compiled tick loop (sim/compiled_loop.py)
    d.at_times = lambda ts: np.sin(20.0 * ts)[:, None] * ms + np.cos(20.0 * ts)[:, None] * mc
    return d


def torque_limits(value):
    """Validated actuator limits (3,) (one number for all joints), or None for no saturation."""
    if value is None:
        return None
    lim = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(lim > 0):
        raise InputError("torque_limit", f"must be positive, got {value!r}")
    return lim


@dataclass(frozen=True)
class PlantState:
    """Time and active-joint state; q, dq have shape (3,) or (K, 3)."""

    t: float
    q: np.ndarray
    dq: np.ndarray


@dataclass(frozen=True)
class Plant:
    """Model-1 (or model-2) robot integrated with fixed-step RK4 or adaptive DOP853.

    ``substeps``: RK4 steps per ``step`` call (the control period is apart
    from the integrator's step); ``method="adaptive"`` uses scipy's DOP853
    with ``rtol``/``atol`` instead.
    """

    desc: object
    model: int = 1
    scale: float = 1.0
    disturbance: Callable[[float], np.ndarray] | None = None
    torque_limit: np.ndarray | None = None
    substeps: int = 1
    method: str = "rk4"
    rtol: float = 1e-10
    atol: float = 1e-12
    damping: float = 0.0
    use_compiled: bool = True   # the numba kernel; False forces the numpy reference route
    friction: Callable[[np.ndarray], np.ndarray] | None = None   # τ_f(q̇) (K, 3): joint friction (numpy route)
    _n: int = field(init=False, repr=False, default=12)

    def __post_init__(self):
        get_model(self.model)
        object.__setattr__(self, "_n", get_model(self.model).N_COORDS)
        sc = np.asarray(self.scale, dtype=float)
        if not (np.all(np.isfinite(sc)) and np.all(sc > 0)):
            raise InputError("scale", f"must be positive factor(s), got {self.scale!r}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InputError("substeps", f"must be an integer >= 1, got {self.substeps!r}")
        if self.method not in ("rk4", "adaptive"):
            raise InputError("method", f"must be 'rk4' or 'adaptive', got {self.method!r}")
        object.__setattr__(self, "torque_limit", torque_limits(self.torque_limit))

    @classmethod
    def perturbed(cls, desc, scale: float = 1.2, **kw) -> "Plant":
        """The thesis's perturbed plant: M, C, g × 1.2 and the sin/cos disturbance."""
        return cls(desc, scale=scale, disturbance=spec_disturbance(desc), **kw)

    @classmethod
    def exact_and_perturbed(cls, desc, scale: float = 1.2, **kw) -> "Plant":
        """Two robots in lock-step: row 0 exact, row 1 perturbed (for side-by-side runs)."""
        d = spec_disturbance(desc)

        def both(t):
            rows = np.zeros((2, 12))   # a fresh array per call: callers may keep several
            rows[1] = d(t)
            return rows

        return cls(desc, scale=(1.0, scale), disturbance=both, **kw)

    # -- state helpers -------------------------------------------------------
    def initial_state(self, P0, t0: float = 0.0) -> PlantState:
        """At rest at platform point P0 (refused if unreachable or near-singular)."""
        q = check_pose(self.desc, np.asarray(P0, dtype=float))
        return PlantState(float(t0), np.array(q, dtype=float), np.zeros_like(q))

    def coordinates(self, state: PlantState):
        """(s, ṡ) of the plant's model at the state (model layout)."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        single = np.ndim(state.q) == 1
        return (st.s[0], st.ds[0]) if single else (st.s, st.ds)

    def observe(self, state: PlantState, batched: bool = False):
        """(s, ṡ) in the model layout, (K, n) each.

        One state: the compiled kernel; ``batched=True`` (many states, e.g. a
        whole recorded run): the vectorised closed form.
        """
        q, dq = np.atleast_2d(state.q), np.atleast_2d(state.dq)
        if batched or not (compiled.HAVE_NUMBA and self.use_compiled):
            st = mixed_state(self.desc, self.model, q, dq)
            return st.s, st.ds
        K = q.shape[0]
        S, dS = np.empty((K, self._n)), np.empty((K, self._n))
        for k in range(K):
            out = compiled.mixed_matrices_single(self.desc, self.model, q[k], dq[k])
            S[k], dS[k] = out[4], out[5]
        return S, dS

    def residuals(self, s, ds):
        """Per-sample drift (max |f(s)|, max |Φ_s ṡ|) of states (N, n), batched."""
        mod = get_model(self.model)
        f = np.abs(mod.constraints(self.desc, s)).max(axis=-1)
        v = np.abs(np.einsum("nij,nj->ni", mod.constraint_jacobian(self.desc, s), ds)).max(axis=-1)
        return f, v

    def platform(self, state: PlantState) -> np.ndarray:
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        return st.P[0] if np.ndim(state.q) == 1 else st.P

    def constraint_residual(self, state: PlantState):
        """(max |f(s)|, max |Φ_s ṡ|): the drift of the position and velocity constraints."""
        mod = get_model(self.model)
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        f = np.abs(mod.constraints(self.desc, st.s)).max()
        v = np.abs(np.einsum("nij,nj->ni", mod.constraint_jacobian(self.desc, st.s), st.ds)).max()
        return float(f), float(v)

    def energy(self, state: PlantState) -> np.ndarray:
        """Mechanical energy T + π of the nominal model (no scale), (K,) or scalar."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        T, V = energies(self.desc, self.model, st.s, st.ds)
        E = T + V
        return E[0] if np.ndim(state.q) == 1 else E

    # -- dynamics -------------------------------------------------------------
    def acceleration(self, t: float, q, dq, tau) -> np.ndarray:
        """q̈ = M̄⁻¹ (τ − scale·h − d̄ − damping·q̇), batched (K, 3)."""
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            raise SingularityError(f"the plant state became non-finite at t = {t:.6g} s "
                                   "(it passed through a singular configuration)")
        with np.errstate(all="ignore"):
            st = mixed_state(self.desc, self.model, q, dq)
        if not np.all(np.isfinite(st.s)):
            raise SingularityError("the plant reached a configuration with no platform position "
                                   f"(t = {t:.6g} s)")
        with np.errstate(all="ignore"):
            M, h, _ = mixed_terms(self.desc, self.model, q, dq, st)
        scale = np.asarray(self.scale, dtype=float).reshape(-1, 1)   # one per robot, or shared
        rhs = tau - scale * h - self.damping * dq
        if self.friction is not None:
            rhs = rhs - self.friction(dq)
        if self.disturbance is not None:
            rhs = rhs - np.einsum("nki,nk->ni", st.R, self._disturbance_rows(t, st.s.shape[0]))
        return np.linalg.solve(scale[..., None] * M, rhs[..., None])[..., 0]

    def _saturate(self, tau):
        if self.torque_limit is None:
            return tau
        return np.clip(tau, -self.torque_limit, self.torque_limit)

    def step(self, state: PlantState, tau, dt: float) -> PlantState:
        """Advance by dt with τ held constant (zero-order hold)."""
        single = np.ndim(state.q) == 1
        q = np.array(state.q, dtype=float, ndmin=2)     # copies: the caller's arrays stay as they are
        dq = np.array(state.dq, dtype=float, ndmin=2)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != q.shape:
            tau = np.broadcast_to(tau, q.shape)
        if self.torque_limit is not None:
            tau = self._saturate(tau)
        if not math.isfinite(tau.sum()):   # one reduction; the detailed check names the sample
            check_finite("torque", tau)
        if not (dt > 0 and np.isfinite(dt)):
            raise InputError("dt", f"must be a positive time step, got {dt!r}")
        t = state.t
        if self.method == "rk4" and compiled.HAVE_NUMBA and self.use_compiled and not self.damping and self.friction is None:
            q, dq, t = self._rk4_compiled(t, q, dq, tau, dt)
        elif self.method == "rk4":
            q, dq, t = self._rk4_numpy(t, q, dq, tau, dt)
        else:
            from scipy.integrate import solve_ivp
            K = q.shape[0]

            evals = [0]

            def rhs(tt, y):
                yy = y.reshape(2, K, 3)
                # refuse the approach to a singularity at once: the adaptive step would
                # otherwise shrink without end
                self._check_states(tt, yy[0], yy[1])
                evals[0] += 1
                if evals[0] > 200_000:
                    raise SingularityError(f"adaptive integration stalled at t = {tt:.6g} s "
                                           "(more than 200000 evaluations in one step)")
                return np.concatenate((yy[1], self.acceleration(tt, yy[0], yy[1], tau))).ravel()

            try:
                sol = solve_ivp(rhs, (t, t + dt), np.concatenate((q, dq)).ravel(), method="DOP853",
                                rtol=self.rtol, atol=self.atol)
            except np.linalg.LinAlgError:
                raise SingularityError(f"the plant reached a singular configuration near t = {t:.6g} s") from None
            if not sol.success:
                raise SingularityError(f"integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
            y = sol.y[:, -1].reshape(2, K, 3)
            q, dq, t = y[0], y[1], t + dt
        if not math.isfinite(q.sum() + dq.sum()):
            raise SingularityError(f"the plant state became non-finite at t = {t:.6g} s")
        return PlantState(t, q[0] if single else q, dq[0] if single else dq)

    def _disturbance_rows(self, t, K):
        """d at time t in the model layout, one row per robot, (K, n)."""
        if self.disturbance is None:
            return np.zeros((K, self._n))
        d = np.asarray(self.disturbance(t), dtype=float)
        if d.shape[-1] != 12:
            raise InputError("disturbance", f"must return 12 entries (model-1 layout), got {d.shape}")
        if self.model == 2:
            d = d[..., np.r_[0:3, 9:12]]
        return np.broadcast_to(d, (K, self._n))

    def _rk4_compiled(self, t, q, dq, tau, dt):
        """RK4 in the compiled kernel, robot by robot (same scheme as the numpy route)."""
        p = compiled.packed(self.desc)
        K = q.shape[0]
        scale = np.broadcast_to(np.asarray(self.scale, dtype=float), (K,))
        h = dt / self.substeps
        for _ in range(self.substeps):
            if self.disturbance is None:
                d3 = np.zeros((K, 3, self._n))
            else:
                d3 = np.stack([self._disturbance_rows(t + c * h, K) for c in (0.0, 0.5, 1.0)], axis=1)
            for k in range(K):
                q[k], dq[k], worst = compiled.rk4_step(p, self.model, q[k], dq[k], np.ascontiguousarray(tau[k]),
                                                       float(scale[k]), np.ascontiguousarray(d3[k]), h)
                if not worst <= self._max_cond:
                    self._refuse(t + h, k, K, worst)
            t = t + h
            if not math.isfinite(q.sum() + dq.sum()):
                raise SingularityError(f"the plant state became non-finite at t = {t:.6g} s "
                                       "(it passed through a singular configuration)")
        return q, dq, t

    @property
    def _max_cond(self) -> float:
        return max(self.desc.max_cond_active, self.desc.max_cond_passive)

    def _refuse(self, t, k, K, worst):
        who = f"the plant's robot {k}" if K > 1 else "the plant"
        raise SingularityError(f"{who} reached a singular or near-singular configuration "
                               f"(conditioning {worst:.3g} > {self._max_cond:.3g}) at t = {t:.6g} s; "
                               "the model is not valid through it")

    def _check_states(self, t, q, dq):
        """Refuse near-singular states (numpy route and adaptive stages)."""
        with np.errstate(all="ignore"):
            P = mixed_state(self.desc, self.model, q, np.zeros_like(q)).P
            act, pas = conditioning(self.desc, q, P)
        worst = np.maximum(act.max(axis=-1), pas)
        if not np.all(worst <= self._max_cond):
            k = int(np.argmax(~(worst <= self._max_cond)))
            self._refuse(t, k, q.shape[0], float(worst[k]))

    def _rk4_numpy(self, t, q, dq, tau, dt):
        h = dt / self.substeps
        for _ in range(self.substeps):
            k1q, k1v = dq, self.acceleration(t, q, dq, tau)
            k2q, k2v = dq + 0.5 * h * k1v, self.acceleration(t + 0.5 * h, q + 0.5 * h * k1q, dq + 0.5 * h * k1v, tau)
            k3q, k3v = dq + 0.5 * h * k2v, self.acceleration(t + 0.5 * h, q + 0.5 * h * k2q, dq + 0.5 * h * k2v, tau)
            k4q, k4v = dq + h * k3v, self.acceleration(t + h, q + h * k3q, dq + h * k3v, tau)
            q = q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            t = t + h
            self._check_states(t, q, dq)
        return q, dq, t

    def check_configuration(self, state: PlantState) -> None:
        """Raise SingularityError if the state is too near a singular configuration."""
        q = np.atleast_2d(state.q)
        P = mixed_state(self.desc, self.model, q, np.zeros_like(q)).P
        act, pas = conditioning(self.desc, q, P)
        if np.any(act > self.desc.max_cond_active) or np.any(pas > self.desc.max_cond_passive):
            raise SingularityError(f"plant near a singular configuration at t = {state.t:.6g} s")
