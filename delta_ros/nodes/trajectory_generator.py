"""trajectory_generator: publishes the desired platform trajectory.

``platform_trajectory`` (trajectory_msgs/MultiDOFJointTrajectory, one joint
``platform``, frame ``base``): positions, velocities and accelerations of the
platform centre sampled at ``sample_rate_hz`` from one of the core's paths
(``path``: reference, circle, helix, line, point_to_point).  header.stamp
is the start time (0 = "now" for the receiver); long runs are sent in
windows of ``window_s`` that overlap by one point, each published
``lead_s`` before the previous one ends.

Goals on ``platform_goal`` (geometry_msgs/PointStamped) become straight moves
between rests under ``max_velocity_m_s`` / ``max_acceleration_m_s2``, each
from where the motion before it ends.  A goal move goes out in one message
stamped 0 ("start on receipt", JointTrajectory's convention): the controller
starts it at its own clock, wherever this node's clock lags.  A goal received
while a motion is under way (or within ``goal_hold_s`` after its end, on this
node's clock) waits for it; during an endless path it is refused (``~/stop``
first).  Services ``~/start`` (start the configured path now) and ``~/stop``
(publish the empty trajectory: receivers hold position; queued goals are
dropped) are std_srvs/Trigger.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from delta_core import load_robot
from delta_core.errors import DeltaError, InputError, KinematicsError
from delta_core.kinematics import check_pose
from delta_core.trajectory.factory import make_path
from delta_core.trajectory.paths import PointToPoint, default_duration

from rclpy.node import Node
from geometry_msgs.msg import PointStamped
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..convert import platform_trajectory_msg, seconds_to_ns
from ..launching import run_node
from ..params import Param, ParameterSet, robot_param
from ..qos import control_qos, latched_qos, wait_until_matched
from ..validation import MessageError, Refusals, finite_vector

PATHS = ("reference", "circle", "helix", "line", "point_to_point")


@dataclass(frozen=True)
class GeneratorConfig:
    desc: object
    path: object
    duration_ns: int        # 0: stream forever (periodic paths)
    period_ns: int          # sampling period
    window_ns: int          # 0: one message
    lead_ns: int
    frame_id: str
    v_max: float
    a_max: float
    autostart: bool
    start_delay_ns: int
    goal_hold_ns: int = 0


@dataclass
class Motion:
    """What this node publishes now: ``path`` from ``t0_ns`` (this node's clock) for
    ``duration_ns`` (0: endless); ``next_k`` = first sample of the next window."""
    path: object
    t0_ns: int
    duration_ns: int
    next_k: int = 0
    goal: bool = False          # a goal move: one message stamped 0

    def end_ns(self):
        return self.t0_ns + self.duration_ns if self.duration_ns else None


def _point(v, name, default):
    if not v:
        if default is None:
            raise InputError(name, "is required for this path (3 numbers)")
        return tuple(float(x) for x in default)
    return tuple(float(x) for x in v)


def build_path(desc, v):
    """The path of the parameters, by the core's path factory (the CLI's too)."""
    kind = v["path"]
    spec = dict(kind=kind, period=v["period_s"] or None, center=_point(v["center"], "center", desc.home))
    if kind in ("circle", "helix"):
        spec.update(radius=v["radius_m"], phase=v["phase_rad"], pitch=v["pitch_m"])
    elif kind in ("line", "point_to_point"):
        spec.update(start=_point(v["start"], "start", desc.home), end=_point(v["end"], "end", None),
                    duration=v["move_time_s"], v_max=v["max_velocity_m_s"], a_max=v["max_acceleration_m_s2"])
    return make_path(desc, spec)


MAX_POINTS_PER_MESSAGE = 200_000     # ~40 MB of MultiDOFJointTrajectory; windows stream longer paths


def build_config(v) -> GeneratorConfig:
    desc = load_robot(v["robot"])
    path = build_path(desc, v)
    P0, _, _ = path.evaluate(0.0)
    check_pose(desc, P0)                    # a path that starts outside is refused now
    duration = v["duration_s"]
    if v["forever"]:
        if not v["window_s"]:
            raise ValueError("forever needs window_s > 0 (an endless path goes out in windows)")
        duration = 0.0                       # 0 ns below: no end
    elif duration == 0.0:
        duration = default_duration(path) or 0.0
    rate = v["sample_rate_hz"]
    period_ns = seconds_to_ns(1.0 / rate)
    if abs(period_ns * rate - 1e9) > 1e-3:
        raise ValueError(f"sample_rate_hz {rate} has no whole-nanosecond period")
    window_ns = seconds_to_ns(v["window_s"])
    lead_ns = seconds_to_ns(v["lead_s"]) if v["lead_s"] else window_ns // 2
    if window_ns and lead_ns >= window_ns:
        raise ValueError(f"lead_s ({v['lead_s']}) must be shorter than window_s ({v['window_s']})")
    if window_ns and window_ns < 2 * period_ns:
        raise ValueError("window_s must hold at least two samples")
    if duration == 0.0 and not v["forever"]:
        raise ValueError("a path without duration or period needs duration_s > 0 (or forever with "
                         "window_s > 0)")
    per_message = rate * (v["window_s"] or duration)
    if not per_message <= MAX_POINTS_PER_MESSAGE:      # bounded work and message size
        raise ValueError(f"sample_rate_hz × {'window_s' if v['window_s'] else 'duration_s'} asks for "
                         f"{per_message:.6g} points in one message, more than the limit of "
                         f"{MAX_POINTS_PER_MESSAGE} (send windows: window_s > 0)")
    return GeneratorConfig(desc, path, seconds_to_ns(duration), period_ns, window_ns, lead_ns,
                           v["frame_id"], v["max_velocity_m_s"], v["max_acceleration_m_s2"],
                           v["autostart"], seconds_to_ns(v["start_delay_s"]),
                           seconds_to_ns(v["goal_hold_s"]))


class TrajectoryGeneratorNode(Node):
    NAME = "trajectory_generator"

    def __init__(self, node_name: str = NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.cfg: GeneratorConfig | None = None
        self.refusals = Refusals(self)
        self.params = ParameterSet(self, [
            robot_param(),
            Param("path", "reference", "path to follow", choices=PATHS),
            Param("period_s", 0.0, "period of reference/circle/helix; 0 = the preset's reference "
                  "period", low=0.0),
            Param("center", (), "circle/helix centre [x, y, z] m; [] = the robot's home",
                  lengths=(0, 3), kind="float[]"),
            Param("radius_m", 0.05, "circle/helix radius", low=1e-6, high=10.0),
            Param("pitch_m", 0.01, "helix rise per turn (negative descends)", low=-10.0, high=10.0),
            Param("phase_rad", 0.0, "circle/helix start phase"),
            Param("start", (), "line/point_to_point start [x, y, z] m; [] = home", lengths=(0, 3),
                  kind="float[]"),
            Param("end", (), "line/point_to_point end [x, y, z] m", lengths=(0, 3), kind="float[]"),
            Param("move_time_s", 1.0, "duration of the line move", low=1e-3),
            Param("max_velocity_m_s", 0.2, "speed limit of point_to_point moves and goals", low=1e-6),
            Param("max_acceleration_m_s2", 2.0, "acceleration limit of point_to_point moves and goals",
                  low=1e-6),
            Param("duration_s", 0.0, "length of the published trajectory; 0 = the path's own "
                  "duration or one period", low=0.0),
            Param("forever", False, "stream the path until ~/stop (needs window_s > 0)"),
            Param("sample_rate_hz", 1000.0, "sampling rate of the published points", low=1.0,
                  high=20000.0),
            Param("window_s", 0.0, "send the trajectory in windows of this length; 0 = one message",
                  low=0.0),
            Param("lead_s", 0.0, "publish the next window this long before the current one ends; "
                  "0 = half a window", low=0.0),
            Param("frame_id", "base", "frame of the published trajectory"),
            Param("start_delay_s", 0.0, "start the path this long after ~/start (receivers hold "
                  "position until then)", low=0.0, high=3600.0),
            Param("autostart", True, "publish the path as soon as a subscriber is matched (at once "
                  "if one already is)"),
            Param("goal_hold_s", 0.1, "a goal waits until the motion before it has ended this long "
                  "ago (on this node's clock, which may lag the controller's)", low=0.0, high=60.0),
            Param("min_subscribers", 0, "publish a trajectory only once this many subscriptions are "
                  "matched (waits at most 5 s; 0: those the ROS graph shows, at most 2 s)", low=0, high=1000),
        ], build_config, self._apply)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, "platform_trajectory", latched_qos())
        self.create_subscription(PointStamped, "platform_goal", self._on_goal, control_qos())
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/stop", self._on_stop)
        self._active: Motion | None = None
        self._queue = deque()     # goal moves waiting for the motion before them
        self._rest = None         # where the desired stopped (~/stop), else home
        self.published = 0
        self._timer = None
        self._goal_timer = None
        self._await_timer = None
        if self.cfg.autostart:
            self._start_when_heard()

    def _start_when_heard(self) -> None:
        # subscriptions are volatile (see qos.py): a path published before anyone listens is
        # lost, so the automatic start waits for the first matched subscriber
        if self.pub.get_subscription_count() > 0:
            self.start()
        elif self._await_timer is None:
            from rclpy.clock import Clock, ClockType
            self._await_timer = self.create_timer(0.05, self._start_when_heard,
                                                  clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _apply(self, cfg: GeneratorConfig) -> None:
        self.cfg = cfg          # takes effect at the next ~/start

    # -- publishing ---------------------------------------------------------------
    def start(self, path=None, duration_ns: int | None = None) -> None:
        """Start ``path`` (default: the configured one) now."""
        if self._await_timer is not None:        # started by hand before anyone listened
            self.destroy_timer(self._await_timer)
            self._await_timer = None
        # before t0 is read: the wait may take a moment
        m = self.params["min_subscribers"]   # a count known from elsewhere is worth a longer wait
        wait_until_matched(self, self.pub, 5.0 if m else 2.0, m)
        cfg = self.cfg
        now = self.get_clock().now().nanoseconds
        t0 = now + cfg.start_delay_ns if path is None else now
        self._queue.clear()
        self._active = Motion(path or cfg.path, t0, cfg.duration_ns if duration_ns is None else duration_ns)
        self._publish_next()
        if cfg.window_ns and self._timer is None:
            self._timer = self.create_timer(max(cfg.period_ns, cfg.lead_ns // 4) * 1e-9, self._on_timer)

    def _window(self):
        m, cfg = self._active, self.cfg
        k0 = m.next_k
        n_total = m.duration_ns // cfg.period_ns + 1 if m.duration_ns else None
        n = (cfg.window_ns // cfg.period_ns + 1) if cfg.window_ns and not m.goal else n_total
        if n_total is not None:
            n = min(n, n_total - k0)
        return k0, n, n_total

    def _publish_next(self) -> None:
        k0, n, n_total = self._window()
        if n <= 1 and k0 > 0:
            return                                  # finished
        cfg, m = self.cfg, self._active
        k = k0 + np.arange(n)
        t_s = k / (1e9 / cfg.period_ns)            # path time k / rate, as the core samples it
        P, dP, ddP = m.path.evaluate(t_s)
        start_ns = m.t0_ns + k0 * cfg.period_ns
        # a goal move starts on receipt (stamp 0): stamped with this node's clock, which lags a
        # lock-step controller's, it would arrive partly in the past and start with a jump
        self.pub.publish(platform_trajectory_msg(0 if m.goal else start_ns, (k - k0) * cfg.period_ns,
                                                 P, dP, ddP, frame_id=cfg.frame_id))
        self.published += 1
        m.next_k = k0 + n - 1                       # windows share their boundary point
        self._window_end_ns = start_ns + (n - 1) * cfg.period_ns

    def _on_timer(self) -> None:
        if self._active is None or self._active.goal:
            return
        k0, n, n_total = self._window()
        if n_total is not None and k0 >= n_total - 1:
            return
        if self.get_clock().now().nanoseconds >= self._window_end_ns - self.cfg.lead_ns:
            self._publish_next()

    def _evaluate(self, t_ns: int) -> np.ndarray:
        m = self._active
        t = (t_ns - m.t0_ns) * 1e-9
        dur = m.duration_ns * 1e-9
        return np.asarray(m.path.evaluate(min(max(t, 0.0), dur) if dur else max(t, 0.0))[0], float)

    def current_position(self) -> np.ndarray:
        """Desired position now (the active path), else where ~/stop left it, else home."""
        if self._active is None:
            return np.asarray(self.cfg.desc.home if self._rest is None else self._rest, float)
        return self._evaluate(self.get_clock().now().nanoseconds)

    # -- goals and services ----------------------------------------------------------
    def _busy_until(self) -> int | None:
        """This node's time until which a new goal waits (None: a goal starts now)."""
        if self._queue:
            return None           # (a queued goal waits behind the last one queued)
        end = None if self._active is None else self._active.end_ns()
        return None if end is None else end + self.cfg.goal_hold_ns

    def _goal_start(self) -> np.ndarray:
        """Where the move to a new goal starts: the end of the last goal queued, of the motion
        under way, or the desired position now (at rest)."""
        if self._queue:
            return np.asarray(self._queue[-1][0].p1, float)
        if self._active is not None and self._active.duration_ns:
            return self._evaluate(self._active.end_ns())
        return self.current_position()

    def _on_goal(self, msg: PointStamped) -> None:
        try:
            goal = finite_vector(msg.point, "point")
            if msg.header.frame_id and msg.header.frame_id != self.cfg.frame_id:
                raise MessageError("header.frame_id", f"is '{msg.header.frame_id}', expected "
                                   f"'{self.cfg.frame_id}'", "content")
            if self._active is not None and not self._active.duration_ns:
                raise MessageError("point", "cannot follow an endless path (forever): call ~/stop "
                                   "first", "state")
            check_pose(self.cfg.desc, goal)
            move = PointToPoint(tuple(self._goal_start()), tuple(goal), self.cfg.v_max, self.cfg.a_max)
            ts = np.linspace(0.0, move.duration, 65)
            check_pose(self.cfg.desc, move.evaluate(ts)[0])
            # whole sample periods, at least one (a goal at the current position holds it)
            dur_ns = max(1, -(-seconds_to_ns(move.duration) // self.cfg.period_ns)) * self.cfg.period_ns
            if dur_ns // self.cfg.period_ns + 1 > MAX_POINTS_PER_MESSAGE:
                raise InputError("point", f"the {move.duration:.6g} s move would take more than "
                                 f"{MAX_POINTS_PER_MESSAGE} points at sample_rate_hz (a goal move goes "
                                 "out in one message): raise max_velocity_m_s or lower the rate")
        except (MessageError, KinematicsError, InputError) as exc:
            self.refusals.refuse("platform_goal", exc, getattr(exc, "kind", type(exc).__name__))
            return
        wait = self._busy_until()
        now = self.get_clock().now().nanoseconds
        queued = bool(self._queue) or (wait is not None and now < wait)
        self.get_logger().info(f"goal {goal.tolist()}: {move.duration:.3f} s move"
                               + (" (waits for the motion under way)" if queued else ""))
        self._queue.append((move, dur_ns))
        self._release_goals()

    def _release_goals(self) -> None:
        """Start the first queued goal move once the motion before it has ended (and held)."""
        if not self._queue:
            self._cancel_goal_timer()
            return
        end = None if self._active is None else self._active.end_ns()
        if end is not None and self.get_clock().now().nanoseconds < end + self.cfg.goal_hold_ns:
            if self._goal_timer is None:        # this node's clock (the sim clock with use_sim_time)
                self._goal_timer = self.create_timer(min(0.01, max(self.cfg.period_ns * 1e-9, 1e-3)),
                                                     self._release_goals)
            return
        move, dur_ns = self._queue.popleft()
        self._active = Motion(move, self.get_clock().now().nanoseconds, dur_ns, goal=True)
        self._publish_next()
        if not self._queue:
            self._cancel_goal_timer()

    def _cancel_goal_timer(self) -> None:
        if self._goal_timer is not None:
            self.destroy_timer(self._goal_timer)
            self._goal_timer = None

    def _on_start(self, request, response):
        try:
            self.start()
        except DeltaError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.message = True, f"started {self.params['path']}"
        return response

    def _on_stop(self, request, response):
        if self._active is not None:
            self._rest = self.current_position()     # receivers hold (about) here
        self._active = None
        self._queue.clear()
        self._cancel_goal_timer()
        msg = MultiDOFJointTrajectory(joint_names=["platform"])
        msg.header.frame_id = self.cfg.frame_id
        self.pub.publish(msg)
        response.success, response.message = True, "stopped (empty trajectory published)"
        return response


def main(args=None) -> int:
    return run_node(TrajectoryGeneratorNode, args)
