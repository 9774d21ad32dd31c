"""The simulated robot (theory §5): forward dynamics in the three active joints.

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

The plant interface that ``sim.closed_loop.simulate`` drives (this Plant and
``sim.baumgarte.BaumgartePlant`` implement it): ``n_robots``, ``start(P0)``
(all robots at rest at P0), ``joints(state)`` (what the controller measures),
``saturate(τ)``, ``step(state, τ, dt)``, and for the record ``batch(states)``,
``observe(state, batched=True)`` and ``residuals(s, ṡ)``.  The integrator is a
strategy object (``sim.integrators``); the compiled-or-numpy choice is the
plant's backend (``dynamics.backend``), made once in ``__post_init__``.

Extension point for uncertain plants: ``friction(q̇) -> τ_f`` (K, 3) and
``damping`` enter ``acceleration`` (the numpy route; the compiled route is
skipped while either is set).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import math

import numpy as np

from ..dynamics import energies, get_model
from ..dynamics.backend import backend
from ..dynamics.reduced import mixed_state, mixed_terms
from ..errors import InputError, SingularityError, check_finite
from ..kinematics import check_pose, conditioning
from .integrators import RK4, Adaptive


def spec_disturbance(desc) -> Callable[[float], np.ndarray]:
    """d(t) = a [sin 20t, cos 20t, sin 20t, cos 20t, …] (12 entries) (§4.3).

    The amplitude a is the robot's scenario data (1 for the 3RUS, 1/3 for the 3PUS).
    """
    from ..robot import scenario_of
    amp = scenario_of(desc).disturbance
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
    with ``rtol``/``atol`` instead.  ``friction``: an optional joint friction
    effort τ_f(q̇) (K, 3), subtracted like ``damping``·q̇.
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
    integrator: object = field(init=False, repr=False, default=None)
    backend: object = field(init=False, repr=False, default=None, compare=False)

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
        integ = RK4(self.substeps) if self.method == "rk4" else Adaptive(self.rtol, self.atol)
        object.__setattr__(self, "integrator", integ)
        # the compiled kernel knows neither damping nor friction: those plants take the numpy route
        numpy_only = bool(self.damping) or self.friction is not None
        object.__setattr__(self, "backend", backend(self.desc, self.model, self.use_compiled and not numpy_only))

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

    # -- the plant interface driven by sim.closed_loop.simulate ---------------
    @property
    def n_robots(self) -> int:
        """Robots in lock-step: one per ``scale`` entry."""
        return int(np.size(np.asarray(self.scale)))

    def initial_state(self, P0, t0: float = 0.0) -> PlantState:
        """At rest at platform point P0 (refused if unreachable or near-singular)."""
        q = check_pose(self.desc, np.asarray(P0, dtype=float))
        return PlantState(float(t0), np.array(q, dtype=float), np.zeros_like(q))

    def start(self, P0) -> PlantState:
        """Every robot at rest at P0, state rows (K, 3)."""
        q = np.tile(self.initial_state(P0).q, (self.n_robots, 1))
        return PlantState(0.0, q, np.zeros_like(q))

    def joints(self, state: PlantState):
        """(q, q̇) the controller measures: the state itself."""
        return state.q, state.dq

    def at(self, state: PlantState, t: float) -> PlantState:
        """The same state on the clock of record t."""
        return PlantState(t, state.q, state.dq)

    def batch(self, states) -> PlantState:
        """Recorded states (T of (K, 3)) as one batch of T·K states (for ``observe(batched=True)``)."""
        return PlantState(0.0, np.asarray([s.q for s in states]).reshape(-1, 3),
                          np.asarray([s.dq for s in states]).reshape(-1, 3))

    def saturate(self, tau):
        """τ clipped to ``torque_limit`` (unchanged without one)."""
        if self.torque_limit is None:
            return tau
        return np.clip(tau, -self.torque_limit, self.torque_limit)

    def coordinates(self, state: PlantState):
        """(s, ṡ) of the plant's model at the state (model layout)."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        single = np.ndim(state.q) == 1
        return (st.s[0], st.ds[0]) if single else (st.s, st.ds)

    def observe(self, state: PlantState, batched: bool = False):
        """(s, ṡ) in the model layout, (K, n) each.

        One state: the backend (the compiled kernel when there is one);
        ``batched=True`` (many states, e.g. a whole recorded run): the
        vectorised closed form.
        """
        q, dq = np.atleast_2d(state.q), np.atleast_2d(state.dq)
        if batched:
            st = mixed_state(self.desc, self.model, q, dq)
            return st.s, st.ds
        return self.backend.coordinates(q, dq)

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
        s, ds = self.coordinates(PlantState(state.t, np.atleast_2d(state.q), np.atleast_2d(state.dq)))
        f, v = self.residuals(s, ds)
        return float(f.max()), float(v.max())

    def energy(self, state: PlantState) -> np.ndarray:
        """Mechanical energy T + π of the nominal model (no scale), (K,) or scalar."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(state.q), np.atleast_2d(state.dq))
        T, V = energies(self.desc, self.model, st.s, st.ds)
        E = T + V
        return E[0] if np.ndim(state.q) == 1 else E

    # -- dynamics -------------------------------------------------------------
    def acceleration(self, t: float, q, dq, tau) -> np.ndarray:
        """q̈ = M̄⁻¹ (τ − scale·h − d̄ − damping·q̇ − τ_f(q̇)), batched (K, 3)."""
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
            rhs = rhs - np.asarray(self.friction(dq), dtype=float)
        if self.disturbance is not None:
            rhs = rhs - np.einsum("nki,nk->ni", st.R, self.disturbance_rows(t, st.s.shape[0]))
        return np.linalg.solve(scale[..., None] * M, rhs[..., None])[..., 0]

    def step(self, state: PlantState, tau, dt: float) -> PlantState:
        """Advance by dt with τ held constant (zero-order hold)."""
        single = np.ndim(state.q) == 1
        q = np.array(state.q, dtype=float, ndmin=2)     # copies: the caller's arrays stay as they are
        dq = np.array(state.dq, dtype=float, ndmin=2)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != q.shape:
            tau = np.broadcast_to(tau, q.shape)
        if self.torque_limit is not None:
            tau = self.saturate(tau)
        if not math.isfinite(tau.sum()):   # one reduction; the detailed check names the sample
            check_finite("torque", tau)
        if not (dt > 0 and np.isfinite(dt)):
            raise InputError("dt", f"must be a positive time step, got {dt!r}")
        q, dq, t = self.integrator.advance(self, state.t, q, dq, tau, dt)
        if not math.isfinite(q.sum() + dq.sum()):
            raise SingularityError(f"the plant state became non-finite at t = {t:.6g} s")
        return PlantState(t, q[0] if single else q, dq[0] if single else dq)

    def disturbance_rows(self, t, K):
        """d at time t in the model layout, one row per robot, (K, n)."""
        if self.disturbance is None:
            return np.zeros((K, self._n))
        d = np.asarray(self.disturbance(t), dtype=float)
        if d.shape[-1] != 12:
            raise InputError("disturbance", f"must return 12 entries (model-1 layout), got {d.shape}")
        if self.model == 2:
            d = d[..., np.r_[0:3, 9:12]]
        return np.broadcast_to(d, (K, self._n))

    def disturbance_stages(self, t, h, K):
        """d at the RK4 stage times t, t + h/2, t + h, (K, 3, n)."""
        if self.disturbance is None:
            return np.zeros((K, 3, self._n))
        return np.stack([self.disturbance_rows(t + c * h, K) for c in (0.0, 0.5, 1.0)], axis=1)

    @property
    def max_conditioning(self) -> float:
        """The refusal threshold of a state's worst conditioning (the description's)."""
        return max(self.desc.max_cond_active, self.desc.max_cond_passive)

    def refuse(self, t, k, K, worst):
        """Raise the SingularityError of robot k of K at conditioning ``worst``."""
        who = f"the plant's robot {k}" if K > 1 else "the plant"
        raise SingularityError(f"{who} reached a singular or near-singular configuration "
                               f"(conditioning {worst:.3g} > {self.max_conditioning:.3g}) at t = {t:.6g} s; "
                               "the model is not valid through it")

    def check_states(self, t, q, dq):
        """Refuse near-singular states (numpy route and adaptive stages)."""
        with np.errstate(all="ignore"):
            P = mixed_state(self.desc, self.model, q, np.zeros_like(q)).P
            act, pas = conditioning(self.desc, q, P)
        worst = np.maximum(act.max(axis=-1), pas)
        if not np.all(worst <= self.max_conditioning):
            k = int(np.argmax(~(worst <= self.max_conditioning)))
            self.refuse(t, k, q.shape[0], float(worst[k]))

    def check_configuration(self, state: PlantState) -> None:
        """Raise SingularityError if the state is too near a singular configuration."""
        q = np.atleast_2d(state.q)
        P = mixed_state(self.desc, self.model, q, np.zeros_like(q)).P
        act, pas = conditioning(self.desc, q, P)
        if np.any(act > self.desc.max_cond_active) or np.any(pas > self.desc.max_cond_passive):
            raise SingularityError(f"plant near a singular configuration at t = {state.t:.6g} s")
