"""A trajectory in motion at its ends gets a run-up and a ramp-out (hardware.ramps), so the board
moves from rest to rest; checked on the interpolant and against the emulator's motor model."""
from __future__ import annotations

import math

import numpy as np

from hardware.joint_trajectory import JointTrajectory
from hardware.ramps import ACCEL_SHARE, RATE_AT_REST, jumps, with_ramps

from hw_helpers import ROBUST, ROBUST_BOARD, circle_trajectory, config_for, rest_to_rest_circle


def _x0(cfg, traj):
    return [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]


def test_the_circle_gets_ramps_at_rest_within_the_acceleration_share_and_keeps_its_samples():
    robot, circle = circle_trajectory("3rus")           # starts and ends at ~24 800 steps/s
    cfg = config_for("3rus")
    spu = cfg.steps_per_unit
    moved = with_ramps(circle, cfg)
    assert moved.t.size == circle.t.size + 3                       # run-up; ramp-out and back
    np.testing.assert_array_equal(moved.q[1:-2], circle.q)         # the path itself as given
    np.testing.assert_array_equal(moved.dq[1:-2], circle.dq)
    np.testing.assert_array_equal(moved.ddq[1:-2], circle.ddq)
    np.testing.assert_allclose(np.diff(moved.t[1:-2]), np.diff(circle.t), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(moved.q[-1], circle.q[-1])       # it ends where the path does
    t, q, dq, ddq = moved.dense(1e-4)
    assert np.all(np.abs(dq[0] * spu) < RATE_AT_REST) and np.all(np.abs(dq[-1] * spu) < RATE_AT_REST)
    amax = np.array([a.max_accel_steps_s2 for a in cfg.axes])
    ramp = (t <= moved.t[1]) | (t >= moved.t[-3])
    peak = np.abs(ddq[ramp] * spu).max(axis=0)
    # the circle's own acceleration at its ends adds to the smoothstep's 15/8 v/T
    ends = np.abs(np.stack((circle.ddq[0], circle.ddq[-1])) * spu).max(axis=0)
    assert np.all(peak <= ACCEL_SHARE * amax + ends + 1e-6 * amax)


def test_a_move_from_rest_to_rest_is_left_as_it_is():
    robot, traj = rest_to_rest_circle("3rus", T=1.0)
    assert with_ramps(traj, config_for("3rus")) is traj and jumps(traj, config_for("3rus")) == []
    robot, circle = circle_trajectory("3rus")
    assert jumps(with_ramps(circle, config_for("3rus")), config_for("3rus")) == []


def test_without_given_rates_the_interpolant_is_kept_between_the_samples():
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus")
    only_q = JointTrajectory(circle.t[:201], circle.q[:201])       # the spline of q alone
    moved = with_ramps(only_q, cfg)
    mid = 0.5 * (only_q.t[10:-10] + only_q.t[11:-9])
    np.testing.assert_allclose(moved.evaluate(mid - only_q.t[0] + moved.t[1])[0], only_q.evaluate(mid)[0],
                               rtol=0, atol=1e-12)


def test_the_motors_follow_the_ramped_circle_and_drop_steps_of_the_jump(emulator_factory, board_factory):
    # the emulator's motor model drops the pulses the motor's torque cannot follow
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    lost = {}
    for name, path in (("jump", circle), ("ramped", with_ramps(circle, cfg))):
        emu = emulator_factory(initial_positions=_x0(cfg, path), robot=robot, drop_steps_over_torque=True)
        board = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
        rep = board.run(path)
        assert rep.steps_executed == rep.steps_commanded
        lost[name] = emu.lost_steps()
        board.close()
    assert any(v != 0 for v in lost["jump"]), lost              # a start at 24 800 steps/s from rest
    assert lost["ramped"] == (0, 0, 0), lost


def test_with_rates_only_the_cubic_pieces_are_kept_between_the_samples():
    # (a quintic through accelerations sampled at the knots would bend a C¹ cubic Hermite path)
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus")
    rates = JointTrajectory(circle.t[:201], circle.q[:201], circle.dq[:201])
    moved = with_ramps(rates, cfg)
    assert moved.ddq is None and jumps(moved, cfg) == []
    mid = 0.5 * (rates.t[10:-10] + rates.t[11:-9])
    np.testing.assert_allclose(moved.evaluate(mid - rates.t[0] + moved.t[1])[0], rates.evaluate(mid)[0],
                               rtol=0, atol=1e-12)
