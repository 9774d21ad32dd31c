"""``delta-hw`` end to end: an emulator subprocess on a pty, then info/status/move/run against it.

The contract: command names, JSON keys, exit status 2 with one line on errors.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hw_helpers import circle_trajectory, platform_circle

ROOT = Path(__file__).resolve().parents[2]


def hw(*args, timeout=180):   # a cold numba cache compiles for a while on a busy machine
    return subprocess.run([sys.executable, "-m", "hardware.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


@pytest.fixture
def emulator_process():
    p = subprocess.Popen([sys.executable, "-m", "hardware.cli", "emulate", "--robot", "3rus", "--json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = p.stdout.readline()
        port = json.loads(line)["port"]
        assert port.startswith("/dev/")
        yield port
    finally:
        p.send_signal(signal.SIGINT)
        try:
            assert p.wait(10) == 0
        finally:
            if p.poll() is None:
                p.kill()


def one_line_error(r):
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("delta-hw: error: ") and "Traceback" not in r.stderr
    return lines[0]


def write_id_csv(path, robot, traj):
    """The core's inverse-dynamics CSV layout (tau columns are not used by delta-hw)."""
    P = platform_circle("3rus", traj.t)[0]
    cols = "t,x,y,z,q1,q2,q3,dq1,dq2,dq3,ddq1,ddq2,ddq3,tau1,tau2,tau3"
    data = np.column_stack((traj.t, P, traj.q, traj.dq, traj.ddq, np.zeros_like(traj.q)))
    np.savetxt(path, data, delimiter=",", header=cols, comments="", fmt="%.17g")


def test_emulate_info_status_move_run(emulator_process, tmp_path):
    port = emulator_process
    info = json.loads(hw("info", "--port", port, "--json").stdout)
    assert info["protocol_version"] == 2 and info["axes"] == 3 and info["clock_hz"] == 10_000_000
    st = json.loads(hw("status", "--port", port, "--json").stdout)
    for key in ("positions_steps", "queue_depth", "faults", "retransmits", "rejected_bytes"):
        assert key in st
    assert st["faults"] == [] and st["queue_depth"] == [0, 0, 0]
    robot, traj = circle_trajectory("3rus")
    # --watchdog 0.5: a stall of this busy test machine must not pass for a real fault (ROBUST)
    r = hw("move", "--port", port, "--joints", *(repr(float(v)) for v in traj.q[0]), "--time", "1.0", "--json",
           "--watchdog", "0.5")
    assert r.returncode == 0, r.stderr
    mv = json.loads(r.stdout)
    assert mv["steps_executed"] == mv["steps_commanded"]
    csv = tmp_path / "id.csv"
    write_id_csv(csv, robot, traj)
    r = hw("run", "--port", port, "--robot", "3rus", "--trajectory", str(csv), "--json", "--watchdog", "0.5")
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    for key in ("steps_commanded", "steps_executed", "max_step_time_error_us", "link_utilisation", "retransmits"):
        assert key in rep
    assert rep["steps_executed"] == rep["steps_commanded"] and min(rep["steps_commanded"]) > 20_000
    # the reference circle starts and ends at speed: sent as it is, with a warning on each end
    assert "starts at 24824 steps/s on axis 2" in r.stderr and "ends at 24824 steps/s" in r.stderr
    assert 0 < rep["max_step_time_error_us"] <= 25.0 and 0 < rep["link_utilisation"] <= 0.30
    st = json.loads(hw("status", "--port", port, "--json").stdout)
    start = [int(np.floor(v + 0.5)) for v in traj.q[0] * 5000 * 10 / (2 * np.pi)]
    assert st["positions_steps"] == start and st["faults"] == []
    # refusals: one line, exit 2
    err = one_line_error(hw("move", "--port", port, "--joints", "0", "0", "0", "--time", "0.05"))
    assert "above the axis" in err and "slowing the trajectory down" in err
    assert "outside its limits" in one_line_error(
        hw("move", "--port", port, "--joints", "0", "0", "5", "--time", "1"))
    assert "does not exist" in one_line_error(
        hw("run", "--port", port, "--robot", "3rus", "--trajectory", str(tmp_path / "nope.csv")))
    r = hw("move", "--port", port, "--joints", "0.3", "0.3", "0.3", "--time", "0.05", "--time-scale", "--json")
    assert r.returncode == 0 and "slowed down" in r.stderr
    assert json.loads(r.stdout)["time_scale"] > 1


def test_errors_are_one_line_with_status_2(tmp_path):
    assert "cannot open serial port" in one_line_error(hw("info", "--port", str(tmp_path / "ttyNONE")))
    one_line_error(hw("bogus"))
    one_line_error(hw("move", "--port", "x", "--joints", "0", "0", "--time", "1"))
    one_line_error(hw("move", "--port", "x", "--joints", "0", "0", "0", "--time", "-1"))
    one_line_error(hw("emulate", "--byte-error-rate", "1.5"))
    assert "needs --robot" in one_line_error(hw("emulate", "--drop-steps-over-torque"))


def test_entry_point_is_declared():
    text = (ROOT / "pyproject.toml").read_text()
    assert 'delta-hw = "hardware.cli:main"' in text
    assert os.path.exists(ROOT / "hardware" / "PROTOCOL.md")


def test_hostile_inputs_are_typed_one_line_errors(emulator_process, tmp_path):
    """Issue 12: --baud 0, --time 1e9, a binary CSV, a bad robot file, a second host on the port."""
    port = emulator_process
    assert "baud" in one_line_error(hw("info", "--port", port, "--baud", "0"))
    assert "3600 s" in one_line_error(
        hw("move", "--port", port, "--joints", "0.3", "0.3", "0.3", "--time", "1e9"))
    binary = tmp_path / "bin.csv"
    binary.write_bytes(bytes(range(256)) * 8)
    assert "binary, not text" in one_line_error(
        hw("run", "--port", port, "--robot", "3rus", "--trajectory", str(binary)))
    bad = tmp_path / "robot.yaml"
    bad.write_text("family: [rus\n")
    one_line_error(hw("status", "--port", port, "--robot", str(bad)))
    from hardware.axis import BoardConfig
    from hardware.board import Board
    holder = Board(port, BoardConfig())
    holder.open()
    try:
        err = one_line_error(hw("status", "--port", port))
        assert "in use by another host" in err and port in err
    finally:
        holder.close()
    assert json.loads(hw("status", "--port", port, "--json").stdout)["faults"] == []
