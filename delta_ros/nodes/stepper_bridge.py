"""stepper_bridge: a Main board (real serial port or the board emulator) as a ROS 2 managed node.

Lifecycle (rclpy.lifecycle): configure opens the port, identifies the board
and sends the axis configuration; activate energises the drivers (and, with
``home_on_activate``, declares the robot at its home pose); deactivate
decelerates to rest and de-energises; cleanup closes the port.

While active it follows ``joint_trajectory`` (trajectory_msgs/JointTrajectory)
— planned and checked by the hardware package (joint, step-rate,
acceleration and torque limits: a refused trajectory sends nothing) and
streamed with look-ahead; a trajectory that does not start where the board
is gets a rest-to-rest approach move of ``approach_time_s`` first; a new
trajectory while one is streaming waits for it; the empty trajectory stops —
or streamed position targets on ``position_commands``
(std_msgs/Float64MultiArray, joints in the robot's order: a rest-to-rest move
of ``target_time_s`` each).  It publishes ``joint_states`` from the board's
step counters and ``/diagnostics`` (link counters, queue depths, faults,
steps commanded and executed).  Services (std_srvs/Trigger): ``~/home``,
``~/estop`` (stop pulsing at once; drivers stay energised), ``~/stop``
(decelerate) and ``~/clear_fault``.

All board I/O runs in one worker thread, so a slow link never blocks the
executor (and the rest of a one-process pipeline).
"""
from __future__ import annotations

import queue
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from delta_core import load_robot
from delta_core.errors import DeltaError

from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import diagnostics as dg
from ..convert import parse_joint_trajectory
from ..launching import run_node
from ..params import Param, ParameterSet, robot_param
from ..qos import control_qos, subscription_qos
from ..validation import MessageError, Refusals, float_array


@dataclass(frozen=True)
class BridgeConfig:
    desc: object
    port: str
    baudrate: int
    time_scale: bool
    approach_time_s: float
    target_time_s: float
    state_period_s: float
    home_on_activate: bool
    watchdog_s: float
    rest_to_rest: bool


def build_config(v) -> BridgeConfig:
    return BridgeConfig(load_robot(v["robot"]), v["port"], int(v["baudrate"]), bool(v["time_scale"]),
                        float(v["approach_time_s"]), float(v["target_time_s"]),
                        1.0 / float(v["state_rate_hz"]), bool(v["home_on_activate"]),
                        float(v["watchdog_s"]), bool(v["rest_to_rest"]))


def warm_up_planner(desc) -> None:
    """Plan one short move of robot ``desc`` at home, with the port still closed.

    The first plan of a process loads the compiled torque check (on a cold cache: compiles it,
    a minute on a loaded machine), holding the GIL for up to ~0.6 s at a time.  Paid during a
    live link it starved the heartbeat and the reader (board watchdog; "link lost" with an
    in-process emulator) and delayed the first move past any sensible wait; so configure pays it.
    """
    from delta_core.kinematics import inverse_kinematics
    from hardware import BoardConfig, JointTrajectory as HwTrajectory, plan
    q = inverse_kinematics(desc, np.asarray(desc.home, float)).q
    try:
        plan(HwTrajectory.min_jerk(q, q + 1e-3, 0.1), BoardConfig.from_description(desc),
             clock_hz=10_000_000, robot=desc)
    except DeltaError:
        pass                  # a refusal still went through every check (and compiled them)


def freeze_heap() -> None:
    """Keep what exists now (imports, the compiled code just loaded) out of full collections.

    Over numba's heap a generation-2 collection stopped every thread of the process for
    0.4-1.8 s on a loaded machine (measured with gc.callbacks): longer than the link's loss
    timeout and the board's watchdog.  What exists at configure lives as long as the process.
    """
    import gc
    gc.collect()
    gc.freeze()


