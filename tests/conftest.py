"""Suite-wide set-up: every compiled kernel is compiled once, before any test runs.

On a cold numba cache (a clean clone, or any compiled module just edited) each
kernel's first call compiles it: minutes in all, which would land inside timed
waits (a ROS transition, a board's watchdog) and, under pytest-xdist, be done
by every worker again.  The controller process pays it once here; the workers
then load the cached code.  ``DELTA_WARM=0`` skips it (targeted runs on a warm
cache).
"""
from __future__ import annotations

import os
import sys


def _plan_once(desc) -> None:
    """The hardware planner's kernels and its compiled torque check, as the stepper bridge warms them."""
    from delta_ros.nodes.stepper_bridge import warm_up_planner
    from hardware.stepping import warm_kernels

    warm_kernels()
    warm_up_planner(desc)


def pytest_configure(config):
    if hasattr(config, "workerinput") or os.environ.get("DELTA_WARM", "1") == "0":
        return          # an xdist worker: the controller has warmed the cache already
    from delta_core.warm import warm
    seconds = warm(extra=[("hardware planner", _plan_once)], stream=sys.stderr)
    if seconds > 20:
        print(f"compiled the kernels in {seconds:.0f} s (cached for later runs)", file=sys.stderr)
