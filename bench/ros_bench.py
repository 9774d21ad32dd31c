"""ROS benchmark (issues 4, 11): the node suite's loop speed and real-time behaviour.

Measured in one run on this machine, each against a baseline of the same run:

* bare rclpy ping-pong between two nodes (Float64MultiArray, reliable) in one
  process and across two processes: round trips per second — the baseline;
* the full pipeline (trajectory_generator → inverse_kinematics → controller →
  simulator) in lock-step sim-clock mode, in one process and with each node in
  its own process: control cycles per wall second, as a ratio to the ping-pong
  and to the core's closed loop without ROS (same controller, plant and rate),
  and the ROS cost per cycle;
* wall-clock mode at 500 Hz and 1 kHz: missed-cycle fraction and p50/p99 loop
  latency (state published → its command received) over ``--wall-seconds``,
  next to how often the machine itself freezes a bare Python busy loop (the
  floor for any wall-clock loop here).

    python -m bench.ros_bench [--wall-seconds 30] [--sim-seconds 2] [--out DIR] [--only wall]

Writes DIR/ros_bench.json and DIR/ros_bench_latency.png, and its figures (with
the aims of issue 11) into the section "ros" of ``$BENCH_OUT/results.json``
(bench.results), which ``python -m bench.render`` puts into docs/benchmarks.md.
``--only wall`` runs the stall probe and the wall-clock cases alone (a quick
look at the real-time figures: printed and in DIR/ros_bench.json, not in
results.json, whose section needs every case).
The ping-pong baseline runs on rclpy's default SingleThreadedExecutor (the
one-process pipeline runs on its EventsExecutor, see delta_ros/runner/executor.py;
a ping-pong on that executor is reported next to it).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ECHO_FLAG = "--echo-node"


def _ctx(domain: int):
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, args=[])
    return ctx


def _pingpong_nodes(ctx, seconds: float, echo_in_process: bool, events: bool = False) -> float:
    """Round trips per second between a pinger and an echo node (rclpy's SingleThreadedExecutor,
    or with ``events`` its EventsExecutor, which the pipeline uses)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    from delta_ros.qos import control_qos

    if events:
        from delta_ros.runner.executor import events_executor_class
        ex = events_executor_class()(context=ctx)
    else:
        ex = SingleThreadedExecutor(context=ctx)
    a = rclpy.create_node("bench_ping", context=ctx)
    ex.add_node(a)
    nodes = [a]
    count = [0]
    pub = a.create_publisher(Float64MultiArray, "bench_ping", control_qos())

    def on_pong(m):
        count[0] += 1
        pub.publish(m)
    a.create_subscription(Float64MultiArray, "bench_pong", on_pong, control_qos())
    proc = None
    if echo_in_process:
        b = rclpy.create_node("bench_echo", context=ctx)
        pb = b.create_publisher(Float64MultiArray, "bench_pong", control_qos())
        b.create_subscription(Float64MultiArray, "bench_ping", pb.publish, control_qos())
        ex.add_node(b)
        nodes.append(b)
    else:
        proc = subprocess.Popen([sys.executable, "-m", "bench.ros_bench", ECHO_FLAG],
                                env=dict(os.environ))
    try:
        end = time.monotonic() + 30.0
        while pub.get_subscription_count() == 0 or a.count_publishers("bench_pong") == 0:
            if time.monotonic() > end:
                raise RuntimeError("ping-pong peer did not appear")
            ex.spin_once(timeout_sec=0.01)
        ex.spin_once(timeout_sec=0.2)
        m = Float64MultiArray()
        m.data = [0.1, 0.2, 0.3]
        pub.publish(m)
        t0 = time.perf_counter()
        while count[0] < 50:                     # warm-up
            ex.spin_once(timeout_sec=0.5)
            if time.perf_counter() - t0 > 10:
                raise RuntimeError("ping-pong stalled")
        c0, t0 = count[0], time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            ex.spin_once(timeout_sec=0.5)
        return (count[0] - c0) / (time.perf_counter() - t0)
    finally:
        if proc is not None:
            proc.send_signal(2)
            proc.wait(timeout=10)
        for n in nodes:
            ex.remove_node(n)
            n.destroy_node()
        if not events:
            ex.shutdown()


