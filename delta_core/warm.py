"""Compile every kernel of the core once, now, into numba's on-disk cache.

A fresh install (or an edit of any compiled module, see ``delta_core.jit``)
starts with an empty cache, and the first call of each kernel compiles it: a
minute or more on a 2-core machine, paid inside whatever ran first.  Inside a
timed loop that is a stall: a ROS node misses its deadlines, a board's watchdog
fires while the host compiles its torque check.  This module pays it up front,
once, by running each compiled route on a tiny problem of each family; later
processes load the cached machine code in milliseconds.

    python -m delta_core.warm          # what `make venv` and the test suite run

Other packages add their kernels with ``extra`` (the hardware planner's,
without the core importing them: layers point one way).
"""
from __future__ import annotations

import sys
import time
from typing import Callable, Iterable

import numpy as np

from .jit import HAVE_NUMBA
from .robot import load_robot

ROBOTS = ("3rus", "3pus")


def _closed_loops(desc) -> None:
    """The compiled tick loop with each of the four laws (and the Python loop's single-state kernels)."""
    from .control import CONTROLLERS, make_controller
    from .sim.closed_loop import simulate
    from .sim.plant import Plant
    from .trajectory.reference import reference

    path, plant = reference(desc), Plant.perturbed(desc)
    for name in CONTROLLERS:
        for compiled in (True, False):
            simulate(desc, make_controller(name, desc), path, 0.004, 1000.0, plant=plant,
                     compiled_loop=compiled)


def _inverse_dynamics(desc) -> None:
    """The compiled inverse dynamics of one sample and of a batch, both models."""
    from .dynamics import compiled_id

    P = np.asarray(desc.home, float)[None, :].repeat(2, axis=0)
    z = np.zeros_like(P)
    for model in (1, 2):
        compiled_id.inverse_dynamics_point(desc, P[0], z[0], z[0], model)
        compiled_id.inverse_dynamics_torques(desc, P, z, z, model)
    q = compiled_id.joint_trajectory(desc, P, z, z)
    if q is not None:
        compiled_id.joint_torques_and_gravity(desc, q[0], q[1], q[2])


def _batch(desc) -> None:
    """The N-robot lock-step kernel (studies), both design models."""
    from .sim.batch import BatchCase, run_batch
    from .trajectory.reference import reference

    cases = [BatchCase(desc, controller=c, design_model=m) for c, m in (("smc", 1), ("pd", 2))]
    run_batch(desc, cases, reference(desc), 0.004, t_from=0.0)


def _one_robot(desc) -> None:
    """One controller update and one plant step in one call each (what the ROS controller and simulator run)."""
    from .control import CONTROLLERS, JointMeasurement, JointTarget, make_controller
    from .control.single import CompiledUpdate
    from .sim import Plant, PlantState, default_start
    from .sim.single_step import SingleStepper

    for plant in (Plant(desc), Plant.perturbed(desc), Plant(desc, model=2)):
        st = plant.initial_state(default_start(desc))
        SingleStepper(plant).step(PlantState(0.0, st.q, st.dq), np.zeros(3), 1e-3)
    z = np.zeros(3)
    for name in CONTROLLERS:
        for design in (1, 2):
            CompiledUpdate(make_controller(name, desc, design)).update(
                0.0, JointTarget(st.q, z, z), JointMeasurement(st.q, z))


STEPS = (("closed loops", _closed_loops), ("one-robot update and step", _one_robot), ("inverse dynamics", _inverse_dynamics), ("lock-step batch", _batch))


def warm(robots: Iterable[str] = ROBOTS, extra: Iterable[tuple[str, Callable]] = (),
         stream=None) -> float:
    """Compile (or load from the cache) every core kernel for each family; returns the seconds it took.

    ``extra``: further (label, fn(desc)) steps.  Progress goes to ``stream`` only when it is a terminal.
    """
    if not HAVE_NUMBA:
        return 0.0
    stream = sys.stderr if stream is None else stream
    tty = hasattr(stream, "isatty") and stream.isatty()
    t0 = time.perf_counter()
    steps = [(r, label, fn) for r in robots for label, fn in (*STEPS, *extra)]
    for i, (r, label, fn) in enumerate(steps, 1):
        if tty:
            stream.write(f"\rcompiling kernels: {r} {label} ({i}/{len(steps)})".ljust(60))
            stream.flush()
        fn(load_robot(r))
    if tty:
        stream.write(f"\rcompiling kernels: done in {time.perf_counter() - t0:.0f} s".ljust(60) + "\n")
    return time.perf_counter() - t0


def main(argv=None) -> int:
    warm()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
