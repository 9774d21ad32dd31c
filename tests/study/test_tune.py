"""Tuning: the sampled-loop stability check against the textbook bound, and a tiny search whose
gains file `delta-core simulate --gains FILE` takes."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from delta_core.control import load_gains
from delta_core.robot import load_robot
from delta_core.study.tune import spectral_radius

ROOT = Path(__file__).resolve().parents[2]


def test_spectral_radius_matches_the_sampled_pd_bound():
    # ZOH double integrator under a = -kp e - kd ė: characteristic z² − (2 − kp dt²/2 − kd dt) z
    # + (1 − kd dt + kp dt²/2); Jury's 1 + T + D > 0 gives kd dt < 2 (the binding bound for kp dt² < 2 kd dt)
    dt, kp = 1e-3, 1e4
    edge = 2.0 / dt
    assert spectral_radius(kp, 0.98 * edge, 0.0, dt, False) < 1.0
    assert spectral_radius(kp, 1.02 * edge, 0.0, dt, False) > 1.0
    # continuous poles -kd/2 ± ...: a slow loop is ~exp(p dt)
    kd = 20.0
    rho = spectral_radius(100.0, kd, 0.0, dt, False)
    assert rho == pytest.approx(math.exp(-kd / 2 * dt), rel=1e-3)
    # a tick of delay shrinks the margin
    assert spectral_radius(kp, 0.9 * edge, 0.0, dt, True) > 1.0


def test_tiny_tune_writes_a_gains_file_simulate_takes(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump(dict(robot="3rus", duration=0.3, t_from=0.15, samples=2, seed=2,
                                        torque_limit=40.0, design_model=2, uncertainty=dict(mass=0.2))))
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    out = tmp_path / "smc.yaml"
    p = subprocess.run([sys.executable, "-m", "delta_core.cli", "tune", "--robot", "3rus", "--controller", "smc",
                        "--design-model", "2", "--study", str(spec), "--maxiter", "1", "--popsize", "2",
                        "--holdout", "2", "--scheduler", "serial", "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    g = load_gains("smc", load_robot("3rus"), 2, str(out))
    rep = json.loads(out.with_suffix(".json").read_text())
    assert [r["gains"] for r in rep["holdout"]] == ["study-tuned", "text", "tuned"]
    assert g.k_pd[0] == pytest.approx(rep["gains"]["k_pd"]) and rep["stability_radius"] < 1.0
    s = subprocess.run([sys.executable, "-m", "delta_core.cli", "simulate", "--robot", "3rus", "--controller", "smc",
                        "--design-model", "2", "--gains", str(out), "--duration", "0.2", "--from", "0.1", "--json"],
                       capture_output=True, text=True, env=env, timeout=300)
    assert s.returncode == 0, s.stderr
    assert json.loads(s.stdout.splitlines()[-1])["gains"] == str(out)
