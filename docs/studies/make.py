"""Regenerate the figures and tables of docs/studies.md (run from the repository root).

    python docs/studies/make.py            # the small study (~1 min on 2 cores)
    python docs/studies/make.py --tune     # also the SMC tuning on examples/study_tune.yaml (~10 min)
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def cli(*args):
    print("$ delta-core", " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "delta_core.cli", *args], check=True, cwd=ROOT)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tune", action="store_true")
    ap.add_argument("--scheduler", default="local")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cli("study", "examples/study_small.yaml", "--out", tmp, "--scheduler", args.scheduler)
        for name in ("errors.png", "worst_vs_size.png", "summary.md"):
            shutil.copy(Path(tmp) / name, HERE / f"small_{name}")
    if args.tune:
        cli("tune", "--robot", "3rus", "--controller", "smc", "--design-model", "2",
            "--study", "examples/study_tune.yaml", "--maxiter", "12", "--popsize", "6", "--holdout", "64",
            "--scheduler", args.scheduler, "--out", str(HERE / "smc_model2_tuned.yaml"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
