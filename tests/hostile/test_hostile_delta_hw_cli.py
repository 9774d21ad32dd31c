"""``delta-hw`` against hostile input, with a board emulator on a pseudo-terminal: every case a
typed refusal (exit 2, one line, no file content), in bounded time; the emulator keeps running
and its axes never move."""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest

from hostile_cli import ROOT, assert_refused, run_cases
from hostile_files import secret_free


@pytest.fixture(scope="module")
def emulator():
    p = subprocess.Popen([sys.executable, "-m", "hardware.cli", "emulate", "--robot", "3rus", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        yield p, json.loads(p.stdout.readline())["port"]
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(10)
        finally:
            if p.poll() is None:
                p.kill()


def _positions(port):
    (r,) = run_cases("hardware.cli", [["status", "--port", port, "--json"]], timeout=60)
    assert r["rc"] == 0, r
    return json.loads(r["stdout"])["positions_steps"]


def test_hostile_arguments_and_files_are_refused_and_nothing_moves(emulator, hostile, tmp_path):
    proc, port = emulator
    before = _positions(port)
    long = tmp_path / "long.csv"             # two rows, 1e9 s apart: unbounded planning work
    long.write_text("t,q1,q2,q3\n0,0.3,0.3,0.3\n1e9,0.3,0.3,0.3\n")
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"t,q1,q2,q3\n\xff\xfe\x00\x01")
    files = ("fifo", "dev_zero", "directory", "secret_lines", "secret_yaml", "alias_bomb", "binary",
             "huge_integer", "missing", "latin1")
    cases = [["status", "--port", port, "--robot", hostile[c]] for c in files]
    cases += [["run", "--port", port, "--robot", "3rus", "--trajectory", f]
              for f in [hostile[c] for c in files] + [str(binary), str(long)]]
    cases += [["status", "--port", port, "--baud", b] for b in ("0", "-9600", "1e9", "9" * 40)]
    cases += [["move", "--port", port, "--joints", "0", "0", "0", "--time", t] for t in ("1e9", "inf", "0")]
    cases += [["emulate", "--latency-ms", v] for v in ("nan", "-5", "1e300")]
    cases += [["emulate", "--seed", v] for v in ("-1", "9" * 30, "x")]
    cases += [["home", "--port", port, "--robot", "3rus", "--joints", "9", "9", "9"],
              ["home", "--port", port, "--robot", "3pus", "--joints", "0.3", "0.3", "-1"],
              ["move", "--port", port, "--joints", "9", "9", "9", "--time", "1"],
              ["info", "--port", hostile["directory"]], ["info", "--port", "/dev/null"]]
    for r in run_cases("hardware.cli", cases, timeout=240):
        assert_refused(r)
        assert secret_free(r["stderr"]), r["stderr"]
    assert proc.poll() is None, "the emulator died"
    assert _positions(port) == before
