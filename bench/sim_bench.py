"""Simulator benchmark (issue 3): real-time factor of closed-loop runs, and the literal plant.

For the 3RUS, model 1, control at 1 kHz (ZOH), text gains, exact plant, on
the reference circle from the thesis start point:

1. accuracy match — a PD torque history (``--calibrate`` s) is replayed
   open-loop on the production ``Plant`` (its default fixed-step RK4), on a
   tight reference (``Plant`` with DOP853, rtol 1e-12) and on the literal
   ``BaumgartePlant`` (the thesis's 24-state DAE, dense inverses, RK45 like
   ode45) at a ladder of tolerances; the loosest rtol whose platform error is
   no larger than the Plant's is "the same accuracy";
2. real-time factor (simulated s per wall s, end to end: IK of the path,
   controller, plant, recording) of a ``--duration`` s run per controller
   (pd, pid, smc, rbf-smc), median of ``--repeats``;
3. the literal closed loop with the same controller at the matched
   tolerance (a shorter ``--literal-duration`` run: it is slow), per
   simulated second, and the ratio literal / Plant, both measured here;
4. where the time goes: a cProfile of one PD run split into controller,
   plant integration and recording, with the hottest functions;
5. robots in lock-step: ``sim.batch.run_batch`` (N = 64 by default, one
   compiled call, the aim ≥ 100 robot-s per CPU-s) against the batched Plant
   driven by ``simulate`` (numpy, K robots per call) in the same run.

``python -m bench.sim_bench [--quick] [--out DIR]``; ``--out`` writes
``sim_bench.json`` and ``sim_bench.png``.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from delta_core.control import make_controller
from delta_core.progress import Progress
from delta_core.robot import load_robot
from delta_core.sim import Plant, simulate
from delta_core.sim.baumgarte import BaumgartePlant
from delta_core.sim.baumgarte import simulate as simulate_literal

from .results import Report

CONTROLLERS = ("pd", "pid", "smc", "rbf-smc")
AIM_LOCKSTEP = 100.0     # robot-s per CPU-s at N = 64 (issue 11)
RTOL_LADDER = (1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
AIM_RTF, AIM_RATIO = 10.0, 10.0


class _Circle:
    """Fallback 3RUS reference circle (0.3 cos 2πt, 0.3 sin 2πt, −0.7) if delta_core.trajectory is absent."""

    def evaluate(self, t):
        t = np.asarray(t, float)
        w = 2.0 * math.pi
        c, s, z = np.cos(w * t), np.sin(w * t), np.zeros_like(t)
        return (np.stack((0.3 * c, 0.3 * s, z - 0.7), -1), np.stack((-0.3 * w * s, 0.3 * w * c, z), -1),
                np.stack((-0.3 * w * w * c, -0.3 * w * w * s, z), -1))


def reference_path(desc):
    try:
        from delta_core.trajectory import reference
    except ImportError:
        return _Circle(), "fallback circle"
    return reference(desc, 1.0), "delta_core.trajectory.reference(desc, 1.0)"


def say(msg: str) -> None:
    print(msg, flush=True)


def progress(label: str):
    """A progress callback (fraction 0..1) drawn on a terminal only."""
    bar = Progress("  " + label)

    def cb(frac):
        bar.update(frac)
        if frac >= 1.0:
            bar.close()
    return cb


def replay(plant, P0, tau, dt):
    """Open-loop replay of a ZOH torque history; (platform path, CPU s of the steps, final state)."""
    st = plant.initial_state(P0)
    X = [plant.platform(st)]
    cpu = 0.0
    for k in range(len(tau) - 1):
        c0 = time.process_time()
        st = plant.step(st, tau[k], dt)
        cpu += time.process_time() - c0
        X.append(plant.platform(st))
    return np.array(X), cpu, st


def calibrate(desc, path, P0, duration, dt):
    """Match the literal plant's tolerance to the Plant's accuracy (open-loop replay error)."""
    res = simulate(desc, make_controller("pd", desc, 1, "text"), path, duration, 1.0 / dt, P0=P0, plant=Plant(desc))
    x_ref, _, _ = replay(Plant(desc, method="adaptive", rtol=1e-12, atol=1e-14), res.x[0], res.tau, dt)
    x_rk4, wall_rk4, _ = replay(Plant(desc), res.x[0], res.tau, dt)
    err_plant = float(np.linalg.norm(x_rk4 - x_ref, axis=1).max())
    say(f"  Plant (RK4, 1 step per tick): replay error {err_plant:.2e} m, "
        f"{1e6 * wall_rk4 / (len(res.t) - 1):.0f} µs CPU per tick")
    ladder = []
    chosen = None
    for rtol in RTOL_LADDER:
        lit = BaumgartePlant(desc, rtol=rtol, atol=rtol * 1e-2)
        x_lit, wall, st = replay(lit, res.x[0], res.tau, dt)
        err = float(np.linalg.norm(x_lit - x_ref, axis=1).max())
        f, v = lit.constraint_residual(st)
        ticks = len(res.t) - 1
        ladder.append(dict(rtol=rtol, error_m=err, us_per_tick=1e6 * wall / ticks, rhs_per_tick=st.nfev / ticks,
                           final_f=f, final_phids=v))
        say(f"  literal RK45 rtol {rtol:.0e}: replay error {err:.2e} m, {1e6 * wall / ticks:.0f} µs CPU per tick, "
            f"{st.nfev / ticks:.1f} RHS evaluations per tick, drift |f| {f:.1e}, |Φṡ| {v:.1e}")
        if err <= err_plant:
            chosen = rtol
            break
    if chosen is None:
        chosen = RTOL_LADDER[-1]
        say(f"  (no rung reached the Plant's {err_plant:.1e} m; using rtol {chosen:.0e})")
    plant_only_ratio = ladder[-1]["us_per_tick"] / (1e6 * wall_rk4 / (len(res.t) - 1))
    return dict(plant_error_m=err_plant, plant_us_per_tick=1e6 * wall_rk4 / (len(res.t) - 1),
                ladder=ladder, rtol=chosen, plant_only_ratio=plant_only_ratio)


def timed_run(fn):
    """(result, wall s, CPU s): CPU time is what to trust on a loaded machine."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = fn()
    return res, time.perf_counter() - t0, time.process_time() - c0


