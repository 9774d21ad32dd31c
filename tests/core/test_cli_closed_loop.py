"""`delta-core simulate` and `compare-controllers` through the real console entry point."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.kinematics import forward_kinematics

RUN_COLUMNS = "t,q1,q2,q3,dq1,dq2,dq3,qd1,qd2,qd3,x,y,z,xd,yd,zd,tau1,tau2,tau3".split(",")


def run(*args):
    return subprocess.run([sys.executable, "-m", "delta_core.cli", *args], capture_output=True, text=True,
                          timeout=300)


def test_simulate_json_summary_and_csv_agree_with_the_physics(tmp_path):
    out = tmp_path / "run.csv"
    png = tmp_path / "run.png"
    p = run("simulate", "--robot", "3rus", "--controller", "pd", "--design-model", "1", "--duration", "1.2",
            "--from", "1.0", "--out", str(out), "--plot", str(png), "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout.strip().splitlines()[-1])
    for k in ("max_joint_error", "rms_joint_error", "max_platform_error", "rms_platform_error",
              "final_platform_error", "max_abs_torque", "max_constraint_residual", "wall_time"):
        assert k in s and np.isfinite(s[k])
    # PD on its own design model, exact plant: the text gains reach 1e-4 m (issue 3)
    assert s["max_platform_error"] < 1e-4
    assert s["max_constraint_residual"] < 1e-8
    assert s["joint_limit_excursions"] == []      # the plant has no end stops: the CLI says when a run leaves the range
    with open(out) as fh:
        header = next(csv.reader(fh))
    assert set(RUN_COLUMNS) <= set(header)
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    col = {n: data[:, i] for i, n in enumerate(header)}
    assert len(data) == 1201 and col["t"][-1] == pytest.approx(1.2)
    # the recorded platform point is the forward kinematics of the recorded joints
    q = np.stack([col["q1"], col["q2"], col["q3"]], 1)[::100]
    P = np.stack([col["x"], col["y"], col["z"]], 1)[::100]
    np.testing.assert_allclose(forward_kinematics(load_robot("3rus"), q), P, atol=1e-12)
    # the summary is computed from the same samples
    sel = col["t"] >= 1.0 - 1e-12
    ep = np.linalg.norm(np.stack([col["x"] - col["xd"], col["y"] - col["yd"], col["z"] - col["zd"]], 1), axis=1)
    assert ep[sel].max() == pytest.approx(s["max_platform_error"], rel=1e-12)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize("args, needle", [
    (["--controller", "lqr"], "invalid choice"),
    (["--controller", "pd", "--gains", "nope"], "gain set"),
    (["--controller", "pd", "--design-model", "3"], "model"),
    (["--controller", "pd", "--duration", "0.5"], "after the end"),
    (["--controller", "pd", "--start", "0.9", "0", "-0.7"], "outside the workspace"),
])
def test_simulate_refuses_bad_input_with_one_line(args, needle):
    p = run("simulate", "--robot", "3rus", *args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert needle in lines[0]


def test_pid_gains_that_violate_hurwitz_are_refused(tmp_path):
    g = tmp_path / "g.yaml"
    g.write_text("pid: {kp: 10, kd: 1, ki: 50}\n")
    p = run("simulate", "--robot", "3pus", "--controller", "pid", "--gains", str(g), "--duration", "1.0")
    assert p.returncode == 2 and "4.35" in p.stderr and "Traceback" not in p.stderr


def test_compare_controllers_writes_sixteen_cases(tmp_path):
    out = tmp_path / "cmp"
    p = run("compare-controllers", "--robot", "3pus", "--gains", "tuned", "--duration", "0.3", "--from", "0.2",
            "--out", str(out))
    assert p.returncode == 0, p.stderr
    with open(out / "table.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 16
    assert {(r["controller"], r["design_model"], r["plant"]) for r in rows} == {
        (c, m, pl) for c in ("pd", "pid", "smc", "rbf-smc") for m in ("1", "2") for pl in ("exact", "perturbed")}
    # exact plant + own design model beats the perturbed plant for every controller
    err = {(r["controller"], r["design_model"], r["plant"]): float(r["max_platform_error"]) for r in rows}
    for c in ("pd", "pid", "smc", "rbf-smc"):
        assert err[(c, "1", "exact")] < err[(c, "1", "perturbed")]
    assert (out / "table.md").read_text().count("\n| ") >= 17
    for f in ("platform_errors.png", "joint_errors.png", "torques.png"):
        assert (out / f).stat().st_size > 10_000
    assert "\r" not in p.stderr   # progress is drawn on a terminal only, never into a log
