"""Core benchmark (issue 2): IK and inverse dynamics throughput and latency.

Prints, for one run on this machine: batched IK poses/s, batched inverse
dynamics samples/s per model and robot, the single-sample IK + model-1 inverse
dynamics median latency, and the ratio of the batched inverse dynamics to a
per-sample loop that follows the thesis's algorithm literally (Newton with
dense inverses, then (3.29) with the matrices, sample by sample), all
measured in the same run.  Medians of repeated runs; machines are noisy.
"""
from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from delta_core import load_robot
from delta_core.progress import Progress
from delta_core.dynamics import inverse_dynamics, inverse_dynamics_point, matrices, projection
from delta_core.kinematics import inverse_kinematics
from delta_core.kinematics.newton import trajectory_ik

from .results import Report


def circle(desc, n, T=1.0):
    c = {"3rus": (0.0, 0.0, -0.7, 0.3, 1), "3pus": (0.0, 0.0, -0.5, 0.05, -1)}[desc.name]
    t = np.linspace(0.0, T, n)
    w = 2 * np.pi / T
    cx, cy, cz, R, sg = c
    P = np.stack([cx + sg * R * np.cos(w * t), cy + R * np.sin(w * t), cz + 0 * t], 1)
    dP = np.stack([-sg * R * w * np.sin(w * t), R * w * np.cos(w * t), 0 * t], 1)
    ddP = np.stack([-sg * R * w * w * np.cos(w * t), -R * w * w * np.sin(w * t), 0 * t], 1)
    return t, P, dP, ddP


def timed(f, repeat=5):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def literal_loop(desc, t, P, dP, ddP):
    """The thesis's route: Newton IK sample by sample (dense inverses), then (3.29) with matrices."""
    nr = trajectory_ik(desc, t, P, dP, ddP, model=1, dense_inverse=True)
    tau = np.empty((len(t), 3))
    for k in range(len(t)):
        s, ds, dds = nr.s[k:k + 1], nr.ds[k:k + 1], nr.dds[k:k + 1]
        mt = matrices(desc, 1, s, ds)
        R = projection(desc, 1, s, mt.Phi)
        tau[k] = (np.swapaxes(R, 1, 2) @ (mt.M @ dds[..., None] + mt.C @ ds[..., None] + mt.g[..., None]))[0, :, 0]
    return tau


def main() -> None:
    N = 100_000
    rows = []
    bar = Progress("core bench")
    for name in ("3rus", "3pus"):
        d = load_robot(name)
        t, P, dP, ddP = circle(d, N)
        inverse_kinematics(d, P[:10], dP[:10], ddP[:10])
        tik = timed(lambda: inverse_kinematics(d, P, dP, ddP))
        rows.append((name, "batched IK", N / tik, "poses/s"))
        for m in (1, 2):
            tid = timed(lambda: inverse_dynamics(d, P, dP, ddP, model=m))
            rows.append((name, f"batched IK + inverse dynamics, model {m}", N / tid, "samples/s"))
            bar.update((2 * (name == "3pus") + m) / 4, f"{name} model {m}")
    bar.close()
    d = load_robot("3rus")
    t, P, dP, ddP = circle(d, 2000)
    lat, lat_np = [], []
    inverse_dynamics_point(d, P[0], dP[0], ddP[0], model=1)
    for k in range(2000):
        t0 = time.perf_counter()
        inverse_dynamics_point(d, P[k], dP[k], ddP[k], model=1)
        t1 = time.perf_counter()
        inverse_dynamics(d, P[k], dP[k], ddP[k], model=1)
        lat.append(t1 - t0)
        lat_np.append(time.perf_counter() - t1)
    n_lit = 300
    tl, Pl, dPl, ddPl = circle(d, n_lit)
    lit = timed(lambda: literal_loop(d, tl, Pl, dPl, ddPl), repeat=3) / n_lit
    bat = timed(lambda: inverse_dynamics(d, P, dP, ddP, model=1)) / len(P)
    # same numbers either way: the literal loop is the reference of the batched route
    ref = literal_loop(d, tl, Pl, dPl, ddPl)
    fast = inverse_dynamics(d, Pl, dPl, ddPl, model=1).tau
    rep = Report("core", "Numeric core: kinematics and inverse dynamics")
    for r in rows:
        print(f"{r[0]:5s}  {r[1]:42s} {r[2]:12,.0f} {r[3]}")
        aim = (">=", 100_000) if "model 1" in r[1] else None
        rep.add(f"{r[1]}, {r[0].upper()}", r[2], r[3], aim=aim)
    rep.add("single-sample IK + model-1 inverse dynamics (compiled), 3RUS, median",
            1e6 * statistics.median(lat), "µs", aim=("<=", 200),
            baseline=f"{1e6 * statistics.median(lat_np):.0f} µs through the batched numpy route",
            note=f"p90 {1e6 * np.percentile(lat, 90):.0f} µs")
    rep.add("batched model-1 ID ÷ the thesis's literal loop, 3RUS", lit / bat, "×", aim=(">=", 50),
            baseline=f"literal loop {1 / lit:,.0f} samples/s",
            note=f"max |Δτ| {np.abs(ref - fast).max():.1e} N·m")
    rep.save()
    print(f"3rus   single-sample IK + model-1 inverse dynamics, median latency: "
          f"{1e6 * statistics.median(lat):.1f} µs compiled (p90 {1e6 * np.percentile(lat, 90):.1f} µs), "
          f"{1e6 * statistics.median(lat_np):.1f} µs through the batched numpy route")
    print(f"3rus   literal thesis loop (Newton + dense (3.29) per sample): {1 / lit:,.0f} samples/s")
    print(f"3rus   batched model-1 inverse dynamics / literal loop: {lit / bat:.0f}x "
          f"(max |Δτ| between them {np.abs(ref - fast).max():.2e} N·m)")


if __name__ == "__main__":
    main()
