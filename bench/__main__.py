"""Run every benchmark of the suite in turn (``make bench``).

    python -m bench                       # every module
    python -m bench core_bench sim_bench  # some of them
    python -m bench ros_bench --out X     # one module with its own options
"""
from __future__ import annotations

import importlib
import inspect
import sys
import time

MODULES = ("bench.core_bench", "bench.pinocchio_bench", "bench.loop_bench", "bench.sim_bench", "bench.study_bench",
           "bench.hardware_bench", "bench.firmware_bench", "bench.ros_bench")


def _split(argv: list) -> tuple:
    """Module names up to the first option; the options belong to the one module named."""
    k = next((i for i, a in enumerate(argv) if a.startswith("-")), len(argv))
    names, options = argv[:k], argv[k:]
    if options and len(names) != 1:
        raise SystemExit(f"python -m bench: options {' '.join(options)} need exactly one module before them, "
                         f"got {len(names)}")
    return names or list(MODULES), options


def main(argv=None) -> int:
    names, options = _split(list(argv if argv is not None else sys.argv[1:]))
    for name in names:
        mod = name if name.startswith("bench.") else f"bench.{name}"
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            print(f"== {mod}: not available ({exc})")
            continue
        if options and not inspect.signature(m.main).parameters:
            raise SystemExit(f"python -m bench: {mod} takes no options (got {' '.join(options)})")
        print(f"== {mod}", flush=True)
        t0 = time.perf_counter()
        m.main(options) if options else m.main()
        print(f"== {mod} done in {time.perf_counter() - t0:.1f} s\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
