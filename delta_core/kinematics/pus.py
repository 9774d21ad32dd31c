"""3PUS leg: a vertical slider; ``B(d) = (R, 0, -d)`` in leg frame i (d > 0 down).

The family-specific part of the kinematics; see ``rus`` for the interface.
"""
from __future__ import annotations

import numpy as np

from .vectors import vec3

FAMILY = "pus"
JOINT_NAMES = ("d1", "d2", "d3")
JOINT_UNIT = "m"


def elbow(desc, q):
    """Slider point B_i(d) in the leg frame and its first two d-derivatives, (..., 3, 3)."""
    z = np.zeros_like(q)
    one = np.ones_like(q)
    B = vec3(desc.R * one, z, -q)
    dB = vec3(z, z, -one)
    return B, dB, np.zeros_like(B)


def leg_ik(desc, e):
    """Closed-form slider travel from ``e = D' - (R, 0, 0)`` (leg frame).

    e_x² + e_y² + (e_z + d)² = l²; the rod hangs *down* from the slider
    (B above D), so d = -e_z - sqrt(l² - e_x² - e_y²).
    Returns (q, margin): margin < 0 where the horizontal reach exceeds l.
    """
    l2 = desc.L2 * desc.L2
    h2 = l2 - e[..., 0] ** 2 - e[..., 1] ** 2
    margin = h2 / l2
    return -e[..., 2] - np.sqrt(np.maximum(h2, 0.0)), margin


def actuator_body(desc, q):
    """The slider's centre of mass is B itself; it does not rotate (axis None)."""
    B, dB, ddB = elbow(desc, q)
    return B, dB, ddB, None
