"""controller: follows ``joint_trajectory`` against ``joint_states`` and publishes torques.

Like ros2_control's joint_trajectory_controller it interpolates between the
trajectory's points (quintic with positions, velocities and accelerations;
cubic or linear with fewer fields), a new trajectory replacing the current
one from its start time (header.stamp; 0 = now), an empty one stopping (hold
the current desired position), and with no trajectory it holds the position
it found.  Unlike it, the control law is the core's model-based controller
(``make_controller``: pd, pid, smc, rbf-smc on design model 1 or 2), and the
output is ``effort_commands`` (std_msgs/Float64MultiArray, joints in the
robot's order: forward_command_controller's convention).

One command is computed per received joint state (event-driven, so a
lock-step simulator and the controller advance together); its time is the
state's stamp.  The law runs in compiled code by default (``compiled_law``:
the core's ``CompiledUpdate``, one numba call per command, equal to the
controller object's update to rounding, ~1e-16 relative); false runs the
core's controller object itself.  ``tracking_error`` (sensor_msgs/JointState, same stamp):
position = q − qᵈ, velocity = q̇ − q̇ᵈ, effort = the command.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, fields

import numpy as np

from delta_core import load_robot
from delta_core.control import CONTROLLERS, JointMeasurement, JointTarget, make_controller
from delta_core.control.gains import GAIN_TYPES, load_gains
from delta_core.control.single import CompiledUpdate, eligible
from delta_core.errors import DeltaError

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import cdr, diagnostics as dg
from ..cdr import joint_state_fields
from ..convert import parse_joint_trajectory
from ..interpolation import PiecewiseSpline
from ..launching import run_node
from ..params import Param, ParameterSet, robot_param
from ..qos import control_qos, hot_pub_events, hot_sub_events, subscription_qos
from ..validation import (NS_PER_S, MessageError, Refusals, check_age, float_array, joint_indices,
                          stamp_ns, within_joint_limits)


def gain_prefix(controller: str) -> str:
    """Parameter namespace of a controller's gain overrides (``rbf-smc`` → ``rbf_smc``)."""
    return controller.replace("-", "_")


def gain_params() -> list:
    """One override parameter per gain of every controller (empty = from the gain set)."""
    out = []
    for ctrl, cls in GAIN_TYPES.items():
        for f in fields(cls):
            name = f"{gain_prefix(ctrl)}.{f.name}"
            what = f"{ctrl} gain {f.name}"
            if "str" in str(f.type):
                out.append(Param(name, "", f"{what} ('' = from the gain set)"))
            elif "float" == str(f.type):
                out.append(Param(name, (), f"{what}: [] = from the gain set, or [value]",
                                 lengths=(0, 1), kind="float[]"))
            else:
                out.append(Param(name, (), f"{what}: [] = from the gain set, [one value] for "
                                 "all joints or [j1, j2, j3]", lengths=(0, 1, 3), kind="float[]"))
    return out


@dataclass(frozen=True)
class ControllerConfig:
    desc: object
    controller: object
    max_state_age_s: float
    hold_without_trajectory: bool
    max_future_s: float = 1.0
    law: object = None              # what computes τ: the controller or its CompiledUpdate


def build_config(v) -> ControllerConfig:
    desc = load_robot(v["robot"])
    name, dm = v["controller"], int(v["design_model"])
    gains = load_gains(name, desc, dm, v["gains"])
    over = {}
    for f in fields(GAIN_TYPES[name]):
        val = v[f"{gain_prefix(name)}.{f.name}"]
        if val in ((), ""):
            continue
        over[f.name] = val if isinstance(val, str) else (val[0] if len(val) == 1 else list(val))
    if over:
        data = {f.name: getattr(gains, f.name) for f in fields(gains)}
        data.update(over)
        gains = load_gains(name, desc, dm, data)
    ctrl = make_controller(name, desc, dm, gains)
    law = CompiledUpdate(ctrl) if v["compiled_law"] and eligible(ctrl) else ctrl
    # warm-up at home (first calls are slow: a real-time loop must not pay that in cycle 1)
    from delta_core.kinematics import inverse_kinematics
    q = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    z = np.zeros(3)
    law.update(0.0, JointTarget(q, z, z), JointMeasurement(q, z))
    law.reset()
    return ControllerConfig(desc, ctrl, float(v["max_state_age_s"]), bool(v["hold_without_trajectory"]),
                            float(v["max_future_s"]), law)


