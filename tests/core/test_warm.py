"""delta_core.warm: runs every step for every family, silently when not on a terminal."""
import io

from delta_core.warm import ROBOTS, warm


def test_warm_runs_each_extra_step_for_each_family_and_says_nothing_off_a_terminal():
    seen = []
    out = io.StringIO()
    seconds = warm(extra=[("probe", lambda d: seen.append(d.name))], stream=out)
    assert seen == list(ROBOTS) and seconds > 0.0
    assert out.getvalue() == ""


def test_warm_loads_the_kernels_the_ros_nodes_call_per_cycle():
    """A kernel warm leaves out is compiled by the first node that calls it, inside its timed waits."""
    import pytest

    from delta_core.jit import HAVE_NUMBA
    if not HAVE_NUMBA:
        pytest.skip("needs numba (pip install numba)")
    from delta_core.control.single import update_kernel
    from delta_core.sim.single_step import step_kernel
    warm(robots=("3rus",))
    assert update_kernel.signatures and step_kernel.signatures
