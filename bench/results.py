"""Benchmark results as data: every bench module reports its figures here.

A figure is a row of a section (one section per bench module):

    rep = Report("core")
    rep.add("batched IK + model-1 ID, 3RUS", 142_000, "samples/s", aim=(">=", 100_000),
            baseline="literal loop 773 samples/s (same run)")
    rep.save()

``save()`` merges the section into ``$BENCH_OUT/results.json`` (default
``out/bench``), stamped with the machine and the commit; ``python -m
bench.render`` turns that file into the tables of docs/benchmarks.md, so no
figure in the docs is typed by hand.
"""
from __future__ import annotations

import json
import math
import os
import platform
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

OPS = {">=": lambda v, a: v >= a, "<=": lambda v, a: v <= a}


def out_dir() -> Path:
    return Path(os.environ.get("BENCH_OUT", "out/bench"))


@dataclass(frozen=True)
class Figure:
    name: str
    value: float
    unit: str
    aim: str = ""          # e.g. ">= 100000"; empty: no aim
    met: bool | None = None
    baseline: str = ""     # what the figure is compared with, measured in the same run
    note: str = ""


def _aim(aim) -> tuple:
    if aim is None:
        return "", None
    if isinstance(aim, str):
        return aim, None
    op, target = aim
    if op not in OPS:
        raise ValueError(f"aim operator must be one of {sorted(OPS)}, got {op!r}")
    return f"{op} {target:g}", (op, float(target))


class Report:
    """The figures of one bench module, in the order they were measured."""

    def __init__(self, section: str, title: str = ""):
        self.section, self.title = section, title or section
        self.figures: list[Figure] = []

    def add(self, name: str, value: float, unit: str, aim=None, baseline: str = "",
            note: str = "", met: bool | None = None) -> Figure:
        text, rule = _aim(aim)
        value = float(value)
        if met is None and rule is not None and math.isfinite(value):
            met = OPS[rule[0]](value, rule[1])
        fig = Figure(name, value, unit, text, met, baseline, note)
        self.figures.append(fig)
        return fig

    def save(self, path: Path | None = None) -> Path:
        path = Path(path) if path else out_dir() / "results.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        data = json.loads(path.read_text()) if path.exists() else {"sections": {}}
        data["machine"] = machine()
        data["sections"][self.section] = {
            "title": self.title, "measured_at": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
            "figures": [asdict(f) for f in self.figures]}
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1, allow_nan=True))
        os.replace(tmp, path)
        return path


def machine() -> dict:
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "commit": commit,
            "load_average": [round(x, 2) for x in os.getloadavg()]}
