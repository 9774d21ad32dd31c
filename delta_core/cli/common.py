"""What every ``delta-core`` subcommand shares: the parser class, argument types,
robot loading, progress lines, error context and atomic CSV output."""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from ..atomic import atomic_open
from ..errors import KinematicsError

PROG = "delta-core"
EXIT_USAGE = 2          # user errors: bad input of any kind
EXIT_INTERNAL = 1       # a bug: reported on one line all the same
PROGRESS_MIN_SAMPLES = 50_000   # below this the work takes well under a second
WRITE_CHUNK_ROWS = 20_000


class UsageError(Exception):
    """Bad command-line arguments (argparse's own errors end up here)."""

    def __init__(self, message: str, prog: str | None = None):
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """argparse that raises instead of printing the usage block and exiting.

    The contract is one line on stderr; ``main`` prints it.
    """

    def error(self, message):
        raise UsageError(f"{message} (see '{self.prog} --help')", self.prog)


# ----------------------------------------------------------------------------- argument types


def finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def positive(text: str) -> float:
    v = finite(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def model(text: str) -> int:
    if text not in ("1", "2"):
        raise argparse.ArgumentTypeError(f"must be 1 (rigid rods) or 2 (point masses), got {text!r}")
    return int(text)


def robot_arg(sp) -> None:
    sp.add_argument("--robot", required=True, metavar="NAME|FILE",
                    help="preset name (see 'delta-core presets') or a YAML/TOML description")


def check_work(count: float, limit: int, what: str, flags: str) -> None:
    """Refuse a request for more than ``limit`` units of work, naming the flags and the limit."""
    if not count <= limit:
        raise UsageError(f"{flags} asks for {count:.6g} {what}, more than the limit of {limit}")


# ----------------------------------------------------------------------------- robots and output


def load(args):
    from ..robot import load_robot

    return load_robot(args.robot)


def effort_unit(desc) -> str:
    return desc.effort_unit


def coordinate_names(desc) -> list[str]:
    """Names of the 12 model-1 coordinates in the thesis order (the family module's names)."""
    return [*desc.joint_names, *desc.kinematics.PASSIVE_NAMES, "x", "y", "z"]


def fmt_point(p) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in p) + ")"


def one_line(text) -> str:
    return " ".join(str(text).split())


def note(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


class Progress:
    """A progress line on stderr for long work (silent for small jobs).

    On a terminal the line is rewritten in place; otherwise one line per
    ~10 % so that logs stay short.
    """

    def __init__(self, label: str, total: int, stream=None, min_total: int = PROGRESS_MIN_SAMPLES):
        self.label, self.total = label, int(total)
        self.stream = sys.stderr if stream is None else stream
        self.active = self.total >= min_total
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_pct = -100
        self._t0 = time.perf_counter()

    def update(self, done: int) -> None:
        if not self.active:
            return
        pct = int(100 * done / max(self.total, 1))
        if self.tty or pct - self._last_pct >= 10 or done >= self.total:
            end = "\r" if self.tty and done < self.total else "\n"
            el = time.perf_counter() - self._t0
            self.stream.write(f"{PROG}: {self.label}: {pct:3d}% ({done}/{self.total} samples, {el:.1f} s){end}")
            self.stream.flush()
            self._last_pct = pct


def with_time(exc: KinematicsError, t, source: str) -> KinematicsError:
    """The same error, saying which file and at what time t the bad sample lies."""
    if exc.sample is None or not 0 <= exc.sample < len(t):
        return exc
    return type(exc)(f"{exc.reason} ({source}, t = {t[exc.sample]:.9g} s)", exc.sample, exc.point, exc.leg)


def write_columns(path, columns, data, progress: Progress | None = None) -> None:
    """CSV with a header and every float at full precision (%.17g, theory §9).

    Written to a temporary file and renamed, so a failed run leaves the old
    file (or none) behind, never a half-written one.
    """
    with atomic_open(path, "w", newline="") as fh:
        fh.write(",".join(columns) + "\n")
        for a in range(0, len(data), WRITE_CHUNK_ROWS):
            np.savetxt(fh, data[a:a + WRITE_CHUNK_ROWS], fmt="%.17g", delimiter=",")
            if progress is not None:
                progress.update(min(a + WRITE_CHUNK_ROWS, len(data)))

