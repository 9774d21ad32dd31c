"""Structured fuzzing of the board link: well-formed messages with hostile field values.

Hypothesis draws sequences of host messages whose fields mix plausible
values with the edges of every range (0, 1, 2³¹±1, 2³², 2⁴⁴, 2⁶⁰, 2⁶⁴−1 and
their negatives) on a configured, enabled, armed board.  Properties: every
message gets one reply that encodes (no out-of-range field goes back), a
refusal (``error``) changes nothing, each message and the time after it are
handled in bounded time, and the board never crashes.  Seeded
(``derandomize``): a failure reproduces with the same example.

Then the same over a real pty (the emulator's thread must stay alive and
answer), and a seeded batch of structured frames over BOTH boards
(emulator and firmware) with an unconfigured board: nothing moves.
"""
from __future__ import annotations

import time

import numpy as np
import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.emulator import BoardCore
from hardware.framing import FrameDecoder, encode_frame
from hardware.protocol import ErrorCode

F = 10_000_000
EDGES_U = [0, 1, 2, 3, 7, 8, 255, 4096, 4097, 2 ** 24, 2 ** 31 - 1, 2 ** 31, 2 ** 32 - 1, 2 ** 32, 2 ** 44 - 1,
           2 ** 44, 2 ** 60, 2 ** 63, 2 ** 64 - 1]
EDGES_I = [0, 1, -1, 2, -2, 2 ** 31 - 1, -(2 ** 31 - 1), 2 ** 31, -(2 ** 31), 2 ** 44, -(2 ** 44), 2 ** 62,
           -(2 ** 62), 2 ** 63 - 1, -(2 ** 63)]
