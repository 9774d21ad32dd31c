"""The T = 1 s reference circles through the board emulator, over a real pty with real pyserial.

Checked against references the planner does not produce:
* pulses: the emulator's own step log (what the board issued), its
  position counters, and round(q·steps_per_unit) of the samples;
* step times: each logged pulse against the time at which the *analytic*
  circle crosses that pulse's half-step level (closed-form leg IK written
  in the test, Newton in t): never late, at most 25 µs early;
* a noisy link (1 corrupted byte in 1000, both ways, plus dropped bytes,
  10 ms more reply latency and a board clock 300 ppm fast): the same pulses
  at the same board ticks — nothing lost, nothing doubled.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hw_helpers import CLOCK_HZ, ROBUST, ROBUST_BOARD, circle_trajectory, config_for, ideal_step_times

EARLY_S = 25e-6


def start_steps(cfg, traj):
    return [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]


def run_circle(name, emulator_factory, board_factory, **emu_kw):
    robot, traj = circle_trajectory(name)
    cfg = config_for(name, **ROBUST)
    emu = emulator_factory(initial_positions=start_steps(cfg, traj), **emu_kw)
    board = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    report = board.run(traj)
    return robot, traj, cfg, emu, board, report


def check_against_oracle(name, traj, cfg, emu, report):
    for j in range(3):
        ticks, dirs = emu.step_log(j)
        spu = cfg.steps_per_unit[j]
        x0 = math.floor(traj.q[0, j] * spu + 0.5)
        x1 = math.floor(traj.q[-1, j] * spu + 0.5)
        assert ticks.size == report.steps_commanded[j] == report.steps_executed[j]
        assert int(dirs.sum()) == x1 - x0 == report.net_steps[j]
        assert emu.positions_steps[j] == x1 == report.positions_steps[j]
        t_exec = (ticks - report.start_tick) / CLOCK_HZ
        pos = x0 + np.concatenate(([0], np.cumsum(dirs)[:-1]))
        level = pos + 0.5 * dirs
        t_ideal, resid = ideal_step_times(name, spu, level, t_exec, j, branch_ref=traj.q[0, j])
        assert resid.max() < 1e-6
        err = t_exec - t_ideal
        assert err.max() <= 1e-9, f"axis {j + 1}: a step {err.max() * 1e6:.3f} µs late"
        assert err.min() >= -EARLY_S - 1e-9, f"axis {j + 1}: a step {-err.min() * 1e6:.3f} µs early"


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_circle_executes_exactly_the_commanded_steps_on_time(name, emulator_factory, board_factory):
    robot, traj, cfg, emu, board, report = run_circle(name, emulator_factory, board_factory)
    check_against_oracle(name, traj, cfg, emu, report)
    st = board.status()
    assert st.fault == "NONE" and not st.moving and all(st.enabled)
    assert report.max_step_time_error_us <= 25.0 and report.max_late_us <= 0.0


def test_fast_3rus_circle_fits_in_30_percent_of_the_link(emulator_factory, board_factory):
    _, _, _, _, _, report = run_circle("3rus", emulator_factory, board_factory)
    # host -> board bytes over the trajectory's duration, 10 bits a byte at 115200 baud
    assert report.link_utilisation <= 0.30
    assert report.retransmits == 0


def test_noisy_link_gives_the_same_pulses(emulator_factory, board_factory):
    robot, traj, cfg, emu, board, report = run_circle(
        "3rus", emulator_factory, board_factory, byte_error_rate=1e-3, drop_rate=2e-4, seed=5,
        reply_latency_s=0.01, clock_ppm=300.0)
    check_against_oracle("3rus", traj, cfg, emu, report)
    # the same plan on a clean link: identical pulse ticks (relative to the start)
    pl = board.plan(traj, start_positions=start_steps(cfg, traj))
    for j in range(3):
        ticks, dirs = emu.step_log(j)
        assert np.array_equal(ticks - report.start_tick, pl.axes[j].exec_ticks)
        assert np.array_equal(dirs, pl.axes[j].dirs)
    # the noise was real and was dealt with by both ends
    assert emu.rx.corrupted > 0 and emu.tx.corrupted > 0 and emu.rx.dropped > 0
    st = board.status()
    assert st.board_rx_rejected_bytes + report.rejected_bytes > 0
    assert report.retransmits > 0
    assert st.board_rx_duplicates >= 0 and st.fault == "NONE"
