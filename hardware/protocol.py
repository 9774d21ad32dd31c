"""The message table of the PC <-> Main board protocol, shared by host and emulator.

One table (``MESSAGE_FORMATS``), written in Klipper's msgproto style: each
message is ``"name field=%u field=%i ..."`` with a numeric id.  Field kinds:

``%u``  unsigned integer, VLQ (7 bits per byte, little-endian groups, high bit = more)
``%i``  signed integer, zig-zag then VLQ
``%s``  UTF-8 string: %u length then the bytes

A ``*`` before a field starts a group that repeats until the payload ends
(``queue_steps`` carries several segments in one frame).  Ids below 0x80 go
host -> board, ids from 0x80 go board -> host.  See hardware/PROTOCOL.md.

The step-time arithmetic of a segment (``segment_ticks``) and the pulse
spacing rule (``min_step_spacing_ticks``) live here too: the host's planner
verifies its segments with exactly the integers the board will compute.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .errors import ProtocolError

PROTOCOL_VERSION = 2
# The MAX_* bounds below are compiled into hardware/stepping_kernels.py (numba
# freezes them): the word njit here puts this file in that cache's stamp, so an
# edit of a bound recompiles the kernels (see delta_core/jit.py).
#: fixed-point fraction bits of ``interval`` and ``add`` (units of 2^-12 clock ticks)
FRAC_BITS = 12
#: most steps in one segment; = 2**FRAC_BITS so that the host can always place
#: a segment's last step on a chosen tick (PROTOCOL.md, "Segments")
MAX_COUNT = 1 << FRAC_BITS
#: bound of interval (and of the last interval of a segment), Q12 units: 2^32 ticks
MAX_INTERVAL = 1 << 44
#: bound of |add| (Q12 units): the firmware keeps add in 32 bits (v2)
MAX_ADD = 1 << 31
N_AXES = 3
#: the board clock is 32-bit and wraps (v2): every ``clock`` field is the tick count mod 2^32
CLOCK_BITS = 32
CLOCK_MOD = 1 << CLOCK_BITS
#: positions are int32 on the board, symmetric range (v2)
POS_MAX = (1 << 31) - 1
#: configuration bounds (PROTOCOL.md §5a)
MAX_STEPS_PER_REV = 1 << 24
U32_MAX = (1 << 32) - 1
WATCHDOG_MS = (10, 10_000)
#: stop time bound: max_rate_hz / max_accel <= STOP_TIME_MAX_S, i.e. max_rate_hz <= 2 * max_accel
STOP_TIME_MAX_S = 2
#: a segment that starts an idle axis needs its first step at least this far (s) ahead of the
#: board's clock when the board processes it, else LATE_SEGMENT: time to set DIR and program the
#: timer (the firmware's START_MARGIN_TICKS, DIR set-up + 20 ticks at 2 MHz with the defaults)
START_MARGIN_S = 15e-6

MESSAGE_FORMATS = (
    # host -> board
    (0x01, "identify"),
    (0x02, "configure_axis axis=%u kind=%u steps_per_rev=%u transmission_micro=%u dir=%i "
           "min_steps=%i max_steps=%i max_rate_hz=%u max_accel=%u"),
    (0x03, "configure_board watchdog_ms=%u"),
    (0x04, "enable axes=%u"),
    (0x05, "disable axes=%u"),
    (0x06, "set_position axis=%u position=%i"),
    (0x07, "move_start clock=%u"),
    (0x08, "queue_steps *head=%u count=%u interval=%u add=%i"),
    (0x09, "get_status"),
    (0x0A, "stop"),
    (0x0B, "estop"),
    (0x0C, "heartbeat"),
    (0x0D, "clear_fault"),
    # board -> host (every host frame gets exactly one of these, same seq)
    (0x81, "identity version=%u axes=%u capabilities=%u clock_hz=%u queue_capacity=%u "
           "frac_bits=%u max_rate_axis=%u max_rate_total=%u window=%u firmware=%s"),
    (0x82, "ack next=%u clock=%u fault=%u flags=%u done1=%u done2=%u done3=%u"),
    (0x83, "status clock=%u flags=%u fault=%u fault_axis=%i enabled=%u pos1=%i pos2=%i pos3=%i "
           "depth1=%u depth2=%u depth3=%u exec1=%u exec2=%u exec3=%u done1=%u done2=%u done3=%u "
           "rx_rejected=%u rx_duplicates=%u tx_resent=%u watchdog_ms=%u"),
    (0x84, "error code=%u axis=%i detail=%i"),
    (0x85, "nak expected=%u"),
)


class Fault(IntEnum):
    """Latched fault codes (``status.fault``)."""

    NONE = 0
    WATCHDOG = 1        # host heartbeat lapsed during a move
    UNDERRUN = 2        # an axis finished a non-final segment with an empty queue
    LATE_SEGMENT = 3    # a segment's first step was already in the past
    STEP_RATE = 4       # a segment's step spacing is below the pulse limit
    POSITION_LIMIT = 5  # a segment would leave the configured step limits
    ESTOP = 6           # emergency stop requested
    BAD_SEGMENT = 7     # count/interval out of range


class ErrorCode(IntEnum):
    """Codes of ``error`` replies (a refused command; nothing was changed)."""

    BAD_ARGUMENT = 1
    FAULT_LATCHED = 2
    NOT_CONFIGURED = 3
    NOT_ENABLED = 4
    BUSY = 5
    POSITION_NOT_READ = 6
    QUEUE_FULL = 7
    NOT_ARMED = 8
    UNKNOWN_MESSAGE = 9


class Flag(IntEnum):
    """Bits of ``status.flags`` / ``ack.flags``."""

    MOVING = 1          # an axis has a segment running or queued
    ARMED = 2           # move_start received, move not finished
    STOPPING = 4        # decelerating after stop or a fault
    POSITION_READ = 8   # the host read the position since motion ended
    CONFIGURED = 16     # every axis configured
    ESTOP_INPUT = 32    # the emergency-stop input is asserted (v2)


class Capability(IntEnum):
    STEP_LOG = 1        # the emulator keeps a step-time log (test oracle, not on the wire)
    FAULT_INJECTION = 2


KIND_ROTARY, KIND_LINEAR = 0, 1
HEAD_DIR_NEG = 4        # head = axis | 4 * negative | 8 * final
HEAD_FINAL = 8

_KINDS = {"%u": "u", "%i": "i", "%s": "s"}


@dataclass(frozen=True)
class MessageType:
    id: int
    name: str
    fields: tuple        # ((name, kind), ...) before the repeated group
    group: tuple         # ((name, kind), ...) repeated to the end, or ()

    @property
    def from_host(self) -> bool:
        return self.id < 0x80


@dataclass(frozen=True)
class Message:
    name: str
    fields: dict
    items: tuple = ()    # tuples of the repeated group

    def __getitem__(self, key):
        return self.fields[key]


def _parse(fmt_id: int, fmt: str) -> MessageType:
    name, *parts = fmt.split()
    fields, group, in_group = [], [], False
    for p in parts:
        if p.startswith("*"):
            in_group, p = True, p[1:]
        fname, _, kind = p.partition("=")
        (group if in_group else fields).append((fname, _KINDS[kind]))
    return MessageType(fmt_id, name, tuple(fields), tuple(group))


def _build_tables():
    by_id = {i: _parse(i, f) for i, f in MESSAGE_FORMATS}
    by_name = {m.name: m for m in by_id.values()}
    return by_id, by_name


BY_ID, BY_NAME = _build_tables()


# ---------------------------------------------------------------- integers

def put_uvlq(out: bytearray, v: int) -> None:
    if v < 0:
        raise ProtocolError(f"unsigned field got negative value {v}")
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)


def put_svlq(out: bytearray, v: int) -> None:
    put_uvlq(out, (v << 1) if v >= 0 else ((-v << 1) - 1))


def get_uvlq(buf, pos: int) -> tuple:
    v, shift = 0, 0
    while True:
        if pos >= len(buf):
            raise ProtocolError("truncated integer at end of payload")
        b = buf[pos]
        pos += 1
        v |= (b & 0x7F) << shift
        if not b & 0x80:
            if b == 0 and shift:
                raise ProtocolError("overlong integer encoding")
            return v, pos
        shift += 7
        if shift > 63:
            raise ProtocolError("integer longer than 64 bits")


def get_svlq(buf, pos: int) -> tuple:
    z, pos = get_uvlq(buf, pos)
    return ((z >> 1) if not z & 1 else -((z + 1) >> 1)), pos


def _put(out, kind, value, where):
    if kind == "s":
        if not isinstance(value, str):
            raise ProtocolError(f"{where}: expected a string, got {value!r}")
        raw = value.encode()
        put_uvlq(out, len(raw))
        out += raw
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ProtocolError(f"{where}: expected an integer, got {value!r}")
    (put_uvlq if kind == "u" else put_svlq)(out, int(value))


def _get(buf, pos, kind, where):
    if kind == "u":
        return get_uvlq(buf, pos)
    if kind == "i":
        return get_svlq(buf, pos)
    n, pos = get_uvlq(buf, pos)
    if pos + n > len(buf):
        raise ProtocolError(f"{where}: string runs past the payload")
    try:
        return bytes(buf[pos:pos + n]).decode(), pos + n
    except UnicodeDecodeError:
        raise ProtocolError(f"{where}: string is not UTF-8") from None


# ---------------------------------------------------------------- messages

def encode(name: str, items=(), **fields) -> tuple:
    """(type id, payload bytes) of a message; every field of the table is required."""
    mt = BY_NAME.get(name)
    if mt is None:
        raise ProtocolError(f"unknown message name {name!r}")
    out = bytearray()
    for fname, kind in mt.fields:
        if fname not in fields:
            raise ProtocolError(f"{name}: missing field {fname!r}")
        _put(out, kind, fields[fname], f"{name}.{fname}")
    extra = set(fields) - {f for f, _ in mt.fields}
    if extra:
        raise ProtocolError(f"{name}: unknown fields {sorted(extra)}")
    if items and not mt.group:
        raise ProtocolError(f"{name}: has no repeated group")
    for it in items:
        if len(it) != len(mt.group):
            raise ProtocolError(f"{name}: a group item needs {len(mt.group)} values, got {len(it)}")
        for (fname, kind), v in zip(mt.group, it):
            _put(out, kind, v, f"{name}.{fname}")
    return mt.id, bytes(out)


def decode(type_id: int, payload) -> Message:
    """The message of a frame; ProtocolError on unknown type or a malformed payload."""
    mt = BY_ID.get(type_id)
    if mt is None:
        raise ProtocolError(f"unknown message type 0x{type_id:02x}")
    pos, fields = 0, {}
    for fname, kind in mt.fields:
        fields[fname], pos = _get(payload, pos, kind, f"{mt.name}.{fname}")
    items = []
    if mt.group:
        while pos < len(payload):
            it = []
            for fname, kind in mt.group:
                v, pos = _get(payload, pos, kind, f"{mt.name}.{fname}")
                it.append(v)
            items.append(tuple(it))
    if pos != len(payload):
        raise ProtocolError(f"{mt.name}: {len(payload) - pos} trailing bytes")
    return Message(mt.name, fields, tuple(items))


# ---------------------------------------------------------------- segment arithmetic

def segment_ticks(anchor: int, count: int, interval: int, add: int,
                  frac_bits: int = FRAC_BITS) -> np.ndarray:
    """Step ticks of a segment exactly as the board computes them (int64).

    acc = anchor << F;  repeat count times: acc += interval; step at acc >> F;
    interval += add.  Closed form: step m (1..count) at
    (anchor·2^F + m·interval + add·m(m-1)/2) >> F.
    """
    m = np.arange(1, count + 1, dtype=np.int64)
    acc = (int(anchor) << frac_bits) + m * int(interval) + int(add) * (m * (m - 1) // 2)
    return acc >> frac_bits


def segment_valid(count: int, interval: int, add: int) -> bool:
    """Range rule of a segment (else the board faults BAD_SEGMENT)."""
    if not 1 <= count <= MAX_COUNT or not -MAX_ADD < add < MAX_ADD:
        return False
    last = interval + (count - 1) * add
    return 0 < interval < MAX_INTERVAL and 0 < last < MAX_INTERVAL


# ---------------------------------------------------------------- range rules (PROTOCOL.md §5a)

def _in(v, lo, hi) -> bool:
    return lo <= v <= hi


def configure_axis_refusal(f: dict, max_rate_axis: int):
    """(axis, field index) of the first out-of-range field of a configure_axis, or None.

    The board answers ``error BAD_ARGUMENT axis detail=field index``; the same
    rules are checked by the host before sending (one definition, both ends).
    """
    if not _in(f["axis"], 0, N_AXES - 1):
        return -1, 0
    k = f["axis"]
    checks = (
        f["kind"] in (KIND_ROTARY, KIND_LINEAR),
        _in(f["steps_per_rev"], 1, MAX_STEPS_PER_REV),
        _in(f["transmission_micro"], 1, U32_MAX),
        f["dir"] in (1, -1),
        _in(f["min_steps"], -POS_MAX, POS_MAX),
        _in(f["max_steps"], -POS_MAX, POS_MAX) and f["min_steps"] < f["max_steps"],
        _in(f["max_rate_hz"], 1, max_rate_axis),
        _in(f["max_accel"], 1, U32_MAX) and f["max_rate_hz"] <= STOP_TIME_MAX_S * f["max_accel"],
    )
    for i, ok in enumerate(checks, start=1):
        if not ok:
            return k, i
    return None


def unwrap_clock(raw: int, near: int) -> int:
    """The tick nearest to ``near`` whose value mod 2^32 is ``raw`` (signed 32-bit difference)."""
    d = (int(raw) - int(near)) % CLOCK_MOD
    if d >= CLOCK_MOD // 2:
        d -= CLOCK_MOD
    return int(near) + d


def min_step_spacing_ticks(clock_hz: int, max_rate_hz: int) -> int:
    """Shortest accepted step spacing: one tick under the period of the max rate.

    The tick allowance absorbs the host's rounding of step times to ticks.
    """
    return max(1, math.floor(clock_hz / max_rate_hz) - 1)


def head(axis: int, negative: bool, final: bool) -> int:
    return axis | (HEAD_DIR_NEG if negative else 0) | (HEAD_FINAL if final else 0)


def split_head(h: int) -> tuple:
    """(axis, negative, final) of a segment head."""
    return h & 3, bool(h & HEAD_DIR_NEG), bool(h & HEAD_FINAL)
