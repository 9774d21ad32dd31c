"""The whole sim pipeline (generator → IK → controller → simulator) in lock-step sim time:
it tracks the reference circles and is the same run as the core's simulator without ROS."""
import numpy as np
import pytest

from delta_core import load_robot
from delta_core.control import make_controller
from delta_core.sim import simulate
from delta_core.trajectory.reference import reference
from delta_ros.runner import RunOptions, run

pytestmark = pytest.mark.ros
DURATION = 1.2


@pytest.mark.parametrize("robot", ["3rus", "3pus"])
def test_reference_circle_is_tracked_and_equals_the_core_simulator(ros_context, robot):
    res = run(RunOptions(mode="sim", robot=robot, controller="pd", clock="sim", duration_s=DURATION,
                         rate_hz=1000.0, status=False), context=ros_context)
    s = res.summary
    assert s["cycles"] == 1200 and s["missed_cycles"] == 0
    assert s["max_platform_error"] <= 1e-3
    desc = load_robot(robot)
    core = simulate(desc, make_controller("pd", desc, 1, "text"), reference(desc), DURATION, 1000.0)
    # the same samples: t_k = k / rate from the start point at rest
    assert res.t.size == core.t.size
    np.testing.assert_allclose(res.t, core.t, rtol=0, atol=1e-12)
    gap = np.linalg.norm(res.P - core.x, axis=1).max()
    assert gap <= 1e-6, gap
    np.testing.assert_allclose(res.Pd, core.xd, rtol=0, atol=1e-12)     # the desired path too
    cs = core.summary(1.0)
    assert abs(s["max_platform_error"] - cs["max_platform_error"]) <= 1e-6
    assert abs(s["rms_platform_error"] - cs["rms_platform_error"]) <= 1e-6
