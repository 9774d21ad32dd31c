"""Computed-torque PD (4.18)–(4.19) and PID (4.26)–(4.27) in joint space.

    u = M̄ (q̈ᵈ − K_D ė − K_P e [− K_I ∫e dt]) + C̄ q̇ + ḡ,   e = q − qᵈ.

With an exact design model the closed loop is ë + K_D ė + K_P e = 0 (PD),
and its PID counterpart is Hurwitz iff k_D k_P − k_I > 0 (4.35).  The
integral is accumulated at the control rate (rectangle rule, as a sampled
controller does).
"""
from __future__ import annotations

import numpy as np

from .base import Controller, mv
from .gains import load_gains


class PD(Controller):
    name = "pd"

    def __init__(self, desc, design_model: int = 1, gains="text"):
        super().__init__(desc, design_model, load_gains(self.name, desc, design_model, gains))

    def _accel(self, dt, e, de):
        return -self.gains.kd * de - self.gains.kp * e

    def _law(self, dt, q, dq, qd, dqd, ddqd):
        M, C, g = self.model_terms(q, dq)
        e, de = q - qd, dq - dqd
        return mv(M, ddqd + self._accel(dt, e, de)) + mv(C, dq) + g


class PID(PD):
    name = "pid"

    def reset(self) -> None:
        super().reset()
        self._state["integral"] = np.zeros((1, 3))

    def _accel(self, dt, e, de):
        I = self._state["integral"] + e * dt     # (1, 3) broadcasts to K robots on the first tick
        self._state["integral"] = I
        return super()._accel(dt, e, de) - self.gains.ki * I
