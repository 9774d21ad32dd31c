"""Two lock-step robots in one ROS domain: /robot1 (3RUS) and /robot2 (3PUS) at the same time,
each on its own clock topic; each run is still exactly the core's closed loop without ROS.

Without the per-robot clock both simulators would publish /clock and every node would hear
two times at once (robot 2 stalls on "stamp is stale").
"""
import numpy as np
import pytest

import delta_ros
from delta_core import load_robot
from delta_core.control import make_controller
from delta_core.sim import simulate
from delta_core.trajectory.reference import reference

pytestmark = pytest.mark.ros
DURATION = 0.4


def test_two_namespaced_sim_clock_robots_run_side_by_side(ros_domain):
    kw = dict(clock="sim", duration_s=DURATION, t_from_s=0.1)
    with delta_ros.Pipeline(robot="3rus", namespace="robot1", **kw) as r1, \
            delta_ros.Pipeline(robot="3pus", namespace="/robot2", **kw) as r2:
        # both loops run now, each on its background executor
        s1, s2 = r1.wait_done(), r2.wait_done()
        # the other robot's endpoints reach this participant by discovery, which a loaded machine
        # delays (it once lagged the whole 0.4 s run): wait for them before reading the graph
        r1.wait_for(lambda: r1.monitor.count_publishers("/robot2/clock") >= 1
                    and r1.monitor.count_publishers("/robot2/joint_states") >= 1, 30.0,
                    "robot 2's publishers in robot 1's graph")
        graph = dict(r1.monitor.get_topic_names_and_types())
        tracks = [p.monitor.platform_track() for p in (r1, r2)]
        clock_pubs = {t: r1.monitor.count_publishers(t) for t in ("/clock", "/robot1/clock", "/robot2/clock")}
    assert clock_pubs == {"/clock": 0, "/robot1/clock": 1, "/robot2/clock": 1}
    assert "/robot1/joint_states" in graph and "/robot2/joint_states" in graph and "/joint_states" not in graph
    for s, (t, P, Pd), robot, ns in zip((s1, s2), tracks, ("3rus", "3pus"), ("/robot1", "/robot2")):
        assert s["namespace"] == ns and s["robot"] == robot
        assert s["cycles"] == 400 and s["missed_cycles"] == 0 and s["simulator_error"] is None
        desc = load_robot(robot)
        core = simulate(desc, make_controller("pd", desc, 1, "text"), reference(desc), DURATION, 1000.0)
        assert t.size == core.t.size
        assert np.linalg.norm(P - core.x, axis=1).max() <= 1e-6
        np.testing.assert_allclose(Pd, core.xd, rtol=0, atol=1e-12)


def test_run_namespace_is_checked():
    from delta_ros.runner import RunError
    with pytest.raises(RunError, match="--namespace must be like /robot1"):
        delta_ros.RunOptions(namespace="/robot 1")
