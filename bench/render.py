"""Render the benchmark results into docs/benchmarks.md (``make docs``).

Reads ``$BENCH_OUT/results.json`` (written by ``make bench``), keeps a copy
as docs/bench/results.json (so that the rendered tables can be traced to the
data), and replaces the text between the markers

    <!-- BEGIN bench-results -->
    <!-- END bench-results -->

of docs/benchmarks.md with one table per section.  Nothing is typed by hand.
"""
from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from pathlib import Path

from .results import out_dir

BEGIN, END = "<!-- BEGIN bench-results -->", "<!-- END bench-results -->"


def fmt(v: float) -> str:
    if not math.isfinite(v):
        return str(v)
    a = abs(v)
    if a >= 1000:
        return f"{v:,.0f}"
    if a >= 10 or a == 0:
        return f"{v:.1f}".rstrip("0").rstrip(".")
    if a >= 0.01:
        return f"{v:.3g}"
    return f"{v:.2e}"


def table(section: dict) -> str:
    rows = ["| figure | measured | baseline (same run) | aim | met |", "|---|---|---|---|---|"]
    for f in section["figures"]:
        met = {True: "yes", False: "**no**", None: ""}[f["met"]]
        measured = f"{fmt(f['value'])} {f['unit']}".strip()
        if f.get("note"):
            measured += f" ({f['note']})"
        cells = (f["name"], measured, f["baseline"], f["aim"], met)
        rows.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


def render(data: dict) -> str:
    m = data.get("machine", {})
    head = (f"Measured by `make bench` at commit `{m.get('commit', '?')}` on {m.get('cpus', '?')} "
            f"CPUs ({m.get('processor', '?')}, Python {m.get('python', '?')}, load average "
            f"{', '.join(str(x) for x in m.get('load_average', []))} at the end).")
    parts = [head]
    for key, sec in data["sections"].items():
        parts.append(f"### {sec['title']}\n\n_{sec['measured_at']}_\n\n{table(sec)}")
    return "\n\n".join(parts)


def splice(doc: str, body: str) -> str:
    if BEGIN not in doc or END not in doc:
        raise SystemExit(f"render: markers {BEGIN} / {END} missing in the document")
    a, rest = doc.split(BEGIN, 1)
    _, b = rest.split(END, 1)
    return f"{a}{BEGIN}\n{body}\n{END}{b}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.render", description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=None, help="results.json (default $BENCH_OUT/results.json)")
    ap.add_argument("--doc", type=Path, default=Path("docs/benchmarks.md"))
    args = ap.parse_args(argv)
    keep = args.doc.parent / "bench" / "results.json"
    src = args.results or out_dir() / "results.json"
    if args.results is None and not src.exists() and keep.exists():
        src = keep                  # a fresh clone: re-render from the committed copy
    if not src.exists():
        print(f"render: {src} does not exist: run `make bench` first", file=sys.stderr)
        return 2
    data = json.loads(src.read_text())
    keep.parent.mkdir(parents=True, exist_ok=True)
    if keep.resolve() != src.resolve():
        shutil.copyfile(src, keep)
    args.doc.write_text(splice(args.doc.read_text(), render(data)))
    print(f"render: {len(data['sections'])} sections from {src} into {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
