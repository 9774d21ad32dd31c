"""A whole study: execute, then write the table, the summary and the PNGs."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from .execution import execute
from .figures import plot_study
from .table import Table, make_table, summarize, write_csv, write_parquet, write_summary
from ..atomic import write_text


@dataclass(frozen=True)
class StudyOutput:
    table: Table
    summary: list
    files: list
    wall_time: float
    tasks: int


def run_study(spec, out_dir, scheduler: str | None = "local", workers: int | None = None,
              runs_per_chunk: int | None = None, progress=None, client=None, plots: bool = True) -> StudyOutput:
    """Run every row of ``spec`` and write table.csv (+ table.parquet), summary.csv/.md, errors.png,
    worst_vs_size.png and study.json (timing) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = execute(spec, scheduler=scheduler, workers=workers, runs_per_chunk=runs_per_chunk,
                  progress=progress, client=client)
    table = make_table(res)
    summary = summarize(table)
    files = [write_csv(table, out / "table.csv")]
    pq = write_parquet(table, out / "table.parquet")
    files += [pq] if pq else []
    files += write_summary(summary, out)
    if plots:
        files += plot_study(table, out, title=f"{spec.desc.name}: {spec.name}, {len(table)} runs")
    info = dict(name=spec.name, robot=spec.desc.name, runs=len(table), tasks=res.tasks,
                wall_time_s=res.wall_time, runs_per_min=60.0 * len(table) / max(res.wall_time, 1e-9))
    write_text(out / "study.json", json.dumps(info, indent=1) + "\n")
    files.append(out / "study.json")
    return StudyOutput(table, summary, files, res.wall_time, res.tasks)
