"""``make demo`` (``python -m delta_core.demo --out DIR``): the reference scenarios of theory §4.

1. The 3RUS reference circle P = (0.3 cos 2πt/T, 0.3 sin 2πt/T, −0.7) at
   T = 10 s and T = 1 s through model 1 (rigid rods) and model 2 (point
   masses): a comparison table of max |τ_i| and dτ_i = max τ_i − min τ_i with
   the relative difference, and the check that the model difference is purely
   inertial (it scales as 1/T²: the T = 1 s difference is 100× the T = 10 s one).
2. The same for the 3PUS reference circle.
3. The Li & Xu and Staicu validation scenarios (torque curves).

Every scenario is one period sampled at ``--rate`` Hz (default 1 kHz).  PNGs
in ``--out``: ``3rus_torques_T1`` (τ_i(t), models overlaid, their difference
below), ``3rus_model_comparison`` (T = 10 s beside T = 1 s),
``3rus_joints_T1`` (θ, θ̇, θ̈), ``3rus_path`` (3D with the robot, top and side
views), the same two torque figures for the 3PUS, and ``<preset>_torques`` /
``<preset>_path`` for ``3rus-li-xu`` and ``3rus-staicu``.  The run takes a
few seconds (most of it rendering the PNGs).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class Scenario:
    """One reference path through both models."""

    robot: str
    period_s: float
    t: np.ndarray
    P: np.ndarray
    results: dict      # "model 1" / "model 2" -> InverseDynamicsResult

    @property
    def m1(self):
        return self.results["model 1"]

    @property
    def m2(self):
        return self.results["model 2"]


def run_scenario(desc, period_s: float | None, rate_hz: float) -> Scenario:
    """Sample one period of the preset's reference path and run both models on it."""
    from .dynamics import inverse_dynamics
    from .trajectory import default_duration, reference, sample

    path = reference(desc, period=period_s)
    T = float(period_s if period_s is not None else default_duration(path))
    # one period without repeating the first sample at t = T
    traj = sample(path, T, rate_hz)
    keep = traj.t < T - 0.5 / rate_hz
    t, P, dP, ddP = traj.t[keep], traj.P[keep], traj.dP[keep], traj.ddP[keep]
    res = {f"model {m}": inverse_dynamics(desc, P, dP, ddP, model=m) for m in (1, 2)}
    return Scenario(desc.name, T, t, P, res)


def _rel(a, b):
    return (b - a) / np.abs(a)


def comparison_table(desc, scenarios) -> str:
    """The model-1 / model-2 table of max |τ_i| and dτ_i for several periods."""
    unit, sym = desc.effort_unit, desc.kinematics.EFFORT_SYMBOL
    head = (f"{'T [s]':>6} {'joint':<7}"
            f"{'max|' + sym + '| m1':>14}{'max|' + sym + '| m2':>14}{'rel.diff':>10}"
            f"{'d' + sym + ' m1':>12}{'d' + sym + ' m2':>12}{'rel.diff':>10}")
    lines = [f"{desc.name}: one period of the reference path, models 1 (rigid rods) and 2 "
             f"(point masses), values in {unit}; rel.diff = (m2 - m1)/|m1|", head, "-" * len(head)]
    for sc in scenarios:
        a1, a2 = sc.m1.max_abs, sc.m2.max_abs
        s1, s2 = sc.m1.spread, sc.m2.spread
        for i, n in enumerate(desc.joint_names):
            lines.append(f"{sc.period_s:>6g} {n:<7}{a1[i]:>14.6f}{a2[i]:>14.6f}{_rel(a1[i], a2[i]):>10.2%}"
                         f"{s1[i]:>12.6f}{s2[i]:>12.6f}{_rel(s1[i], s2[i]):>10.2%}")
    return "\n".join(lines)


def inertial_scaling(slow: Scenario, fast: Scenario) -> float:
    """max|τ2 − τ1| of the fast run over that of the slow run.

    Lumping half of each rod at either end keeps its potential energy (the
    rod's centre is the mean of its ends), so the models differ only in
    inertia, and time-scaling a path by T scales every inertial term by 1/T²:
    the ratio must be (T_slow / T_fast)².  Compared at the same phases t/T
    (the fast run's phases are a subset of the slow run's at one rate), so
    the figure is exact, not limited by where the samples fall.
    """
    ph_s, ph_f = slow.t / slow.period_s, fast.t / fast.period_s
    idx = np.clip(np.searchsorted(ph_s, ph_f - 1e-12), 0, len(ph_s) - 1)
    match = np.abs(ph_s[idx] - ph_f) < 1e-9
    if not match.any():  # unrelated sampling: compare the peaks
        idx, match = np.arange(len(ph_s)), slice(None)
    d_slow = np.abs(slow.m2.tau[idx[match]] - slow.m1.tau[idx[match]]).max()
    d_fast = np.abs(fast.m2.tau[match] - fast.m1.tau[match]).max()
    return float(d_fast / d_slow)