PROFILE_BLOCKS = (
    ("whole run: closed_loop.simulate", "closed_loop.py:simulate"),
    ("desired path: IK up front", "closed_loop.py:desired_joints"),
    ("controller.update", "base.py:update"),
    ("  design-model terms (model_terms)", "base.py:model_terms"),
    ("plant.step", "plant.py:step"),
    ("  compiled RK4 (numba)", "integrators.py:_compiled"),
    ("  numpy RK4", "integrators.py:_numpy"),
    ("  disturbance rows", "plant.py:disturbance_rows"),
    ("recording: plant.observe (s, ṡ per tick)", "plant.py:observe"),
    ("recording: plant.residuals (drift, batched at the end)", "plant.py:residuals"),
)


def profile_split(desc, path, P0, duration, dt, plant):
    """cProfile a PD run; cumulative µs per tick of the big blocks and the hottest functions."""
    prof = cProfile.Profile()
    ctl = make_controller("pd", desc, 1, "text")
    prof.enable()
    simulate(desc, ctl, path, duration, 1.0 / dt, P0=P0, plant=plant)
    prof.disable()
    st = pstats.Stats(prof)
    ticks = int(round(duration / dt))
    cum = {}
    for (file, line, func), (cc, nc, tt, ct, callers) in st.stats.items():
        key = f"{Path(file).parent.name}/{Path(file).name}:{func}"
        cum[key] = (nc, tt, ct)
    total = sum(v[1] for v in cum.values())
    blocks = {}
    for label, suffix in PROFILE_BLOCKS:
        hits = [v for k, v in cum.items() if k.endswith(suffix)]
        if hits:
            blocks[label] = dict(calls=hits[0][0], cum_us_per_tick=1e6 * hits[0][2] / ticks)
    hottest = sorted(cum.items(), key=lambda kv: -kv[1][1])[:12]
    return dict(ticks=ticks, total_s=total, blocks=blocks,
                hottest=[dict(function=k, calls=v[0], self_us_per_tick=1e6 * v[1] / ticks,
                              share=v[1] / total) for k, v in hottest])