class ControllerNode(Node):
    NAME = "controller"

    def __init__(self, node_name: str = NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.cfg: ControllerConfig | None = None
        self._destroyed = False
        self._state_names = None         # the joint_states layout last seen, and its indices
        self._state_idx = None
        self._cmd = cdr.Float64ArrayWriter(3)
        self._err = None                  # tracking_error's writer (names set with the robot)
        self._names_cache = cdr.NamesCache()
        self.refusals = Refusals(self)
        self.cycles = 0
        self.errors = 0
        self.last_error = ""
        self._reset_state()
        self.params = ParameterSet(self, [
            robot_param(),
            Param("controller", "pd", "control law", choices=CONTROLLERS),
            Param("design_model", 1, "dynamic model the controller is designed on: 1 rigid rods, "
                  "2 point masses", low=1, high=2),
            Param("gains", "text", "gain set: text, code, tuned, or a YAML file"),
            *gain_params(),
            Param("max_state_age_s", 0.5, "refuse joint states older than this (node clock); 0 = "
                  "no check", low=0.0),
            Param("max_future_s", 1.0, "refuse joint states stamped more than this ahead of the node "
                  "clock (one bad stamp is refused alone; the stream after it is not); 0 = no check",
                  low=0.0),
            Param("compiled_law", True, "compute the law in one compiled call per command (equal to the "
                  "core's controller to rounding, ~1e-16 relative); false: the core's Python controller "
                  "object (the reference), ~5x slower"),
            Param("hold_without_trajectory", True, "with no trajectory, hold the position found "
                  "(false: send nothing until a trajectory arrives, so a lock-step simulator waits)"),
        ], build_config, self._apply)
        self.effort_pub = self.create_publisher(Float64MultiArray, "effort_commands", control_qos(),
                                                event_callbacks=hot_pub_events())
        self.error_pub = self.create_publisher(JointState, "tracking_error", control_qos(),
                                               event_callbacks=hot_pub_events())
        self.diag_pub = self.create_publisher(DiagnosticArray, dg.TOPIC, 10)
        self.create_subscription(JointState, "joint_states", self._on_state, control_qos(),
                                 event_callbacks=hot_sub_events(), raw=True)
        self.create_subscription(JointTrajectory, "joint_trajectory", self._on_trajectory,
                                 subscription_qos())
        # the node clock is read per state: system time directly unless use_sim_time is set
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- configuration ----------------------------------------------------------
    def _on_parameters_set(self, parameters) -> None:
        for prm in parameters:
            if prm.name == "use_sim_time":
                self._sim_time = bool(prm.value)

    def _apply(self, cfg: ControllerConfig) -> None:
        changed_robot = self.cfg is not None and cfg.desc != self.cfg.desc
        self.cfg = cfg
        self._names = cfg.desc.joint_names
        self._err = cdr.JointStateWriter(self._names, 3, 3, 3)
        self._state_names = None
        if changed_robot:
            self._reset_state()

    def _reset_state(self) -> None:
        self._segments = []          # [(start_ns, PiecewiseSpline)], later starts win
        self._hold = None
        self._t0_ns = None
        self._last_ns = None
        self._pending = None
        if self.cfg is not None:
            self.cfg.law.reset()

    def _on_reset(self, request, response):
        self._reset_state()
        response.success = True
        response.message = "controller state, trajectory and clock origin cleared"
        return response

    # -- trajectory ---------------------------------------------------------------
    @property
    def trajectory_starts_ns(self) -> tuple:
        """Start times (ns, the control clock) of the trajectories held, oldest first; () = none
        (holding or waiting)."""
        return tuple(start for start, _ in self._segments)

    @property
    def mode(self) -> str:
        """'following' a trajectory, 'holding' a position, or 'waiting' for a trajectory."""
        return "following" if self._segments else ("holding" if self._hold is not None else "waiting")

    def _desired(self, t_ns: int):
        """(q, dq, ddq) at absolute t_ns, or None with nothing to follow."""
        seg = None
        for start, sp in self._segments:
            if start <= t_ns:
                seg = (start, sp)
        if seg is not None:
            return seg[1].evaluate(t_ns - seg[0])
        if self._hold is None and self.cfg.hold_without_trajectory and self._pending is not None:
            self._hold = self._pending[1].copy()     # nothing active yet: hold where we are
        if self._hold is not None:
            z = np.zeros(3)
            return self._hold.copy(), z, z.copy()
        return None

    def _now_ns(self) -> int:
        """The control clock: the newest state's stamp (waiting or answered), else the node clock."""
        if self._pending is not None:
            return self._pending[0]
        return self._last_ns if self._last_ns is not None else self.get_clock().now().nanoseconds

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        # the time of receipt: checking a long trajectory must not make it stale
        now = self._now_ns()
        try:
            pts = parse_joint_trajectory(msg, self._names)
        except MessageError as exc:
            self.refusals.refuse("joint_trajectory", exc)
            return
        try:
            within_joint_limits(pts.x, self.cfg.desc)
        except MessageError as exc:
            self.refusals.refuse("joint_trajectory", exc)
            return
        start = pts.start_ns if pts.start_ns > 0 else now
        current = self._desired(start)
        if pts.empty:                                   # stop: hold where the desired is
            if current is not None:
                self._hold = current[0]
            self._segments = []
            self.get_logger().info("empty trajectory: holding position")
            return
        if start + int(pts.t_ns[-1]) < now:
            self.refusals.refuse("joint_trajectory", MessageError(
                "header.stamp", f"is stale: the trajectory ended {(now - start - int(pts.t_ns[-1])) * 1e-9:.6g}"
                " s ago", "stamp"))
            return
        if current is None and self._pending is not None:
            current = (self._pending[1], self._pending[2], np.zeros(3))
        try:
            sp = PiecewiseSpline(pts.t_ns, pts.x, pts.dx, pts.ddx, start=current)
        except ValueError as exc:
            self.refusals.refuse("joint_trajectory", exc, "content")
            return
        # replace from its start time on (joint_trajectory_controller's rule)
        self._segments = [s for s in self._segments if s[0] < start] + [(start, sp)]
        self._hold = None
        if self._pending is not None:       # a state was waiting for a trajectory
            self._answer()

    # -- control ---------------------------------------------------------------------
    def _on_state(self, msg) -> None:
        """A joint state: its serialized bytes (the subscription is raw, see ``cdr``) or a JointState."""
        try:
            sec, nsec, names, position, velocity, _ = joint_state_fields(msg, self._names_cache)
            if names != self._state_names:        # checked once per layout, not per message
                self._state_idx = joint_indices(names, self._names, "name")
                self._state_names = list(names)
            idx = self._state_idx
            n = len(names)
            pos = float_array(position, n, "position")
            vel = float_array(velocity, n, "velocity")
            q, dq = pos[idx], vel[idx]
            t_ns = int(sec) * NS_PER_S + int(nsec)
            if t_ns == 0 and self._t0_ns is None and not self._sim_time:
                raise MessageError("header.stamp", "is zero (unset); if a simulator publishes /clock "
                                   "(clock:=sim), run this node with -p use_sim_time:=true", "stamp")
            now_ns = self._clock_ns()
            check_age(t_ns, now_ns, self.cfg.max_state_age_s)
            if self.cfg.max_future_s > 0 and (t_ns - now_ns) * 1e-9 > self.cfg.max_future_s:
                # refused alone: _last_ns keeps the last good stamp, so later good states pass
                raise MessageError("header.stamp", f"is {(t_ns - now_ns) * 1e-9:.6g} s ahead of the node "
                                   f"clock (limit max_future_s = {self.cfg.max_future_s:g} s)", "stamp")
            if self._last_ns is not None and t_ns < self._last_ns:
                raise MessageError("header.stamp", f"went backwards ({(self._last_ns - t_ns) * 1e-9:.6g} s "
                                   "before the last state; call ~/reset after restarting a simulation)",
                                   "stamp")
        except MessageError as exc:
            self.refusals.refuse("joint_states", exc)
            return
        if self._last_ns is not None and t_ns == self._last_ns:
            return                       # a re-sent state already answered
        self._pending = (t_ns, q, dq)
        self._answer()

    def _clock_ns(self) -> int:
        """The node clock now: system time read directly unless use_sim_time is set (rclpy's
        clock.now() builds a Time object on every call; asking the clock whether ROS time is
        active costs as much)."""
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _answer(self) -> None:
        t_ns, q, dq = self._pending
        des = self._desired(t_ns)
        if des is None:
            return                       # wait for a trajectory (lock-step friendly)
        if self._t0_ns is None:
            self._t0_ns = t_ns
        qd, dqd, ddqd = des
        t = (t_ns - self._t0_ns) * 1e-9 if self._t0_ns else t_ns * 1e-9
        try:
            tau = self.cfg.law.update(t, JointTarget(qd, dqd, ddqd), JointMeasurement(q, dq))
        except DeltaError as exc:
            self.errors += 1
            self.last_error = str(exc)
            self.get_logger().error(f"no command computed at t = {t:.6f} s: {exc}",
                                    throttle_duration_sec=1.0)
            self._pending = None
            self._last_ns = t_ns
            return
        self._pending = None
        self._last_ns = t_ns
        self.cycles += 1
        # written as CDR bytes (``cdr``: no message objects per cycle)
        self.effort_pub.publish(self._cmd.bytes(tau))  # first: the plant waits for it, observers do not
        self._after_command(self._publish_error, t_ns, q, qd, dq, dqd, tau)

    def _after_command(self, fn, *args) -> None:
        """Run ``fn(*args)`` once the executor has dispatched what the command triggered.

        In one process the plant's subscription runs in this thread, after this callback
        returns: what this node still did here (the tracking error: ~30 µs to build and
        publish) delayed the plant by as much.  As an executor task it runs after the
        callbacks already queued (rclpy's EventsExecutor keeps arrival order; a wait-set
        executor runs it at its next spin).  At once on a sim clock (a lock step loses no
        time there, and a task costs ~20 µs) or without an executor (a callback called
        directly).
        """
        ex = self.executor
        if ex is None or self._sim_time:
            fn(*args)
        else:
            ex.create_task(fn, *args)

    def _publish_error(self, t_ns: int, q, qd, dq, dqd, tau) -> None:
        if self._destroyed:
            return                       # the task outlived the node (removed and destroyed)
        sec, nsec = divmod(t_ns, NS_PER_S)
        self.error_pub.publish(self._err.bytes(sec, nsec, q - qd, dq - dqd, tau))

    def destroy_node(self):
        self._destroyed = True
        return super().destroy_node()

    def _publish_diagnostics(self) -> None:
        mode = self.mode
        level = dg.ERROR if self.last_error else dg.OK
        self.diag_pub.publish(dg.array(self.get_clock().now().to_msg(), dg.status(
            self.get_fully_qualified_name(), level, self.last_error or mode, mode=mode,
            controller=self.cfg.controller.name, design_model=self.cfg.controller.design_model,
            cycles=self.cycles, errors=self.errors, refused=self.refusals.total)))


def main(args=None) -> int:
    return run_node(ControllerNode, args)
