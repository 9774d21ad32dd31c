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
    readme = tmp_path / "README.md"
    readme.write_text("top\n<!-- BEGIN bench-summary -->\n<!-- END bench-summary -->\nend\n")
    assert render_main(["--results", str(path), "--doc", str(doc), "--readme", str(readme)]) == 0
    text = doc.read_text()
    assert "old" not in text and text.startswith("intro") and text.rstrip().endswith("tail")
    assert "| batched IK + model-1 ID, 3RUS | 142,000 samples/s |  | >= 100000 | yes |" in text
    assert "| single sample | 250 µs | 660 µs numpy | <= 200 | **no** |" in text
    assert (tmp_path / "bench" / "results.json").exists()


def test_the_readme_gets_one_row_per_headline_with_the_range_of_its_group(tmp_path):
    rep = Report("loop", "Closed loop")
    rep.add("RTF × t_Pinocchio / 20 µs, compiled loop, 3RUS pd", 120.0, "×", aim=(">=", 30),
            baseline="RTF 70 by CPU time; Pinocchio 32.0 µs")
    rep.add("RTF × t_Pinocchio / 20 µs, compiled loop, 3PUS pd", 20.0, "×", aim=(">=", 30),
            baseline="RTF 12 by CPU time; Pinocchio 32.0 µs")
    rep.add("RTF of the Python loop", 1.0, "×")            # no aim: not part of the headline
    path = rep.save(tmp_path / "results.json")
    doc, readme = tmp_path / "b.md", tmp_path / "README.md"
    doc.write_text("<!-- BEGIN bench-results -->\n<!-- END bench-results -->\n")
    readme.write_text("<!-- BEGIN bench-summary -->\nold\n<!-- END bench-summary -->\n")
    assert render_main(["--results", str(path), "--doc", str(doc), "--readme", str(readme)]) == 0
    text = readme.read_text()
    row = next(ln for ln in text.splitlines() if ln.startswith("| closed loop"))
    assert "| 20–120 × | Pinocchio 32.0 µs | >= 30 | **no** |" in row     # one of two misses: not met
    assert "| hardware planning, 3PUS fast circle | not measured in this run |" in text
    assert "old" not in text


def test_a_bad_aim_operator_is_refused():
    with pytest.raises(ValueError, match="aim operator"):
        Report("x").add("f", 1.0, "s", aim=("~", 3))


def test_bench_runner_gives_options_to_the_one_module_named():
    from bench.__main__ import MODULES, _split
    assert _split(["ros_bench", "--out", "x"]) == (["ros_bench"], ["--out", "x"])
    assert _split([]) == (list(MODULES), [])
    with pytest.raises(SystemExit, match="exactly one module"):
        _split(["core_bench", "sim_bench", "--runs", "3"])
