"""Controller interface (ros2_control / dm_control style): reset, then update.

``update(t, desired, measured) -> τ`` with t in float seconds, desired a
JointTarget (q, q̇, q̈ of the active joints) and measured a JointMeasurement
(q, q̇).  All arrays are (3,) or batched (K, 3); the controller's internal
state (integral, network weights) is owned by the object and exposed as
``state``.  The model terms M̄, C̄, ḡ of (4.11) come from the *design* model
(1 or 2) at the measured state — the controller never sees the plant.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..dynamics.backend import backend
from ..errors import InputError, SingularityError


@dataclass(frozen=True)
class JointTarget:
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


@dataclass(frozen=True)
class JointMeasurement:
    q: np.ndarray
    dq: np.ndarray


def _as_batch(name, a, K=None):
    a = np.asarray(a, dtype=float)
    b = np.atleast_2d(a)
    if b.ndim != 2 or b.shape[1] != 3 or (K is not None and b.shape[0] != K):
        raise InputError(name, f"must have shape (3,) or (K, 3), got {a.shape}")
    if not np.all(np.isfinite(b)):
        bad = int(np.argwhere(~np.isfinite(b))[0, 0])
        raise InputError(name, "contains a non-finite value", bad if a.ndim == 2 else None)
    return b


class Controller:
    """Base class: checks inputs, evaluates the design model, keeps the clock."""

    name = "base"

    def __init__(self, desc, design_model: int = 1, gains=None):
        if int(design_model) not in (1, 2):
            raise InputError("design_model", f"must be 1 or 2, got {design_model!r}")
        self.desc = desc
        self.design_model = int(design_model)
        self.gains = gains
        self._backend = backend(desc, self.design_model)   # compiled or numpy, chosen once
        self.reset()

    def reset(self) -> None:
        self._t_prev = None
        self._state = {}

    @property
    def state(self) -> dict:
        """A copy of the internal state (arrays), for logging and tests."""
        return {k: np.array(v) for k, v in self._state.items()}

    def restore(self, t_prev: float | None, **state) -> None:
        """Set the clock of the last update and internal state arrays (e.g. after a compiled run)."""
        self._t_prev = t_prev
        for k, v in state.items():
            if k not in self._state:
                raise InputError("state", f"{self.name} has no internal state {k!r} (has {sorted(self._state)})")
            self._state[k] = np.asarray(v, dtype=float)

    def logged(self) -> dict:
        """What a logger records every tick (no copies: copy what you keep).

        The RBF-SMC's network weights ``"W"``; nothing for the others.
        """
        return {}

    def _dt(self, t: float) -> float:
        if not np.isfinite(t):
            raise InputError("t", f"must be finite, got {t!r}")
        dt = 0.0 if self._t_prev is None else float(t) - self._t_prev
        if dt < 0:
            raise InputError("t", f"went backwards ({t!r} after {self._t_prev!r}); call reset() first")
        self._t_prev = float(t)
        return dt

    def model_terms(self, q, dq):
        """(M̄, C̄, ḡ) of the design model at the measured state; refuses singular states."""
        return self._backend.design_terms(q, dq)

    def update(self, t: float, desired: JointTarget, measured: JointMeasurement) -> np.ndarray:
        single = np.ndim(measured.q) == 1
        if np.size(measured.q) == 3:
            # one robot, the common case: checked in one go (the per-field checks below name the culprit)
            try:
                allv = np.concatenate((np.reshape(measured.q, 3), np.reshape(measured.dq, 3), np.reshape(desired.q, 3),
                                   np.reshape(desired.dq, 3), np.reshape(desired.ddq, 3))).astype(float)
            except (ValueError, TypeError):
                allv = None
            if allv is not None and allv.shape == (15,) and math.isfinite(allv.sum()):
                dt = self._dt(t)
                tau = self._law(dt, allv[None, 0:3], allv[None, 3:6], allv[None, 6:9], allv[None, 9:12],
                                allv[None, 12:15])
                if not math.isfinite(tau.sum()):
                    raise SingularityError("controller produced a non-finite torque")
                return tau[0] if single else tau
        q = _as_batch("measured.q", measured.q)
        K = q.shape[0]
        dq = _as_batch("measured.dq", measured.dq, K)
        qd = np.broadcast_to(_as_batch("desired.q", desired.q), (K, 3))
        dqd = np.broadcast_to(_as_batch("desired.dq", desired.dq), (K, 3))
        ddqd = np.broadcast_to(_as_batch("desired.ddq", desired.ddq), (K, 3))
        dt = self._dt(t)
        tau = self._law(dt, q, dq, qd, dqd, ddqd)
        if not np.all(np.isfinite(tau)):
            raise SingularityError("controller produced a non-finite torque")
        return tau[0] if single else tau

    def _law(self, dt, q, dq, qd, dqd, ddqd):  # pragma: no cover - abstract
        raise NotImplementedError


def mv(A, x):
    """Batched matrix-vector product (K, 3, 3) @ (K, 3)."""
    return np.matmul(A, x[..., None])[..., 0]   # einsum's parsing costs more than the product here
