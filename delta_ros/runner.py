"""``delta-ros run``: the whole pipeline without a launch file.

    delta-ros run sim|emulated|hardware [--robot NAME] [--controller pd|pid|smc|rbf-smc]
        [--design-model 1|2] [--gains G] [--perturbed] [--clock sim|wall]
        [--duration S] [--rate HZ] [--port DEV] [--record FILE.mcap]
        [--processes] [--json] [--plot FILE.png]

sim       trajectory_generator → inverse_kinematics → controller → simulator
emulated  the same, plus the stepper_bridge following the same joint
          trajectory on a board emulator (a pseudo-terminal)
hardware  trajectory_generator → inverse_kinematics → stepper_bridge on --port
          (open loop, as the built robots run)

The nodes run in this process (the control loop on its own executor, the rest
drained between its waits, both from one thread), or with ``--processes`` each
in its own child process (``delta-ros node NAME --ros-args --params-file``).
A status line is shown while it runs (on a terminal); the summary follows,
or with ``--json`` one JSON line with the keys max_platform_error,
rms_platform_error, cycles, missed_cycles, steps_commanded, steps_executed
(and more).  Errors: exit status 2, one line on stderr.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from delta_core.errors import DeltaError

from . import diagnostics as dg

MODES = ("sim", "emulated", "hardware")


class RunError(DeltaError, RuntimeError):
    """The run could not be started or did not complete."""


MAX_CYCLES = 1_000_000      # one run: ~17 min at 1 kHz, and bounded logs in memory


@dataclass(frozen=True)
class RunOptions:
    mode: str = "sim"
    robot: str = "3rus"
    controller: str = "pd"
    design_model: int = 1
    gains: str = "text"
    perturbed: bool = False
    clock: str = "sim"
    duration_s: float = 3.0
    rate_hz: float = 1000.0
    port: str | None = None
    record: str | None = None
    processes: bool = False
    path: str = "reference"
    period_s: float = 0.0
    t_from_s: float = 1.0
    start: tuple | None = None
    plot: str | None = None
    # the board link keeps real-time heartbeats: by default the bridge gets its own process
    bridge_process: bool = True
    trajectory_rate_hz: float = 0.0     # points per second; 0 = automatic (see node_parameters)
    timeout_s: float = 0.0          # wall-time limit; 0 = automatic
    status: bool = True

    def __post_init__(self):
        from delta_core.control import CONTROLLERS
        if self.mode not in MODES:
            raise RunError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.controller not in CONTROLLERS:
            raise RunError(f"--controller must be one of {CONTROLLERS}, got {self.controller!r}")
        if self.design_model not in (1, 2):
            raise RunError(f"--design-model must be 1 or 2, got {self.design_model!r}")
        if self.clock not in ("sim", "wall"):
            raise RunError(f"--clock must be sim or wall, got {self.clock!r}")
        for name in ("duration_s", "rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise RunError(f"--{name.split('_')[0]} must be a positive number, got {v!r}")
        if not self.duration_s * self.rate_hz <= MAX_CYCLES:    # bounded work, refused up front
            raise RunError(f"--duration × --rate asks for {self.duration_s * self.rate_hz:.6g} control "
                           f"cycles, more than the limit of {MAX_CYCLES}")
        if self.mode == "hardware" and not self.port:
            raise RunError("hardware mode needs --port DEV (the Main board's serial port)")
        if self.mode == "hardware" and self.clock == "sim":
            object.__setattr__(self, "clock", "wall")     # real motors run in real time
        if self.record and not str(self.record).endswith(".mcap"):
            raise RunError(f"--record must name a .mcap file, got {self.record!r}")
        if self.start is not None and len(self.start) != 3:
            raise RunError("--start needs 3 numbers X Y Z")


def node_parameters(opts: RunOptions) -> dict:
    """Parameters of every node of the run, by node name (plain values)."""
    sim_time = opts.clock == "sim"
    # sim clock: points at every control tick, so the run is the core's run exactly; wall
    # clock: 100 points/s and the controller's quintic interpolation in between (as with
    # joint_trajectory_controller: < 1e-10 m off on the reference circles), which keeps the
    # processing of the trajectory from stalling a one-process loop
    traj_rate = opts.trajectory_rate_hz or (opts.rate_hz if sim_time else min(opts.rate_hz, 100.0))
    n_samples = opts.duration_s * traj_rate
    # sim clock: long runs go out in 1 s windows (small messages, bounded memory); wall
    # clock: in one message up to 60 s (processing a window stalls a one-process loop),
    # started far enough ahead for IK and controller to have it before its first point
    windowed = n_samples > (5000 if sim_time else 60_000)
    lead_s = 1.0 + 2e-4 * min(n_samples, 60_000)
    gen = dict(robot=opts.robot, path=opts.path, period_s=float(opts.period_s),
               duration_s=float(opts.duration_s), sample_rate_hz=float(traj_rate),
               window_s=1.0 if windowed else 0.0, use_sim_time=sim_time,
               autostart=sim_time or opts.mode == "hardware", start_delay_s=0.0 if sim_time else lead_s)
    params = {
        "trajectory_generator": gen,
        "inverse_kinematics": dict(robot=opts.robot, use_sim_time=sim_time),
    }
    if opts.mode in ("sim", "emulated"):
        params["controller"] = dict(robot=opts.robot, controller=opts.controller,
                                    design_model=int(opts.design_model), gains=opts.gains,
                                    # lock step: wait for the trajectory instead of holding
                                    hold_without_trajectory=not sim_time, use_sim_time=sim_time,
                                    # an overloaded machine lags behind real time: refuse only
                                    # states that are really old
                                    max_state_age_s=0.5 if sim_time else 5.0)
        sim = dict(robot=opts.robot, rate_hz=float(opts.rate_hz), clock=opts.clock,
                   perturbed=bool(opts.perturbed),
                   # wall clock: the runner stops it when the path has been run
                   duration_s=float(opts.duration_s) if sim_time else 0.0,
                   marker_rate_hz=20.0 if opts.record else 0.0,
                   # the lock step runs on joint_states/effort_commands; the other nodes only
                   # need the time now and then
                   clock_rate_hz=100.0 if sim_time else 0.0)
        if opts.start is not None:
            sim["initial_position"] = [float(x) for x in opts.start]
        if opts.processes:
            sim["autostart"] = False          # started by the runner once it is connected
        params["simulator"] = sim
    if opts.mode in ("emulated", "hardware"):
        # the board runs in real time whatever the pipeline's clock; the emulator (or a
        # robot put at home by hand) starts at the home pose
        params["stepper_bridge"] = dict(robot=opts.robot, autostart=True,
                                        home_on_activate=opts.mode == "emulated",
                                        # an emulator sharing a loaded machine with the pipeline
                                        # may see late heartbeats; a real board keeps the default
                                        **({"watchdog_s": 1.0} if opts.mode == "emulated" else {}),
                                        **({"port": opts.port} if opts.port else {}))
    return params


def bridge_remap(opts: RunOptions) -> list:
    """With a simulator, the bridge's joint_states go to /stepper/joint_states (no clash)."""
    return ["-r", "joint_states:=/stepper/joint_states"] if opts.mode == "emulated" else []


