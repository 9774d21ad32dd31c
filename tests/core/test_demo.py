"""``python -m delta_core.demo`` prints the model comparison the physics predicts and writes its plots.

Checked against an independent computation of the same scenario (the
conftest's analytic reference circle through the library) and against two
physical facts: the models agree on the slow circle, and their difference is
purely inertial, so it grows exactly as 1/T² from T = 10 s to T = 1 s.
"""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import inverse_dynamics

RATE_HZ = 200.0  # the demo's figures do not depend on the rate much; keep the test quick


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    p = subprocess.run([sys.executable, "-m", "delta_core.demo", "--out", str(out), "--rate", str(RATE_HZ)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out, p.stdout


def _rows(stdout, robot):
    """{(T, joint): [max1, max2, rel, dt1, dt2, rel]} of one robot's comparison table."""
    block = stdout.split(f"{robot}: one period")[1].split("\n\n")[0]
    rows = {}
    for ln in block.splitlines():
        m = re.match(r"\s*([\d.]+)\s+(\w+)\s+(.*)$", ln)
        if m and m.group(2)[-1] in "123":
            vals = [float(v.rstrip("%")) for v in m.group(3).split()]
            rows[(float(m.group(1)), m.group(2))] = vals
    return rows


def test_demo_table_matches_an_independent_run_of_the_reference_circle(demo_run, paths):
    _, stdout = demo_run
    desc = load_robot("3rus")
    rows = _rows(stdout, "3rus")
    assert len(rows) == 6
    for T in (10.0, 1.0):
        t, P, dP, ddP = paths.reference("3rus", T=T, n=int(T * RATE_HZ) + 1)
        r = {m: inverse_dynamics(desc, P[:-1], dP[:-1], ddP[:-1], model=m) for m in (1, 2)}
        for i, name in enumerate(desc.joint_names):
            mx1, mx2, rel, dt1, dt2, _ = rows[(T, name)]
            assert mx1 == pytest.approx(r[1].max_abs[i], abs=1e-6)
            assert mx2 == pytest.approx(r[2].max_abs[i], abs=1e-6)
            assert dt1 == pytest.approx(r[1].spread[i], abs=1e-6)
            assert dt2 == pytest.approx(r[2].spread[i], abs=1e-6)
            assert rel == pytest.approx(100 * (mx2 - mx1) / mx1, abs=0.01)
        if T == 10.0:
            assert abs(rel) < 0.5   # slow: the models agree
        else:
            assert rel > 5.0        # fast: model 2 needs clearly more torque


def test_model_difference_is_purely_inertial(demo_run):
    _, stdout = demo_run
    ratios = [float(x) for x in re.findall(r"-> ratio ([\d.]+)", stdout)]
    assert len(ratios) == 2  # 3RUS and 3PUS
    for q in ratios:
        assert q == pytest.approx(100.0, rel=1e-6)


def test_demo_writes_every_plot(demo_run):
    out, stdout = demo_run
    expected = [f"3rus_{k}.png" for k in ("joints_T1", "path")]
    expected += [f"{r}_{k}.png" for r in ("3rus", "3pus") for k in ("torques_T1", "model_comparison")]
    expected += [f"{r}_{k}.png" for r in ("3rus-li-xu", "3rus-staicu") for k in ("torques", "path")]
    for name in expected:
        f = out / name
        assert f.exists() and f.read_bytes()[:4] == b"\x89PNG", name
        assert name in stdout
    assert "3rus-li-xu (Li & Xu 2005)" in stdout and "3rus-staicu (Staicu 2003)" in stdout
    assert np.isfinite([float(v) for v in re.findall(r"max\|τ\| model 1 ([\d.]+)", stdout)]).all()
