"""Desired platform paths of the controller scenarios (theory §6), written from the thesis.

Only ``evaluate(t) -> (P, dP, ddP)`` for an array of times is needed by
``delta_core.sim.simulate``.  These classes are written here from the thesis's
formulas with exact analytic derivatives, so the closed-loop tests do not
depend on the trajectory module (written by someone else) being finished.

* 3RUS: P = (0.3 cos 2πt, 0.3 sin 2πt, −0.7)
* 3PUS: P = (−0.05 cos 2πt, 0.05 sin 2πt, −0.5)
"""
from __future__ import annotations

import math

import numpy as np


class SpecCircle:
    """P = (sx ρ cos ωt, ρ sin ωt, z), ω = 2π/T."""

    def __init__(self, radius_m: float, z_m: float, sign_x: float = 1.0, period_s: float = 1.0):
        self.radius_m, self.z_m, self.sign_x = float(radius_m), float(z_m), float(sign_x)
        self.omega = 2.0 * math.pi / float(period_s)

    def evaluate(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w, rho, sx = self.omega, self.radius_m, self.sign_x
        c, s = np.cos(w * t), np.sin(w * t)
        z0 = np.zeros_like(t)
        P = np.stack((sx * rho * c, rho * s, self.z_m + z0), -1)
        dP = np.stack((-sx * rho * w * s, rho * w * c, z0), -1)
        ddP = np.stack((-sx * rho * w * w * c, -rho * w * w * s, z0), -1)
        return P, dP, ddP


class FixedPoint:
    """The platform held at one point (zero velocity and acceleration)."""

    def __init__(self, P):
        self.P = np.asarray(P, dtype=float)

    def evaluate(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        P = np.broadcast_to(self.P, (t.size, 3)).copy()
        return P, np.zeros_like(P), np.zeros_like(P)


def spec_path(name: str) -> SpecCircle:
    """The §6 desired path of the built robot ``name`` ('3rus' or '3pus')."""
    if name == "3rus":
        return SpecCircle(0.3, -0.7, 1.0)
    if name == "3pus":
        return SpecCircle(0.05, -0.5, -1.0)
    raise KeyError(name)
