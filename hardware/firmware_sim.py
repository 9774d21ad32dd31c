"""The Main-board firmware (ATmega2560 ELF) running in simavr, as a board on a pseudo-terminal.

``FirmwareSim`` starts the harness ``hardware/firmware/build/delta-sim`` on an
ELF (default: the built ``hardware/firmware/build/firmware.elf``; ``build()``
runs ``make`` when it is missing).  The harness bridges UART0 to a pty at the
real byte rate and locks simulated time to wall time, so the host talks to it
exactly as to the board on a USB adapter.  Every STEP, DIR and ENABLE edge is
logged with its CPU cycle (the test oracle, never on the wire); the log is
complete once the simulation has stopped (``stop()``, then ``edges()``).

Needs the Debian packages in ``DEBIAN_PACKAGES``; ``missing_tools()`` names
what is missing so that callers can refuse (or skip) in one line.
"""
from __future__ import annotations

import json
import select
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import HardwareError

DEBIAN_PACKAGES = "gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavrparts1"
FIRMWARE_DIR = Path(__file__).resolve().parent / "firmware"
BUILD_DIR = FIRMWARE_DIR / "build"
DEFAULT_ELF = BUILD_DIR / "firmware.elf"
HARNESS = BUILD_DIR / "delta-sim"
#: the harness's clock start must be a multiple of this (the firmware's clock keeps the high half)
CLOCK_START_STEP = 1 << 16


class FirmwareSimError(HardwareError):
    """The firmware simulation cannot be built or started, or it died."""


def missing_tools() -> list:
    """What of the AVR toolchain and simavr is not installed (empty when all is there)."""
    miss = []
    for exe in ("avr-gcc", "avr-objcopy"):
        if shutil.which(exe) is None:
            miss.append(exe)
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        miss.append("simavr headers (libsimavr-dev)")
    if not (FIRMWARE_DIR / "Makefile").exists():
        miss.append(f"firmware sources ({FIRMWARE_DIR.name}/Makefile)")
    return miss


def toolchain_message() -> str:
    return (f"the firmware board needs the AVR toolchain and simavr "
            f"(missing: {', '.join(missing_tools())}): apt-get install {DEBIAN_PACKAGES}")


def build(timeout_s: float = 300.0) -> tuple:
    """``make -C hardware/firmware all sim``; returns (ELF, harness) paths."""
    if missing_tools():
        raise FirmwareSimError(toolchain_message())
    try:
        r = subprocess.run(["make", "-s", "-C", str(FIRMWARE_DIR), "all", "sim"], capture_output=True,
                           text=True, timeout=timeout_s)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FirmwareSimError(f"building the firmware failed: {exc}") from None
    if r.returncode != 0 or not DEFAULT_ELF.exists() or not HARNESS.exists():
        tail = " | ".join((r.stderr or r.stdout).strip().splitlines()[-3:])
        raise FirmwareSimError(f"building the firmware failed (make -C {FIRMWARE_DIR}): {tail}")
    return DEFAULT_ELF, HARNESS


def _stale(target: Path, sources) -> bool:
    if not target.exists():
        return True
    t = target.stat().st_mtime
    return any(p.stat().st_mtime > t for p in sources if p.exists())


def ensure_built() -> tuple:
    """The default ELF and the harness, (re)built when missing or older than their sources."""
    srcs = list((FIRMWARE_DIR / "src").glob("*")) + [FIRMWARE_DIR / "Makefile",
                                                      FIRMWARE_DIR.parent / "protocol.py"]
    sim_srcs = list((FIRMWARE_DIR / "sim").glob("*"))
    if _stale(DEFAULT_ELF, srcs) or _stale(HARNESS, sim_srcs):
        return build()
    return DEFAULT_ELF, HARNESS


@dataclass(frozen=True)
class Edges:
    """Pin edges of one simulation, in board clock ticks (``clock_hz``), unwrapped from 0 at boot.

    ``step_ticks[k]``: tick of every STEP pulse (rising edge) of axis k;
    ``step_dirs[k]``: the DIR pin level at that pulse (1 high, 0 low);
    ``enable[k]``: (tick, level) of the ENABLE edges; ``estop``: (tick, level)
    of the estop input (0 = asserted: the input has a pull-up);
    ``clock_start``: the board clock at tick 0 (the wire clock is
    (clock_start + tick) mod 2^32).
    """

    clock_hz: int
    clock_start: int
    step_ticks: tuple
    step_dirs: tuple
    step_cycles: tuple
    dir_edges: tuple
    enable: tuple
    estop: np.ndarray


