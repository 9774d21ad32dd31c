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


def test_emulated_pipeline_runs_on_the_firmware_in_simavr(ros_context):
    _firmware_or_skip()
    s = run(RunOptions(mode="emulated", board="firmware", robot="3rus", duration_s=1.2, status=False),
            context=ros_context).summary
    assert s["bridge_error"] is None
    assert s["steps_commanded"] > 10_000                       # approach + one turn of the circle
    assert s["steps_executed"] == s["steps_commanded"]
    assert s["max_platform_error"] <= 1e-3 and s["cycles"] == 1200
