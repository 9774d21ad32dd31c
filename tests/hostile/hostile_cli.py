"""The many-cases CLI runner of the hostile-input suite and its refusal checks."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent.parent


def run_cases(module: str, cases: list, timeout: float, cwd=None, env=None) -> list:
    """Every argv of ``cases`` through ``module.main`` in one subprocess, within ``timeout`` s.

    A hang (a FIFO read, an unbounded job) fails the test through the timeout.
    """
    e = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg", **(env or {}))
    p = subprocess.run([sys.executable, str(HERE / "run_many.py"), module], input=json.dumps(cases),
                       capture_output=True, text=True, timeout=timeout, cwd=cwd, env=e)
    assert p.returncode == 0, f"the runner died: {p.stderr[-2000:]}"
    return json.loads(p.stdout)


def assert_refused(result, *, rc=2, words=()):
    """Exit status ``rc``, exactly one line on stderr, no traceback, the given words in it."""
    argv, err = result["argv"], result["stderr"]
    assert result["rc"] == rc, f"{argv}: rc {result['rc']!r}, stderr {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"{argv}: {len(lines)} lines on stderr: {err!r}"
    assert "Traceback" not in err and "internal error" not in err, f"{argv}: {err!r}"
    for w in words:
        assert w in err, f"{argv}: {w!r} not in {err!r}"
