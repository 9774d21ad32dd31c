"""A Main-board emulator on a real pseudo-terminal (os.openpty), own clock.

The host talks to it with pyserial exactly as to the board: the emulator
owns the pty master, the host opens the slave path (``Emulator.port``).

* Clock: ``clock_hz`` ticks from wall time (monotonic), optionally off by
  ``clock_ppm``; segments execute on it.  Steps are executed in bulk each
  loop turn (~0.5 ms) but at their exact scheduled ticks, which are logged:
  the step log is the test oracle (it never crosses the link).
* Link: bytes cross at the modelled baud rate (10 bits a byte) both ways,
  with optional corruption (one random bit flipped), drops, extra reply
  latency and a timed disconnect (both directions silent).
* Board (``BoardCore``): queues, pulse-limit/limit/late/underrun checks,
  the watchdog, stop (decelerate at the axis limit, drivers stay energised),
  emergency stop (pulses stop at once), latched faults cleared only after
  the host read the position back.
* Motor: the pulse count is what the board knows; ``motor_positions()`` is
  where the motors really are when told to drop steps on an axis whose
  demanded torque exceeds its budget (``robot=``, ``drop_steps_over_torque``)
  or on a stalled axis.  The board cannot see the difference (open loop).
"""
from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from . import protocol as P
from .errors import ConfigError, ProtocolError
from .framing import FrameDecoder, encode_frame
from .protocol import ErrorCode, Fault, Flag

FIRMWARE = "delta-hw-emulator 2"


# ------------------------------------------------------------------ board logic

@dataclass
class _Segment:
    ticks: np.ndarray       # absolute step ticks
    direction: int          # +1 / -1
    final: bool
    received: int           # tick at which the board had it


@dataclass
class _Axis:
    configured: bool = False
    kind: int = P.KIND_ROTARY
    steps_per_rev: int = 5000
    transmission_micro: int = 10_000_000
    dir_sign: int = 1
    min_steps: int = -P.POS_MAX
    max_steps: int = P.POS_MAX
    max_rate_hz: int = 200_000
    max_accel: int = 20_000_000
    min_spacing: int = 1
    enabled: bool = False
    position: int = 0
    planned: int = 0
    executed: int = 0
    done: int = 0
    queue: deque = field(default_factory=deque)
    cur: _Segment | None = None
    cur_idx: int = 0
    last_tick: int = 0          # tick of the last step, or the armed anchor
    tail_tick: int = 0          # last tick of everything queued (next segment's anchor)
    tail_is_step: bool = False
    armed: bool = False
    stopping: bool = False
    log_ticks: list = field(default_factory=list)
    log_dirs: list = field(default_factory=list)

    @property
    def steps_per_unit(self) -> float:
        t = self.transmission_micro / 1e6
        return self.steps_per_rev * t / (2 * math.pi) if self.kind == P.KIND_ROTARY else self.steps_per_rev / t

    @property
    def active(self) -> bool:
        return self.cur is not None or bool(self.queue)


