"""Every board move from rest to rest: a run-up and a ramp-out for a trajectory in motion at its ends.

A board move starts with the axes at rest and ends with them stopped, but a
trajectory may start or end at speed (the reference circles do: ~24 800
steps/s on two 3RUS axes).  Streamed as it is, the motors would jump from
rest to that rate and stop from it at once: a stepper does not follow such a
jump (the emulator's motor model drops those pulses).  ``with_ramps`` adds

* a run-up: one quintic piece from rest at q_r = q₀ − q̇₀·T/2 to the first
  sample's (q₀, q̇₀, q̈₀), and
* a ramp-out: one quintic piece from the last sample's (q_N, q̇_N, q̈_N) to rest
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


def _samples(traj: JointTrajectory):
    """(q, dq, ddq) at the samples: as given, or the interpolant's (the quintic pieces through them are it)."""
    if traj.ddq is not None:
        return traj.q, traj.dq, traj.ddq
    return traj.evaluate(traj.t)


def jumps(traj: JointTrajectory, config: BoardConfig) -> list:
    """What a board move of ``traj`` as it is would jump to from rest or stop from, as text (empty: none)."""
    _, dq, _ = _samples(traj)
    out = []
    for end, rate in (("starts", dq[0] * config.steps_per_unit), ("ends", dq[-1] * config.steps_per_unit)):
        j = int(np.argmax(np.abs(rate)))
        if abs(rate[j]) >= RATE_AT_REST:
            out.append(f"the trajectory {end} at {abs(rate[j]):.0f} steps/s on axis {j + 1}")
    return out


def with_ramps(traj: JointTrajectory, config: BoardConfig) -> JointTrajectory:
    """``traj`` with a run-up before it and a ramp-out after it where its ends are in motion."""
    spu = config.steps_per_unit
    q, dq, ddq = _samples(traj)
    t = traj.t
    rate0, rate1 = dq[0] * spu, dq[-1] * spu
    if np.all(np.abs(rate0) < RATE_AT_REST) and np.all(np.abs(rate1) < RATE_AT_REST):
        return traj
    zero = np.zeros((1, 3))
    if np.any(np.abs(rate0) >= RATE_AT_REST):
        T = ramp_time(rate0, config)
        t = np.concatenate(([t[0] - T], t))
        q = np.vstack((q[:1] - dq[:1] * T / 2, q))
        dq, ddq = np.vstack((zero, dq)), np.vstack((zero, ddq))
    if np.any(np.abs(rate1) >= RATE_AT_REST):
        T = ramp_time(rate1, config)
        # past the last sample to rest, then back to it (rest to rest in 2T, a gentler piece):
        # the move ends where the trajectory does
        t = np.concatenate((t, [t[-1] + T, t[-1] + 3 * T]))
        q = np.vstack((q, q[-1:] + dq[-1:] * T / 2, q[-1:]))
        dq, ddq = np.vstack((dq, zero, zero)), np.vstack((ddq, zero, zero))
    return JointTrajectory(t - t[0], q, dq, ddq)