class _BoardWorker:
    """Owns the Board; runs commands from a queue and keeps the latest status."""

    def __init__(self, cfg: BridgeConfig, logger):
        from hardware import Board, BoardConfig
        self.cfg = cfg
        self.log = logger
        self.board = Board(cfg.port, BoardConfig.from_description(cfg.desc, watchdog_s=cfg.watchdog_s),
                           robot=cfg.desc, baudrate=cfg.baudrate)
        self.q: queue.Queue = queue.Queue()
        self.status = None               # latest BoardStatus
        self.status_time = 0.0
        self.job = None
        self.pending = []                 # hardware JointTrajectory objects still to stream
        self.queue_end = None             # steps where the job and the pending parts end
        self.steps_commanded = 0
        self.steps_executed = 0
        self.trajectories_done = 0
        self.refused = 0
        self.last_error = ""
        self._outstanding = 0
        self._lock = threading.Lock()
        self.exec0 = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="stepper-bridge", daemon=True)
        self._thread.start()

    # -- called from the executor thread ---------------------------------------------
    def call(self, fn, timeout: float = 10.0):
        """Run ``fn(board)`` in the worker thread and return its result (or raise its error)."""
        fut: Future = Future()
        self._put(fn, fut)
        return fut.result(timeout=timeout)

    def post(self, fn) -> None:
        self._put(fn, None)

    def _put(self, fn, fut) -> None:
        with self._lock:
            self._outstanding += 1
        self.q.put((fn, fut))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)

    @property
    def idle(self) -> bool:
        return self._outstanding == 0 and self.job is None and not self.pending

    # -- worker thread --------------------------------------------------------------------
    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                fn, fut = self.q.get(timeout=0.01)
            except queue.Empty:
                fn = fut = None
            if fn is not None:
                try:
                    res = fn(self.board)
                    if fut is not None:
                        fut.set_result(res)
                except Exception as exc:          # reported to the caller or logged, never lost
                    if fut is not None:
                        fut.set_exception(exc)
                    else:
                        self.last_error = str(exc)
                        self.log.error(f"board: {exc}")
                self._service_job()          # a queued trajectory starts before idle is seen
                with self._lock:
                    self._outstanding -= 1
            self._service_job()
            if self.board.state in ("inactive", "active") and \
                    time.monotonic() - self.status_time >= self.cfg.state_period_s:
                try:
                    self.status = self.board.status()
                    self.status_time = time.monotonic()
                except DeltaError as exc:
                    self.last_error = f"status: {exc}"
                    self.status_time = time.monotonic()
        try:
            self.board.close()
        except DeltaError:
            pass

    def _service_job(self) -> None:
        if self.job is not None and self.job.finished:
            try:
                self.job.wait(0.0)
            except DeltaError as exc:
                self.last_error = str(exc)
                self.log.error(f"trajectory stopped: {exc}")
                self.pending, self.queue_end = [], None
            self._refresh_executed()
            self.job = None               # only now: idle implies the counts are final
        if self.job is None and self.pending and self.board.state == "active":
            traj = self.pending.pop(0)
            try:
                self.job = self.board.stream(traj, time_scale=self.cfg.time_scale)
                self.steps_commanded += int(np.sum(np.abs(self.job.plan.steps_commanded)))
                if not self.pending:
                    self.trajectories_done += 1
            except DeltaError as exc:
                self.refused += 1
                self.last_error = f"trajectory refused, nothing sent: {exc}"
                self.log.error(self.last_error)
                self.pending, self.queue_end = [], None

    def _refresh_executed(self) -> None:
        """Steps executed = the board's own pulse counters since configure."""
        try:
            st = self.board.status()
        except DeltaError as exc:
            self.last_error = f"status: {exc}"
            return
        self.status, self.status_time = st, time.monotonic()
        if self.exec0 is not None:
            self.steps_executed = int(np.sum(np.abs(np.subtract(st.steps_executed, self.exec0))))

    def configure(self, board):
        ident = board.open()
        board.configure()
        self.exec0 = board.status().steps_executed
        return ident

    def follow(self, traj) -> None:
        """Queue a hardware JointTrajectory: with a run-up and a ramp-out when it is in motion at its
        ends (``rest_to_rest``, hardware.ramps), and an approach move when it starts elsewhere.

        Behind a motion under way it is planned from where that motion ends (the
        axes' position now would be a point on the way, and the stream refused)."""
        from hardware import JointTrajectory as HwTrajectory
        from hardware.ramps import with_ramps

        def go(board):
            path = with_ramps(traj, board.config) if self.cfg.rest_to_rest else traj
            busy = (self.job is not None or self.pending) and self.queue_end is not None
            pos = self.queue_end if busy else board.status().positions_steps
            q_now = board.config.to_joint(pos)
            start_steps = np.floor(board.config.to_steps(path.q[0]) + 0.5)
            parts = []
            if np.any(start_steps != np.asarray(pos)):
                parts.append(HwTrajectory.min_jerk(q_now, path.q[0], self.cfg.approach_time_s))
            parts.append(path)
            # refuse the whole thing before anything moves (limits, rates, torque)
            try:
                for p in parts:
                    pl = board.plan(p, start_positions=pos, time_scale=self.cfg.time_scale)
                    pos = tuple(int(a) + int(b) for a, b in zip(pos, pl.net_steps))
            except DeltaError as exc:
                self.refused += 1
                self.last_error = f"trajectory refused, nothing sent: {exc}"
                self.log.error(self.last_error)
                return
            self.pending.extend(parts)
            self.queue_end = pos
        self.post(go)


