"""simulator: the core's plant (model 1; optionally perturbed and disturbed) as a ROS robot.

Subscribes ``effort_commands`` (std_msgs/Float64MultiArray, the active
joints in the robot's order) and publishes ``joint_states``
(sensor_msgs/JointState: the active joints with position, velocity and the
applied effort, then the passive rod angles psi/theta1..3 and gamma1..3 with
position and velocity), ``platform_pose`` (geometry_msgs/PoseStamped of the
platform centre in ``base``; on the wall clock sent once the state's command
is in, or at the next tick) and ``robot_markers``
(visualization_msgs/MarkerArray of base, arms/sliders, rods and platform).

Clock modes (parameter ``clock``):
  wall  a steady timer at ``rate_hz`` steps the plant by one period with the
        latest command held (zero-order hold); when the machine falls behind,
        the plant steps every period that has passed (real time does not
        wait), publishing the last state only.  Cycle k is *missed* when the
        command answering state k has not arrived by the next tick or took
        longer than one period; the loop latency is the wall time from
        publishing a state to receiving its command.  Ticks that fire late
        (an overloaded machine) are recorded as ``tick_lateness_s``.
  sim   lock step: publishes ``/clock`` and the state at t_k, waits for one
        command, integrates one period, publishes t_k+1, ... — deterministic
        and as fast as the machine allows.  The other nodes run with
        ``use_sim_time``.  If no command comes for ``resend_period_s`` (wall
        time) the state is sent again (a late-joining controller).

Brakes: the plant holds (joints at rest, no integration; time and the
published states go on) until a controller's first command arrives, so a
simulator started before its controller does not fall under zero torque; on
the wall clock the brakes come on again when no command has come for
``command_timeout_s`` (a controller that died or restarts).  ``~/reset``
puts the plant back at its initial state, t = 0, and runs it again (also
after it stopped on a core error), brakes on until the next command.

Several robots in one domain: run each robot's nodes in its own namespace
(``__ns:=/robot1``) and, on the sim clock, remap ``/clock:=/robot1/clock``
for every node of that robot (the simulator publishes on it, the others'
``use_sim_time`` listens to it), so that the robots' clocks stay apart.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass

import numpy as np

from delta_core import load_robot
from delta_core.dynamics.backend import backend
from delta_core.errors import DeltaError
from delta_core.kinematics import family, leg_rotations
from delta_core.sim import Plant, PlantState, default_start, spec_disturbance
from delta_core.sim.limits import ExcursionTracker
from delta_core.sim.single_step import SingleStepper, eligible

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from .. import cdr, diagnostics as dg
from ..convert import seconds_to_ns, time_msg
from ..launching import run_node
from ..loop_timing import LoopAccounting
from ..params import Param, ParameterSet, robot_param
from ..qos import control_qos, hot_pub_events, hot_sub_events
from ..validation import NS_PER_S, MessageError, Refusals, float_array

FRAME = "base"


def model1_coordinates(desc, q, dq, be=None):
    """(s, ṡ) in the model-1 layout [q | a | b | P] for one state (compiled kernel when present);
    ``be``: the description's model-1 backend, looked up once by a caller that steps often."""
    S, dS = (be or backend(desc, 1)).coordinates(np.atleast_2d(q), np.atleast_2d(dq))
    return S[0], dS[0]


def passive_joint_names(desc) -> tuple:
    """Names of the rod angles (a_i, then b_i = γ_i) as the family calls them."""
    return desc.kinematics.PASSIVE_NAMES


@dataclass(frozen=True)
class SimulatorConfig:
    desc: object
    plant: Plant
    P0: tuple
    period_ns: int
    clock: str
    duration_ns: int
    marker_period_s: float
    resend_period_s: float
    command_timeout_s: float
    clock_period_ns: int
    coords: object = None          # the model-1 backend of desc (passive joints and pose per step)
    stepper: object = None         # the plant's one-call compiled step (None: plant.step)


