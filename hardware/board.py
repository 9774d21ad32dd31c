"""Host-side ``Board``: one Main board (or its emulator) over a serial port.

Usage (the lifecycle follows ros2_control's hardware interface)::

    from hardware import Board, BoardConfig
    from delta_core.robot import load_robot

    robot = load_robot("3rus")
    board = Board("/dev/ttyUSB0", BoardConfig.from_description(robot), robot=robot)
    board.open()          # port + identify + clock sync       -> state "unconfigured"
    board.configure()     # axis config + watchdog              -> "inactive"
    board.activate()      # drivers energised (enable)          -> "active"
    board.home()          # declare the robot at its home pose (set_position)
    report = board.run(traj)           # plan, check, stream, wait: a RunReport
    job = board.stream(traj)           # the same without waiting: a StreamJob
    st = board.status()   # fresh BoardStatus (positions in steps and joint units)
    st = board.read()     # last known BoardStatus (no round trip), ros2_control read()
    board.write(q, 0.5)   # ros2_control write(): move to q in 0.5 s (returns the StreamJob)
    board.stop(); board.estop(); board.clear_fault()
    board.reconnect()     # after a dropped link: reopen, identify, read position back
    board.deactivate(); board.close()

Errors: ``RefusedError`` subclasses (joint/step limits, step rate,
acceleration, torque; raised before anything is sent), ``StartMismatchError``,
``BoardError`` (the board refused a command), ``BoardFaultError`` (a latched
fault stopped the motion), ``LinkError``/``LinkLostError``.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from . import protocol as P
from .axis import BoardConfig
from .errors import (BoardFaultError, ConfigError, HardwareError, JointLimitError, LinkError, LinkLostError,
                     ProtocolError)
from .framing import MAX_PAYLOAD
from .joint_trajectory import JointTrajectory
from .link import ClockSync, Link, check_reply
from .planner import Plan, plan
from .protocol import Fault, Flag
from .stepping import warm_kernels


@dataclass(frozen=True)
class Identity:
    version: int
    axes: int
    capabilities: int
    clock_hz: int
    queue_capacity: int
    frac_bits: int
    max_rate_axis: int
    max_rate_total: int
    window: int
    firmware: str


@dataclass(frozen=True)
class BoardStatus:
    """One ``status`` reply, with positions converted to joint units (rad or m)."""

    clock: int
    flags: int
    fault: str
    fault_axis: int | None
    enabled: tuple
    positions_steps: tuple
    positions: tuple
    queue_depth: tuple
    steps_executed: tuple
    segments_done: tuple
    board_rx_rejected_bytes: int
    board_rx_duplicates: int
    board_tx_resent: int
    watchdog_ms: int

    @property
    def moving(self) -> bool:
        return bool(self.flags & Flag.MOVING)

    @property
    def stopping(self) -> bool:
        return bool(self.flags & Flag.STOPPING)

    @property
    def faulted(self) -> bool:
        return self.fault != Fault.NONE.name

    def to_dict(self) -> dict:
        d = asdict(self)
        d["moving"], d["stopping"] = self.moving, self.stopping
        return d


@dataclass(frozen=True)
class RunReport:
    """What a streamed trajectory did.  Step-time figures are the exact board integers vs the ideal."""

    steps_commanded: tuple
    steps_executed: tuple
    net_steps: tuple
    positions_steps: tuple
    max_step_time_error_us: float
    rms_step_time_error_us: float
    max_late_us: float
    peak_step_rate_hz: tuple
    n_segments: tuple
    link_utilisation: float
    reply_link_utilisation: float
    bytes_sent: int
    retransmits: int
    rejected_bytes: int
    board_rejected_bytes: int
    board_duplicates: int
    time_scale: float
    duration_s: float
    wall_s: float
    start_tick: int

    def to_dict(self) -> dict:
        return asdict(self)


class StreamJob:
    """A trajectory being streamed; the pump runs in the link's I/O thread.

    Segments go out in the order the board needs them (by the tick each
    starts from), batched into frames, once they are within ``horizon_s`` of
    the board clock (a partly filled frame waits until its first segment is
    within ``urgent_s``), and never more than ``queue_capacity - 2`` per axis
    beyond what the board reports done (flow control by queue depth).
    """

    def __init__(self, board: "Board", plan_: Plan, start_clock: int, horizon_s: float, urgent_s: float):
        self.board = board
        self.plan = plan_
        self.start_clock = start_clock
        self.t0_tick = start_clock - plan_.start_anchor
        f = board.identity.clock_hz
        self.horizon = int(horizon_s * f)
        self.urgent = int(urgent_s * f)
        rows = plan_.stream_items()
        self.abs_anchor = [self.t0_tick + a for a, _, _ in rows]
        self.axis = [ax for _, ax, _ in rows]
        self.items = [it for _, _, it in rows]
        self.sizes = [len(P.encode("queue_steps", items=[it])[1]) for it in self.items]
        self.next = 0
        self.sent = [0, 0, 0]
        self.unacked = 0
        ack = board._ack
        self.done0 = tuple(ack["done"]) if ack else (0, 0, 0)
        self.capacity = board.identity.queue_capacity
        self.max_payload = board.max_frame_payload
        self.state = "streaming"
        self.error: Exception | None = None
        self.report: RunReport | None = None
        self._event = threading.Event()
        link = board.link
        self._link0 = (link.tx_bytes, link.rx_bytes, link.retransmits, link.decoder.rejected_bytes)
        self._t_start = time.monotonic()
        self._status0 = board._last_status

    # ------------------------------------------------------------ I/O thread
    def poll(self, now: float) -> None:
        if self.state == "streaming":
            self._pump(now)
        ack = self.board._ack
        if ack and ack["fault"] != Fault.NONE and self.state in ("streaming", "finishing"):
            self._fail_with_status(Fault(ack["fault"]))
            return
        if self.state == "streaming" and self.next == len(self.items) and self.unacked == 0:
            self.state = "finishing"
        if self.state == "finishing" and ack is not None:
            n = self.plan.n_segments
            done = all(ack["done"][k] - self.done0[k] >= n[k] for k in range(3))
            if done and not ack["flags"] & Flag.MOVING:
                self.state = "reporting"
                self.board.link.submit("get_status", callback=self._final_status)

    def _pump(self, now: float) -> None:
        link = self.board.link
        clock = self.board.clock
        board_now = clock.board_tick(now)
        ack = self.board._ack
        done = ack["done"] if ack else self.done0
        while link.free_window() >= 2 and self.next < len(self.items):
            first = self.abs_anchor[self.next]
            if first > board_now + self.horizon:
                return
            batch, size, k = [], 0, self.next
            in_batch = [0, 0, 0]                    # this frame's items count against the queue too
            while k < len(self.items):
                ax = self.axis[k]
                if self.abs_anchor[k] > board_now + self.horizon:
                    break
                if self.sent[ax] + in_batch[ax] - (done[ax] - self.done0[ax]) >= self.capacity - 2:
                    break
                if size + self.sizes[k] > self.max_payload:
                    break
                batch.append(k)
                in_batch[ax] += 1
                size += self.sizes[k]
                k += 1
            full = size + 12 > self.max_payload
            if not batch or (not full and k < len(self.items) and first > board_now + self.urgent):
                return
            for j in batch:
                self.sent[self.axis[j]] += 1
            self.next = k
            self.unacked += 1
            link.submit("queue_steps", items=[self.items[j] for j in batch], callback=self._acked)

    def _acked(self, p) -> None:
        self.unacked -= 1
        if p.error is not None:
            self._finish(error=p.error)
            return
        if p.reply.name == "error":
            if p.reply["code"] == P.ErrorCode.FAULT_LATCHED:
                self._fail_with_status(Fault(p.reply["detail"]))
                return
            try:
                check_reply(p.reply, "queue_steps")
            except HardwareError as exc:
                self._finish(error=exc)

    def _fail_with_status(self, fault: Fault) -> None:
        if self.state in ("failing", "done"):
            return
        self.state = "failing"

        def got(p):
            pos = axis = None
            if p.error is None and p.reply is not None and p.reply.name == "status":
                st = self.board._status_from(p.reply)
                pos, axis = st.positions_steps, st.fault_axis
            self._finish(error=BoardFaultError(int(fault), fault.name, axis, pos))

        try:
            self.board.link.submit("get_status", callback=got)
        except LinkError as exc:
            self._finish(error=exc)

    def _final_status(self, p) -> None:
        if p.error is not None:
            self._finish(error=p.error)
            return
        st = self.board._status_from(p.reply)
        link = self.board.link
        tx0, rx0, re0, rej0 = self._link0
        wall = time.monotonic() - self._t_start
        s0 = self._status0
        ex0 = s0.steps_executed if s0 else (0, 0, 0)
        pl = self.plan
        dur = max(pl.duration_s, 1e-9)
        rate = self.board.link.baudrate / 10.0
        self.report = RunReport(
            steps_commanded=pl.steps_commanded,
            steps_executed=tuple(int(a - b) for a, b in zip(st.steps_executed, ex0)),
            net_steps=pl.net_steps,
            positions_steps=st.positions_steps,
            max_step_time_error_us=pl.max_early_us,
            rms_step_time_error_us=pl.rms_error_us,
            max_late_us=pl.max_late_us,
            peak_step_rate_hz=pl.peak_step_rate_hz,
            n_segments=pl.n_segments,
            link_utilisation=(link.tx_bytes - tx0) / (dur * rate),
            reply_link_utilisation=(link.rx_bytes - rx0) / (dur * rate),
            bytes_sent=link.tx_bytes - tx0,
            retransmits=link.retransmits - re0,
            rejected_bytes=link.decoder.rejected_bytes - rej0,
            board_rejected_bytes=st.board_rx_rejected_bytes,
            board_duplicates=st.board_rx_duplicates,
            time_scale=pl.time_scale,
            duration_s=pl.duration_s,
            wall_s=wall,
            start_tick=self.t0_tick)
        self._finish()

    def _finish(self, error=None) -> None:
        if self.state == "done":
            return
        self.error = error
        self.state = "done"
        self.board.link.remove_poller(self.poll)
        self._event.set()

    # ------------------------------------------------------------ caller
    @property
    def finished(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> RunReport:
        """Block until the motion ended; returns the RunReport or raises what stopped it."""
        limit = None if timeout is None else time.monotonic() + timeout
        while not self._event.wait(0.05):
            if self.board.link.lost is not None:
                self._finish(error=LinkLostError(str(self.board.link.lost)))
                break
            if limit is not None and time.monotonic() > limit:
                raise HardwareError(f"trajectory still running after {timeout} s")
        if self.error is not None:
            raise self.error
        return self.report

    def cancel(self) -> None:
        """Stop streaming and decelerate the board."""
        if not self.finished:
            self._finish(error=HardwareError("trajectory cancelled"))
            try:
                self.board.link.submit("stop")
            except LinkError:
                pass


class Board:
    """One Main board over a serial port.

    Lifecycle (ros2_control-like): ``open()`` -> ``configure()`` ->
    ``activate()`` (= ``enable()``) ... ``deactivate()`` / ``disable()`` ->
    ``close()``; ``reconnect()`` after a dropped link.
    Motion: ``home(q=None, steps=None)``, ``plan(traj)`` (check only),
    ``stream(traj, time_scale=False) -> StreamJob`` (``wait()``, ``cancel()``),
    ``run(traj) -> RunReport``, ``move_to(q, duration_s)``, ``write(q, duration_s)``,
    ``stop()``, ``estop()``, ``clear_fault()``.
    State: ``status()`` (fresh) / ``read()`` (cached) -> BoardStatus with
    ``positions_steps`` and ``positions`` (rad or m), ``queue_depth``, ``fault``,
    ``steps_executed``, board link counters; ``positions_steps``, ``positions``,
    ``diagnostics()`` (host and board counters).  See the module docstring.

    Parameters: ``port`` (device path or the emulator's pty), ``config``
    (BoardConfig: the three axes, watchdog, early bound), ``robot`` (a
    RobotDescription: enables the joint-limit and torque checks),
    ``baudrate`` (115200), ``heartbeat_s`` (0.04: keeps the board's
    watchdog fed), ``horizon_s``/``urgent_s`` (0.4 / 0.25: look-ahead of
    the stream), ``start_delay_s`` (0.2: from the call to the first tick).

    Attributes: ``identity`` (after open), ``state`` ("closed",
    "unconfigured", "inactive", "active"), ``link`` (counters: tx_bytes,
    rx_bytes, retransmits, naks, decoder.rejected_bytes), ``clock``.
    """

    def __init__(self, port: str, config: BoardConfig, *, robot=None, baudrate: int = 115200,
                 heartbeat_s: float = 0.04, horizon_s: float = 0.4, urgent_s: float = 0.25,
                 start_delay_s: float = 0.2, lost_timeout_s: float = 1.0, max_frame_payload: int = 160):
        self.port = port
        self.config = config
        self.robot = robot
        self.baudrate = baudrate
        self.heartbeat_s = heartbeat_s
        self.horizon_s = horizon_s
        self.urgent_s = urgent_s
        self.start_delay_s = start_delay_s
        self.lost_timeout_s = lost_timeout_s
        self.max_frame_payload = min(int(max_frame_payload), MAX_PAYLOAD)
        self.link: Link | None = None
        self.identity: Identity | None = None
        self.clock = None
        self.state = "closed"
        self._ack = None
        self._last_status: BoardStatus | None = None
        self._job: StreamJob | None = None

    # ------------------------------------------------------------ lifecycle
    def open(self) -> Identity:
        warm_kernels()                    # compile the planner's kernels before the watchdog runs
        self.link = Link(self.port, self.baudrate, lost_timeout_s=self.lost_timeout_s)
        self.link.open()
        self.link.add_reply_listener(self._on_reply)
        try:
            m = self.link.request("identify", timeout=2.0)
        except LinkError:
            self.link.close()
            raise
        if m.name != "identity":
            raise ProtocolError(f"'{self.port}' answered identify with '{m.name}'")
        ident = Identity(**m.fields)
        if ident.version != P.PROTOCOL_VERSION or ident.frac_bits != P.FRAC_BITS or ident.axes != P.N_AXES:
            self.link.close()
            raise ProtocolError(f"board speaks protocol {ident.version} (frac_bits {ident.frac_bits}, "
                                f"{ident.axes} axes); this host speaks {P.PROTOCOL_VERSION} "
                                f"({P.FRAC_BITS}, {P.N_AXES})")
        if ident.window < 2 or ident.queue_capacity < 3 or ident.max_rate_axis < 1 or ident.max_rate_total < 1:
            self.link.close()
            raise ProtocolError(f"'{self.port}' reports unusable limits: window {ident.window}, queue "
                                f"{ident.queue_capacity}, max rates {ident.max_rate_axis}/{ident.max_rate_total}")
        self.link.window = min(self.link.window, ident.window)   # the board keeps that many replies
        self.identity = ident
        self.clock = ClockSync(ident.clock_hz)
        for _ in range(3):
            self.link.request("heartbeat")
        self.link.add_poller(self._heartbeat)
        self.state = "unconfigured"
        return ident

    def close(self) -> None:
        if self._job is not None and not self._job.finished:
            self._job.cancel()
        if self.link is not None:
            self.link.close()
        self.state = "closed"

    def __enter__(self):
        if self.state == "closed":
            self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def board_config(self) -> BoardConfig:
        """The configuration as the board runs it: step rates capped at the board's ``max_rate_axis``."""
        if self.identity is None:
            return self.config
        cap = float(self.identity.max_rate_axis)
        axes = tuple(a if a.max_step_rate_hz <= cap else replace(a, max_step_rate_hz=cap)
                     for a in self.config.axes)
        return replace(self.config, axes=axes)

    def _axis_fields(self, k, a) -> dict:
        return dict(axis=k, kind=a.kind_code, steps_per_rev=a.steps_per_rev,
                    transmission_micro=int(round(a.transmission * 1e6)), dir=a.dir_sign,
                    min_steps=a.min_steps, max_steps=a.max_steps,
                    max_rate_hz=int(math.floor(a.max_step_rate_hz)),
                    max_accel=int(math.floor(a.max_accel_steps_s2)))

    def configure(self) -> None:
        """Send the axis configuration and the watchdog timeout (checked against the board's rules first)."""
        if self.identity is None:
            raise LinkError("board is not open: call open() first")
        cfg = self.board_config
        fields = [self._axis_fields(k, a) for k, a in enumerate(cfg.axes)]
        for f in fields:                    # the board's range rules, so that the refusal names the field
            bad = P.configure_axis_refusal(f, self.identity.max_rate_axis)
            if bad is not None:
                raise ConfigError(f"axis {f['axis'] + 1} {_AXIS_FIELDS[bad[1]]}",
                                  _axis_refusal_reason(bad[1], f, self.identity))
        for f in fields:
            self._req("configure_axis", **f)
        self._req("configure_board", watchdog_ms=int(round(self.config.watchdog_s * 1000)))
        self.state = "inactive"

    def activate(self) -> None:
        """Energise the drivers (they stay energised through stops and faults)."""
        self._req("enable", axes=0b111)
        self.state = "active"

    enable = activate

    def deactivate(self) -> None:
        """Decelerate to rest, then de-energise the drivers (the arms are no longer held)."""
        self.stop()
        self._wait_rest()
        self._req("disable", axes=0b111)
        self.state = "inactive"

    def disable(self) -> None:
        self._req("disable", axes=0b111)
        self.state = "inactive"

    def reconnect(self, port: str | None = None, timeout_s: float = 5.0) -> BoardStatus:
        """Reopen the port after a dropped link, identify, and read the position back.

        Any latched fault (e.g. WATCHDOG) is reported in the returned status and
        left latched: call ``clear_fault()`` to resume.  The configuration is
        re-sent when the board lost it.
        """
        if port is not None:
            self.port = port
        if self.link is not None:
            self.link.close()
        deadline = time.monotonic() + timeout_s
        last = None
        while time.monotonic() < deadline:
            try:
                self.open()
                break
            except LinkError as exc:
                last = exc
                time.sleep(0.05)
        else:
            raise LinkError(f"could not reconnect to '{self.port}' within {timeout_s} s: {last}")
        st = self.status()
        if st.flags & Flag.CONFIGURED:
            self.state = "active" if all(st.enabled) else "inactive"
        return st

    # ------------------------------------------------------------ commands
    def _req(self, name, **fields):
        if self.link is None:
            raise LinkError("board is not open: call open() first")
        return self.link.request(name, **fields)

    def home(self, q=None, steps=None) -> BoardStatus:
        """Declare the current joint position: ``q`` (joint units; default the robot's home pose) or ``steps``."""
        if steps is None:
            if q is None:
                if self.robot is None:
                    raise HardwareError("home(): give q or steps (no robot description to take the home pose from)")
                from delta_core.kinematics import inverse_kinematics
                q = inverse_kinematics(self.robot, np.asarray(self.robot.home, float)).q
            steps = np.floor(self.config.to_steps(q) + 0.5).astype(np.int64)
        steps = [int(v) for v in steps]
        if len(steps) != P.N_AXES:
            raise ConfigError("home", f"needs {P.N_AXES} positions, got {len(steps)}")
        for k, (s, a) in enumerate(zip(steps, self.config.axes)):
            lo, hi = max(a.min_steps, -P.POS_MAX), min(a.max_steps, P.POS_MAX)
            if not lo <= s <= hi:       # a declared position outside the limits would disable them
                lim = lo if s < lo else hi
                raise JointLimitError("home position outside the axis limits", joint=k,
                                      value=s / a.steps_per_unit, limit=lim / a.steps_per_unit, unit=a.unit)
        for k, s in enumerate(steps):
            self._req("set_position", axis=k, position=int(s))
        return self.status()

    def status(self) -> BoardStatus:
        m = self._req("get_status")
        return self._status_from(m)

    def read(self) -> BoardStatus:
        """The last status (refreshed when older than 0.1 s or missing)."""
        if self._last_status is None or self._ack is None or time.monotonic() - self._ack["t"] > 0.1:
            return self.status()
        return self._last_status

    def stop(self) -> None:
        """Decelerate at the axis limits and drop the queue; drivers stay energised."""
        if self._job is not None and not self._job.finished:
            self._job._finish(error=HardwareError("trajectory stopped by stop()"))
        self._req("stop")

    def estop(self) -> None:
        """Stop pulsing at once and latch ESTOP; drivers stay energised."""
        if self._job is not None and not self._job.finished:
            self._job._finish(error=HardwareError("trajectory stopped by estop()"))
        self._req("estop")

    def clear_fault(self) -> BoardStatus:
        """Read the position back (required by the board), then clear the latched fault."""
        self._wait_rest()
        self.status()
        self._req("clear_fault")
        return self.status()

    def _wait_rest(self, timeout_s: float = 5.0) -> BoardStatus:
        end = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if not st.moving:
                return st
            if time.monotonic() > end:
                raise HardwareError(f"board still moving after {timeout_s} s")
            time.sleep(0.01)

    # ------------------------------------------------------------ motion
    def plan(self, traj: JointTrajectory, start_positions=None, time_scale: bool = False) -> Plan:
        """Check and encode a trajectory without sending it (raises the refusals)."""
        clock_hz = self.identity.clock_hz if self.identity else 10_000_000
        total = self.identity.max_rate_total if self.identity else None
        return plan(traj, self.board_config, clock_hz=clock_hz, start_positions=start_positions,
                    robot=self.robot, time_scale=time_scale, max_rate_total=total)

    def stream(self, traj: JointTrajectory, *, time_scale: bool = False) -> StreamJob:
        """Plan ``traj`` from the board's current position and start streaming it (non-blocking)."""
        if self._job is not None and not self._job.finished:
            raise HardwareError("a trajectory is already streaming: wait() for it or cancel() it")
        st = self.status()
        if st.faulted:
            raise BoardFaultError(P.Fault[st.fault].value, st.fault, st.fault_axis, st.positions_steps)
        if st.moving:
            raise HardwareError("board is still moving")
        if not all(st.enabled):
            raise HardwareError("drivers are not enabled: call activate() first")
        pl = self.plan(traj, start_positions=st.positions_steps, time_scale=time_scale)
        start = self.clock.board_tick(time.monotonic()) + int(self.start_delay_s * self.identity.clock_hz)
        self._req("move_start", clock=start % P.CLOCK_MOD)     # the board unwraps it near its now
        job = StreamJob(self, pl, start, self.horizon_s, self.urgent_s)
        self._job = job
        self.link.add_poller(job.poll)
        return job

    def run(self, traj: JointTrajectory, *, time_scale: bool = False, timeout_s: float | None = None) -> RunReport:
        job = self.stream(traj, time_scale=time_scale)
        limit = timeout_s if timeout_s is not None else traj.duration * 2 + 5.0
        return job.wait(limit)

    def move_to(self, q, duration_s: float, *, time_scale: bool = False) -> RunReport:
        return self.run(self._move(q, duration_s), time_scale=time_scale)

    def write(self, q, duration_s: float) -> StreamJob:
        """ros2_control-style write(): go to joint positions ``q`` in ``duration_s`` (rest to rest)."""
        return self.stream(self._move(q, duration_s))

    def _move(self, q, duration_s):
        st = self.status()
        q0 = self.config.to_joint(st.positions_steps)
        return JointTrajectory.min_jerk(q0, np.asarray(q, dtype=float), duration_s)

    # ------------------------------------------------------------ state
    @property
    def positions_steps(self) -> tuple:
        return self.read().positions_steps

    @property
    def positions(self) -> tuple:
        return self.read().positions

    def diagnostics(self) -> dict:
        """Counters of both ends: bytes, retransmissions, rejected bytes, duplicates."""
        ln = self.link
        st = self._last_status
        return dict(port=self.port, state=self.state,
                    tx_bytes=ln.tx_bytes if ln else 0, rx_bytes=ln.rx_bytes if ln else 0,
                    frames_sent=ln.frames_sent if ln else 0, retransmits=ln.retransmits if ln else 0,
                    naks=ln.naks if ln else 0, rejected_bytes=ln.decoder.rejected_bytes if ln else 0,
                    bad_messages=ln.bad_messages if ln else 0,
                    board_rx_rejected_bytes=st.board_rx_rejected_bytes if st else None,
                    board_rx_duplicates=st.board_rx_duplicates if st else None,
                    board_tx_resent=st.board_tx_resent if st else None)

    # ------------------------------------------------------------ I/O-thread hooks
    def _on_reply(self, now: float, msg) -> None:
        if msg.name in ("ack", "status"):
            f = msg.fields
            tick = self.clock.add(now, f["clock"]) if self.clock is not None else f["clock"]
            self._ack = dict(t=now, tick=tick, fault=f["fault"], flags=f["flags"],
                             done=(f["done1"], f["done2"], f["done3"]))

    def _heartbeat(self, now: float) -> None:
        ln = self.link
        if now - ln.last_tx_time >= self.heartbeat_s and ln.free_window() > 0 and ln.lost is None:
            try:
                ln.submit("heartbeat")
            except LinkError:
                pass

    def _status_from(self, m) -> BoardStatus:
        f = m.fields
        steps = (f["pos1"], f["pos2"], f["pos3"])
        try:
            fault = Fault(f["fault"]).name
        except ValueError:
            fault = f"CODE_{f['fault']}"
        st = BoardStatus(
            clock=f["clock"], flags=f["flags"], fault=fault,
            fault_axis=f["fault_axis"] if f["fault_axis"] >= 0 else None,
            enabled=tuple(bool(f["enabled"] >> k & 1) for k in range(3)),
            positions_steps=steps, positions=tuple(float(v) for v in self.config.to_joint(steps)),
            queue_depth=(f["depth1"], f["depth2"], f["depth3"]),
            steps_executed=(f["exec1"], f["exec2"], f["exec3"]),
            segments_done=(f["done1"], f["done2"], f["done3"]),
            board_rx_rejected_bytes=f["rx_rejected"], board_rx_duplicates=f["rx_duplicates"],
            board_tx_resent=f["tx_resent"], watchdog_ms=f["watchdog_ms"])
        self._last_status = st
        return st


_AXIS_FIELDS = ("axis", "kind", "steps_per_rev", "transmission", "dir_sign", "min_steps", "max_steps",
                "max_step_rate_hz", "max_accel_steps_s2")


def _axis_refusal_reason(i: int, f: dict, ident: Identity) -> str:
    """Why the board would refuse field ``i`` of a configure_axis (PROTOCOL.md §5a)."""
    if i == 7:
        return f"{f['max_rate_hz']} steps/s is outside [1, {ident.max_rate_axis}] (the board's max_rate_axis)"
    if i == 8:
        stop = f["max_rate_hz"] / max(f["max_accel"], 1)
        return (f"{f['max_accel']} steps/s² cannot stop the axis from {f['max_rate_hz']} steps/s within "
                f"{P.STOP_TIME_MAX_S} s (it would take {stop:.3g} s); raise it to at least "
                f"{math.ceil(f['max_rate_hz'] / P.STOP_TIME_MAX_S)}")
    if i in (5, 6):
        return (f"step limits {f['min_steps']}..{f['max_steps']} must be ordered and within "
                f"±{P.POS_MAX} (int32 on the board)")
    names = {2: f"must be in [1, {P.MAX_STEPS_PER_REV}]", 3: f"must give 1..{P.U32_MAX} micro-units"}
    return names.get(i, "out of the board's range")
