"""Drive the stepper bridge on the board emulator through its lifecycle.

    .venv/bin/python examples/stepper_bridge_lifecycle.py

The emulator (``delta-hw emulate``) is a Main board behind a pseudo-terminal;
the bridge (a managed node) is configured (opens the port, sends the axis
setup), activated (drivers on, robot declared at home), given a joint target
on position_commands, deactivated (decelerates, drivers off) and cleaned up
(port closed).  Exit status 0 when every transition succeeded, the joints
reached the target and every commanded step was executed.
"""
import sys

import numpy as np

from delta_ros.dds import ensure_loopback
from delta_ros.domain import ensure_domain

ensure_loopback()            # FASTRTPS_DEFAULT_PROFILES_FILE: DDS on loopback only
lease = ensure_domain()      # ROS_DOMAIN_ID: a free domain of our own unless one is set

import delta_ros  # noqa: E402  (after the DDS settings)
from delta_core import load_robot  # noqa: E402
from delta_core.kinematics import inverse_kinematics  # noqa: E402
from delta_ros.diagnostics import values_of  # noqa: E402

desc = load_robot("3rus")
q_home = inverse_kinematics(desc, desc.home).q
q_target = inverse_kinematics(desc, (0.05, -0.03, -0.74)).q

with delta_ros.Pipeline(mode="emulated", robot="3rus", nodes=("stepper_bridge",),
                        parameters={"stepper_bridge": {"autostart": False, "target_time_s": 0.5}}) as p:
    states = []
    for step in ("configure", "activate"):
        ok = p.transition("stepper_bridge", step)
        states.append((step, ok, p.lifecycle_state("stepper_bridge")))
        if not ok:                  # say why (the bridge's log) instead of waiting on
            sys.exit(f"{step} refused ({states[-1][2]}): {p.child_problems() or 'see the bridge log'}")
    p.wait_for(lambda: p.joint_states("stepper/joint_states") is not None, 30.0, "the bridge's joint states")
    p.publish_positions(q_target)
    p.wait_for(lambda: np.abs(np.array(p.joint_states("stepper/joint_states").position[:3]) - q_target).max()
               < 1e-3, 30.0, "the joints at the target")
    reached = np.array(p.joint_states("stepper/joint_states").position[:3])

    def settled():          # the bridge's 1 Hz diagnostics: nothing streaming, every step done
        d = p.diagnostics("stepper_bridge")
        v = values_of(d) if d is not None else {}
        return v.get("streaming") == "False" and int(v.get("steps_commanded") or 0) > 0 \
            and v.get("steps_executed") == v.get("steps_commanded")
    p.wait_for(settled, 30.0, "the move to finish")
    counts = values_of(p.diagnostics("stepper_bridge"))
    for step in ("deactivate", "cleanup"):
        ok = p.transition("stepper_bridge", step)
        states.append((step, ok, p.lifecycle_state("stepper_bridge")))

for step, ok, label in states:
    print(f"{step:10s} {'ok' if ok else 'REFUSED':8s} -> {label}")
print(f"moved {np.degrees(q_target - q_home).round(2).tolist()} deg from home, reached within "
      f"{np.abs(reached - q_target).max():.2e} rad; steps commanded {counts.get('steps_commanded')}, "
      f"executed {counts.get('steps_executed')}")
ok = [s[2] for s in states] == ["inactive", "active", "inactive", "unconfigured"] and all(s[1] for s in states) \
    and counts.get("steps_commanded") == counts.get("steps_executed") and int(counts["steps_commanded"]) > 0
sys.exit(0 if ok else 1)
