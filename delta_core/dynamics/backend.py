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

The compiled one adds ``state_terms`` (the kernel at one state) and
``rk4_step`` (one RK4 step of one robot in one call).  Nothing else in the
package reads ``HAVE_NUMBA`` to choose a route.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..errors import SingularityError
from ..jit import HAVE_NUMBA
from ..kinematics import conditioning, forward_kinematics
from . import compiled, compiled_id, get_model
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
        self._id_params = compiled_id._params(desc)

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

    def inverse_dynamics_point(self, P, dP, ddP):
        """IK + (3.29) of one platform sample in one compiled call (``compiled_id``), its refusals."""
        P = compiled_id._vec("point", P, (3,))
        dP = compiled_id._vec("velocity", dP, (3,))
        ddP = compiled_id._vec("acceleration", ddP, (3,))
        tau, code, leg, val = compiled_id.point(self._id_params, self.model, P, dP, ddP)
        if code != compiled_id.OK:
            compiled_id._raise(self.desc, code, leg, val, P, None)
        return tau


def backend(desc, model: int, compiled: bool = True) -> NumpyBackend:
    """The backend for one model object: compiled when numba is present and ``compiled`` is asked for."""
    return _backend(desc, int(model), bool(compiled and HAVE_NUMBA))


@lru_cache(maxsize=64)
def _backend(desc, model, use_compiled):
    # a memo of immutable inputs: a backend holds only the description's packed numbers
    return CompiledBackend(desc, model) if use_compiled else NumpyBackend(desc, model)
