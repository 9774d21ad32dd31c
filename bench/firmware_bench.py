"""The Main-board firmware's figures, cycle-accurate (the ATmega2560 ELF in simavr): section "firmware".

* maximum aggregate step rate with three axes stepping at once (the worst
  case: their interrupts fall on the same tick at every step), found by
  hardware/firmware/sim/measure.py: the highest rate at which every pulse is
  on its segment's exact tick and no fault is raised, with the host talking
  to the board through the real protocol meanwhile;
* cycles per step of the step interrupts, and their CPU share at that rate;
* the fast 3RUS circle (3 x 34.8 kHz peak) streamed by the real host through
  a build whose identity limits are lifted (so the host does not slow it):
  exact on the pins or not, the CPU share of the step interrupts, the link
  utilisation;
* the same circle as the shipped firmware runs it (its identity's limits:
  the host slows it with --time-scale): the time scale;
* flash and RAM use (avr-size).

Simulated cycles do not depend on the machine's load; the wall-clock lock of
the harness only paces the link.  ``python -m bench firmware_bench``
(~4 min on a quiet machine; progress on a terminal only).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np

from .results import Report

ROOT = Path(__file__).resolve().parents[1]
FW = ROOT / "hardware" / "firmware"
STEP_VECTORS = ("17", "32", "42")       # TIMER1/3/4 COMPA: the step interrupts of axes 1..3
ENTRY_CYCLES = 8                        # interrupt response + vector jump: not seen by simavr's hook
LIFTED = "-DMAX_RATE_AXIS=200000UL -DMAX_RATE_TOTAL=600000UL"


def say(msg: str) -> None:
    if sys.stdout.isatty():
        print(msg, flush=True)


def size(elf) -> dict:
    """Flash (.text + .data) and RAM (.data + .bss) from avr-size -A."""
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, timeout=30).stdout
    sec = {ln.split()[0]: int(ln.split()[1]) for ln in out.splitlines() if ln.startswith(".")}
    return dict(flash=sec.get(".text", 0) + sec.get(".data", 0), ram=sec.get(".data", 0) + sec.get(".bss", 0))


def lifted_build() -> tuple:
    """The firmware with the identity's rate limits lifted (everything else as shipped), and the harness."""
    build = FW / "build" / "lifted"
    subprocess.run(["make", "-s", "-C", str(FW), f"BUILD={build}", f"CONFIG={LIFTED}", "all"], check=True,
                   timeout=300)
    subprocess.run(["make", "-s", "-C", str(FW), "sim"], check=True, timeout=300)
    return build / "firmware.elf", FW / "build" / "delta-sim"


def stream_circle(elf, harness, time_scale: bool) -> dict:
    """Stream the fast 3RUS circle (after declaring its start) through the firmware in simavr."""
    from hardware.board import Board
    from hardware.firmware_sim import FirmwareSim
    sys.path.insert(0, str(ROOT / "tests" / "hardware"))
    from hw_helpers import ROBUST, ROBUST_BOARD, circle_trajectory, config_for   # the tests' circle
    robot, circle = circle_trajectory("3rus")
    cfg = config_for("3rus", **ROBUST)
    x0 = [math.floor(v + 0.5) for v in cfg.to_steps(circle.q[0])]
    sim = FirmwareSim(elf, harness=harness)
    port = sim.start()
    try:
        b = Board(port, cfg, robot=robot, **ROBUST_BOARD)
        b.open()
        try:
            b.home(steps=x0)
            b.configure()
            b.activate()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                job = b.stream(circle, time_scale=time_scale)
            rep = job.wait(60.0)
            ident = b.identity
        finally:
            b.close()
        sim.stop()
        edges, stats = sim.edges(), sim.stats()
    finally:
        sim.cleanup()
    pl = job.plan
    exact = rep.steps_executed == rep.steps_commanded and all(
        np.array_equal(edges.step_ticks[j] + edges.clock_start, pl.axes[j].exec_ticks + job.t0_tick)
        for j in range(3))
    vec = stats["vectors"]
    isr = sum(vec.get(v, {}).get("cycles", 0) + ENTRY_CYCLES * vec.get(v, {}).get("count", 0) for v in STEP_VECTORS)
    steps = sum(rep.steps_executed)
    return dict(exact=bool(exact), share=isr / (rep.duration_s * stats["f_cpu"]), cycles_per_step=isr / max(steps, 1),
                link=rep.link_utilisation, bytes=rep.bytes_sent, retransmits=rep.retransmits,
                time_scale=rep.time_scale, peak=max(rep.peak_step_rate_hz), steps=steps,
                duration=rep.duration_s, max_rate_axis=ident.max_rate_axis, max_rate_total=ident.max_rate_total)


