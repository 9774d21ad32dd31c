"""A study's table: every row re-runs alone with the same numbers; diverging runs are rows too."""
import math

import pytest

from delta_core.study import rerun_row, run_study, spec_from_mapping
from delta_core.study.table import read_csv

SPEC = dict(name="t", robot="3rus", duration=0.3, t_from=0.1, seed=11, samples=3, torque_limit=None,
            diverge_error=0.2, design_model=2,
            uncertainty=dict(mass=0.2, payload=[0, 0.2], coulomb=[0, 0.1], noise_q=1e-5, noise_dq=1e-3,
                             disturbance=[0, 1]),
            grid={"gains": ["tuned", {"kp": 4e6, "kd": 3000}], "controller": ["pd"]})


def test_table_rerun_and_divergence(tmp_path):
    spec = spec_from_mapping(SPEC)
    out = run_study(spec, tmp_path, scheduler="serial", runs_per_chunk=2)
    tab = read_csv(tmp_path / "table.csv")
    assert len(tab) == spec.runs == 6
    for name in ("table.csv", "summary.csv", "summary.md", "errors.png", "worst_vs_size.png"):
        assert (tmp_path / name).stat().st_size > 0
    div = tab.column("diverged")
    assert div.tolist() == [0, 0, 0, 1, 1, 1]          # the wild gains diverge, recorded with when and why
    assert all(0 < tab.data["t_diverged"][i] <= 0.3 for i in (3, 4, 5))
    assert "divergence bound" in tab.data["reason"][3] or "singular" in tab.data["reason"][3]
    summ = {s["gains"]: s for s in out.summary}
    assert summ["custom"]["failure_rate"] == 1.0 and summ["tuned"]["failures"] == 0
    # any row alone, in a fresh batch, gives the same numbers as in the table (bit for bit)
    for i in (1, 4):
        again = rerun_row(spec, i)
        for k in ("max_platform_error", "rms_platform_error", "max_abs_torque", "diverged"):
            a, b = float(again[k]), float(tab.data[k][i])
            assert a == b or (math.isnan(a) and math.isnan(b)), (i, k)
    # the noise differs from row to row (seeded per row, not per study)
    assert len(set(tab.data["noise_seed"])) == 6
    pytest.importorskip("pyarrow")
    assert (tmp_path / "table.parquet").stat().st_size > 0
