"""Messages <-> arrays: trajectories, joint states, times.

Times stay integer nanoseconds wherever they are compared (stamps, knot
times), so a knot at 1 kHz and a tick of the 1 kHz sim clock are the same
number and interpolation at a knot returns the knot exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist, Vector3
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from .validation import NS_PER_S, MessageError, finite_vector, float_array, joint_indices, stamp_ns

PLATFORM_JOINT = "platform"


def time_msg(t_ns: int) -> Time:
    t_ns = int(t_ns)
    if t_ns < 0:
        raise ValueError(f"a ROS time cannot be negative, got {t_ns} ns")
    return Time(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def duration_msg(t_ns: int) -> Duration:
    t_ns = int(t_ns)
    return Duration(sec=t_ns // NS_PER_S, nanosec=t_ns % NS_PER_S)


def seconds_to_ns(t_s: float) -> int:
    return int(round(float(t_s) * NS_PER_S))


def duration_ns(d) -> int:
    return int(d.sec) * NS_PER_S + int(d.nanosec)


@dataclass(frozen=True)
class TimedPoints:
    """Samples of a trajectory message: ``start_ns`` is header.stamp (0 = start
    on reception), ``t_ns`` the points' time_from_start (N,), ``x`` (N, n) the
    positions and ``dx``/``ddx`` their rates (None when the message has none)."""

    start_ns: int
    t_ns: np.ndarray
    x: np.ndarray
    dx: np.ndarray | None
    ddx: np.ndarray | None
    frame_id: str = ""

    @property
    def empty(self) -> bool:
        return self.t_ns.size == 0

    @property
    def t_s(self) -> np.ndarray:
        return self.t_ns * 1e-9

    @property
    def end_ns(self) -> int:
        return int(self.start_ns + (self.t_ns[-1] if self.t_ns.size else 0))


def _check_times(t_ns, field):
    if t_ns.size and t_ns[0] < 0:
        raise MessageError(f"{field}[0].time_from_start", "is negative", "order")
    if t_ns.size > 1:
        bad = np.flatnonzero(np.diff(t_ns) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise MessageError(f"{field}[{i}].time_from_start",
                               f"must increase strictly ({t_ns[i - 1] * 1e-9:.9g} s then "
                               f"{t_ns[i] * 1e-9:.9g} s)", "order")


def _rates(rows, present, field, what):
    """Stack optional per-point rates; all points have them or none does."""
    if not any(present):
        return None
    if not all(present):
        i = present.index(False)
        raise MessageError(f"{field}[{i}].{what}", f"is empty while other points have {what}", "length")
    return np.array(rows)


def parse_joint_trajectory(msg: JointTrajectory, names) -> TimedPoints:
    """Validate a JointTrajectory for ``names`` and return its samples in that order."""
    n = len(names)
    idx = joint_indices(msg.joint_names, names, "joint_names", exact=True)
    N = len(msg.points)
    t = np.empty(N, dtype=np.int64)
    q = np.empty((N, n))
    dq_rows, ddq_rows, has_v, has_a = [], [], [], []
    for i, p in enumerate(msg.points):
        f = f"points[{i}]"
        t[i] = duration_ns(p.time_from_start)
        q[i] = float_array(p.positions, n, f"{f}.positions")[idx]
        v = float_array(p.velocities, n, f"{f}.velocities", allow_empty=True)
        a = float_array(p.accelerations, n, f"{f}.accelerations", allow_empty=True)
        has_v.append(v is not None)
        has_a.append(a is not None)
        dq_rows.append(None if v is None else v[idx])
        ddq_rows.append(None if a is None else a[idx])
    _check_times(t, "points")
    dq = _rates(dq_rows, has_v, "points", "velocities")
    ddq = _rates(ddq_rows, has_a, "points", "accelerations")
    if ddq is not None and dq is None:
        raise MessageError("points[0].velocities", "accelerations without velocities", "length")
    return TimedPoints(stamp_ns(msg.header.stamp), t, q, dq, ddq, msg.header.frame_id)


def joint_trajectory_msg(names, start_ns: int, t_ns, q, dq=None, ddq=None,
                         frame_id: str = "") -> JointTrajectory:
    msg = JointTrajectory()
    msg.header.stamp = time_msg(start_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = list(names)
    q = np.asarray(q, float)
    dq_l = None if dq is None else np.asarray(dq, float).tolist()
    ddq_l = None if ddq is None else np.asarray(ddq, float).tolist()
    pts = []
    for i, (ti, qi) in enumerate(zip(np.asarray(t_ns, np.int64).tolist(), q.tolist())):
        p = JointTrajectoryPoint(positions=qi, time_from_start=duration_msg(ti))
        if dq_l is not None:
            p.velocities = dq_l[i]
        if ddq_l is not None:
            p.accelerations = ddq_l[i]
        pts.append(p)
    msg.points = pts
    return msg


def parse_platform_trajectory(msg: MultiDOFJointTrajectory) -> TimedPoints:
    """Validate a one-joint MultiDOFJointTrajectory of the platform centre."""
    if len(msg.joint_names) != 1:
        raise MessageError("joint_names", f"must name exactly one joint (the platform), got "
                           f"{list(msg.joint_names)}", "names")
    N = len(msg.points)
    t = np.empty(N, dtype=np.int64)
    P = np.empty((N, 3))
    v_rows, a_rows, has_v, has_a = [], [], [], []
    for i, p in enumerate(msg.points):
        f = f"points[{i}]"
        if len(p.transforms) != 1:
            raise MessageError(f"{f}.transforms", f"must hold 1 transform, got {len(p.transforms)}",
                               "length")
        for what, seq, rows, has in (("velocities", p.velocities, v_rows, has_v),
                                     ("accelerations", p.accelerations, a_rows, has_a)):
            if len(seq) > 1:
                raise MessageError(f"{f}.{what}", f"must hold 0 or 1 entries, got {len(seq)}", "length")
            has.append(len(seq) == 1)
            rows.append(finite_vector(seq[0].linear, f"{f}.{what}[0].linear") if seq else None)
        t[i] = duration_ns(p.time_from_start)
        P[i] = finite_vector(p.transforms[0].translation, f"{f}.transforms[0].translation")
    _check_times(t, "points")
    dP = _rates(v_rows, has_v, "points", "velocities")
    ddP = _rates(a_rows, has_a, "points", "accelerations")
    if ddP is not None and dP is None:
        raise MessageError("points[0].velocities", "accelerations without velocities", "length")
    return TimedPoints(stamp_ns(msg.header.stamp), t, P, dP, ddP, msg.header.frame_id)


def _vec(x) -> Vector3:
    return Vector3(x=x[0], y=x[1], z=x[2])


def platform_trajectory_msg(start_ns: int, t_ns, P, dP=None, ddP=None, frame_id: str = "base",
                            joint_name: str = PLATFORM_JOINT) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = time_msg(start_ns)
    msg.header.frame_id = frame_id
    msg.joint_names = [joint_name]
    P = np.asarray(P, float).tolist()
    dP = None if dP is None else np.asarray(dP, float).tolist()
    ddP = None if ddP is None else np.asarray(ddP, float).tolist()
    pts = []
    for i, ti in enumerate(np.asarray(t_ns, np.int64).tolist()):
        tr = Transform()
        tr.translation = _vec(P[i])
        tr.rotation.w = 1.0
        p = MultiDOFJointTrajectoryPoint(transforms=[tr], time_from_start=duration_msg(ti))
        if dP is not None:
            p.velocities = [Twist(linear=_vec(dP[i]))]
        if ddP is not None:
            p.accelerations = [Twist(linear=_vec(ddP[i]))]
        pts.append(p)
    msg.points = pts
    return msg
