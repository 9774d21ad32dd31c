"""``delta-core inverse-dynamics``: τ along a CSV trajectory with model 1 or 2."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DeltaError, InputError, KinematicsError, check_finite
from .common import Progress, effort_unit, load, model, note, one_line, robot_arg, with_time, write_columns

BIG_FILE_BYTES = 10_000_000
# Inverse dynamics runs in chunks: bounded memory, and (measured) 5000-sample
# chunks are as fast as one big batch or faster (cache-sized temporaries).
CHUNK_SAMPLES = 5_000


def register(sub) -> None:
    sp = sub.add_parser("inverse-dynamics", help="actuator torques/forces along a CSV trajectory")
    robot_arg(sp)
    sp.add_argument("--model", type=model, required=True, metavar="1|2",
                    help="1: rigid rods (12 coordinates), 2: point masses (6 coordinates)")
    sp.add_argument("--trajectory", required=True, metavar="IN.csv",
                    help="CSV with t,x,y,z (and optionally dx,dy,dz,ddx,ddy,ddz)")
    sp.add_argument("--out", required=True, metavar="OUT.csv",
                    help="CSV t,x,y,z,q1..3,dq1..3,ddq1..3,tau1..3 (%%.17g)")
    sp.add_argument("--plot", metavar="OUT.png", help="plot of τ_i(t)")
    sp.add_argument("--multipliers", action="store_true",
                    help="append the constraint multipliers λ as columns lam1..lamK")
    sp.set_defaults(func=run)


def id_columns(multipliers_count: int = 0) -> list[str]:
    """Columns of the inverse-dynamics CSV (contract), plus lam1..lamK with --multipliers."""
    cols = ["t", "x", "y", "z"]
    for pre in ("q", "dq", "ddq", "tau"):
        cols += [f"{pre}{i}" for i in (1, 2, 3)]
    return cols + [f"lam{k + 1}" for k in range(multipliers_count)]


def _with_offset(exc: KinematicsError, offset: int) -> KinematicsError:
    """The same error with its sample index made global (chunks count from 0)."""
    if exc.sample is None or offset == 0:
        return exc
    return type(exc)(exc.reason, exc.sample + offset, exc.point, exc.leg)


def _check_results(r, offset: int, multipliers: bool) -> None:
    """Finite inputs can still give non-finite results (a velocity of 1e300): refuse them too."""
    parts = [("joint position", r.ik.q), ("joint velocity", r.ik.dq), ("joint acceleration", r.ik.ddq),
             ("torque", r.tau)] + ([("constraint multiplier", r.lam)] if multipliers else [])
    for name, a in parts:
        bad = ~np.isfinite(np.reshape(a, (len(a), -1))).all(axis=1)
        if bad.any():
            raise InputError(f"inverse dynamics: {name}", "is not finite (the trajectory's velocities or "
                             "accelerations are too large to give a usable result)",
                             offset + int(np.argmax(bad)))


def run_inverse_dynamics(desc, traj, model: int, multipliers: bool = False, progress: Progress | None = None):
    """Inverse dynamics of a whole trajectory in bounded-memory chunks.

    Returns (tau (N, 3), q, dq, ddq (N, 3) each, lam (N, m) or None, residual (N,)).
    """
    from ..dynamics import inverse_dynamics

    N = len(traj.t)
    for name, a in (("trajectory position", traj.P), ("trajectory velocity", traj.dP),
                    ("trajectory acceleration", traj.ddP)):
        check_finite(name, np.reshape(a, (N, 3)))
    tau, q, dq, ddq, res, lam = (np.empty((N, 3)), np.empty((N, 3)), np.empty((N, 3)),
                                 np.empty((N, 3)), np.empty(N), None)
    for a in range(0, N, CHUNK_SAMPLES):
        b = min(a + CHUNK_SAMPLES, N)
        try:
            with np.errstate(all="ignore"):       # overflow is reported below, by sample
                r = inverse_dynamics(desc, traj.P[a:b], traj.dP[a:b], traj.ddP[a:b], model=model,
                                     multipliers=multipliers)
        except KinematicsError as exc:
            raise _with_offset(exc, a) from None
        _check_results(r, a, multipliers)
        tau[a:b], q[a:b], dq[a:b], ddq[a:b], res[a:b] = r.tau, r.ik.q, r.ik.dq, r.ik.ddq, r.ik.residual
        if multipliers:
            if lam is None:
                lam = np.empty((N, r.lam.shape[1]))
            lam[a:b] = r.lam
        if progress is not None:
            progress.update(b)
    return tau, q, dq, ddq, lam, res


@dataclass(frozen=True)
class _Efforts:
    """The whole trajectory's efforts in the shape plots read (model, tau)."""

    model: int
    tau: np.ndarray


def read_trajectory(path):
    """The trajectory module's CSV reader; any content error names the file."""
    from ..trajectory import read_csv

    try:
        size = os.path.getsize(path)
    except (OSError, ValueError):
        size = 0
    if size > BIG_FILE_BYTES:  # ~50 000 rows: parsing takes a noticeable moment
        note(f"reading {path} ({size / 1e6:.1f} MB) ...")
    try:
        return read_csv(path)
    except (ValueError, KeyError, IndexError) as exc:
        msg = one_line(exc)
        if isinstance(exc, DeltaError) and str(path) in msg:
            raise
        raise InputError(str(path), msg if isinstance(exc, DeltaError)
                         else f"cannot be read as a trajectory CSV: {msg}") from None


def run(args) -> int:
    desc = load(args)
    traj = read_trajectory(args.trajectory)
    N = len(traj.t)
    if N == 0:
        raise InputError(str(args.trajectory), "holds no samples")
    try:
        tau, q, dq, ddq, lam, res = run_inverse_dynamics(
            desc, traj, args.model, args.multipliers, Progress("inverse dynamics", N))
    except KinematicsError as exc:
        raise with_time(exc, traj.t, str(args.trajectory)) from None
    except InputError as exc:
        if exc.sample is None or not exc.what.startswith("inverse dynamics"):
            raise
        raise InputError(f"{args.trajectory}: {exc.what}", f"{exc.reason}, t = {traj.t[exc.sample]:.9g} s",
                         exc.sample) from None
    parts = [np.reshape(traj.t, (N, 1)), traj.P, q, dq, ddq, tau] + ([lam] if lam is not None else [])
    data = np.hstack(parts)
    cols = id_columns(0 if lam is None else lam.shape[1])
    write_columns(args.out, cols, data, Progress("writing CSV", N))

    unit = effort_unit(desc)
    name = "rigid rods" if args.model == 1 else "point masses"
    print(f"{desc.name} ({desc.family}), model {args.model} ({name}): {N} samples, "
          f"t = {traj.t[0]:.6g} .. {traj.t[-1]:.6g} s")
    print(f"{'joint':<8} {'max|tau| [' + unit + ']':>18} {'dtau [' + unit + ']':>16}   (dtau = max tau - min tau)")
    mx, sp = np.abs(tau).max(axis=0), tau.max(axis=0) - tau.min(axis=0)
    for i, n in enumerate(desc.joint_names):
        print(f"{n:<8} {mx[i]:>18.6g} {sp[i]:>16.6g}")
    print(f"max constraint residual {res.max():.3g}; {len(cols)} columns -> {args.out}")
    if args.plot:
        from ..plots import plot_torques

        plot_torques(_Efforts(args.model, tau), traj.t, args.plot, desc=desc,
                     title=f"{desc.name}: model {args.model} ({name}), {Path(args.trajectory).name}")
        print(f"plot -> {args.plot}")
    return 0