def build_config(v) -> SimulatorConfig:
    desc = load_robot(v["robot"])
    lim = v["torque_limit"]
    lim = None if not lim else (lim[0] if len(lim) == 1 else tuple(lim))
    if v["perturbed"]:
        dist = spec_disturbance(desc) if v["disturbance"] == "spec" else None
        plant = Plant(desc, model=int(v["model"]), scale=float(v["perturbation_scale"]), disturbance=dist,
                      torque_limit=lim, substeps=int(v["substeps"]))
    else:
        plant = Plant(desc, model=int(v["model"]), torque_limit=lim, substeps=int(v["substeps"]))
    P0 = v["initial_position"]
    if not P0:
        P0 = default_start(desc) or desc.home
    st = plant.initial_state(P0)                  # refuses an unreachable start point
    plant.step(st, np.zeros(3), 1e-4)             # warm-up: no first-cycle latency spike
    stepper = SingleStepper(plant) if eligible(plant) else None
    if stepper is not None:
        end = stepper.step(st, np.zeros(3), 1e-4)
        stepper.coordinates(end.q, end.dq)
        stepper.coordinates(st.q, st.dq)
    period_ns = seconds_to_ns(1.0 / v["rate_hz"])
    if abs(period_ns * v["rate_hz"] - 1e9) > 1e-3:
        raise ValueError(f"rate_hz {v['rate_hz']} has no whole-nanosecond period")
    mr = v["marker_rate_hz"]
    cr = v["clock_rate_hz"]
    return SimulatorConfig(desc, plant, tuple(float(x) for x in P0), period_ns, v["clock"],
                           seconds_to_ns(v["duration_s"]), 1.0 / mr if mr > 0 else 0.0,
                           float(v["resend_period_s"]), float(v["command_timeout_s"]),
                           seconds_to_ns(1.0 / cr) if cr > 0 else 0, backend(desc, 1),
                           stepper)


