"""delta_core.warm: runs every step for every family, silently when not on a terminal."""
import io

from delta_core.warm import ROBOTS, warm


def test_warm_runs_each_extra_step_for_each_family_and_says_nothing_off_a_terminal():
    seen = []
    out = io.StringIO()
    seconds = warm(extra=[("probe", lambda d: seen.append(d.name))], stream=out)
    assert seen == list(ROBOTS) and seconds > 0.0
    assert out.getvalue() == ""