def micro_timings(desc, P0, number=1000, repeat=5):
    """Per-call cost of the pieces of one control tick, without a profiler (µs, min and median)."""
    import timeit

    from delta_core.control import JointMeasurement, JointTarget
    from delta_core.sim.plant import PlantState

    pl = Plant(desc)
    st0 = pl.initial_state(P0)
    st = PlantState(0.0, st0.q, st0.dq + 0.1)
    tau = np.array([-4.0, -1.3, -1.5])
    ctl = make_controller("pd", desc, 1, "text")
    tg, ms = JointTarget(st.q, st.dq, np.zeros(3)), JointMeasurement(st.q, st.dq)
    ctl.update(0.0, tg, ms)
    items = {
        "Plant.step (one RK4 step, ZOH torque)": lambda: pl.step(st, tau, 1e-3),
        "Plant.observe (recording s, ṡ)": lambda: pl.observe(st),
        "PD controller.update": lambda: ctl.update(0.0, tg, ms),
        "  controller.model_terms (M̄, C̄, ḡ + conditioning)": lambda: ctl.model_terms(
            np.atleast_2d(st.q), np.atleast_2d(st.dq)),
    }
    try:
        from delta_core.dynamics import compiled
        if getattr(compiled, "HAVE_NUMBA", False):
            p = compiled.packed(desc)
            q, dq, d3 = np.array(st.q, float), np.array(st.dq, float), np.zeros((3, 12))
            items["  compiled.rk4_step (4 kernel evaluations)"] = lambda: compiled.rk4_step(
                p, 1, q, dq, tau, 1.0, d3, 1e-3)
            items["  compiled.acceleration (one evaluation)"] = lambda: compiled.acceleration(
                p, 1, q, dq, tau, 1.0, d3[0])
            items["  compiled.kernel (FK, R, Ṙ, M̄, C̄, ḡ)"] = lambda: compiled.kernel(p, 1, q, dq)
    except (ImportError, AttributeError):   # the numpy-only build has no kernel to time
        pass
    lit = BaumgartePlant(desc)
    bs = lit.initial_state(P0)
    s2, ds2 = bs.s[None], bs.ds[None] + 0.01
    items["literal: one xvdot evaluation (dense M, C, g, Φ, inv(D))"] = lambda: lit.acceleration(
        0.0, s2, ds2, tau[None])
    out = {}
    for k, f in items.items():
        f()
        ts = [timeit.timeit(f, number=number) / number for _ in range(repeat)]
        out[k] = dict(min_us=1e6 * min(ts), median_us=1e6 * statistics.median(ts))
    return out


def batched_rtf(desc, path, P0, duration, dt, K):
    plant = Plant(desc, scale=np.ones(K))
    _, wall, cpu = timed_run(lambda: simulate(desc, make_controller("pd", desc, 1, "text"), path, duration,
                                              1.0 / dt, P0=P0, plant=plant))
    return K * duration / wall, K * duration / cpu


def lockstep_rate(desc, path, P0, duration, dt, N, repeats=5):
    """Robot-seconds per (wall, CPU) second of ``sim.batch.run_batch``: N robots (exact plants, PD, text
    gains) in one compiled call, the study engine (issue 11's "many robots"): after a warm-up pass of all N,
    the median of ``repeats`` runs."""
    from delta_core.sim.batch import BatchCase, run_batch
    cases = [BatchCase(desc, controller="pd", gains="text") for _ in range(N)]
    run_batch(desc, cases[:1], path, 0.01, 1.0 / dt, t_from=0.0, P0=P0)      # compile / load the cache
    run_batch(desc, cases, path, min(duration, 0.2), 1.0 / dt, t_from=0.0, P0=P0)   # warm: all N robots
    runs = [timed_run(lambda: run_batch(desc, cases, path, duration, 1.0 / dt, t_from=0.0, P0=P0))
            for _ in range(repeats)]
    wall, cpu = float(np.median([r[1] for r in runs])), float(np.median([r[2] for r in runs]))
    return N * duration / wall, N * duration / cpu


