"""The thesis's controller comparison (Bảng 4.1–4.4): 16 closed-loop cases.

4 controllers × designed on model 1 or 2 × exact or perturbed plant, each
from the thesis start point onto the reference circle, control at ``rate_hz``
with zero-order hold.  The exact and perturbed plants of one controller run
in lock-step (one batched plant), so the 16 cases cost 8 runs.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import math

from .atomic import atomic_open
from .control import CONTROLLERS, make_controller
from .errors import DeltaError
from .progress import Progress
from .sim import Plant, simulate

COLUMNS = ("controller", "design_model", "plant", "max_joint_error", "rms_joint_error",
           "max_platform_error", "rms_platform_error", "final_platform_error",
           "max_abs_torque", "max_tick_torque_change", "max_constraint_residual", "diverged")


@dataclass(frozen=True)
class Comparison:
    robot: str
    gains: str
    rows: list          # dicts with COLUMNS
    results: dict       # (controller, design_model, plant) -> SimulationResult


def reference_path(desc, period: float = 1.0):
    from .trajectory import reference
    return reference(desc, period)


def run_comparison(desc, gains="text", duration: float = 2.0, rate_hz: float = 1000.0,
                   t_from: float = 1.0, path=None, progress=True) -> Comparison:
    """Run the 16 cases; ``progress`` prints a bar on stderr."""
    path = reference_path(desc) if path is None else path
    rows, results = [], {}
    combos = [(c, m) for c in CONTROLLERS for m in (1, 2)]
    shown = Progress(f"compare {desc.name}") if progress else None
    for i, (c, m) in enumerate(combos):
        def bar(frac, i=i, c=c, m=m):
            if shown:
                shown.update((i + frac) / len(combos), f"{c} model {m}")
        try:
            res = simulate(desc, make_controller(c, desc, m, gains), path, duration, rate_hz,
                           plant=Plant.exact_and_perturbed(desc), progress=bar)
            cases = [res.case(0), res.case(1)]
        except DeltaError:
            # one of the two diverged: run them apart so the other still counts
            cases = []
            for plant in (Plant(desc), Plant.perturbed(desc)):
                try:
                    cases.append(simulate(desc, make_controller(c, desc, m, gains), path, duration,
                                          rate_hz, plant=plant, progress=bar))
                except DeltaError as exc:
                    cases.append(exc)
        for r, plant in zip(cases, ("exact", "perturbed")):
            row = {"controller": c, "design_model": m, "plant": plant}
            if isinstance(r, Exception):
                row.update({k2: math.inf for k2 in COLUMNS[3:-1]}, diverged=str(r))
            else:
                results[(c, m, plant)] = r
                s = r.summary(t_from)
                row.update({k2: s[k2] for k2 in COLUMNS[3:-1]}, diverged="")
            rows.append(row)
    if shown:
        shown.close()
    return Comparison(desc.name, str(gains), rows, results)


def write_tables(cmp: Comparison, out_dir) -> tuple:
    """DIR/table.csv (full precision) and DIR/table.md (rounded for reading)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / "table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in cmp.rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    lines = [f"# Controller comparison: {cmp.robot}, gains `{cmp.gains}`", "",
             "Errors after the first second; platform error in m; joint error in "
             + ("rad" if cmp.robot.startswith("3rus") else "m") + "; torque in "
             + ("N·m" if cmp.robot.startswith("3rus") else "N") + ".", "",
             "| controller | design model | plant | max platform err | rms platform err | max joint err | "
             "peak torque | max Δτ per tick (last s) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in cmp.rows:
        if r["diverged"]:
            lines.append(f"| {r['controller']} | {r['design_model']} | {r['plant']} | diverged | | | | "
                         f"{r['diverged'][:60]} |")
            continue
        lines.append(f"| {r['controller']} | {r['design_model']} | {r['plant']} | {r['max_platform_error']:.3g} | "
                     f"{r['rms_platform_error']:.3g} | {r['max_joint_error']:.3g} | {r['max_abs_torque']:.4g} | "
                     f"{r['max_tick_torque_change']:.3g} |")
    with atomic_open(out / "table.md", "w") as fh:
        fh.write("\n".join(lines) + "\n")
    return out / "table.csv", out / "table.md"
