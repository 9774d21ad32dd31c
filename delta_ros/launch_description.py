"""The ``ros2 launch delta_ros MODE.launch.py`` descriptions: ``delta-ros run MODE`` as a launch file.

    ros2 launch delta_ros sim.launch.py [robot:=3rus] [controller:=pd] [clock:=sim] [duration:=3.0] ...
    ros2 launch delta_ros emulated.launch.py ...
    ros2 launch delta_ros hardware.launch.py port:=/dev/ttyACM0 ...

Each node gets the parameters ``delta-ros run`` gives it (``runner.node_parameters``)
and the same remappings; ``emulated`` starts the board emulator (``delta-hw emulate``)
as a child process and the stepper bridge on the pseudo-terminal it opens.  What the
runner sequences by itself is done by ``delta_ros.start_when_ready``: it calls the
trajectory generator's ~/start once the trajectory's consumers subscribe (and, on
the wall clock, once the controller holds the robot), as the runner does.  The
launch runs until Ctrl-C; it prints no summary (``delta-ros run`` does).

The plan (which nodes, with which parameters) is plain data, built without ``launch``;
``launch`` and ``launch_ros`` are imported only to turn it into actions.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

from .runner import MODES, RunError, RunOptions, bridge_remap, node_parameters


@dataclass(frozen=True)
class LaunchArgument:
    """One ``name:=value`` argument of a launch file and the RunOptions field it sets."""
    name: str
    field: str
    kind: type
    description: str
    modes: tuple = MODES

    def default(self) -> str:
        if self.field in _EXTRA_DEFAULTS:
            return _EXTRA_DEFAULTS[self.field]
        value = {f.name: f.default for f in fields(RunOptions)}[self.field]
        if self.kind is bool:
            return "true" if value else "false"
        return "" if value is None else str(value)


# not RunOptions fields: what a launch file needs on top of the runner's options
_EXTRA_DEFAULTS = {"namespace": "", "markers": "false"}

ARGUMENTS = (
    LaunchArgument("robot", "robot", str, "robot preset (3rus, 3pus) or a robot YAML file"),
    LaunchArgument("controller", "controller", str, "control law: pd, pid, smc, rbf-smc", ("sim", "emulated")),
    LaunchArgument("design_model", "design_model", int, "model the controller is designed on: 1 or 2",
                   ("sim", "emulated")),
    LaunchArgument("gains", "gains", str, "gain set: text, code, tuned, or a YAML file", ("sim", "emulated")),
    LaunchArgument("perturbed", "perturbed", bool, "perturbed plant (M, C, g scaled, disturbance)",
                   ("sim", "emulated")),
    LaunchArgument("clock", "clock", str, "sim: lock step on the simulator's /clock; wall: real time",
                   ("sim", "emulated")),
    LaunchArgument("duration", "duration_s", float, "length of the trajectory, s"),
    LaunchArgument("rate", "rate_hz", float, "control rate, Hz", ("sim", "emulated")),
    LaunchArgument("path", "path", str, "path the trajectory generator follows (reference, circle, ...)"),
    LaunchArgument("period", "period_s", float, "period of the reference/circle path, s; 0 = the preset's"),
    LaunchArgument("trajectory_rate", "trajectory_rate_hz", float,
                   "points per second of the trajectory; 0 = as delta-ros run chooses"),
    LaunchArgument("port", "port", str, "serial device of the Main board", ("hardware",)),
    LaunchArgument("namespace", "namespace", str, "ROS namespace of every node ('' = none)"),
    LaunchArgument("markers", "markers", bool, "the simulator publishes robot_markers (20 Hz)",
                   ("sim", "emulated")),
)


def arguments_of(mode: str) -> tuple:
    return tuple(a for a in ARGUMENTS if mode in a.modes)


@dataclass(frozen=True)
class NodeLaunch:
    """One node of the plan: the executable ``lib/delta_ros/NAME`` with its parameters."""
    name: str
    parameters: dict
    remappings: tuple = ()          # (from, to) pairs


@dataclass(frozen=True)
class Starter:
    """``python -m delta_ros.start_when_ready`` arguments: when to call the generator's ~/start."""
    service: str
    subscribers: tuple              # (topic, count) pairs
    message: str | None             # wait for one message on this topic first

    def argv(self, timeout_s: float = 120.0) -> list:
        return [self.service, "--subscribers", *(f"{t}={n}" for t, n in self.subscribers),
                *(["--message", self.message] if self.message else []), "--timeout", f"{timeout_s:g}"]


@dataclass(frozen=True)
class LaunchPlan:
    mode: str
    namespace: str
    nodes: tuple                    # NodeLaunch, in start order
    emulator_robot: str | None      # emulated: `delta-hw emulate --robot R` first; its pty is the port
    starter: Starter                # starts the trajectory once its consumers listen


def _convert(arg: LaunchArgument, text: str):
    text = text.strip()
    try:
        if arg.kind is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        return arg.kind(text)
    except ValueError:
        raise RunError(f"launch argument {arg.name}:={text!r} is not a valid {arg.kind.__name__}") from None


