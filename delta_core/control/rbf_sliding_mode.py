"""Sliding-mode control with an RBF network (4.58)–(4.63).

    σ_j = exp(−(v_j − c_j)² / χ_j²),  ĥ = W σ  (W square, n_a × n_a),
    u = [SMC feed-forward] − K v − γ sat(v) + (1 + η) W σ,
    ẇ_i = −η σ_i v   (w_i the i-th column of W),

with sat(v) = (2/π) arctan(v) in place of v/‖v‖, as the appendix does.  The
weights are integrated at the control rate (explicit Euler) and start at 0;
they are the controller's state (``state["W"]``).  With the skew property,
V = ½ vᵀ M̄ v + ½ Σ w_iᵀ w_i has V̇ = −vᵀKv − γ vᵀsat(v) − vᵀε (4.68)–(4.69).
"""
from __future__ import annotations

import numpy as np

from .gains import load_gains
from .sliding_mode import SlidingMode


class RBFSlidingMode(SlidingMode):
    name = "rbf-smc"

    def __init__(self, desc, design_model: int = 1, gains="text"):
        super(SlidingMode, self).__init__(desc, design_model, load_gains(self.name, desc, design_model, gains))

    def reset(self) -> None:
        super().reset()
        self._state["W"] = np.zeros((1, 3, 3))

    def logged(self) -> dict:
        """The network weights W (1 or K, 3, 3), recorded as ``SimulationResult.weights``."""
        return {"W": self._state["W"]}

    def basis(self, v):
        """σ(v) (4.60), (K, 3)."""
        return np.exp(-((v - self.gains.c) ** 2) / self.gains.chi ** 2)

    def _law(self, dt, q, dq, qd, dqd, ddqd):
        ff, v = self.feedforward(q, dq, qd, dqd, ddqd)
        gn = self.gains
        sig = self.basis(v)
        W = self._state["W"]
        if W.shape[0] != v.shape[0]:
            W = np.broadcast_to(W, (v.shape[0], 3, 3))
        u = ff - gn.k * v - gn.gamma * (2.0 / np.pi) * np.arctan(v) + (1.0 + gn.eta) * np.matmul(W, sig[..., None])[..., 0]
        # ẇ_i = −η σ_i v: column i of W moves along −v, weighted by σ_i
        self._state["W"] = W - gn.eta * dt * v[:, :, None] * sig[:, None, :]
        return u