class _EmulatorProcess:
    """``delta-hw emulate --robot R --json`` as a child process; its first line names the pty."""

    def __init__(self, robot: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "hardware.cli", "emulate", "--robot", robot,
                                      "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = self.proc.stdout.readline().decode()
        try:
            self.port = json.loads(line)["port"]
        except (ValueError, KeyError):
            err = self.proc.stderr.read().decode().strip().splitlines()[-1:] if self.proc.poll() is not None \
                else []
            self.stop()
            raise RunError(f"the board emulator did not start: {line.strip() or (err[0] if err else '?')}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _record_topics():
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
    from visualization_msgs.msg import MarkerArray
    from .monitor import _deep
    from .qos import latched_qos
    deep = _deep()
    return {
        "/platform_trajectory": (MultiDOFJointTrajectory, latched_qos()),
        "/joint_trajectory": (JointTrajectory, latched_qos()),
        "/joint_states": (JointState, deep),
        "/effort_commands": (Float64MultiArray, deep),
        "/tracking_error": (JointState, deep),
        "/platform_pose": (PoseStamped, deep),
        "/robot_markers": (MarkerArray, deep),
        "/diagnostics": (DiagnosticArray, deep),
        "/clock": (Clock, deep),
    }


class _Status:
    """A one-line live status on a terminal (stderr)."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty()
        self._last = 0.0

    def show(self, text: str, force: bool = False) -> None:
        now = time.monotonic()
        if self.enabled and (force or now - self._last > 0.25):
            self._last = now
            sys.stderr.write("\r" + text[:150].ljust(100))
            sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


class _Children:
    """The nodes as child processes: ``delta-ros node NAME --ros-args --params-file F``."""

    def __init__(self, params: dict, tmpdir: Path):
        self.params = params
        self.tmp = tmpdir
        self.procs = {}

    def start(self, name: str, extra_args=()) -> None:
        import yaml
        f = self.tmp / f"{name}.yaml"
        f.write_text(yaml.safe_dump({"/**": {"ros__parameters": self.params[name]}}))
        log = open(self.tmp / f"{name}.log", "wb")
        self.procs[name] = (subprocess.Popen(
            [sys.executable, "-m", "delta_ros.cli", "node", name, "--ros-args", "--params-file", str(f),
             *extra_args],
            stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ)), log)

    def check(self) -> None:
        for name, (p, _) in self.procs.items():
            if p.poll() is not None:
                tail = (self.tmp / f"{name}.log").read_text(errors="replace").strip().splitlines()[-1:]
                raise RunError(f"node {name} exited with status {p.returncode}: "
                               f"{tail[0] if tail else 'no output'}")

    def stop(self) -> None:
        for p, _ in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        end = time.monotonic() + 5.0
        for p, log in self.procs.values():
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            log.close()


class HotColdExecutor:
    """Two single-threaded executors spun from one thread.

    rclpy rebuilds its wait set from every entity of its nodes on each wait,
    so a wait costs more the more nodes, services and subscriptions it
    holds.  The per-cycle nodes (controller, simulator, the observer) get an
    executor of their own; the others (generator, IK, bridge), whose
    callbacks are rare, another that is polled every ``cold_period_s``.
    Each executor is always spun with the same timeout (rclpy starts a new
    wait whenever it changes).  (A background thread for the second one was
    measured to stall the loop more, through the GIL, than polling it.)
    """

    HOT = ("controller", "simulator", "monitor")

    def __init__(self, context, cold_period_s: float = 0.02, hot_timeout_s: float = 0.01):
        from rclpy.executors import SingleThreadedExecutor
        self.hot = SingleThreadedExecutor(context=context)
        self.cold = SingleThreadedExecutor(context=context)
        self.cold_period_s = cold_period_s
        self.hot_timeout_s = hot_timeout_s
        self._last_cold = 0.0
        self._nodes = []

    def add_node(self, node, hot: bool = False) -> None:
        (self.hot if hot else self.cold).add_node(node)
        self._nodes.append((node, hot))

    def remove_node(self, node) -> None:
        for n, hot in self._nodes:
            if n is node:
                (self.hot if hot else self.cold).remove_node(node)
        self._nodes = [(n, h) for n, h in self._nodes if n is not node]

    def spin_once(self, timeout_sec: float = 0.0) -> None:
        """One round: the hot executor (waits at most hot_timeout_s), then the cold one if due."""
        self.hot.spin_once(timeout_sec=self.hot_timeout_s)
        now = time.perf_counter()
        if now - self._last_cold >= self.cold_period_s:
            self._last_cold = now
            self.cold.spin_once(timeout_sec=0.0)

    def shutdown(self) -> None:
        self.hot.shutdown()
        self.cold.shutdown()


def _overrides(values: dict):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


@dataclass(frozen=True)
class RunResult:
    """The summary and the recorded platform track (t from the trajectory start, P, Pᵈ)."""

    summary: dict
    t: object
    P: object
    Pd: object


def run(opts: RunOptions, context=None) -> RunResult:
    """Run the pipeline; returns the summary (see the module docstring) and the track."""
    from .dds import ensure_loopback
    ensure_loopback()
    import rclpy
    from rclpy.context import Context
    from .monitor import Monitor
    from .nodes.controller import ControllerNode
    from .nodes.inverse_kinematics import InverseKinematicsNode
    from .nodes.simulator import SimulatorNode
    from .nodes.trajectory_generator import TrajectoryGeneratorNode

    params = node_parameters(opts)
    emulator = None
    if opts.mode == "emulated":
        emulator = _EmulatorProcess(opts.robot)
        params["stepper_bridge"]["port"] = emulator.port
    own_context = context is None
    ctx = Context() if own_context else context
    if own_context:
        rclpy.init(context=ctx, args=[])
    executor = HotColdExecutor(ctx)
    nodes, children, recorder, bridge, sim = [], None, None, None, None
    status = _Status(opts.status)
    tmp = tempfile.TemporaryDirectory(prefix="delta_ros_run_")
    try:
        monitor = Monitor(context=ctx, sim_clock=opts.clock == "sim")
        nodes.append(monitor)
        executor.add_node(monitor, hot=True)
        if opts.record:
            from .recording import McapRecorder
            recorder = McapRecorder(monitor, opts.record, _record_topics())

        def add(cls, name, cli_args=None):
            node = cls(context=ctx, parameter_overrides=_overrides(params[name]),
                       cli_args=cli_args)
            nodes.append(node)
            executor.add_node(node, hot=name in HotColdExecutor.HOT)
            return node

        def spin_until(pred, timeout, what):
            end = time.monotonic() + timeout
            while not pred():
                if children is not None:
                    children.check()
                if time.monotonic() > end:
                    raise RunError(f"timed out after {timeout:g} s waiting for {what}")
                executor.spin_once(timeout_sec=0.05)

        upstream = ["trajectory_generator", "inverse_kinematics"]
        if "controller" in params:
            upstream.append("controller")
        if opts.processes:
            children = _Children(params, Path(tmp.name))
            for name in upstream:
                children.start(name)
        else:
            add(TrajectoryGeneratorNode, "trajectory_generator")
            add(InverseKinematicsNode, "inverse_kinematics")
            ctrl = add(ControllerNode, "controller") if "controller" in params else None
        if "stepper_bridge" in params:
            from .nodes.stepper_bridge import StepperBridgeNode
            if opts.processes or opts.bridge_process:
                if children is None:
                    children = _Children(params, Path(tmp.name))
                children.start("stepper_bridge", bridge_remap(opts))
            else:
                bridge = add(StepperBridgeNode, "stepper_bridge",
                             ["--ros-args", *bridge_remap(opts)] if bridge_remap(opts) else None)
                if not bridge.active:
                    raise RunError(f"the stepper bridge could not open the board on "
                                   f"{params['stepper_bridge'].get('port')}: see the log above")
        # sim clock: the joint trajectory must be in place before the plant starts (lock step);
        # wall clock: the robot comes up first, held by the controller, then the path starts
        wall_start = opts.clock == "wall" and "controller" in params
        if not wall_start:
            spin_until(lambda: monitor.joint_trajectories, 60.0, "the joint trajectory")
        if "controller" in params:
            if opts.processes:
                spin_until(lambda: monitor.count_subscribers("joint_states") >= 1
                           and monitor.count_publishers("effort_commands") >= 1, 30.0,
                           "the controller to connect")
                # the plant starts only once this observer is matched to it (and to the
                # controller), or a fast run could be over before discovery completes
                children.start("simulator")
                spin_until(lambda: monitor.pose_sub.get_publisher_count() >= 1
                           and monitor.error_sub.get_publisher_count() >= 1, 30.0,
                           "the simulator to connect")
                from std_srvs.srv import Trigger
                sim_start = monitor.create_client(Trigger, "/simulator/start")
                spin_until(sim_start.service_is_ready, 30.0, "the simulator's ~/start")
                fut = sim_start.call_async(Trigger.Request())
                spin_until(fut.done, 30.0, "the simulator to start")
            else:
                if not wall_start:
                    spin_until(lambda: bool(ctrl._segments), 30.0, "the controller to take the trajectory")
                sim = add(SimulatorNode, "simulator")
        if wall_start:
            spin_until(lambda: monitor.error_t, 60.0, "the controller to hold the robot")
            from std_srvs.srv import Trigger
            cli = monitor.create_client(Trigger, "/trajectory_generator/start")
            spin_until(cli.service_is_ready, 30.0, "the trajectory generator's ~/start")
            fut = cli.call_async(Trigger.Request())
            spin_until(fut.done, 30.0, "the trajectory generator to start")
            spin_until(lambda: monitor.joint_trajectories, 60.0, "the joint trajectory")
        # what exists now lives to the end: keep it out of the collector's scans (a full
        # collection over a large heap is a stall of tens of ms in a wall-clock loop)
        import gc
        gc.collect()
        gc.freeze()
        if opts.clock == "wall":
            # a full collection is a stall of tens of ms (measured: up to 80 ms) that a
            # real-time loop cannot afford; reference cycles wait for the end of the run
            gc.disable()
        wall0 = time.perf_counter()
        expected = opts.duration_s
        limit = opts.timeout_s or (expected * 4 + 60.0 if opts.clock == "wall"
                                   else 60.0 + expected * opts.rate_hz / 50.0)   # >= 50 cycles/s
        progress = [time.perf_counter(), len(monitor.pose_t)]

        def bridge_done():
            if bridge is not None:
                return bridge.finished()
            st = monitor.diagnostics.get("/stepper_bridge")
            if st is None:
                return False
            return dg.values_of(st).get("finished") == "True"

        def finished():
            if "simulator" not in params:
                return bridge_done()
            if sim is not None and (opts.clock == "sim" or sim.done):
                return sim.done            # (wall clock: done only when the plant had to stop)
            return monitor.origin_ns is not None and monitor.last_time_s >= expected - 1e-9

        while not finished():
            if children is not None:
                children.check()
            now = time.perf_counter()
            if now - wall0 > limit:
                raise RunError(f"the run did not finish within {limit:g} s of wall time "
                               f"(reached t = {monitor.last_time_s:.3f} s)")
            if len(monitor.pose_t) != progress[1]:
                progress[:] = [now, len(monitor.pose_t)]
            elif now - progress[0] > 30.0:
                seen = "; ".join(f"{k}: {v.message} ({', '.join(f'{kv.key}={kv.value}' for kv in v.values[:6])})"
                                 for k, v in sorted(monitor.diagnostics.items()))
                raise RunError(f"the loop stalled: no new state for 30 s at t = "
                               f"{monitor.last_time_s:.3f} s ({len(monitor.pose_t)} states seen); "
                               f"diagnostics: {seen or 'none'}")
            executor.spin_once(timeout_sec=0.05)
            el = time.perf_counter() - wall0
            t = monitor.last_time_s
            n = len(monitor.pose_t)
            e = max(abs(x) for x in monitor.error_v[-1][:3]) if monitor.error_v else None
            status.show(f"t = {t:7.3f}/{expected:g} s  cycles {n}  {n / el if el > 0 else 0:7.0f}/s  "
                        f"wall {el:6.1f} s" + (f"  joint error {e:.2e}" if e is not None else ""))
        wall = time.perf_counter() - wall0
        if sim is not None:
            sim.stop()                    # (wall clock: it would run on)
        if "stepper_bridge" in params:
            spin_until(bridge_done, 60.0 + 2 * expected, "the stepper bridge to finish")
            if children is not None:       # one more diagnostics round with the final counts
                n0 = id(monitor.diagnostics.get("/stepper_bridge"))
                spin_until(lambda: id(monitor.diagnostics.get("/stepper_bridge")) != n0, 3.0,
                           "the stepper bridge's final diagnostics")
        # let the last messages (and, from child processes, a final diagnostics round) arrive
        spin_for(executor, 0.3)
        if opts.processes and "simulator" in params:
            try:
                spin_until(lambda: monitor.diagnostics.get("/simulator") is not None
                           and monitor.diagnostics["/simulator"].message == "done", 3.0,
                           "the simulator's final diagnostics")
            except RunError:
                pass
        status.done()
        out = _summarise(opts, monitor, sim, bridge, wall)
        t, P, Pd = monitor.platform_track()
        if opts.plot:
            from .plots import plot_run
            plot_run(monitor, out, opts.plot)
        return RunResult(out, t, P, Pd)
    finally:
        import gc
        gc.enable()
        gc.unfreeze()
        if recorder is not None:
            recorder.close()
        if children is not None:
            children.stop()
        if emulator is not None:
            emulator.stop()
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown()
        if own_context:
            rclpy.try_shutdown(context=ctx)
        tmp.cleanup()


def spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def _summarise(opts: RunOptions, monitor, sim, bridge, wall: float) -> dict:
    import numpy as np
    from . import diagnostics as dg

    s = monitor.summary(opts.t_from_s)
    cycles = max(0, len(set(monitor.pose_t)) - 1)      # steps between the first and last state
    sim_error = None
    sim_cycles_window = None
    if sim is not None:
        cycles = sim.cycles                              # wall clock: with the overrun steps
        sim_error = sim.last_error or None
    elif monitor.diagnostics.get("/simulator") is not None:
        v = dg.values_of(monitor.diagnostics["/simulator"])
        cycles = max(cycles, int(v.get("cycles", 0)))
        sim_error = monitor.diagnostics["/simulator"].message if \
            monitor.diagnostics["/simulator"].level == dg.ERROR else None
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
        st = monitor.diagnostics.get("/simulator")
        if st is not None:
            v = dg.values_of(st)
            missed = int(v.get("missed_cycles", 0))
            lat50 = float(v["latency_p50_ms"]) if v.get("latency_p50_ms") else None
            lat99 = float(v["latency_p99_ms"]) if v.get("latency_p99_ms") else None
    if opts.clock == "sim" and missed is None and "simulator" in node_parameters(opts):
        missed = 0                                       # lock step cannot miss
    steps_c = steps_e = bridge_error = None
    if bridge is not None:
        steps_c, steps_e = bridge.steps_commanded, bridge.steps_executed
        bridge_error = bridge.worker.last_error if bridge.worker is not None else None
    else:
        st = monitor.diagnostics.get("/stepper_bridge")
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
        # the loop's own rate: states per wall second between the first and the last one seen
        "loop_rate_hz": ((len(monitor.pose_wall) - 1) / (monitor.pose_wall[-1] - monitor.pose_wall[0])
                         if len(monitor.pose_wall) > 1 and monitor.pose_wall[-1] > monitor.pose_wall[0]
                         else None),
        "wall_time_s": wall,
        # real-time pacing: simulated time covered vs the wall time it took (equal when paced)
        "sim_span_s": (max(monitor.pose_t) - min(monitor.pose_t)) * 1e-9 if monitor.pose_t else None,
        "wall_span_s": (monitor.pose_wall[-1] - monitor.pose_wall[0]) if monitor.pose_wall else None,
        "latency_p50_ms": lat50, "latency_p99_ms": lat99,
        "steps_commanded": steps_c, "steps_executed": steps_e,
    }
    if "simulator" in node_parameters(opts):
        out["simulator_error"] = sim_error
    if "stepper_bridge" in node_parameters(opts):
        out["bridge_error"] = bridge_error or None
    if opts.record:
        out["record"] = str(opts.record)
    return out


def format_summary(s: dict) -> str:
    def m(v, unit="m"):
        return "n/a" if v is None else f"{v:.3e} {unit}"
    lines = [
        f"{s['mode']} run of {s['robot']}: {s['controller']} on model {s['design_model']} "
        f"({s['gains']} gains), {'perturbed' if s['perturbed'] else 'exact'} plant, "
        f"{s['clock']} clock, {s['rate_hz']:g} Hz, {s['duration_s']:g} s"
        + (", child processes" if s["processes"] else ", one process"),
        f"  platform error after {s['t_from_s']:g} s: max {m(s['max_platform_error'])}, "
        f"rms {m(s['rms_platform_error'])}",
        f"  joint error after {s['t_from_s']:g} s:    max {m(s['max_joint_error'], 'rad|m')}, "
        f"rms {m(s['rms_joint_error'], 'rad|m')}",
        f"  cycles {s['cycles']} in {s['wall_time_s']:.2f} s wall "
        f"({s['loop_rate_hz']:.0f} cycles/s); missed {s['missed_cycles']}"
        + (f"; loop latency p50 {s['latency_p50_ms']:.3f} ms, p99 {s['latency_p99_ms']:.3f} ms"
           if s.get("latency_p50_ms") is not None else ""),
    ]
    if s["steps_commanded"] is not None:
        lines.append(f"  steps commanded {s['steps_commanded']}, executed {s['steps_executed']}")
    if s.get("simulator_error"):
        lines.append(f"  simulator: {s['simulator_error']}")
    if s.get("bridge_error"):
        lines.append(f"  stepper bridge: {s['bridge_error']}")
    if s.get("record"):
        lines.append(f"  recorded to {s['record']}")
    return "\n".join(lines)


class _Parser(argparse.ArgumentParser):
    def error(self, message):               # one line, exit status 2
        raise RunError(message)


def parse_args(argv) -> tuple:
    p = _Parser(prog="delta-ros run", description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=MODES)
    p.add_argument("--robot", default="3rus")
    p.add_argument("--controller", default="pd")
    p.add_argument("--design-model", type=int, default=1)
    p.add_argument("--gains", default="text")
    p.add_argument("--perturbed", action="store_true")
    p.add_argument("--clock", default="sim")
    p.add_argument("--duration", type=float, default=3.0)
    p.add_argument("--rate", type=float, default=1000.0)
    p.add_argument("--port")
    p.add_argument("--record")
    p.add_argument("--processes", action="store_true", help="each node in its own process")
    p.add_argument("--bridge-in-process", action="store_true",
                   help="run the stepper bridge in this process too (default: its own process)")
    p.add_argument("--path", default="reference")
    p.add_argument("--period", type=float, default=0.0)
    p.add_argument("--trajectory-rate", type=float, default=0.0,
                   help="points per second of the published trajectory (default: the control rate "
                        "on the sim clock, 100 on the wall clock)")
    p.add_argument("--from", dest="t_from", type=float, default=1.0)
    p.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "Z"))
    p.add_argument("--plot")
    p.add_argument("--timeout", type=float, default=0.0)
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    a = p.parse_args(argv)
    opts = RunOptions(mode=a.mode, robot=a.robot, controller=a.controller, design_model=a.design_model,
                      gains=a.gains, perturbed=a.perturbed, clock=a.clock, duration_s=a.duration,
                      rate_hz=a.rate, port=a.port, record=a.record, processes=a.processes,
                      path=a.path, period_s=a.period, t_from_s=getattr(a, "t_from"),
                      start=tuple(a.start) if a.start else None, plot=a.plot, timeout_s=a.timeout,
                      bridge_process=not a.bridge_in_process, trajectory_rate_hz=a.trajectory_rate,
                      status=not a.quiet)
    return opts, a.json


def main(argv=None) -> int:
    try:
        opts, as_json = parse_args(sys.argv[1:] if argv is None else argv)
        summary = run(opts).summary
    except DeltaError as exc:
        print(f"delta-ros run: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("delta-ros run: interrupted", file=sys.stderr)
        return 130
    print(json.dumps(summary) if as_json else format_summary(summary))
    return 0
