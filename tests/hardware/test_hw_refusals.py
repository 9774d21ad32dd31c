"""Refusals before anything is sent, and time-scaling when asked for.

Physics checks: a time-scaled circle is the same circle with a longer period,
so its torques are recomputed here from the platform path (core inverse
dynamics, model 1) and must sit at the budget, not above it.
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from delta_core.dynamics import inverse_dynamics
from delta_core.robot import load_robot
from hardware.axis import BoardConfig
from hardware.errors import (AccelerationError, JointLimitError, StartMismatchError, StepRateError,
                             TorqueLimitError, TrajectoryInputError)
from hardware.joint_trajectory import JointTrajectory
from hardware.planner import TimeScaledWarning, plan

from hw_helpers import CLOCK_HZ, circle_trajectory, config_for, platform_circle


def test_joint_limit_is_refused_naming_joint_sample_and_margin():
    robot = load_robot("3rus")
    cfg = BoardConfig.from_description(robot)
    q0 = np.array([0.2, 0.2, 0.2])
    q1 = np.array([0.2, 1.9, 0.2])                      # limit 1.75 rad
    traj = JointTrajectory.min_jerk(q0, q1, 2.0)
    with pytest.raises(JointLimitError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot, time_scale=True)
    err = e.value
    assert err.joint == 1 and err.sample == 1 and err.t == pytest.approx(2.0)
    assert err.limit == pytest.approx(1.75, abs=1e-4) and err.margin == pytest.approx(1.75 - 1.9, abs=1e-4)
    assert "joint 2" in str(err) and "margin" in str(err) and err.scale is None


def test_step_limits_of_the_axes_are_enforced_on_the_interpolant():
    cfg = BoardConfig().with_axes(min_steps=-100, max_steps=100)
    spu = cfg.steps_per_unit[0]
    # samples inside the limits, but the spline overshoots between them
    t = np.array([0.0, 0.5, 1.0])
    q = np.array([[0, 0, 0], [99 / spu, 0, 0], [0, 0, 0]], float)
    dq = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0]], float)
    dq[0, 0] = 2000 / spu                                 # steep start: overshoot above 100 steps
    traj = JointTrajectory(t, q, dq)
    with pytest.raises(JointLimitError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ)
    assert e.value.joint == 0 and e.value.value * spu > 100


def test_step_rate_refused_then_time_scaled_with_a_warning():
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", max_step_rate_hz=20_000.0)   # the circle peaks at 34.8 kHz
    with pytest.raises(StepRateError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot)
    assert e.value.scale == pytest.approx(34_795.5 / 20_000, rel=2e-3)
    assert "steps/s" in str(e.value)
    with pytest.warns(TimeScaledWarning, match="slowed down"):
        pl = plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot, time_scale=True)
    assert pl.time_scale == pytest.approx(e.value.scale, rel=1e-3)
    ideal_peak = max(1 / np.diff(i.times).min() for i in pl.ideal)
    assert 19_900 < ideal_peak <= 20_000
    # executed spacing may be one clock tick shorter than the ideal one (rounding to ticks)
    assert max(pl.peak_step_rate_hz) <= CLOCK_HZ / (CLOCK_HZ / 20_000 - 1)
    assert pl.duration_s == pytest.approx(pl.time_scale)


def test_acceleration_refused():
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", max_accel_steps_s2=1.0e5)     # the circle needs 2.33e5 steps/s²
    with pytest.raises(AccelerationError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot)
    assert e.value.scale == pytest.approx(math.sqrt(233_036.8 / 1e5), rel=2e-3)


def test_torque_refused_then_scaled_exactly_to_the_budget():
    T = 0.3
    robot, traj = circle_trajectory("3rus", T=T, n=601)
    # this circle also needs 2.6e6 steps/s²: lift the acceleration limit so that the torque check is the one tested
    cfg = config_for("3rus", max_accel_steps_s2=2e7)
    limit = cfg.torque_limits[0]
    assert limit == pytest.approx(3.5 * 10 * 0.5)
    with pytest.raises(TorqueLimitError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot)
    err = e.value
    assert err.joint is not None and err.sample is not None and err.margin < 0
    assert abs(err.value) > limit and "N·m" in str(err)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        pl = plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot, time_scale=True)
    assert any(issubclass(x.category, TimeScaledWarning) for x in w)
    k = pl.time_scale
    assert k == pytest.approx(err.scale, rel=1e-3)
    # the scaled trajectory is the circle of period k·T: its torques straight from the core
    t = np.linspace(0, k * T, 4001)
    tau = inverse_dynamics(robot, *platform_circle("3rus", t, k * T), model=1).tau
    peak = np.abs(tau).max()
    assert peak <= limit * (1 + 1e-4)
    assert peak >= limit * (1 - 2e-3)                     # the smallest factor: the budget is used


def test_gravity_beyond_the_budget_cannot_be_time_scaled():
    robot = load_robot("3rus").with_(drive=dict(motor_torque_Nm=0.3, gear_ratio=10.0))
    cfg = BoardConfig.from_description(robot)             # 1.5 N·m < 2.74 N·m of holding torque
    _, traj = circle_trajectory("3rus", T=10.0)
    with pytest.raises(TorqueLimitError) as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot, time_scale=True)
    assert e.value.scale is None


def test_start_must_match_the_board_position():
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus")
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]
    plan(traj, cfg, clock_hz=CLOCK_HZ, start_positions=x0)
    bad = list(x0)
    bad[2] += 1
    with pytest.raises(StartMismatchError, match="axis 3 is at step"):
        plan(traj, cfg, clock_hz=CLOCK_HZ, start_positions=bad)


def test_refused_trajectory_sends_no_motion(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus", T=0.3, n=601)
    cfg = config_for("3rus", max_accel_steps_s2=2e7)   # refused by the torque check, not the acceleration one
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]
    emu = emulator_factory(initial_positions=x0)
    board = board_factory(emu.port, cfg, robot=robot)
    with pytest.raises(TorqueLimitError):
        board.run(traj)
    st = board.status()
    assert not st.flags & 2 and not st.moving            # no move_start reached the board
    assert all(emu.step_log(j)[0].size == 0 for j in range(3))
    assert emu.positions_steps == tuple(x0)


@pytest.mark.parametrize("text, match", [
    ("t,q1,q2\n0,0,0\n", "missing column"),
    ("t,q1,q2,q3\n0,0,0,0\n0,1,1,1\n", "increase strictly"),
    ("t,q1,q2,q3\n0,0,0,0\n0.1,nan,0,0\n", "non-finite value at line 3"),
    ("t,q1,q2,q3\n0,0,0,0\n0.1,x,0,0\n", "line 3 has a non-numeric"),
    ("t,q1,q2,q3\n0,0,0,0\n", "at least 2 samples"),
])
def test_bad_csv_is_refused_with_its_line(tmp_path, text, match):
    p = tmp_path / "traj.csv"
    p.write_text(text)
    with pytest.raises(TrajectoryInputError, match=match):
        JointTrajectory.from_csv(p)


def test_core_inverse_dynamics_csv_is_accepted(tmp_path):
    robot, traj = circle_trajectory("3rus", n=201)
    tau = np.zeros_like(traj.q)
    cols = ["t", "x", "y", "z", "q1", "q2", "q3", "dq1", "dq2", "dq3", "ddq1", "ddq2", "ddq3",
            "tau1", "tau2", "tau3"]
    P = platform_circle("3rus", traj.t)[0]
    data = np.column_stack((traj.t, P, traj.q, traj.dq, traj.ddq, tau))
    p = tmp_path / "id.csv"
    np.savetxt(p, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    back = JointTrajectory.from_csv(p)
    assert np.array_equal(back.q, traj.q) and np.array_equal(back.ddq, traj.ddq)


def test_velocity_jump_from_rest_is_refused_when_a_start_rate_is_set():
    robot, traj = circle_trajectory("3rus")              # starts at full speed on legs 2 and 3
    cfg = config_for("3rus", max_start_rate_hz=2000.0)
    with pytest.raises(StepRateError, match="velocity jump from rest at the start") as e:
        plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot)
    spu = cfg.steps_per_unit[1]
    assert e.value.joint == 1 and e.value.value == pytest.approx(abs(traj.dq[0, 1]) * spu)
    with pytest.warns(TimeScaledWarning):
        pl = plan(traj, cfg, clock_hz=CLOCK_HZ, robot=robot, time_scale=True)
    assert np.abs(pl.trajectory.dq[[0, -1]]).max() * spu <= 2000.0 * (1 + 1e-6)
