"""Open loop: steps lost to an overloaded or stalled motor go unnoticed by the board.

The emulator's motor model drops the pulses of windows in which the demanded
torque (core inverse dynamics of the pulse motion) exceeds the axis budget,
or every pulse of a stalled axis.  The board's counters still report every
pulse: only the host's torque check, before sending, protects the robot.

The trajectories here start and end at rest: the reference circles start at
full speed, and the jump from rest is itself an (unbounded) torque demand
that the motor model rightly punishes.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.errors import TorqueLimitError

from hw_helpers import ROBUST, ROBUST_BOARD, circle_trajectory, config_for, rest_to_rest_circle


def _x0(cfg, traj):
    return [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]


def test_overloaded_motor_loses_steps_the_board_cannot_see(emulator_factory, board_factory):
    robot, fast = rest_to_rest_circle("3rus", T=0.6)          # ~3x the angular rate of T = 1 s
    # deliberately too fast: lift the acceleration limit so that only the torque budget is exceeded
    cfg = config_for("3rus", **{**ROBUST, "max_accel_steps_s2": 2e7})
    emu = emulator_factory(initial_positions=_x0(cfg, fast), robot=robot, drop_steps_over_torque=True)
    checked = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    with pytest.raises(TorqueLimitError):
        checked.run(fast)                                 # the host's check refuses it
    checked.close()
    unchecked = board_factory(emu.port, cfg, robot=None, **ROBUST_BOARD)   # no torque check
    rep = unchecked.run(fast)
    assert rep.steps_executed == rep.steps_commanded      # the board issued every pulse ...
    assert unchecked.status().positions_steps == tuple(_x0(cfg, fast))
    lost = emu.lost_steps()
    motor = emu.motor_positions()
    assert any(v != 0 for v in lost)                      # ... but the motors did not follow
    assert motor != emu.positions_steps


def test_feasible_circle_loses_nothing(emulator_factory, board_factory):
    robot, traj = rest_to_rest_circle("3rus", T=2.0)
    cfg = config_for("3rus", **ROBUST)
    emu = emulator_factory(initial_positions=_x0(cfg, traj), robot=robot, drop_steps_over_torque=True)
    board = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    board.run(traj)
    assert emu.lost_steps() == (0, 0, 0)
    assert emu.motor_positions() == emu.positions_steps


def test_stalled_axis_loses_its_steps_only(emulator_factory, board_factory):
    robot, full = circle_trajectory("3rus")
    half = type(full)(full.t[:501], full.q[:501], full.dq[:501], full.ddq[:501])   # half a turn
    cfg = config_for("3rus", **ROBUST)
    start = _x0(cfg, half)
    emu = emulator_factory(initial_positions=start)
    board = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    emu.stall_axis(1)
    rep = board.run(half)
    assert rep.steps_executed == rep.steps_commanded and rep.net_steps[1] != 0
    assert emu.lost_steps() == (0, rep.net_steps[1], 0)
    motor = emu.motor_positions()
    assert motor[1] == start[1]                               # the stalled motor never moved
    assert motor[0] == emu.positions_steps[0] and motor[2] == emu.positions_steps[2]
    assert board.status().positions_steps[1] == start[1] + rep.net_steps[1]   # the board thinks it did
