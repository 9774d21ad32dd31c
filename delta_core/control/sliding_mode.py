"""Sliding-mode control (4.41), (4.45) on the mixed-coordinate ODE.

    v = ė + Λ e,
    u = M̄ q̈ᵈ + C̄ q̇ᵈ + ḡ − M̄ Λ ė − C̄ Λ e − K_PD v − K_S sgn(v),

with sgn(v) = sign(v), or (2/π) arctan(v) against chattering (the default,
as the appendix code does).  With v̇ driven by −K_PD v − K_S sgn(v) and the
skew property of M̄̇ − 2C̄, V = ½ vᵀ M̄ v decreases.
"""
from __future__ import annotations

import numpy as np

from .base import Controller, mv
from .gains import load_gains


def switching(v, kind: str):
    return np.sign(v) if kind == "sign" else (2.0 / np.pi) * np.arctan(v)


class SlidingMode(Controller):
    name = "smc"

    def __init__(self, desc, design_model: int = 1, gains="text"):
        super().__init__(desc, design_model, load_gains(self.name, desc, design_model, gains))

    def feedforward(self, q, dq, qd, dqd, ddqd):
        """(M̄ q̈ᵈ + C̄ q̇ᵈ + ḡ − M̄ Λ ė − C̄ Λ e, v): the part shared with RBF-SMC."""
        M, C, g = self.model_terms(q, dq)
        lam = self.gains.lam
        e, de = q - qd, dq - dqd
        v = de + lam * e
        return mv(M, ddqd - lam * de) + mv(C, dqd - lam * e) + g, v

    def _law(self, dt, q, dq, qd, dqd, ddqd):
        ff, v = self.feedforward(q, dq, qd, dqd, ddqd)
        gn = self.gains
        return ff - gn.k_pd * v - gn.k_s * switching(v, gn.switching)
