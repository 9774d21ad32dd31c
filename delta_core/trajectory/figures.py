"""Figures and figures-of-merit of the trajectory module (``python -m delta_core.trajectory.figures OUTDIR``).

Writes two PNGs and prints the numbers quoted in docs/readme/trajectories.md:

* ``trajectories-pick-and-place.png``: the 3RUS standard cycle with sharp
  (blend 0) and blended (blend 0.5) corners in the x-z plane, and |Ṗ|, |P̈|
  against their limits.
* ``trajectories-spline.png``: acceleration error of the CSV reader's
  smoothing spline against an interpolating quintic on the 3RUS reference
  circle (T = 1 s, 1 kHz) rounded to 1 µm, and at full precision.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def _figure(w, h):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=110, layout="constrained")


def pick_and_place_figure(out: Path) -> dict:
    from ..robot import load_robot
    from .pick_and_place import PickAndPlace

    desc = load_robot("3rus")
    cycles = {b: PickAndPlace.for_robot(desc, blend=b) for b in (0.0, 0.5)}
    fig = _figure(10.0, 6.5)
    grid = fig.add_gridspec(2, 3)
    ax_path = fig.add_subplot(grid[0, :2])
    ax_zoom = fig.add_subplot(grid[0, 2])
    ax_v = fig.add_subplot(grid[1, :2])
    ax_a = fig.add_subplot(grid[1, 2])
    stats = {}
    for (b, p), style in zip(cycles.items(), ("--", "-")):
        t = np.linspace(0.0, p.cycle_time, 4001)
        P, dP, ddP = p.evaluate(t)
        v, a = np.linalg.norm(dP, axis=1), np.linalg.norm(ddP, axis=1)
        label = f"blend {b:g}: cycle {p.cycle_time:.3f} s"
        ax_path.plot(1e3 * (P[:, 0] - p.pick[0]), 1e3 * (P[:, 2] - p.pick[2]), style, label=label)
        ax_zoom.plot(1e3 * (P[:, 0] - p.pick[0]), 1e3 * (P[:, 2] - p.pick[2]), style)
        ax_v.plot(t, v, style, label=f"blend {b:g}")
        ax_a.plot(t, a, style, label=f"blend {b:g}")
        stats[b] = dict(cycle_s=p.cycle_time, time_scale=p.time_scale, v_peak=float(v.max()),
                        a_peak=float(a.max()))
    p = cycles[0.5]
    ax_v.axhline(p.v_max, color="k", lw=0.8)
    ax_a.axhline(p.a_max, color="k", lw=0.8)
    ax_path.set(xlabel="along the stroke [mm]", ylabel="height [mm]",
                title=f"3RUS pick and place, {1e3 * p.height_m:g} × {1e3 * p.width_m:g} mm, "
                      f"|v| ≤ {p.v_max:g} m/s, |a| ≤ {p.a_max:g} m/s²")
    ax_path.legend(fontsize=8)
    ax_zoom.set(xlim=(-2, 40), ylim=(-2, 28), xlabel="[mm]", ylabel="[mm]", title="first corner (1:1)")
    ax_zoom.set_aspect("equal")
    ax_v.set(xlabel="t [s]", ylabel="|Ṗ| [m/s]")
    ax_a.set(xlabel="t [s]", ylabel="|P̈| [m/s²]")
    ax_v.legend(fontsize=8)
    fig.savefig(out / "trajectories-pick-and-place.png")
    return stats


def spline_figure(out: Path) -> dict:
    from scipy.interpolate import make_interp_spline

    from .reference import reference
    from .sampled import sample
    from .smoothing import spline_derivatives

    tr = sample(reference("3rus"), 1.0, 1000.0)
    fig = _figure(10.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    stats = {}
    for label, Y in (("full precision", tr.P), ("rounded to 1 µm", np.round(tr.P, 6))):
        fit = spline_derivatives(tr.t, Y)
        e_fit = np.linalg.norm(fit.d2 - tr.ddP, axis=1)
        interp = make_interp_spline(tr.t, Y, k=5)
        e_int = np.linalg.norm(interp.derivative(2)(tr.t) - tr.ddP, axis=1)
        e_v = np.linalg.norm(fit.d1 - tr.dP, axis=1)
        stats[label] = dict(dP_err=float(e_v.max()), ddP_err=float(e_fit.max()),
                            ddP_err_interp=float(e_int.max()))
        if label != "full precision":
            ax.semilogy(tr.t, e_int, color="tab:red", lw=0.6, label=f"interpolating quintic, {label}")
        ax.semilogy(tr.t, np.maximum(e_fit, 1e-16), lw=0.8, label=f"smoothing spline, {label}")
    ax.set(xlabel="t [s]", ylabel="|P̈ error| [m/s²]",
           title="CSV reader: accelerations from positions only, 3RUS circle T = 1 s at 1 kHz "
                 "(peak |P̈| = 11.8 m/s²)")
    ax.legend(fontsize=8)
    fig.savefig(out / "trajectories-spline.png")
    return stats


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else ".")
    out.mkdir(parents=True, exist_ok=True)
    for name, stats in (("pick and place", pick_and_place_figure(out)), ("spline", spline_figure(out))):
        print(name)
        for k, v in stats.items():
            print(f"  {k}: " + ", ".join(f"{a}={b:.6g}" for a, b in v.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
