"""Protocol v2: range rules and the stopping bound, the wrapping 32-bit clock, identity's limits.

The board logic (BoardCore) is driven by explicit ticks; the clock wrap, the
window, the rate limits and the exclusive port run over real pseudo-terminals.
Reference figures are computed here from the analytic circle (core IK), not
taken from the planner.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest
import serial

from delta_core.kinematics import inverse_kinematics
from hardware import protocol as P
from hardware.emulator import BoardCore
from hardware.errors import ConfigError, JointLimitError, PortBusyError, StepRateError
from hardware.framing import FrameDecoder, encode_frame
from hardware.joint_trajectory import JointTrajectory
from hardware.planner import TimeScaledWarning
from hardware.protocol import ErrorCode, Fault, Flag

from hw_helpers import CLOCK_HZ, ROBUST, ROBUST_BOARD, circle_trajectory, config_for, platform_circle

GOOD = dict(axis=1, kind=0, steps_per_rev=5000, transmission_micro=10_000_000, dir=1, min_steps=-10_000,
            max_steps=10_000, max_rate_hz=100_000, max_accel=2_000_000)
FIELDS = [f for f, _ in P.BY_NAME["configure_axis"].fields]


def msg(name, items=(), **fields):
    return P.Message(name, fields, tuple(items))


def cfg_reply(core, **change):
    return core.handle(msg("configure_axis", **dict(GOOD, **change)), 0)


# (field, bad value) -> the field's index is the detail; one case per rule of PROTOCOL.md §5a
BAD_FIELDS = [("kind", 2), ("steps_per_rev", 0), ("steps_per_rev", 2 ** 24 + 1), ("transmission_micro", 0),
              ("transmission_micro", 2 ** 32), ("dir", 0), ("dir", 2), ("min_steps", -(2 ** 31)),
              ("min_steps", 2 ** 31), ("max_steps", 2 ** 31), ("max_steps", -10_000), ("max_rate_hz", 0),
              ("max_rate_hz", 500_001), ("max_accel", 0), ("max_accel", 2 ** 32), ("max_accel", 1),
              ("max_accel", 49_999)]


@pytest.mark.parametrize("field,value", BAD_FIELDS)
def test_every_configure_axis_field_is_range_checked(field, value):
    core = BoardCore()
    r = cfg_reply(core, **{field: value})
    assert r == ("error", dict(code=ErrorCode.BAD_ARGUMENT, axis=1, detail=FIELDS.index(field)))
    assert not core.axes[1].configured                     # nothing changed


def test_boundary_values_are_accepted_and_the_axis_field_comes_first():
    core = BoardCore()
    ok = dict(steps_per_rev=2 ** 24, transmission_micro=2 ** 32 - 1, dir=-1, min_steps=-(2 ** 31 - 1),
              max_steps=2 ** 31 - 1, max_rate_hz=500_000, max_accel=250_000)   # a stop of exactly 2 s
    assert cfg_reply(core, **ok)[0] == "ack"
    assert cfg_reply(core, axis=3, kind=7) == ("error", dict(code=ErrorCode.BAD_ARGUMENT, axis=-1, detail=0))
    assert cfg_reply(core, axis=2 ** 63)[1]["detail"] == 0


def test_other_messages_are_range_checked_and_change_nothing():
    core = BoardCore(initial_positions=(5, 0, 0))
    bad = lambda name, **f: core.handle(msg(name, **f), 0)  # noqa: E731
    assert bad("configure_board", watchdog_ms=9)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=-1, detail=0)
    assert bad("configure_board", watchdog_ms=10_001)[1]["code"] == ErrorCode.BAD_ARGUMENT
    assert bad("enable", axes=8)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=-1, detail=0)
    assert bad("disable", axes=2 ** 40)[1]["code"] == ErrorCode.BAD_ARGUMENT
    assert bad("set_position", axis=3, position=0)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=-1, detail=0)
    assert bad("set_position", axis=0, position=2 ** 31)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=0, detail=1)
    assert cfg_reply(core, axis=0)[0] == "ack"
    assert bad("set_position", axis=0, position=10_001)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=0, detail=1)
    assert bad("move_start", clock=2 ** 32)[1] == dict(code=ErrorCode.BAD_ARGUMENT, axis=-1, detail=0)
    assert core.axes[0].position == 5
    assert core.watchdog_ticks == int(0.15 * core.clock_hz)


def test_move_start_near_2_to_60_then_a_valid_segment_is_refused_not_fatal():
    """Issue 12 item 7: the emulator died here (int64 overflow of the anchor)."""
    core = BoardCore()
    for k in range(3):
        assert cfg_reply(core, axis=k)[0] == "ack"
    assert core.handle(msg("enable", axes=7), 0)[0] == "ack"
    assert core.handle(msg("move_start", clock=2 ** 60 - 5), 0)[1]["code"] == ErrorCode.BAD_ARGUMENT
    r = core.handle(msg("queue_steps", items=[(P.head(0, False, True), 10, 200 << 12, 0)]), 0)
    assert r == ("error", dict(code=ErrorCode.NOT_ARMED, axis=0, detail=0))
    core.advance(10 ** 9)
    assert core.axes[0].position == 0 and not core.moving


def test_segment_add_beyond_31_bits_is_a_bad_segment():
    core = BoardCore()
    for k in range(3):
        cfg_reply(core, axis=k)
    core.handle(msg("enable", axes=7), 0)
    core.handle(msg("move_start", clock=1000), 0)
    r = core.handle(msg("queue_steps", items=[(P.head(0, False, True), 2, 10 ** 10, 2 ** 31)]), 10)
    assert r[1]["fault"] == Fault.BAD_SEGMENT and core.axes[0].position == 0


def test_stop_from_the_top_rate_ends_within_the_bound():
    """max_rate = 2 max_accel: a stop from the top rate takes 2 s and max_rate/... steps, as bounded."""
    core = BoardCore()
    rate, acc = 100_000, 50_000
    for k in range(3):
        assert cfg_reply(core, axis=k, max_rate_hz=rate, max_accel=acc, min_steps=-10 ** 6,
                         max_steps=10 ** 6)[0] == "ack"
    core.handle(msg("enable", axes=7), 0)
    core.handle(msg("move_start", clock=1000), 0)      # (a first step 15 µs ahead at least: START_MARGIN_S)
    core.handle(msg("queue_steps", items=[(P.head(0, False, False), 4000, 100 << 12, 0)]), 0)   # 100 kHz
    core.advance(CLOCK_HZ // 100)
    before = core.axes[0].position
    core.handle(msg("stop"), CLOCK_HZ // 100)
    core.advance(10 * CLOCK_HZ)
    ticks = np.concatenate(core.axes[0].log_ticks)
    ramp = ticks[ticks > CLOCK_HZ // 100]
    assert not core.moving and core.fault == Fault.NONE
    assert (ramp[-1] - CLOCK_HZ // 100) / CLOCK_HZ <= rate / acc              # <= 2 s
    assert core.axes[0].position - before <= rate * rate / (2 * acc) + 1      # <= max_rate steps
    assert abs(core.axes[0].position - before - rate * rate / (2 * acc)) <= 2


def test_host_refuses_an_unstoppable_configuration_naming_axis_and_field(emulator_factory, board_factory):
    emu = emulator_factory()
    cfg = config_for("3rus").with_axes(max_accel_steps_s2=1.0)
    b = board_factory(emu.port, cfg, activate=False)
    with pytest.raises(ConfigError) as e:
        b.configure()
    assert "axis 1 max_accel_steps_s2" in str(e.value) and "2 s" in str(e.value)
    assert not b.status().flags & Flag.CONFIGURED                          # nothing was sent


def test_home_outside_the_limits_is_refused_before_sending(emulator_factory, board_factory):
    from delta_core.robot import load_robot
    robot = load_robot("3rus")
    emu = emulator_factory(initial_positions=(7, 7, 7))
    b = board_factory(emu.port, config_for("3rus"), robot=robot)
    with pytest.raises(JointLimitError, match="joint 1"):
        b.home(q=(9.0, 9.0, 9.0))
    assert emu.positions_steps == (7, 7, 7)


# ------------------------------------------------------------------ over a pty

def test_a_move_runs_through_the_32_bit_clock_wrap_cycle_exact(emulator_factory, board_factory):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    q0 = circle.q[0]
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(q0)]
    emu = emulator_factory(initial_positions=x0, initial_clock=P.CLOCK_MOD - 4 * CLOCK_HZ)
    b = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    traj = JointTrajectory.min_jerk(q0, q0 + np.array([0.1, -0.08, 0.06]), 2.5)
    b.plan(traj, start_positions=x0)                               # warm the planner
    # stream() starts 0.35 s + its planning time (0.1-1 s on a busy machine) later: t0 lands
    # 0.3-1.5 s before the wrap, and the 2.5 s move steps through it on every axis
    while emu.now_tick() < P.CLOCK_MOD - int(1.8 * CLOCK_HZ):
        time.sleep(0.01)
    job = b.stream(traj)
    rep = job.wait(10.0)
    assert rep.steps_executed == rep.steps_commanded and min(rep.steps_commanded) > 100
    assert b.clock.wraps_seen >= 1
    pl = job.plan
    assert all(emu.step_log(j)[0][0] < P.CLOCK_MOD < emu.step_log(j)[0][-1] for j in range(3))  # across it
    for j in range(3):
        ticks, _ = emu.step_log(j)
        # the board's ticks are exactly the host's planned ticks: nothing shifted by 2^32
        assert np.array_equal(ticks, pl.axes[j].exec_ticks + job.t0_tick)
        err = ticks - (pl.axes[j].ideal_ticks + job.t0_tick)
        assert err.max() <= 0 and err.min() >= -25e-6 * CLOCK_HZ
    assert b.status().positions_steps == pl.end_positions


def test_host_keeps_within_the_boards_window(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    emu = emulator_factory(initial_positions=[math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])], window=3)
    b = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    assert b.identity.window == 3 and b.link.window == 3
    rep = b.run(traj)
    assert rep.steps_executed == rep.steps_commanded
    assert 2 <= b.link.peak_in_flight <= 3


def _analytic_rates(name, cfg, T=1.0):
    """|dq|·steps_per_unit on the analytic circle (core IK rates), (N, 3)."""
    from delta_core.robot import load_robot
    robot = load_robot(name)
    t = np.linspace(0, T, 20_001)
    ik = inverse_kinematics(robot, *platform_circle(name, t, T))
    return t, np.abs(ik.dq) * cfg.steps_per_unit


def test_summed_step_rate_is_refused_naming_sample_and_axis_then_time_scaled(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    t, rates = _analytic_rates("3rus", cfg)
    total = rates.sum(axis=1)
    limit = int(0.8 * total.max())
    emu = emulator_factory(initial_positions=[math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])],
                           max_rate_total=limit)
    b = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    with pytest.raises(StepRateError) as e:
        b.plan(traj)
    err = e.value
    assert "summed step rate" in str(err) and err.limit == limit and err.value > limit
    assert err.sample is not None and err.t is not None and err.joint in (0, 1, 2)
    # the first sample over the limit, from the analytic rates (grid <= 1 ms vs 50 µs here)
    t_first = t[np.argmax(total > limit)]
    assert abs(err.t - t_first) <= 2e-3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeScaledWarning)
        pl = b.plan(traj, time_scale=True)
    assert pl.time_scale == pytest.approx(total.max() / limit, rel=3e-3)
    assert emu.positions_steps == tuple(math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0]))


def test_axis_rate_is_capped_at_the_boards_max_rate_axis(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    emu = emulator_factory(max_rate_axis=20_000)
    b = board_factory(emu.port, cfg, robot=robot, activate=False)
    b.configure()
    assert emu.core.axes[0].max_rate_hz == 20_000
    with pytest.raises(StepRateError) as e:
        b.plan(traj)
    assert e.value.limit == 20_000 and "above the axis limit" in str(e.value)


def test_a_second_host_on_the_port_is_refused_and_the_first_keeps_working(emulator_factory, board_factory):
    from hardware.axis import BoardConfig
    from hardware.board import Board
    emu = emulator_factory()
    first = board_factory(emu.port, BoardConfig(), activate=False)
    second = Board(emu.port, BoardConfig())
    with pytest.raises(PortBusyError) as e:
        second.open()
    assert emu.port in str(e.value) and "in use" in str(e.value)
    assert first.status().fault == "NONE" and first.link.lost is None


def test_estop_input_pin_stops_at_once_and_blocks_clear_while_asserted(emulator_factory, board_factory):
    robot, traj = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    emu = emulator_factory(initial_positions=[math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])])
    b = board_factory(emu.port, cfg, robot=robot, **ROBUST_BOARD)
    job = b.stream(traj)
    t_start = job.t0_tick
    while emu.now_tick() < t_start + CLOCK_HZ // 5:
        time.sleep(0.005)
    emu.set_estop_input(True)
    pressed = emu.now_tick()
    with pytest.raises(Exception, match="ESTOP"):
        job.wait(5.0)
    last = max(int(emu.step_log(j)[0][-1]) for j in range(3))
    assert last <= pressed + CLOCK_HZ // 500                 # pulses end within a loop turn (2 ms)
    st = b.status()
    assert st.fault == "ESTOP" and st.flags & Flag.ESTOP_INPUT and all(st.enabled)
    with pytest.raises(Exception, match="FAULT_LATCHED"):
        b.clear_fault()
    emu.set_estop_input(False)
    assert b.clear_fault().fault == "NONE"


def test_frames_longer_than_162_are_rejected_bytes(emulator_factory):
    emu = emulator_factory()
    ser = serial.Serial(emu.port, 115200, timeout=0.01)
    dec = FrameDecoder()
    try:
        body = bytes((200, 0, P.BY_NAME["identify"].id)) + bytes(198)
        from hardware.crc import crc16
        c = crc16(body)
        ser.write(b"\x7e" + body + bytes((c >> 8, c & 0xFF)))
        tid, pl = P.encode("get_status")
        ser.write(encode_frame(0, tid, pl))
        out, end = [], time.monotonic() + 0.5
        while time.monotonic() < end and not out:
            out += dec.feed(ser.read(ser.in_waiting or 1))
        st = P.decode(out[0].type_id, out[0].payload)
        assert st.name == "status" and st["rx_rejected"] >= 1
    finally:
        ser.close()
