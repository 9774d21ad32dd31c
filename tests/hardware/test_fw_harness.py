"""The simavr harness (hardware/firmware/sim/harness.c) never outlives its use: SIGTERM ends it at once
(edge log flushed), and it exits by itself when the process that started it dies (a killed test
worker leaks no delta-sim)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hardware import firmware_sim as fs


@pytest.fixture(scope="module")
def built():
    if fs.missing_tools():
        pytest.skip(f"needs the Debian packages {fs.DEBIAN_PACKAGES}")
    return fs.ensure_built()


def _gone(pid: int, within_s: float) -> bool:
    end = time.monotonic() + within_s
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        try:                                    # a zombie child of ours counts as gone once reaped
            if os.waitpid(pid, os.WNOHANG)[0] == pid:
                return True
        except ChildProcessError:
            pass
        time.sleep(0.05)
    return False


def test_sigterm_ends_the_harness_and_flushes_its_log(built, tmp_path):
    sim = fs.FirmwareSim(workdir=tmp_path)
    sim.start()
    pid = sim.proc.pid
    t0 = time.monotonic()
    assert sim.stop(timeout_s=5.0) == 0                 # SIGTERM: exit 0, not the SIGKILL fallback
    assert time.monotonic() - t0 < 3.0
    assert _gone(pid, 1.0)
    assert (tmp_path / "edges.txt").read_text().startswith("# delta-sim edge log")


PARENT = r"""
import subprocess, sys
p = subprocess.Popen([sys.argv[1], sys.argv[2]], stdout=subprocess.PIPE, text=True)
print(p.stdout.readline().strip(), flush=True)      # the harness's first line: it runs
sys.stdin.read()                                     # until killed
"""


def test_the_harness_exits_when_the_process_that_started_it_dies(built):
    elf, harness = built
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(harness), str(elf)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        pid = json.loads(parent.stdout.readline())["pid"]
        parent.send_signal(signal.SIGKILL)           # no chance to stop its child
        parent.wait(5)
        assert _gone(pid, 5.0), "delta-sim outlived the process that started it"
    finally:
        if parent.poll() is None:
            parent.kill()
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, UnboundLocalError):
            pass