def write_png(out: Path, results: dict) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(results["controllers"])
    series = [("Plant (minimal coordinates, RK4 at 1 kHz)", [results["controllers"][n]["Plant"]["rtf_cpu"] for n in names])]
    series.append((f"literal Baumgarte DAE (RK45, rtol {results['calibration']['rtol']:.0e})",
                   [results["controllers"][n]["literal"]["rtf_cpu"] for n in names]))
    x = np.arange(len(names))
    wbar = 0.8 / len(series)
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    for i, (label, vals) in enumerate(series):
        ax.bar(x + (i - (len(series) - 1) / 2) * wbar, vals, wbar, label=label)
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="real time")
    ax.axhline(AIM_RTF, color="r", lw=0.8, ls="--", label=f"aim RTF {AIM_RTF:g}")
    ax.set_yscale("log")
    ax.set_xticks(x, names)
    ax.set_ylabel("real-time factor (simulated s / CPU s)")
    ax.set_title("3RUS model 1, 1 kHz ZOH control, exact plant (median)")
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=8, frameon=False)
    p = out / "sim_bench.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def plant_variants(desc):
    """The production Plant, and its numpy reference route when the compiled kernel exists."""
    out = {"Plant": lambda: Plant(desc)}
    if "use_compiled" in getattr(Plant, "__dataclass_fields__", {}):
        out["Plant numpy route"] = lambda: Plant(desc, use_compiled=False)
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(prog="python -m bench.sim_bench", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="closed-loop run per controller, s")
    ap.add_argument("--literal-duration", type=float, default=0.2, help="literal closed-loop run, s")
    ap.add_argument("--calibrate", type=float, default=0.2, help="replay window of the accuracy match, s")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64, help="robots in lock-step for the batched figures")
    ap.add_argument("--quick", action="store_true", help="short smoke run (0.3 s, 1 repeat)")
    ap.add_argument("--out", type=Path, default=None, help="directory for sim_bench.json / .png")
    args = ap.parse_args([] if argv is None else argv)
    if args.quick:
        args.duration, args.literal_duration, args.calibrate, args.repeats, args.batch = 0.3, 0.05, 0.05, 1, 8
    dt = 1e-3
    desc = load_robot("3rus")
    path, path_src = reference_path(desc)
    P0 = (0.31, -0.01, -0.695)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    say(f"sim_bench: 3RUS model 1, exact plant, 1 kHz ZOH, text gains; path {path_src}; start {P0}; "
        f"load average {load:.1f} on {os.cpu_count()} CPUs (RTF by wall and by process CPU time)")
    # warm-up: the compiled kernel (numba, cached) and the imports are not part of a run
    simulate(desc, make_controller("pd", desc, 1, "text"), path, 0.01, 1.0 / dt, P0=P0, plant=Plant(desc))

    say(f"[1/5] accuracy match over a {args.calibrate:g} s PD torque replay")
    cal = calibrate(desc, path, P0, args.calibrate, dt)
    rtol = cal["rtol"]
    say(f"  -> literal plant at rtol {rtol:.0e} (atol {rtol * 1e-2:.0e}); plant-only cost ratio "
        f"literal/Plant = {cal['plant_only_ratio']:.1f}x (CPU time of the steps alone)")

    variants = plant_variants(desc)
    results = dict(calibration=cal, controllers={}, duration=args.duration, load_average=load,
                   literal_duration=args.literal_duration, repeats=args.repeats, path=path_src)
    say(f"[2/5] + [3/5] closed loop: {' and '.join(variants)} (the latter with pd only) {args.duration:g} s, "
        f"literal {args.literal_duration:g} s, per controller, median of {args.repeats}")
    for name in CONTROLLERS:
        row = {}
        mine = {v: make for v, make in variants.items() if v == "Plant" or name == "pd"}
        runs = {v: ([], []) for v in mine}
        lit_runs, dev = ([], []), 0.0
        for r in range(args.repeats):
            for v, make in mine.items():
                res, w, c = timed_run(lambda: simulate(
                    desc, make_controller(name, desc, 1, "text"), path, args.duration, 1.0 / dt, P0=P0,
                    plant=make(), progress=progress(f"{name} {v} run {r + 1}/{args.repeats}")))
                runs[v][0].append(w)
                runs[v][1].append(c)
                if v == "Plant":
                    ref_x = res.x
            lit, lw, lc = timed_run(lambda: simulate_literal(
                desc, make_controller(name, desc, 1, "text"), path, args.literal_duration, 1.0 / dt, P0=P0,
                plant=BaumgartePlant(desc, rtol=rtol, atol=rtol * 1e-2),
                progress=progress(f"{name} literal run {r + 1}/{args.repeats}")))
            lit_runs[0].append(lw)
            lit_runs[1].append(lc)
            dev = max(dev, float(np.linalg.norm(lit.x - ref_x[:len(lit.t)], axis=1).max()))
        lrtf_w = args.literal_duration / statistics.median(lit_runs[0])
        lrtf_c = args.literal_duration / statistics.median(lit_runs[1])
        row["literal"] = dict(rtf_wall=lrtf_w, rtf_cpu=lrtf_c)
        line = [f"  {name:8s}"]
        for v in mine:
            rtf_w = args.duration / statistics.median(runs[v][0])
            rtf_c = args.duration / statistics.median(runs[v][1])
            row[v] = dict(rtf_wall=rtf_w, rtf_cpu=rtf_c, ratio_wall=rtf_w / lrtf_w, ratio_cpu=rtf_c / lrtf_c,
                          rtf_wall_all=[args.duration / x for x in runs[v][0]])
            line.append(f"{v}: RTF {rtf_w:6.2f} wall / {rtf_c:6.2f} CPU, ratio {rtf_c / lrtf_c:6.1f}x")
        line.append(f"literal: RTF {lrtf_w:.4f} / {lrtf_c:.4f} CPU ({1 / lrtf_c:.1f} CPU s per simulated s)")
        line.append(f"paths differ by {dev:.1e} m")
        row["max_platform_difference_m"] = dev
        results["controllers"][name] = row
        say(" | ".join(line))

    say("[4/5] where the time goes: per-call cost (no profiler), then a cProfile of a PD run "
        "(µs per control tick; the profiler inflates times, the shares hold)")
    micro = micro_timings(desc, P0, number=200 if args.quick else 1000)
    results["micro_us"] = micro
    for k, v in micro.items():
        say(f"    {k:60s} {v['min_us']:8.1f} µs min, {v['median_us']:8.1f} µs median")
    results["profile"] = {}
    for v, make in variants.items():
        prof = profile_split(desc, path, P0, min(0.3, args.duration), dt, make())
        results["profile"][v] = prof
        say(f"  {v}:")
        for k, b in prof["blocks"].items():
            say(f"    {k:58s} {b['cum_us_per_tick']:8.0f} µs/tick  ({b['calls']} calls)")
        say("    hottest functions (self time):")
        for h in prof["hottest"][:8]:
            say(f"      {h['function']:58s} {h['self_us_per_tick']:7.0f} µs/tick {100 * h['share']:5.1f} %")

    say(f"[5/5] batched: {args.batch} robots in lock-step (PD, {min(0.3, args.duration):g} s)")
    bw, bc = batched_rtf(desc, path, P0, min(0.3, args.duration), dt, args.batch)
    lw, lc = lockstep_rate(desc, path, P0, args.duration, dt, args.batch, max(args.repeats, 5))
    results["batched"] = dict(K=args.batch, aggregate_rtf_wall=bw, aggregate_rtf_cpu=bc,
                              lockstep_wall=lw, lockstep_cpu=lc)
    say(f"  batched Plant (simulate): aggregate RTF {bw:.2f} wall / {bc:.2f} CPU (robot-seconds per second)")
    say(f"  sim.batch.run_batch ({args.duration:g} s): {lw:.1f} wall / {lc:.1f} CPU robot-s per s "
        f"(aim >= {AIM_LOCKSTEP:g} at N = 64)")

    rep = Report("sim", "Closed loop (3RUS model 1, exact plant, 1 kHz, text gains)")
    for name, row in results["controllers"].items():
        rep.add(f"real-time factor by CPU time, {name}", row["Plant"]["rtf_cpu"], "×", aim=(">=", AIM_RTF),
                baseline=f"literal Baumgarte DAE {row['literal']['rtf_cpu']:.4f}×")
        rep.add(f"… ratio to the literal DAE at the same accuracy, {name}", row["Plant"]["ratio_cpu"], "×",
                aim=(">=", AIM_RATIO))
    rep.add(f"N = {args.batch} robots in lock-step (sim.batch, PD, exact plants), robot-seconds per CPU-second",
            lc, "robot-s/s", aim=(">=", AIM_LOCKSTEP) if args.batch == 64 else None,
            baseline=f"batched numpy Plant through simulate, K = {args.batch}: {bc:.1f} robot-s/s (same run)")
    rep.save()
    rtfs = [v["Plant"]["rtf_cpu"] for v in results["controllers"].values()]
    ratios = [v["Plant"]["ratio_cpu"] for v in results["controllers"].values()]
    say(f"summary (CPU time): Plant RTF {min(rtfs):.2f}–{max(rtfs):.2f} (aim ≥ {AIM_RTF:g}: "
        f"{'met' if min(rtfs) >= AIM_RTF else 'NOT met'}); ratio to the literal DAE "
        f"{min(ratios):.0f}–{max(ratios):.0f}x (aim ≥ {AIM_RATIO:g}x: "
        f"{'met' if min(ratios) >= AIM_RATIO else 'NOT met'}); Plant accuracy {cal['plant_error_m']:.1e} m "
        f"over {args.calibrate:g} s, literal at rtol {rtol:.0e}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "sim_bench.json").write_text(json.dumps(results, indent=2, default=float))
        say(f"wrote {args.out / 'sim_bench.json'} and {write_png(args.out, results)}")
    return results


if __name__ == "__main__":
    main(sys.argv[1:])
