"""Torque (force) feasibility of a joint trajectory, and time-scaling.

A stepper asked for more torque than it has slips steps without telling
anyone; an open-loop robot never notices.  So before anything is sent the
host evaluates the inverse dynamics (core, model 1: rigid rods) along the
joint trajectory and compares |τ_i| with the axis budget
(motor torque × gear ratio × safety factor, or the screw's force).

Joint space -> platform: P by forward kinematics, Ṗ = J_P q̇ and
P̈ = J_P q̈ + P̈₀(q, q̇) from ``velocity_product_rates`` (linear in the rate
it is given, so J_P q̈ is obtained by passing q̈ in place of q̇).

Time-scaling t -> k t keeps the path and divides every rate by k and every
acceleration by k²; the joint torque is gravity plus terms quadratic in the
rates (M q̈ and the velocity-product terms), so exactly
τ(k) = τ_g + (τ(1) - τ_g) / k².  The smallest k that fits is found per sample
in closed form (no search).
"""
from __future__ import annotations

import math

import numpy as np

from delta_core.dynamics import inverse_dynamics
from delta_core.dynamics.compiled_id import joint_torques_and_gravity
from delta_core.kinematics import velocity_product_rates

from .errors import TorqueLimitError


def platform_motion(desc, q, dq, ddq):
    """(P, Ṗ, P̈) of joint states (N, 3) each."""
    q, dq, ddq = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (q, dq, ddq))
    P, dP, ddP0 = velocity_product_rates(desc, q, dq)
    _, JP_ddq, _ = velocity_product_rates(desc, q, ddq)
    return P, dP, ddP0 + JP_ddq


def joint_torques(desc, q, dq, ddq, model: int = 1) -> np.ndarray:
    """Actuator torques (rotary, N·m) or forces (linear, N), (N, 3), by the core's inverse dynamics."""
    P, dP, ddP = platform_motion(desc, q, dq, ddq)
    return inverse_dynamics(desc, P, dP, ddP, model=model).tau


def gravity_torques(desc, q, model: int = 1) -> np.ndarray:
    z = np.zeros_like(np.atleast_2d(q), dtype=float)
    return joint_torques(desc, q, z, z, model)


def required_scale(tau: np.ndarray, tau_g: np.ndarray, limits: np.ndarray) -> float:
    """Smallest k >= 1 with |τ_g + (τ - τ_g)/k²| <= limit everywhere; inf if gravity alone exceeds it."""
    if np.any(np.abs(tau_g) > limits):
        return math.inf
    d = tau - tau_g
    with np.errstate(divide="ignore", invalid="ignore"):
        # u = 1/k² must satisfy -L - g <= d u <= L - g
        u = np.where(d > 0, (limits - tau_g) / d, np.where(d < 0, (limits + tau_g) / -d, np.inf))
    umax = float(np.min(u)) if u.size else math.inf
    return 1.0 if umax >= 1.0 else 1.0 / math.sqrt(umax)


def check_torques(desc, limits, t, q, dq, ddq, *, unit: str = "N·m", model: int = 1,
                  sample_index=None, compiled: bool = True) -> tuple:
    """Raise TorqueLimitError at the first sample/joint above its limit; else (tau, scale=1).

    ``sample_index(i)`` maps a row of the checked grid to the caller's sample
    number (e.g. the input CSV row).  Returns (tau, tau_g, needed scale).
    ``compiled``: τ and τ_g in one compiled call where it vouches for every row
    (else, and with False, the numpy route above: the reference, and its refusals).
    """
    limits = np.asarray(limits, dtype=float)
    both = joint_torques_and_gravity(desc, q, dq, ddq, model) if compiled else None
    if both is not None:
        tau, tau_g = both
    else:
        tau = joint_torques(desc, q, dq, ddq, model)
        tau_g = gravity_torques(desc, q, model)
    k = required_scale(tau, tau_g, limits)
    over = np.abs(tau) > limits
    if over.any():
        n, j = map(int, np.argwhere(over)[0])
        sample = sample_index(n) if sample_index is not None else n
        raise TorqueLimitError("torque above the axis budget", sample=sample, t=float(t[n]), joint=j,
                               value=float(tau[n, j]), limit=float(limits[j]), unit=unit,
                               scale=None if math.isinf(k) else k)
    return tau, tau_g, k
