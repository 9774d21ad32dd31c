"""``delta-ros run``: the whole pipeline without a launch file.

    delta-ros run sim|emulated|hardware [--robot NAME] [--controller pd|pid|smc|rbf-smc]
        [--design-model 1|2] [--gains G] [--perturbed] [--clock sim|wall]
        [--duration S] [--rate HZ] [--port DEV] [--record FILE.mcap] [--markers]
        [--namespace /NAME] [--board python|firmware]
        [--processes] [--json] [--plot FILE.png]

sim       trajectory_generator → inverse_kinematics → controller → simulator
emulated  the same, plus the stepper_bridge following the same joint
          trajectory on a board emulator (a pseudo-terminal; --board firmware:
          the real firmware in simavr)
hardware  trajectory_generator → inverse_kinematics → stepper_bridge on --port
          (open loop, as the built robots run)

The nodes run in this process (the control loop on its own executor, the rest
drained between its waits, both from one thread), or with ``--processes`` each
in its own child process (``delta-ros node NAME --ros-args --params-file``).
``--namespace /robot1`` puts every node, topic and the sim clock
(``/robot1/clock``) under the namespace, so several robots share a domain.
A status line is shown while it runs (on a terminal); the summary follows,
or with ``--json`` one JSON line with the keys max_platform_error,
rms_platform_error, cycles, missed_cycles, steps_commanded, steps_executed
(and more).  Errors: exit status 2, one line on stderr.
"""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

from delta_core.errors import DeltaError

from .options import RunError, RunOptions, parse_args
from .summary import format_summary


class Status:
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


@dataclass(frozen=True)
class RunResult:
    """The summary and the recorded platform track (t from the trajectory start, P, Pᵈ)."""

    summary: dict
    t: object
    P: object
    Pd: object


def _time_limit(opts: RunOptions) -> float:
    expected = opts.duration_s
    return opts.timeout_s or (expected * 4 + 60.0 if opts.clock == "wall"
                              else 60.0 + expected * opts.rate_hz / 50.0)   # >= 50 cycles/s


def _stall_report(monitor) -> str:
    seen = "; ".join(f"{k}: {v.message} ({', '.join(f'{kv.key}={kv.value}' for kv in v.values[:6])})"
                     for k, v in sorted(monitor.diagnostics.items()))
    return (f"the loop stalled: no new state for 30 s at t = {monitor.last_time_s:.3f} s "
            f"({len(monitor.pose_t)} states seen); diagnostics: {seen or 'none'}")


def _loop(p, limit: float, status) -> None:
    """Spin until the path is done; RunError on the time limit or a 30 s stall."""
    monitor, expected = p.monitor, p.opts.duration_s
    progress = [time.perf_counter(), len(monitor.pose_t)]
    while not p.path_done():
        now = time.perf_counter()
        if now - p.wall0 > limit:
            raise RunError(f"the run did not finish within {limit:g} s of wall time "
                           f"(reached t = {monitor.last_time_s:.3f} s)")
        if len(monitor.pose_t) != progress[1]:
            progress[:] = [now, len(monitor.pose_t)]
        elif now - progress[0] > 30.0:
            raise RunError(_stall_report(monitor))
        p.spin_once()
        if status is not None and status.enabled:
            el = time.perf_counter() - p.wall0
            n = len(monitor.pose_t)
            e = max(abs(x) for x in monitor.error_v[-1][:3]) if monitor.error_v else None
            status.show(f"t = {monitor.last_time_s:7.3f}/{expected:g} s  cycles {n}  "
                        f"{n / el if el > 0 else 0:7.0f}/s  wall {el:6.1f} s"
                        + (f"  joint error {e:.2e}" if e is not None else ""))


def _settle(p) -> None:
    """After the path: stop the plant, let the bridge finish and the last messages arrive."""
    nodes = p.nodes
    sim = p.in_process.get("simulator")
    if sim is not None:
        sim.stop()                    # (wall clock: it would run on)
    if "stepper_bridge" in nodes:
        p.wait_for(p.bridge_done, 60.0 + 2 * p.opts.duration_s, "the stepper bridge to finish")
        if "stepper_bridge" not in p.in_process:     # one more diagnostics round, final counts
            n0 = id(p.diagnostics("stepper_bridge"))
            p.wait_for(lambda: id(p.diagnostics("stepper_bridge")) != n0, 3.0,
                       "the stepper bridge's final diagnostics")
    # let the last messages (and, from child processes, a final diagnostics round) arrive
    p.spin_for(0.3)
    if "simulator" in nodes and sim is None:
        try:
            p.wait_for(lambda: p.diagnostics("simulator") is not None
                       and p.diagnostics("simulator").message == "done", 3.0,
                       "the simulator's final diagnostics")
        except RunError:
            pass


def run_to_end(p, timeout: float | None = None, status=None) -> None:
    """The main loop of a started Pipeline: run the path to its end and settle."""
    import gc
    # what exists now lives to the end: keep it out of the collector's scans (a full
    # collection over a large heap is a stall of tens of ms in a wall-clock loop)
    gc.collect()
    gc.freeze()
    if p.opts.clock == "wall":
        # a full collection is a stall of tens of ms (measured: up to 80 ms) that a
        # real-time loop cannot afford; reference cycles wait for the end of the run
        gc.disable()
    try:
        p.wall0 = time.perf_counter()
        _loop(p, timeout or _time_limit(p.opts), status)
        p.wall_time_s = time.perf_counter() - p.wall0
        _settle(p)
    finally:
        gc.enable()
        gc.unfreeze()
        if status is not None:
            status.done()


def run(opts: RunOptions, context=None) -> RunResult:
    """Run the pipeline; returns the summary (see the module docstring) and the track."""
    from ..pipeline import Pipeline
    with Pipeline(opts, context=context, background=False, status=opts.status) as p:
        out = p.wait_done(status=Status(opts.status))
        t, P, Pd = p.monitor.platform_track()
        if opts.plot:
            from ..plots import plot_run
            plot_run(p.monitor, out, opts.plot)
        return RunResult(out, t, P, Pd)


def main(argv=None) -> int:
    try:
        opts, as_json = parse_args(sys.argv[1:] if argv is None else argv, __doc__.split("\n\n")[0])
        summary = run(opts).summary
    except DeltaError as exc:
        print(f"delta-ros run: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("delta-ros run: interrupted", file=sys.stderr)
        return 130
    print(json.dumps(summary) if as_json else format_summary(summary))
    return 0
