"""The scripts in examples/ run alone (``python examples/NAME.py``): each sets the loopback DDS
profile and leases its own ROS domain (both left unset here), and exits 0 when what it
asserts holds (its tracking error, the goals reached, the bridge's transitions and steps)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
NAMES = ("follow_reference_circle", "pick_and_place", "two_robots", "stepper_bridge_lifecycle")


def test_every_example_is_listed():
    assert sorted(p.stem for p in EXAMPLES.glob("*.py")) == sorted(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_example_exits_0(name):
    if name == "stepper_bridge_lifecycle":
        pytest.importorskip("hardware")
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_DOMAIN_ID", "FASTRTPS_DEFAULT_PROFILES_FILE")}
    r = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py")], capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0, f"{name}: {r.stdout[-2000:]}\n{r.stderr[-2000:]}"
    assert r.stdout.strip(), "an example says what it measured"
