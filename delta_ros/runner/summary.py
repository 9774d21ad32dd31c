"""The summary of a run: the scored errors and the loop's figures, as a dict and as text."""
from __future__ import annotations

from .. import diagnostics as dg
from .options import RunOptions
from .plan import node_names, qualified


def _loop_rate(monitor) -> float | None:
    """The loop's own rate: states per wall second over the trajectory's span, the window the
    missed cycles are counted in (on the wall clock the hold before it includes the stalls of
    preparing the trajectory, whose catch-up steps publish one state each)."""
    import numpy as np
    t = np.asarray(monitor.pose_t, dtype=np.int64)
    wall = np.asarray(monitor.pose_wall, dtype=float)
    if monitor.origin_ns is not None and t.size:
        keep = (t >= monitor.origin_ns) & (t <= monitor.end_ns)
        t, wall = t[keep], wall[keep]
    if t.size < 2 or wall[-1] <= wall[0]:
        return None
    return (t.size - 1) / (wall[-1] - wall[0])


def _excursions(sim, diag) -> list:
    """The plant's joint-range excursions (delta_core.sim.limits), from the node or its diagnostics."""
    import json
    if sim is not None:
        return [e.as_dict() for e in sim.excursions.excursions()]
    text = dg.values_of(diag).get("joint_limit_excursions") if diag is not None else None
    return json.loads(text) if text else []


def summarise(opts: RunOptions, monitor, sim, bridge, wall: float, nodes=None) -> dict:
    """The run's figures (see the orchestration module's docstring for the keys).

    ``sim``/``bridge``: the in-process nodes, or None when they ran as child
    processes (their figures come from their last /diagnostics then);
    ``nodes``: the node names of the run (default: all of the mode).
    """
    import numpy as np
    nodes = tuple(nodes or node_names(opts))
    sim_name, bridge_name = qualified(opts, "simulator"), qualified(opts, "stepper_bridge")

    s = monitor.summary(opts.t_from_s)
    cycles = max(0, len(set(monitor.pose_t)) - 1)      # steps between the first and last state
    sim_error = None
    sim_cycles_window = None
    if sim is not None:
        cycles = sim.cycles                              # wall clock: with the overrun steps
        sim_error = sim.last_error or None
    elif monitor.diagnostics.get(sim_name) is not None:
        v = dg.values_of(monitor.diagnostics[sim_name])
        cycles = max(cycles, int(v.get("cycles", 0)))
        sim_error = monitor.diagnostics[sim_name].message if \
            monitor.diagnostics[sim_name].level == dg.ERROR else None
    missed, lat50, lat99 = None, None, None
    if sim is not None:
        missed = sim.missed
        lat = np.asarray(sim.latencies_s)
        if opts.clock == "wall" and monitor.origin_ns is not None:
            # score the trajectory's time only (not the hold while it was being prepared)
            c, missed, lat = sim.timing.window(monitor.origin_ns, monitor.end_ns)
            if c:
                sim_cycles_window = c
        if lat.size:
            lat50, lat99 = float(np.percentile(lat, 50) * 1e3), float(np.percentile(lat, 99) * 1e3)
    else:
        st = monitor.diagnostics.get(sim_name)
        if st is not None:
            v = dg.values_of(st)
            missed = int(v.get("missed_cycles", 0))
            lat50 = float(v["latency_p50_ms"]) if v.get("latency_p50_ms") else None
            lat99 = float(v["latency_p99_ms"]) if v.get("latency_p99_ms") else None
    if opts.clock == "sim" and missed is None and "simulator" in nodes:
        missed = 0                                       # lock step cannot miss
    steps_c = steps_e = bridge_error = None
    if bridge is not None:
        steps_c, steps_e = bridge.steps_commanded, bridge.steps_executed
        bridge_error = bridge.worker.last_error if bridge.worker is not None else None
    else:
        st = monitor.diagnostics.get(bridge_name)
        if st is not None:
            v = dg.values_of(st)
            steps_c = int(v["steps_commanded"]) if v.get("steps_commanded") else None
            steps_e = int(v["steps_executed"]) if v.get("steps_executed") else None
            bridge_error = v.get("error")
    out = {
        "mode": opts.mode, "robot": opts.robot, "controller": opts.controller,
        "design_model": opts.design_model, "gains": opts.gains, "perturbed": opts.perturbed,
        "clock": opts.clock, "rate_hz": opts.rate_hz, "duration_s": opts.duration_s,
        "processes": opts.processes, "t_from_s": opts.t_from_s,
        "max_platform_error": s["max_platform_error"], "rms_platform_error": s["rms_platform_error"],
        "max_joint_error": s["max_joint_error"], "rms_joint_error": s["rms_joint_error"],
        "max_abs_command": s.get("max_abs_command"),
        "cycles": sim_cycles_window or cycles, "missed_cycles": missed,
        "loop_rate_hz": _loop_rate(monitor),
        "wall_time_s": wall,
        # real-time pacing: simulated time covered vs the wall time it took (equal when paced)
        "sim_span_s": (max(monitor.pose_t) - min(monitor.pose_t)) * 1e-9 if monitor.pose_t else None,
        "wall_span_s": (monitor.pose_wall[-1] - monitor.pose_wall[0]) if monitor.pose_wall else None,
        "latency_p50_ms": lat50, "latency_p99_ms": lat99,
        "steps_commanded": steps_c, "steps_executed": steps_e,
    }
    if "simulator" in nodes:
        out["simulator_error"] = sim_error
        out["joint_limit_excursions"] = _excursions(sim, monitor.diagnostics.get(sim_name))
    if "stepper_bridge" in nodes:
        out["bridge_error"] = bridge_error or None
    if opts.namespace:
        out["namespace"] = opts.namespace
    if opts.record:
        out["record"] = str(opts.record)
    return out


