"""Run every benchmark of the suite in turn (``make bench``)."""
from __future__ import annotations

import importlib
import sys
import time

MODULES = ("bench.core_bench", "bench.pinocchio_bench", "bench.loop_bench", "bench.sim_bench", "bench.study_bench",
           "bench.hardware_bench", "bench.firmware_bench", "bench.ros_bench")


def main(argv=None) -> int:
    names = (argv if argv is not None else sys.argv[1:]) or MODULES
    for name in names:
        mod = name if name.startswith("bench.") else f"bench.{name}"
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            print(f"== {mod}: not available ({exc})")
            continue
        print(f"== {mod}", flush=True)
        t0 = time.perf_counter()
        m.main()
        print(f"== {mod} done in {time.perf_counter() - t0:.1f} s\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
