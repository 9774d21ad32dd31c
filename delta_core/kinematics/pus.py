"""3PUS leg: a vertical slider; ``B(d) = (R, 0, -d)`` in leg frame i (d > 0 down).

The family-specific part of the kinematics, the only place that knows the
3PUS; see ``rus`` for the interface.
"""
from __future__ import annotations

import numpy as np

from .vectors import vec3

FAMILY = "pus"
TITLE = "3PUS (vertical sliders)"
JOINT_NAMES = ("d1", "d2", "d3")
JOINT_SYMBOL = "d"
JOINT_UNIT = "m"
EFFORT_SYMBOL = "F"
EFFORT_UNIT = "N"
PASSIVE_NAMES = ("theta1", "theta2", "theta3", "gamma1", "gamma2", "gamma3")   # a_i = θ_i, b_i = γ_i
ACTUATOR_KIND = "linear"            # the drive train pushes a slider (lead screw)
ACTUATOR_LABEL = "slider rails"
LENGTH_FIELDS = ("R", "r", "L2")    # no arm: L1 is not used
BUILT_ROBOT = "3pus"


def actuator_length(desc) -> float:
    """The slider is a point mass: no bar, no default inertia."""
    return 0.0


def key_dimensions(desc) -> str:
    return f"l={desc.L2:g} R={desc.R:g} r={desc.r:g} m"


def elbow(desc, q):
    """Slider point B_i(d) in the leg frame and its first two d-derivatives, (..., 3, 3)."""
    z = np.zeros_like(q)
    one = np.ones_like(q)
    B = vec3(desc.R * one, z, -q)
    dB = vec3(z, z, -one)
    return B, dB, np.zeros_like(B)


def curve(desc) -> np.ndarray:
    """B(d) = (R, 0, 0) + (0, 0, -1) d as rows c0, c_lin, c_cos, c_sin (see ``rus.curve``)."""
    return np.array([[desc.R, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def actuator_curve(desc) -> np.ndarray:
    """The slider's centre of mass is B itself."""
    return curve(desc)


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


def actuator_segments(desc, q) -> np.ndarray:
    """What a drawing shows of each actuator, leg frame, (3, 2, 3): the rail over the travel range."""
    lo, hi = desc.joint_limits
    rail = np.array([[desc.R, 0.0, -lo], [desc.R, 0.0, -hi]])
    return np.broadcast_to(rail, (3, 2, 3)).copy()
