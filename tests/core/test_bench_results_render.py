"""Benchmark figures reach the docs through data: Report -> results.json -> docs table."""
import json

import pytest

from bench.render import main as render_main
from bench.results import Report


def test_report_renders_into_the_marked_table(tmp_path):
    rep = Report("core", "Numeric core")
    rep.add("batched IK + model-1 ID, 3RUS", 142_000, "samples/s", aim=(">=", 100_000))
    rep.add("single sample", 250.0, "µs", aim=("<=", 200), baseline="660 µs numpy")
    path = rep.save(tmp_path / "results.json")
    data = json.loads(path.read_text())
    figs = data["sections"]["core"]["figures"]
    assert [f["met"] for f in figs] == [True, False]
    doc = tmp_path / "benchmarks.md"
    doc.write_text("intro\n<!-- BEGIN bench-results -->\nold\n<!-- END bench-results -->\ntail\n")
    assert render_main(["--results", str(path), "--doc", str(doc)]) == 0
    text = doc.read_text()
    assert "old" not in text and text.startswith("intro") and text.rstrip().endswith("tail")
    assert "| batched IK + model-1 ID, 3RUS | 142,000 samples/s |  | >= 100000 | yes |" in text
    assert "| single sample | 250 µs | 660 µs numpy | <= 200 | **no** |" in text
    assert (tmp_path / "bench" / "results.json").exists()


def test_a_bad_aim_operator_is_refused():
    with pytest.raises(ValueError, match="aim operator"):
        Report("x").add("f", 1.0, "s", aim=("~", 3))
