"""Frames shared by every family: the family registry, the leg rotations A_z(α_i), the rod direction u(a, b).

Kept apart from the package ``__init__`` so that ``constraints`` (and the
dynamics) can use them without importing the IK.
"""
from __future__ import annotations

from functools import lru_cache
from types import ModuleType

import numpy as np

from . import pus, rus
from .vectors import vec3

FAMILIES: dict[str, ModuleType] = {m.FAMILY: m for m in (rus, pus)}   # add a family here


def family(desc) -> ModuleType:
    """The kinematics module of a description's family."""
    return FAMILIES[desc.family]


def leg_rotations(desc) -> np.ndarray:
    """A_z(α_i) for the three legs, shape (3, 3, 3): base ← leg frame (read-only)."""
    return _rotations(desc.alpha)


@lru_cache(maxsize=64)
def _rotations(alpha: tuple) -> np.ndarray:
    # a pure memo of a function of the (immutable) α angles: the hot paths ask often
    a = np.asarray(alpha, dtype=float)
    Rz = np.zeros((3, 3, 3))
    Rz[:, 0, 0] = Rz[:, 1, 1] = np.cos(a)
    Rz[:, 1, 0] = np.sin(a)
    Rz[:, 0, 1] = -np.sin(a)
    Rz[:, 2, 2] = 1.0
    Rz.flags.writeable = False
    return Rz


def rod_direction(a, b):
    """u(a, b) = (cos a cos b, sin b, -sin a cos b) with its partial derivatives.

    a is the rod angle about y (ψ for the 3RUS, θ for the 3PUS) and b the
    angle about z (γ): the rod frame is R_y(a) R_z(b), x along the rod.
    Returns u, u_a, u_b, u_aa, u_ab, u_bb, each (..., 3).
    """
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    cacb, sacb, casb, sasb = ca * cb, sa * cb, ca * sb, sa * sb
    u = vec3(cacb, sb, -sacb)
    ua = vec3(-sacb, 0.0, -cacb)
    ub = vec3(-casb, cb, sasb)
    uaa = vec3(-cacb, 0.0, sacb)
    uab = vec3(sasb, 0.0, casb)
    ubb = vec3(-cacb, -sb, sacb)
    return u, ua, ub, uaa, uab, ubb


