"""The reference platform paths of theory §4, one per preset, with the period as a parameter.

======================  =====================================================  ==========
preset                  P(t) at the default period T0                          T0
======================  =====================================================  ==========
``3rus``                (0.3 cos 2πt/T, 0.3 sin 2πt/T, −0.7)                   1 s
``3pus``                (−0.05 cos 2πt/T, 0.05 sin 2πt/T, −0.5)                1 s
``3rus-li-xu``          (−0.1 sin πt, 0.1 cos πt, −0.29 + 0.05 cos(πt/2))      4 s
``3rus-staicu``         (0.03 sin(πt/3), 0.05(1 − cos(πt/3)),                  6 s
                        −0.3331 − 0.07 cos(πt/3))  [z mirrored, see robot.py]
======================  =====================================================  ==========

T0 = 1 s for the built robots is the period of the IK and controller
scenarios (§3.3, §4.3); the inverse-dynamics comparison of §3.4 uses T = 10 s
and 1 s: pass ``period``.  For Li & Xu and Staicu T0 is the full period of the
printed path; a ``period`` T runs the same curve at t·T0/T (velocities scale
by T0/T, accelerations by (T0/T)²).

Staicu prints z_P = +0.3331 + 0.07 cos(πt/3) with his z axis along gravity;
the preset mirrors z (z_ours = −z_Staicu, delta_core/robot.py), so the path is
stored mirrored too.

The paths are the robots' scenario data (``delta_core.presets``; a user's
robot file may carry its own ``scenario: {path: ...}``), built by
``trajectory.make_path``.  A YAML file built on a preset (``preset: 3rus`` plus
overrides, same name) keeps that preset's scenario.  A robot without a
scenario path gets a horizontal circle about ``desc.home`` of half the largest
radius that ``check_pose`` accepts there (64 points checked), period 10 s by
default.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, KinematicsError
from .factory import make_path
from .paths import Circle
from .timing import _positive

FALLBACK_PERIOD_S = 10.0


def reference_period(robot) -> float:
    """The default period of ``reference(robot)`` in s."""
    sc = _scenario(_describe(robot))
    return FALLBACK_PERIOD_S if sc.path is None else sc.period


def _scenario(desc):
    from ..robot import scenario_of
    return scenario_of(desc)


def _describe(robot):
    if isinstance(robot, str):
        from ..robot import load_robot
        return load_robot(robot)
    if not hasattr(robot, "home") or not hasattr(robot, "name"):
        raise InputError("robot", f"must be a preset name, a YAML path or a RobotDescription, got {robot!r}")
    return robot


def reference(robot, period: float | None = None):
    """The reference path of a robot (name, YAML path or description); see the module docstring."""
    desc = _describe(robot)
    sc = _scenario(desc)
    if sc.path is None:
        return fallback_circle(desc, FALLBACK_PERIOD_S if period is None else period)
    path = make_path(desc, sc.path)
    if period is None:
        return path
    T = _positive("period", period)
    if isinstance(path, Circle):
        return Circle(path.center, path.radius, T, path.phase, path.normal)
    return path.time_scaled(sc.period / T)


def largest_circle_radius(desc, center, samples: int = 64, tol_m: float = 1e-5) -> float:
    """Largest radius of a horizontal circle about ``center`` that ``check_pose`` accepts at ``samples`` points."""
    from ..kinematics import check_pose

    c = np.asarray(center, dtype=float)
    phi = np.linspace(0.0, 2.0 * math.pi, samples, endpoint=False)
    ring = np.stack((np.cos(phi), np.sin(phi), np.zeros_like(phi)), axis=1)

    def ok(rho):
        try:
            check_pose(desc, c + rho * ring)
        except KinematicsError:
            return False
        return True

    hi = desc.R + desc.L1 + desc.L2  # no platform point is farther from the axis than this
    lo = 0.0
    if not ok(lo):
        raise KinematicsError("the circle's centre is not a usable pose", point=c)
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def fallback_circle(desc, period: float = FALLBACK_PERIOD_S) -> Circle:
    """Horizontal circle about ``desc.home``, radius half the largest reachable one."""
    rho = 0.5 * largest_circle_radius(desc, desc.home)
    if rho <= 0.0:
        raise KinematicsError("no circle about the home pose is reachable", point=desc.home)
    return Circle(tuple(desc.home), rho, period)
