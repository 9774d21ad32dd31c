"""The repository is a colcon-buildable ament_python package (`ros2 run delta_ros NAME`).

colcon (from PyPI) builds a copy of the tracked files in a temporary workspace;
the result is checked the way `ros2 run` and `ros2 launch` find things: the
ament index entry, the executables in lib/delta_ros, the launch files in
share/delta_ros/launch.  Installed executables are then run from that
install (its setup.bash sourced), not from this checkout: one refuses a bad
parameter, one publishes its trajectory over DDS.
"""
from __future__ import annotations

import ast
import fcntl
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from delta_ros import NODE_NAMES
from delta_ros.launch_description import ARGUMENTS, arguments_of, launch_plan
from delta_ros.runner import MODES, RunError, RunOptions, bridge_remap, node_parameters

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = "delta_ros"
LAUNCH_FILES = tuple(f"{m}.launch.py" for m in MODES)


def _tracked_files() -> list:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("needs a git checkout (the build copies the tracked files): apt install git")
    return [f for f in out.stdout.decode().split("\0") if f]


def _colcon() -> Path:
    exe = Path(sys.executable).parent / "colcon"
    if not exe.exists():
        pytest.skip("needs colcon in the venv: pip install colcon-common-extensions (the dev extra)")
    return exe


def _build(ws: Path) -> None:
    src = ws / "src" / "delta-robots"
    for rel in _tracked_files():
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)           # keeps the executable bits
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    env["COLCON_HOME"] = str(ws / "colcon_home")           # no user defaults.yaml
    t0 = time.monotonic()
    r = subprocess.run([str(_colcon()), "build", "--base-paths", "src"], cwd=ws, env=env,
                       capture_output=True, text=True, timeout=300)
    elapsed = time.monotonic() - t0
    assert r.returncode == 0, f"colcon build failed after {elapsed:.1f} s:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A colcon workspace holding a copy of the tracked files, built once for the whole run.

    The pytest-xdist workers share one build (their temp roots have a common parent),
    taken under a file lock by the first worker that needs it.
    """
    _colcon()
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    ws = shared / "colcon_ws"
    with open(shared / "colcon_ws.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (ws / "built").exists():
            shutil.rmtree(ws, ignore_errors=True)
            _build(ws)
            (ws / "built").touch()
    return ws


def _sourced_env(ws: Path) -> dict:
    """The environment after `source install/setup.bash`, with this venv's python3 on PATH."""
    base = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    out = subprocess.run(["bash", "-c", f"source '{ws}/install/setup.bash' && env -0"], env=base,
                         cwd=ws, capture_output=True, check=True).stdout.decode()
    env = dict(line.split("=", 1) for line in out.split("\0") if "=" in line)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    return env


def _ros2_run_path(ws: Path, env: dict, executable: str) -> Path:
    """Where `ros2 run delta_ros EXECUTABLE` looks: <package prefix>/lib/delta_ros/EXECUTABLE."""
    code = ("import sys; from ament_index_python.packages import get_package_prefix; "
            f"print(get_package_prefix('{PACKAGE}'))")
    prefix = subprocess.run([sys.executable, "-c", code], env=env, cwd=ws,
                            capture_output=True, text=True, check=True).stdout.strip()
    return Path(prefix) / "lib" / PACKAGE / executable


def test_colcon_build_installs_the_index_entry_executables_launch_files_and_packages(workspace):
    prefix = workspace / "install" / PACKAGE
    assert (prefix / "share/ament_index/resource_index/packages" / PACKAGE).is_file()
    assert (prefix / "share" / PACKAGE / "package.xml").read_bytes() == (ROOT / "package.xml").read_bytes()
    lib = prefix / "lib" / PACKAGE
    for name in NODE_NAMES:
        exe = lib / name
        assert exe.is_file() and os.access(exe, os.X_OK), f"{exe} missing or not executable"
    # the console scripts of pyproject.toml land there too (setup.cfg's install_scripts)
    for cli in ("delta-ros", "delta-core", "delta-hw"):
        assert os.access(lib / cli, os.X_OK), cli
    launch = prefix / "share" / PACKAGE / "launch"
    assert sorted(p.name for p in launch.iterdir()) == sorted(LAUNCH_FILES)
    for f in LAUNCH_FILES:
        assert (launch / f).read_bytes() == (ROOT / "launch" / f).read_bytes()
    site = list(prefix.glob("lib/python3*/site-packages"))
    assert len(site) == 1
    for pkg in ("delta_core", "delta_ros", "hardware"):
        assert (site[0] / pkg / "__init__.py").is_file(), pkg
    assert (site[0] / "delta_ros" / "fastdds_loopback.xml").is_file()      # package data


