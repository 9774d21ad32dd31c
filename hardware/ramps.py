"""Every board move from rest to rest: a run-up and a ramp-out for a trajectory in motion at its ends.

A board move starts with the axes at rest and ends with them stopped, but a
trajectory may start or end at speed (the reference circles do: ~24 800
steps/s on two 3RUS axes).  Streamed as it is, the motors would jump from
rest to that rate and stop from it at once: a stepper does not follow such a
jump (the emulator's motor model drops those pulses).  ``with_ramps`` adds

* a run-up: one piece from rest at q_r = q₀ − q̇₀·T/2 to the first sample's
  (q₀, q̇₀, q̈₀) — quintic, or cubic for a trajectory without accelerations —, and
* a ramp-out: one piece from the last sample's (q_N, q̇_N, q̈_N) to rest
  at q_N + q̇_N·T/2, and one back to rest at q_N in 2T, so that the move ends
  where the trajectory does.

With q̈ = 0 at the joint, each is the smoothstep rate profile v·(10τ³ − 15τ⁴ +
6τ⁵), whose peak acceleration is 15/8·v/T; T is the longest over the axes
that keeps it at half the axis's ``max_accel_steps_s2``.  The trajectory
between them is unchanged (its samples, rates and accelerations as given).
The planner then checks the whole move as usual: a run-up or ramp-out that
leaves the joint limits is refused, never moved.
"""
from __future__ import annotations

import numpy as np

from .axis import BoardConfig
from .joint_trajectory import JointTrajectory

#: an end whose step rate is below this (steps/s) on every axis is at rest
RATE_AT_REST = 1.0
#: the share of max_accel the smoothstep ramp's peak acceleration may use
ACCEL_SHARE = 0.5
#: shortest ramp (s)
MIN_RAMP_S = 0.05


def ramp_time(rate_steps: np.ndarray, config: BoardConfig) -> float:
    """T of a smoothstep ramp between rest and ``rate_steps`` (3,) steps/s: peak 15/8·v/T ≤ share·max_accel."""
    amax = np.array([a.max_accel_steps_s2 for a in config.axes])
    return max(MIN_RAMP_S, float(np.max(15.0 / 8.0 * np.abs(rate_steps) / (ACCEL_SHARE * amax))))


def _end_rates(traj: JointTrajectory, config: BoardConfig) -> tuple:
    """Step rates (3,) at the first and the last sample."""
    _, dq, _ = traj.evaluate(traj.t[[0, -1]])
    return dq[0] * config.steps_per_unit, dq[1] * config.steps_per_unit


def jumps(traj: JointTrajectory, config: BoardConfig) -> list:
    """What a board move of ``traj`` as it is would jump to from rest or stop from, as text (empty: none)."""
    out = []
    for end, rate in zip(("starts", "ends"), _end_rates(traj, config)):
        j = int(np.argmax(np.abs(rate)))
        if abs(rate[j]) >= RATE_AT_REST:
            out.append(f"the trajectory {end} at {abs(rate[j]):.0f} steps/s on axis {j + 1}")
    return out


def with_ramps(traj: JointTrajectory, config: BoardConfig) -> JointTrajectory:
    """``traj`` with a run-up before it and a ramp-out after it where its ends are in motion.

    The pieces are of the trajectory's own kind: quintic when it gives accelerations, else
    cubic Hermite (rates as given, or the spline's at the samples, whose cubic pieces they
    reproduce); a cubic run-up has the constant acceleration v/T.
    """
    rate0, rate1 = _end_rates(traj, config)
    start, end = np.any(np.abs(rate0) >= RATE_AT_REST), np.any(np.abs(rate1) >= RATE_AT_REST)
    if not (start or end):
        return traj
    t, q = traj.t, traj.q
    dq = traj.dq if traj.dq is not None else traj.evaluate(t)[1]
    ddq = traj.ddq
    zero = np.zeros((1, 3))
    if start:
        T = ramp_time(rate0, config)
        t = np.concatenate(([t[0] - T], t))
        q = np.vstack((q[:1] - dq[:1] * T / 2, q))
        dq = np.vstack((zero, dq))
        ddq = None if ddq is None else np.vstack((zero, ddq))
    if end:
        T = ramp_time(rate1, config)
        # past the last sample to rest, then back to it (rest to rest in 2T, a gentler piece):
        # the move ends where the trajectory does
        t = np.concatenate((t, [t[-1] + T, t[-1] + 3 * T]))
        q = np.vstack((q, q[-1:] + dq[-1:] * T / 2, q[-1:]))
        dq = np.vstack((dq, zero, zero))
        ddq = None if ddq is None else np.vstack((ddq, zero, zero))
    return JointTrajectory(t - t[0], q, dq, ddq)