class SimulatorNode(Node):
    NAME = "simulator"

    def __init__(self, node_name: str = NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.cfg: SimulatorConfig | None = None
        self.refusals = Refusals(self)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        self._external_ticks = False    # wall clock: ticked by the caller's loop (see tick_externally)
        self.running = False
        self.done = False
        self.params = ParameterSet(self, [
            robot_param(),
            Param("rate_hz", 1000.0, "control rate: the plant advances 1/rate_hz per command (sim) "
                  "or per timer tick (wall)", low=1.0, high=20000.0),
            Param("clock", "wall", "wall: real-time timer; sim: lock step publishing /clock",
                  choices=("wall", "sim")),
            Param("model", 1, "plant model: 1 rigid rods (the thesis's plant), 2 point masses",
                  low=1, high=2),
            Param("perturbed", False, "perturbed plant: M, C, g scaled by perturbation_scale plus "
                  "the disturbance"),
            Param("perturbation_scale", 1.2, "factor on M, C, g when perturbed", low=0.1, high=10.0),
            Param("disturbance", "spec", "additive disturbance when perturbed: spec (theory §6 sin/cos "
                  "pattern) or none", choices=("spec", "none")),
            Param("torque_limit", (), "actuator saturation, N·m or N: [] none, [one] or [j1, j2, j3]",
                  low=1e-9, lengths=(0, 1, 3), kind="float[]"),
            Param("substeps", 1, "RK4 steps per control period", low=1, high=1000),
            Param("initial_position", (), "platform start point at rest [x, y, z] m; [] = the thesis "
                  "start point of the built robots, else home", lengths=(0, 3), kind="float[]"),
            Param("duration_s", 0.0, "stop stepping after this much simulated time; 0 = run on",
                  low=0.0),
            Param("marker_rate_hz", 20.0, "MarkerArray rate in wall time; 0 = off", low=0.0, high=1000.0),
            Param("clock_rate_hz", 0.0, "sim clock: publish /clock at this rate of simulated time "
                  "(0 = every step; like `ros2 bag play --clock`, fewer messages for the "
                  "nodes that only need the time)", low=0.0, high=20000.0),
            Param("resend_period_s", 0.2, "sim clock: re-send the state after this wall time "
                  "without a command", low=0.001, high=60.0),
            Param("command_timeout_s", 1.0, "wall clock: brakes on again after this wall time "
                  "without a command (0 = never); they come off at the next command", low=0.0,
                  high=3600.0),
            Param("autostart", True, "start at construction (false: call ~/start)"),
        ], build_config, self._apply)
        names = self.cfg.desc.joint_names
        self._names = list(names) + list(passive_joint_names(self.cfg.desc))
        self.state_pub = self.create_publisher(JointState, "joint_states", control_qos(),
                                               event_callbacks=hot_pub_events())
        self.pose_pub = self.create_publisher(PoseStamped, "platform_pose", control_qos(),
                                              event_callbacks=hot_pub_events())
        # the per-cycle messages are written as CDR bytes (``cdr``: no message objects per cycle)
        self._js = cdr.JointStateWriter(self._names, 9, 9, 9)
        self._pose = cdr.PoseStampedWriter(FRAME)
        self._clock_msg = ClockMsg()      # reused: only its stamp changes
        self._ident_cache = cdr.NamesCache()
        self.marker_pub = self.create_publisher(MarkerArray, "robot_markers", 10)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", control_qos(),
                                               event_callbacks=hot_pub_events())
        self.diag_pub = self.create_publisher(DiagnosticArray, dg.TOPIC, 10)
        self._cmd_sub = self.create_subscription(Float64MultiArray, "effort_commands", self._on_command,
                                                 control_qos(), event_callbacks=hot_sub_events(), raw=True)
        self._ident_sub = None        # tracking_error, in wall mode only (see start)
        self.create_service(Trigger, "~/start", self._on_start)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        self._resend_timer = None
        self._reset()
        if self.params["autostart"]:
            self.start()

    # -- configuration / lifecycle -------------------------------------------------
    def _apply(self, cfg: SimulatorConfig) -> None:
        old = self.cfg
        self.cfg = cfg
        if old is not None and (old.desc != cfg.desc or old.clock != cfg.clock
                                or old.period_ns != cfg.period_ns):
            # a different robot or clock: start over from the initial state
            was = self.running
            self.stop()
            self._reset()
            if was:
                self.start()

    def _reset(self) -> None:
        self.state = self.cfg.plant.initial_state(self.cfg.P0)
        self.k = 0
        self.tau = np.zeros(3)
        self.waiting = False
        self.done = False
        self.cycles = 0
        self.commands = 0
        self.overrun_steps = 0         # wall mode: periods stepped without a state going out
        self.timing = LoopAccounting()  # wall mode: latency and missed cycles, command by command
        self.tick_lateness_s = []      # wall mode: how late each tick fired
        self._pub_wall = None
        self._pose_pending = None      # wall clock: the pose of the state out last (see _publish)
        self._got_command = False
        self.braked = True             # no integration until a controller's first command
        self._last_command_wall = None
        self._tau_values = None        # the applied command's values (None: no command yet)
        self._last_clock_ns = None
        self._last_marker = -1e9
        self.last_error = ""
        self.excursions = ExcursionTracker(self.cfg.desc)   # the joints past their range (no end stops)

    def start(self) -> None:
        if self.running:
            return
        self.running = True
        self._t_start = time.perf_counter()
        if self.cfg.clock == "wall":
            if self._ident_sub is None:
                # only to tell which state each command answers (see loop_timing)
                self._ident_sub = self.create_subscription(JointState, "tracking_error",
                                                           self._on_tracking_error, control_qos(100),
                                                           event_callbacks=hot_sub_events(), raw=True)
            # the schedule starts at the first tick the executor runs (not at construction,
            # which may be long before anything spins): state 0 goes out then
            self._wall_origin_ns = None
            if not self._external_ticks:
                self._timer = self.create_timer(self.cfg.period_ns * 1e-9, self._on_tick, clock=self._steady)
        else:
            self._resend_timer = self.create_timer(self.cfg.resend_period_s, self._on_resend,
                                                   clock=self._steady)
            self._publish()

    @property
    def missed(self) -> int:
        return self.timing.missed if self.cfg.clock == "wall" else 0

    @property
    def latencies_s(self) -> list:
        return self.timing.latencies_s

    def _flush_pose(self) -> None:
        if self._pose_pending is not None:
            (sec, nsec, x, y, z), self._pose_pending = self._pose_pending, None
            self.pose_pub.publish(self._pose.bytes(sec, nsec, x, y, z))

    def stop(self) -> None:
        self._flush_pose()
        self.timing.settle()
        for t in (self._timer, self._resend_timer):
            if t is not None:
                self.destroy_timer(t)
        self._timer = self._resend_timer = None
        self.running = False

    def _on_start(self, request, response):
        self.start()
        response.success, response.message = True, f"running ({self.cfg.clock} clock)"
        return response

    def _on_reset(self, request, response):
        # also a plant that stopped (a core error, the end of duration_s) runs again
        self.stop()
        self._reset()
        self.start()
        response.success, response.message = True, ("back at the initial state, t = 0, running "
                                                     "(brakes on until the next command)")
        return response

    # -- time ---------------------------------------------------------------------------
    @property
    def t_ns(self) -> int:
        """Stamp of the current state: k periods after the origin (the sim clock's 0, or the
        wall time of the first tick) — the plant's own time, also when ticks run late."""
        if self.cfg.clock == "sim":
            return self.k * self.cfg.period_ns
        return self._wall_origin_ns + self.k * self.cfg.period_ns

    @property
    def sim_time_s(self) -> float:
        return self.k * self.cfg.period_ns * 1e-9

    def _step(self) -> bool:
        """Integrate one period with the held torque; False (and stop) on a core error."""
        dt = self.cfg.period_ns * 1e-9
        if self.braked:                 # held at rest: time goes on, the joints do not move
            self.k += 1
            self.cycles += 1
            return True
        # the state's time is k·dt, as in the core's closed loop (the disturbance reads it)
        st = PlantState(self.k * dt, self.state.q, self.state.dq)
        step = self.cfg.stepper.step if self.cfg.stepper is not None else self.cfg.plant.step
        try:
            self.state = step(st, self.tau, dt)
        except DeltaError as exc:
            self.last_error = str(exc)
            self.get_logger().error(f"plant stopped at t = {self.sim_time_s:.6f} s: {exc}")
            self.stop()
            self.done = True
            return False
        self.k += 1
        self.cycles += 1
        return True

    # -- commands ---------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        """A command: its serialized bytes (the subscription is raw, see ``cdr``) or a Float64MultiArray."""
        received = time.perf_counter()      # the loop latency ends here, before its parsing
        try:
            tau = np.array(float_array(cdr.float64_array_data(msg), 3, "data"))   # a copy: bytes are read-only
        except MessageError as exc:
            self.refusals.refuse("effort_commands", exc)
            return
        self.commands += 1
        self.tau = tau
        self._last_command_wall = received
        if self.braked:
            self.braked = False
            self.get_logger().info(f"first command at t = {self.sim_time_s:.6f} s: brakes released")
        if self.cfg.clock == "wall":
            self._tau_values = tuple(tau.tolist())
            self.timing.command_received(self._tau_values, received)
            self._got_command = True
            # the rest of the cycle's work, now that the loop waits for the next tick
            self._flush_pose()
            if self.commands % 16 == 0:     # a little at a time, not one long pause a second
                self.timing.settle(time.perf_counter())
            return
        if self.done:
            return                      # the answer to the final state: nothing to step
        if not (self.running and self.waiting):
            self.refusals.refuse("effort_commands", MessageError(
                "data", "no state is waiting for a command (a duplicate?)", "order"))
            return
        self._got_command = True
        self.waiting = False
        if self._step():
            self._publish()

    def _on_tracking_error(self, msg) -> None:
        if self.cfg.clock != "wall":
            return
        try:
            sec, nsec, _, _, _, effort = cdr.joint_state_fields(msg, self._ident_cache)
        except MessageError:
            return                      # only an aid to the accounting: nothing to refuse
        if len(effort) >= 3:
            self.timing.command_identified(tuple(effort[:3].tolist()), int(sec) * NS_PER_S + int(nsec))

    def _on_resend(self) -> None:
        if self.running and self.waiting and not self.done and self._pub_wall is not None \
                and time.perf_counter() - self._pub_wall >= self.cfg.resend_period_s:
            self._publish(resend=True)

    def _on_tick(self) -> None:
        if self._wall_origin_ns is None:
            self._wall_origin_ns = self.get_clock().now().nanoseconds
            self._t_start = time.perf_counter()
            self._publish()
            return
        # lateness against the ideal time of tick k+1 on the steady schedule
        now = time.perf_counter()
        self.tick_lateness_s.append(now - (self._t_start + (self.k + 1) * self.cfg.period_ns * 1e-9))
        if not self.done and self.running:
            self._take_waiting_commands()
            self._step_due()

    # -- an external tick source ------------------------------------------------------
    def tick_externally(self) -> bool:
        """Wall clock: no rclpy timer; the caller runs ``tick()`` at ``next_tick_at()``.

        For a loop that owns its thread (the runner's executor): a timer is one more event
        behind whatever the executor is dispatching, while the caller can sleep to the
        deadline precisely.  False (nothing changed) on the sim clock.
        """
        if self.cfg.clock != "wall":
            return False
        self._external_ticks = True
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        return True

    def next_tick_at(self) -> float | None:
        """time.perf_counter() of the next tick on the steady schedule (None: nothing to tick)."""
        if not (self._external_ticks and self.running and not self.done and self.cfg.clock == "wall"):
            return None
        if self._wall_origin_ns is None:
            return 0.0                  # the first tick: now
        return self._t_start + (self.k + 1) * self.cfg.period_ns * 1e-9

    def tick(self) -> None:
        """One tick of the wall clock (what the timer runs)."""
        self._on_tick()

    def _take_waiting_commands(self) -> None:
        """Apply the commands already delivered before stepping.

        A wait-set executor runs a node's timers before its subscriptions, so a command that
        arrived in the same wait as the tick would otherwise be applied one period late (a
        missed cycle).  (The events executor dispatches in arrival order; this takes nothing
        then.  Its later event for a message taken here finds none, which it allows.)
        """
        sub = self._cmd_sub
        with sub.handle:
            while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                self._on_command(got[0])

    def _step_due(self) -> None:
        # real time does not wait for a late computer: the robot moves on under the held
        # command for every period that has passed (each extra one a missed cycle)
        now = time.perf_counter()
        self._brake_if_silent(now)
        period = self.cfg.period_ns * 1e-9
        n = max(1, int((now - self._t_start) / period) - self.k)
        for i in range(n):
            self.timing.step_applied(self.t_ns, self._tau_values, now)
            if not self._step():
                return
            if i:
                self.overrun_steps += 1
            if self.cfg.duration_ns and self.k * self.cfg.period_ns >= self.cfg.duration_ns:
                break
        self._publish()        # the last thing of a tick: the controller's answer runs next

    def _brake_if_silent(self, now: float) -> None:
        """Wall clock: brakes on when the commands stopped (the last one held no longer)."""
        to = self.cfg.command_timeout_s
        if self.braked or not to or self._last_command_wall is None or now - self._last_command_wall < to:
            return
        self.braked = True
        self.tau = np.zeros(3)
        self.state = PlantState(self.state.t, self.state.q, np.zeros_like(self.state.dq))
        self.get_logger().warning(f"no command for {to:g} s at t = {self.sim_time_s:.6f} s: brakes on "
                                  "(they come off at the next command)")

    # -- output ---------------------------------------------------------------------------
    def _publish(self, resend: bool = False) -> None:
        cfg = self.cfg
        if cfg.duration_ns and self.k * cfg.period_ns >= cfg.duration_ns:
            self.done = True
            self.timing.settle()
        q, dq = self.state.q, self.state.dq
        if cfg.stepper is not None:      # after a step: what it computed already
            s, ds = cfg.stepper.coordinates(q, dq)
        else:
            s, ds = model1_coordinates(cfg.desc, q, dq, cfg.coords)
        t = self.t_ns
        sec, nsec = divmod(t, NS_PER_S)
        if cfg.clock == "sim":
            if (not cfg.clock_period_ns or resend or self._last_clock_ns is None or self.done
                    or t - self._last_clock_ns >= cfg.clock_period_ns):
                self._last_clock_ns = t
                c = self._clock_msg.clock
                c.sec, c.nanosec = sec, nsec
                self.clock_pub.publish(self._clock_msg)
        tau = self.tau
        js = self._js.bytes(sec, nsec, s[:9], ds[:9], (tau[0], tau[1], tau[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        if cfg.clock == "sim" and not self.done:
            self.waiting = True
        self._got_command = False
        self._pub_wall = time.perf_counter()
        if cfg.clock == "wall":
            self.timing.state_published(self.t_ns, self._pub_wall)
        self._flush_pose()              # the last state's pose, if its command never came
        self.state_pub.publish(js)
        # the pose only feeds observers: off the controller's critical path, after the state on
        # the sim clock and, on the wall clock, written and sent once the command answering the
        # state is in (the executor would dispatch the observer's pose before the command)
        self._pose_pending = (sec, nsec, s[9], s[10], s[11])
        if cfg.clock != "wall" or self.done:
            self._flush_pose()
        if not resend and (crossed := self.excursions.update(self.sim_time_s, s)):
            self._warn_excursions(crossed, s)
        if cfg.marker_period_s and self._pub_wall - self._last_marker >= cfg.marker_period_s:
            self._last_marker = self._pub_wall
            self.marker_pub.publish(self.markers(q, s[9:12].copy(), time_msg(t)))

    def markers(self, q, P, stamp) -> MarkerArray:
        """Base, arms (or sliders), rods and platform as line lists and spheres."""
        desc = self.cfg.desc
        Rz = leg_rotations(desc)
        B, _, _ = family(desc).elbow(desc, np.atleast_2d(q))
        A = np.einsum("lij,j->li", Rz, [desc.R, 0.0, 0.0])
        Bb = np.einsum("lij,lj->li", Rz, B[0])
        D = P + np.einsum("lij,j->li", Rz, [desc.r, 0.0, 0.0])

        def mk(i, kind, pts, rgba, scale):
            m = Marker(type=kind, action=Marker.ADD, id=i, ns="delta")
            m.header.stamp = stamp
            m.header.frame_id = FRAME
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = scale
            m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=1.0)
            m.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts]
            return m

        base = [p for i in range(3) for p in (A[i], A[(i + 1) % 3])]
        arms = [p for i in range(3) for p in (A[i], Bb[i])]
        rods = [p for i in range(3) for p in (Bb[i], D[i])]
        plat = [p for i in range(3) for p in (D[i], D[(i + 1) % 3])]
        return MarkerArray(markers=[
            mk(0, Marker.LINE_LIST, base, (0.5, 0.5, 0.5), 0.01),
            mk(1, Marker.LINE_LIST, arms, (0.9, 0.4, 0.1), 0.012),
            mk(2, Marker.LINE_LIST, rods, (0.2, 0.5, 0.9), 0.008),
            mk(3, Marker.LINE_LIST, plat, (0.2, 0.8, 0.3), 0.01),
            mk(4, Marker.SPHERE_LIST, [*A, *Bb, *D], (0.1, 0.1, 0.1), 0.02),
        ])

    def _warn_excursions(self, crossed, s) -> None:
        desc, unit = self.cfg.desc, self.cfg.desc.joint_unit
        for leg, side in crossed:
            limit = self.excursions.lo if side == "low" else self.excursions.hi
            self.get_logger().warning(
                f"leg {leg} past its {side} limit {limit:g} {unit} at t = {self.sim_time_s:.6f} s "
                f"(q = {s[leg - 1]:.6g} {unit}; joint_limits {list(desc.joint_limits)}): the plant has no "
                "end stops, the real robot could not make this run")

    def _publish_diagnostics(self) -> None:
        level = dg.ERROR if self.last_error else dg.OK
        if self.running:
            self.timing.settle(time.perf_counter())
        pct = self.timing.recent_percentiles((50, 99))     # of the last 5000 latencies
        self.diag_pub.publish(dg.array(self.get_clock().now().to_msg(), dg.status(
            self.get_fully_qualified_name(), level, self.last_error or
            ("done" if self.done else ("stopped" if not self.running else
                                       ("holding: brakes on until a command" if self.braked
                                        else "running"))),
            clock=self.cfg.clock, braked=self.braked, sim_time_s=f"{self.sim_time_s:.6f}", cycles=self.cycles,
            overrun_steps=self.overrun_steps,
            missed_cycles=self.missed, refused=self.refusals.total,
            latency_p50_ms=f"{1e3 * pct[0]:.3f}" if pct else "",
            latency_p99_ms=f"{1e3 * pct[1]:.3f}" if pct else "",
            joint_limit_excursions=json.dumps([e.as_dict() for e in self.excursions.excursions()]))))


def main(args=None) -> int:
    return run_node(SimulatorNode, args)
