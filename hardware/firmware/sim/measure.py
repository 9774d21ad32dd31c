#!/usr/bin/env python3
"""Measure the firmware's step-rate limits and costs on the simulated ATmega2560.

A synthetic load through the real protocol: three axes step at the same
constant rate (the worst case: their interrupts collide on every step) for
`--seconds`; a rate passes when no fault is raised and every rising edge is on
the exact tick of its segment (from the harness's pin log).  The search
doubles then bisects the per-axis rate; the CPU share of the step interrupts
is measured at `--share-rate` (the fast 3RUS circle's 34.8 kHz peak per axis)
or at the largest passing rate if that is lower.  Prints one JSON object.

It builds a variant of the firmware with the rate limits lifted
(build/measure/, MAX_RATE_AXIS=200000) so that the board accepts the probe
rates; everything else is the shipped firmware.

With --add A the segments accelerate and decelerate in turn (interval
change +A, -A, ... in Q12 per step: the step handler also sums the interval),
the heavier case; A = 1 changes the rate by ~2 % over a 4096-step segment.

usage: python3 hardware/firmware/sim/measure.py [--seconds 0.4] [--share-rate 34800] [--add 0]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FW = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(FW.parents[1]))

from hardware import protocol as P          # noqa: E402
from hardware.errors import HardwareError   # noqa: E402
from hardware.link import Link              # noqa: E402

VARIANT = FW / "build" / "measure"
CLOCK_HZ = 2_000_000
LEAD_S = float(os.environ.get("MEASURE_LEAD_S", "0.25"))    # move_start ahead of the board clock
STEP_VECTORS = ("17", "32", "42")           # TIMER1/3/4_COMPA: the step interrupts of axes 1..3
ENTRY_CYCLES = 8                            # interrupt response + vector jump, not seen by simavr's hook


def build() -> tuple:
    cmd = ["make", "-s", "-C", str(FW), f"BUILD={VARIANT}", "CONFIG=-DMAX_RATE_AXIS=200000UL", "all"]
    subprocess.run(cmd, check=True)
    subprocess.run(["make", "-s", "-C", str(FW), "sim"], check=True)
    return VARIANT / "firmware.elf", FW / "build" / "delta-sim"


def _segments(rate: float, seconds: float) -> list:
    """Constant-rate segments (exact Q12 interval) for `seconds`, per axis."""
    interval = round(CLOCK_HZ * 4096 / rate)
    total = int(rate * seconds)
    out = []
    while total > 0:
        n = min(total, P.MAX_COUNT)
        out.append((n, interval))
        total -= n
    return out


def _add(i: int, add: int) -> int:
    """Interval change per step of segment i (alternating sign: the rate stays near `rate`)."""
    return add if i % 2 == 0 else -add


def run_load(elf, harness, rate: float, seconds: float, extra=(), axes=3, add: int = 0) -> dict:
    """One run of three axes at `rate` steps/s each: exactness, faults and the interrupt profile."""
    with tempfile.TemporaryDirectory() as tmp:
        log, stats = Path(tmp) / "edges.txt", Path(tmp) / "stats.json"
        proc = subprocess.Popen([str(harness), str(elf), "--log", str(log), "--stats", str(stats), *extra],
                                stdout=subprocess.PIPE, text=True)
        try:
            port = json.loads(proc.stdout.readline())["port"]
            link = Link(port, 115200, lost_timeout_s=2.0)
            link.open()
            try:
                req = lambda name, items=(), **kw: link.request(name, items, timeout=3.0, **kw)  # noqa: E731
                req("identify")
                for k in range(3):
                    r = req("configure_axis", axis=k, kind=0, steps_per_rev=5000, transmission_micro=10_000_000,
                            dir=1, min_steps=-(2**31 - 1), max_steps=2**31 - 1, max_rate_hz=int(rate * 1.05) + 1,
                            max_accel=10**9)
                    assert r.name == "ack", r
                req("configure_board", watchdog_ms=2000)
                req("enable", axes=7)
                anchor = (req("get_status").fields["clock"] + int(CLOCK_HZ * LEAD_S)) % (1 << 32)
                req("move_start", clock=anchor)
                segs = _segments(rate, seconds)
                items = []
                for i, (n, interval) in enumerate(segs):
                    final = i == len(segs) - 1
                    items += [(P.head(k, False, final), n, interval, _add(i, add)) for k in range(axes)]
                for i in range(0, len(items), 12):          # a few segments per frame, as the host does
                    r = req("queue_steps", items=items[i:i + 12])
                    assert r.name == "ack", r
                t_end = time.monotonic() + 0.25 + seconds + 2.0
                while time.monotonic() < t_end:
                    st = req("get_status").fields
                    if not st["flags"] & P.Flag.MOVING:
                        break
                    time.sleep(0.05)
            finally:
                link.close()
        finally:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=20)
        if os.environ.get("MEASURE_KEEP_LOG"):
            Path(os.environ["MEASURE_KEEP_LOG"]).write_text(log.read_text())
        events = [ln.split() for ln in log.read_text().splitlines() if ln and ln[0] in "SC"]
        prof = json.loads(stats.read_text())
    expect = []
    t = anchor
    for i, (n, interval) in enumerate(segs):
        ticks = P.segment_ticks(t, n, interval, _add(i, add))
        expect += [int(x) for x in ticks]
        t = int(ticks[-1])
    exact = True
    for k in range(axes):
        rises = [int(e[3]) for e in events if e[0] == "S" and e[1] == str(k) and e[2] == "1"]
        exact &= rises == expect
    vec = prof["vectors"]
    isr = sum(vec.get(v, {}).get("cycles", 0) + ENTRY_CYCLES * vec.get(v, {}).get("count", 0) for v in STEP_VECTORS)
    # per step, not per call: one interrupt runs the steps of other axes that are due too
    calls = sum(len([e for e in events if e[0] == "S" and e[2] == "1" and e[1] == str(k)]) for k in range(axes))
    steps_s = seconds                                     # the load's duration; the profile covers the whole run
    return dict(rate_axis=rate, exact=bool(exact), fault=int(st["fault"]), steps=axes * len(expect),
                pos=(st["pos1"], st["pos2"], st["pos3"]), fault_axis=st["fault_axis"],
                vectors={k: v["count"] for k, v in vec.items()}, sim_s=prof["sim_s"],
                isr_cycles_per_step=isr / max(calls, 1),
                isr_share=(isr / max(calls, 1)) * axes * rate / 16e6, load_s=steps_s)


def passes(elf, harness, rate: float, seconds: float, add: int = 0) -> bool:
    """Exact and no fault; an overloaded board (the link lost: the main loop starved) fails."""
    try:
        r = run_load(elf, harness, rate, seconds, add=add)
    except (HardwareError, AssertionError):
        return False
    return r["exact"] and r["fault"] == 0


def search(elf, harness, seconds: float, lo: float = 4000.0, hi: float = 128000.0, add: int = 0) -> float:
    """Largest per-axis rate (steps/s, 3 axes together) that runs exactly, to ~3 %."""
    ok = lo if passes(elf, harness, lo, seconds, add) else 0.0
    if not ok:
        return 0.0
    bad = hi
    while bad / ok > 1.03:
        mid = (ok * bad) ** 0.5
        if passes(elf, harness, mid, seconds, add):
            ok = mid
        else:
            bad = mid
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=0.4, help="duration of each load (default 0.4 s)")
    ap.add_argument("--share-rate", type=float, default=34_800.0,
                    help="per-axis rate for the CPU share (default 34800: the fast 3RUS circle's peak)")
    ap.add_argument("--add", type=int, default=0,
                    help="interval change per step, Q12, alternating in sign per segment (default 0: constant rate)")
    args = ap.parse_args(argv)
    elf, harness = build()
    best = search(elf, harness, args.seconds, add=args.add)
    share_rate = min(args.share_rate, best)
    share = run_load(elf, harness, share_rate, args.seconds, add=args.add)
    size = subprocess.run(["avr-size", "-A", str(FW / "build" / "firmware.elf")], capture_output=True,
                          text=True).stdout
    sec = {ln.split()[0]: int(ln.split()[1]) for ln in size.splitlines() if ln.startswith(".")}
    out = dict(add=args.add, max_rate_axis_3axes=round(best), max_rate_total=round(3 * best),
               share_rate_axis=round(share_rate), share_exact=share["exact"],
               isr_cycles_per_step=round(share["isr_cycles_per_step"], 1),
               isr_cpu_share=round(share["isr_share"], 3),
               flash_bytes=sec.get(".text", 0) + sec.get(".data", 0),
               ram_bytes=sec.get(".data", 0) + sec.get(".bss", 0), ram_total=8192)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