class BoardCore:
    """The Main board's logic, driven by explicit ticks (no I/O, no wall time).

    Ticks inside are unwrapped (64-bit); every ``clock`` on the wire is the
    tick mod 2^32 and ``move_start``'s clock is unwrapped to the tick nearest
    to now (protocol v2).
    """

    def __init__(self, clock_hz: int = 10_000_000, queue_capacity: int = 128,
                 initial_positions=(0, 0, 0), *, max_rate_axis: int = 500_000,
                 max_rate_total: int = 1_500_000, window: int = 8):
        self.clock_hz = int(clock_hz)
        self.capacity = int(queue_capacity)
        self.max_rate_axis = int(max_rate_axis)
        self.max_rate_total = int(max_rate_total)
        self.window = int(window)
        self.estop_input = False
        self.axes = [_Axis() for _ in range(P.N_AXES)]
        for a, p in zip(self.axes, initial_positions):
            a.position = a.planned = int(p)
        self.fault = Fault.NONE
        self.fault_axis = -1
        self.fault_tick = None
        self.position_read = False
        self.watchdog_ticks = int(0.15 * clock_hz)
        self.start_margin_ticks = math.ceil(P.START_MARGIN_S * clock_hz)
        self.last_rx = 0
        self.fault_log = []             # (tick, fault name, axis, tick of the last frame)
        self.on_fault = None

    # ------------------------------------------------------------ views
    @property
    def moving(self) -> bool:
        return any(a.active for a in self.axes)

    def flags(self) -> int:
        f = 0
        if self.moving:
            f |= Flag.MOVING
        if any(a.armed for a in self.axes):
            f |= Flag.ARMED
        if any(a.stopping and a.active for a in self.axes):
            f |= Flag.STOPPING
        if self.position_read:
            f |= Flag.POSITION_READ
        if all(a.configured for a in self.axes):
            f |= Flag.CONFIGURED
        if self.estop_input:
            f |= Flag.ESTOP_INPUT
        return f

    def set_estop_input(self, asserted: bool, now: int) -> None:
        """The emergency-stop input pin: asserting it stops pulsing at once and latches ESTOP."""
        self.estop_input = bool(asserted)
        if asserted:
            self.raise_fault(Fault.ESTOP, -1, now)

    def ack(self, now: int) -> tuple:
        return ("ack", dict(next=0, clock=now % P.CLOCK_MOD, fault=int(self.fault), flags=self.flags(),
                            done1=self.axes[0].done, done2=self.axes[1].done, done3=self.axes[2].done))

    # ------------------------------------------------------------ faults and stopping
    def raise_fault(self, code: Fault, axis: int, now: int) -> None:
        if self.fault == Fault.NONE:
            self.fault, self.fault_axis, self.fault_tick = Fault(code), axis, now
            self.fault_log.append((now, Fault(code).name, axis, self.last_rx))
            if self.on_fault is not None:
                self.on_fault(now, Fault(code), axis)
        self.position_read = False
        if code == Fault.ESTOP:
            for a in self.axes:
                a.cur, a.queue, a.armed = None, deque(), False
                a.planned = a.position
        else:
            self.decelerate(now)

    def decelerate(self, now: int) -> None:
        """Ramp every moving axis down at its acceleration limit; queues are dropped."""
        f = self.clock_hz
        for a in self.axes:
            a.queue.clear()
            a.armed = False
            if a.cur is None:
                a.planned = a.position
                continue
            seg, i = a.cur, a.cur_idx
            prev = seg.ticks[i - 1] if i > 0 else a.last_tick
            spacing = max(int(seg.ticks[i]) - int(prev), 1) if i < seg.ticks.size else 10 ** 12
            v = min(f / spacing, float(a.max_rate_hz))
            acc = float(a.max_accel)
            n = int(math.floor(v * v / (2 * acc))) if v > 0 else 0
            lim = a.max_steps - a.position if seg.direction > 0 else a.position - a.min_steps
            n = max(0, min(n, lim))
            if n == 0:
                a.cur = None
                a.planned = a.position
                continue
            j = np.arange(1, n + 1, dtype=float)
            ticks = now + np.ceil(f * (v - np.sqrt(np.maximum(v * v - 2 * acc * j, 0.0))) / acc).astype(np.int64)
            ticks = np.maximum(ticks, now + np.arange(1, n + 1) * a.min_spacing)
            a.cur = _Segment(ticks, seg.direction, True, now)
            a.cur_idx = 0
            a.stopping = True
            a.planned = a.position + seg.direction * n

    # ------------------------------------------------------------ time
    def advance(self, now: int) -> None:
        """Execute every step due by ``now``; detect underruns; run the watchdog."""
        if self.moving and not any(a.stopping for a in self.axes) and now - self.last_rx > self.watchdog_ticks:
            self.raise_fault(Fault.WATCHDOG, -1, self.last_rx + self.watchdog_ticks)
        for k, a in enumerate(self.axes):
            while a.cur is not None:
                seg = a.cur
                j = int(np.searchsorted(seg.ticks, now, side="right"))
                if j > a.cur_idx:
                    done = seg.ticks[a.cur_idx:j]
                    a.log_ticks.append(done)
                    a.log_dirs.append(np.full(done.size, seg.direction, np.int8))
                    a.position += seg.direction * done.size
                    a.executed += done.size
                    a.last_tick = int(done[-1])
                    a.cur_idx = j
                if j < seg.ticks.size:
                    break
                a.cur = None
                if not a.stopping:
                    a.done += 1
                if seg.final:               # the axis comes to rest (a stop ramp is final too)
                    a.armed = False
                    a.stopping = False
                    break
                nxt = a.queue.popleft() if a.queue else None
                if nxt is None or nxt.received > a.last_tick:
                    if nxt is not None:
                        a.queue.appendleft(nxt)
                    self.raise_fault(Fault.UNDERRUN, k, a.last_tick)
                    break
                a.cur, a.cur_idx = nxt, 0

    # ------------------------------------------------------------ commands
    def handle(self, msg: P.Message, now: int) -> tuple:
        """(reply name, fields) for one host message."""
        fn = getattr(self, "_cmd_" + msg.name, None)
        if fn is None or not P.BY_NAME[msg.name].from_host:
            return _error(ErrorCode.UNKNOWN_MESSAGE, -1, 0)
        return fn(msg, now)

    def _cmd_identify(self, msg, now):
        caps = P.Capability.STEP_LOG | P.Capability.FAULT_INJECTION
        return ("identity", dict(version=P.PROTOCOL_VERSION, axes=P.N_AXES, capabilities=int(caps),
                                 clock_hz=self.clock_hz, queue_capacity=self.capacity,
                                 frac_bits=P.FRAC_BITS, max_rate_axis=self.max_rate_axis,
                                 max_rate_total=self.max_rate_total, window=self.window,
                                 firmware=FIRMWARE))

    def _cmd_heartbeat(self, msg, now):
        return self.ack(now)

    def _cmd_configure_axis(self, msg, now):
        f = msg.fields
        bad = P.configure_axis_refusal(f, self.max_rate_axis)
        if bad is not None:
            return _error(ErrorCode.BAD_ARGUMENT, *bad)
        k = f["axis"]
        if self.moving:
            return _error(ErrorCode.BUSY, k, 0)
        a = self.axes[k]
        a.kind, a.steps_per_rev, a.transmission_micro = f["kind"], f["steps_per_rev"], f["transmission_micro"]
        a.dir_sign, a.min_steps, a.max_steps = f["dir"], f["min_steps"], f["max_steps"]
        a.max_rate_hz, a.max_accel = f["max_rate_hz"], f["max_accel"]
        a.min_spacing = P.min_step_spacing_ticks(self.clock_hz, a.max_rate_hz)
        a.configured = True
        return self.ack(now)

    def _cmd_configure_board(self, msg, now):
        ms = msg.fields["watchdog_ms"]
        if not P.WATCHDOG_MS[0] <= ms <= P.WATCHDOG_MS[1]:
            return _error(ErrorCode.BAD_ARGUMENT, -1, 0)
        self.watchdog_ticks = ms * self.clock_hz // 1000
        return self.ack(now)

    def _mask(self, mask):
        return [k for k in range(P.N_AXES) if mask >> k & 1]

    def _cmd_enable(self, msg, now):
        if msg.fields["axes"] >> P.N_AXES:
            return _error(ErrorCode.BAD_ARGUMENT, -1, 0)
        ks = self._mask(msg.fields["axes"])
        for k in ks:
            if not self.axes[k].configured:
                return _error(ErrorCode.NOT_CONFIGURED, k, 0)
        for k in ks:
            self.axes[k].enabled = True
        return self.ack(now)

    def _cmd_disable(self, msg, now):
        if msg.fields["axes"] >> P.N_AXES:
            return _error(ErrorCode.BAD_ARGUMENT, -1, 0)
        if self.moving:
            return _error(ErrorCode.BUSY, -1, 0)
        for k in self._mask(msg.fields["axes"]):
            self.axes[k].enabled = False
        return self.ack(now)

    def _cmd_set_position(self, msg, now):
        k, pos = msg.fields["axis"], msg.fields["position"]
        if k >= P.N_AXES:
            return _error(ErrorCode.BAD_ARGUMENT, -1, 0)
        a = self.axes[k]
        if not -P.POS_MAX <= pos <= P.POS_MAX or (a.configured and not a.min_steps <= pos <= a.max_steps):
            return _error(ErrorCode.BAD_ARGUMENT, k, 1)
        if self.moving:
            return _error(ErrorCode.BUSY, k, 0)
        a.position = a.planned = pos
        return self.ack(now)

    def _cmd_move_start(self, msg, now):
        if msg.fields["clock"] >= P.CLOCK_MOD:
            return _error(ErrorCode.BAD_ARGUMENT, -1, 0)
        if self.fault != Fault.NONE:
            return _error(ErrorCode.FAULT_LATCHED, self.fault_axis, int(self.fault))
        if self.moving:
            return _error(ErrorCode.BUSY, -1, 0)
        for k, a in enumerate(self.axes):
            if not a.configured:
                return _error(ErrorCode.NOT_CONFIGURED, k, 0)
            if not a.enabled:
                return _error(ErrorCode.NOT_ENABLED, k, 0)
        anchor = P.unwrap_clock(msg.fields["clock"], now)
        for a in self.axes:
            a.armed, a.last_tick, a.tail_tick, a.tail_is_step = True, anchor, anchor, False
            a.stopping = False
        self.position_read = False
        return self.ack(now)

    def _cmd_queue_steps(self, msg, now):
        if self.fault != Fault.NONE:
            return _error(ErrorCode.FAULT_LATCHED, self.fault_axis, int(self.fault))
        per_axis = [0] * P.N_AXES
        ended = [False] * P.N_AXES
        for i, it in enumerate(msg.items):
            k, _, final = P.split_head(it[0])
            if k >= P.N_AXES or it[0] >> 4:
                return _error(ErrorCode.BAD_ARGUMENT, -1, i)
            if ended[k]:                    # a segment after the axis's final one: refuse the whole frame
                return _error(ErrorCode.NOT_ARMED, k, i)
            ended[k] = final
            per_axis[k] += 1
        for k, n in enumerate(per_axis):
            a = self.axes[k]
            if n and not a.enabled:
                return _error(ErrorCode.NOT_ENABLED, k, 0)
            if n and not a.armed:
                return _error(ErrorCode.NOT_ARMED, k, 0)
            if len(a.queue) + n > self.capacity:
                return _error(ErrorCode.QUEUE_FULL, k, len(a.queue))
        for h, count, interval, add in msg.items:
            k, neg, final = P.split_head(h)
            a = self.axes[k]
            if not a.armed:                 # a final segment arrived earlier in this frame
                return _error(ErrorCode.NOT_ARMED, k, 0)
            if not P.segment_valid(count, interval, add):
                self.raise_fault(Fault.BAD_SEGMENT, k, now)
                return self.ack(now)
            ticks = P.segment_ticks(a.tail_tick, count, interval, add, P.FRAC_BITS)
            gaps = np.diff(ticks)
            first_gap = ticks[0] - a.tail_tick
            if (gaps.size and gaps.min() < a.min_spacing) or (a.tail_is_step and first_gap < a.min_spacing):
                self.raise_fault(Fault.STEP_RATE, k, now)
                return self.ack(now)
            d = -1 if neg else 1
            end = a.planned + d * count
            if not a.min_steps <= end <= a.max_steps:
                self.raise_fault(Fault.POSITION_LIMIT, k, now)
                return self.ack(now)
            seg = _Segment(ticks, d, final, now)
            if not a.active:
                if int(ticks[0]) < now + self.start_margin_ticks:
                    self.raise_fault(Fault.LATE_SEGMENT, k, now)
                    return self.ack(now)
                a.cur, a.cur_idx = seg, 0
            else:
                a.queue.append(seg)
            a.planned, a.tail_tick, a.tail_is_step = end, int(ticks[-1]), True
            if final:
                a.armed = False
        return self.ack(now)

    def _cmd_get_status(self, msg, now):
        if not self.moving:
            self.position_read = True
        a = self.axes
        return ("status", dict(
            clock=now % P.CLOCK_MOD, flags=self.flags(), fault=int(self.fault), fault_axis=self.fault_axis,
            enabled=sum(1 << k for k in range(P.N_AXES) if a[k].enabled),
            pos1=a[0].position, pos2=a[1].position, pos3=a[2].position,
            depth1=len(a[0].queue) + (a[0].cur is not None), depth2=len(a[1].queue) + (a[1].cur is not None),
            depth3=len(a[2].queue) + (a[2].cur is not None),
            exec1=a[0].executed, exec2=a[1].executed, exec3=a[2].executed,
            done1=a[0].done, done2=a[1].done, done3=a[2].done,
            rx_rejected=0, rx_duplicates=0, tx_resent=0,
            watchdog_ms=self.watchdog_ticks * 1000 // self.clock_hz))

    def _cmd_stop(self, msg, now):
        self.decelerate(now)
        self.position_read = False
        return self.ack(now)

    def _cmd_estop(self, msg, now):
        self.raise_fault(Fault.ESTOP, -1, now)
        return self.ack(now)

    def _cmd_clear_fault(self, msg, now):
        if self.moving:
            return _error(ErrorCode.BUSY, -1, 0)
        if self.estop_input:                # the pin still asserted: the stop cannot be cleared
            return _error(ErrorCode.FAULT_LATCHED, -1, int(Fault.ESTOP))
        if self.fault != Fault.NONE and not self.position_read:
            return _error(ErrorCode.POSITION_NOT_READ, self.fault_axis, int(self.fault))
        self.fault, self.fault_axis, self.fault_tick = Fault.NONE, -1, None
        return self.ack(now)


def _error(code, axis, detail):
    return ("error", dict(code=int(code), axis=int(axis), detail=int(detail)))


# ------------------------------------------------------------------ the wire

class _Wire:
    """One direction of the UART: bytes arrive 10/baud s apart; faults injected on entry.

    Faults fall on byte *indices* drawn once from the seed (geometric gaps), so a
    run with the same seed corrupts the same bytes of the stream however the
    writes happen to be chunked.
    """

    def __init__(self, baud: float, seed: int):
        self.byte_time = 10.0 / baud
        self.rng_err = np.random.default_rng([seed, 1])
        self.rng_drop = np.random.default_rng([seed, 2])
        self.error_rate = 0.0
        self.drop_rate = 0.0
        self.latency = 0.0
        self.free_at = 0.0
        self.chunks = deque()       # [first byte arrival time, bytearray]
        self.last_arrival = 0.0
        self.corrupted = 0
        self.dropped = 0
        self.seen = 0               # bytes entered so far
        self._next_err = None
        self._next_drop = None

    def _next(self, rng, p):
        return self.seen + int(rng.geometric(p)) - 1 if p > 0 else None

    def push(self, data: bytes, now: float, earliest: float | None = None) -> None:
        """Queue bytes written at some time in [earliest, now] (the read found them at ``now``)."""
        b = bytearray(data)
        n = len(b)
        if self.error_rate > 0:
            if self._next_err is None:
                self._next_err = self._next(self.rng_err, self.error_rate)
            while self._next_err < self.seen + n:
                b[self._next_err - self.seen] ^= 1 << int(self.rng_err.integers(0, 8))
                self.corrupted += 1
                self._next_err += int(self.rng_err.geometric(self.error_rate))
        keep = None
        if self.drop_rate > 0:
            if self._next_drop is None:
                self._next_drop = self._next(self.rng_drop, self.drop_rate)
            drop = []
            while self._next_drop < self.seen + n:
                drop.append(self._next_drop - self.seen)
                self._next_drop += int(self.rng_drop.geometric(self.drop_rate))
            if drop:
                self.dropped += len(drop)
                keep = bytearray(v for i, v in enumerate(b) if i not in set(drop))
        self.seen += n
        if keep is not None:
            b = keep
        if not b:
            return
        start = max(self.free_at, (now if earliest is None else earliest) + self.latency)
        self.free_at = start + len(b) * self.byte_time
        self.chunks.append([start, b])

    def pop_due(self, now: float) -> bytes:
        """Bytes arrived by ``now``; ``last_arrival`` is when the last of them arrived."""
        out = bytearray()
        while self.chunks:
            start, data = self.chunks[0]
            n = min(len(data), int((now - start) / self.byte_time) + 1) if now >= start else 0
            if n <= 0:
                break
            out += data[:n]
            self.last_arrival = start + (n - 1) * self.byte_time
            if n == len(data):
                self.chunks.popleft()
            else:
                del data[:n]
                self.chunks[0][0] = start + n * self.byte_time
                break
        return bytes(out)

    def next_due(self):
        return self.chunks[0][0] if self.chunks else None


# ------------------------------------------------------------------ the emulator

class Emulator:
    """The board on a pseudo-terminal, run in a thread (``start``/``stop`` or ``with``)."""

    def __init__(self, *, clock_hz: int = 10_000_000, queue_capacity: int = 128, baud: float = 115200,
                 byte_error_rate: float = 0.0, drop_rate: float = 0.0, reply_latency_s: float = 0.0,
                 clock_ppm: float = 0.0, seed: int = 0, initial_positions=(0, 0, 0), robot=None,
                 drop_steps_over_torque: bool = False, loop_period_s: float = 0.002, verbose: bool = False,
                 initial_clock: int = 0, max_rate_axis: int = 500_000, max_rate_total: int = 1_500_000,
                 window: int = 8):
        for name, v in (("byte_error_rate", byte_error_rate), ("drop_rate", drop_rate)):
            if not (isinstance(v, (int, float)) and 0.0 <= v < 1.0):
                raise ConfigError(name, f"must be a probability in [0, 1), got {v!r}")
        if not (isinstance(clock_hz, int) and clock_hz >= 1_000_000):
            raise ConfigError("clock_hz", f"must be an integer >= 1 MHz, got {clock_hz!r}")
        if drop_steps_over_torque and robot is None:
            raise ConfigError("drop_steps_over_torque", "needs robot= (a robot description) for the torques")
        if not (isinstance(initial_clock, int) and initial_clock >= 0):
            raise ConfigError("initial_clock", f"must be a tick count >= 0, got {initial_clock!r}")
        if not (isinstance(window, int) and 2 <= window <= 64):
            raise ConfigError("window", f"must be an integer in [2, 64], got {window!r}")
        self.clock_hz = clock_hz
        self.baud = float(baud)
        #: ticks at start (e.g. 2**32 - 2 * clock_hz to cross the 32-bit wrap 2 s in)
        self.initial_clock = initial_clock
        self.core = BoardCore(clock_hz, queue_capacity, initial_positions, max_rate_axis=max_rate_axis,
                              max_rate_total=max_rate_total, window=window)
        if verbose:
            self.core.on_fault = self._print_fault
        self.rx = _Wire(baud, 2 * seed)          # host -> board
        self.tx = _Wire(baud, 2 * seed + 1)      # board -> host
        self.rx.error_rate = self.tx.error_rate = float(byte_error_rate)
        self.rx.drop_rate = self.tx.drop_rate = float(drop_rate)
        self.tx.latency = float(reply_latency_s)
        self.clock_scale = 1.0 + clock_ppm * 1e-6
        self.robot = robot
        self.drop_steps_over_torque = drop_steps_over_torque
        self.loop_period = loop_period_s
        self.decoder = FrameDecoder()
        self.expected_seq = 0
        self.replies = {}                   # seq -> reply frame (duplicate suppression)
        self.held = {}                      # seq -> frame received ahead of a gap
        self.rx_duplicates = 0
        self.tx_resent = 0
        self.rx_frames = 0
        self.silent_until = 0.0
        self.stalled = {}                   # axis -> tick from which its motor stalls
        self.lock = threading.RLock()
        self._t0 = None
        self._thread = None
        self._stop = threading.Event()
        self.master = self.slave = None
        self.port = None
        self._last_rx_time = 0.0
        self._prev_turn = 0.0

    # ------------------------------------------------------------ lifecycle
    def open(self) -> str:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)          # no echo/translation even before the host opens it
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self.slave)
        self._t0 = time.monotonic()
        return self.port

    def start(self) -> "Emulator":
        if self.port is None:
            self.open()
        self._thread = threading.Thread(target=self.run, name="board-emulator", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _print_fault(self, tick, code, axis):
        import sys
        f = self.clock_hz
        ax = f" axis {axis + 1}" if axis >= 0 else ""
        sys.stderr.write(f"emulator: fault {code.name}{ax} at t={tick / f:.4f} s, last frame "
                         f"{(tick - self.core.last_rx) / f * 1e3:.1f} ms earlier\n")
        sys.stderr.flush()

    # ------------------------------------------------------------ fault injection
    def disconnect(self, duration_s: float) -> None:
        """The cable is out for ``duration_s``: nothing crosses either way."""
        with self.lock:
            self.silent_until = time.monotonic() + duration_s

    def set_link_faults(self, byte_error_rate=None, drop_rate=None, reply_latency_s=None) -> None:
        with self.lock:
            for w in (self.rx, self.tx):
                if byte_error_rate is not None:
                    w.error_rate = float(byte_error_rate)
                if drop_rate is not None:
                    w.drop_rate = float(drop_rate)
            if reply_latency_s is not None:
                self.tx.latency = float(reply_latency_s)

    def set_estop_input(self, asserted: bool = True) -> None:
        """Assert (or release) the emergency-stop input pin."""
        with self.lock:
            self.core.set_estop_input(asserted, self.now_tick())

    def stall_axis(self, axis: int, stalled: bool = True) -> None:
        """From now on the motor of ``axis`` does not follow its pulses (or follows again)."""
        with self.lock:
            if stalled:
                self.stalled[axis] = self.now_tick()
            else:
                self.stalled.pop(axis, None)

    # ------------------------------------------------------------ introspection (test oracle)
    def now_tick(self) -> int:
        return self._tick_at(time.monotonic())

    def step_log(self, axis: int) -> tuple:
        """(ticks, directions) of every pulse the board issued on ``axis``."""
        with self.lock:
            a = self.core.axes[axis]
            if not a.log_ticks:
                return np.zeros(0, np.int64), np.zeros(0, np.int8)
            return np.concatenate(a.log_ticks), np.concatenate(a.log_dirs)

    def clear_step_log(self) -> None:
        with self.lock:
            for a in self.core.axes:
                a.log_ticks, a.log_dirs = [], []

    @property
    def positions_steps(self) -> tuple:
        with self.lock:
            return tuple(a.position for a in self.core.axes)

    def lost_steps(self, window_s: float = 0.005) -> tuple:
        """Pulses on each axis that the motor did not follow (signed, pulse direction)."""
        out = []
        lost_masks = self._lost_masks(window_s)
        for k in range(P.N_AXES):
            _, d = self.step_log(k)
            out.append(int(d[lost_masks[k]].sum()) if d.size else 0)
        return tuple(out)

    def motor_positions(self, window_s: float = 0.005) -> tuple:
        """Where the motors are: pulse positions minus the pulses they did not follow."""
        lost = self.lost_steps(window_s)
        return tuple(p - l for p, l in zip(self.positions_steps, lost))

    def _lost_masks(self, window_s):
        logs = [self.step_log(k) for k in range(P.N_AXES)]
        masks = [np.zeros(t.size, bool) for t, _ in logs]
        for k, t0 in self.stalled.items():
            masks[k] |= logs[k][0] >= t0
        if self.drop_steps_over_torque and any(t.size for t, _ in logs):
            masks = self._torque_masks(logs, masks, window_s)
        return masks

    def _torque_masks(self, logs, masks, window_s):
        """Steps in windows where |τ| (inverse dynamics of the pulse motion) exceeds the budget."""
        from .feasibility import joint_torques
        f = self.clock_hz
        W = max(1, int(window_s * f))
        t_lo = min(int(t[0]) for t, _ in logs if t.size) - 2 * W
        t_hi = max(int(t[-1]) for t, _ in logs if t.size) + 2 * W
        edges = np.arange(t_lo, t_hi + W, W)
        pos = np.zeros((edges.size, P.N_AXES))
        spu = np.array([a.steps_per_unit for a in self.core.axes])
        start = np.array(self.positions_steps) - np.array([d.sum() for _, d in logs])
        for k, (t, d) in enumerate(logs):
            cum = np.concatenate(([0], np.cumsum(d, dtype=np.int64)))
            pos[:, k] = start[k] + cum[np.searchsorted(t, edges, side="right")]
        q = pos / spu
        h = W / f
        qm, dq, ddq = q[1:-1], (q[2:] - q[:-2]) / (2 * h), (q[2:] - 2 * q[1:-1] + q[:-2]) / (h * h)
        tau = joint_torques(self.robot, qm, dq, ddq)
        limits = np.array([self._torque_limit(a) for a in self.core.axes])
        over = np.abs(tau) > limits
        mid = edges[1:-1]
        for k, (t, _) in enumerate(logs):
            if not t.size or not over[:, k].any():
                continue
            w = np.clip(np.round((t - mid[0]) / W).astype(np.int64), 0, mid.size - 1)
            masks[k] |= over[w, k]
        return masks

    def _torque_limit(self, a: _Axis) -> float:
        d = self.robot.drive
        t = a.transmission_micro / 1e6
        if a.kind == P.KIND_ROTARY:
            return d.motor_torque_Nm * t * d.safety_factor
        return d.motor_torque_Nm * 2 * math.pi / t * d.safety_factor

    # ------------------------------------------------------------ the loop
    def run(self) -> None:
        while not self._stop.is_set():
            timeout = self.loop_period
            due = self.rx.next_due()
            if due is not None:     # wake for the next byte on the modelled wire
                timeout = min(timeout, max(0.0, due - time.monotonic()))
            try:
                r, _, _ = select.select([self.master], [], [], timeout)
            except (OSError, ValueError):
                return
            now = time.monotonic()
            data = b""
            if r:
                try:
                    data = os.read(self.master, 65536)
                except BlockingIOError:
                    data = b""
                except OSError:     # no process has the slave open: nothing to read
                    data = b""
                    time.sleep(self.loop_period)
            with self.lock:
                self._turn(now, data)

    def _turn(self, now: float, data: bytes) -> None:
        silent = now < self.silent_until
        if data and not silent:
            # the bytes were written some time after the previous turn: a UART has them then
            self.rx.push(data, now, earliest=self._prev_turn)
        self._prev_turn = now
        due = self.rx.pop_due(now)
        tick = self.now_tick()
        frames = []
        if due:
            self._last_rx_time = now
            frames = self.decoder.feed(due)
        elif self.decoder.pending and now - self._last_rx_time > 0.02:
            frames = self.decoder.expire()
        if frames:
            rx_tick = min(tick, self._tick_at(self.rx.last_arrival))
            for fr in frames:
                self._frame(fr, rx_tick, now)
        self.core.advance(tick)
        out = self.tx.pop_due(now)
        if out and not silent:
            try:
                os.write(self.master, out)
            except (BlockingIOError, OSError):
                pass                    # host not reading: a UART would overrun too

    def _tick_at(self, t: float) -> int:
        return self.initial_clock + int((t - self._t0) * self.clock_hz * self.clock_scale)

    def _frame(self, fr, tick, now) -> None:
        """Sequence handling: in order -> execute; ahead -> hold and NAK the gap; behind -> resend the reply."""
        self.core.last_rx = tick
        self.rx_frames += 1
        if fr.type_id == P.BY_NAME["identify"].id:
            self.replies.clear()
            self.held.clear()
            self.expected_seq = fr.seq
        diff = (fr.seq - self.expected_seq) & 0xFF
        if diff == 0:
            self._execute(fr, tick, now)
            while self.expected_seq in self.held:
                self._execute(self.held.pop(self.expected_seq), tick, now)
        elif diff < 128:                    # a frame is missing before this one: hold it
            if fr.seq in self.held:
                self.rx_duplicates += 1
            elif diff < self.core.window:    # v2: up to window-1 frames ahead are held
                self.held[fr.seq] = fr
            tid, payload = P.encode("nak", expected=self.expected_seq)
            self.tx.push(encode_frame(fr.seq, tid, payload), now)
        else:                               # a retransmission of a frame already executed
            self.rx_duplicates += 1
            cached = self.replies.get(fr.seq)
            if cached is not None:
                self.tx_resent += 1
                self.tx.push(cached, now)

    def _execute(self, fr, tick, now) -> None:
        core = self.core
        try:
            msg = P.decode(fr.type_id, fr.payload)
            name, fields = core.handle(msg, tick)
        except ProtocolError:
            name, fields = _error(ErrorCode.BAD_ARGUMENT if fr.type_id in P.BY_ID
                                  else ErrorCode.UNKNOWN_MESSAGE, -1, fr.type_id)
        if name == "ack":
            fields["next"] = (fr.seq + 1) & 0xFF
        if name == "status":
            fields.update(rx_rejected=self.decoder.rejected_bytes, rx_duplicates=self.rx_duplicates,
                          tx_resent=self.tx_resent)
        tid, payload = P.encode(name, **fields)
        frame = encode_frame(fr.seq, tid, payload)
        self.replies[fr.seq] = frame
        self.replies.pop((fr.seq - 64) & 0xFF, None)
        self.expected_seq = (fr.seq + 1) & 0xFF
        self.tx.push(frame, now)


def run_forever(emulator: Emulator) -> None:
    """Run an opened emulator in the calling thread until KeyboardInterrupt/SIGTERM."""
    try:
        emulator.run()
    finally:
        emulator.stop()