def _echo_main() -> int:
    """The other process of the two-process ping-pong."""
    from delta_ros.dds import ensure_loopback
    ensure_loopback()
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Float64MultiArray
    from delta_ros.qos import control_qos
    rclpy.init()
    n = rclpy.create_node("bench_echo")
    pb = n.create_publisher(Float64MultiArray, "bench_pong", control_qos())
    n.create_subscription(Float64MultiArray, "bench_ping", pb.publish, control_qos())
    try:
        rclpy.spin(n)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():          # (SIGINT may leave the executor on a dead context)
            raise
    finally:
        n.destroy_node()
        rclpy.try_shutdown()
    return 0


def stall_probe(seconds: float, periods=(0.002, 0.001)) -> dict:
    """How often this machine freezes a running Python thread (no ROS at all).

    A busy loop notes every gap longer than 1 ms between two iterations (the
    thread was descheduled: other processes, the VM's host).  For a period T,
    the periods that a gap swallows whole, as a fraction of all periods, are a
    floor for the missed cycles of any wall-clock loop at 1/T on this machine.
    """
    gaps = []
    t0 = last = time.perf_counter()
    while last - t0 < seconds:
        now = time.perf_counter()
        if now - last > 0.001:
            gaps.append(now - last)
        last = now
    out = {"longest_gap_ms": 1e3 * max(gaps, default=0.0), "gaps_over_1ms": len(gaps)}
    for T in periods:
        out[f"frozen_fraction_{int(round(1 / T))}hz"] = sum(int(g // T) for g in gaps) / (seconds / T)
    return out


def _core_rate(robot: str, seconds: float, rate_hz: float) -> tuple:
    """Cycles per second of the core's closed loop (no ROS), and its result."""
    from delta_core import load_robot
    from delta_core.control import make_controller
    from delta_core.sim import simulate
    from delta_core.trajectory.reference import reference
    desc = load_robot(robot)
    res = simulate(desc, make_controller("pd", desc, 1, "text"), reference(desc), seconds, rate_hz)
    return (len(res.t) - 1) / res.wall_time, res


def _stats(xs):
    import numpy as np
    a = np.asarray(xs, float)
    return (float(np.percentile(a, 50)), float(np.percentile(a, 99))) if a.size else (None, None)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.ros_bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--wall-seconds", type=float, default=30.0)
    p.add_argument("--sim-seconds", type=float, default=2.0)
    p.add_argument("--pingpong-seconds", type=float, default=3.0)
    p.add_argument("--probe-seconds", type=float, default=10.0)
    p.add_argument("--robot", default="3rus")
    p.add_argument("--out", default=os.environ.get("OUT", "out"))
    p.add_argument("--only", choices=("wall",), default=None,
                   help="wall: only the stall probe and the wall-clock cases (not saved to results.json)")
    a = p.parse_args([] if argv is None else argv)

    from delta_ros.dds import ensure_loopback
    from delta_ros.domain import lease_domain
    ensure_loopback()
    lease = None
    if "ROS_DOMAIN_ID" in os.environ:
        domain = int(os.environ["ROS_DOMAIN_ID"])
    else:
        lease = lease_domain("bench")
        domain = lease.domain_id
        os.environ["ROS_DOMAIN_ID"] = str(domain)
    import rclpy

    out = {"robot": a.robot, "domain": domain}
    print(f"ROS benchmark on domain {domain} (robot {a.robot}); machine load: "
          f"{os.getloadavg()[0]:.2f}", flush=True)
    ctx = _ctx(domain)
    try:
        if a.only != "wall":
            _loop_speed(out, a, ctx)
        _wall_clock(out, a, ctx)
    finally:
        rclpy.try_shutdown(context=ctx)
        if lease is not None:
            lease.release()
    if a.only is None:
        report(out, a).save()
    d = Path(a.out)
    d.mkdir(parents=True, exist_ok=True)
    (d / "ros_bench.json").write_text(json.dumps(out, indent=2))
    print(f"  wrote {d / 'ros_bench.json'}")
    if a.only is not None:
        return 0                      # the plot needs every case
    try:
        _plot(out, d / "ros_bench_latency.png")
        print(f"  wrote {d / 'ros_bench_latency.png'}")
    except Exception as exc:          # a plot must not lose the figures above
        print(f"  (no plot: {exc})")
    return 0


def _loop_speed(out: dict, a, ctx) -> None:
    """The ping-pong baselines, the core's loop and the sim-clock pipelines (into ``out``)."""
    import numpy as np
    from delta_ros.runner import RunOptions, run
    print("  ping-pong, one process ...", flush=True)
    pp1 = _pingpong_nodes(ctx, a.pingpong_seconds, True)
    print(f"    {pp1:8.0f} round trips/s", flush=True)
    print("  ping-pong, two processes ...", flush=True)
    pp2 = _pingpong_nodes(ctx, a.pingpong_seconds, False)
    print(f"    {pp2:8.0f} round trips/s", flush=True)
    out.update(pingpong_one_process_hz=pp1, pingpong_two_processes_hz=pp2)
    from delta_ros.runner.executor import events_executor_class
    if events_executor_class() is not None:
        print("  ping-pong, one process, on rclpy's EventsExecutor ...", flush=True)
        pp1e = _pingpong_nodes(ctx, a.pingpong_seconds, True, events=True)
        print(f"    {pp1e:8.0f} round trips/s", flush=True)
        out["pingpong_one_process_events_hz"] = pp1e

    print(f"  core closed loop without ROS ({a.sim_seconds:g} s at 1 kHz) ...", flush=True)
    core_hz, core = _core_rate(a.robot, a.sim_seconds, 1000.0)
    print(f"    {core_hz:8.0f} cycles/s", flush=True)
    out["core_cycles_per_s"] = core_hz
    for label, procs in (("one process", False), ("child processes", True)):
        print(f"  sim-clock pipeline, {label} ({a.sim_seconds:g} s at 1 kHz) ...", flush=True)
        r = run(RunOptions(mode="sim", robot=a.robot, duration_s=a.sim_seconds, processes=procs,
                           status=False), context=ctx)
        s = r.summary
        # the same samples by time (a child-process monitor may miss the first state)
        k = np.rint(r.t * 1000.0).astype(int)
        ok = (k >= 0) & (k < len(core.x))
        gap = float(np.linalg.norm(r.P[ok] - core.x[k[ok]], axis=1).max()) if ok.any() else None
        # the baseline brackets the pipeline: the ping-pong again right after it, and the
        # mean of both (on a shared machine the load changes within seconds)
        again = _pingpong_nodes(ctx, a.pingpong_seconds, not procs)
        base = 0.5 * ((pp2 if procs else pp1) + again)
        print(f"    (ping-pong again right after: {again:.0f} round trips/s; baseline {base:.0f})",
              flush=True)
        key = "processes" if procs else "one_process"
        ros_cost_us = (1.0 / s["loop_rate_hz"] - 1.0 / core_hz) * 1e6
        out[f"pipeline_{key}"] = dict(cycles_per_s=s["loop_rate_hz"], cycles=s["cycles"],
                                      pingpong_after_hz=again, baseline_hz=base,
                                      ratio_to_pingpong=s["loop_rate_hz"] / base,
                                      ratio_to_core=s["loop_rate_hz"] / core_hz,
                                      ros_cost_per_cycle_us=ros_cost_us,
                                      max_platform_error=s["max_platform_error"],
                                      max_gap_to_core_m=gap)
        print(f"    {s['loop_rate_hz']:8.0f} cycles/s = {s['loop_rate_hz'] / base:.3f} x ping-pong, "
              f"{s['loop_rate_hz'] / core_hz:.3f} x core alone (ROS cost {ros_cost_us:.0f} µs/cycle); "
              f"platform error after 1 s {s['max_platform_error']:.3e} m; |ROS − core| "
              f"{gap if gap is None else f'{gap:.1e}'} m", flush=True)


def _wall_clock(out: dict, a, ctx) -> None:
    """The stall probe and the wall-clock runs at 500 Hz and 1 kHz (into ``out``)."""
    from delta_ros.runner import RunOptions, run
    print(f"  machine stall probe (a bare Python busy loop, {a.probe_seconds:g} s) ...", flush=True)
    probe = stall_probe(a.probe_seconds)
    out["stall_probe"] = probe
    print(f"    longest gap {probe['longest_gap_ms']:.1f} ms; periods frozen: "
          f"{100 * probe['frozen_fraction_500hz']:.2f} % at 500 Hz, "
          f"{100 * probe['frozen_fraction_1000hz']:.2f} % at 1 kHz (a floor for missed cycles)",
          flush=True)
    from delta_ros.runner.executor import RealtimePriority
    rt = RealtimePriority()          # can this user's wall-clock loop get SCHED_FIFO?
    out["realtime_priority"] = rt.granted
    rt.restore()
    for rate in (500.0, 1000.0):
        print(f"  wall clock {rate:g} Hz for {a.wall_seconds:g} s ...", flush=True)
        r = run(RunOptions(mode="sim", robot=a.robot, clock="wall", rate_hz=rate,
                           duration_s=a.wall_seconds, status=False), context=ctx)
        s = r.summary
        frac = s["missed_cycles"] / max(1, s["cycles"])
        out[f"wall_{int(rate)}hz"] = dict(cycles=s["cycles"], missed_cycles=s["missed_cycles"],
                                          missed_fraction=frac, latency_p50_ms=s["latency_p50_ms"],
                                          latency_p99_ms=s["latency_p99_ms"],
                                          achieved_cycles_per_s=s["loop_rate_hz"],
                                          max_platform_error=s["max_platform_error"],
                                          wall_time_s=s["wall_time_s"])
        print(f"    missed {s['missed_cycles']}/{s['cycles']} = {100 * frac:.2f} %, latency p50 "
              f"{s['latency_p50_ms']:.3f} ms, p99 {s['latency_p99_ms']:.3f} ms, achieved "
              f"{s['loop_rate_hz']:.0f} cycles/s, platform error {s['max_platform_error']:.3e} m "
              f"(load {os.getloadavg()[0]:.2f})", flush=True)


AIM_SIM_RATIO = 0.5          # sim-clock pipeline ÷ bare ping-pong (issue 11)
AIM_ABOVE_FLOOR = {500: 0.5, 1000: 1.0}     # missed-cycle points above the stall floor
AIM_P99_MS = 0.5             # state → command at 1 kHz


def report(out: dict, a):
    """The figures of this run as a bench.results.Report (rendered into docs/benchmarks.md)."""
    from .results import Report
    rep = Report("ros", f"ROS 2 loop ({out['robot']}, PD on model 1, reference circle)")
    pp1, pp2 = out["pingpong_one_process_hz"], out["pingpong_two_processes_hz"]
    ev = out.get("pingpong_one_process_events_hz")
    one, procs = out["pipeline_one_process"], out["pipeline_processes"]
    base = (f"bare rclpy ping-pong {one['baseline_hz']:.0f} round trips/s (SingleThreadedExecutor; "
            f"mean of {pp1:.0f} before and {one['pingpong_after_hz']:.0f} after)"
            + (f"; on the EventsExecutor {ev:.0f}/s" if ev else ""))
    rep.add("sim-clock pipeline, one process: cycles per second ÷ ping-pong", one["ratio_to_pingpong"], "×",
            aim=(">=", AIM_SIM_RATIO), baseline=base,
            note=f"{one['cycles_per_s']:.0f} cycles/s, |ROS − core| {one['max_gap_to_core_m']:.1e} m")
    rep.add("sim-clock pipeline, each node in its own process ÷ two-process ping-pong",
            procs["ratio_to_pingpong"], "×", baseline=f"two-process ping-pong {procs['baseline_hz']:.0f} "
            f"round trips/s (mean of {pp2:.0f} before and {procs['pingpong_after_hz']:.0f} after)",
            note=f"{procs['cycles_per_s']:.0f} cycles/s")
    probe = out["stall_probe"]
    fifo = bool(out.get("realtime_priority"))
    rt = "SCHED_FIFO" if fifo else "a normal thread (no real-time permission)"
    for rate in (500, 1000):
        w = out[f"wall_{rate}hz"]
        probed = 100 * probe[f"frozen_fraction_{rate}hz"]
        # the probe is a normal thread: other work freezes it, not a SCHED_FIFO loop, whose
        # floor is taken as 0 (strict; on a quiet machine both are ~0)
        floor = 0.0 if fifo else probed
        limit = floor + AIM_ABOVE_FLOOR[rate]
        pct = 100 * w["missed_fraction"]
        rep.add(f"wall clock {rate} Hz, {a.wall_seconds:g} s: missed cycles", pct, "%",
                aim=f"<= floor + {AIM_ABOVE_FLOOR[rate]:g} = {limit:.2f}", met=pct <= limit,
                baseline=f"floor {floor:.2f} %" + (" (SCHED_FIFO loop)" if fifo else "")
                         + f"; a normal thread froze {probed:.2f} % of the periods (bare Python busy "
                         f"loop, longest freeze {probe['longest_gap_ms']:.0f} ms)",
                note=f"{w['missed_cycles']}/{w['cycles']}; loop on {rt}")
        rep.add(f"wall clock {rate} Hz: latency state → command, p50", w["latency_p50_ms"], "ms")
        rep.add(f"wall clock {rate} Hz: latency state → command, p99", w["latency_p99_ms"], "ms",
                aim=("<=", AIM_P99_MS) if rate == 1000 else None, baseline=f"period {1000 / rate:g} ms")
    return rep


def _plot(out: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    labels = ["ping-pong\n1 proc", "ping-pong\n2 procs", "core\nno ROS", "pipeline\n1 proc",
              "pipeline\nprocs"]
    vals = [out["pingpong_one_process_hz"], out["pingpong_two_processes_hz"], out["core_cycles_per_s"],
            out["pipeline_one_process"]["cycles_per_s"], out["pipeline_processes"]["cycles_per_s"]]
    ax1.bar(labels, vals, color=["0.6", "0.6", "tab:green", "tab:blue", "tab:blue"])
    ax1.set_yscale("log")
    ax1.set_ylabel("cycles (round trips) per wall second")
    ax1.set_title("sim-clock loop speed")
    for rate, c in ((500, "tab:orange"), (1000, "tab:red")):
        w = out.get(f"wall_{rate}hz")
        if w:
            ax2.bar([f"{rate} Hz p50", f"{rate} Hz p99"], [w["latency_p50_ms"], w["latency_p99_ms"]], color=c)
            ax2.axhline(1000.0 / rate, color=c, ls="--", lw=1)
    ax2.set_ylabel("loop latency, ms (dashed: the period)")
    title = "wall-clock latency; missed: " + ", ".join(
        f"{r} Hz {100 * out[f'wall_{r}hz']['missed_fraction']:.1f} %" for r in (500, 1000)
        if f"wall_{r}hz" in out)
    if "stall_probe" in out:
        title += (f"\n(machine alone freezes {100 * out['stall_probe']['frozen_fraction_500hz']:.1f} % "
                  f"of 2 ms periods)")
    ax2.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    if ECHO_FLAG in sys.argv[1:]:
        sys.exit(_echo_main())
    sys.exit(main(sys.argv[1:]))
