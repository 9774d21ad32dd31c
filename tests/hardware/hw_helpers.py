"""Helpers of the hardware tests: reference circles, axis configs, an independent step-time oracle.

Reference joint trajectories come from the core's closed-form IK on the
theory §4 circles with analytic platform derivatives (no trajectory module).
``ideal_step_times`` is an independent oracle: it solves
steps_per_unit · q(t) = level on the *analytic* joint trajectory (IK at
P(t), Newton in t), not on the planner's interpolant.
"""
from __future__ import annotations

import math

import numpy as np

from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from hardware.axis import BoardConfig
from hardware.joint_trajectory import JointTrajectory

CLOCK_HZ = 10_000_000
#: The 3PUS circle peaks at 211.8 kHz (lead 5 mm, 5000 steps/rev): above the
#: Drive default of 200 kHz.  The emulated board's pulse limit is 250 kHz.
PUS_MAX_RATE = 250_000.0
#: Streaming tests run next to other test workers: a looser watchdog and a
#: longer look-ahead keep a scheduling stall of the test process from being
#: reported as a (real) watchdog fault.  The watchdog itself is tested at 150 ms.
ROBUST = dict(watchdog_s=0.5)
ROBUST_BOARD = dict(start_delay_s=0.35, horizon_s=0.6, urgent_s=0.45)

CIRCLES = {
    "3rus": dict(radius=0.3, z=-0.7, sign_x=1.0),
    "3pus": dict(radius=0.05, z=-0.5, sign_x=-1.0),
}


def platform_circle(name, t, T=1.0):
    c = CIRCLES[name]
    w = 2 * math.pi / T
    rho, sx = c["radius"], c["sign_x"]
    cs, sn, z0 = np.cos(w * t), np.sin(w * t), np.zeros_like(t)
    P = np.stack((sx * rho * cs, rho * sn, c["z"] + z0), -1)
    dP = np.stack((-sx * rho * w * sn, rho * w * cs, z0), -1)
    ddP = np.stack((-sx * rho * w * w * cs, -rho * w * w * sn, z0), -1)
    return P, dP, ddP


def circle_trajectory(name, T=1.0, n=1001):
    """(robot, JointTrajectory) of the reference circle of ``name`` sampled at n points over one period."""
    robot = load_robot(name)
    t = np.linspace(0.0, T, n)
    ik = inverse_kinematics(robot, *platform_circle(name, t, T))
    return robot, JointTrajectory(t, ik.q, ik.dq, ik.ddq)


def rest_to_rest_circle(name, T, n=None):
    """(robot, JointTrajectory): one turn of the reference circle in T s starting and ending at rest.

    Phase φ(t) = 2π (10τ³ - 15τ⁴ + 6τ⁵), τ = t/T; exact derivatives by the chain rule.
    """
    robot = load_robot(name)
    n = n or int(T * 1000) + 1
    t = np.linspace(0.0, T, n)
    c = CIRCLES[name]
    rho, sx = c["radius"], c["sign_x"]
    u = t / T
    phi = 2 * math.pi * (10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5)
    dphi = 2 * math.pi * (30 * u ** 2 - 60 * u ** 3 + 30 * u ** 4) / T
    ddphi = 2 * math.pi * (60 * u - 180 * u ** 2 + 120 * u ** 3) / T ** 2
    cs, sn, z0 = np.cos(phi), np.sin(phi), np.zeros_like(t)
    P = np.stack((sx * rho * cs, rho * sn, c["z"] + z0), -1)
    dP = np.stack((-sx * rho * sn * dphi, rho * cs * dphi, z0), -1)
    ddP = np.stack((-sx * rho * (cs * dphi ** 2 + sn * ddphi), rho * (-sn * dphi ** 2 + cs * ddphi), z0), -1)
    ik = inverse_kinematics(robot, P, dP, ddP)
    return robot, JointTrajectory(t, ik.q, ik.dq, ik.ddq)


def config_for(name, **kw):
    robot = load_robot(name)
    over = dict(kw)
    if name == "3pus":
        over.setdefault("max_step_rate_hz", PUS_MAX_RATE)
    return BoardConfig.from_description(robot, **over)


def leg_joint(name, axis, t, T=1.0, branch_ref=None):
    """Active joint of one leg on the reference circle, in closed form written here (not the core's).

    3PUS (2.84): l² = (cos α (R−r) − x)² + (sin α (R−r) − y)² + (d + z)², slider above
    the platform: d = −z − √(l² − ...).  3RUS (2.49) in the leg frame (u, v, w):
    a cos θ + w sin θ = (L2² − a² − v² − w² − L1²)/(2 L1), a = R − r − u.
    """
    robot = load_robot(name)
    P, _, _ = platform_circle(name, np.atleast_1d(t), T)
    al = robot.alpha[axis]
    x, y, z = P[:, 0], P[:, 1], P[:, 2]
    if robot.family == "pus":
        e = robot.R - robot.r
        return -z - np.sqrt(robot.L2 ** 2 - (math.cos(al) * e - x) ** 2 - (math.sin(al) * e - y) ** 2)
    u = math.cos(al) * x + math.sin(al) * y
    v = -math.sin(al) * x + math.cos(al) * y
    a = robot.R - robot.r - u
    K = (robot.L2 ** 2 - a * a - v * v - z * z - robot.L1 ** 2) / (2 * robot.L1)
    base, half = np.arctan2(z, a), np.arccos(np.clip(K / np.hypot(a, z), -1, 1))
    cands = np.stack((base + half, base - half))
    cands = (cands + math.pi) % (2 * math.pi) - math.pi
    ref = 0.5 if branch_ref is None else branch_ref
    return cands[np.argmin(np.abs(cands - ref), axis=0), np.arange(cands.shape[1])]


def ideal_step_times(name, spu, levels, t_guess, axis, T=1.0, iters=8, branch_ref=None):
    """Times where spu·q_axis(t) = level on the analytic circle (closed-form leg, Newton in t)."""
    t = np.array(t_guess, dtype=float)
    h = 1e-6
    for _ in range(iters):
        f = spu * leg_joint(name, axis, t, T, branch_ref) - levels
        df = spu * (leg_joint(name, axis, t + h, T, branch_ref) - leg_joint(name, axis, t - h, T, branch_ref)) / (2 * h)
        t = t - f / df
    resid = np.abs(spu * leg_joint(name, axis, t, T, branch_ref) - levels)
    return t, resid
