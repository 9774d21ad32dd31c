"""``delta-ros run emulated --board firmware``: the same ROS pipeline, with the stepper bridge
driving the real firmware ELF in simavr (``delta-hw emulate --firmware``) instead of the Python
board emulator; every commanded step is executed by the firmware."""
import pytest

from delta_ros.runner import RunOptions, run

pytestmark = pytest.mark.ros


def _firmware_or_skip():
    try:
        from hardware import firmware_sim as fs
    except ImportError:
        pytest.skip("the firmware board (hardware.firmware_sim, delta-hw emulate --firmware) is not "
                    "in this tree yet")
    if fs.missing_tools():
        pytest.skip(f"needs the Debian packages {fs.DEBIAN_PACKAGES}")
    try:
        fs.ensure_built()
    except fs.FirmwareSimError as exc:
        pytest.skip(f"the firmware is not built yet: {exc}")


# Open: on this loaded machine the first run against the firmware lost the link ("no valid frame
# for 1 s") during the circle; the circle may also exceed the firmware's step-rate identity limits
# (then the bridge needs time_scale). Reported, not yet fixed: non-strict xfail, so a pass shows.
@pytest.mark.xfail(strict=False, reason="firmware: long streamed moves end in an UNDERRUN fault (open)")
def test_emulated_pipeline_runs_on_the_firmware_in_simavr(ros_context):
    _firmware_or_skip()
    s = run(RunOptions(mode="emulated", board="firmware", robot="3rus", duration_s=1.2, status=False),
            context=ros_context).summary
    assert s["bridge_error"] is None
    assert s["steps_commanded"] > 10_000                       # approach + one turn of the circle
    assert s["steps_executed"] == s["steps_commanded"]
    assert s["max_platform_error"] <= 1e-3 and s["cycles"] == 1200
