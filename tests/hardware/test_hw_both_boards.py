"""Board-level behaviour over BOTH boards: the Python emulator and the ATmega2560 firmware in simavr.

The same host code (``Board`` over pyserial on a pty) drives both; the oracle is
what the board did — the emulator's step log, or the STEP/DIR/ENABLE pin edges
of the simulated chip — never what crossed the link.  The firmware runs at
about real time, so the paths are short; the fast 3RUS circle runs once.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import serial

from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.errors import BoardError, BoardFaultError, HardwareError
from hardware.framing import FrameDecoder, encode_frame
from hardware.joint_trajectory import JointTrajectory
from hardware.planner import TimeScaledWarning
from hardware.protocol import ErrorCode, Flag

from boards import wait_board_tick
from hw_helpers import ROBUST, ROBUST_BOARD, circle_trajectory, config_for

ROOT = Path(__file__).resolve().parents[2]
EARLY_S = 25e-6


def steps_of(cfg, q):
    return [math.floor(v + 0.5) for v in cfg.to_steps(q)]


def home_q(robot):
    return inverse_kinematics(robot, np.asarray(robot.home, float)).q


def check_on_pins(job, ticks, dirs, f):
    """The pulses of one job on the board's pins are exactly the host's planned ticks, in the window."""
    pl = job.plan
    for j in range(3):
        t, d = ticks[j], dirs[j]
        a = pl.axes[j]
        assert t.size == a.exec_ticks.size == pl.steps_commanded[j], (j, t.size, pl.steps_commanded[j])
        assert np.array_equal(t, a.exec_ticks + job.t0_tick), f"axis {j + 1}: pulses off the planned ticks"
        ideal = a.ideal_ticks + job.t0_tick
        assert np.all(t <= np.floor(ideal)) and np.all(t >= np.ceil(ideal - EARLY_S * f)), f"axis {j + 1}"
        assert int(d.sum()) == pl.net_steps[j]
        assert np.array_equal(d, a.dirs.astype(np.int64))


def split(dut, jobs):
    """Pulses of each job (by tick range), per axis."""
    logs = [dut.steps(j) for j in range(3)]
    out = []
    for i, job in enumerate(jobs):
        lo = job.t0_tick + job.plan.start_anchor
        hi = jobs[i + 1].t0_tick + jobs[i + 1].plan.start_anchor if i + 1 < len(jobs) else None
        sel = [(t >= lo) & (t < hi if hi is not None else True) for t, _ in logs]
        out.append(([t[s] for (t, _), s in zip(logs, sel)], [d[s] for (_, d), s in zip(logs, sel)]))
    return out


def test_fast_3rus_circle_after_the_approach_move_is_exact_on_the_pins(dut_factory):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    home = steps_of(cfg, home_q(robot))
    dut = dut_factory(positions=home)
    b = dut.host(cfg, robot=robot, **ROBUST_BOARD)
    approach = JointTrajectory.min_jerk(cfg.to_joint(home), circle.q[0], 1.0)
    jobs = [b.stream(approach)]
    jobs[0].wait(10.0)
    # the fast circle peaks at 34.8 kHz per axis: a board whose identity says less (the firmware)
    # gets it slowed down by the host (--time-scale), exactly as far as its limits say
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TimeScaledWarning)
        jobs.append(b.stream(circle, time_scale=True))
    rep = jobs[1].wait(20.0)
    assert rep.steps_executed == rep.steps_commanded and min(rep.steps_commanded) > 20_000
    ident = b.identity
    if ident.max_rate_axis >= 35_000 and ident.max_rate_total >= 105_000:
        assert rep.time_scale == 1.0 and max(rep.peak_step_rate_hz) > 30_000
    else:
        # the fastest pulses the board accepts: one tick under the period of its max rate (PROTOCOL.md 5a)
        fastest = ident.clock_hz / P.min_step_spacing_ticks(ident.clock_hz, ident.max_rate_axis)
        assert rep.time_scale > 1.0 and max(rep.peak_step_rate_hz) <= fastest * 1.001
    st = b.status()
    assert st.positions_steps == tuple(steps_of(cfg, circle.q[-1])) and st.fault == "NONE"
    dut.stop()
    f = dut.clock_hz
    for job, (ticks, dirs) in zip(jobs, split(dut, jobs)):
        check_on_pins(job, ticks, dirs, f)
    for j in range(3):
        en = dut.enable_edges(j)
        if en is not None:
            assert en.shape[0] >= 1 and en[-1, 1] == 1            # energised, never released


def test_corrupted_bytes_one_in_a_thousand_change_nothing_of_the_motion(dut_factory):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    x0 = steps_of(cfg, circle.q[0])
    dut = dut_factory(positions=x0, error_rate=1e-3, seed=7)
    b = dut.host(cfg, robot=robot, **ROBUST_BOARD)
    # a short path: the first 0.4 s of the circle (thousands of steps, tens of frames a second)
    n = 401
    part = JointTrajectory(circle.t[:n], circle.q[:n], circle.dq[:n], circle.ddq[:n])
    with warnings.catch_warnings():                           # slowed where the board's limits say so
        warnings.simplefilter("ignore", TimeScaledWarning)
        job = b.stream(part, time_scale=True)
    rep = job.wait(20.0)
    assert rep.steps_executed == rep.steps_commanded
    dut.stop()
    assert dut.link_faults_injected() >= 1, "no byte was corrupted: the test did not test anything"
    (ticks, dirs), = split(dut, [job])
    check_on_pins(job, ticks, dirs, dut.clock_hz)


HOST_SCRIPT = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
from hardware.board import Board
from hw_helpers import circle_trajectory, config_for
robot, circle = circle_trajectory("3rus")
cfg = config_for("3rus", watchdog_s=0.15)
b = Board(sys.argv[2], cfg, robot=robot, start_delay_s=0.35, horizon_s=0.6, urgent_s=0.45)
b.open(); b.configure(); b.activate()
job = b.stream(circle, time_scale=True)   # slowed where the board's limits say so
now = time.monotonic()
t0_mono = now + (job.t0_tick - b.clock.board_tick(now)) / b.identity.clock_hz
print(json.dumps(dict(t0_tick=job.t0_tick, t0_mono=t0_mono, commanded=job.plan.steps_commanded,
                      time_scale=job.plan.time_scale)), flush=True)
while job.report is None and job.error is None:      # the board's own clock, for the killer
    print(json.dumps(dict(tick=b.status().clock)), flush=True)
    time.sleep(0.02)
"""