def test_installed_executable_runs_the_node_from_the_install_and_refuses_a_bad_parameter(workspace):
    env = _sourced_env(workspace)
    where = subprocess.run(["python3", "-c", "import delta_ros; print(delta_ros.__file__)"], env=env,
                           cwd=workspace, capture_output=True, text=True, check=True).stdout
    assert where.startswith(str(workspace / "install")), where           # not this checkout
    exe = _ros2_run_path(workspace, env, "controller")
    r = subprocess.run([str(exe), "--ros-args", "-p", "controller:=nope"], env=env, cwd=workspace,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "parameter 'controller'" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_installed_trajectory_generator_publishes_its_path_over_dds(workspace, spinner, ros_domain):
    from rclpy.node import Node
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from delta_ros.qos import latched_qos

    env = {**_sourced_env(workspace), "ROS_DOMAIN_ID": str(ros_domain)}
    exe = _ros2_run_path(workspace, env, "trajectory_generator")
    got = []
    driver = spinner.add(Node("packaging_driver", context=spinner.context))
    driver.create_subscription(MultiDOFJointTrajectory, "platform_trajectory", got.append, latched_qos())
    proc = subprocess.Popen([str(exe), "--ros-args", "-p", "duration_s:=0.5", "-p", "sample_rate_hz:=100.0"],
                            env=env, cwd=workspace, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        spinner.until(lambda: got or proc.poll() is not None, 60.0, "the installed node's trajectory")
        assert got, f"the node exited with {proc.returncode}: {proc.stdout.read().decode()[-2000:]}"
        assert len(got[0].points) == 51                      # 0.5 s at 100 points/s, both ends
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=20)
    assert rc == 0


def _ros_imports() -> set:
    """Top-level ROS packages the sources import (rclpy and *_msgs / *_srvs / *_interfaces)."""
    found = set()
    for path in (ROOT / "delta_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.module and not node.level else []
            for n in names:
                top = n.split(".")[0]
                if top == "rclpy" or top.endswith(("_msgs", "_srvs", "_interfaces")):
                    found.add(top)
    return found


def test_package_xml_validates_and_matches_pyproject_and_the_imports():
    from catkin_pkg.package import parse_package

    pkg = parse_package(str(ROOT / "package.xml"))
    pkg.validate()
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert pkg.package_format == 3 and pkg.name == PACKAGE
    assert pkg.version == project["version"]
    assert [str(x) for x in pkg.licenses] == [project["license"]]
    assert pkg.get_build_type() == "ament_python"
    declared = {d.name for d in pkg.exec_depends}
    ros_declared = {d for d in declared if d == "rclpy" or d.endswith(("_msgs", "_srvs", "_interfaces"))}
    imported = _ros_imports()
    assert imported - declared == set(), "imported but not in package.xml"
    assert ros_declared - imported == set(), "in package.xml but never imported"
    assert {"launch", "launch_ros"} <= declared                  # the launch files
    assert (ROOT / "resource" / PACKAGE).is_file()


def test_launch_plan_gives_each_node_what_delta_ros_run_gives_it():
    for mode in MODES:
        values = {"port": "/dev/ttyACM0"} if mode == "hardware" else {}
        plan = launch_plan(mode, values)
        opts = RunOptions(mode=mode, port=values.get("port"))
        expected = node_parameters(opts)
        assert [n.name for n in plan.nodes] == list(expected)
        for n in plan.nodes:
            want = dict(expected[n.name])
            if n.name == "simulator":
                want["autostart"] = True            # the runner starts it itself in --processes
            if n.name == "trajectory_generator":
                want["autostart"] = False           # the starter calls ~/start (below)
            assert n.parameters == want, (mode, n.name)
        consumers = {"sim": 1, "emulated": 2, "hardware": 1}[mode]       # controller and/or bridge
        assert plan.starter.service == "trajectory_generator/start"
        assert plan.starter.subscribers == (("platform_trajectory", 1), ("joint_trajectory", consumers))
        assert plan.starter.message is None                               # sim clock / open loop
        remap = bridge_remap(opts)
        bridge = [n for n in plan.nodes if n.name == "stepper_bridge"]
        if bridge:
            assert [f"{a}:={b}" for a, b in bridge[0].remappings] == remap[1::2]
        assert plan.emulator_robot == ("3rus" if mode == "emulated" else None)
    # the arguments reach the nodes; on the wall clock the path starts once the robot is held
    plan = launch_plan("sim", {"robot": "3pus", "controller": "smc", "clock": "wall", "duration": "2",
                               "markers": "true"})
    nodes = {n.name: n.parameters for n in plan.nodes}
    wall = node_parameters(RunOptions(robot="3pus", controller="smc", clock="wall", duration_s=2.0))
    assert {p["robot"] for p in nodes.values()} == {"3pus"} and nodes["controller"]["controller"] == "smc"
    assert nodes["trajectory_generator"]["start_delay_s"] == wall["trajectory_generator"]["start_delay_s"] > 0
    assert plan.starter.message == "tracking_error"
    assert nodes["simulator"]["marker_rate_hz"] == 20.0 and nodes["simulator"]["clock"] == "wall"


@pytest.mark.parametrize("mode, values, words", [
    ("sim", {"port": "/dev/ttyUSB0"}, ["sim.launch.py", "port"]),
    ("sim", {"duration": "abc"}, ["duration", "abc"]),
    ("sim", {"perturbed": "yes"}, ["perturbed", "bool"]),
    ("sim", {"clock": "fast"}, ["clock", "fast"]),
    ("hardware", {}, ["port:="]),
    ("emulated", {"rate": "-5"}, ["rate"]),
])
def test_launch_plan_refuses_bad_arguments_naming_them(mode, values, words):
    with pytest.raises(RunError) as exc:
        launch_plan(mode, values)
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_launch_arguments_default_to_the_runners_defaults():
    defaults = RunOptions()
    for a in ARGUMENTS:
        if hasattr(defaults, a.field):
            v = getattr(defaults, a.field)
            assert a.default() == ("" if v is None else str(v).lower() if isinstance(v, bool) else str(v)), a.name
    assert {a.name for a in arguments_of("hardware")} >= {"robot", "port", "duration", "path"}
    assert "controller" not in {a.name for a in arguments_of("hardware")}


def _load_launch_file(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem.replace(".", "_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("mode", MODES)
def test_launch_file_builds_its_description(mode):
    pytest.importorskip("launch_ros", reason="launch_ros is not on PyPI: needs a system ROS 2 "
                                             "(apt install ros-jazzy-launch-ros)")
    from launch import LaunchContext, LaunchDescription
    from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
    from launch_ros.actions import Node

    ld = _load_launch_file(ROOT / "launch" / f"{mode}.launch.py").generate_launch_description()
    assert isinstance(ld, LaunchDescription)
    declared = [e for e in ld.entities if isinstance(e, DeclareLaunchArgument)]
    assert [d.name for d in declared] == [a.name for a in arguments_of(mode)]
    context = LaunchContext()
    for d in declared:
        context.launch_configurations[d.name] = "/dev/ttyACM0" if d.name == "port" else \
            "".join(s.perform(context) for s in d.default_value)
    (opaque,) = [e for e in ld.entities if isinstance(e, OpaqueFunction)]
    actions = opaque.execute(context)
    nodes = [a for a in actions if isinstance(a, Node)]
    plan = launch_plan(mode, {"port": "/dev/ttyACM0"} if mode == "hardware" else {})
    started_later = 1 if mode == "emulated" else 0          # the bridge, once the emulator is up
    assert len(nodes) == len(plan.nodes) - started_later
    processes = [a for a in actions if isinstance(a, ExecuteProcess) and not isinstance(a, Node)]
    assert len(processes) == (2 if mode == "emulated" else 1)         # (the emulator and) the starter


def _start_when_ready(args, env):
    return subprocess.Popen([sys.executable, "-m", "delta_ros.start_when_ready", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_start_when_ready_starts_the_generator_once_its_consumers_listen(spinner, ros_domain):
    from rclpy.parameter import Parameter
    from trajectory_msgs.msg import JointTrajectory

    from delta_ros.nodes.inverse_kinematics import InverseKinematicsNode
    from delta_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    from delta_ros.qos import control_qos

    ctx = spinner.context
    spinner.add(TrajectoryGeneratorNode(context=ctx, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("duration_s", value=0.5),
        Parameter("sample_rate_hz", value=100.0)]))
    from rclpy.node import Node
    driver = spinner.add(Node("packaging_driver", context=ctx))
    got = []
    # volatile, like the nodes' own subscriptions: only what is published after it matched
    driver.create_subscription(JointTrajectory, "joint_trajectory", got.append, control_qos())
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}
    starter = _start_when_ready(["trajectory_generator/start", "--subscribers", "platform_trajectory=1",
                                 "joint_trajectory=1", "--timeout", "60"], env)
    try:
        spinner.spin_for(3.0)
        assert starter.poll() is None and not got           # no IK yet: it waits, nothing started
        spinner.add(InverseKinematicsNode(context=ctx))
        spinner.until(lambda: starter.poll() is not None and got, 60.0, "the starter and the trajectory")
    finally:
        if starter.poll() is None:
            starter.kill()
        _, err = starter.communicate(timeout=10)
    assert starter.returncode == 0, err
    assert len(got) == 1 and len(got[0].points) == 51


def test_start_when_ready_gives_up_naming_what_it_waited_for(ros_domain):
    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}
    starter = _start_when_ready(["trajectory_generator/start", "--subscribers", "platform_trajectory=1",
                                 "--timeout", "1"], env)
    _, err = starter.communicate(timeout=60)
    assert starter.returncode == 2
    assert err.strip() == "start_when_ready: timed out waiting for 1 subscriber(s) of platform_trajectory"