def main(argv=None) -> int:
    from .cli.common import positive as _positive
    from .errors import DeltaError

    prog = "python -m delta_core.demo"
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="out", help="directory for the PNG plots (default: out/)")
    ap.add_argument("--rate", type=_positive, default=1000.0, help="sampling rate [Hz] (default 1000)")
    args = ap.parse_args(argv)
    try:
        return run(Path(args.out), args.rate)
    except BrokenPipeError:  # `... | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except (DeltaError, OSError) as exc:  # e.g. an unwritable --out: one line, status 2
        print(f"{prog}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2


def run(out: Path, rate_hz: float = 1000.0, stream=None) -> int:
    from . import plots
    from .robot import load_robot

    stream = sys.stdout if stream is None else stream
    say = lambda *a: print(*a, file=stream, flush=True)  # noqa: E731
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    written = []

    for name in ("3rus", "3pus"):
        desc = load_robot(name)
        slow, fast = (run_scenario(desc, T, rate_hz) for T in (10.0, 1.0))
        say(comparison_table(desc, (slow, fast)))
        ratio = inertial_scaling(slow, fast)
        sym = desc.kinematics.EFFORT_SYMBOL
        say(f"model difference max|{sym}2 - {sym}1|: T = 10 s "
            f"{np.abs(slow.m2.tau - slow.m1.tau).max():.4g}, T = 1 s {np.abs(fast.m2.tau - fast.m1.tau).max():.4g}"
            f" -> ratio {ratio:.4f} (purely inertial: (10/1)² = 100)")
        say("")
        # the fast circle in detail (with the model difference); the slow one
        # is in the side-by-side comparison, where the two models coincide
        written.append(plots.plot_torques(
            fast.results, fast.t, out / f"{name}_torques_T1.png", desc=desc,
            title=f"{name}: reference circle, T = 1 s, model 1 vs model 2"))
        written.append(plots.plot_torque_comparison(
            {f"T = {sc.period_s:g} s": (sc.t, sc.results) for sc in (slow, fast)},
            out / f"{name}_model_comparison.png", desc=desc,
            title=f"{name}: reference circle, slow vs fast, model 1 (solid) vs model 2 (dashed)"))
        if name == "3rus":
            written.append(plots.plot_joints(fast.m1.ik, fast.t, out / f"{name}_joints_T1.png", desc=desc,
                                             title=f"{name}: joint trajectories, reference circle T = 1 s"))
            written.append(plots.plot_path(fast.P, out / f"{name}_path.png", desc=desc, q=fast.m1.ik.q[0],
                                           title=f"{name}: reference circle"))

    for name, label in (("3rus-li-xu", "Li & Xu 2005"), ("3rus-staicu", "Staicu 2003")):
        desc = load_robot(name)
        sc = run_scenario(desc, None, rate_hz)
        a1, a2 = sc.m1.max_abs, sc.m2.max_abs
        say(f"{name} ({label}) reference path, T = {sc.period_s:g} s: max|τ| model 1 "
            + " ".join(f"{v:.4f}" for v in a1) + " N·m, model 2 " + " ".join(f"{v:.4f}" for v in a2)
            + " N·m; dτ model 1 " + " ".join(f"{v:.4f}" for v in sc.m1.spread) + " N·m")
        written.append(plots.plot_torques(sc.results, sc.t, out / f"{name}_torques.png", desc=desc,
                                          title=f"{name} ({label}): reference path, T = {sc.period_s:g} s"))
        written.append(plots.plot_path(sc.P, out / f"{name}_path.png", desc=desc, q=sc.m1.ik.q[0],
                                       title=f"{name} ({label}): reference path"))

    say("")
    say(f"{len(written)} plots in {out}/ ({time.perf_counter() - t0:.1f} s):")
    for p in written:
        say(f"  {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
