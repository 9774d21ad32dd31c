"""What a run is asked to do: ``RunOptions`` (validated) and the ``delta-ros run`` command line."""
from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass

from delta_core.errors import DeltaError

MODES = ("sim", "emulated", "hardware")
BOARDS = ("python", "firmware")
_NAMESPACE = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")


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
    trajectory_rate_hz: float = 0.0     # points per second; 0 = automatic (see plan.node_parameters)
    timeout_s: float = 0.0          # wall-time limit; 0 = automatic
    status: bool = True
    namespace: str = ""             # '' or '/robot1': every node, topic and the sim clock under it
    markers: bool = False           # publish robot_markers (also on with record)
    board: str = "python"           # emulated mode: the Python emulator or the firmware in simavr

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
        ns = self.namespace.rstrip("/")
        if ns and not ns.startswith("/"):
            ns = "/" + ns
        if ns and not _NAMESPACE.fullmatch(ns):
            raise RunError(f"--namespace must be like /robot1 (letters, digits, _), got {self.namespace!r}")
        object.__setattr__(self, "namespace", ns)
        if self.board not in BOARDS:
            raise RunError(f"--board must be one of {BOARDS}, got {self.board!r}")
        if self.board == "firmware" and self.mode != "emulated":
            raise RunError("--board firmware is for emulated mode (the firmware runs in simavr)")


class _Parser(argparse.ArgumentParser):
    def error(self, message):               # one line, exit status 2
        raise RunError(message)


def build_parser(description: str = "") -> argparse.ArgumentParser:
    p = _Parser(prog="delta-ros run", description=description)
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
    p.add_argument("--namespace", default="",
                   help="run every node under this namespace (e.g. /robot1); on the sim clock the "
                        "robot's clock is NAMESPACE/clock, so several robots share a domain")
    p.add_argument("--markers", action="store_true",
                   help="publish robot_markers (visualization_msgs/MarkerArray, frame 'base') for "
                        "RViz / Foxglove (always on with --record)")
    p.add_argument("--board", default="python", choices=BOARDS,
                   help="emulated mode: the Python board emulator (default) or the firmware in simavr")
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no live status line")
    return p


def parse_args(argv, description: str = "") -> tuple:
    """(RunOptions, as_json) from the ``delta-ros run`` arguments; RunError on bad ones."""
    a = build_parser(description).parse_args(argv)
    opts = RunOptions(mode=a.mode, robot=a.robot, controller=a.controller, design_model=a.design_model,
                      gains=a.gains, perturbed=a.perturbed, clock=a.clock, duration_s=a.duration,
                      rate_hz=a.rate, port=a.port, record=a.record, processes=a.processes,
                      path=a.path, period_s=a.period, t_from_s=getattr(a, "t_from"),
                      start=tuple(a.start) if a.start else None, plot=a.plot, timeout_s=a.timeout,
                      bridge_process=not a.bridge_in_process, trajectory_rate_hz=a.trajectory_rate,
                      status=not a.quiet, namespace=a.namespace, markers=a.markers, board=a.board)
    return opts, a.json
