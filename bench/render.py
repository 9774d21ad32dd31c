"""Render the benchmark results into docs/benchmarks.md (``make docs``).

Reads ``$BENCH_OUT/results.json`` (written by ``make bench``), keeps a copy
as docs/bench/results.json (so that the rendered tables can be traced to the
data), and replaces the text between the markers

    <!-- BEGIN bench-results -->
    <!-- END bench-results -->

of docs/benchmarks.md with one table per section, and the text between

    <!-- BEGIN bench-summary -->
    <!-- END bench-summary -->

of README.md with one row per headline aim (``HEADLINES``): the aim, the
figure measured, the baseline of the same run and whether it is met.
Nothing is typed by hand.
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
SUMMARY = ("<!-- BEGIN bench-summary -->", "<!-- END bench-summary -->")

# The README's rows: (label, section, figure-name prefix).  A prefix that
# matches several figures (controllers, robots) gives one row with their range;
# the row is met only if every one of them is.
HEADLINES = (
    ("closed loop, one compiled call per tick (RTF × t_Pinocchio / 20 µs)", "loop", "RTF × t_Pinocchio"),
    ("single-sample IK + inverse dynamics ÷ Pinocchio's speed", "pinocchio", "single-sample IK + model-1 ID"),
    ("batched IK + inverse dynamics ÷ Pinocchio's per-sample rate", "pinocchio", "batched IK + model-1 ID"),
    ("hardware planning, 3RUS fast circle", "planning", "planning, 3RUS"),
    ("hardware planning, 3PUS fast circle", "planning", "planning, 3PUS"),
    ("planning with the torque check, both circles", "planning", "planning with the torque check"),
    ("ROS sim-clock pipeline ÷ bare ping-pong", "ros", "sim-clock pipeline"),
    ("ROS wall clock 500 Hz, missed cycles", "ros", "wall clock 500 Hz"),
    ("ROS wall clock 1 kHz, missed cycles", "ros", "wall clock 1000 Hz, 30 s"),
    ("ROS wall clock 1 kHz, latency state → command p99", "ros", "wall clock 1000 Hz: latency"),
    ("N = 64 robots in lock-step, robot-s per CPU-s", "sim", "N = 64"),
    ("… the study's configuration", "study", "N = 64"),
    ("firmware: aggregate step rate, 3 axes at once", "firmware", "max aggregate step rate"),
    ("firmware: fast 3RUS circle, CPU share of the step interrupts", "firmware", "fast 3RUS circle at full speed: CPU"),
    ("firmware: fast 3RUS circle, link use", "firmware", "fast 3RUS circle at full speed: link"),
    ("firmware: flash", "firmware", "flash use"),
    ("firmware: RAM", "firmware", "RAM use"),
)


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


def _baseline(texts: list) -> str:
    """What a group's baselines share ('; '-parts, e.g. Pinocchio's time of the run), else each one's first part."""
    parts = [t.split("; ") for t in texts if t]
    if not parts:
        return ""
    shared = [p for p in parts[0] if all(p in q for q in parts[1:])]
    heads = shared if len(parts) > 1 and shared else list(dict.fromkeys(p[0] for p in parts))
    return " · ".join(h.split(" (")[0] if h.count("(") > h.count(")") else h for h in heads)


def summary_row(data: dict, label: str, section: str, prefix: str) -> str:
    figs = [f for f in data["sections"].get(section, {}).get("figures", []) if f["name"].startswith(prefix)]
    figs = [f for f in figs if f["aim"]] or figs            # a figure without an aim only if no other matches
    if not figs:
        return f"| {label} | not measured in this run | | | |"
    vals = [f["value"] for f in figs]
    unit = figs[0]["unit"]
    measured = f"{fmt(vals[0])} {unit}" if len(figs) == 1 else f"{fmt(min(vals))}–{fmt(max(vals))} {unit}"
    mets = [f["met"] for f in figs]
    met = "yes" if all(m is True for m in mets) else "**no**" if any(m is False for m in mets) else ""
    cells = (label, measured.strip(), _baseline([f["baseline"] for f in figs]), figs[0]["aim"], met)
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def summary(data: dict) -> str:
    m = data.get("machine", {})
    rows = ["| headline | measured | baseline (same run) | aim | met |", "|---|---|---|---|---|"]
    rows += [summary_row(data, *h) for h in HEADLINES]
    return "\n".join(rows) + (f"\n\n`make bench` at `{m.get('commit', '?')}` on {m.get('cpus', '?')} CPUs; "
                               "every figure and how it is measured: [docs/benchmarks.md](docs/benchmarks.md).")


def splice(doc: str, body: str, markers: tuple = (BEGIN, END)) -> str:
    begin, end = markers
    if begin not in doc or end not in doc:
        raise SystemExit(f"render: markers {begin} / {end} missing in the document")
    a, rest = doc.split(begin, 1)
    _, b = rest.split(end, 1)
    return f"{a}{begin}\n{body}\n{end}{b}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.render", description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=None, help="results.json (default $BENCH_OUT/results.json)")
    ap.add_argument("--doc", type=Path, default=Path("docs/benchmarks.md"))
    ap.add_argument("--readme", type=Path, default=Path("README.md"), help="gets the headline table")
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
    args.readme.write_text(splice(args.readme.read_text(), summary(data), SUMMARY))
    print(f"render: {len(data['sections'])} sections from {src} into {args.doc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
