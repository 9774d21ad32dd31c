"""Closed loop with the compiled tick loop: real-time factor at 1 kHz for the four controllers, both robots.

``simulate`` runs the ticks in compiled code (sim/compiled_loop.py: control
law + all RK4 stages + the record) where it computes the same as the Python
tick loop; this bench measures, in one run, on the thesis's perturbed plant
(M, C, g × 1.2 and the disturbance, RK4 at 1 kHz, text gains, model 1 in the
design and in the plant), by process CPU time, medians:

* the real-time factor of the compiled loop (whole ``simulate`` call: IK of
  the path up front, the ticks, the record);
* the same normalised to a machine where Pinocchio's constrained inverse
  dynamics of the 3RUS takes 20 µs: RTF × t_Pinocchio / 20 µs, with
  t_Pinocchio measured in this run by CPU time too (bench.pinocchio_bench);
* the Python tick loop's RTF (``compiled_loop=False``, the reference route)
  and the largest platform-path difference between the two.
"""
from __future__ import annotations

import statistics
import time

import numpy as np

from delta_core import load_robot
from delta_core.control import CONTROLLERS, make_controller
from delta_core.sim import Plant, simulate
from delta_core.trajectory.reference import reference

from .results import Report

RATE_HZ = 1000.0
DURATION_S = 2.0
REF_DURATION_S = 0.3
PIN_REF_S = 20e-6        # the yardstick machine: Pinocchio's constrained ID in 20 µs
AIM = 30.0


def _cpu(fn, repeat):
    out, res = [], None
    for _ in range(repeat):
        c0 = time.process_time()
        res = fn()
        out.append(time.process_time() - c0)
    return statistics.median(out), res


def warm_up(desc, path, plant) -> None:
    """Compile (or load from numba's cache) everything the timed runs call, before any timing.

    Both routes: the compiled loop (``compiled_loop.run`` + the laws) and the Python tick loop, whose
    controllers and plant call the single-state kernels (``kernel``, ``rk4_step``) from Python.
    """
    for c in CONTROLLERS:
        for cl in (True, False):
            simulate(desc, make_controller(c, desc), path, 0.01, RATE_HZ, plant=plant, compiled_loop=cl)


def main() -> None:
    try:
        from .pinocchio_bench import pinocchio_id_seconds
        t_pin = pinocchio_id_seconds()
    except ImportError as exc:
        print(f"loop bench: Pinocchio missing ({exc}); the normalised figure is not computed")
        t_pin = float("nan")
    rep = Report("loop", "Closed loop, compiled ticks (perturbed plant, 1 kHz, RK4, text gains)")
    print(f"Pinocchio constrained ID of the 3RUS: {1e6 * t_pin:.1f} µs CPU a sample (this run)")
    for name in ("3rus", "3pus"):
        d = load_robot(name)
        path = reference(d)
        plant = Plant.perturbed(d)
        warm_up(d, path, plant)
        for c in CONTROLLERS:
            t_fast, fast = _cpu(lambda: simulate(d, make_controller(c, d), path, DURATION_S, RATE_HZ,
                                                 plant=plant), 3)
            t_ref, ref = _cpu(lambda: simulate(d, make_controller(c, d), path, REF_DURATION_S, RATE_HZ,
                                               plant=plant, compiled_loop=False), 1)
            rtf, rtf_ref = DURATION_S / t_fast, REF_DURATION_S / t_ref
            dx = float(np.abs(fast.x[:len(ref.t)] - ref.x).max())
            norm = rtf * t_pin / PIN_REF_S
            print(f"{name} {c:8s} RTF {rtf:7.1f} (CPU) = {norm:6.1f} normalised to Pinocchio 20 µs; "
                  f"Python tick loop {rtf_ref:5.1f} ({rtf / rtf_ref:.1f}x); max |Δx| {dx:.1e} m")
            rep.add(f"RTF × t_Pinocchio / 20 µs, compiled loop, {name.upper()} {c}", norm, "×", aim=(">=", AIM),
                    baseline=f"RTF {rtf:.1f} by CPU time; Pinocchio {1e6 * t_pin:.1f} µs; Python tick loop "
                             f"RTF {rtf_ref:.1f} (same run)",
                    note=f"max |Δx| compiled vs Python loop {dx:.1e} m")
    rep.save()


if __name__ == "__main__":
    main()