def launch_plan(mode: str, values: dict | None = None) -> LaunchPlan:
    """The nodes to launch for ``mode`` given the launch arguments (strings, by name).

    Arguments left out take their defaults; a bad value or an argument the mode does
    not take raises RunError naming it.
    """
    if mode not in MODES:
        raise RunError(f"mode must be one of {MODES}, got {mode!r}")
    values = dict(values or {})
    known = {a.name: a for a in arguments_of(mode)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise RunError(f"{mode}.launch.py takes no argument {', '.join(unknown)} "
                       f"(it takes {', '.join(known)})")
    typed = {a.field: _convert(a, values.get(a.name, a.default())) for a in known.values()}
    namespace = typed.pop("namespace")
    markers = typed.pop("markers", False)
    if mode == "hardware" and not typed.get("port"):
        raise RunError("hardware.launch.py needs port:=DEV (the Main board's serial port)")
    opts = RunOptions(mode=mode, status=False, **typed)
    params = node_parameters(opts)
    # a trajectory published before its consumers subscribe is lost to them (they
    # subscribe volatile): the starter calls ~/start when they listen
    params["trajectory_generator"]["autostart"] = False
    consumers = sum(name in params for name in ("controller", "stepper_bridge"))
    holding = opts.clock == "wall" and "controller" in params
    starter = Starter("trajectory_generator/start",
                      (("platform_trajectory", 1), ("joint_trajectory", consumers)),
                      "tracking_error" if holding else None)
    if "simulator" in params:
        params["simulator"]["autostart"] = True
        params["simulator"]["marker_rate_hz"] = 20.0 if markers else 0.0
    remap = bridge_remap(opts)
    pairs = tuple(tuple(remap[i + 1].split(":=", 1)) for i in range(0, len(remap), 2) if remap[i] == "-r")
    nodes = tuple(NodeLaunch(name, p, pairs if name == "stepper_bridge" else ())
                  for name, p in params.items())
    return LaunchPlan(mode, namespace, nodes, opts.robot if mode == "emulated" else None, starter)


# -- launch / launch_ros (only from here on) ------------------------------------------------

def generate_launch_description(mode: str):
    """The LaunchDescription of ``MODE.launch.py``: the arguments, then the plan's actions."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    args = arguments_of(mode)
    return LaunchDescription([
        *(DeclareLaunchArgument(a.name, default_value=a.default(), description=a.description)
          for a in args),
        OpaqueFunction(function=_actions, args=[mode, tuple(a.name for a in args)]),
    ])


def _actions(context, mode, names):
    from launch.substitutions import LaunchConfiguration
    values = {n: LaunchConfiguration(n).perform(context) for n in names}
    return plan_actions(launch_plan(mode, values))


def _node(plan: LaunchPlan, node: NodeLaunch, **extra_parameters):
    from launch_ros.actions import Node
    return Node(package="delta_ros", executable=node.name, name=node.name,
                namespace=plan.namespace or None, output="screen",
                parameters=[{**node.parameters, **extra_parameters}],
                remappings=list(node.remappings))


def plan_actions(plan: LaunchPlan) -> list:
    """launch actions for the plan: the nodes, and for emulated the board emulator first."""
    import sys

    from launch.actions import ExecuteProcess

    actions = [_node(plan, n) for n in plan.nodes if plan.emulator_robot is None or n.name != "stepper_bridge"]
    if plan.emulator_robot is not None:
        actions.extend(_emulator_then_bridge(plan))
    ns = ["--ros-args", "-r", f"__ns:=/{plan.namespace.strip('/')}"] if plan.namespace.strip("/") else []
    actions.append(ExecuteProcess(cmd=[sys.executable, "-m", "delta_ros.start_when_ready",
                                       *plan.starter.argv(), *ns],
                                  name="start_when_ready", output="screen"))
    return actions


def _emulator_then_bridge(plan: LaunchPlan) -> list:
    """The emulator as a child process; the bridge starts on the port named in its first line."""
    import json
    import sys

    from launch.actions import ExecuteProcess, RegisterEventHandler
    from launch.event_handlers import OnProcessIO

    emulator = ExecuteProcess(cmd=[sys.executable, "-m", "hardware.cli", "emulate",
                                   "--robot", plan.emulator_robot, "--json"],
                              name="board_emulator", output="log")
    bridge = next(n for n in plan.nodes if n.name == "stepper_bridge")
    seen = {"text": "", "started": False}

    def on_stdout(event):
        if seen["started"]:
            return None
        seen["text"] += event.text.decode(errors="replace")
        if "\n" not in seen["text"]:
            return None
        seen["started"] = True
        line = seen["text"].split("\n", 1)[0]
        try:
            port = json.loads(line)["port"]
        except (ValueError, KeyError):
            raise RunError(f"the board emulator did not start: {line.strip() or '?'}") from None
        return [_node(plan, bridge, port=port)]

    return [emulator, RegisterEventHandler(OnProcessIO(target_action=emulator, on_stdout=on_stdout))]
