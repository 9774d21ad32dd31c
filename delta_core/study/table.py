"""The study's table (one row per run), its summary per controller, and their files."""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_open, write_text
from .execution import RESULT_COLUMNS, StudyResult


@dataclass(frozen=True)
class Table:
    """Columns by name (lists of equal length), in a fixed order."""

    names: tuple
    data: dict

    def __len__(self):
        return len(self.data[self.names[0]]) if self.names else 0

    def column(self, name) -> np.ndarray:
        return np.asarray(self.data[name])

    def row(self, i) -> dict:
        return {n: self.data[n][i] for n in self.names}


def make_table(result: StudyResult) -> Table:
    names, data = None, {}
    for rp, res in zip(result.rows, result.results):
        rec = rp.columns()
        rec.update(res)
        if names is None:
            names = tuple(rec)
            data = {n: [] for n in names}
        for n in names:
            data[n].append(rec[n])
    return Table(names, data)


def _fmt(v):
    if isinstance(v, float):
        return repr(v)          # round-trips exactly
    return str(v)


def write_csv(table: Table, path) -> Path:
    path = Path(path)
    with atomic_open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(table.names)
        for i in range(len(table)):
            w.writerow([_fmt(table.data[n][i]) for n in table.names])
    return path


def write_parquet(table: Table, path) -> Path | None:
    """Parquet when pyarrow is installed (optional dependency); None otherwise."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    pq.write_table(pa.table({n: table.data[n] for n in table.names}), str(path))
    return Path(path)


def read_csv(path) -> Table:
    with Path(path).open() as fh:
        rows = list(csv.reader(fh))
    names = tuple(rows[0])
    data = {n: [] for n in names}
    for r in rows[1:]:
        for n, v in zip(names, r):
            data[n].append(_parse(v))
    return Table(names, data)


def _parse(v):
    for f in (int, float):
        try:
            return f(v)
        except ValueError:
            pass
    return v


SUMMARY_COLUMNS = ("controller", "design_model", "gains", "runs", "failures", "failure_rate",
                   "median_max_error", "p95_max_error", "worst_max_error", "median_rms_error",
                   "p95_rms_error", "peak_torque")


def group_key(table: Table, i: int) -> tuple:
    return (table.data["controller"][i], table.data["design_model"][i], table.data["gains"][i])


def summarize(table: Table) -> list:
    """Per (controller, design model, gains): median, 95th percentile and worst of the max and rms
    platform errors over the runs that did not diverge, and the failure rate."""
    groups = {}
    for i in range(len(table)):
        groups.setdefault(group_key(table, i), []).append(i)
    out = []
    emax, erms = table.column("max_platform_error"), table.column("rms_platform_error")
    div = table.column("diverged").astype(bool)
    tau = table.column("max_abs_torque")
    for (c, m, g), idx in groups.items():
        idx = np.asarray(idx)
        ok = idx[~div[idx]]
        stat = lambda a, f: float(f(a[ok])) if ok.size else float("nan")  # noqa: E731
        out.append(dict(controller=c, design_model=m, gains=g, runs=int(idx.size), failures=int(div[idx].sum()),
                        failure_rate=float(div[idx].mean()),
                        median_max_error=stat(emax, np.median), p95_max_error=stat(emax, lambda a: np.percentile(a, 95)),
                        worst_max_error=stat(emax, np.max), median_rms_error=stat(erms, np.median),
                        p95_rms_error=stat(erms, lambda a: np.percentile(a, 95)), peak_torque=stat(tau, np.max)))
    return out


def write_summary(summary: list, out_dir) -> list:
    out_dir = Path(out_dir)
    csv_path = out_dir / "summary.csv"
    with atomic_open(csv_path, "w", newline="") as fh:
        w = csv.DictWriter(fh, SUMMARY_COLUMNS)
        w.writeheader()
        for s in summary:
            w.writerow({k: _fmt(v) for k, v in s.items()})
    md = out_dir / "summary.md"
    lines = ["| controller | design model | gains | runs | failures | median max error [mm] | "
             "p95 max error [mm] | worst max error [mm] | p95 rms error [mm] | peak torque |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        mm = lambda k: f"{1e3 * s[k]:.4g}"  # noqa: E731
        lines.append(f"| {s['controller']} | {s['design_model']} | {s['gains']} | {s['runs']} | "
                     f"{s['failures']} ({100 * s['failure_rate']:.0f} %) | {mm('median_max_error')} | "
                     f"{mm('p95_max_error')} | {mm('worst_max_error')} | {mm('p95_rms_error')} | "
                     f"{s['peak_torque']:.4g} |")
    write_text(md, "\n".join(lines) + "\n")
    return [csv_path, md]


__all__ = ["Table", "make_table", "write_csv", "write_parquet", "read_csv", "summarize", "write_summary",
           "RESULT_COLUMNS"]
