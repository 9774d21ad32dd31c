"""Study engine: N robots in lock-step (sim.batch) and a whole study on Dask.

1. robot-seconds simulated per CPU-second of ``sim.batch.run_batch`` at
   N = 64 (3RUS, SMC designed on model 2, ±20 % mass/inertia plants with
   payload, friction, noise, disturbance; 2 s at 1 kHz), after a warm-up pass
   of all N robots, median of 7 repeats (the slowest and fastest shown),
   against the reference route (``sim.simulate``, one robot, compiled Plant)
   measured in the same run;
2. ``--runs N``: a study of N two-second runs on a LocalCluster of this
   machine's cores: wall time and runs per minute (the issue's aim: 10 000
   runs in under 5 minutes on 2 cores).

    python -m bench.study_bench                  # 1 only (~1 min)
    python -m bench.study_bench --runs 10000     # 1 and 2
"""
from __future__ import annotations

import argparse
import json
import os
import threading
import time
from pathlib import Path

import numpy as np

from .results import Report

AIM_ROBOT_S_PER_CPU_S = 100.0
AIM_RUNS, AIM_SECONDS = 10_000, 300.0


def say(msg):
    print(msg, flush=True)


def _spec(runs: int, duration: float = 2.0):
    from delta_core.study import spec_from_mapping

    return spec_from_mapping(dict(
        name="bench", robot="3rus", duration=duration, t_from=1.0, seed=1, samples=runs, torque_limit=17.5,
        controller="smc", gains="tuned", design_model=2,
        uncertainty=dict(mass=0.2, payload=[0, 0.2], viscous=[0, 0.05], coulomb=[0, 0.1], noise_q=1e-5,
                         noise_dq=1e-3, disturbance=[0, 1])))


def batch_rate(N: int, duration: float, repeats: int) -> dict:
    from delta_core.control import make_controller
    from delta_core.sim import Plant, simulate
    from delta_core.sim.batch import run_batch
    from delta_core.study.execution import _path
    from delta_core.study.plant import batch_case
    from delta_core.study.sampling import all_rows

    spec = _spec(N, duration)
    cases = [batch_case(spec, r) for r in all_rows(spec)]
    path = _path(spec)
    run_batch(spec.desc, cases[:2], path, 0.05, t_from=0.0)            # compile / load the cache
    run_batch(spec.desc, cases, path, 0.2, t_from=0.0)                 # warm: all N robots' memory and code
    cpu, own = [], []
    for _ in range(repeats):
        t0, o0 = time.process_time(), time.thread_time()
        run_batch(spec.desc, cases, path, duration, t_from=1.0)
        cpu.append(time.process_time() - t0)
        own.append(time.thread_time() - o0)
    c = float(np.median(cpu))
    # the batch runs on this thread alone: process time above thread time is other threads of the
    # process (an earlier bench's executor, BLAS workers spinning), a cause of pass-to-pass spread
    threads = threading.active_count()
    own_rate = N * duration / float(np.median(own))
    spread = [N * duration / max(cpu), N * duration / min(cpu)]        # the slowest and the fastest repeat
    # baseline: the reference closed loop (Python loop over ticks, compiled Plant), one robot, same plant kind
    rd = 0.3
    ctrl = make_controller("smc", spec.desc, 2, "tuned")
    simulate(spec.desc, ctrl, path, 0.01, plant=Plant(spec.desc))
    t0 = time.process_time()
    simulate(spec.desc, ctrl, path, rd, plant=Plant(spec.desc, torque_limit=17.5))
    base = rd / (time.process_time() - t0)
    return dict(N=N, duration=duration, cpu_s=c, robot_s_per_cpu_s=N * duration / c, repeats=repeats,
                spread_robot_s_per_cpu_s=spread, thread_robot_s_per_cpu_s=own_rate, python_threads=threads,
                reference_robot_s_per_cpu_s=base, ratio=N * duration / c / base)


def study_rate(runs: int, workers: int | None) -> dict:
    from delta_core.study import execute

    spec = _spec(runs)
    t0 = time.perf_counter()
    res = execute(spec, scheduler="local", workers=workers)
    wall = time.perf_counter() - t0             # includes the cluster's start and stop
    div = sum(r["diverged"] for r in res.results)
    return dict(runs=runs, workers=workers or os.cpu_count(), wall_s=wall, runs_per_min=60 * runs / wall,
                tasks=res.tasks, diverged=int(div), projected_10000_s=wall * AIM_RUNS / runs)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m bench.study_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64, help="robots in lock-step (default 64)")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=7, help="timed runs of the batch (the median is reported)")
    ap.add_argument("--runs", type=int, default=0, help="also run a study of this many 2 s runs on a LocalCluster")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None, help="write study_bench.json here")
    args = ap.parse_args([] if argv is None else argv)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    say(f"study_bench: load average {load:.1f} on {os.cpu_count()} CPUs")
    out = dict(load_average=load)
    b = batch_rate(args.batch, args.duration, args.repeats)
    out["batch"] = b
    say(f"[1] N = {b['N']} robots in lock-step, {b['duration']:g} s at 1 kHz: {b['robot_s_per_cpu_s']:.1f} "
        f"robot-s per CPU-s, median of {b['repeats']} (slowest {b['spread_robot_s_per_cpu_s'][0]:.1f}, fastest "
        f"{b['spread_robot_s_per_cpu_s'][1]:.1f}; aim >= {AIM_ROBOT_S_PER_CPU_S:g}); reference route "
        f"{b['reference_robot_s_per_cpu_s']:.2f} -> {b['ratio']:.0f}x; by this thread's CPU time "
        f"{b['thread_robot_s_per_cpu_s']:.1f} ({b['python_threads']} Python threads in the process)")
    if args.runs:
        s = study_rate(args.runs, args.workers)
        out["study"] = s
        say(f"[2] study of {s['runs']} two-second runs on {s['workers']} local workers: {s['wall_s']:.1f} s wall "
            f"({s['runs_per_min']:.0f} runs/min, {s['tasks']} tasks, {s['diverged']} diverged); "
            f"10 000 runs -> {s['projected_10000_s']:.0f} s (aim < {AIM_SECONDS:g} s)")
    rep = Report("study", "Many robots in lock-step and robustness studies (3RUS, 1 kHz, 2 s runs)")
    rep.add(f"N = {b['N']} robots in lock-step, robot-seconds per CPU-second", b["robot_s_per_cpu_s"],
            "robot-s/s", aim=(">=", AIM_ROBOT_S_PER_CPU_S),
            baseline=f"reference numpy route {b['reference_robot_s_per_cpu_s']:.1f} robot-s/s",
            note=f"median of {b['repeats']}, {b['spread_robot_s_per_cpu_s'][0]:.1f}–"
                 f"{b['spread_robot_s_per_cpu_s'][1]:.1f}")
    if args.runs:
        rep.add(f"study of {s['runs']} two-second runs on {s['workers']} local Dask workers, wall time",
                s["wall_s"], "s", aim=("<=", AIM_SECONDS) if s["runs"] >= 10_000 else None,
                note=f"{s['runs_per_min']:.0f} runs/min, {s['tasks']} tasks, {s['diverged']} diverged")
    rep.save()
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "study_bench.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    import sys
    main(sys.argv[1:])
