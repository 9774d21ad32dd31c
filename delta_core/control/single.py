"""One controller update of ONE robot in one compiled call: design terms (4.11) + the law.

``Controller.update`` costs ~0.1 ms from Python for one robot (input
checks, the design-model kernel, the numpy law on (1, 3) arrays), most of
it call overhead.  A real-time loop that runs one update per received state
(the ROS controller node at 1 kHz) cannot afford that, so ``CompiledUpdate``
runs the same tick as the compiled closed loop (``sim.compiled_loop.run``):
``dynamics.compiled.terms`` of the design model at the measured state, the
refusal of a near-singular state, then ``control.laws.law`` (PD/PID
(4.18)/(4.26), SMC (4.41)/(4.45), RBF-SMC (4.58)–(4.63)) — one numba call.

The controller object stays the reference: its gains are packed once, and
``update`` has its interface, clock (dt = t − t_prev, 0 on the first call)
and refusals with the same messages.  The law's order of operations differs
from the numpy classes' by rounding only (agreement ~1e-16 relative,
tests/core/test_control_single_update.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics import compiled
from ..errors import InputError, SingularityError
from ..jit import HAVE_NUMBA, njit
from . import laws
from .base import JointMeasurement, JointTarget, _as_batch

OK, INPUT_NONFINITE, DESIGN_SINGULAR, TORQUE_NONFINITE = range(4)


@njit(cache=True)
def update_kernel(p, design, code, g, lim, x, dt, I, W, ws, u):
    """u ← τ; x = [q, q̇, qᵈ, q̇ᵈ, q̈ᵈ] (15,); I, W: the PID integral and RBF weights (in place).

    lim = [max_cond_active, max_cond_passive].  Returns (status, cond_active, cond_passive, has P);
    on DESIGN_SINGULAR the platform point (if FK has one) is ws[W_P].
    """
    s = 0.0
    for i in range(15):
        s += x[i]
    if not math.isfinite(s):
        return INPUT_NONFINITE, 0.0, 0.0, False
    q, dq = x[0:3], x[3:6]
    ok, ca, cp = compiled.terms(p, design, q, dq, ws, True)
    if not (ok and ca <= lim[0] and cp <= lim[1]):
        return DESIGN_SINGULAR, ca, cp, ok
    laws.law(code, g, ws[compiled.W_MB], ws[compiled.W_CB], ws[compiled.W_GB], q, dq, x[6:9], x[9:12],
             x[12:15], dt, I, W, u)
    if not math.isfinite(u[0] + u[1] + u[2]):
        return TORQUE_NONFINITE, ca, cp, ok
    return OK, ca, cp, ok


def eligible(controller) -> bool:
    """True for one of the four built-in controllers (exactly its class) where numba is present."""
    from . import REGISTRY
    return HAVE_NUMBA and type(controller) is REGISTRY.get(getattr(controller, "name", None))


class CompiledUpdate:
    """``controller.update`` for ONE robot (arrays (3,)) in one compiled call.

    Holds its own clock and internal state (PID integral, RBF weights), starting
    from ``reset()`` like the controller; ``state`` reads them in the controller's layout.
    """

    def __init__(self, controller):
        if not eligible(controller):
            raise InputError("controller", f"{getattr(controller, 'name', controller)!r} has no compiled "
                             "update (one of the built-in controllers, with numba installed)")
        self.controller = controller
        self.name = controller.name
        self.design_model = controller.design_model
        desc = controller.desc
        self._p = compiled.packed(desc)
        self._code = laws.CODES[controller.name]
        self._g = laws.pack_gains(controller.name, controller.gains)
        self._lim = np.array([desc.max_cond_active, desc.max_cond_passive], dtype=float)
        self._ws = compiled.workspace()
        self._x = np.empty(15)
        self.reset()

    def reset(self) -> None:
        self._t_prev = None
        self._I = np.zeros(3)
        self._W = np.zeros((3, 3))

    @property
    def state(self) -> dict:
        """The controller's internal state in its layout (``Controller.state``)."""
        if self._code == laws.CODES["pid"]:
            return {"integral": self._I[None].copy()}
        if self._code == laws.CODES["rbf-smc"]:
            return {"W": self._W[None].copy()}
        return {}

    def update(self, t: float, desired: JointTarget, measured: JointMeasurement, out=None) -> np.ndarray:
        """τ (3,) as ``Controller.update`` computes it (to rounding); ``out``: an array to write it to."""
        dt = self._dt(t)
        x = self._x
        try:
            x[0:3], x[3:6] = measured.q, measured.dq
            x[6:9], x[9:12], x[12:15] = desired.q, desired.dq, desired.ddq
        except (ValueError, TypeError):
            self._check(desired, measured)
            raise
        u = np.empty(3) if out is None else out
        status, ca, cp, has_P = update_kernel(self._p, self.design_model, self._code, self._g, self._lim, x,
                                              dt, self._I, self._W, self._ws, u)
        if status != OK:
            self._refuse(status, ca, cp, has_P, desired, measured)
        self._t_prev = float(t)
        return u

    def _dt(self, t) -> float:
        if not math.isfinite(t):
            raise InputError("t", f"must be finite, got {t!r}")
        dt = 0.0 if self._t_prev is None else float(t) - self._t_prev
        if dt < 0:
            raise InputError("t", f"went backwards ({t!r} after {self._t_prev!r}); call reset() first")
        return dt

    @staticmethod
    def _check(desired, measured) -> None:
        """The controller's per-field checks: the error names the field (single robot: shape (3,))."""
        for name, a in (("measured.q", measured.q), ("measured.dq", measured.dq), ("desired.q", desired.q),
                        ("desired.dq", desired.dq), ("desired.ddq", desired.ddq)):
            if np.shape(a) != (3,):
                raise InputError(name, f"must have shape (3,) for one robot, got {np.shape(a)}")
            _as_batch(name, a)

    def _refuse(self, status, ca, cp, has_P, desired, measured):
        if status == INPUT_NONFINITE:
            self._check(desired, measured)
        if status == DESIGN_SINGULAR:
            P = self._ws[compiled.W_P].copy() if has_P else None
            raise SingularityError("measured configuration is singular or near-singular "
                                   f"(conditioning {ca:.3g} active, {cp:.3g} passive); "
                                   "no torque can be computed", None, P)
        raise SingularityError("controller produced a non-finite torque")
