"""Follow the 3RUS reference circle in lock-step simulated time and check the tracking error.

    .venv/bin/python examples/follow_reference_circle.py

trajectory_generator -> inverse_kinematics -> controller (pd) -> simulator, all
in this process; exit status 0 when the platform error after the first second
stays under 1 mm.
"""
import sys

from delta_ros.dds import ensure_loopback
from delta_ros.domain import ensure_domain

ensure_loopback()            # FASTRTPS_DEFAULT_PROFILES_FILE: DDS on loopback only
lease = ensure_domain()      # ROS_DOMAIN_ID: a free domain of our own unless one is set

import delta_ros  # noqa: E402  (after the DDS settings)

with delta_ros.Pipeline(robot="3rus", controller="pd", clock="sim", duration_s=2.0) as p:
    s = p.wait_done()

print(f"{s['cycles']} cycles; platform error after {s['t_from_s']:g} s: max {s['max_platform_error']:.3e} m, "
      f"rms {s['rms_platform_error']:.3e} m")
ok = s["cycles"] == 2000 and s["max_platform_error"] < 1e-3
sys.exit(0 if ok else 1)
