"""``delta-core simulate``: one closed-loop run (controller at a rate, zero-order hold, model-1 plant)."""
from __future__ import annotations

import json
import sys

import numpy as np

from .common import PROG, UsageError, check_work, effort_unit, finite, load, model, positive, robot_arg, write_columns

RUN_COLUMNS = ["t", "q1", "q2", "q3", "dq1", "dq2", "dq3", "qd1", "qd2", "qd3", "dqd1", "dqd2", "dqd3",
               "x", "y", "z", "xd", "yd", "zd", "tau1", "tau2", "tau3"]
SUMMARY_KEYS = ("max_joint_error", "rms_joint_error", "max_platform_error", "rms_platform_error",
                "final_platform_error", "max_abs_torque", "max_constraint_residual", "wall_time")
# The most control ticks one run may ask for: ~2 min of work and ~200 MB of
# logged columns (16 runs of compare-controllers: each bounded alike).
MAX_TICKS = 1_000_000


def loop_args(sp) -> None:
    """Options shared by the closed-loop subcommands (simulate, compare-controllers)."""
    sp.add_argument("--gains", default="text", metavar="text|code|tuned|FILE.yaml",
                    help="gain set (default: text, the thesis's §4.3 values)")
    sp.add_argument("--duration", type=positive, default=2.0, help="simulated time [s] (default 2)")
    sp.add_argument("--rate", type=positive, default=1000.0, help="control rate [Hz] (default 1000)")
    sp.add_argument("--from", dest="t_from", type=finite, default=1.0,
                    help="errors are reported for t >= this [s] (default 1.0)")


def check_loop_args(args) -> None:
    """Refusals shared by the closed-loop subcommands, before any work."""
    if args.t_from > args.duration:
        raise UsageError(f"--from {args.t_from:g} s is after the end of the run (--duration {args.duration:g} s)")
    check_work(args.duration * args.rate, MAX_TICKS, "control ticks", "--duration × --rate")
    if args.duration * args.rate < 2:
        raise UsageError(f"--duration × --rate gives {args.duration * args.rate:.3g} control ticks; "
                         "at least 2 are needed")


def register(sub) -> None:
    sp = sub.add_parser("simulate", help="one closed-loop run on the model-1 plant")
    robot_arg(sp)
    sp.add_argument("--controller", required=True, choices=("pd", "pid", "smc", "rbf-smc"))
    sp.add_argument("--design-model", type=model, default=1, metavar="1|2",
                    help="model the controller is designed on (default 1)")
    sp.add_argument("--perturbed", action="store_true",
                    help="plant M, C, g × 1.2 plus the thesis's sin/cos disturbance")
    loop_args(sp)
    sp.add_argument("--period", type=positive, default=None, help="period of the reference path [s]")
    sp.add_argument("--start", nargs=3, type=finite, metavar=("X", "Y", "Z"),
                    help="platform start point, at rest (default: theory §4.3 P(0))")
    sp.add_argument("--out", metavar="RUN.csv", help="CSV " + ",".join(RUN_COLUMNS))
    sp.add_argument("--plot", metavar="RUN.png", help="errors and torques")
    sp.add_argument("--json", action="store_true", help="one JSON line with the summary")
    sp.set_defaults(func=run)


class Bar:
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


def run(args) -> int:
    from ..compare import reference_path
    from ..control import make_controller
    from ..sim import Plant, simulate
    from ..sim.limits import joint_limit_excursions

    check_loop_args(args)
    desc = load(args)
    ctrl = make_controller(args.controller, desc, args.design_model, args.gains)
    plant = Plant.perturbed(desc) if args.perturbed else Plant(desc)
    path = reference_path(desc, args.period)
    res = simulate(desc, ctrl, path, args.duration, args.rate, P0=args.start, plant=plant,
                   progress=None if args.json else Bar(f"simulate {args.controller}"))
    summary = res.summary(args.t_from)
    excursions = joint_limit_excursions(desc, res.t, res.q)
    if args.out:
        data = np.hstack([res.t[:, None], res.q, res.dq, res.qd, res.dqd, res.x, res.xd, res.tau])
        write_columns(args.out, RUN_COLUMNS, data)
    if args.plot:
        from ..plots import plot_closed_loop

        plot_closed_loop(res, args.plot, desc, title=f"{desc.name}: {args.controller}, design model "
                         f"{args.design_model}, {'perturbed' if args.perturbed else 'exact'} plant, gains {args.gains}")
    if args.json:
        out = {k: summary[k] for k in SUMMARY_KEYS}
        out.update(max_tick_torque_change=summary["max_tick_torque_change"], robot=desc.name,
                   controller=args.controller, design_model=args.design_model, gains=str(args.gains),
                   perturbed=bool(args.perturbed), duration=args.duration, rate=args.rate, t_from=args.t_from,
                   joint_limit_excursions=[e.as_dict() for e in excursions])
        print(json.dumps(out))
    else:
        unit = effort_unit(desc)
        print(f"{desc.name}: {args.controller} designed on model {args.design_model}, "
              f"{'perturbed' if args.perturbed else 'exact'} plant, {args.rate:g} Hz, {args.duration:g} s "
              f"(errors for t >= {args.t_from:g} s)")
        for k in SUMMARY_KEYS:
            u = "s" if k == "wall_time" else (unit if "torque" in k else ("" if "residual" in k else "m / rad or m"))
            print(f"  {k:<26} {summary[k]:.6g} {u}")
        for e in excursions:
            print(f"  warning: {e.describe(desc.joint_unit)} (joint_limits {list(desc.joint_limits)}; "
                  "the plant has no end stops)")
    return 0
