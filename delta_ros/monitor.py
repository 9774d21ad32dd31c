"""The runner's observer node: records what the pipeline did and scores it.

It listens to ``platform_trajectory`` (what was asked), ``platform_pose``
(what the robot did), ``tracking_error`` (the controller's joint errors and
commands) and ``joint_trajectory``; the platform error at a pose's stamp is
|P − Pᵈ| with Pᵈ interpolated from the trajectory points (exact at points,
quintic between them).
"""
from __future__ import annotations

import time

import numpy as np

from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from . import diagnostics as dg
from .convert import parse_platform_trajectory
from .interpolation import PiecewiseSpline
from .qos import hot_sub_events, subscription_qos
from .cdr import NamesCache, joint_state_fields, pose_stamped_fields
from .validation import NS_PER_S, MessageError


def _deep() -> QoSProfile:
    # the observer must not lose a sample when it lags behind for a moment
    return QoSProfile(depth=5000, reliability=QoSReliabilityPolicy.RELIABLE)


class Monitor(Node):
    NAME = "delta_monitor"

    def __init__(self, node_name: str = NAME, sim_clock: bool = False, **kwargs):
        # an internal observer with no parameters: no parameter or type-description
        # services (fewer entities in the executor's wait set on every cycle)
        from rclpy.parameter import Parameter
        kwargs.setdefault("start_parameter_services", False)
        kwargs.setdefault("parameter_overrides", [Parameter("start_type_description_service", value=False)])
        super().__init__(node_name, **kwargs)
        # header.stamp 0 means "start on reception": t = 0 on a sim clock, now on a wall clock
        self.sim_clock = sim_clock
        self.windows = []            # [(start_ns, TimedPoints)]
        self.pose_t = []             # stamps, int ns (wall stamps exceed float precision)
        self.pose_P = []             # (x, y, z)
        self.pose_wall = []          # receipt time of each pose (perf_counter)
        self.error_t = []            # stamps of tracking_error, int ns
        self.error_v = []            # (e1, e2, e3, tau1, tau2, tau3)
        self.joint_trajectories = []
        self.bridge_states = []      # (t_ns, q1, q2, q3) from the stepper bridge
        self.diagnostics = {}        # latest DiagnosticStatus per name
        self.create_subscription(MultiDOFJointTrajectory, "platform_trajectory", self._on_traj, subscription_qos(),
                                 event_callbacks=hot_sub_events())
        self.create_subscription(JointTrajectory, "joint_trajectory", self.joint_trajectories.append,
                                 subscription_qos(), event_callbacks=hot_sub_events())
        # the per-cycle topics raw: read from the bytes (``cdr``), ~10x cheaper than message objects
        self._names_cache = NamesCache()
        self.pose_sub = self.create_subscription(PoseStamped, "platform_pose", self._on_pose, _deep(),
                                                 event_callbacks=hot_sub_events(), raw=True)
        self.error_sub = self.create_subscription(JointState, "tracking_error", self._on_error, _deep(),
                                                  event_callbacks=hot_sub_events(), raw=True)
        self.create_subscription(DiagnosticArray, dg.TOPIC, self._on_diag, _deep(),
                                 event_callbacks=hot_sub_events())

    def _on_traj(self, msg) -> None:
        try:
            pts = parse_platform_trajectory(msg)
        except MessageError as exc:
            self.get_logger().warning(f"unusable platform trajectory: {exc}")
            return
        if pts.empty:
            return
        start = pts.start_ns or (0 if self.sim_clock else self.get_clock().now().nanoseconds)
        self.windows.append((start, pts))

    def _on_pose(self, msg) -> None:
        try:
            sec, nsec, x, y, z = pose_stamped_fields(msg)
        except MessageError as exc:
            self.get_logger().warning(f"unusable platform pose: {exc}", throttle_duration_sec=1.0)
            return
        self.pose_t.append(int(sec) * NS_PER_S + int(nsec))
        self.pose_P.append((x, y, z))
        self.pose_wall.append(time.perf_counter())

    def _on_error(self, msg) -> None:
        try:
            sec, nsec, _, pos, _, eff = joint_state_fields(msg, self._names_cache)
        except MessageError as exc:
            self.get_logger().warning(f"unusable tracking error: {exc}", throttle_duration_sec=1.0)
            return
        self.error_t.append(int(sec) * NS_PER_S + int(nsec))
        self.error_v.append((*pos[:3].tolist(), *eff[:3].tolist()))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.diagnostics[st.name] = st

    # -- results -------------------------------------------------------------------
    @property
    def origin_ns(self) -> int | None:
        return self.windows[0][0] if self.windows else None

    @property
    def end_ns(self) -> int | None:
        """Absolute end of the trajectory (its last point)."""
        return max((s + int(p.t_ns[-1]) for s, p in self.windows), default=None)

    @property
    def last_time_s(self) -> float:
        if not self.pose_t or self.origin_ns is None:
            return 0.0
        return (self.pose_t[-1] - self.origin_ns) * 1e-9

    def desired_at(self, t_ns: np.ndarray) -> np.ndarray:
        """Pᵈ at absolute stamps t_ns from the trajectory windows (later windows win)."""
        splines = [(s, PiecewiseSpline(p.t_ns, p.x, p.dx, p.ddx)) for s, p in self.windows]
        starts = np.array([s for s, _ in splines], dtype=np.int64)
        out = np.empty((len(t_ns), 3))
        for i, t in enumerate(np.asarray(t_ns, dtype=np.int64).tolist()):
            j = int(np.searchsorted(starts, t, side="right")) - 1
            j = max(j, 0)
            out[i] = splines[j][1].evaluate(t - int(starts[j]))[0]
        return out

    def platform_track(self):
        """(t_s from the trajectory start, P (N, 3), Pᵈ (N, 3)), in stamp order, unique stamps."""
        if not self.pose_t or not self.windows:
            return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        t_ns = np.array(self.pose_t, dtype=np.int64)
        order = np.argsort(t_ns, kind="stable")
        t_ns = t_ns[order]
        keep = np.concatenate(([True], np.diff(t_ns) > 0))     # a re-sent state counts once
        t_ns = t_ns[keep]
        P = np.array(self.pose_P, dtype=float)[order][keep]
        return (t_ns - self.origin_ns) * 1e-9, P, self.desired_at(t_ns)

    def summary(self, t_from_s: float = 1.0) -> dict:
        t, P, Pd = self.platform_track()
        # scored: from t_from to the end of the trajectory (not the hold before or after it)
        t_end = (self.end_ns - self.origin_ns) * 1e-9 if self.windows else 0.0
        sel = (t >= t_from_s - 1e-12) & (t <= t_end + 1e-12)
        out = {"max_platform_error": None, "rms_platform_error": None,
               "max_joint_error": None, "rms_joint_error": None, "samples_scored": int(sel.sum())}
        if sel.any():
            e = np.linalg.norm(P[sel] - Pd[sel], axis=1)
            out["max_platform_error"] = float(e.max())
            out["rms_platform_error"] = float(np.sqrt(np.mean(e ** 2)))
        if self.error_t and self.origin_ns is not None:
            E = np.array(self.error_v, dtype=float)
            te = (np.array(self.error_t, dtype=np.int64) - self.origin_ns) * 1e-9
            m = (te >= t_from_s - 1e-12) & (te <= (self.end_ns - self.origin_ns) * 1e-9 + 1e-12)
            if m.any():
                ej = np.abs(E[m, 0:3])
                out["max_joint_error"] = float(ej.max())
                out["rms_joint_error"] = float(np.sqrt(np.mean(ej ** 2)))
            out["max_abs_command"] = float(np.abs(E[:, 3:6]).max())
        return out
