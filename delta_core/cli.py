"""``delta-core``: the numeric core from the command line (a contract: names and columns are kept).

Subcommands
-----------
``presets``           the shipped robot descriptions.
``ik``                closed-form inverse kinematics of one platform point.
``fk``                forward kinematics of one joint vector.
``trajectory``        sample a platform path (reference, circle, helix, line,
                      p2p, pick-and-place) into a CSV file.
``inverse-dynamics``  τ along a CSV trajectory with model 1 or 2, written as
                      CSV (t,x,y,z,q1..3,dq1..3,ddq1..3,tau1..3) at full
                      precision, with a summary and an optional PNG.
``simulate``          one closed-loop run (controller at a rate, zero-order
                      hold, model-1 plant), CSV + JSON summary + PNG.
``compare-controllers`` the 16 cases of Bảng 4.1/4.3 with tables and PNGs.

``--robot`` takes a preset name or a YAML/TOML description file.  Every error
a user can cause (bad robot file, unreachable point, bad CSV, bad arguments)
ends with exit status 2 and one line on stderr, never a traceback; an
unexpected internal error ends with status 1, also on one line (set
``DELTA_CORE_DEBUG=1`` to see its traceback).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DeltaError, InputError, KinematicsError, check_finite

PROG = "delta-core"
EXIT_USAGE = 2          # user errors: bad input of any kind
EXIT_INTERNAL = 1       # a bug: reported on one line all the same
PROGRESS_MIN_SAMPLES = 50_000   # below this the work takes well under a second
BIG_FILE_BYTES = 10_000_000
# Inverse dynamics runs in chunks: bounded memory, and (measured) 5000-sample
# chunks are as fast as one big batch or faster (cache-sized temporaries).
CHUNK_SAMPLES = 5_000
WRITE_CHUNK_ROWS = 20_000
PATHS = ("reference", "circle", "helix", "line", "p2p", "pick-and-place")


class UsageError(Exception):
    """Bad command-line arguments (argparse's own errors end up here)."""

    def __init__(self, message: str, prog: str | None = None):
        super().__init__(message)
        self.prog = prog


class _Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing the usage block and exiting.

    The contract is one line on stderr; ``main`` prints it.
    """

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')", self.prog)


# ----------------------------------------------------------------------------- helpers


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def _model(text: str) -> int:
    if text not in ("1", "2"):
        raise argparse.ArgumentTypeError(f"must be 1 (rigid rods) or 2 (point masses), got {text!r}")
    return int(text)


def _effort_unit(desc) -> str:
    return desc.effort_unit


def _coordinate_names(desc) -> list[str]:
    """Names of the 12 model-1 coordinates in SPEC order."""
    return [*desc.joint_names, *desc.kinematics.PASSIVE_NAMES, "x", "y", "z"]


def _fmt_point(p) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in p) + ")"


def _load(args):
    from .robot import load_robot

    return load_robot(args.robot)


class Progress:
    """A progress line on stderr for long work (silent for small jobs).

    On a terminal the line is rewritten in place; otherwise one line per
    ~10 % so that logs stay short.
    """

    def __init__(self, label: str, total: int, stream=None, min_total: int = PROGRESS_MIN_SAMPLES):
        self.label, self.total = label, int(total)
        self.stream = sys.stderr if stream is None else stream
        self.active = self.total >= min_total
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_pct = -100
        self._t0 = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.active:
            return
        pct = int(100 * done / max(self.total, 1))
        if self.tty or pct - self._last_pct >= 10 or done >= self.total:
            end = "\r" if self.tty and done < self.total else "\n"
            el = time.perf_counter() - self._t0
            self.stream.write(f"{PROG}: {self.label}: {pct:3d}% ({done}/{self.total} samples, {el:.1f} s){end}")
            self.stream.flush()
            self._last_pct = pct


# ----------------------------------------------------------------------------- presets


def _key_dimensions(desc) -> str:
    return desc.kinematics.key_dimensions(desc)


def cmd_presets(args) -> int:
    from .robot import load_robot, preset_names

    descs = [load_robot(n) for n in preset_names()]
    if args.json:
        out = [dict(name=d.name, family=d.family, key_dimensions=_key_dimensions(d), notes=d.notes,
                    L1=d.L1, L2=d.L2, R=d.R, r=d.r, alpha=list(d.alpha), m1=d.m1, m2=d.m2, mp=d.mp,
                    joint_names=list(d.joint_names), joint_unit=d.joint_unit,
                    joint_limits=list(d.joint_limits), home=list(d.home)) for d in descs]
        print(json.dumps(out, indent=2, ensure_ascii=False))
        return 0
    rows = [("name", "family", "key dimensions", "notes")]
    rows += [(d.name, d.family, _key_dimensions(d), d.notes) for d in descs]
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    for k, r in enumerate(rows):
        print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}")
        if k == 0:
            print(f"{'-' * w[0]}  {'-' * w[1]}  {'-' * w[2]}  {'-' * 5}")
    return 0


# ----------------------------------------------------------------------------- ik / fk


def cmd_ik(args) -> int:
    from .kinematics import inverse_kinematics

    desc = _load(args)
    P = np.array(args.point, dtype=float)
    ik = inverse_kinematics(desc, P)
    names = _coordinate_names(desc)
    out = dict(robot=desc.name, family=desc.family, point=P.tolist(),
               q_a=ik.q.tolist(), joint_names=list(desc.joint_names), joint_unit=desc.joint_unit,
               s=ik.s.tolist(), s_names=names, residual=float(ik.residual),
               cond_active=ik.cond_active.tolist(), cond_passive=float(ik.cond_passive))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{desc.name} ({desc.family}): inverse kinematics of P = {_fmt_point(P)} m")
    print(f"{'joint':<8} {'q_a [' + desc.joint_unit + ']':>22} {'cond_active':>12}")
    for i, n in enumerate(desc.joint_names):
        print(f"{n:<8} {ik.q[i]:>22.15g} {ik.cond_active[i]:>12.4g}")
    print("passive coordinates [rad]:")
    for n, v in zip(names[3:9], ik.s[3:9]):
        print(f"  {n:<8} {v:>22.15g}")
    print(f"constraint residual max|f| = {ik.residual:.3g}, cond_passive = {ik.cond_passive:.4g} "
          f"(limits: active {desc.max_cond_active:g}, passive {desc.max_cond_passive:g})")
    return 0


def cmd_fk(args) -> int:
    from .kinematics import conditioning, forward_kinematics, rod_vectors

    desc = _load(args)
    q = np.array(args.joints, dtype=float)
    P = forward_kinematics(desc, q)
    w = rod_vectors(desc, q[None], P[None])[0]
    residual = float(np.abs(np.linalg.norm(w, axis=-1) - desc.L2).max())
    act, pas = conditioning(desc, q[None], P[None])
    out = dict(robot=desc.name, family=desc.family, joints=q.tolist(), joint_names=list(desc.joint_names),
               joint_unit=desc.joint_unit, point=P.tolist(), residual=residual,
               cond_active=act[0].tolist(), cond_passive=float(pas[0]))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{desc.name} ({desc.family}): forward kinematics of "
          f"{', '.join(f'{n} = {v:.6g}' for n, v in zip(desc.joint_names, q))} [{desc.joint_unit}]")
    for n, v in zip("xyz", P):
        print(f"  {n} = {v:>22.15g} m")
    print(f"rod-length residual max||D-B| - L2| = {residual:.3g} m, cond_active max = {act[0].max():.4g}, "
          f"cond_passive = {pas[0]:.4g}")
    return 0


# ----------------------------------------------------------------------------- trajectory


def _require(args, name, path_kind):
    v = getattr(args, name)
    if v is None:
        flag = _FLAG.get(name, "--" + name)
        raise UsageError(f"--path {path_kind} needs {flag}")
    return v


# Which path options each --path kind reads; any other one given is refused
# (a --radius silently ignored by --path line is a mistake worth reporting).
PATH_OPTIONS = {
    "reference": {"period"},
    "circle": {"center", "radius", "period"},
    "helix": {"center", "radius", "period", "pitch"},
    "line": {"p_from", "p_to"},
    "p2p": {"p_from", "p_to", "vmax", "amax"},
    "pick-and-place": {"vmax", "amax"},
}
_FLAG = {"p_from": "--from", "p_to": "--to"}


def _make_path(desc, args):
    """The path object and its natural duration (None when it has none)."""
    from . import trajectory as tr

    kind = args.path
    for opt in ("center", "radius", "pitch", "p_from", "p_to", "vmax", "amax", "period"):
        if getattr(args, opt) is not None and opt not in PATH_OPTIONS[kind]:
            raise UsageError(f"{_FLAG.get(opt, '--' + opt)} does not apply to --path {kind}")
    spec = dict(kind=kind, center=args.center, start=args.p_from, period=args.period)
    if kind in ("circle", "helix"):
        spec.update(radius=_require(args, "radius", kind), period=_require(args, "period", kind))
        if kind == "helix":
            spec["pitch"] = _require(args, "pitch", kind)
    elif kind in ("line", "p2p"):
        spec["end"] = _require(args, "p_to", kind)
        if kind == "line":
            spec["duration"] = _require(args, "duration", kind)
        else:
            spec.update(v_max=_require(args, "vmax", kind), a_max=_require(args, "amax", kind))
    elif kind == "pick-and-place":
        spec.update(v_max=args.vmax, a_max=args.amax)
    path = tr.make_path(desc, spec)     # the one factory (the ROS trajectory generator uses it too)
    return path, tr.default_duration(path)


def cmd_trajectory(args) -> int:
    from . import trajectory as tr
    from .kinematics import check_pose

    desc = _load(args)
    path, natural = _make_path(desc, args)
    duration = args.duration if args.duration is not None else natural
    if duration is None:
        raise UsageError(f"--path {args.path} has no natural duration: give --duration")
    traj = tr.sample(path, duration, args.rate)
    # refuse a path the robot cannot follow now, not later in inverse dynamics
    try:
        check_pose(desc, traj.P, sample_offset=0)
    except KinematicsError as exc:
        raise _with_time(exc, traj.t, f"{args.path} path") from None
    n = len(traj.t)
    if n >= PROGRESS_MIN_SAMPLES:
        _note(f"writing {n} samples to {args.out} ...")
    tr.write_csv(traj, args.out)
    print(f"{desc.name}: {args.path} path, {n} samples at {args.rate:g} Hz, "
          f"t = {traj.t[0]:g} .. {traj.t[-1]:g} s -> {args.out}")
    if args.plot:
        from .plots import plot_path

        plot_path(traj.P, args.plot, desc=desc, title=f"{desc.name}: {args.path} path ({args.out})")
        print(f"plot -> {args.plot}")
    return 0


# ----------------------------------------------------------------------------- inverse dynamics


def id_columns(multipliers_count: int = 0) -> list[str]:
    """Columns of the inverse-dynamics CSV (contract), plus lam1..lamK with --multipliers."""
    cols = ["t", "x", "y", "z"]
    for pre in ("q", "dq", "ddq", "tau"):
        cols += [f"{pre}{i}" for i in (1, 2, 3)]
    return cols + [f"lam{k + 1}" for k in range(multipliers_count)]


def _with_time(exc: KinematicsError, t, source: str) -> KinematicsError:
    """The same error, saying which file and at what time t the bad sample lies."""
    if exc.sample is None or not 0 <= exc.sample < len(t):
        return exc
    return type(exc)(f"{exc.reason} ({source}, t = {t[exc.sample]:.9g} s)", exc.sample, exc.point, exc.leg)


def _with_offset(exc: KinematicsError, offset: int) -> KinematicsError:
    """The same error with its sample index made global (chunks count from 0)."""
    if exc.sample is None or offset == 0:
        return exc
    return type(exc)(exc.reason, exc.sample + offset, exc.point, exc.leg)


def run_inverse_dynamics(desc, traj, model: int, multipliers: bool = False, progress: Progress | None = None):
    """Inverse dynamics of a whole trajectory in bounded-memory chunks.

    Returns (tau (N, 3), q, dq, ddq (N, 3) each, lam (N, m) or None, residual (N,)).
    """
    from .dynamics import inverse_dynamics

    N = len(traj.t)
    for name, a in (("trajectory position", traj.P), ("trajectory velocity", traj.dP),
                    ("trajectory acceleration", traj.ddP)):
        check_finite(name, np.reshape(a, (N, 3)))
    tau, q, dq, ddq, res, lam = (np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3)),
                                 np.empty((N, 3)), np.empty(N), None)
    for a in range(0, N, CHUNK_SAMPLES):
        b = min(a + CHUNK_SAMPLES, N)
        try:
            r = inverse_dynamics(desc, traj.P[a:b], traj.dP[a:b], traj.ddP[a:b], model=model,
                                 multipliers=multipliers)
        except KinematicsError as exc:
            raise _with_offset(exc, a) from None
        tau[a:b], q[a:b], dq[a:b], ddq[a:b], res[a:b] = r.tau, r.ik.q, r.ik.dq, r.ik.ddq, r.ik.residual
        if multipliers:
            if lam is None:
                lam = np.empty((N, r.lam.shape[1]))
            lam[a:b] = r.lam
        if progress is not None:
            progress.update(b)
    return tau, q, dq, ddq, lam, res


def write_columns(path, columns, data, progress: Progress | None = None) -> None:
    """CSV with a header and every float at full precision (%.17g, SPEC §9).

    Written to a temporary file and renamed, so a failed run leaves no
    half-written output behind.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    try:
        with open(tmp, "w", newline="") as fh:
            fh.write(",".join(columns) + "\n")
            for a in range(0, len(data), WRITE_CHUNK_ROWS):
                np.savetxt(fh, data[a:a + WRITE_CHUNK_ROWS], fmt="%.17g", delimiter=",")
                if progress is not None:
                    progress.update(min(a + WRITE_CHUNK_ROWS, len(data)))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@dataclass(frozen=True)
class _Efforts:
    """The whole trajectory's efforts in the shape plots read (model, tau)."""

    model: int
    tau: np.ndarray


def _note(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def read_trajectory(path):
    """The trajectory module's CSV reader; any content error names the file."""
    from .trajectory import read_csv

    try:
        size = os.path.getsize(path)
    except OSError:
        size = 0
    if size > BIG_FILE_BYTES:  # ~50 000 rows: parsing takes a noticeable moment
        _note(f"reading {path} ({size / 1e6:.1f} MB) ...")
    try:
        return read_csv(path)
    except OSError:
        raise
    except (ValueError, KeyError, IndexError) as exc:
        msg = _one_line(exc)
        if isinstance(exc, DeltaError) and str(path) in msg:
            raise
        raise InputError(str(path), msg if isinstance(exc, DeltaError)
                         else f"cannot be read as a trajectory CSV: {msg}") from None


def cmd_inverse_dynamics(args) -> int:
    desc = _load(args)
    traj = read_trajectory(args.trajectory)
    N = len(traj.t)
    if N == 0:
        raise InputError(str(args.trajectory), "holds no samples")
    try:
        tau, q, dq, ddq, lam, res = run_inverse_dynamics(
            desc, traj, args.model, args.multipliers, Progress("inverse dynamics", N))
    except KinematicsError as exc:
        raise _with_time(exc, traj.t, str(args.trajectory)) from None
    parts = [np.reshape(traj.t, (N, 1)), traj.P, q, dq, ddq, tau] + ([lam] if lam is not None else [])
    data = np.hstack(parts)
    cols = id_columns(0 if lam is None else lam.shape[1])
    write_columns(args.out, cols, data, Progress("writing CSV", N))

    unit = _effort_unit(desc)
    name = "rigid rods" if args.model == 1 else "point masses"
    print(f"{desc.name} ({desc.family}), model {args.model} ({name}): {N} samples, "
          f"t = {traj.t[0]:.6g} .. {traj.t[-1]:.6g} s")
    print(f"{'joint':<8} {'max|tau| [' + unit + ']':>18} {'dtau [' + unit + ']':>16}   (dtau = max tau - min tau)")
    mx, sp = np.abs(tau).max(axis=0), tau.max(axis=0) - tau.min(axis=0)
    for i, n in enumerate(desc.joint_names):
        print(f"{n:<8} {mx[i]:>18.6g} {sp[i]:>16.6g}")
    print(f"max constraint residual {res.max():.3g}; {len(cols)} columns -> {args.out}")
    if args.plot:
        from .plots import plot_torques

        plot_torques(_Efforts(args.model, tau), traj.t, args.plot, desc=desc,
                     title=f"{desc.name}: model {args.model} ({name}), {Path(args.trajectory).name}")
        print(f"plot -> {args.plot}")
    return 0


# ----------------------------------------------------------------------------- closed loop

RUN_COLUMNS = ["t", "q1", "q2", "q3", "dq1", "dq2", "dq3", "qd1", "qd2", "qd3", "dqd1", "dqd2", "dqd3",
               "x", "y", "z", "xd", "yd", "zd", "tau1", "tau2", "tau3"]
SUMMARY_KEYS = ("max_joint_error", "rms_joint_error", "max_platform_error", "rms_platform_error",
                "final_platform_error", "max_abs_torque", "max_constraint_residual", "wall_time")


class _Bar:
    """A progress bar on stderr for closed-loop runs (fraction 0..1)."""

    def __init__(self, label):
        self.label, self.tty, self._last = label, sys.stderr.isatty(), -1

    def __call__(self, frac):
        pct = int(100 * frac)
        if pct == self._last or (not self.tty and pct % 25 and pct < 100):
            return
        self._last = pct
        n = pct * 30 // 100
        end = "\r" if self.tty and pct < 100 else "\n"
        sys.stderr.write(f"{PROG}: {self.label} [{'#' * n}{'.' * (30 - n)}] {pct:3d}%{end}")
        sys.stderr.flush()


def cmd_simulate(args) -> int:
    from .compare import reference_path
    from .control import make_controller
    from .sim import Plant, simulate

    if args.t_from > args.duration:
        raise UsageError(f"--from {args.t_from:g} s is after the end of the run (--duration {args.duration:g} s)")
    desc = _load(args)
    ctrl = make_controller(args.controller, desc, args.design_model, args.gains)
    plant = Plant.perturbed(desc) if args.perturbed else Plant(desc)
    path = reference_path(desc, args.period)
    res = simulate(desc, ctrl, path, args.duration, args.rate, P0=args.start, plant=plant,
                   progress=None if args.json else _Bar(f"simulate {args.controller}"))
    summary = res.summary(args.t_from)
    if args.out:
        data = np.hstack([res.t[:, None], res.q, res.dq, res.qd, res.dqd, res.x, res.xd, res.tau])
        write_columns(args.out, RUN_COLUMNS, data)
    if args.plot:
        from .plots import plot_closed_loop

        plot_closed_loop(res, args.plot, desc, title=f"{desc.name}: {args.controller}, design model "
                         f"{args.design_model}, {'perturbed' if args.perturbed else 'exact'} plant, gains {args.gains}")
    if args.json:
        out = {k: summary[k] for k in SUMMARY_KEYS}
        out.update(max_tick_torque_change=summary["max_tick_torque_change"], robot=desc.name,
                   controller=args.controller, design_model=args.design_model, gains=str(args.gains),
                   perturbed=bool(args.perturbed), duration=args.duration, rate=args.rate, t_from=args.t_from)
        print(json.dumps(out))
    else:
        unit = _effort_unit(desc)
        print(f"{desc.name}: {args.controller} designed on model {args.design_model}, "
              f"{'perturbed' if args.perturbed else 'exact'} plant, {args.rate:g} Hz, {args.duration:g} s "
              f"(errors for t >= {args.t_from:g} s)")
        for k in SUMMARY_KEYS:
            u = "s" if k == "wall_time" else (unit if "torque" in k else ("" if "residual" in k else "m / rad or m"))
            print(f"  {k:<26} {summary[k]:.6g} {u}")
    return 0


def cmd_compare(args) -> int:
    from .compare import run_comparison, write_tables
    from .plots import plot_comparison

    if args.t_from > args.duration:
        raise UsageError(f"--from {args.t_from:g} s is after the end of the run (--duration {args.duration:g} s)")
    desc = _load(args)
    cmp = run_comparison(desc, args.gains, args.duration, args.rate, args.t_from)
    csv_path, md_path = write_tables(cmp, args.out)
    figs = plot_comparison(cmp, args.out, desc)
    print(Path(md_path).read_text())
    print(f"tables -> {csv_path}, {md_path}; figures -> " + ", ".join(str(f) for f in figs))
    return 0


# ----------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Kinematics and inverse dynamics of 3RUS / 3PUS Delta robots.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    def robot_arg(sp):
        sp.add_argument("--robot", required=True, metavar="NAME|FILE",
                        help="preset name (see 'delta-core presets') or a YAML/TOML description")

    sp = sub.add_parser("presets", help="list the shipped robot descriptions")
    sp.add_argument("--json", action="store_true", help="machine-readable output")
    sp.set_defaults(func=cmd_presets)

    sp = sub.add_parser("ik", help="inverse kinematics of one platform point")
    robot_arg(sp)
    sp.add_argument("--point", nargs=3, type=_finite, required=True, metavar=("X", "Y", "Z"),
                    help="platform centre in the base frame [m]")
    sp.add_argument("--json", action="store_true",
                    help="JSON with q_a, s (12 model-1 coordinates), residual, cond_active, cond_passive")
    sp.set_defaults(func=cmd_ik)

    sp = sub.add_parser("fk", help="forward kinematics of one joint vector")
    robot_arg(sp)
    sp.add_argument("--joints", nargs=3, type=_finite, required=True, metavar=("Q1", "Q2", "Q3"),
                    help="active joints: θ [rad] (3RUS) or slider travel d [m] (3PUS)")
    sp.add_argument("--json", action="store_true", help="JSON with point, residual, conditioning")
    sp.set_defaults(func=cmd_fk)

    sp = sub.add_parser("trajectory", help="sample a platform path into a CSV file")
    robot_arg(sp)
    sp.add_argument("--path", required=True, choices=PATHS, help="path kind")
    sp.add_argument("--center", nargs=3, type=_finite, metavar=("X", "Y", "Z"),
                    help="circle/helix centre [m] (default: the robot's home)")
    sp.add_argument("--radius", type=_positive, help="circle/helix radius [m]")
    sp.add_argument("--pitch", type=_finite, help="helix rise per turn [m]")
    sp.add_argument("--from", dest="p_from", nargs=3, type=_finite, metavar=("X", "Y", "Z"),
                    help="line/p2p start [m] (default: the robot's home)")
    sp.add_argument("--to", dest="p_to", nargs=3, type=_finite, metavar=("X", "Y", "Z"),
                    help="line/p2p end [m]")
    sp.add_argument("--vmax", type=_positive, help="p2p / pick-and-place speed limit [m/s]")
    sp.add_argument("--amax", type=_positive, help="p2p / pick-and-place acceleration limit [m/s²]")
    sp.add_argument("--period", type=_positive, help="period of a circle/helix/reference path [s]")
    sp.add_argument("--duration", type=_positive,
                    help="sampled time [s] (default: one period, or the path's own duration)")
    sp.add_argument("--rate", type=_positive, default=1000.0, help="sampling rate [Hz] (default 1000)")
    sp.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV (t,x,y,z,dx..,ddx..)")
    sp.add_argument("--plot", metavar="FILE.png", help="also plot the path")
    sp.set_defaults(func=cmd_trajectory)

    sp = sub.add_parser("inverse-dynamics", help="actuator torques/forces along a CSV trajectory")
    robot_arg(sp)
    sp.add_argument("--model", type=_model, required=True, metavar="1|2",
                    help="1: rigid rods (12 coordinates), 2: point masses (6 coordinates)")
    sp.add_argument("--trajectory", required=True, metavar="IN.csv",
                    help="CSV with t,x,y,z (and optionally dx,dy,dz,ddx,ddy,ddz)")
    sp.add_argument("--out", required=True, metavar="OUT.csv",
                    help="CSV t,x,y,z,q1..3,dq1..3,ddq1..3,tau1..3 (%%.17g)")
    sp.add_argument("--plot", metavar="OUT.png", help="plot of τ_i(t)")
    sp.add_argument("--multipliers", action="store_true",
                    help="append the constraint multipliers λ as columns lam1..lamK")
    sp.set_defaults(func=cmd_inverse_dynamics)

    def loop_args(sp):
        sp.add_argument("--gains", default="text", metavar="text|code|tuned|FILE.yaml",
                        help="gain set (default: text, the thesis's §4.3 values)")
        sp.add_argument("--duration", type=_positive, default=2.0, help="simulated time [s] (default 2)")
        sp.add_argument("--rate", type=_positive, default=1000.0, help="control rate [Hz] (default 1000)")
        sp.add_argument("--from", dest="t_from", type=_finite, default=1.0,
                        help="errors are reported for t >= this [s] (default 1.0)")

    sp = sub.add_parser("simulate", help="one closed-loop run on the model-1 plant")
    robot_arg(sp)
    sp.add_argument("--controller", required=True, choices=("pd", "pid", "smc", "rbf-smc"))
    sp.add_argument("--design-model", type=_model, default=1, metavar="1|2",
                    help="model the controller is designed on (default 1)")
    sp.add_argument("--perturbed", action="store_true",
                    help="plant M, C, g × 1.2 plus the SPEC's sin/cos disturbance")
    loop_args(sp)
    sp.add_argument("--period", type=_positive, default=None, help="period of the reference path [s]")
    sp.add_argument("--start", nargs=3, type=_finite, metavar=("X", "Y", "Z"),
                    help="platform start point, at rest (default: SPEC §4.3 P(0))")
    sp.add_argument("--out", metavar="RUN.csv", help="CSV " + ",".join(RUN_COLUMNS))
    sp.add_argument("--plot", metavar="RUN.png", help="errors and torques")
    sp.add_argument("--json", action="store_true", help="one JSON line with the summary")
    sp.set_defaults(func=cmd_simulate)

    sp = sub.add_parser("compare-controllers", help="the 16 cases of Bảng 4.1/4.3")
    robot_arg(sp)
    loop_args(sp)
    sp.add_argument("--out", required=True, metavar="DIR", help="writes table.md, table.csv and PNGs")
    sp.set_defaults(func=cmd_compare)
    return p


def _one_line(text) -> str:
    return " ".join(str(text).split())


def main(argv=None) -> int:
    # Never die on a console that cannot print "·" or "τ".
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="replace")
    parser = build_parser()
    command = PROG
    try:
        args = parser.parse_args(argv)
        command = f"{PROG} {args.command}"
        return int(args.func(args) or 0)
    except UsageError as exc:
        print(f"{exc.prog or command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # the reader went away (`delta-core presets | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except DeltaError as exc:
        print(f"{command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        print(f"{command}: error: cannot access{where}: {exc.strerror or _one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: still one line, traceback on request
        if os.environ.get("DELTA_CORE_DEBUG"):
            raise
        print(f"{command}: internal error: {type(exc).__name__}: {_one_line(exc)} "
              f"(set DELTA_CORE_DEBUG=1 for a traceback)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