class StepperBridgeNode(LifecycleNode):
    NAME = "stepper_bridge"

    def __init__(self, node_name: str = NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.cfg: BridgeConfig | None = None
        self.worker: _BoardWorker | None = None
        self.refusals = Refusals(self)
        self.params = ParameterSet(self, [
            robot_param(),
            Param("port", "", "serial device of the Main board, or the emulator's /dev/pts/N"),
            Param("baudrate", 115200, "serial baud rate", low=1200, high=4_000_000),
            Param("time_scale", False, "slow down a trajectory that exceeds the step-rate, "
                  "acceleration or torque limits (with a warning) instead of refusing it"),
            Param("approach_time_s", 1.0, "rest-to-rest move to the start of a trajectory that does "
                  "not start at the board's position", low=0.01, high=60.0),
            Param("rest_to_rest", True, "add a run-up before a trajectory that starts in motion and a "
                  "ramp-out after one that ends in motion (hardware.ramps): a stepper cannot jump from "
                  "rest to a step rate"),
            Param("target_time_s", 0.5, "move time of each position target", low=0.01, high=60.0),
            Param("state_rate_hz", 20.0, "joint_states and status polling rate", low=0.1, high=200.0),
            Param("home_on_activate", False, "declare the robot at its home pose when activated"),
            Param("watchdog_s", 0.15, "the board stops (fault WATCHDOG) when the host's heartbeat "
                  "lapses this long", low=0.01, high=10.0),
            Param("autostart", False, "configure and activate at start-up"),
        ], build_config, self._apply)
        self.state_pub = self.create_lifecycle_publisher(JointState, "joint_states", control_qos())
        self.diag_pub = self.create_publisher(DiagnosticArray, dg.TOPIC, 10)
        self.create_subscription(JointTrajectory, "joint_trajectory", self._on_trajectory,
                                 subscription_qos())
        self.create_subscription(Float64MultiArray, "position_commands", self._on_target, control_qos())
        for name, fn in (("home", self._srv_home), ("estop", self._srv_estop), ("stop", self._srv_stop),
                         ("clear_fault", self._srv_clear)):
            self.create_service(Trigger, f"~/{name}", fn)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._state_timer = self.create_timer(0.05, self._publish_state, clock=steady)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self._last_q = None
        if self.params["autostart"] and self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self.trigger_activate()

    def _LifecycleNodeMixin__change_state(self, transition_id: int) -> TransitionCallbackReturn:
        """rclpy's change_state service raises out of the executor for a transition the current
        state does not have (activate by id before configure), which would end the node:
        refuse such a request (success = false) with a clear log line instead."""
        try:
            return super()._LifecycleNodeMixin__change_state(transition_id)
        except _rclpy.RCLError:
            state = self._state_machine.current_state[1]
            self.get_logger().error(f"lifecycle transition id {transition_id} refused: it is not available "
                                    f"in state '{state}' (configure first, then activate)")
            return TransitionCallbackReturn.FAILURE

    def _apply(self, cfg: BridgeConfig) -> None:
        self.cfg = cfg            # port/robot changes take effect at the next configure

    # -- lifecycle ------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if not self.cfg.port:
            self.get_logger().error("configure: parameter 'port' is empty (a serial device or an "
                                    "emulator pty is needed)")
            return TransitionCallbackReturn.FAILURE
        try:
            warm_up_planner(self.cfg.desc)      # both before the port opens: they stall
            freeze_heap()
            self.worker = _BoardWorker(self.cfg, self.get_logger())
            ident = self.worker.call(self.worker.configure)
        except Exception as exc:
            self.get_logger().error(f"configure: {exc}")
            self._close_worker()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info(f"board on {self.cfg.port}: protocol {ident.version}, "
                               f"{ident.axes} axes, clock {ident.clock_hz} Hz, firmware {ident.firmware}")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.worker.call(lambda b: b.activate())
            if self.cfg.home_on_activate:
                self.worker.call(lambda b: b.home())
        except Exception as exc:
            self.get_logger().error(f"activate: {exc}")
            return TransitionCallbackReturn.FAILURE
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.worker.pending, self.worker.queue_end = [], None
            self.worker.call(lambda b: b.deactivate(), timeout=15.0)
        except Exception as exc:
            self.get_logger().error(f"deactivate: {exc}")
            return TransitionCallbackReturn.FAILURE
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_worker()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close_worker()
        return TransitionCallbackReturn.SUCCESS

    def _close_worker(self) -> None:
        if self.worker is not None:
            self.worker.close()
            self.worker = None

    def destroy_node(self):
        self._close_worker()
        return super().destroy_node()

    @property
    def active(self) -> bool:
        return self.worker is not None and self.worker.board.state == "active"

    # -- inputs -----------------------------------------------------------------------------
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        from hardware import JointTrajectory as HwTrajectory
        from hardware import TrajectoryInputError
        if not self.active:
            # a managed node acts only while active (activating never replays an old trajectory)
            self.refusals.refuse("joint_trajectory", "the bridge is not active", "state")
            return
        try:
            pts = parse_joint_trajectory(msg, self.cfg.desc.joint_names)
        except MessageError as exc:
            self.refusals.refuse("joint_trajectory", exc)
            return
        if pts.empty:
            self.worker.pending, self.worker.queue_end = [], None
            self.worker.post(lambda b: b.stop())
            return
        t = (pts.t_ns - pts.t_ns[0]) * 1e-9
        try:
            traj = HwTrajectory(t, pts.x, pts.dx, pts.ddx)
        except TrajectoryInputError as exc:
            self.refusals.refuse("joint_trajectory", exc, "content")
            return
        self.worker.follow(traj)

    def _on_target(self, msg: Float64MultiArray) -> None:
        from hardware import JointTrajectory as HwTrajectory
        try:
            q = float_array(msg.data, 3, "data")
        except MessageError as exc:
            self.refusals.refuse("position_commands", exc)
            return
        if not self.active:
            self.refusals.refuse("position_commands", "the bridge is not active", "state")
            return
        st = self.worker.status
        if st is None:
            return
        q0 = np.asarray(st.positions, float)
        if self.worker.pending or self.worker.job is not None:
            return                       # a move is under way: targets are not queued up
        self.worker.follow(HwTrajectory.min_jerk(q0, q, self.cfg.target_time_s))

    # -- services -------------------------------------------------------------------------------
    def _board_service(self, response, fn, ok: str):
        if self.worker is None:
            response.success, response.message = False, "not configured"
            return response
        try:
            self.worker.call(fn)
            response.success, response.message = True, ok
        except Exception as exc:
            response.success, response.message = False, str(exc)
        return response

    def _srv_home(self, req, response):
        return self._board_service(response, lambda b: b.home(), "position declared: home pose")

    def _srv_estop(self, req, response):
        if self.worker is not None:
            self.worker.pending = []
        return self._board_service(response, lambda b: b.estop(), "emergency stop latched")

    def _srv_stop(self, req, response):
        if self.worker is not None:
            self.worker.pending = []
        return self._board_service(response, lambda b: b.stop(), "decelerating to rest")

    def _srv_clear(self, req, response):
        return self._board_service(response, lambda b: b.clear_fault(), "fault cleared")

    # -- outputs ------------------------------------------------------------------------------
    def finished(self) -> bool:
        """No trajectory streaming or waiting (and at least one streamed)."""
        w = self.worker
        return w is not None and w.idle and (w.trajectories_done > 0 or w.refused > 0
                                             or bool(w.last_error))

    @property
    def steps_commanded(self) -> int | None:
        return None if self.worker is None else self.worker.steps_commanded

    @property
    def steps_executed(self) -> int | None:
        return None if self.worker is None else self.worker.steps_executed

    def _publish_state(self) -> None:
        w = self.worker
        if w is None or w.status is None:
            return
        st = w.status
        q = np.asarray(st.positions, float)
        js = JointState(name=list(self.cfg.desc.joint_names), position=q.tolist())
        js.header.stamp = self.get_clock().now().to_msg()
        self.state_pub.publish(js)      # a lifecycle publisher: sent only while active

    def _publish_diagnostics(self) -> None:
        w = self.worker
        if w is None:
            st = dg.status(self.get_fully_qualified_name(), dg.STALE, "not configured",
                           port=self.cfg.port)
        else:
            d = w.board.diagnostics() if w.board.link is not None else {}
            s = w.status
            level = dg.ERROR if (s is not None and s.faulted) or w.last_error else dg.OK
            msg = (f"fault {s.fault}" if s is not None and s.faulted else w.last_error) or w.board.state
            st = dg.status(self.get_fully_qualified_name(), level, msg, hardware_id=self.cfg.port,
                           state=w.board.state, fault="" if s is None else s.fault,
                           queue_depth="" if s is None else " ".join(map(str, s.queue_depth)),
                           positions_steps="" if s is None else " ".join(map(str, s.positions_steps)),
                           steps_commanded=w.steps_commanded, steps_executed=w.steps_executed,
                           trajectories=w.trajectories_done, refused=w.refused,
                           streaming=w.job is not None or bool(w.pending), finished=self.finished(),
                           error=w.last_error,
                           **{k: v for k, v in d.items() if k not in ("port", "state")})
        self.diag_pub.publish(dg.array(self.get_clock().now().to_msg(), st))


def main(args=None) -> int:
    return run_node(StepperBridgeNode, args)
