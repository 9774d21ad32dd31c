"""``delta-hw``: the PC <-> Main board link from the command line.

    delta-hw emulate [--robot NAME] [--byte-error-rate P] [--drop-rate P] --json
    delta-hw emulate --firmware [ELF] [--robot NAME] [--byte-error-rate P] [--drop-rate P] --json
    delta-hw info    --port DEV [--json]
    delta-hw status  --port DEV [--robot NAME] [--json]
    delta-hw home    --port DEV --robot NAME [--joints Q1 Q2 Q3] [--json]
    delta-hw move    --port DEV --joints Q1 Q2 Q3 --time S [--robot NAME] [--time-scale] [--json]
    delta-hw run     --port DEV --robot NAME --trajectory JOINT.csv [--time-scale] [--json]
    delta-hw clear   --port DEV [--json]

Errors: exit status 2 and one line on stderr, no traceback.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import warnings

import numpy as np

from delta_core.cli.common import finite as _finite
from delta_core.cli.common import positive as _pos
from delta_core.errors import DeltaError

MIN_BAUD, MAX_BAUD = 300, 4_000_000     # what a USB serial adapter can be asked for
MAX_MOVE_S = 3600.0                     # one move or run; longer ones are a typo (and unbounded work)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2
        sys.stderr.write(f"delta-hw: error: {message}\n")
        raise SystemExit(2)


def _prob(s):
    v = _finite(s)
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"{v} is not a probability in [0, 1)")
    return v


def _baud(s):
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{s}' is not a whole number of baud") from None
    if not MIN_BAUD <= v <= MAX_BAUD:
        raise argparse.ArgumentTypeError(f"{v} is outside {MIN_BAUD}..{MAX_BAUD} baud")
    return v


def _move_time(s):
    v = _pos(s)
    if v > MAX_MOVE_S:
        raise argparse.ArgumentTypeError(f"{v:g} s is longer than the limit of {MAX_MOVE_S:g} s for one move")
    return v


def _latency_ms(s):
    v = _finite(s)
    if not 0.0 <= v <= 10_000.0:
        raise argparse.ArgumentTypeError(f"{v:g} ms is outside 0..10000 ms")
    return v


def _seed(s):
    try:
        v = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{s}' is not a whole number") from None
    if not 0 <= v < 2 ** 63:
        raise argparse.ArgumentTypeError(f"{v} is outside 0..2^63-1")
    return v


def build_parser():
    p = _Parser(prog="delta-hw", description="PC <-> Main board link: emulator, status, motion")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    e = sub.add_parser("emulate", help="run a board emulator on a pseudo-terminal until interrupted")
    e.add_argument("--robot", default=None, help="preset or YAML: start at its home pose, torque model")
    e.add_argument("--byte-error-rate", type=_prob, default=0.0, help="probability a byte is corrupted")
    e.add_argument("--drop-rate", type=_prob, default=0.0, help="probability a byte is dropped")
    e.add_argument("--latency-ms", type=_latency_ms, default=0.0, help="extra latency of the replies (0..10000)")
    e.add_argument("--drop-steps-over-torque", action="store_true",
                   help="motors skip pulses where the demanded torque exceeds the budget (needs --robot)")
    e.add_argument("--seed", type=_seed, default=0)
    e.add_argument("--verbose", action="store_true", help="report faults on stderr")
    e.add_argument("--json", action="store_true")
    e.add_argument("--firmware", nargs="?", const="", default=None, metavar="ELF",
                   help="run the ATmega2560 firmware in simavr instead of the Python emulator "
                        "(default ELF: hardware/firmware/build/firmware.elf, built when missing)")

    def port(sp):
        sp.add_argument("--port", required=True, help="serial device or the emulator's /dev/pts/N")
        sp.add_argument("--baud", type=_baud, default=115200)
        sp.add_argument("--json", action="store_true")

    port(sub.add_parser("info", help="identify the board"))
    s = sub.add_parser("status", help="positions, queue depth, faults, link counters")
    port(s)
    s.add_argument("--robot", default=None, help="to report positions in joint units too")
    h = sub.add_parser("home", help="declare the current position (default: the robot's home pose)")
    port(h)
    h.add_argument("--robot", default="3rus")
    h.add_argument("--joints", nargs=3, type=_finite, metavar=("Q1", "Q2", "Q3"))
    c = sub.add_parser("clear", help="read the position back and clear a latched fault")
    port(c)
    m = sub.add_parser("move", help="rest-to-rest move to joint positions")
    port(m)
    m.add_argument("--robot", default="3rus")
    m.add_argument("--joints", nargs=3, type=_finite, required=True, metavar=("Q1", "Q2", "Q3"))
    m.add_argument("--time", type=_move_time, required=True, help=f"move time in s (at most {MAX_MOVE_S:g})")
    m.add_argument("--time-scale", action="store_true", help="slow down (with a warning) instead of refusing")
    r = sub.add_parser("run", help="stream a joint trajectory CSV (t,q1,q2,q3[,dq..,ddq..])")
    port(r)
    r.add_argument("--robot", required=True)
    r.add_argument("--trajectory", required=True)
    r.add_argument("--time-scale", action="store_true", help="slow down (with a warning) instead of refusing")
    for sp in (m, r):
        sp.add_argument("--max-step-rate", type=_pos, default=None, help="override the axes' max step rate (Hz)")
        sp.add_argument("--watchdog", type=_pos, default=0.15, help="board watchdog timeout in s")
    return p


def _out(args, data: dict, text: str) -> None:
    if args.json:
        print(json.dumps(data, default=_jsonable), flush=True)
    else:
        print(text, flush=True)


def _jsonable(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _robot(name):
    from delta_core.robot import load_robot
    return load_robot(name)


def _board(args, robot=None, **axis_overrides):
    from hardware.axis import BoardConfig
    from hardware.board import Board
    if robot is not None:
        cfg = BoardConfig.from_description(robot, watchdog_s=getattr(args, "watchdog", 0.15), **axis_overrides)
    else:
        cfg = BoardConfig()
    b = Board(args.port, cfg, robot=robot, baudrate=args.baud)
    b.open()
    return b


def _status_dict(b, st) -> dict:
    d = b.diagnostics()
    return dict(positions_steps=list(st.positions_steps),
                positions=list(st.positions) if b.robot is not None else None,
                queue_depth=list(st.queue_depth),
                faults=[] if st.fault == "NONE" else [st.fault],
                fault_axis=None if st.fault_axis is None else st.fault_axis + 1,
                moving=st.moving, enabled=list(st.enabled),
                steps_executed=list(st.steps_executed),
                retransmits=st.board_rx_duplicates, rejected_bytes=st.board_rx_rejected_bytes,
                board_tx_resent=st.board_tx_resent,
                host_retransmits=d["retransmits"], host_rejected_bytes=d["rejected_bytes"],
                watchdog_ms=st.watchdog_ms)


def _home_steps(robot):
    from delta_core.kinematics import inverse_kinematics
    from hardware.axis import BoardConfig
    q = inverse_kinematics(robot, np.asarray(robot.home, float)).q
    return np.floor(BoardConfig.from_description(robot).to_steps(q) + 0.5).astype(int).tolist()


def _emulate_firmware(args):
    """The firmware in simavr on a pty; with --robot its axes start at the robot's home pose."""
    from hardware import firmware_sim as fs
    if args.drop_steps_over_torque or args.latency_ms:
        raise DeltaError("--drop-steps-over-torque and --latency-ms are Python-emulator options "
                         "(the firmware board has no motor model)")
    robot = _robot(args.robot) if args.robot is not None else None
    if fs.missing_tools():
        raise fs.FirmwareSimError(fs.toolchain_message())
    from pathlib import Path
    elf = None
    if args.firmware:
        elf = Path(args.firmware)
        if not elf.is_file():
            raise fs.FirmwareSimError(f"firmware ELF '{elf}' does not exist")
    sim = fs.FirmwareSim(elf, error_rate=args.byte_error_rate, drop_rate=args.drop_rate, seed=args.seed)
    port = sim.start()
    try:
        if robot is not None:       # as the Python emulator: the axes start at the home pose
            _declare_positions(port, _home_steps(robot))
        _out(args, {"port": port, "firmware": str(sim.elf)},
             f"firmware board ({sim.elf}) on {port} (Ctrl-C to stop)")

        def _term(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, _term)
        try:
            code = fs.wait_forever(sim)
        except KeyboardInterrupt:
            code = 0
        if code not in (0, None):
            raise fs.FirmwareSimError(f"the firmware simulation exited with status {code}: "
                                      f"{' '.join(sim.stderr.split())[-300:]}")
    finally:
        sim.cleanup()
    return 0