def test_host_killed_mid_motion_watchdog_ramp_on_the_pins_and_a_new_host_clears(dut_factory):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", watchdog_s=0.15)
    x0 = steps_of(cfg, circle.q[0])
    dut = dut_factory(positions=x0)
    env = dict(os.environ, PYTHONPATH=f"{ROOT}{os.pathsep}{Path(__file__).parent}")
    p = subprocess.Popen([sys.executable, "-c", HOST_SCRIPT, str(ROOT), dut.port], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=env)
    try:
        info = json.loads(p.stdout.readline())
        f = dut.clock_hz
        # a third into the circle (as slowed), on the board's clock as the host last read it (a
        # simulated board on a loaded machine can lag wall time): that tick is the kill's, within
        # the ~20 ms between the host's status requests
        kill_at = info["t0_tick"] + int(0.3 * info["time_scale"] * f)
        kill_tick, end = 0, time.monotonic() + 10.0
        while kill_tick < kill_at and time.monotonic() < end:
            kill_tick = json.loads(p.stdout.readline())["tick"]
        p.send_signal(signal.SIGKILL)
        p.wait(5)
    finally:
        if p.poll() is None:
            p.kill()
    time.sleep(0.6)                                             # watchdog (150 ms) + the ramp
    new = dut.host(cfg, robot=robot, activate=False)
    st = new.status()
    assert st.fault == "WATCHDOG" and not st.moving and all(st.enabled)
    with pytest.raises(BoardFaultError):
        new.stream(circle)                                      # latched until cleared
    pos = st.positions_steps
    cleared = new.clear_fault()
    assert cleared.fault == "NONE" and cleared.positions_steps == pos
    dut.stop()
    a = cfg.axes[0].max_accel_steps_s2
    v_peak = 35_000.0                                           # the circle's peak step rate
    rates, logs = [], []
    for j in range(3):
        t, d = dut.steps(j)
        assert x0[j] + int(d.sum()) == pos[j], "the new host reads the position the pins went to"
        assert t.size < info["commanded"][j]                    # stopped before the end of the circle
        assert t[-1] > kill_tick - f // 100                      # it was moving when the host died
        # the watchdog fires 150 ms after the last frame the board received (the host's last bytes
        # may still be crossing the wire at the kill: <= 8 frames of 166 bytes, 0.12 s), then the
        # stop ramp at max_accel ends within v/a
        assert (t[-1] - kill_tick) / f <= 0.15 + 0.12 + v_peak / a + 0.01 + 0.03, (t[-1] - kill_tick) / f
        # the speed when the ramp began: the fastest pulses of the last 0.1 s (the ramp lasts at most
        # v/a < 0.06 s; the watchdog fires 150 ms after the last frame, which may precede the kill
        # by up to a heartbeat when the host was waiting for queue room)
        near = t[t > t[-1] - f // 10]
        rates.append(f / np.min(np.diff(near)) if near.size > 2 else 0.0)
        logs.append(t)
    # the fastest axis when the ramp began has a long ramp (v²/2a > 100 steps): a ramp at constant
    # deceleration a that ends at rest puts its last m steps within about sqrt(2 m / a)
    j = int(np.argmax(rates))
    t = logs[j]
    assert rates[j] ** 2 / (2 * a) > 100, rates
    assert np.all(np.diff(np.diff(t[-41:])) >= -2), "the stop is not a deceleration"
    for m in (10, 40):
        # ramp of n = floor(v²/2a) steps: the residual speed at its end is below sqrt(2a), so the
        # last m steps take between (sqrt(2(m+1)) - sqrt(2))/sqrt(a) and sqrt(2m/a)
        lo, hi = (math.sqrt(2 * (m + 1)) - math.sqrt(2)) / math.sqrt(a), math.sqrt(2 * m / a)
        assert 0.9 * lo <= (t[-1] - t[-1 - m]) / f <= 1.1 * hi, (j, m, (t[-1] - t[-1 - m]) / f, lo, hi)
    for j in range(3):
        en = dut.enable_edges(j)
        if en is not None:
            assert en[-1, 1] == 1                                # ENABLE held through the stop


@pytest.mark.parametrize("how", ["message", "pin"])
def test_estop_stops_pulsing_at_once_and_latches(dut_factory, how):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    x0 = steps_of(cfg, circle.q[0])
    dut = dut_factory(positions=x0)
    b = dut.host(cfg, robot=robot, **ROBUST_BOARD)
    with warnings.catch_warnings():                           # slowed where the board's limits say so
        warnings.simplefilter("ignore", TimeScaledWarning)
        job = b.stream(circle, time_scale=True)
    wait_board_tick(b, job.t0_tick + int(0.25 * dut.clock_hz))
    end = time.monotonic() + 5.0                              # and the board is stepping on every axis
    while min(b.status().steps_executed) < 100 and time.monotonic() < end:
        time.sleep(0.01)
    f = dut.clock_hz
    if how == "message":
        b.estop()
        stop_tick = b._ack["tick"]                               # the board's clock in its reply
    else:
        before = b.clock.board_tick(time.monotonic())
        dut.set_estop_input(True)
    with pytest.raises(HardwareError):
        job.wait(5.0)
    time.sleep(0.1)
    st = b.status()
    assert st.fault == "ESTOP" and not st.moving and all(st.enabled)
    if how == "pin":
        assert st.flags & Flag.ESTOP_INPUT
        with pytest.raises(BoardError) as e:
            b.clear_fault()                                      # the pin is still asserted
        assert e.value.code == ErrorCode.FAULT_LATCHED
        dut.set_estop_input(False)
        time.sleep(0.05)
    assert b.clear_fault().fault == "NONE"
    pos = b.status().positions_steps
    dut.stop()
    if how == "pin":
        x = dut.estop_edges()
        if x is not None:                                        # firmware: the pin's own edge
            asserted = x[x[:, 1] == 0]
            stop_tick = int(asserted[0, 0]) + dut.clock_start
        else:
            stop_tick = None
    for j in range(3):
        t, d = dut.steps(j)
        assert x0[j] + int(d.sum()) == pos[j]
        if stop_tick is not None:
            assert t[-1] <= stop_tick + int(20e-6 * f), f"axis {j + 1}: pulses after the estop"
            assert t[-1] >= stop_tick - f // 50                  # it was pulsing until then
        else:                                                    # emulator pin: host's estimate only
            assert t[-1] <= before + f // 5


def _drain(ser, stop, count):
    dec = FrameDecoder()
    while not stop.is_set():
        try:
            data = ser.read(ser.in_waiting or 1)
        except (serial.SerialException, OSError):
            return
        n = len(dec.feed(data))
        if n:
            count[0] += n
            count[1] = time.monotonic()


def test_garbage_and_10000_random_frames_move_nothing(dut_factory):
    dut = dut_factory()
    rng = np.random.default_rng(20261217)
    garbage = rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes()
    frames = []
    for _ in range(10_000):                                      # well-formed (good CRC), random content
        n = int(rng.integers(0, 9))                              # < 9 bytes: configure_axis cannot decode
        frames.append(encode_frame(int(rng.integers(0, 256)), int(rng.integers(0, 256)),
                                   rng.integers(0, 256, n, dtype=np.uint8).tobytes()))
    # a board that stops reading must fail the test, not hang it: bounded writes
    ser = serial.Serial(dut.port, 115200, timeout=0.01, write_timeout=10.0, exclusive=True)
    stop, got = threading.Event(), [0, time.monotonic()]
    reader = threading.Thread(target=_drain, args=(ser, stop, got), daemon=True)
    reader.start()
    t0 = time.monotonic()
    try:
        data = garbage + b"".join(frames)
        for k in range(0, len(data), 4096):
            ser.write(data[k:k + 4096])
        ser.flush()
        wire_s = len(data) * 10 / 115200                         # the bytes cross at the baud rate
        while (time.monotonic() - t0 < wire_s or time.monotonic() - got[1] < 1.0) and time.monotonic() - t0 < 60:
            time.sleep(0.1)                                      # until the board has answered it all
    finally:
        stop.set()
        reader.join(2.0)
        ser.close()
    assert time.monotonic() - t0 < 60, "the board took unbounded time over it"
    assert dut.alive and got[0] > 1000, "the board stopped answering"
    b = dut.host(BoardConfig(), activate=False)
    st = b.status()
    assert sum(st.steps_executed) == 0 and not st.moving and not st.flags & Flag.CONFIGURED
    assert st.board_rx_rejected_bytes >= 15_000
    dut.stop()
    for j in range(3):
        assert dut.steps(j)[0].size == 0
        en = dut.enable_edges(j)
        assert en is None or not np.any(en[:, 1] == 1)           # never energised


def test_queue_overflow_and_position_limits_are_refused(dut_factory):
    robot = load_robot("3rus")
    cfg = config_for("3rus", **ROBUST)
    home = steps_of(cfg, home_q(robot))
    dut = dut_factory(positions=home)
    b = dut.host(cfg, robot=robot, **ROBUST_BOARD)
    f, cap = b.identity.clock_hz, b.identity.queue_capacity
    slow = (P.head(0, False, False), 1, (f // 2) << P.FRAC_BITS, 0)      # one step every 0.5 s
    start = b.clock.board_tick(time.monotonic()) + f
    b.link.request("move_start", clock=start % P.CLOCK_MOD)
    sent = 0
    with pytest.raises(BoardError) as e:
        while sent <= cap + 1:
            b.link.request("queue_steps", items=[slow] * 8)
            sent += 8
    assert e.value.code == ErrorCode.QUEUE_FULL and e.value.axis == 0
    assert cap - 8 < sent <= cap + 1                              # refused as a whole frame, at the capacity
    b.stop()
    st = b.status()
    assert sum(st.steps_executed) == 0 and st.queue_depth == (0, 0, 0) and st.fault == "NONE"
    # position limit: a segment past max_steps faults before any of it runs
    top = cfg.axes[1].max_steps
    b.home(steps=(home[0], top - 3, home[2]))
    start = b.clock.board_tick(time.monotonic()) + f // 2
    b.link.request("move_start", clock=start % P.CLOCK_MOD)
    b.link.request("queue_steps", items=[(P.head(1, False, True), 10, 400 << P.FRAC_BITS, 0)])
    time.sleep(0.7)
    st = b.status()
    assert st.fault == "POSITION_LIMIT" and st.fault_axis == 1 and sum(st.steps_executed) == 0
    assert b.clear_fault().fault == "NONE"
    dut.stop()
    assert all(dut.steps(j)[0].size == 0 for j in range(3))


def test_a_move_across_the_32_bit_clock_wrap(dut_factory):
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    x0 = steps_of(cfg, circle.q[0])
    dut = dut_factory(positions=x0, clock_before_wrap_s=4.0)
    b = dut.host(cfg, robot=robot, **ROBUST_BOARD)
    traj = JointTrajectory.min_jerk(circle.q[0], circle.q[0] + np.array([0.1, -0.08, 0.06]), 2.5)
    b.plan(traj, start_positions=x0)                            # warm the planner
    # stream() starts 0.35 s + its planning time (0.1-1 s on a busy machine) later: t0 lands
    # 0.3-1.5 s before the wrap, and the 2.5 s move steps through it on every axis
    wait_board_tick(b, P.CLOCK_MOD - int(1.8 * dut.clock_hz))
    job = b.stream(traj)
    rep = job.wait(10.0)
    assert rep.steps_executed == rep.steps_commanded
    assert b.clock.wraps_seen >= 1
    st = b.status()
    assert st.positions_steps == job.plan.end_positions
    dut.stop()
    (ticks, dirs), = split(dut, [job])
    assert all(t[0] < P.CLOCK_MOD < t[-1] for t in ticks)      # every axis steps through the wrap
    check_on_pins(job, ticks, dirs, dut.clock_hz)
