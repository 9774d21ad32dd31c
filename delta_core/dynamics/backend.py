"""Where the compiled-or-numpy choice is made: one backend object per model object (plant, controller).

``backend(desc, model, compiled=True)`` returns a ``CompiledBackend`` (numba
single-state kernel, ``dynamics.compiled``) when numba is present and asked
for, else a ``NumpyBackend`` (the batched reference routes of
``dynamics.reduced``).  Both expose the same methods on batches of states
(q, q̇ of shape (K, 3)):

- ``design_terms(q, dq) -> (M̄, C̄, ḡ)`` of (4.11), refusing near-singular states
  (what a controller needs);
- ``coordinates(q, dq) -> (s, ṡ)`` in the model's layout (what a logger needs);
- ``inverse_dynamics_point(P, dP, ddP) -> τ`` of one platform sample (3.29).

The compiled one adds ``rk4_step`` (one RK4 step of one robot in one call) and
``leg_ik_single``, the family's compiled closed-form leg IK.  Nothing else in
the package reads ``HAVE_NUMBA``.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import SingularityError, UnreachableError
from ..jit import HAVE_NUMBA
from ..kinematics import conditioning, family, forward_kinematics
from . import compiled, get_model
from .reduced import mixed_matrices, mixed_state


class NumpyBackend:
    """The batched numpy routes (the tested reference)."""

    compiled = False

    def __init__(self, desc, model: int):
        get_model(model)
        self.desc = desc
        self.model = int(model)

    def design_terms(self, q, dq):
        """(M̄, C̄, ḡ) at states (K, 3); SingularityError where the state is singular or near it."""
        desc = self.desc
        P = forward_kinematics(desc, q, check=False)
        act, pas = conditioning(desc, q, np.atleast_2d(P))
        if not (np.all(act <= desc.max_cond_active) and np.all(pas <= desc.max_cond_passive)
                and np.all(np.isfinite(P))):
            raise SingularityError("measured configuration is singular or near-singular; "
                                   "no torque can be computed", None, np.atleast_2d(P)[0])
        return mixed_matrices(desc, self.model, q, dq)

    def coordinates(self, q, dq):
        """(s, ṡ) in the model layout at states (K, 3), (K, n) each."""
        st = mixed_state(self.desc, self.model, np.atleast_2d(q), np.atleast_2d(dq))
        return st.s, st.ds

    def inverse_dynamics_point(self, P, dP, ddP):
        from . import inverse_dynamics
        return inverse_dynamics(self.desc, P, dP, ddP, self.model).tau


class CompiledBackend(NumpyBackend):
    """The numba single-state kernel, robot by robot (≈ 10 µs a state)."""

    compiled = True

    def __init__(self, desc, model: int):
        super().__init__(desc, model)
        self.p = compiled.pack(desc)
        self._n = get_model(model).N_COORDS
        self.leg_ik_single = family(desc).leg_ik_single

    def state_terms(self, q, dq):
        """The kernel's (M̄, C̄, ḡ, R, s, ṡ, ok, cond_active, cond_passive) at ONE state (3,)."""
        return compiled.kernel(self.p, self.model, q, dq)

    def design_terms(self, q, dq):
        desc, p, model = self.desc, self.p, self.model
        K = q.shape[0]
        if K == 1:      # the common case, without the stacking below
            M, C, g, _, s, _, ok, ca, cp = compiled.kernel(p, model, q[0], dq[0])
            if ok and ca <= desc.max_cond_active and cp <= desc.max_cond_passive:
                return M[None], C[None], g[None]
        M, C, g = np.empty((K, 3, 3)), np.empty((K, 3, 3)), np.empty((K, 3))
        for k in range(K):
            M[k], C[k], g[k], _, s, _, ok, ca, cp = compiled.kernel(
                p, model, np.ascontiguousarray(q[k]), np.ascontiguousarray(dq[k]))
            if not (ok and ca <= desc.max_cond_active and cp <= desc.max_cond_passive):
                P = s[-3:] if ok else None
                raise SingularityError("measured configuration is singular or near-singular "
                                       f"(conditioning {ca:.3g} active, {cp:.3g} passive); "
                                       "no torque can be computed", k if K > 1 else None, P)
        return M, C, g

    def coordinates(self, q, dq):
        q, dq = np.atleast_2d(q), np.atleast_2d(dq)
        K = q.shape[0]
        S, dS = np.empty((K, self._n)), np.empty((K, self._n))
        for k in range(K):
            out = compiled.kernel(self.p, self.model, np.ascontiguousarray(q[k], dtype=float),
                                  np.ascontiguousarray(dq[k], dtype=float))
            S[k], dS[k] = out[4], out[5]
        return S, dS

    def rk4_step(self, q, dq, tau, scale, d3, h):
        """One RK4 step of ONE robot: (q, q̇, worst conditioning) (see ``compiled.rk4_step``)."""
        return compiled.rk4_step(self.p, self.model, q, dq, tau, scale, d3, h)

    def leg_joints(self, P):
        """The closed-form active joints of one platform point and the worst reach margin."""
        p = self.p
        q = np.empty(3)
        margin = 1.0
        for i in range(3):
            q[i], m = self.leg_ik_single(p[1], p[2], p[3], p[4], p[9 + i], P)
            margin = min(margin, m)
        return q, margin

    def inverse_dynamics_point(self, P, dP, ddP):
        desc = self.desc
        q, margin = self.leg_joints(P)
        tau, _, _, ok, ca, cp = compiled.inverse_dynamics_single(self.p, self.model, q, P, dP, ddP)
        lo, hi = desc.joint_limits
        if margin < 0 or not ok:
            raise UnreachableError("target is outside the workspace (the rod cannot reach)", None, P)
        if np.any(q < lo) or np.any(q > hi):
            leg = int(np.argmax((q < lo) | (q > hi)))
            raise UnreachableError(f"joint {q[leg]:.6g} is outside the joint limits [{lo:.6g}, {hi:.6g}]",
                                   None, P, leg)
        s = compiled.kernel(self.p, 2, q, np.zeros(3))[4]
        if np.abs(s[3:6] - P).max() > 1e-9:
            raise UnreachableError("pose is in the other assembly mode (platform above the plane of the "
                                   "rods' elbow ends); forward kinematics would not return it", None, P)
        if not (ca <= desc.max_cond_active and cp <= desc.max_cond_passive):
            raise SingularityError(f"near a singularity: conditioning {ca:.4g} active, {cp:.4g} passive",
                                   None, P)
        return tau


def backend(desc, model: int, compiled: bool = True) -> NumpyBackend:
    """The backend for one model object: compiled when numba is present and ``compiled`` is asked for."""
    return _backend(desc, int(model), bool(compiled and HAVE_NUMBA))


@lru_cache(maxsize=64)
def _backend(desc, model, use_compiled):
    # a memo of immutable inputs: a backend holds only the description's packed numbers
    return CompiledBackend(desc, model) if use_compiled else NumpyBackend(desc, model)