def _header(line: str, f_cpu: int, prescaler: int, clock_start: int) -> tuple:
    """f_cpu, prescaler and clock_start from the log's first line ("# delta-sim edge log 1: f_cpu ...")."""
    words = line.split()
    vals = dict(f_cpu=f_cpu, prescaler=prescaler, clock_start=clock_start)
    for key in vals:
        if key in words:
            vals[key] = int(words[words.index(key) + 1])
    return vals["f_cpu"], vals["prescaler"], vals["clock_start"]


def parse_edge_log(text: str, f_cpu: int = 16_000_000, prescaler: int = 8, clock_start: int = 0) -> Edges:
    """Edges from the harness's log: ``S|D|E axis level tick cycle`` and ``X - level tick cycle`` lines."""
    steps, cycles, dirs = ([[] for _ in range(3)] for _ in range(3))
    dir_edges, enable = ([[] for _ in range(3)] for _ in range(2))
    estop = []
    dir_level = [0, 0, 0]
    for line in text.splitlines():
        if not line or line[0] == "C":
            continue
        if line[0] == "#":
            if line.startswith("# delta-sim edge log"):
                f_cpu, prescaler, clock_start = _header(line, f_cpu, prescaler, clock_start)
            continue
        kind, axis, level, tick, cycle = line.split()
        level, tick = int(level), int(tick)
        if kind == "X":
            estop.append((tick, level))
            continue
        k = int(axis)
        if kind == "S":
            if level:                       # a pulse is its rising edge (the segment's tick)
                steps[k].append(tick)
                cycles[k].append(int(cycle))
                dirs[k].append(dir_level[k])
        elif kind == "D":
            dir_level[k] = level
            dir_edges[k].append((tick, level))
        elif kind == "E":
            enable[k].append((tick, level))

    def arr(x, dtype=np.int64, shape=None):
        a = np.array(x, dtype)
        return a.reshape(shape) if shape else a
    return Edges(f_cpu // prescaler, clock_start,
                 tuple(arr(s) for s in steps), tuple(arr(d, np.int8) for d in dirs),
                 tuple(arr(c) for c in cycles), tuple(arr(e, shape=(-1, 2)) for e in dir_edges),
                 tuple(arr(e, shape=(-1, 2)) for e in enable), arr(estop, shape=(-1, 2)))


