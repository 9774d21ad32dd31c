"""Two simulated robots side by side in one ROS domain, each in its namespace with its own clock.

    .venv/bin/python examples/two_robots.py

A 3RUS under /robot1 and a 3PUS under /robot2 follow their reference circles
at the same time, both in lock-step simulated time: each simulator publishes
its clock on NAMESPACE/clock, and every node of that robot listens there
(``/clock:=NAMESPACE/clock``), so the two never mix their time.  Exit status
0 when both track within 1 mm.
"""
import sys

from delta_ros.dds import ensure_loopback
from delta_ros.domain import ensure_domain

ensure_loopback()            # FASTRTPS_DEFAULT_PROFILES_FILE: DDS on loopback only
lease = ensure_domain()      # ROS_DOMAIN_ID: a free domain of our own unless one is set

import delta_ros  # noqa: E402  (after the DDS settings)

with delta_ros.Pipeline(robot="3rus", namespace="/robot1", duration_s=1.5) as r1, \
        delta_ros.Pipeline(robot="3pus", namespace="/robot2", duration_s=1.5) as r2:
    # both are running now (each on its own background executor)
    s1, s2 = r1.wait_done(), r2.wait_done()
    # robot 2's endpoints reach robot 1's participant by discovery (slower on a loaded machine)
    r1.wait_for(lambda: r1.monitor.count_publishers("/robot2/clock") >= 1, 30.0,
                "robot 2's clock in robot 1's graph")
    clocks = sorted(t for t, _ in r1.monitor.get_topic_names_and_types() if t.endswith("clock"))

for s in (s1, s2):
    print(f"{s['namespace']}: {s['robot']}, {s['cycles']} cycles, platform error max "
          f"{s['max_platform_error']:.3e} m, rms {s['rms_platform_error']:.3e} m")
print("clock topics:", ", ".join(clocks))
ok = all(s["cycles"] == 1500 and s["max_platform_error"] < 1e-3 for s in (s1, s2)) \
    and clocks == ["/robot1/clock", "/robot2/clock"]
sys.exit(0 if ok else 1)
