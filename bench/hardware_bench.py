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
  multiple of real time: median of repeated runs;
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
from pathlib import Path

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
    """(median, best) wall time of ``plan`` (compiled kernels, or the numpy reference route)."""
    plan(traj, cfg, clock_hz=10_000_000, robot=robot, compiled=compiled)    # kernels loaded, not timed
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        plan(traj, cfg, clock_hz=10_000_000, robot=robot, compiled=compiled)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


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
    med, best = time_plan(traj, cfg, None, reps)
    med_tau, _ = time_plan(traj, cfg, robot, max(3, reps // 3))
    med_ref, _ = time_plan(traj, cfg, None, max(3, reps // 5), compiled=False)
    med_ref_tau, _ = time_plan(traj, cfg, robot, 3, compiled=False)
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
        f"  planning (median of {reps}): {1e3 * med:.1f} ms = {dur / med:.0f}x real time "
        f"(best {dur / best:.0f}x); with the torque check {1e3 * med_tau:.1f} ms = {dur / med_tau:.0f}x",
        f"  numpy reference route (same run): {1e3 * med_ref:.1f} ms = {dur / med_ref:.0f}x; with the torque "
        f"check {1e3 * med_ref_tau:.1f} ms = {dur / med_ref_tau:.0f}x",
    ]
    if out_dir:
        _png(name, logs, errs, out_dir, rep.start_tick)
    return "\n".join(lines), dict(name=name, link=rep.link_utilisation, max_early_us=-e.min() * 1e6,
                                   rms_us=float(np.sqrt(np.mean(e ** 2)) * 1e6), plan_x_rt=dur / med,
                                   plan_tau_x_rt=dur / med_tau, peak_hz=rates, plan_ms=1e3 * med,
                                   plan_tau_ms=1e3 * med_tau, ref_ms=1e3 * med_ref, ref_tau_ms=1e3 * med_ref_tau,
                                   ref_x_rt=dur / med_ref, ref_tau_x_rt=dur / med_ref_tau)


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


# ------------------------------------------------------------------ the firmware board (simavr)

FW_STEP_VECTORS = ("17", "32", "42")        # TIMER1/3/4 COMPA: the step interrupts of axes 1..3
FW_ISR_ENTRY_CYCLES = 8                     # hardware entry + RETI, not seen by simavr's vector hook


def firmware_size(elf) -> dict:
    """Flash and RAM use from avr-size (program = .text + .data, data = .data + .bss)."""
    import re
    import subprocess
    out = subprocess.run(["avr-size", "--format=avr", "--mcu=atmega2560", str(elf)], capture_output=True,
                         text=True, timeout=30).stdout
    prog = re.search(r"Program:\s+(\d+) bytes", out)
    data = re.search(r"Data:\s+(\d+) bytes", out)
    return dict(flash=int(prog.group(1)) if prog else math.nan, ram=int(data.group(1)) if data else math.nan)


def _firmware_run(traj, cfg, robot, x0, elf=None, harness=None):
    """Stream ``traj`` through the firmware in simavr: (RunReport, plan, t0 tick, edges, stats)."""
    from hardware.firmware_sim import FirmwareSim
    sim = FirmwareSim(elf, harness=harness)
    port = sim.start()
    try:
        b = Board(port, cfg, robot=robot, start_delay_s=0.35, horizon_s=0.6, urgent_s=0.45)
        b.open()
        try:
            b.home(steps=x0)
            b.configure()
            b.activate()
            job = b.stream(traj)
            rep = job.wait(traj.duration * 3 + 10)
        finally:
            b.close()
        sim.stop()
        return rep, job.plan, job.t0_tick, sim.edges(), sim.stats()
    finally:
        sim.cleanup()


def _pins_exact(pl, t0, edges) -> bool:
    return all(np.array_equal(edges.step_ticks[j], pl.axes[j].exec_ticks + t0) for j in range(3))


def max_aggregate_rate(elf, harness, rates=(20e3, 30e3, 40e3, 50e3, 60e3, 70e3, 80e3), hold_s=0.25):
    """Highest per-axis rate r (three axes at r at once) whose pulses land exactly on the planned ticks.

    A build with raised identity limits (so that the board accepts the rates
    under test); each trial ramps to r, holds it ``hold_s`` and comes back.
    """
    best, notes = 0.0, []
    for r in rates:
        cfg = BoardConfig().with_axes(max_step_rate_hz=min(r * 1.2, 200e3), max_accel_steps_s2=2e7,
                                      min_steps=-10 ** 7, max_steps=10 ** 7)
        spu = cfg.steps_per_unit[0]
        T = hold_s + 0.1
        t = np.linspace(0, T, 401)
        v = r / spu
        ramp = 0.05                                      # 50 ms smooth ramps up and down
        u = np.clip(np.minimum(t, T - t) / ramp, 0, 1)
        vel = v * (u * u * (3 - 2 * u))
        q = np.concatenate(([0.0], np.cumsum(0.5 * (vel[1:] + vel[:-1]) * np.diff(t))))
        q3 = np.stack([q, q, q], 1)
        traj = JointTrajectory(t, q3, np.stack([vel] * 3, 1))
        try:
            rep, pl, t0, edges, _ = _firmware_run(traj, cfg, None, (0, 0, 0), elf, harness)
            ok = rep.steps_executed == rep.steps_commanded and _pins_exact(pl, t0, edges)
        except Exception as exc:                         # the trial's outcome is the figure
            ok = False
            notes.append(f"{r / 1e3:.0f} kHz: {type(exc).__name__}: {' '.join(str(exc).split())[:120]}")
        print(f"  firmware, 3 axes at {r / 1e3:.0f} kHz each: {'exact' if ok else 'FAILED'}", flush=True)
        if not ok:
            break
        best = r
    return 3 * best, notes


def firmware_report(rep_out) -> None:
    """Figures of the ATmega2560 firmware in simavr (cycle-accurate: the chip's figures)."""
    from hardware import firmware_sim as fs
    if fs.missing_tools():
        print(f"  firmware: skipped ({fs.toolchain_message()})")
        rep_out.add("firmware figures", math.nan, "", note=f"not measured: {fs.toolchain_message()}")
        return
    elf, harness = fs.ensure_built()
    size = firmware_size(elf)
    rep_out.add("flash use", size["flash"], "bytes", aim=("<=", 253_952), note="of 256 KB (8 KB bootloader)")
    rep_out.add("RAM use (data + bss)", size["ram"], "bytes", aim=("<=", 8192), note="of 8 KB")
    print(f"  firmware: flash {size['flash']} B, RAM {size['ram']} B", flush=True)
    robot, traj = circle("3rus")
    cfg = config("3rus", robot).with_axes()
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(traj.q[0])]
    try:
        rep, pl, t0, edges, stats = _firmware_run(traj, cfg, robot, x0)
        vec = stats["vectors"]
        isr = sum(vec.get(v, {}).get("cycles", 0) + FW_ISR_ENTRY_CYCLES * vec.get(v, {}).get("count", 0)
                  for v in FW_STEP_VECTORS)
        share = isr / (traj.duration * stats["f_cpu"])
        exact = rep.steps_executed == rep.steps_commanded and _pins_exact(pl, t0, edges)
        rep_out.add("CPU share of the step interrupts, fast 3RUS circle", 100 * share, "%",
                    note=f"{sum(rep.steps_commanded)} pulses in {traj.duration:g} s; pins exact: {exact}")
        rep_out.add("link host→board, fast 3RUS circle", 100 * rep.link_utilisation, "% of 115200 baud",
                    note=f"{rep.bytes_sent} bytes, {rep.retransmits} retransmits")
        print(f"  firmware circle: step ISRs {100 * share:.1f} % CPU, link {100 * rep.link_utilisation:.1f} %, "
              f"exact on the pins: {exact}", flush=True)
    except Exception as exc:                             # recorded, not hidden: the figure is missing
        msg = " ".join(str(exc).split())[:160]
        print(f"  firmware circle: FAILED ({type(exc).__name__}: {msg})", flush=True)
        rep_out.add("CPU share of the step interrupts, fast 3RUS circle", math.nan, "%",
                    note=f"not measured: {type(exc).__name__}: {msg}")
    fast_build = Path(os.environ.get("BENCH_OUT", "out/bench")) / "firmware-fast-limits"
    import subprocess
    r = subprocess.run(["make", "-s", "-C", str(fs.FIRMWARE_DIR), f"BUILD={fast_build.resolve()}", "all", "sim",
                        "CONFIG=-DMAX_RATE_AXIS=200000UL -DMAX_RATE_TOTAL=600000UL"],
                       capture_output=True, text=True, timeout=300)
    if r.returncode != 0:
        rep_out.add("max aggregate step rate, 3 axes", math.nan, "steps/s", aim=(">=", 120_000),
                    note=f"not measured: build failed: {r.stderr.strip()[-160:]}")
        return
    total, notes = max_aggregate_rate(fast_build.resolve() / "firmware.elf", fast_build.resolve() / "delta-sim")
    rep_out.add("max aggregate step rate, 3 axes stepping at once", total, "steps/s", aim=(">=", 120_000),
                baseline="Klipper's documented 16 MHz AVR figure: 99 000 steps/s (3 steppers)",
                note="highest 3 x r with every pulse on its planned tick (10 kHz steps); " + "; ".join(notes))


def main(argv=None) -> int:
    """Print the figures; ``argv`` defaults to none (so ``python -m bench`` can call main())."""
    ap = argparse.ArgumentParser(prog="python -m bench.hardware_bench")
    ap.add_argument("--out", default=os.environ.get("OUT", "out"), help="directory for the PNGs")
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--no-firmware", action="store_true", help="skip the firmware figures (simavr)")
    ap.add_argument("--firmware-only", action="store_true", help="only the firmware figures")
    args = ap.parse_args([] if argv is None else argv)
    from .results import Report
    if args.firmware_only:
        fw_rep = Report("firmware", "Main-board firmware (ATmega2560 in simavr, cycle-accurate: the chip's figures)")
        firmware_report(fw_rep)
        fw_rep.save()
        return 0
    print("hardware: PC <-> Main board link (emulated board on a pty, pyserial host)")
    plan_rep = Report("planning", "Hardware planning speed (fast circles, T = 1 s; wall clock, median)")
    for name in ("3rus", "3pus"):
        text, fig = report(name, args.reps, args.out)
        print(text)
        plan_rep.add(f"planning, {name.upper()} fast circle", fig["plan_x_rt"], "× real time", aim=(">=", 100),
                     baseline=f"numpy reference route {fig['ref_x_rt']:.0f}× (same run)",
                     note=f"{fig['plan_ms']:.1f} ms a plan (reference {fig['ref_ms']:.0f} ms)")
        plan_rep.add(f"planning with the torque check, {name.upper()} fast circle", fig["plan_tau_x_rt"],
                     "× real time", aim=(">=", 50),
                     baseline=f"numpy reference route {fig['ref_tau_x_rt']:.0f}×; without the check "
                              f"{fig['plan_x_rt']:.0f}× (same run)",
                     note=f"{fig['plan_tau_ms']:.1f} ms a plan (reference {fig['ref_tau_ms']:.0f} ms)")
    plan_rep.save()
    if not args.no_firmware:
        print("hardware: the ATmega2560 firmware in simavr (cycle-accurate)")
        fw_rep = Report("firmware", "Main-board firmware (ATmega2560 in simavr, cycle-accurate: the chip's figures)")
        firmware_report(fw_rep)
        fw_rep.save()
    return 0


if __name__ == "__main__":
    import sys
    raise SystemExit(main(sys.argv[1:]))
