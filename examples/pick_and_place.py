"""A pick-and-place cycle on the simulated 3RUS, sent as platform goals.

    .venv/bin/python examples/pick_and_place.py

Each goal (geometry_msgs/PointStamped on platform_goal) becomes a limited
straight move from where the last one ended; the script waits until the
platform is within 1 mm of it, "grips" for 0.2 s of robot time, and goes on.
Exit status 0 when every goal was reached, the joint tracking error stayed
small all the way, and no later goal tracked much worse than the first (a
move that started with a jump of the desired joints would).
"""
import sys

from delta_ros.dds import ensure_loopback
from delta_ros.domain import ensure_domain

ensure_loopback()            # FASTRTPS_DEFAULT_PROFILES_FILE: DDS on loopback only
lease = ensure_domain()      # ROS_DOMAIN_ID: a free domain of our own unless one is set

import delta_ros  # noqa: E402  (after the DDS settings)

HOME = (0.0, 0.0, -0.70)
ABOVE_PICK, PICK = (0.10, 0.00, -0.70), (0.10, 0.00, -0.78)
ABOVE_PLACE, PLACE = (-0.10, 0.05, -0.70), (-0.10, 0.05, -0.78)
CYCLE = [ABOVE_PICK, PICK, ABOVE_PICK, ABOVE_PLACE, PLACE, ABOVE_PLACE, HOME]

worst = []                   # largest joint tracking error of each move, rad

# no path: the generator only plans the goals; the plant waits (braked) for the first one
with delta_ros.Pipeline(robot="3rus", clock="sim", rate_hz=500.0, follow_path=False, start=HOME,
                        duration_s=600.0) as p:

    for goal in CYCLE:
        t_sent = p.sim_stamp_ns()
        p.publish_goal(goal)
        p.wait_for(lambda: p.distance_to(goal) < 1e-3, 60.0, f"the platform at {goal}")
        t0 = p.sim_stamp_ns()
        p.wait_for(lambda: p.sim_stamp_ns() - t0 >= 200_000_000, 30.0, "the grip")   # 0.2 s
        worst.append(p.max_tracking_error(since_ns=t_sent))
        print(f"at {goal}: {p.distance_to(goal) * 1e3:.3f} mm off, worst joint error of this move "
              f"{worst[-1]:.2e} rad")
    t_cycle = p.sim_stamp_ns() * 1e-9
    q = p.joint_states().position[:3]

later = max(worst[1:])
print(f"{len(CYCLE)} moves in {t_cycle:.2f} s of robot time, ending at joints "
      f"{', '.join(f'{v:.4f}' for v in q)} rad; worst joint error {max(worst):.2e} rad "
      f"(first move {worst[0]:.2e}, later ones {later:.2e})")
# the same order of magnitude: every move starts from rest where the last one ended
sys.exit(0 if max(worst) < 5e-3 and later < 10.0 * worst[0] else 1)
