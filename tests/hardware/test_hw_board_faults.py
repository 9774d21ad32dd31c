"""Every fault and refusal of the board logic (BoardCore), driven by explicit clock ticks.

And, over a real pty with hand-made frames: a repeated frame is executed once
(its cached reply is sent again), a frame after a gap is held and the gap is
NAKed, a corrupted frame is rejected and counted.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import serial

from hardware import protocol as P
from hardware.emulator import BoardCore
from hardware.framing import FrameDecoder, encode_frame
from hardware.protocol import ErrorCode, Fault, Flag

F = 10_000_000
ONE = 1 << P.FRAC_BITS
RATE = 100_000          # min spacing 99 ticks
ACCEL = 2_000_000


def msg(name, items=(), **fields):
    return P.Message(name, fields, tuple(items))


def make_core(capacity=8):
    core = BoardCore(F, capacity, initial_positions=(100, 0, 0))
    for k in range(3):
        r = core.handle(msg("configure_axis", axis=k, kind=0, steps_per_rev=5000, transmission_micro=10_000_000,
                            dir=1, min_steps=-10_000, max_steps=10_000, max_rate_hz=RATE, max_accel=ACCEL), 0)
        assert r[0] == "ack"
    assert core.handle(msg("enable", axes=7), 0)[0] == "ack"
    return core


def seg(axis, count, interval_ticks, add=0, neg=False, final=False):
    return (P.head(axis, neg, final), count, interval_ticks * ONE, add)


def start(core, clock=1000, now=0):
    assert core.handle(msg("move_start", clock=clock), now)[0] == "ack"


def queue(core, now, *items):
    return core.handle(msg("queue_steps", items=items), now)


def test_steps_run_at_the_segment_ticks_and_count():
    core = make_core()
    start(core)
    queue(core, 10, seg(0, 10, 200), seg(0, 5, 300, final=True))
    core.advance(10 ** 6)
    ticks = np.concatenate(core.axes[0].log_ticks)
    assert list(ticks) == [1000 + 200 * m for m in range(1, 11)] + [3000 + 300 * m for m in range(1, 6)]
    a = core.axes[0]
    assert a.position == 115 and a.executed == 15 and a.done == 2 and not core.moving


def test_late_segment_faults():
    core = make_core()
    start(core, clock=1000)
    r = queue(core, 5000, seg(0, 3, 200))          # first step at tick 1200 < now
    assert r[1]["fault"] == Fault.LATE_SEGMENT and core.fault_axis == 0
    assert core.axes[0].position == 100            # nothing stepped


@pytest.mark.parametrize("ahead_s, late", [(P.START_MARGIN_S * 0.6, True), (P.START_MARGIN_S * 1.4, False)])
def test_a_first_step_closer_than_the_start_margin_is_late(ahead_s, late):
    # as on the firmware: setting DIR and programming the timer take time (PROTOCOL.md)
    core = make_core()
    start(core, clock=1000)
    now = 1000 + 200 - round(ahead_s * F)          # the first step at tick 1200
    r = queue(core, now, seg(0, 3, 200))
    assert (r[1].get("fault") == Fault.LATE_SEGMENT) is late


def test_queue_running_dry_mid_move_faults():
    core = make_core()
    start(core)
    queue(core, 10, seg(1, 4, 200))                 # not final
    core.advance(1000 + 4 * 200 + 1)
    assert core.fault == Fault.UNDERRUN and core.fault_axis == 1
    assert core.axes[1].position == 4


def test_segment_arriving_after_the_last_step_is_an_underrun():
    core = make_core()
    start(core)
    queue(core, 10, seg(1, 4, 200))                 # last step at tick 1800
    queue(core, 1900, seg(1, 4, 200, final=True))   # received after it
    core.advance(5000)
    assert core.fault == Fault.UNDERRUN


def test_step_rate_above_the_pulse_limit_faults():
    core = make_core()
    start(core)
    r = queue(core, 10, seg(2, 5, 90))              # 90 ticks < 99
    assert r[1]["fault"] == Fault.STEP_RATE and core.fault_axis == 2
    core2 = make_core()
    start(core2)
    queue(core2, 10, seg(2, 5, 100))
    r = queue(core2, 10, seg(2, 5, 150, add=-30 * ONE))   # spacing shrinks to 30 ticks
    assert r[1]["fault"] == Fault.STEP_RATE


def test_leaving_the_step_limits_faults_before_moving():
    core = make_core()
    core.handle(msg("set_position", axis=0, position=9950), 0)
    start(core)
    r = queue(core, 10, seg(0, 51, 200, final=True))    # 9950 + 51 > 10000
    assert r[1]["fault"] == Fault.POSITION_LIMIT
    core.advance(10 ** 7)
    assert core.axes[0].position == 9950


@pytest.mark.parametrize("item", [(0, 0, 200 * ONE, 0), (0, P.MAX_COUNT + 1, 200 * ONE, 0), (0, 3, 0, 0),
                                  (0, 3, 200 * ONE, -200 * ONE)])
def test_out_of_range_segments_fault(item):
    core = make_core()
    start(core)
    r = queue(core, 10, item)
    assert r[1]["fault"] == Fault.BAD_SEGMENT


def test_watchdog_stops_with_a_ramp_and_keeps_drivers_energised():
    core = make_core()
    core.handle(msg("configure_board", watchdog_ms=150), 0)
    start(core, clock=1000)
    queue(core, 0, seg(0, 4000, 500))               # 20 kHz for 0.2 s: longer than the watchdog
    t_fault = 150 * F // 1000
    core.advance(t_fault - 10)
    assert core.fault == Fault.NONE
    core.advance(t_fault + 1000)
    assert core.fault == Fault.WATCHDOG
    assert core.flags() & Flag.STOPPING
    core.advance(10 ** 8)
    ticks = np.concatenate(core.axes[0].log_ticks)
    ramp = ticks[ticks > t_fault]
    # decelerates from 20 kHz at the axis limit: ~v²/2a steps in ~v/a s, slowing down
    v, a = 20_000.0, float(ACCEL)
    assert abs(ramp.size - v * v / (2 * a)) <= 2
    assert (ramp[-1] - t_fault) / F <= v / a + 1e-3
    gaps = np.diff(ramp)
    assert np.all(np.diff(gaps) >= -1)
    # steps k = v t - a t²/2 (t from the fault): a least-squares quadratic gives v and a back
    c2, c1, _ = np.polyfit((ramp - t_fault) / F, np.arange(1, ramp.size + 1), 2)
    assert abs(-2 * c2 - a) <= 0.03 * a and abs(c1 - v) <= 0.03 * v
    assert all(ax.enabled for ax in core.axes) and not core.moving
    assert core.handle(msg("queue_steps", items=[seg(0, 1, 100)]), 10 ** 8)[1]["code"] == ErrorCode.FAULT_LATCHED


def test_fault_is_latched_until_position_is_read_back():
    core = make_core()
    start(core)
    queue(core, 10, seg(0, 4, 200))
    core.advance(10 ** 6)                           # underrun
    assert core.fault == Fault.UNDERRUN
    r = core.handle(msg("clear_fault"), 10 ** 6)
    assert r == ("error", dict(code=ErrorCode.POSITION_NOT_READ, axis=0, detail=int(Fault.UNDERRUN)))
    assert core.handle(msg("move_start", clock=2 * 10 ** 6), 10 ** 6)[1]["code"] == ErrorCode.FAULT_LATCHED
    st = core.handle(msg("get_status"), 10 ** 6)[1]
    assert st["pos1"] == 104 and st["fault"] == Fault.UNDERRUN and st["flags"] & Flag.POSITION_READ
    assert core.handle(msg("clear_fault"), 10 ** 6)[1]["fault"] == Fault.NONE
    start(core, clock=2 * 10 ** 6, now=10 ** 6)


def test_estop_stops_pulses_at_once():
    core = make_core()
    start(core)
    queue(core, 10, seg(0, 1000, 200, final=True))
    core.advance(50_000)
    n = core.axes[0].position
    core.handle(msg("estop"), 50_000)
    core.advance(10 ** 7)
    assert core.axes[0].position == n and core.fault == Fault.ESTOP and core.axes[0].enabled


def test_stop_decelerates_without_a_fault():
    core = make_core()
    start(core)
    queue(core, 10, seg(0, 3000, 100))
    core.advance(100_000)
    before = core.axes[0].position
    core.handle(msg("stop"), 100_000)
    core.advance(10 ** 7)
    assert core.fault == Fault.NONE and not core.moving
    # from 100 kHz at 2e6 steps/s²: v²/2a = 2500 steps of ramp, queue dropped
    assert abs(core.axes[0].position - before - 2500) <= 2
    assert core.axes[0].enabled


def test_refusals_leave_the_board_unchanged():
    core = make_core(capacity=2)
    r = queue(core, 0, seg(0, 1, 200))
    assert r[1]["code"] == ErrorCode.NOT_ARMED
    start(core)
    r = queue(core, 10, seg(0, 1, 200), seg(0, 1, 200), seg(0, 1, 200))
    assert r[1]["code"] == ErrorCode.QUEUE_FULL and not core.moving
    queue(core, 10, seg(0, 2, 200))
    assert core.handle(msg("disable", axes=7), 10)[1]["code"] == ErrorCode.BUSY
    assert core.handle(msg("set_position", axis=0, position=0), 10)[1]["code"] == ErrorCode.BUSY
    assert core.handle(msg("move_start", clock=10), 10)[1]["code"] == ErrorCode.BUSY
    cfg = dict(axis=0, kind=0, steps_per_rev=5000, transmission_micro=1, dir=1, min_steps=0, max_steps=1,
               max_rate_hz=1, max_accel=1)
    assert core.handle(msg("configure_axis", **cfg), 10)[1]["code"] == ErrorCode.BUSY
    core2 = make_core()
    core2.handle(msg("disable", axes=1), 0)
    assert core2.handle(msg("move_start", clock=100), 0)[1]["code"] == ErrorCode.NOT_ENABLED
    bad = dict(cfg, max_steps=-5)
    assert core2.handle(msg("configure_axis", **bad), 0)[1]["code"] == ErrorCode.BAD_ARGUMENT


# ------------------------------------------------------------------ over a real pty

def exchange(ser, dec, frames, wait=0.3):
    ser.write(b"".join(frames))
    out, end = [], time.monotonic() + wait
    while time.monotonic() < end:
        out += dec.feed(ser.read(ser.in_waiting or 1))
    return [(f.seq, P.decode(f.type_id, f.payload)) for f in out]


def frame(seq, name, items=(), **fields):
    tid, payload = P.encode(name, items=items, **fields)
    return encode_frame(seq, tid, payload)


def test_duplicates_are_executed_once_and_gaps_are_held(emulator_factory):
    emu = emulator_factory(initial_positions=(0, 0, 0))
    ser = serial.Serial(emu.port, 115200, timeout=0.01)
    dec = FrameDecoder()
    try:
        got = exchange(ser, dec, [frame(0, "identify")])
        assert got[0][1].name == "identity"
        cfg = dict(kind=0, steps_per_rev=5000, transmission_micro=10_000_000, dir=1, min_steps=-10 ** 6,
                   max_steps=10 ** 6, max_rate_hz=200_000, max_accel=20_000_000)
        fr = [frame(1 + k, "configure_axis", axis=k, **cfg) for k in range(3)] + [frame(4, "enable", axes=7)]
        assert [m.name for _, m in exchange(ser, dec, fr)] == ["ack"] * 4
        q = frame(6, "queue_steps", items=[seg(0, 50, 1000, final=True)])
        # the queue frame arrives before the move_start it follows: held, gap NAKed
        got = exchange(ser, dec, [q])
        assert got == [(6, P.Message("nak", dict(expected=5), ()))]
        start_fr = frame(5, "move_start", clock=emu.now_tick() + F // 10)
        got = exchange(ser, dec, [start_fr, q, q])    # the gap filled, then q twice more
        # 5 executes, then the held 6; both later copies of 6 get its cached reply
        assert [s for s, m in got] == [5, 6, 6, 6] and all(m.name == "ack" for _, m in got)
        time.sleep(0.3)
        assert emu.core.fault_log == []
        assert emu.positions_steps[0] == 50            # executed once, not twice
        st = exchange(ser, dec, [frame(7, "get_status")])[0][1]
        assert st["exec1"] == 50 and st["rx_duplicates"] >= 1 and st["tx_resent"] >= 1
        # a corrupted frame is dropped and its bytes counted
        bad = bytearray(frame(8, "heartbeat"))
        bad[3] ^= 0x10
        assert exchange(ser, dec, [bytes(bad)], wait=0.1) == []
        st = exchange(ser, dec, [frame(8, "get_status")])[0][1]
        assert st["rx_rejected"] >= 1
    finally:
        ser.close()
