"""Host end of the serial link: sequence numbers, acks, retransmission, clock sync.

Every host frame carries a sequence number (0..255); the board answers each
accepted frame with exactly one reply frame carrying the same number,
executes frames strictly in order, holds frames that arrive after a gap and
answers the gap with ``nak expected=N``, and answers a repeated frame with
its cached reply (duplicates are never executed twice).  This side keeps up
to ``window`` frames in flight and resends exactly the frame a NAK names or
whose reply is overdue (selective repeat).

One I/O thread owns the pyserial port: it reads and decodes frames,
completes pending requests, retransmits, runs the registered pollers (the
motion pump, the heartbeat) and sends queued frames.  ``request`` blocks the
caller; ``submit`` does not (its callback runs in the I/O thread).
"""
from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass, field

import serial

from . import protocol as P
from .errors import BoardError, ConfigError, LinkError, LinkLostError, PortBusyError, ProtocolError
from .framing import FrameDecoder, encode_frame

REPLY_BYTES = 60          # budget for one reply frame when computing deadlines
#: requests whose reply is a plain ack: a later ack's ``next`` completes them when
#: their own reply was lost (cumulative acknowledgement, no resend of a long frame)
ACK_ONLY = frozenset({"queue_steps", "heartbeat"})


@dataclass
class Pending:
    name: str
    type_id: int
    payload: bytes
    callback: object = None
    seq: int = -1
    frame: bytes = b""
    sent_at: float = 0.0
    first_sent: float = 0.0
    deadline: float = 0.0
    nak_guard: float = 0.0
    tries: int = 0
    reply: P.Message | None = None
    error: Exception | None = None
    done: threading.Event = field(default_factory=threading.Event)


class ClockSync:
    """Board clock estimate from replies: offset = max over recent samples of clock/f - arrival.

    Replies are only ever delayed, so the largest (clock - arrival) is the
    least delayed sample; samples older than ``span_s`` are dropped so that
    a drifting board clock is followed.

    The board clock wraps at 2^32 ticks (protocol v2); each reply's clock is
    unwrapped to the 64-bit tick nearest to the current estimate, so the
    ticks this class hands out keep counting through the wrap.
    """

    def __init__(self, clock_hz: int, span_s: float = 2.0):
        self.clock_hz = clock_hz
        self.span_s = span_s
        self.samples = deque()
        self.wraps_seen = 0         # board clock wraps crossed (protocol v2: 32-bit clock)
        self._epoch = None

    def unwrap(self, host_t: float, raw_tick: int) -> int:
        """The 64-bit tick of a wire clock (mod 2^32) received at ``host_t``."""
        tick = int(raw_tick) if not self.samples else P.unwrap_clock(raw_tick, self.board_tick(host_t))
        epoch = tick // P.CLOCK_MOD
        if self._epoch is not None and epoch > self._epoch:
            self.wraps_seen += epoch - self._epoch
        self._epoch = epoch if self._epoch is None else max(epoch, self._epoch)
        return tick

    def add(self, host_t: float, raw_tick: int) -> int:
        """Add a reply's wire clock; returns its unwrapped tick."""
        board_tick = self.unwrap(host_t, raw_tick)
        self.samples.append((host_t, board_tick / self.clock_hz - host_t))
        while self.samples and host_t - self.samples[0][0] > self.span_s:
            self.samples.popleft()
        return board_tick

    @property
    def ready(self) -> bool:
        return bool(self.samples)

    def board_tick(self, host_t: float) -> int:
        if not self.samples:
            raise LinkError("board clock unknown: no reply seen yet")
        off = max(o for _, o in self.samples)
        return int((host_t + off) * self.clock_hz)


