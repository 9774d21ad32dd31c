"""``delta-core study``: a grid / Monte Carlo robustness study over perturbed plants (docs/studies.md)."""
from __future__ import annotations

from pathlib import Path

from .common import UsageError


def dask_args(sp) -> None:
    """Where the runs go (shared with ``tune``)."""
    sp.add_argument("--scheduler", default="local", metavar="local|serial|tcp://HOST:8786",
                    help="local: a Dask LocalCluster of this machine's cores on 127.0.0.1 (default); "
                         "serial: this process; an address: your running Dask cluster")
    sp.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: cores)")


def check_dask_args(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    s = args.scheduler
    if s not in ("local", "serial") and not (s.startswith("tcp://") or s.startswith("tls://")):
        raise UsageError(f"--scheduler must be local, serial or a Dask address tcp://HOST:PORT, got {s!r}")


def register(sub) -> None:
    sp = sub.add_parser("study", help="a grid / Monte Carlo robustness study over perturbed plants")
    sp.add_argument("spec", metavar="SPEC.yaml", help="study spec (see examples/study_small.yaml)")
    sp.add_argument("--out", required=True, metavar="DIR",
                    help="writes table.csv (+ table.parquet), summary.csv/.md, errors.png, worst_vs_size.png")
    dask_args(sp)
    sp.add_argument("--runs-per-task", type=int, default=None, metavar="N",
                    help="runs per Dask task (default: ~2 s of work each)")
    sp.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..progress import Progress
    from ..study.run import run_study
    from ..study.spec import load_spec

    check_dask_args(args)
    if args.runs_per_task is not None and args.runs_per_task < 1:
        raise UsageError(f"--runs-per-task must be >= 1, got {args.runs_per_task}")
    spec = load_spec(args.spec)
    with Progress(f"study {spec.name} ({spec.runs} runs)") as bar:
        out = run_study(spec, args.out, scheduler=args.scheduler, workers=args.workers,
                        runs_per_chunk=args.runs_per_task, progress=bar.update, plots=not args.no_plots)
    div = sum(out.table.data["diverged"])
    print(f"{spec.desc.name}: {len(out.table)} runs in {out.wall_time:.1f} s ({out.tasks} tasks, "
          f"{60 * len(out.table) / max(out.wall_time, 1e-9):.0f} runs/min), {div} diverged")
    print(Path(args.out, "summary.md").read_text(), end="")
    return 0
