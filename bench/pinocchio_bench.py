"""The core's inverse dynamics against Pinocchio's constrained inverse dynamics of the same robot (issue 11).

Pinocchio 4 (pip ``pin``) computes model 1 of the robot as trees + three
loop closures (bench/pinocchio_model.py): rnea, the closure Jacobian and one
12×12 solve per sample, from Python.  Measured in the same run, along the
reference circle (T = 1 s), medians:

* single sample: the core's IK + model-1 inverse dynamics of one platform
  sample (``inverse_dynamics_point``: one compiled call) vs Pinocchio's
  constrained ID of one state (its q, v, a given: no IK);
* batched: the core's per-sample rate over 100 000 samples — the compiled
  torques route and the numpy route (``inverse_dynamics``, which also returns
  the full IKResult) — vs Pinocchio's per-sample rate.

``pinocchio_id_seconds`` is also the yardstick of the closed-loop aim
(sim_bench normalises its real-time factor by it).
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from delta_core import load_robot
from delta_core.dynamics import compiled_id, inverse_dynamics, inverse_dynamics_point
from delta_core.trajectory.reference import reference

from .core_bench import timed
from .results import Report


def _samples(desc, n, period=1.0):
    t = np.linspace(0.0, period, n, endpoint=False)
    return reference(desc, period).evaluate(t)


def _per_call(f, n, repeat=3, clock=time.perf_counter):
    """Median over ``repeat`` passes of the mean time of f(k), k < n (s)."""
    out = []
    for _ in range(repeat):
        t0 = clock()
        for k in range(n):
            f(k)
        out.append((clock() - t0) / n)
    return statistics.median(out)


def pinocchio_states(desc, n=1000):
    """(robot, data, [(q, v, a)], core τ) along the reference circle, from the core's IK."""
    from . import pinocchio_model as pm
    robot = pm.build(desc)
    data = robot.model.createData()
    res = inverse_dynamics(desc, *_samples(desc, n), model=1)
    states = [pm.from_core(robot, res.ik.s[k], res.ik.ds[k], res.ik.dds[k]) for k in range(n)]
    return robot, data, states, res.tau


def pinocchio_id_seconds(desc=None, n=1000, clock=time.process_time) -> float:
    """Per-sample time of Pinocchio's constrained ID of the 3RUS (or ``desc``), s (median of 5 passes).

    By process CPU time by default, as the closed-loop real-time factors it normalises.
    """
    from . import pinocchio_model as pm
    robot, data, states, _ = pinocchio_states(load_robot("3rus") if desc is None else desc, n)
    return _per_call(lambda k: pm.constrained_inverse_dynamics(robot, data, *states[k]), n, 5, clock)


def main() -> None:
    try:
        from . import pinocchio_model as pm
    except ImportError as exc:
        print(f"pinocchio bench skipped: {exc} (pip install pin)")
        return
    rep = Report("pinocchio", "Core vs Pinocchio: constrained inverse dynamics of model 1")
    for name in ("3rus", "3pus"):
        d = load_robot(name)
        n = 1000
        robot, data, states, tau_core = pinocchio_states(d, n)
        tau_pin = np.array([pm.constrained_inverse_dynamics(robot, data, *st) for st in states])
        P, dP, ddP = _samples(d, n)
        inverse_dynamics_point(d, P[0], dP[0], ddP[0])
        t_pin = _per_call(lambda k: pm.constrained_inverse_dynamics(robot, data, *states[k]), n)
        t_core = _per_call(lambda k: inverse_dynamics_point(d, P[k], dP[k], ddP[k]), n)
        dtau = np.abs(tau_pin - tau_core).max()
        print(f"{name}  single sample: core IK + ID {1e6 * t_core:.1f} µs, Pinocchio constrained ID "
              f"{1e6 * t_pin:.1f} µs  (speed ratio {t_pin / t_core:.2f}x, max |Δτ| {dtau:.1e} N·m)")
        rep.add(f"single-sample IK + model-1 ID, core ÷ Pinocchio speed, {name.upper()}", t_pin / t_core, "×",
                aim=(">=", 1), baseline=f"Pinocchio {1e6 * t_pin:.1f} µs, core {1e6 * t_core:.1f} µs (same run)",
                note=f"max |Δτ| core vs Pinocchio {dtau:.1e} N·m")
        N = 100_000
        Pb, dPb, ddPb = _samples(d, N)
        compiled_id.inverse_dynamics_torques(d, Pb[:10], dPb[:10], ddPb[:10])
        t_bat = timed(lambda: compiled_id.inverse_dynamics_torques(d, Pb, dPb, ddPb)) / N
        t_np = timed(lambda: inverse_dynamics(d, Pb, dPb, ddPb, model=1), repeat=3) / N
        print(f"{name}  batched per-sample rate: compiled {1 / t_bat:,.0f}/s, numpy route {1 / t_np:,.0f}/s, "
              f"Pinocchio {1 / t_pin:,.0f}/s  ({t_pin / t_bat:.1f}x, {t_pin / t_np:.1f}x)")
        rep.add(f"batched IK + model-1 ID (compiled, torques), ÷ Pinocchio's per-sample rate, {name.upper()}",
                t_pin / t_bat, "×", aim=(">=", 5),
                baseline=f"core {1 / t_bat:,.0f} samples/s, Pinocchio {1 / t_pin:,.0f} samples/s (same run)")
        rep.add(f"batched IK + model-1 ID (numpy route, full IKResult), ÷ Pinocchio's rate, {name.upper()}",
                t_pin / t_np, "×", baseline=f"core {1 / t_np:,.0f} samples/s (same run)",
                note="the tested reference route")
    rep.save()


if __name__ == "__main__":
    main()