def format_summary(s: dict) -> str:
    def m(v, unit="m"):
        return "n/a" if v is None else f"{v:.3e} {unit}"
    lines = [
        f"{s['mode']} run of {s['robot']}" + (f" in {s['namespace']}" if s.get("namespace") else "")
        + f": {s['controller']} on model {s['design_model']} "
        f"({s['gains']} gains), {'perturbed' if s['perturbed'] else 'exact'} plant, "
        f"{s['clock']} clock, {s['rate_hz']:g} Hz, {s['duration_s']:g} s"
        + (", child processes" if s["processes"] else ", one process"),
        f"  platform error after {s['t_from_s']:g} s: max {m(s['max_platform_error'])}, "
        f"rms {m(s['rms_platform_error'])}",
        f"  joint error after {s['t_from_s']:g} s:    max {m(s['max_joint_error'], 'rad|m')}, "
        f"rms {m(s['rms_joint_error'], 'rad|m')}",
        f"  cycles {s['cycles']} in {s['wall_time_s']:.2f} s wall "
        + (f"({s['loop_rate_hz']:.0f} cycles/s)" if s.get("loop_rate_hz") else "") + f"; missed {s['missed_cycles']}"
        + (f"; loop latency p50 {s['latency_p50_ms']:.3f} ms, p99 {s['latency_p99_ms']:.3f} ms"
           if s.get("latency_p50_ms") is not None else ""),
    ]
    if s["steps_commanded"] is not None:
        lines.append(f"  steps commanded {s['steps_commanded']}, executed {s['steps_executed']}")
    if s.get("simulator_error"):
        lines.append(f"  simulator: {s['simulator_error']}")
    if s.get("joint_limit_excursions"):
        from delta_core import load_robot
        from delta_core.sim.limits import Excursion
        desc = load_robot(s["robot"])
        for d in s["joint_limit_excursions"]:
            lines.append(f"  warning: {Excursion(**d).describe(desc.joint_unit)} (joint_limits "
                         f"{list(desc.joint_limits)}; the plant has no end stops)")
    if s.get("bridge_error"):
        lines.append(f"  stepper bridge: {s['bridge_error']}")
    if s.get("record"):
        lines.append(f"  recorded to {s['record']}")
    return "\n".join(lines)