def _declare_positions(port, steps):
    """set_position on each axis of a freshly booted (unconfigured) board, then let go of the port."""
    from hardware.axis import BoardConfig
    from hardware.board import Board
    b = Board(port, BoardConfig())
    b.open()
    try:
        b.home(steps=steps)
    finally:
        b.close()


def cmd_emulate(args):
    if args.firmware is not None:
        return _emulate_firmware(args)
    from hardware.emulator import Emulator, run_forever
    robot = initial = None
    if args.robot is not None:
        from delta_core.kinematics import inverse_kinematics
        from hardware.axis import BoardConfig
        robot = _robot(args.robot)
        q = inverse_kinematics(robot, np.asarray(robot.home, float)).q
        initial = np.floor(BoardConfig.from_description(robot).to_steps(q) + 0.5).astype(int).tolist()
    if args.drop_steps_over_torque and robot is None:
        raise DeltaError("--drop-steps-over-torque needs --robot")
    emu = Emulator(byte_error_rate=args.byte_error_rate, drop_rate=args.drop_rate,
                   reply_latency_s=args.latency_ms / 1000.0, seed=args.seed,
                   initial_positions=initial or (0, 0, 0), robot=robot,
                   drop_steps_over_torque=args.drop_steps_over_torque, verbose=args.verbose)
    port = emu.open()
    _out(args, {"port": port}, f"emulator on {port} (Ctrl-C to stop)")

    def _term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _term)
    try:
        run_forever(emu)
    except KeyboardInterrupt:
        pass
    return 0


