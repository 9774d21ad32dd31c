"""inverse_kinematics: platform trajectory (Cartesian) → joint trajectory.

Subscribes ``platform_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory),
solves the closed-form IK of the core for every point at once (positions,
velocities, accelerations) and publishes ``joint_trajectory``
(trajectory_msgs/JointTrajectory, joints theta1..3 or d1..3) with the same
header stamp and times.  A trajectory with any unreachable or near-singular
point is refused whole: an error log naming the sample, its time, point and
leg, an ERROR on /diagnostics, and nothing published.  An empty trajectory
(the "stop" message) is passed on empty.
"""
from __future__ import annotations

import numpy as np

from delta_core import load_robot
from delta_core.errors import InputError, KinematicsError
from delta_core.kinematics import inverse_kinematics

from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from .. import diagnostics as dg
from ..convert import joint_trajectory_msg, parse_platform_trajectory
from ..launching import run_node
from ..params import Param, ParameterSet, robot_param
from ..qos import latched_qos, subscription_qos, wait_until_matched
from ..validation import MessageError, Refusals


class InverseKinematicsNode(Node):
    NAME = "inverse_kinematics"

    def __init__(self, node_name: str = NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.desc = None
        self.refusals = Refusals(self)
        self.params = ParameterSet(self, [
            robot_param(),
            Param("frame_id", "base", "frame the platform trajectory must be given in "
                  "('' accepts any)"),
            Param("refuse_stale", True, "refuse a trajectory whose last point is already in the past"),
            Param("min_subscribers", 0, "publish a trajectory only once this many subscriptions are "
                  "matched (waits at most 5 s; 0: those the ROS graph shows, at most 2 s)", low=0, high=1000),
        ], lambda v: load_robot(v["robot"]), self._apply)
        self.pub = self.create_publisher(JointTrajectory, "joint_trajectory", latched_qos())
        self.diag_pub = self.create_publisher(DiagnosticArray, dg.TOPIC, 10)
        self.create_subscription(MultiDOFJointTrajectory, "platform_trajectory", self._on_trajectory,
                                 subscription_qos())
        self.published = 0

    def _apply(self, desc):
        self.desc = desc

    def _diag(self, level, message, **values):
        self.diag_pub.publish(dg.array(self.get_clock().now().to_msg(),
                                       dg.status(self.get_fully_qualified_name(), level, message,
                                                 robot=self.desc.name, **values)))

    def _refuse(self, error, kind=None, **values):
        self.refusals.refuse("platform_trajectory", error, kind)
        self._diag(dg.ERROR, f"trajectory refused: {error}", refused=self.refusals.total, **values)

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        names = self.desc.joint_names
        try:
            pts = parse_platform_trajectory(msg)
            frame = self.params["frame_id"]
            if frame and pts.frame_id and pts.frame_id != frame:
                raise MessageError("header.frame_id", f"is '{pts.frame_id}', expected '{frame}'", "content")
            now_ns = self.get_clock().now().nanoseconds
            if (self.params["refuse_stale"] and not pts.empty and pts.start_ns > 0
                    and pts.end_ns < now_ns):
                raise MessageError("header.stamp", f"is stale: the trajectory ended "
                                   f"{(now_ns - pts.end_ns) * 1e-9:.6g} s ago", "stamp")
        except MessageError as exc:
            self._refuse(exc)
            return
        if pts.empty:
            self.pub.publish(_empty(names, msg))
            self._diag(dg.OK, "empty trajectory passed on (stop)")
            return
        try:
            ik = inverse_kinematics(self.desc, pts.x, pts.dx, pts.ddx)
        except KinematicsError as exc:
            where = {}
            if exc.sample is not None:
                where["sample"] = exc.sample
                where["time_from_start_s"] = f"{pts.t_ns[exc.sample] * 1e-9:.9g}"
            if exc.point is not None:
                where["point"] = " ".join(f"{v:.6g}" for v in exc.point)
            if exc.leg is not None:
                where["leg"] = exc.leg + 1
            t = (f" (t = {where['time_from_start_s']} s)" if "time_from_start_s" in where else "")
            self._refuse(f"whole trajectory of {pts.t_ns.size} points refused: {exc}{t}",
                         type(exc).__name__, **where)
            return
        except InputError as exc:
            self._refuse(exc, "content")
            return
        for what, a in (("velocities", ik.dq), ("accelerations", ik.ddq)):
            if a is not None and not np.all(np.isfinite(a)):    # finite input, overflowing result
                k = int(np.argwhere(~np.isfinite(np.asarray(a, float)))[0, 0])
                self._refuse(f"whole trajectory of {pts.t_ns.size} points refused: the joint {what} are "
                             f"not finite at sample {k} (platform rates too large)", "finite", sample=k)
                return
        out = joint_trajectory_msg(names, pts.start_ns, pts.t_ns, ik.q,
                                   None if pts.dx is None else ik.dq,
                                   None if pts.ddx is None else ik.ddq, frame_id=msg.header.frame_id)
        m = self.params["min_subscribers"]   # a count known from elsewhere is worth a longer wait
        wait_until_matched(self, self.pub, 5.0 if m else 2.0, m)
        self.pub.publish(out)
        self.published += 1
        self._diag(dg.OK, f"trajectory of {pts.t_ns.size} points converted",
                   max_residual=f"{float(ik.residual.max()):.3g}",
                   max_cond_active=f"{float(ik.cond_active.max()):.4g}")


def _empty(names, msg) -> JointTrajectory:
    out = JointTrajectory(joint_names=list(names))
    out.header = msg.header
    return out


def main(args=None) -> int:
    return run_node(InverseKinematicsNode, args)