class Link:
    def __init__(self, port: str, baudrate: int = 115200, *, window: int = 8, lost_timeout_s: float = 0.3,
                 rto_margin_s: float = 0.08, max_tries: int = 30):
        b = baudrate
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not 50 <= b <= 4_000_000 or b != int(b):
            raise ConfigError("baudrate", f"must be an integer in [50, 4000000] baud, got {baudrate!r}")
        self.port = port
        self.baudrate = int(baudrate)
        self.byte_time = 10.0 / self.baudrate
        self.window = window
        self.lost_timeout_s = lost_timeout_s
        self.rto_margin_s = rto_margin_s
        self.max_tries = max_tries
        self.ser = None
        self.decoder = FrameDecoder()
        self._lock = threading.Lock()
        self._outbox = deque()
        self._inflight = OrderedDict()          # seq -> Pending, in send order
        self._seq = 0
        self._tx_free_at = 0.0
        self._last_valid_rx = 0.0
        self._last_byte = 0.0
        self._pollers = []
        self._on_reply = []
        self._thread = None
        self._stop = threading.Event()
        self.lost: Exception | None = None
        self.tx_bytes = 0
        self.rx_bytes = 0
        self.frames_sent = 0
        self.retransmits = 0
        self.naks = 0
        self.bad_messages = 0
        self.peak_in_flight = 0         # most frames ever unacknowledged at once (<= window)
        self.last_tx_time = 0.0

    # ------------------------------------------------------------ lifecycle
    def open(self) -> None:
        try:
            # exclusive: a second host opening the port would interleave its frames with ours
            # (and its identify would restart the board's sequence numbers mid-move)
            self.ser = serial.Serial(self.port, self.baudrate, timeout=0.002, write_timeout=1.0,
                                     exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            if _is_lock_failure(exc):
                raise PortBusyError(f"serial port '{self.port}' is in use by another host "
                                    f"(opened exclusively); close it first") from None
            raise LinkError(f"cannot open serial port '{self.port}': {exc}") from None
        self.ser.reset_input_buffer()
        self._seq = 0
        self.lost = None
        self._last_valid_rx = time.monotonic()
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name=f"link {self.port}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._thread = None
        if self.ser is not None:
            try:
                self.ser.close()
            except (serial.SerialException, OSError):
                pass
        self.ser = None
        self._fail_all(LinkError(f"link to '{self.port}' closed"))

    @property
    def is_open(self) -> bool:
        return self.ser is not None and self.lost is None

    def add_poller(self, fn) -> None:
        with self._lock:
            self._pollers.append(fn)

    def remove_poller(self, fn) -> None:
        with self._lock:
            if fn in self._pollers:
                self._pollers.remove(fn)

    def add_reply_listener(self, fn) -> None:
        """fn(host_time, message) for every reply (I/O thread)."""
        self._on_reply.append(fn)

    # ------------------------------------------------------------ requests
    def submit(self, name: str, items=(), callback=None, **fields) -> Pending:
        tid, payload = P.encode(name, items=items, **fields)
        p = Pending(name, tid, payload, callback)
        with self._lock:
            if self.lost is not None:
                raise LinkLostError(str(self.lost))
            if self.ser is None:
                raise LinkError(f"link to '{self.port}' is not open")
            self._outbox.append(p)
        return p

    def request(self, name: str, items=(), timeout: float | None = None, **fields) -> P.Message:
        """Send and wait for the reply; BoardError on an ``error`` reply, LinkLostError on loss."""
        p = self.submit(name, items=items, **fields)
        limit = timeout if timeout is not None else max(2.0, 3 * self.lost_timeout_s)
        if not p.done.wait(limit):
            raise LinkLostError(f"no reply to '{name}' from '{self.port}' within {limit:.3g} s")
        if p.error is not None:
            raise p.error
        return check_reply(p.reply, name)

    def in_flight(self) -> int:
        return len(self._inflight) + len(self._outbox)

    def free_window(self) -> int:
        return self.window - len(self._inflight) - len(self._outbox)

    # ------------------------------------------------------------ the I/O thread
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self._turn()
            except (serial.SerialException, OSError) as exc:
                self._declare_lost(LinkLostError(f"serial port '{self.port}' failed: {exc}"))
                return
            if self.lost is not None:
                return

    def _turn(self) -> None:
        ser = self.ser
        data = ser.read(max(1, ser.in_waiting))
        now = time.monotonic()
        frames = []
        if data:
            self.rx_bytes += len(data)
            self._last_byte = now
            frames = self.decoder.feed(data)
        elif self.decoder.pending and now - self._last_byte > 0.02:
            frames = self.decoder.expire()
        for fr in frames:
            self._on_frame(fr, now)
        self._timers(now)
        for fn in list(self._pollers):
            fn(now)
        self._send_new(now)

    def _on_frame(self, fr, now) -> None:
        try:
            msg = P.decode(fr.type_id, fr.payload)
        except ProtocolError:
            self.bad_messages += 1
            return
        if P.BY_NAME[msg.name].from_host:
            self.bad_messages += 1
            return
        self._last_valid_rx = now
        if msg.name == "nak":
            self.naks += 1
            with self._lock:
                held = self._inflight.get(fr.seq)
            if held is not None:        # the board holds it: it will answer once the gap is filled
                held.deadline = max(held.deadline, self._deadline(0, now))
            self._on_nak(msg["expected"], now)
            return
        with self._lock:
            p = self._inflight.pop(fr.seq, None)
            done = [p] if p is not None else []
            if msg.name == "ack":       # every earlier ack-only frame was executed too
                for s in list(self._inflight):
                    if (msg["next"] - s - 1) & 0xFF < self.window and self._inflight[s].name in ACK_ONLY:
                        done.append(self._inflight.pop(s))
        for fn in self._on_reply:
            fn(now, msg)
        for q in done:
            q.reply = msg
            if q.callback is not None:
                q.callback(q)
            q.done.set()

    def _deadline(self, size: int, now: float) -> float:
        self._tx_free_at = max(self._tx_free_at, now) + size * self.byte_time
        return self._tx_free_at + REPLY_BYTES * self.byte_time + self.rto_margin_s

    def _write(self, p: Pending, now: float) -> None:
        self.ser.write(p.frame)
        self.tx_bytes += len(p.frame)
        self.frames_sent += 1
        self.last_tx_time = now
        p.sent_at = now
        if p.tries == 0:
            p.first_sent = now
        p.tries += 1
        p.deadline = self._deadline(len(p.frame), now)
        p.nak_guard = p.deadline - self.rto_margin_s

    def _send_new(self, now: float) -> None:
        while True:
            with self._lock:
                if not self._outbox or len(self._inflight) >= self.window:
                    return
                p = self._outbox.popleft()
                p.seq = self._seq
                self._seq = (self._seq + 1) & 0xFF
                p.frame = encode_frame(p.seq, p.type_id, p.payload)
                self._inflight[p.seq] = p
                self.peak_in_flight = max(self.peak_in_flight, len(self._inflight))
            self._write(p, now)

    def _timers(self, now: float) -> None:
        if not self._inflight:
            return
        first = next(iter(self._inflight.values()))
        if now - self._last_valid_rx > self.lost_timeout_s and now - first.first_sent > self.lost_timeout_s:
            self._declare_lost(LinkLostError(
                f"link to '{self.port}' lost: no valid frame for {now - self._last_valid_rx:.3g} s"))
            return
        with self._lock:
            overdue = [p for p in self._inflight.values() if now > p.deadline]
        for p in overdue:
            self._resend(p, now)

    def _on_nak(self, seq: int, now: float) -> None:
        with self._lock:
            p = self._inflight.get(seq)
        if p is not None and now >= p.nak_guard:    # else the NAK predates our last resend
            self._resend(p, now)

    def _resend(self, p: Pending, now: float) -> None:
        """Selective repeat: the board holds frames that arrive after a gap."""
        if p.tries >= self.max_tries:
            self._declare_lost(LinkLostError(f"link to '{self.port}': '{p.name}' unanswered after "
                                             f"{p.tries} tries"))
            return
        self.retransmits += 1
        self._write(p, now)

    def _declare_lost(self, exc: Exception) -> None:
        self.lost = exc
        self._fail_all(exc)

    def _fail_all(self, exc: Exception) -> None:
        with self._lock:
            pend = list(self._inflight.values()) + list(self._outbox)
            self._inflight.clear()
            self._outbox.clear()
        for p in pend:
            p.error = exc
            if p.callback is not None:
                try:
                    p.callback(p)
                except Exception:       # a failing callback must not hide the link error
                    pass
            p.done.set()


def _is_lock_failure(exc) -> bool:
    """pyserial reports a failed exclusive lock (flock EWOULDBLOCK) as 'Could not exclusively lock'."""
    return "exclusively lock" in str(exc) or "Resource temporarily unavailable" in str(exc)


def check_reply(msg: P.Message, command: str) -> P.Message:
    if msg.name == "error":
        code = msg["code"]
        try:
            name = P.ErrorCode(code).name
        except ValueError:
            name = f"code {code}"
        axis = msg["axis"]
        raise BoardError(code, name, axis if axis >= 0 else None, msg["detail"], command)
    return msg