def cmd_info(args):
    b = _board(args)
    try:
        i = b.identity
        data = dict(port=args.port, protocol_version=i.version, axes=i.axes, capabilities=i.capabilities,
                    clock_hz=i.clock_hz, queue_capacity=i.queue_capacity, frac_bits=i.frac_bits,
                    max_rate_axis=i.max_rate_axis, max_rate_total=i.max_rate_total, window=i.window,
                    firmware=i.firmware)
        _out(args, data, f"{i.firmware} on {args.port}: protocol {i.version}, {i.axes} axes, "
                         f"clock {i.clock_hz} Hz, queue {i.queue_capacity} segments/axis, "
                         f"max {i.max_rate_axis} steps/s per axis and {i.max_rate_total} in total, "
                         f"window {i.window} frames")
    finally:
        b.close()
    return 0


def cmd_status(args):
    robot = _robot(args.robot) if args.robot else None
    b = _board(args, robot)
    try:
        st = b.status()
        data = _status_dict(b, st)
        _out(args, data, f"positions {list(st.positions_steps)} steps, queue {list(st.queue_depth)}, "
                         f"fault {st.fault}, moving {st.moving}")
    finally:
        b.close()
    return 0


def cmd_home(args):
    robot = _robot(args.robot)
    b = _board(args, robot)
    try:
        b.configure()
        st = b.home(q=args.joints)
        _out(args, _status_dict(b, st), f"position set to {list(st.positions_steps)} steps")
    finally:
        b.close()
    return 0


def cmd_clear(args):
    b = _board(args)
    try:
        st = b.clear_fault()
        _out(args, _status_dict(b, st), f"fault cleared; positions {list(st.positions_steps)} steps")
    finally:
        b.close()
    return 0


def _overrides(args):
    return {} if args.max_step_rate is None else {"max_step_rate_hz": args.max_step_rate}


def _motion(args, traj_fn):
    from hardware.planner import TimeScaledWarning
    robot = _robot(args.robot)
    b = _board(args, robot, **_overrides(args))
    try:
        b.configure()
        b.activate()
        traj = traj_fn(b)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", TimeScaledWarning)
            rep = b.run(traj, time_scale=args.time_scale)
        for w in caught:
            sys.stderr.write(f"delta-hw: warning: {w.message}\n")
        data = rep.to_dict()
        _out(args, data, f"done: {list(rep.steps_executed)} steps executed of {list(rep.steps_commanded)} "
                         f"commanded, max step-time error {rep.max_step_time_error_us:.1f} µs early, "
                         f"link {100 * rep.link_utilisation:.1f}% of {args.baud} baud, "
                         f"{rep.retransmits} retransmits")
    finally:
        b.close()
    return 0


def cmd_move(args):
    from hardware.joint_trajectory import JointTrajectory

    def traj(b):
        st = b.status()
        q0 = b.config.to_joint(st.positions_steps)
        return JointTrajectory.min_jerk(q0, np.asarray(args.joints, float), args.time)
    return _motion(args, traj)


def cmd_run(args):
    from hardware.joint_trajectory import JointTrajectory
    traj = JointTrajectory.from_csv(args.trajectory)
    span = float(traj.t[-1] - traj.t[0])
    if not span <= MAX_MOVE_S:      # bounded planning work and memory, refused before the port opens
        raise DeltaError(f"{args.trajectory}: lasts {span:.6g} s, longer than the limit of {MAX_MOVE_S:g} s "
                         "for one run (split it)")

    def checked(b):
        from hardware.ramps import jumps
        for j in jumps(traj, b.config):     # sent as it is: say what the motors are asked to do
            sys.stderr.write(f"delta-hw: warning: {j}, a jump from or to rest that a stepper does not "
                             "follow (hardware.ramps.with_ramps adds a run-up and a ramp-out)\n")
        return traj
    return _motion(args, checked)


COMMANDS = dict(emulate=cmd_emulate, info=cmd_info, status=cmd_status, home=cmd_home, clear=cmd_clear,
                move=cmd_move, run=cmd_run)


def _fail(text: str, status: int = 2) -> int:
    sys.stderr.write(f"delta-hw: {' '.join(str(text).split())}\n")
    return status


def main(argv=None) -> int:
    """Every error a user can cause: exit 2 and one line; a bug: exit 1 and one line."""
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.cmd](args)
    except DeltaError as exc:
        return _fail(f"error: {exc}")
    except OSError as exc:      # a port that cannot be opened, a file that cannot be read
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        return _fail(f"error: cannot access{where}: {exc.strerror or exc}")
    except MemoryError:
        return _fail("error: not enough memory for this request (a shorter move or trajectory)")
    except (OverflowError, UnicodeError) as exc:
        what = "a number is too large" if isinstance(exc, OverflowError) else "text cannot be decoded"
        return _fail(f"error: {what} ({type(exc).__name__})")
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 -- a bug: still one line
        return _fail(f"internal error: {type(exc).__name__}: {exc}", 1)


if __name__ == "__main__":
    raise SystemExit(main())
