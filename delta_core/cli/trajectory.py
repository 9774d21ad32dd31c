"""``delta-core trajectory``: sample a platform path into a CSV file."""
from __future__ import annotations

from ..errors import KinematicsError
from .common import (PROGRESS_MIN_SAMPLES, UsageError, check_work, finite, load, note, positive,
                     robot_arg, with_time)

PATHS = ("reference", "circle", "helix", "line", "p2p", "pick-and-place")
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


def register(sub) -> None:
    sp = sub.add_parser("trajectory", help="sample a platform path into a CSV file")
    robot_arg(sp)
    sp.add_argument("--path", required=True, choices=PATHS, help="path kind")
    sp.add_argument("--center", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                    help="circle/helix centre [m] (default: the robot's home)")
    sp.add_argument("--radius", type=positive, help="circle/helix radius [m]")
    sp.add_argument("--pitch", type=finite, help="helix rise per turn [m]")
    sp.add_argument("--from", dest="p_from", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                    help="line/p2p start [m] (default: the robot's home)")
    sp.add_argument("--to", dest="p_to", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                    help="line/p2p end [m]")
    sp.add_argument("--vmax", type=positive, help="p2p / pick-and-place speed limit [m/s]")
    sp.add_argument("--amax", type=positive, help="p2p / pick-and-place acceleration limit [m/s²]")
    sp.add_argument("--period", type=positive, help="period of a circle/helix/reference path [s]")
    sp.add_argument("--duration", type=positive,
                    help="sampled time [s] (default: one period, or the path's own duration)")
    sp.add_argument("--rate", type=positive, default=1000.0, help="sampling rate [Hz] (default 1000)")
    sp.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV (t,x,y,z,dx..,ddx..)")
    sp.add_argument("--plot", metavar="FILE.png", help="also plot the path")
    sp.set_defaults(func=run)


def _require(args, name, path_kind):
    v = getattr(args, name)
    if v is None:
        flag = _FLAG.get(name, "--" + name)
        raise UsageError(f"--path {path_kind} needs {flag}")
    return v


def make_path(desc, args):
    """The path object and its natural duration (None when it has none)."""
    from .. import trajectory as tr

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


def run(args) -> int:
    from .. import trajectory as tr
    from ..kinematics import check_pose

    desc = load(args)
    path, natural = make_path(desc, args)
    duration = args.duration if args.duration is not None else natural
    if duration is None:
        raise UsageError(f"--path {args.path} has no natural duration: give --duration")
    check_work(duration * args.rate, tr.MAX_SAMPLES, "samples", "--duration × --rate")
    traj = tr.sample(path, duration, args.rate)
    # refuse a path the robot cannot follow now, not later in inverse dynamics
    try:
        check_pose(desc, traj.P, sample_offset=0)
    except KinematicsError as exc:
        raise with_time(exc, traj.t, f"{args.path} path") from None
    n = len(traj.t)
    if n >= PROGRESS_MIN_SAMPLES:
        note(f"writing {n} samples to {args.out} ...")
    tr.write_csv(traj, args.out)
    print(f"{desc.name}: {args.path} path, {n} samples at {args.rate:g} Hz, "
          f"t = {traj.t[0]:g} .. {traj.t[-1]:g} s -> {args.out}")
    if args.plot:
        from ..plots import plot_path

        plot_path(traj.P, args.plot, desc=desc, title=f"{desc.name}: {args.path} path ({args.out})")
        print(f"plot -> {args.plot}")
    return 0
