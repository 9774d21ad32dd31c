"""Benchmark of the PC <-> Main board link on the fast reference circles (T = 1 s).

Figures (default axis configuration from the robot's drive; 3PUS with a
250 kHz pulse limit, its circle peaks at 212 kHz):

* link: host -> board bytes per second as a fraction of 115200 baud
  (10 bits a byte), measured on the pty while the circle runs through the
  emulator; the same for the replies; against the baseline of one segment
  per step, measured in the same run;
* peak step rate per axis (executed pulses);
* step-time error, executed (emulator log) minus ideal: max early, max
  late, RMS;
* planning speed (ideal steps + segments, and with the torque check) as a
  multiple of real time: the circle's duration over the wall time of one
  plan (two threads), median of 41 plans, with the middle half of the
  repeats (a busy machine widens it) and the CPU time over both threads;
* three turns on a noisy link (1 corrupted byte in 1000 each way).

``python -m bench.hardware_bench [--out DIR]`` also writes a PNG of the
step-time errors and step rates.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.board import Board
from hardware.emulator import Emulator
from hardware.framing import OVERHEAD
from hardware.joint_trajectory import JointTrajectory
from hardware.planner import plan

CIRCLES = {"3rus": (0.3, -0.7, 1.0), "3pus": (0.05, -0.5, -1.0)}


def circle(name, T=1.0, n=1001, turns=1):
    robot = load_robot(name)
    rho, z, sx = CIRCLES[name]
    t = np.linspace(0, turns * T, (n - 1) * turns + 1)
    w = 2 * math.pi / T
    c, s, z0 = np.cos(w * t), np.sin(w * t), np.zeros_like(t)
    P_ = np.stack((sx * rho * c, rho * s, z + z0), 1)
    dP = np.stack((-sx * rho * w * s, rho * w * c, z0), 1)
    ddP = np.stack((-sx * rho * w * w * c, -rho * w * w * s, z0), 1)
    ik = inverse_kinematics(robot, P_, dP, ddP)
    return robot, JointTrajectory(t, ik.q, ik.dq, ik.ddq)


def config(name, robot):
    over = {"max_step_rate_hz": 250e3} if name == "3pus" else {}
    return BoardConfig.from_description(robot, **over)


def time_plan(traj, cfg, robot, reps, compiled=True):
    """Wall and CPU time of ``plan`` (compiled kernels, or the numpy reference route), ``reps`` plans.

    Returns dict(med, q1, q3, best, cpu): the median wall time, its quartiles (the middle half
    of the repeats: the spread a busy machine leaves), the fastest, and the median CPU time of
    the process (both threads).  One untimed plan first loads the kernels.
    """
    plan(traj, cfg, clock_hz=10_000_000, robot=robot, compiled=compiled)    # kernels loaded, not timed
    wall, cpu = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        plan(traj, cfg, clock_hz=10_000_000, robot=robot, compiled=compiled)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    q1, med, q3 = statistics.quantiles(wall, n=4) if reps >= 4 else (min(wall), statistics.median(wall), max(wall))
    return dict(med=med, q1=q1, q3=q3, best=min(wall), cpu=statistics.median(cpu))


def run_emulated(name, robot, traj, cfg, **emu_kw):
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]
    emu = Emulator(initial_positions=x0, **emu_kw).start()
    try:
        b = Board(emu.port, cfg, robot=robot)
        b.open()
        b.configure()
        b.activate()
        rep = b.run(traj)
        pl = b.plan(traj, start_positions=x0)
        logs = [emu.step_log(j) for j in range(3)]
        b.close()
    finally:
        emu.stop()
    errs, rates = [], []
    for j, (ticks, _) in enumerate(logs):
        ideal = pl.axes[j].ideal_ticks + rep.start_tick
        errs.append((ticks - ideal) / 10e6)
        rates.append(10e6 / np.diff(ticks).min())
    return rep, pl, logs, errs, rates


def baseline_bytes(pl) -> int:
    """One segment per step (count = 1): the bytes the same pulses would need uncompressed."""
    n = 0
    for a in pl.axes:
        prev = a.start_anchor
        items = []
        for tk, d in zip(a.exec_ticks.tolist(), a.dirs.tolist()):
            items.append((P.head(0, d < 0, False), 1, (tk - prev) << P.FRAC_BITS, 0))
            prev = tk
        for k in range(0, len(items), 20):
            n += len(P.encode("queue_steps", items=items[k:k + 20])[1]) + OVERHEAD
    return n


def report(name, reps, out_dir=None):
    robot, traj = circle(name)
    cfg = config(name, robot)
    fast = time_plan(traj, cfg, None, reps)
    tau = time_plan(traj, cfg, robot, reps)
    med, best, med_tau = fast["med"], fast["best"], tau["med"]
    med_ref = time_plan(traj, cfg, None, max(3, reps // 8), compiled=False)["med"]
    med_ref_tau = time_plan(traj, cfg, robot, 3, compiled=False)["med"]
    rep, pl, logs, errs, rates = run_emulated(name, robot, traj, cfg)
    e = np.concatenate(errs)
    base = baseline_bytes(pl)
    _, three = circle(name, turns=3)
    noisy, *_ = run_emulated(name, robot, three, cfg, byte_error_rate=1e-3, seed=5)
    dur = traj.duration
    lines = [
        f"{name} circle, T = {dur:g} s, {sum(rep.steps_commanded)} steps "
        f"({', '.join(map(str, rep.steps_commanded))}), {sum(rep.n_segments)} segments",
        f"  steps executed == commanded: {rep.steps_executed == rep.steps_commanded}",
        f"  link host->board: {100 * rep.link_utilisation:.1f} % of 115200 baud "
        f"({rep.bytes_sent} bytes, {rep.retransmits} retransmits); replies {100 * rep.reply_link_utilisation:.1f} %",
        f"  baseline one-segment-per-step: {base} bytes = {100 * base * 10 / (115200 * dur):.0f} % "
        f"-> compression {base / rep.bytes_sent:.1f}x",
        f"  noisy link (1e-3 corrupted bytes each way, 3 turns): {100 * noisy.link_utilisation:.1f} %, "
        f"{noisy.retransmits} retransmits, {noisy.board_rejected_bytes} bytes rejected by the board, "
        f"steps executed == commanded: {noisy.steps_executed == noisy.steps_commanded}",
        f"  peak step rate per axis: {', '.join(f'{r / 1e3:.1f}' for r in rates)} kHz",
        f"  step-time error (executed - ideal): max early {-e.min() * 1e6:.2f} µs, "
        f"max late {e.max() * 1e6:.3f} µs, RMS {np.sqrt(np.mean(e ** 2)) * 1e6:.2f} µs",
        f"  planning (wall clock, median of {reps}): {1e3 * med:.1f} ms = {dur / med:.0f}x real time "
        f"(middle half {dur / fast['q3']:.0f}-{dur / fast['q1']:.0f}x, best {dur / best:.0f}x; CPU "
        f"{1e3 * fast['cpu']:.1f} ms over both threads); with the torque check {1e3 * med_tau:.1f} ms = "
        f"{dur / med_tau:.0f}x (middle half {dur / tau['q3']:.0f}-{dur / tau['q1']:.0f}x, CPU {1e3 * tau['cpu']:.1f} ms)",
        f"  numpy reference route (same run): {1e3 * med_ref:.1f} ms = {dur / med_ref:.0f}x; with the torque "
        f"check {1e3 * med_ref_tau:.1f} ms = {dur / med_ref_tau:.0f}x",
    ]
    if out_dir:
        _png(name, logs, errs, out_dir, rep.start_tick)
    return "\n".join(lines), dict(name=name, link=rep.link_utilisation, max_early_us=-e.min() * 1e6,
                                   rms_us=float(np.sqrt(np.mean(e ** 2)) * 1e6), plan_x_rt=dur / med,
                                   plan_tau_x_rt=dur / med_tau, peak_hz=rates, plan_ms=1e3 * med,
                                   plan_tau_ms=1e3 * med_tau, ref_ms=1e3 * med_ref, ref_tau_ms=1e3 * med_ref_tau,
                                   ref_x_rt=dur / med_ref, ref_tau_x_rt=dur / med_ref_tau, reps=reps,
                                   spread=(dur / fast["q3"], dur / fast["q1"]), cpu_ms=1e3 * fast["cpu"],
                                   tau_spread=(dur / tau["q3"], dur / tau["q1"]), tau_cpu_ms=1e3 * tau["cpu"])


def _png(name, logs, errs, out_dir, start_tick):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for j, ((ticks, _), err) in enumerate(zip(logs, errs)):
        t = (ticks - start_tick) / 10e6
        ax[0].plot(t, err * 1e6, ",", label=f"axis {j + 1}")
        mid = 0.5 * (t[1:] + t[:-1])
        ax[1].plot(mid, 1e-3 / np.diff(t), lw=0.6, label=f"axis {j + 1}")
    ax[0].axhline(-25, color="k", lw=0.8, ls="--")
    ax[0].axhline(0, color="k", lw=0.8)
    ax[0].set_ylabel("executed - ideal [µs]")
    ax[0].set_title(f"{name} circle T = 1 s through the emulated board: step times and rates")
    ax[1].set_ylabel("step rate [kHz]")
    ax[1].set_xlabel("t [s]")
    ax[1].legend(loc="upper right")
    fig.tight_layout()
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, f"hardware_{name}_step_times.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"  wrote {path}")


def main(argv=None) -> int:
    """Print the figures; ``argv`` defaults to none (so ``python -m bench`` can call main())."""
    ap = argparse.ArgumentParser(prog="python -m bench.hardware_bench")
    ap.add_argument("--out", default=os.environ.get("OUT", "out"), help="directory for the PNGs")
    ap.add_argument("--reps", type=int, default=41, help="timed plans of each kind (the median is reported)")
    args = ap.parse_args([] if argv is None else argv)
    from .results import Report
    print("hardware: PC <-> Main board link (emulated board on a pty, pyserial host)")
    plan_rep = Report("planning", "Hardware planning speed (fast circles, T = 1 s; circle duration ÷ wall time "
                                  "of a plan on two threads, median)")
    for name in ("3rus", "3pus"):
        text, fig = report(name, args.reps, args.out)
        print(text)
        lo, hi = fig["spread"]
        plan_rep.add(f"planning, {name.upper()} fast circle", fig["plan_x_rt"], "× real time", aim=(">=", 100),
                     baseline=f"numpy reference route {fig['ref_x_rt']:.0f}× (same run)",
                     note=f"{fig['plan_ms']:.1f} ms a plan, median of {fig['reps']} (middle half {lo:.0f}–{hi:.0f}×); "
                          f"CPU {fig['cpu_ms']:.1f} ms over both threads; reference {fig['ref_ms']:.0f} ms")
        lo, hi = fig["tau_spread"]
        plan_rep.add(f"planning with the torque check, {name.upper()} fast circle", fig["plan_tau_x_rt"],
                     "× real time", aim=(">=", 50),
                     baseline=f"numpy reference route {fig['ref_tau_x_rt']:.0f}×; without the check "
                              f"{fig['plan_x_rt']:.0f}× (same run)",
                     note=f"{fig['plan_tau_ms']:.1f} ms a plan, median of {fig['reps']} (middle half "
                          f"{lo:.0f}–{hi:.0f}×); CPU {fig['tau_cpu_ms']:.1f} ms; reference {fig['ref_tau_ms']:.0f} ms")
    plan_rep.save()
    return 0


if __name__ == "__main__":
    import sys
    raise SystemExit(main(sys.argv[1:]))
