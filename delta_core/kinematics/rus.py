"""3RUS leg: a rotary arm of length L1 turning about the leg-frame y axis.

In leg frame i (theory §1): ``A = (R, 0, 0)``, ``B(θ) = A + L1 (cos θ, 0, -sin θ)``
(θ > 0 swings the arm down).  This module is the family-specific part the
kinematics registry finds by name (``kinematics.FAMILIES``); everything else
(rod, platform, constraints, dynamics) is shared with the 3PUS.  It is the
only place that knows the 3RUS: names, units, the actuator body and its
drawing, the closed-form leg IK (numpy and compiled) and the coefficients
the compiled kernel reads the elbow from.  ``tests/core/test_families.py``
runs every public name of this interface over every registered family.
"""
from __future__ import annotations

import numpy as np

from .vectors import vec3

FAMILY = "rus"
TITLE = "3RUS (rotary arms)"
JOINT_NAMES = ("theta1", "theta2", "theta3")
JOINT_SYMBOL = "θ"
JOINT_UNIT = "rad"
EFFORT_SYMBOL = "τ"
EFFORT_UNIT = "N·m"
PASSIVE_NAMES = ("psi1", "psi2", "psi3", "gamma1", "gamma2", "gamma3")   # a_i = ψ_i, b_i = γ_i
ACTUATOR_KIND = "rotary"            # the drive train turns (gear ratio, no lead screw)
ACTUATOR_LABEL = "arms"
LENGTH_FIELDS = ("R", "r", "L2", "L1")   # positive lengths a description of this family needs
BUILT_ROBOT = "3rus"                # the preset whose scenario (gain sets) robots of this family borrow


def actuator_length(desc) -> float:
    """Length of the actuator body (the arm), for its default slender-bar inertia."""
    return desc.L1


def key_dimensions(desc) -> str:
    return f"L1={desc.L1:g} L2={desc.L2:g} R={desc.R:g} r={desc.r:g} m"


def elbow(desc, q):
    """Rod's base end B_i(q) in the leg frame and its first two q-derivatives.

    ``q`` has shape (..., 3); returns three arrays of shape (..., 3, 3)
    (leg, xyz).
    """
    c, s = np.cos(q), np.sin(q)
    L1, z = desc.L1, np.zeros_like(q)
    B = vec3(desc.R + L1 * c, z, -L1 * s)
    dB = vec3(-L1 * s, z, -L1 * c)
    ddB = vec3(-L1 * c, z, L1 * s)
    return B, dB, ddB


def curve(desc) -> np.ndarray:
    """B(q) = c0 + c_lin q + c_cos cos q + c_sin sin q (leg frame): rows c0, c_lin, c_cos, c_sin, (4, 3).

    The same elbow as ``elbow``, as data: the compiled kernel evaluates it
    without knowing the family (the contract test checks both agree).
    """
    return np.array([[desc.R, 0.0, 0.0], [0.0, 0.0, 0.0], [desc.L1, 0.0, 0.0], [0.0, 0.0, -desc.L1]])


def actuator_curve(desc) -> np.ndarray:
    """The arm's centre of mass A + L1/2 (cos θ, 0, -sin θ) in the form of ``curve``, (4, 3)."""
    h = 0.5 * desc.L1
    return np.array([[desc.R, 0.0, 0.0], [0.0, 0.0, 0.0], [h, 0.0, 0.0], [0.0, 0.0, -h]])


def leg_ik(desc, e):
    """Closed-form joint of each leg from ``e = D' - A`` (leg frame, shape (..., 3, 3)).

    |e - L1 (cos θ, 0, -sin θ)| = L2  <=>  e_x cos θ - e_z sin θ = k,
    k = (|e|² + L1² - L2²) / (2 L1).  With φ = atan2(e_z, e_x) the two roots
    are θ = -φ ± acos(k/ρ); we take the *elbow-out* branch θ = -φ - acos(k/ρ)
    (the knee outside the base circle, as built; it gives the thesis's
    θ = (-0.2348, 0.8105, 0.8105) at P = (0.3, 0, -0.7)).
    Returns (q, margin): margin = 1 - |k/ρ| < 0 where the leg cannot reach.
    """
    L1, L2 = desc.L1, desc.L2
    ex, ez = e[..., 0], e[..., 2]
    rho = np.hypot(ex, ez)
    k = (np.einsum("...i,...i->...", e, e) + L1 * L1 - L2 * L2) / (2.0 * L1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(rho > 0, k / np.where(rho > 0, rho, 1.0), np.inf)
    margin = 1.0 - np.abs(ratio)
    q = -np.arctan2(ez, ex) - np.arccos(np.clip(ratio, -1.0, 1.0))
    q = (q + np.pi) % (2.0 * np.pi) - np.pi
    return q, margin


def actuator_body(desc, q):
    """Centre of mass of the arm (leg frame) with its q-derivatives, and its spin axis.

    The arm is a uniform bar: CoM at A + L1/2 (cos θ, 0, -sin θ); body-frame
    angular velocity θ̇ ŷ (x along the arm).
    """
    B, dB, ddB = elbow(desc, q)
    A = np.array([desc.R, 0.0, 0.0])
    return A + 0.5 * (B - A), 0.5 * dB, 0.5 * ddB, np.array([0.0, 1.0, 0.0])


def actuator_segments(desc, q) -> np.ndarray:
    """What a drawing shows of each actuator, leg frame, (3, 2, 3): the arm from A to B(θ)."""
    B = elbow(desc, np.asarray(q, dtype=float)[None])[0][0]
    A = np.broadcast_to([desc.R, 0.0, 0.0], (3, 3))
    return np.stack((A, B), axis=1)
