"""One-dimensional time laws: quintic time scaling and velocity/acceleration-limited moves.

Every law maps time t (s) to a travelled distance along a straight move
together with its EXACT first and second derivatives.  Outside the move
(t < 0 or t > duration) the law holds its end value with zero rate, so laws
can be shifted and added to build blended multi-segment motions.

Two smooth shapes are offered for a move of length D under limits v_max, a_max:

``quintic``    s = D (10τ³ − 15τ⁴ + 6τ⁵), τ = t/T.  Peak speed (15/8) D/T at
               τ = ½, peak acceleration (10/√3) D/T² at τ = ½ ∓ √3/6, so the
               shortest admissible duration is
               T = max(15 D / (8 v_max), √(10 D / (√3 a_max))).
``trapezoid``  a trapezoidal *velocity* profile whose two ramps are quintic
               "smoothsteps" of the speed, v = V (10σ³ − 15σ⁴ + 6σ⁵),
               σ = t/T_a: acceleration is continuous and zero at the ends of
               each ramp (jerk continuous too), peak acceleration
               (15/8) V/T_a, so T_a = 15 V / (8 a_max).  It cruises at
               V = v_max when D ≥ V T_a, otherwise it is triangular with
               V = √(8 D a_max / 15).  Duration D/V + T_a (cruise) or 2 T_a.
``auto``       the shorter of the two for the given D, v_max, a_max.  Short,
               acceleration-limited moves favour the quintic
               (T ≈ 2.40 √(D/a) against 2.74 √(D/a)); long, speed-limited moves
               favour the trapezoid (T → D/v_max against 1.875 D/v_max).  The
               crossover is at D a_max / v_max² = 15/7.

Both shapes start and end with zero velocity and zero acceleration and never
exceed the limits (the bounds above are the exact maxima).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

QUINTIC_PEAK_V = 15.0 / 8.0            # max of 30τ²(1-τ)²
QUINTIC_PEAK_A = 10.0 / math.sqrt(3.0)  # max of |60τ - 180τ² + 120τ³|
PROFILES = ("auto", "quintic", "trapezoid")


def _positive(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
            or not math.isfinite(v) or v <= 0:
        raise InputError(name, f"must be a positive finite number, got {v!r}")
    return float(v)


def _nonnegative(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
            or not math.isfinite(v) or v < 0:
        raise InputError(name, f"must be a finite number >= 0, got {v!r}")
    return float(v)


def smoothstep5(tau):
    """The quintic 10τ³ − 15τ⁴ + 6τ⁵ on [0, 1] and its first two τ-derivatives.

    τ is clipped to [0, 1], so the derivatives vanish outside.
    """
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    inside = (np.asarray(tau) > 0.0) & (np.asarray(tau) < 1.0)
    x2 = x * x
    s = x2 * x * (10.0 + x * (-15.0 + 6.0 * x))
    ds = np.where(inside, 30.0 * x2 * (1.0 - x) ** 2, 0.0)
    dds = np.where(inside, 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x), 0.0)
    return s, ds, dds


@dataclass(frozen=True)
class QuinticScaling:
    """s(t) from 0 to 1 in ``duration`` seconds with zero rate and acceleration at both ends."""

    duration: float

    def __post_init__(self):
        object.__setattr__(self, "duration", _positive("duration", self.duration))

    def evaluate(self, t):
        """(s, ṡ, s̈) at t (scalar or array), s ∈ [0, 1]."""
        T = self.duration
        s, ds, dds = smoothstep5(np.asarray(t, dtype=float) / T)
        return s, ds / T, dds / (T * T)


def _ramp(V, Ta, tau):
    """Distance, speed and acceleration of a smoothstep speed ramp 0 → V in Ta, at σ = tau ∈ [0, 1]."""
    t2 = tau * tau
    s = V * Ta * t2 * t2 * (2.5 + tau * (-3.0 + tau))       # ∫ V S(σ) dt
    v = V * t2 * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
    a = (V / Ta) * 30.0 * t2 * (1.0 - tau) ** 2
    return s, v, a


@dataclass(frozen=True)
class LimitedMove:
    """Distance law of a straight move of length ``distance_m`` under speed/acceleration limits.

    ``profile``: 'auto' (default), 'quintic' or 'trapezoid' (see the module
    docstring).  ``evaluate(t)`` returns (s, v, a) in m, m/s, m/s².
    """

    distance_m: float
    v_max: float
    a_max: float
    profile: str = "auto"
    # derived (set in __post_init__)
    kind: str = field(init=False, default="")
    duration: float = field(init=False, default=0.0)
    peak_v: float = field(init=False, default=0.0)
    ramp_s: float = field(init=False, default=0.0)

    def __post_init__(self):
        D = _nonnegative("distance_m", self.distance_m)
        v = _positive("v_max", self.v_max)
        a = _positive("a_max", self.a_max)
        if self.profile not in PROFILES:
            raise InputError("profile", f"must be one of {PROFILES}, got {self.profile!r}")
        Tq = max(QUINTIC_PEAK_V * D / v, math.sqrt(QUINTIC_PEAK_A * D / a))
        Vt = min(v, math.sqrt(D * a / QUINTIC_PEAK_V))
        Ta = QUINTIC_PEAK_V * Vt / a
        Tt = (D / Vt + Ta) if Vt > 0 else 0.0
        kind = self.profile
        if kind == "auto":
            kind = "quintic" if Tq <= Tt else "trapezoid"
        for k, val in (("distance_m", D), ("v_max", v), ("a_max", a), ("kind", kind)):
            object.__setattr__(self, k, val)
        if kind == "quintic":
            object.__setattr__(self, "duration", Tq)
            object.__setattr__(self, "peak_v", QUINTIC_PEAK_V * D / Tq if Tq > 0 else 0.0)
            object.__setattr__(self, "ramp_s", 0.0)
        else:
            object.__setattr__(self, "duration", Tt)
            object.__setattr__(self, "peak_v", Vt)
            object.__setattr__(self, "ramp_s", Ta)

    def evaluate(self, t):
        """(s, v, a) at t; s = 0 before the move and s = distance after it."""
        t = np.asarray(t, dtype=float)
        D, T = self.distance_m, self.duration
        if T == 0.0:
            z = np.zeros_like(t)
            return z, z.copy(), z.copy()
        if self.kind == "quintic":
            s, ds, dds = smoothstep5(t / T)
            return D * s, (D / T) * ds, (D / (T * T)) * dds
        V, Ta = self.peak_v, self.ramp_s
        tc = np.clip(t, 0.0, T)
        # accelerating ramp, cruise, then the mirrored decelerating ramp
        up = np.clip(tc / Ta, 0.0, 1.0)
        down = np.clip((T - tc) / Ta, 0.0, 1.0)
        s_up, v_up, a_up = _ramp(V, Ta, up)
        s_dn, v_dn, a_dn = _ramp(V, Ta, down)
        first = tc <= Ta
        last = tc >= T - Ta
        s = np.where(first, s_up, np.where(last, D - s_dn, 0.5 * V * Ta + V * (tc - Ta)))
        v = np.where(first, v_up, np.where(last, v_dn, V))
        a = np.where(first, a_up, np.where(last, -a_dn, 0.0))
        outside = (t <= 0.0) | (t >= T)
        v = np.where(outside, 0.0, v)
        a = np.where(outside, 0.0, a)
        return s, v, a
