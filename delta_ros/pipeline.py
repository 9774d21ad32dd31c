"""``delta_ros.Pipeline``: the suite's nodes started from a Python script, no launch file.

    import delta_ros

    with delta_ros.Pipeline(robot="3rus", clock="sim", duration_s=2.0) as p:
        summary = p.wait_done()            # the reference path, run to its end
    assert summary["max_platform_error"] < 1e-3

    with delta_ros.Pipeline(robot="3rus", follow_path=False, duration_s=60.0) as p:
        p.publish_goal((0.05, 0.0, -0.75))  # a limited straight move to there
        p.wait_for(lambda: p.distance_to((0.05, 0.0, -0.75)) < 1e-3, 30.0, "the goal")
        print(p.joint_states().position[:3], p.tracking_error(), p.max_tracking_error())

The nodes run in this process on a background executor thread (or, with
``processes=True``, each in its own child process), or — what the runner does,
``background=False`` — on the caller's thread, spun inside ``wait_for``.  The
keyword arguments are ``RunOptions`` fields (mode, robot, controller, clock,
duration_s, rate_hz, namespace, ...); ``nodes`` picks a subset of the mode's
nodes, ``parameters`` overrides node parameters ({node: {name: value}}), and
``follow_path=False`` leaves the generator idle (goals and trajectories only;
the plant starts at once, braked until the first command).

Start-up order: the consumers first, then the producers (subscriptions are
volatile, see ``qos.py``): the path goes out once every node that needs it is
subscribed; on the sim clock the plant starts once the controller holds the
trajectory, on the wall clock the path starts once the controller holds the
robot.
"""
from __future__ import annotations

import dataclasses
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .runner.executor import HotColdExecutor, make_executor
from .runner.options import RunError, RunOptions
from .runner.plan import node_names, node_parameters, qualified, ros_args
from .runner.processes import Children, EmulatorProcess
from .runner.summary import summarise
from . import diagnostics as dg

_CLASSES = {"trajectory_generator": ("trajectory_generator", "TrajectoryGeneratorNode"),
            "inverse_kinematics": ("inverse_kinematics", "InverseKinematicsNode"),
            "controller": ("controller", "ControllerNode"),
            "simulator": ("simulator", "SimulatorNode"),
            "stepper_bridge": ("stepper_bridge", "StepperBridgeNode")}


def _node_class(name):
    import importlib
    mod, cls = _CLASSES[name]
    return getattr(importlib.import_module(f"delta_ros.nodes.{mod}"), cls)


