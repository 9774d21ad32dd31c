"""Rows of a study: grid cells × Monte Carlo draws, each seeded by (seed, row[, stream]).

Row i belongs to grid cell i // samples.  Its random numbers come from
``numpy.random.default_rng([seed, i, stream])`` only, drawn in a fixed order,
so any row re-runs alone with the same numbers (``run_params(spec, i)``).
``stream`` 0 is the study itself; the tuner's held-out plants use stream 1.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .spec import StudySpec, apply_axis, gains_label

BODIES = ("arm", "rod", "platform")


@dataclass(frozen=True)
class RunParams:
    """Everything one run needs besides the spec's fixed fields."""

    row: int
    cell: int
    stream: int
    controller: str
    design_model: int
    gains: object
    rate: float
    mass_spread: float
    mass_factor: tuple        # arm, rod, platform
    inertia_factor: tuple     # arm, rod
    payload: float
    viscous: tuple            # per joint
    coulomb: tuple
    noise_q: float
    noise_dq: float
    delay: bool
    disturbance: float
    scale: float
    noise_seed: int

    @property
    def size(self) -> float:
        """The uncertainty size of this plant: max |factor − 1| over the bodies' masses and inertias."""
        return float(max(abs(f - 1.0) for f in self.mass_factor + self.inertia_factor))

    def columns(self) -> dict:
        c = dict(row=self.row, cell=self.cell, stream=self.stream, controller=self.controller,
                 design_model=self.design_model, gains=gains_label(self.gains), rate=self.rate,
                 mass_spread=self.mass_spread)
        for b, f in zip(BODIES, self.mass_factor):
            c[f"mass_factor_{b}"] = f
        for b, f in zip(BODIES[:2], self.inertia_factor):
            c[f"inertia_factor_{b}"] = f
        c.update(payload=self.payload, viscous_1=self.viscous[0], viscous_2=self.viscous[1],
                 viscous_3=self.viscous[2], coulomb_1=self.coulomb[0], coulomb_2=self.coulomb[1],
                 coulomb_3=self.coulomb[2], noise_q=self.noise_q, noise_dq=self.noise_dq,
                 delay=int(self.delay), disturbance=self.disturbance, scale=self.scale,
                 uncertainty_size=self.size, noise_seed=self.noise_seed)
        return c


def cell_spec(spec: StudySpec, cell: int) -> StudySpec:
    """The spec with the grid axes of ``cell`` applied (last axis fastest)."""
    if not 0 <= cell < spec.cells:
        raise InputError("cell", f"{cell} is outside 0..{spec.cells - 1}")
    combos = itertools.product(*(range(len(v)) for _, v in spec.grid))
    idx = next(itertools.islice(combos, cell, None)) if spec.grid else ()
    out = spec
    for (axis, values), i in zip(spec.grid, idx):
        out = apply_axis(out, axis, values[i])
    return out


def run_params(spec: StudySpec, row: int, stream: int = 0) -> RunParams:
    """The parameters of one row (deterministic in (spec.seed, row, stream))."""
    if not 0 <= row < spec.runs and stream == 0:
        raise InputError("row", f"{row} is outside 0..{spec.runs - 1}")
    cs = cell_spec(spec, (row // spec.samples) % spec.cells)
    u = cs.uncertainty
    rng = np.random.default_rng([spec.seed, row, stream])
    m = tuple(1.0 + u.mass * (2.0 * rng.random() - 1.0) for _ in BODIES)
    spread_i = u.mass if u.inertia is None else u.inertia
    draws_i = tuple(1.0 + spread_i * (2.0 * rng.random() - 1.0) for _ in BODIES[:2])
    inertia = m[:2] if u.inertia is None else draws_i
    payload = u.payload.draw(rng)
    visc = tuple(u.viscous.draw(rng) for _ in range(3))
    coul = tuple(u.coulomb.draw(rng) for _ in range(3))
    nq, ndq = u.noise_q.draw(rng), u.noise_dq.draw(rng)
    dist, scale = u.disturbance.draw(rng), u.scale.draw(rng)
    seed = int(rng.integers(0, 2 ** 62))
    return RunParams(row, row // spec.samples, stream, cs.controller, int(cs.design_model), cs.gains,
                     float(cs.rate), u.mass, m, inertia, payload, visc, coul, nq, ndq, u.delay, dist,
                     scale, seed)


def all_rows(spec: StudySpec, stream: int = 0, count: int | None = None) -> list:
    """Every row of the study (or ``count`` rows of another stream, cycling over the cells)."""
    n = spec.runs if count is None else int(count)
    return [run_params(spec, i, stream) for i in range(n)]