def measure(seconds: float) -> dict:
    """hardware/firmware/sim/measure.py (max aggregate rate, cycles/step, CPU share)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, str(FW / "sim" / "measure.py"), "--seconds", str(seconds)],
                       capture_output=True, text=True, timeout=1800, env=env, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(" ".join(r.stderr.split())[-200:])
    return json.loads(r.stdout.strip().splitlines()[-1])


def report(rep: Report, seconds: float) -> None:
    from hardware import firmware_sim as fs
    if fs.missing_tools():
        rep.add("firmware figures", math.nan, "", note=f"not measured: {fs.toolchain_message()}")
        return
    elf, harness = fs.ensure_built()
    sz = size(elf)
    say("firmware: max aggregate step rate (3 axes on the same ticks) ...")
    try:
        m = measure(seconds)
        rep.add("max aggregate step rate, 3 axes stepping on the same ticks", m["max_rate_total"], "steps/s",
                aim=(">=", 120_000), baseline="Klipper's documented 16 MHz AVR figure: 99 000 steps/s (3 steppers)",
                note=f"{m['max_rate_axis_3axes']} per axis; every pulse on its exact tick, no fault")
        rep.add("step interrupt, cycles per step", m["isr_cycles_per_step"], "cycles",
                note=f"at 3 x {m['share_rate_axis']} steps/s, with the interrupt entry")
        rep.add("CPU share of the step interrupts at that rate", 100 * m["isr_cpu_share"], "%")
    except (RuntimeError, subprocess.SubprocessError, ValueError, OSError) as exc:
        rep.add("max aggregate step rate, 3 axes stepping on the same ticks", math.nan, "steps/s",
                aim=(">=", 120_000), note=f"not measured: {exc}")
    say("firmware: the fast 3RUS circle at full speed (lifted limits) ...")
    try:
        c = stream_circle(*lifted_build(), time_scale=False)
        rep.add("fast 3RUS circle at full speed: CPU share of the step interrupts", 100 * c["share"], "%",
                note=f"{c['steps']} pulses in {c['duration']:.3g} s, peak {c['peak'] / 1e3:.1f} kHz per axis, "
                     f"{c['cycles_per_step']:.0f} cycles/step; pins exact: {c['exact']}")
        rep.add("fast 3RUS circle at full speed: link host to board", 100 * c["link"], "% of 115200 baud",
                note=f"{c['bytes']} bytes, {c['retransmits']} retransmits")
    except Exception as exc:                                 # recorded, not hidden: the figure is missing
        rep.add("fast 3RUS circle at full speed: CPU share of the step interrupts", math.nan, "%",
                note=f"not measured: {type(exc).__name__}: {' '.join(str(exc).split())[:160]}")
    say("firmware: the fast 3RUS circle within the shipped identity ...")
    try:
        c = stream_circle(elf, harness, time_scale=True)
        rep.add("fast 3RUS circle within the identity's limits: time scale", c["time_scale"], "x",
                note=f"identity {c['max_rate_axis']} steps/s per axis, {c['max_rate_total']} in total; "
                     f"CPU share {100 * c['share']:.1f} %, link {100 * c['link']:.1f} %; pins exact: {c['exact']}")
    except Exception as exc:
        rep.add("fast 3RUS circle within the identity's limits: time scale", math.nan, "x",
                note=f"not measured: {type(exc).__name__}: {' '.join(str(exc).split())[:160]}")
    rep.add("flash use", sz["flash"], "bytes", aim=("<=", 253_952), note="of 256 KB (8 KB bootloader)")
    rep.add("RAM use (data + bss)", sz["ram"], "bytes", aim=("<=", 8192), note="of 8 KB; the rest is the stack")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.firmware_bench")
    ap.add_argument("--seconds", type=float, default=0.3, help="length of each step-rate probe (default 0.3 s)")
    args = ap.parse_args([] if argv is None else argv)
    rep = Report("firmware", "Main-board firmware (ATmega2560 in simavr, cycle-accurate: the chip's figures)")
    report(rep, args.seconds)
    for f in rep.figures:
        print(f"  {f.name}: {f.value:g} {f.unit}" + (f" ({f.note})" if f.note else ""))
    rep.save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