def record_topics(opts: RunOptions) -> dict:
    """{absolute topic: (type, subscription QoS)} recorded by ``--record``."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
    from visualization_msgs.msg import MarkerArray
    from .monitor import _deep
    from .qos import subscription_qos
    deep = _deep()
    topics = {"platform_trajectory": (MultiDOFJointTrajectory, subscription_qos()),
              "joint_trajectory": (JointTrajectory, subscription_qos()),
              "joint_states": (JointState, deep), "effort_commands": (Float64MultiArray, deep),
              "tracking_error": (JointState, deep), "platform_pose": (PoseStamped, deep),
              "robot_markers": (MarkerArray, deep), "clock": (Clock, deep)}
    out = {qualified(opts, t): v for t, v in topics.items()}
    out[dg.TOPIC] = (DiagnosticArray, deep)
    return out


class Pipeline:
    """The nodes of one robot (see the module docstring); a context manager."""

    def __init__(self, options: RunOptions | None = None, *, nodes=None, parameters=None,
                 context=None, background: bool = True, follow_path: bool = True, **fields):
        fields.setdefault("status", False)
        self.opts = dataclasses.replace(options, **fields) if options else RunOptions(**fields)
        all_nodes = node_names(self.opts)
        self.nodes = tuple(n for n in all_nodes if nodes is None or n in nodes)
        if nodes is not None and set(nodes) - set(all_nodes):
            raise RunError(f"nodes {sorted(set(nodes) - set(all_nodes))} are not part of "
                           f"{self.opts.mode} mode ({', '.join(all_nodes)})")
        self.params = {k: v for k, v in node_parameters(self.opts).items() if k in self.nodes}
        for name, values in (parameters or {}).items():
            if name not in self.params:
                raise RunError(f"parameters for {name!r}, which is not started ({', '.join(self.nodes)})")
            self.params[name] = {**self.params[name], **values}
        self.follow_path = follow_path and "trajectory_generator" in self.nodes
        self.background = background
        self._given_context = context
        self.context = None
        self.monitor = None
        self.emulator = None
        self.children = None
        self.recorder = None
        self.in_process = {}             # name -> node object (the ones in this process)
        self._executor = None
        self._thread = None
        self._stop = threading.Event()
        self._failure = None
        self._tmp = None
        self._pubs = {}
        self._latest = {}
        self.wall0 = None
        self.wall_time_s = None

    # -- lifecycle -------------------------------------------------------------------
    def __enter__(self):
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()

    def start(self) -> "Pipeline":
        """Bring the nodes up (consumers first) and, with ``follow_path``, start the path."""
        from .dds import ensure_loopback
        ensure_loopback()
        import rclpy
        from rclpy.context import Context
        from .monitor import Monitor
        opts = self.opts
        if "stepper_bridge" in self.nodes and opts.mode == "emulated":
            self.emulator = EmulatorProcess(opts.robot, firmware=opts.board == "firmware")
            self.params["stepper_bridge"]["port"] = self.emulator.port
        self.context = self._given_context or Context()
        if self._given_context is None:
            rclpy.init(context=self.context, args=[])
        self._tmp = tempfile.TemporaryDirectory(prefix="delta_ros_run_")
        self._executor = make_executor(self.context)
        ns = ros_args(opts, "monitor")
        self.monitor = Monitor(context=self.context, sim_clock=opts.clock == "sim",
                               cli_args=["--ros-args", *ns] if ns else None)
        self._executor.add_node(self.monitor, hot=True)
        if opts.record:
            from .recording import McapRecorder
            from .qos import latched_qos
            latched = {qualified(opts, t): latched_qos() for t in ("platform_trajectory", "joint_trajectory")}
            self.recorder = McapRecorder(self.monitor, opts.record, record_topics(opts), offered=latched)
        if self.background:
            # a script's pipeline watches joint_states from the start (the runner's does not: one
            # more subscription on the per-cycle executor)
            self.joint_states()
            self._thread = threading.Thread(target=self._spin, name="delta-ros-pipeline", daemon=True)
            self._thread.start()
        self._bring_up()
        return self

    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._executor.spin_once()
            except Exception as exc:     # a callback failed: the caller's next wait reports it
                if not self._stop.is_set():
                    self._failure = exc
                return

    def _add(self, name: str):
        args = ros_args(self.opts, name)
        from rclpy.parameter import Parameter
        node = _node_class(name)(context=self.context, cli_args=["--ros-args", *args] if args else None,
                                 parameter_overrides=[Parameter(k, value=v)
                                                      for k, v in self.params[name].items()])
        self.in_process[name] = node
        self._executor.add_node(node, hot=name in HotColdExecutor.HOT)
        return node

    def _child(self, name: str) -> None:
        if self.children is None:
            self.children = Children(self.params, Path(self._tmp.name))
        self.children.start(name, ros_args(self.opts, name))

    def _bring_up(self) -> None:
        opts, have = self.opts, self.nodes
        for name in ("trajectory_generator", "inverse_kinematics", "controller"):
            if name in have:
                self._child(name) if opts.processes else self._add(name)
        if "stepper_bridge" in have:
            if opts.processes or opts.bridge_process:
                self._child("stepper_bridge")
            else:
                bridge = self._add("stepper_bridge")
                if self.params["stepper_bridge"].get("autostart", True) and not bridge.active:
                    raise RunError(f"the stepper bridge could not open the board on "
                                   f"{self.params['stepper_bridge'].get('port')}: see the log above")
        # sim clock: the joint trajectory is in place before the plant starts (lock step);
        # wall clock: the robot comes up first, held by the controller, then the path starts
        wall_start = opts.clock == "wall" and "controller" in have
        if self.follow_path and not wall_start:
            self.start_path()
        if "simulator" in have:
            self._start_simulator(wait_for_trajectory=self.follow_path and not wall_start)
        if self.follow_path and wall_start:
            self.wait_for(lambda: self.monitor.error_t, 60.0, "the controller to hold the robot")
            self.start_path()

    def _start_simulator(self, wait_for_trajectory: bool) -> None:
        m = self.monitor
        if not self.opts.processes:
            if wait_for_trajectory and "controller" in self.in_process:
                self.wait_for(lambda: bool(self.in_process["controller"].trajectory_starts_ns), 30.0,
                              "the controller to take the trajectory")
            # wall clock: the executor's loop ticks the plant on time (when it can)
            self._executor.set_ticker(self._add("simulator"))
            return
        if "controller" in self.nodes:
            self.wait_for(lambda: m.count_subscribers("joint_states") >= 1
                          and m.count_publishers("effort_commands") >= 1, 30.0, "the controller to connect")
        # the plant starts only once this observer is matched to it (and to the controller),
        # or a fast run could be over before discovery completes
        self._child("simulator")
        self.wait_for(lambda: m.pose_sub.get_publisher_count() >= 1
                      and ("controller" not in self.nodes or m.error_sub.get_publisher_count() >= 1),
                      30.0, "the simulator to connect")
        self.trigger("simulator/start")

    def start_path(self) -> None:
        """Start the configured path (the generator's ~/start) once every consumer listens."""
        want = {"platform_trajectory": [n for n in ("inverse_kinematics",) if n in self.nodes],
                "joint_trajectory": [n for n in ("controller", "stepper_bridge") if n in self.nodes]}
        self.wait_for(lambda: all(self.subscribed(t, n) for t, n in want.items())
                      and self._matched("trajectory_generator", "platform_trajectory")
                      and self._matched("inverse_kinematics", "joint_trajectory"), 30.0,
                      "the nodes to subscribe to the trajectories")
        if self.opts.processes:
            # the producers are child processes too: their matching cannot be seen from here, and
            # their graph may lag this one; they wait for the subscriptions this graph shows
            for producer, topic in (("trajectory_generator", "platform_trajectory"),
                                    ("inverse_kinematics", "joint_trajectory")):
                if producer in self.nodes and producer not in self.in_process:
                    n = len(self.monitor.get_subscriptions_info_by_topic(topic))
                    self.set_parameter(producer, "min_subscribers", n)
        self.trigger("trajectory_generator/start")
        if want["platform_trajectory"]:
            self.wait_for(lambda: self.monitor.joint_trajectories, 60.0, "the joint trajectory")
        self.wall0 = time.perf_counter()

    def close(self) -> None:
        """Stop everything this pipeline started (idempotent)."""
        import gc
        gc.enable()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            if self._thread.is_alive():      # (the executor's shutdown below stops its spin)
                import warnings
                warnings.warn("delta_ros.Pipeline: the executor thread did not stop within 10 s",
                              RuntimeWarning, stacklevel=2)
            self._thread = None
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
        if self.children is not None:
            self.children.stop()
            self.children = None
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None
        if self._executor is not None:
            # the executor lets go of the nodes first (it stops spinning and clears its callbacks
            # on their subscriptions and events), then the nodes go: an entity destroyed while
            # the EventsExecutor still serves it is not safe (rclpy issue #1644)
            nodes = [n for n in (*self.in_process.values(), self.monitor) if n is not None]
            self._executor.shutdown()
            self._executor = None
            for n in nodes:
                n.destroy_node()
            self.in_process = {}
            self.monitor = None
        if self.context is not None and self._given_context is None:
            import rclpy
            rclpy.try_shutdown(context=self.context)
        self.context = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    # -- waiting ----------------------------------------------------------------------
    def spin_once(self) -> None:
        """One round of the executor (foreground), or a short sleep (background)."""
        if self.children is not None:
            self.children.check()
        if self._failure is not None:
            raise RunError(f"the pipeline's executor thread stopped: {type(self._failure).__name__}: "
                           f"{self._failure}")
        if self._thread is not None:
            time.sleep(0.005)
        else:
            self._executor.spin_once(timeout_sec=0.05)

    def wait_for(self, predicate, timeout: float, what: str = "the condition"):
        """Spin until ``predicate()`` is true; RunError after ``timeout`` s (wall)."""
        end = time.monotonic() + timeout
        while not (result := predicate()):
            if time.monotonic() > end:
                logged = self.child_problems()
                raise RunError(f"timed out after {timeout:g} s waiting for {what}"
                               + (f" (the child nodes logged: {logged})" if logged else ""))
            self.spin_once()
        return result

    def child_problems(self) -> str:
        """The last warning/error lines the child-process nodes logged ('' if none or no children)."""
        return self.children.problems() if self.children is not None else ""

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once()

    def _matched(self, producer: str, topic: str) -> bool:
        """The in-process producer's publisher is matched to every subscription the graph shows
        (the graph comes from discovery messages and may run ahead of the DDS match)."""
        node = self.in_process.get(producer)
        if node is None:
            return True
        return node.pub.get_subscription_count() >= len(self.monitor.get_subscriptions_info_by_topic(topic))

    def subscribed(self, topic: str, names) -> bool:
        """Every node in ``names`` has a subscription on ``topic`` (as the graph shows it)."""
        have = {i.node_name for i in self.monitor.get_subscriptions_info_by_topic(topic)}
        return all(n in have for n in names)

    def trigger(self, service: str, timeout: float = 30.0) -> str:
        """Call a std_srvs/Trigger service of the run ('simulator/reset'); its message."""
        from std_srvs.srv import Trigger
        res = self._call(Trigger, service, Trigger.Request(), timeout,
                         (f"the service {qualified(self.opts, service)}", f"the answer of {qualified(self.opts, service)}"))
        if not res.success:
            raise RunError(f"{qualified(self.opts, service)} refused: {res.message}")
        return res.message

    def transition(self, node: str, label: str, timeout: float = 30.0) -> bool:
        """A lifecycle transition of a managed node (configure, activate, deactivate, cleanup, ...)."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
               "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP,
               "shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN}
        if label not in ids:
            raise RunError(f"transition must be one of {', '.join(ids)}, got {label!r}")
        res = self._call(ChangeState, f"{node}/change_state", ChangeState.Request(transition=Transition(id=ids[label])),
                         timeout, (f"{node}/change_state", f"the {label} transition of {node}"))
        return bool(res.success)

    def set_parameter(self, node: str, name: str, value, timeout: float = 30.0) -> None:
        """Set one parameter of a node of the run (rcl_interfaces/SetParameters); RunError if refused."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        res = self._call(SetParameters, f"{node}/set_parameters", req, timeout,
                         (f"{node}/set_parameters", f"the answer of {node}/set_parameters"))
        if not res.results[0].successful:
            raise RunError(f"{node} refused {name} = {value!r}: {res.results[0].reason}")

    def lifecycle_state(self, node: str, timeout: float = 30.0) -> str:
        """The current lifecycle state of a managed node ('unconfigured', 'inactive', 'active', ...)."""
        from lifecycle_msgs.srv import GetState
        res = self._call(GetState, f"{node}/get_state", GetState.Request(), timeout,
                         (f"{node}/get_state", f"the state of {node}"))
        return res.current_state.label

    def _call(self, srv_type, name: str, request, timeout: float, what: tuple):
        """One service call from the monitor node: wait for the server, call, wait for the answer.

        ``what``: how a timed-out wait names (the server, the answer)."""
        cli = self.monitor.create_client(srv_type, name)
        try:
            self.wait_for(cli.service_is_ready, timeout, what[0])
            fut = cli.call_async(request)
            self.wait_for(fut.done, timeout, what[1])
        finally:
            self.monitor.destroy_client(cli)
        return fut.result()

    # -- publishing ---------------------------------------------------------------------
    def _publisher(self, msg_type, topic: str, qos):
        if topic not in self._pubs:
            self._pubs[topic] = self.monitor.create_publisher(msg_type, topic, qos)
        pub = self._pubs[topic]
        # volatile subscriptions: a message sent before the match would be lost
        self.wait_for(lambda: pub.get_subscription_count() >= 1, 30.0, f"a subscriber of {topic}")
        return pub

    def publish_goal(self, point, frame_id: str = "base") -> None:
        """A platform goal (geometry_msgs/PointStamped): the generator plans a limited move to it."""
        from geometry_msgs.msg import PointStamped
        from .qos import control_qos
        msg = PointStamped()
        msg.header.frame_id = frame_id
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in point)
        self._publisher(PointStamped, "platform_goal", control_qos()).publish(msg)

    def publish_trajectory(self, t_s, P, dP=None, ddP=None, start_ns: int = 0,
                           frame_id: str = "base") -> None:
        """A platform trajectory (times from its start, positions [, velocities, accelerations]);
        ``start_ns`` 0 = start on reception."""
        from trajectory_msgs.msg import MultiDOFJointTrajectory
        from .convert import platform_trajectory_msg
        from .qos import latched_qos
        t_ns = np.round(np.asarray(t_s, float) * 1e9).astype(np.int64)
        msg = platform_trajectory_msg(int(start_ns), t_ns, np.asarray(P, float),
                                      None if dP is None else np.asarray(dP, float),
                                      None if ddP is None else np.asarray(ddP, float), frame_id=frame_id)
        self._publisher(MultiDOFJointTrajectory, "platform_trajectory", latched_qos()).publish(msg)

    def publish_positions(self, q) -> None:
        """A joint position target for the stepper bridge (``position_commands``)."""
        from std_msgs.msg import Float64MultiArray
        from .qos import control_qos
        msg = Float64MultiArray()
        msg.data = [float(v) for v in q]
        self._publisher(Float64MultiArray, "position_commands", control_qos()).publish(msg)

    # -- reading ------------------------------------------------------------------------
    def _watch(self, topic: str, msg_type):
        if topic not in self._latest:
            from .qos import control_qos
            self._latest[topic] = None

            def keep(msg, topic=topic):
                self._latest[topic] = msg
            self.monitor.create_subscription(msg_type, topic, keep, control_qos())
        return self._latest[topic]

    def joint_states(self, topic: str = "joint_states"):
        """The latest sensor_msgs/JointState on ``topic`` (None before the first).  A background
        pipeline watches joint_states from its start, other topics from the first call; the
        bridge's are on ``stepper/joint_states`` in emulated mode."""
        from sensor_msgs.msg import JointState
        return self._watch(topic, JointState)

    def tracking_error(self):
        """The latest joint error q − qᵈ (3,) from the controller's tracking_error, or None."""
        return np.array(self.monitor.error_v[-1][:3]) if self.monitor.error_v else None

    def max_tracking_error(self, since_ns: int = 0) -> float | None:
        """The largest |q − qᵈ| (rad or m) of the controller's tracking_error stamped at or after
        ``since_ns`` (the robot's clock, e.g. ``sim_stamp_ns()`` when a goal was sent); None before
        any."""
        m = self.monitor
        n = min(len(m.error_t), len(m.error_v))        # (appended by the executor thread)
        if n == 0:
            return None
        t = np.asarray(m.error_t[:n], dtype=np.int64)
        E = np.abs(np.asarray(m.error_v[:n], dtype=float)[:, :3])[t >= since_ns]
        return float(E.max()) if E.size else None

    def platform_position(self):
        """The latest platform position (3,) from the simulator's platform_pose, or None."""
        return np.array(self.monitor.pose_P[-1]) if self.monitor.pose_P else None

    def distance_to(self, point) -> float:
        P = self.platform_position()
        return float("inf") if P is None else float(np.linalg.norm(P - np.asarray(point, float)))

    def diagnostics(self, node: str):
        """The latest diagnostic_msgs/DiagnosticStatus of one of the run's nodes (or None)."""
        return self.monitor.diagnostics.get(qualified(self.opts, node))

    @property
    def sim_time_s(self) -> float:
        """Time of the latest state since the path's start (0 before)."""
        return self.monitor.last_time_s

    def sim_stamp_ns(self) -> int:
        """Stamp of the latest platform state (the robot's own time; 0 before the first)."""
        return int(self.monitor.pose_t[-1]) if self.monitor.pose_t else 0

    # -- the end of a path --------------------------------------------------------------
    def bridge_done(self) -> bool:
        bridge = self.in_process.get("stepper_bridge")
        if bridge is not None:
            return bridge.finished()
        st = self.diagnostics("stepper_bridge")
        return st is not None and dg.values_of(st).get("finished") == "True"

    def path_done(self) -> bool:
        """The configured path has been run (the plant reached its end, or the bridge finished)."""
        if "simulator" not in self.nodes:
            return self.bridge_done()
        sim = self.in_process.get("simulator")
        if sim is not None and (self.opts.clock == "sim" or sim.done):
            return sim.done            # (wall clock: done only when the plant had to stop)
        m = self.monitor
        return m.origin_ns is not None and m.last_time_s >= self.opts.duration_s - 1e-9

    def wait_done(self, timeout: float | None = None, status=None) -> dict:
        """Run until the path is done (stall and time limits), settle, and return the summary."""
        from .runner.orchestration import run_to_end
        run_to_end(self, timeout, status)
        return self.summary()

    def summary(self) -> dict:
        wall = self.wall_time_s if self.wall_time_s is not None else \
            (time.perf_counter() - self.wall0 if self.wall0 else 0.0)
        return summarise(self.opts, self.monitor, self.in_process.get("simulator"),
                         self.in_process.get("stepper_bridge"), wall, self.nodes)
