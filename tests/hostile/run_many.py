"""Runs one CLI's ``main`` over many argument lists in ONE process (a subprocess of the test).

    python run_many.py MODULE < cases.json   ->   JSON list of {rc, stdout, stderr}

Each case is a real call of the console script's ``main`` (as the entry
point makes it); one process per case class keeps the hostile suite fast.
An exception escaping ``main`` is reported as rc "escaped" with its type, so
the test names it; the process itself must survive every case.
"""
import contextlib
import importlib
import io
import json
import os
import sys


def _limit_file_size() -> None:
    """HOSTILE_FSIZE=N: writes past N bytes fail with EFBIG (a full disk, reproducibly)."""
    import resource
    import signal

    n = int(os.environ["HOSTILE_FSIZE"])
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))


def main() -> int:
    if os.environ.get("HOSTILE_FSIZE"):
        _limit_file_size()
    module = importlib.import_module(sys.argv[1])
    cases = json.load(sys.stdin)
    out = []
    for argv in cases:
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            try:
                rc = module.main(argv)
            except SystemExit as exc:          # argparse's own exit (delta-hw --help etc.)
                rc = exc.code
            except BaseException as exc:       # noqa: BLE001 -- the test reports it
                rc = f"escaped {type(exc).__name__}: {exc}"
        out.append(dict(argv=argv, rc=rc, stdout=std.getvalue(), stderr=err.getvalue()))
    json.dump(out, sys.__stdout__)
    return 0


if __name__ == "__main__":
    sys.exit(main())