class FirmwareSim:
    """One simulated Main board (``start()`` -> ``port``; ``stop()`` -> ``edges()``/``stats()``)."""

    def __init__(self, elf=None, *, error_rate: float = 0.0, drop_rate: float = 0.0, seed: int = 1,
                 clock_start: int = 0, log: bool = True, fast: bool = False, workdir=None,
                 harness=None):
        for name, v in (("error_rate", error_rate), ("drop_rate", drop_rate)):
            if not (isinstance(v, (int, float)) and 0.0 <= v < 1.0):
                raise FirmwareSimError(f"{name} must be a probability in [0, 1), got {v!r}")
        if not (isinstance(clock_start, int) and 0 <= clock_start < 1 << 32
                and clock_start % CLOCK_START_STEP == 0):
            raise FirmwareSimError(f"clock_start must be a multiple of {CLOCK_START_STEP} below 2^32, "
                                   f"got {clock_start!r}")
        self.elf = Path(elf) if elf is not None else None
        self.harness = Path(harness) if harness is not None else None
        self.error_rate, self.drop_rate, self.seed = error_rate, drop_rate, int(seed)
        self.clock_start = clock_start
        self.fast = fast
        self._own_dir = workdir is None
        self.workdir = Path(workdir) if workdir is not None else None
        self.log_path = self.stats_path = None
        self.want_log = log
        self.proc = None
        self.port = None
        self.info = {}
        self.returncode = None
        self.stderr = ""

    # ------------------------------------------------------------ lifecycle
    def start(self, timeout_s: float = 20.0) -> str:
        if self.elf is None or self.harness is None:
            elf, harness = ensure_built()
            self.elf = self.elf or elf
            self.harness = self.harness or harness
        if not self.elf.is_file():
            raise FirmwareSimError(f"firmware ELF '{self.elf}' does not exist")
        if self.workdir is None:
            self.workdir = Path(tempfile.mkdtemp(prefix="delta-sim-"))
        self.log_path = self.workdir / "edges.txt"
        self.stats_path = self.workdir / "stats.json"
        cmd = [str(self.harness), str(self.elf), "--stats", str(self.stats_path), "--seed", str(self.seed)]
        if self.want_log:
            cmd += ["--log", str(self.log_path)]
        if self.error_rate:
            cmd += ["--error-rate", repr(float(self.error_rate))]
        if self.drop_rate:
            cmd += ["--drop-rate", repr(float(self.drop_rate))]
        if self.clock_start:
            cmd += ["--clock-start", str(self.clock_start)]
        if self.fast:
            cmd.append("--fast")
        try:
            self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.PIPE, text=True)
        except OSError as exc:
            raise FirmwareSimError(f"cannot start the simulation harness '{self.harness}': {exc}") from None
        self._err_chunks = []
        self._err_thread = threading.Thread(target=self._drain_stderr, args=(self.proc.stderr,), daemon=True)
        self._err_thread.start()
        line = self._first_line(timeout_s)
        try:
            self.info = json.loads(line)
            self.port = self.info["port"]
        except (ValueError, KeyError, TypeError):
            self.stop()
            raise FirmwareSimError(f"the simulation harness printed {line!r} instead of its port; "
                                   f"stderr: {self.stderr.strip()[-300:]}") from None
        return self.port

    def _drain_stderr(self, pipe) -> None:
        """Read the harness's stderr as it comes (a full pipe would block it), keeping the last 8 kB."""
        try:
            for line in pipe:
                self._err_chunks.append(line)
                while sum(map(len, self._err_chunks)) > 8192 and len(self._err_chunks) > 1:
                    self._err_chunks.pop(0)
        except (OSError, ValueError):
            pass

    def _stderr_text(self) -> str:
        return "".join(getattr(self, "_err_chunks", []))

    def _first_line(self, timeout_s):
        end = time.monotonic() + timeout_s
        out = self.proc.stdout
        while time.monotonic() < end:
            r, _, _ = select.select([out], [], [], 0.1)
            if r:
                return out.readline()
            if self.proc.poll() is not None:
                break
        if self.proc.poll() is None:
            self._kill()
        self._err_thread.join(1.0)
        err = self._stderr_text()
        raise FirmwareSimError(f"the firmware simulation did not start within {timeout_s} s: {err.strip()[-300:]}")

    @property
    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def set_estop_input(self, asserted: bool = True) -> None:
        """Assert (or release) the estop input pin of the simulated chip."""
        if not self.alive:
            raise FirmwareSimError("the firmware simulation is not running")
        self.proc.send_signal(signal.SIGUSR1 if asserted else signal.SIGUSR2)

    def _kill(self, timeout_s: float = 5.0) -> None:
        """SIGKILL the harness (by its PID) and reap it."""
        try:
            self.proc.kill()
            self.proc.wait(timeout_s)
        except (OSError, subprocess.TimeoutExpired):
            pass

    def stop(self, timeout_s: float = 10.0) -> int:
        """Stop the simulation: SIGTERM (the harness flushes its edge log and stats and exits), then,
        if it has not exited within ``timeout_s``, SIGKILL; always reaped."""
        if self.proc is None:
            return self.returncode
        if self.proc.poll() is None:
            try:
                self.proc.send_signal(signal.SIGTERM)
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self._kill()
            except OSError:
                pass
        self.returncode = self.proc.returncode
        if getattr(self, "_err_thread", None) is not None:
            self._err_thread.join(2.0)
        self.stderr = self._stderr_text()
        for s in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            try:
                s.close()
            except OSError:
                pass
        self.proc = None
        return self.returncode

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def cleanup(self) -> None:
        self.stop()
        if self._own_dir and self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)

    # ------------------------------------------------------------ results (after stop)
    def edges(self) -> Edges:
        if self.alive:
            raise FirmwareSimError("stop() the simulation before reading its edge log (it is buffered)")
        if self.log_path is None or not self.log_path.exists():
            raise FirmwareSimError("no edge log: the simulation ran without --log or did not start")
        return parse_edge_log(self.log_path.read_text(), clock_start=self.clock_start)

    def stats(self) -> dict:
        if self.alive:
            raise FirmwareSimError("stop() the simulation before reading its statistics")
        try:
            return json.loads(self.stats_path.read_text())
        except (OSError, ValueError) as exc:
            raise FirmwareSimError(f"no statistics from the simulation: {exc}") from None


def wait_forever(sim: FirmwareSim) -> int:
    """Block until the harness exits (or KeyboardInterrupt); returns its exit status."""
    try:
        while sim.alive:
            time.sleep(0.2)
    finally:
        code = sim.stop()
    return code if code is not None else 0


__all__ = ["DEBIAN_PACKAGES", "Edges", "FirmwareSim", "FirmwareSimError", "build", "ensure_built",
           "missing_tools", "parse_edge_log", "toolchain_message", "wait_forever"]