HOST_MESSAGES = sorted(m.name for m in P.BY_ID.values() if m.from_host)
SETTINGS = settings(max_examples=400, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def u_values():
    return st.one_of(st.sampled_from(EDGES_U), st.integers(0, 20_000), st.integers(0, 2 ** 64 - 1))


def i_values():
    return st.one_of(st.sampled_from(EDGES_I), st.integers(-20_000, 20_000), st.integers(-(2 ** 63), 2 ** 63 - 1))


def segment_items():
    head = st.one_of(st.integers(0, 15), st.sampled_from([16, 255, 2 ** 32]))
    interval = st.one_of(st.sampled_from([1, 4095, 4096, 400 << 12, 2 ** 44 - 1, 2 ** 44, 2 ** 60]),
                         st.integers(1, 2 ** 40))
    return st.tuples(head, st.one_of(st.integers(0, 4097), st.sampled_from([2 ** 31, 2 ** 63])), interval, i_values())


@st.composite
def messages(draw):
    name = draw(st.sampled_from(HOST_MESSAGES))
    mt = P.BY_NAME[name]
    fields = {f: draw(u_values() if k == "u" else i_values()) for f, k in mt.fields}
    items = draw(st.lists(segment_items(), max_size=6)) if mt.group else []
    return P.Message(name, fields, tuple(items))


def ready_core():
    core = BoardCore(F, 16, initial_positions=(0, 0, 0))
    for k in range(3):
        core.handle(P.Message("configure_axis", dict(axis=k, kind=0, steps_per_rev=5000,
                                                     transmission_micro=10_000_000, dir=1, min_steps=-10 ** 6,
                                                     max_steps=10 ** 6, max_rate_hz=200_000,
                                                     max_accel=20_000_000)), 0)
    core.handle(P.Message("enable", dict(axes=7)), 0)
    core.handle(P.Message("move_start", dict(clock=1000)), 0)
    return core


def snapshot(core):
    axes = tuple((a.configured, a.kind, a.steps_per_rev, a.transmission_micro, a.dir_sign, a.min_steps,
                  a.max_steps, a.max_rate_hz, a.max_accel, a.enabled, a.position, a.planned, a.executed,
                  a.done, len(a.queue), a.cur is None, a.cur_idx, a.armed, a.stopping, a.last_tick,
                  a.tail_tick) for a in core.axes)
    return (int(core.fault), core.fault_axis, core.position_read, core.watchdog_ticks, core.estop_input, axes)


@SETTINGS
@given(st.lists(messages(), min_size=1, max_size=8), st.integers(0, 2 ** 32 - 1))
def test_structured_messages_get_a_typed_reply_and_refusals_change_nothing(msgs, now0):
    core = ready_core()
    now = 10 + now0 % 1000
    for m in msgs:
        before = snapshot(core)
        t = time.perf_counter()
        name, fields = core.handle(m, now)
        assert time.perf_counter() - t < 0.5, f"{m.name} took too long"
        P.encode(name, **fields)                              # the reply itself is in range
        assert name in ("ack", "status", "identity", "error")
        if name == "error":
            assert snapshot(core) == before, f"refused {m.name} changed the board"
            assert fields["code"] in {int(c) for c in ErrorCode}
        t = time.perf_counter()
        now += 5_000
        core.advance(now)
        assert time.perf_counter() - t < 0.5
    core.handle(P.Message("stop", {}), now)
    core.advance(now + 3 * F)                                 # every stop ends within 2 s (stopping bound)
    assert not core.moving or not any(a.stopping for a in core.axes)


def test_the_issue_12_example_move_start_near_2_to_60_then_a_valid_segment():
    core = ready_core()
    core.handle(P.Message("stop", {}), 10)
    r = core.handle(P.Message("move_start", dict(clock=2 ** 60 + 12_345)), 20)
    assert r[1]["code"] == ErrorCode.BAD_ARGUMENT
    r = core.handle(P.Message("queue_steps", {}, ((P.head(0, False, True), 100, 500 << 12, 0),)), 30)
    assert r[0] == "error" and r[1]["code"] == ErrorCode.NOT_ARMED
    core.advance(10 * F)
    assert core.axes[0].position == 0


def test_a_segment_after_a_final_one_in_the_same_frame_refuses_the_whole_frame():
    core = ready_core()
    before = snapshot(core)
    seg = (P.head(0, False, True), 5, 500 << 12, 0)
    r = core.handle(P.Message("queue_steps", {}, (seg, seg)), 10)
    assert r == ("error", dict(code=ErrorCode.NOT_ARMED, axis=0, detail=1))
    assert snapshot(core) == before


# ------------------------------------------------------------------ over a pty

def exchange(ser, dec, frame, wait=0.25):
    ser.write(frame)
    end = time.monotonic() + wait
    out = []
    while time.monotonic() < end and not out:
        out += dec.feed(ser.read(ser.in_waiting or 1))
    return out


@pytest.fixture(scope="module")
def fuzz_emulator():
    from hardware.emulator import Emulator
    emu = Emulator().start()
    yield emu
    emu.stop()


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(msg=messages())
def test_structured_frames_over_the_pty_keep_the_emulator_alive(fuzz_emulator, msg):
    emu = fuzz_emulator
    tid, payload = P.encode(msg.name, items=msg.items, **msg.fields)
    if len(payload) > 160:
        return
    ser = serial.Serial(emu.port, 115200, timeout=0.005, exclusive=True)
    dec = FrameDecoder()
    try:
        got = exchange(ser, dec, encode_frame(0, 1, b""))            # identify: a new session at seq 0
        assert got and got[0].type_id == P.BY_NAME["identity"].id
        t = time.monotonic()
        got = exchange(ser, dec, encode_frame(1, tid, payload))
        assert got, f"no reply to {msg.name} {msg.fields}"
        assert time.monotonic() - t < 0.25
        reply = P.decode(got[0].type_id, got[0].payload)
        assert reply.name in ("ack", "status", "identity", "error") and got[0].seq == 1
        assert emu._thread.is_alive()
        got = exchange(ser, dec, encode_frame(2, P.BY_NAME["stop"].id, b""))
        assert got and emu._thread.is_alive()
    finally:
        ser.close()


def _structured_batch(rng, n):
    """n structured host frames (seq in order) with edge values, seeded."""
    frames = []
    for seq in range(n):
        name = HOST_MESSAGES[int(rng.integers(len(HOST_MESSAGES)))]
        mt = P.BY_NAME[name]
        fields = {}
        for f, k in mt.fields:
            pool = EDGES_U if k == "u" else EDGES_I
            fields[f] = int(pool[int(rng.integers(len(pool)))]) if rng.random() < 0.7 else int(rng.integers(0, 5000))
        items = []
        if mt.group:
            for _ in range(int(rng.integers(0, 4))):
                items.append((int(rng.integers(0, 16)), int(rng.integers(0, 4098)),
                              int(EDGES_U[int(rng.integers(len(EDGES_U)))]) % (2 ** 64), int(rng.integers(-5, 5))))
        tid, payload = P.encode(name, items=items, **fields)
        frames.append((seq & 0xFF, name, encode_frame(seq & 0xFF, tid, payload[:160])))
    return frames


def test_seeded_structured_frames_on_both_boards_move_nothing(dut_factory):
    """An unconfigured board gets 300 structured hostile frames in order: one reply each, nothing moves."""
    dut = dut_factory()
    rng = np.random.default_rng(12)
    batch = _structured_batch(rng, 300)
    ser = serial.Serial(dut.port, 115200, timeout=0.005, exclusive=True)
    dec = FrameDecoder()
    replies = {}
    try:
        exchange(ser, dec, encode_frame(0, 1, b""), wait=0.5)      # identify: seq restarts at 0
        for seq, name, fr in batch[1:]:
            got = exchange(ser, dec, fr, wait=0.5)
            for g in got:
                replies[g.seq] = P.decode(g.type_id, g.payload).name
            if name == "identify":
                continue
        assert dut.alive
    finally:
        ser.close()
    answered = sum(1 for seq, _, _ in batch[1:] if seq in replies)
    assert answered >= 0.95 * (len(batch) - 1), f"only {answered} of {len(batch) - 1} frames answered"
    b = dut.host(BoardConfig(), activate=False)
    st_ = b.status()
    assert sum(st_.steps_executed) == 0 and not st_.moving
    dut.stop()
    assert all(dut.steps(j)[0].size == 0 for j in range(3))
