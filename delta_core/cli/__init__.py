"""``delta-core``: the numeric core from the command line (a contract: names and columns are kept).

Subcommands (one module each in this package)
---------------------------------------------
``presets``           the shipped robot descriptions.
``ik``                closed-form inverse kinematics of one platform point.
``fk``                forward kinematics of one joint vector.
``trajectory``        sample a platform path (reference, circle, helix, line,
                      p2p, pick-and-place) into a CSV file.
``inverse-dynamics``  τ along a CSV trajectory with model 1 or 2, written as
                      CSV (t,x,y,z,q1..3,dq1..3,ddq1..3,tau1..3) at full
                      precision, with a summary and an optional PNG.
``simulate``          one closed-loop run (controller at a rate, zero-order
                      hold, model-1 plant), CSV + JSON summary + PNG.
``compare-controllers`` the 16 cases of Bảng 4.1/4.3 with tables and PNGs.
``study``             a grid / Monte Carlo study over perturbed plants (Dask).
``tune``              gains searched over a study's plants (differential evolution).

A new subcommand is a module here with ``register(sub)`` (adds its parser
and ``set_defaults(func=run)``) named in ``SUBCOMMANDS``.

``--robot`` takes a preset name or a YAML/TOML description file.  Every error
a user can cause (bad robot file, unreachable point, bad CSV, bad arguments,
a request too large) ends with exit status 2 and one line on stderr, never a
traceback; an unexpected internal error ends with status 1, also on one line
(set ``DELTA_CORE_DEBUG=1`` to see its traceback).  Output files are written
atomically: a failed run leaves the previous file in place.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..errors import DeltaError
from .common import (EXIT_INTERNAL, EXIT_USAGE, PROG, Parser, Progress, UsageError,  # noqa: F401
                     one_line, write_columns)
from .inverse_dynamics import id_columns, read_trajectory, run_inverse_dynamics  # noqa: F401
from .simulate import RUN_COLUMNS, SUMMARY_KEYS  # noqa: F401
from .trajectory import PATH_OPTIONS, PATHS  # noqa: F401

# In the order `delta-core --help` lists them.
SUBCOMMANDS = ("presets", "ik", "fk", "trajectory", "inverse_dynamics", "simulate", "compare", "study", "tune")


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog=PROG, description="Kinematics and inverse dynamics of 3RUS / 3PUS Delta robots.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return p


def _report(command: str, exc: BaseException) -> int:
    """One line on stderr for an exception; the exit status."""
    def say(text):
        print(f"{command}: {text}", file=sys.stderr)

    if isinstance(exc, UsageError):
        print(f"{exc.prog or command}: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    if isinstance(exc, DeltaError):
        say(f"error: {one_line(exc)}")
        return EXIT_USAGE
    if isinstance(exc, OSError):
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        say(f"error: cannot access{where}: {exc.strerror or one_line(exc)}")
        return EXIT_USAGE
    if isinstance(exc, MemoryError):
        say("error: not enough memory for this request (ask for fewer samples or a shorter run)")
        return EXIT_USAGE
    if isinstance(exc, (OverflowError, UnicodeError)):
        say(f"error: {'a number is too large' if isinstance(exc, OverflowError) else 'text cannot be decoded'}"
            f" ({type(exc).__name__})")
        return EXIT_USAGE
    say(f"internal error: {type(exc).__name__}: {one_line(exc)} (set DELTA_CORE_DEBUG=1 for a traceback)")
    return EXIT_INTERNAL


def main(argv=None) -> int:
    # Never die on a console that cannot print "·" or "τ".
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="replace")
    command = PROG
    try:
        args = build_parser().parse_args(argv)
        command = f"{PROG} {args.command}"
        return int(args.func(args) or 0)
    except BrokenPipeError:
        # the reader went away (`delta-core presets | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 -- every error ends as one line (bugs: status 1)
        if os.environ.get("DELTA_CORE_DEBUG") and not isinstance(exc, (UsageError, DeltaError)):
            raise
        return _report(command, exc)
