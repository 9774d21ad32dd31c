"""The launch-free runner: emulated mode, child processes, wall clock, the CLI contract, MCAP."""
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from delta_ros.convert import platform_trajectory_msg
from delta_ros.runner import RunOptions, run

from helpers import Driver, sample_circle

pytestmark = pytest.mark.ros
KEYS = {"max_platform_error", "rms_platform_error", "cycles", "missed_cycles", "steps_commanded",
        "steps_executed"}


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "delta_ros.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def test_emulated_pipeline_executes_every_commanded_step(ros_context):
    pytest.importorskip("hardware")
    s = run(RunOptions(mode="emulated", robot="3rus", duration_s=1.2, status=False),
            context=ros_context).summary
    assert s["steps_commanded"] > 10_000                       # approach + one turn of the circle
    assert s["steps_executed"] == s["steps_commanded"] and s["bridge_error"] is None
    assert s["max_platform_error"] <= 1e-3 and s["cycles"] == 1200


def test_child_processes_run_the_same_deterministic_pipeline(ros_context):
    kw = dict(mode="sim", robot="3pus", duration_s=0.3, t_from_s=0.1, status=False)
    one = run(RunOptions(**kw), context=ros_context)
    many = run(RunOptions(processes=True, **kw), context=ros_context)
    assert many.summary["cycles"] == one.summary["cycles"] == 300
    assert np.array_equal(one.t, many.t) and np.array_equal(one.P, many.P)
    # (the child simulator's excursions come through its /diagnostics)
    assert many.summary["joint_limit_excursions"] == one.summary["joint_limit_excursions"] == []


def test_the_wait_set_executor_fallback_runs_the_same_pipeline(ros_context, monkeypatch):
    # an rclpy without EventsExecutor spins the pipeline on two SingleThreadedExecutors
    kw = dict(mode="sim", robot="3rus", duration_s=0.3, t_from_s=0.1, status=False)
    events = run(RunOptions(**kw), context=ros_context)
    monkeypatch.setenv("DELTA_ROS_EXECUTOR", "waitset")
    waitset = run(RunOptions(**kw), context=ros_context)
    assert waitset.summary["cycles"] == events.summary["cycles"] == 300
    assert np.array_equal(events.t, waitset.t) and np.array_equal(events.P, waitset.P)


def test_wall_clock_run_of_5_s_at_500_hz(ros_context):
    s = run(RunOptions(mode="sim", robot="3rus", clock="wall", rate_hz=500.0, duration_s=5.0,
                       status=False), context=ros_context).summary
    assert s["cycles"] == 2500                               # scored over the path's 5 s
    # a shared test machine stalls now and then (each stall: missed cycles, the robot moving on
    # under the held torque); the loop must still be closed most of the time
    assert 0 <= s["missed_cycles"] <= 0.5 * s["cycles"]
    assert 0 < s["latency_p50_ms"] <= s["latency_p99_ms"]
    assert s["sim_span_s"] >= 5.0                              # the whole path was run ...
    assert abs(s["wall_span_s"] - s["sim_span_s"]) <= 0.05 * s["sim_span_s"]   # ... in real time
    # the 1 Hz circle moves at 1.9 m/s: a 20–80 ms stall of this shared VM costs up to ~1.5 cm
    # (measured: max 1.2–1.4e-2 m); without feedback the platform falls > 5 cm within 0.1 s
    assert s["rms_platform_error"] <= 1e-2 and s["simulator_error"] is None
    assert s["max_platform_error"] <= 5e-2


def test_the_json_summary_is_one_line_with_the_contract_keys(tmp_path, ros_domain):
    # (ros_domain: the child runs in a leased domain, never next to another run)
    out = tmp_path / "run.mcap"
    r = _cli("run", "sim", "--robot", "3pus", "--duration", "0.3", "--from", "0.1", "--json",
             "--record", str(out))
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert len(lines) == 1
    s = json.loads(lines[0])
    assert KEYS <= set(s) and s["cycles"] == 300 and s["missed_cycles"] == 0
    assert s["joint_limit_excursions"] == []                 # the tracked run stays in range
    assert s["steps_commanded"] is None                        # no board in sim mode
    # the recording: every topic decodes with an independent reader of our schemas
    from mcap_ros2.reader import read_ros2_messages
    counts, types, stamps = {}, {}, {}
    for m in read_ros2_messages(str(out)):
        counts[m.channel.topic] = counts.get(m.channel.topic, 0) + 1
        types[m.channel.topic] = m.schema.name
        if m.channel.topic in ("/joint_states", "/platform_pose", "/clock"):
            st = m.ros_msg.clock if m.channel.topic == "/clock" else m.ros_msg.header.stamp
            stamps.setdefault(m.channel.topic, set()).add((st.sec, st.nanosec))
    # (a state nobody answered within resend_period_s is sent again with its stamp)
    assert len(stamps["/joint_states"]) == len(stamps["/platform_pose"]) == 301
    assert len(stamps["/clock"]) == 31                        # /clock at 100 Hz of sim time
    assert counts["/effort_commands"] >= 300 and counts["/platform_trajectory"] == 1
    assert types["/joint_states"] == "sensor_msgs/msg/JointState"
    assert types["/platform_trajectory"] == "trajectory_msgs/msg/MultiDOFJointTrajectory"
    assert counts["/robot_markers"] >= 1
    # each channel carries the publishers' QoS as rosbag2 writes it, for `ros2 bag play`
    import yaml
    from mcap.reader import make_reader
    with open(out, "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    qos = {t: yaml.safe_load(c.metadata["offered_qos_profiles"]) for t, c in channels.items()}
    # (from the graph: discovery carries no history/depth, so those read unknown/0, as in rosbag2)
    for topic in ("/platform_trajectory", "/joint_trajectory"):
        assert [(q["durability"], q["reliability"]) for q in qos[topic]] == [("transient_local", "reliable")]
    for topic in ("/joint_states", "/effort_commands", "/platform_pose", "/clock"):
        assert {(q["durability"], q["reliability"]) for q in qos[topic]} == {("volatile", "reliable")}
    assert qos["/joint_states"][0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}


@pytest.mark.parametrize("args, fragment", [
    (["run", "sim", "--controller", "lqr"], "--controller must be one of"),
    (["run", "hardware"], "needs --port"),
    (["run", "sim", "--record", "x.bag"], ".mcap"),
    (["run", "sim", "--duration", "-1"], "positive"),
    (["run", "orbit"], "invalid choice"),
    (["node", "teleporter"], "unknown node"),
    (["node", "inverse_kinematics", "--ros-args", "-p", "robot:=nope"], "neither a preset"),
    (["node", "simulator", "--ros-args", "-p", "rate_hz:=500"], "decimal point"),
    (["run", "sim", "--robot", "nope"], "neither a preset"),
])
def test_cli_errors_exit_2_with_one_line(args, fragment):
    r = _cli(*args, timeout=60)
    assert r.returncode == 2
    err = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and fragment in err[0], r.stderr
    assert "Traceback" not in r.stderr


def test_a_node_runs_alone_with_ros_arguments(spinner, ros_context):
    proc = subprocess.Popen([sys.executable, "-m", "delta_ros.cli", "node", "inverse_kinematics",
                             "--ros-args", "-p", "robot:=3pus", "-r", "joint_trajectory:=ik_out"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        drv = Driver(ros_context)
        spinner.add(drv.node)
        out = drv.listen(JointTrajectory, "ik_out", latched=True)
        pub = drv.publisher(MultiDOFJointTrajectory, "platform_trajectory", latched=True)
        t, P, dP, ddP = sample_circle((0, 0, -0.5), 0.05, 1.0, 0.2, 100)
        # the node's subscription is volatile: what is sent before it matched is not delivered
        spinner.until(lambda: pub.get_subscription_count() >= 1, 30.0, "the child's subscription")
        pub.publish(platform_trajectory_msg(0, t, P, dP, ddP))
        spinner.until(lambda: out, 30.0, "the joint trajectory from the child process")
        assert list(out[0].joint_names) == ["d1", "d2", "d3"] and len(out[0].points) == 21
    finally:
        proc.send_signal(2)                    # SIGINT: a clean rclpy shutdown
        assert proc.wait(timeout=10) == 0


def test_a_timed_out_wait_says_what_the_child_nodes_logged(ros_domain):
    # the child's log goes with the run's temporary folder: the RunError must carry its errors
    import delta_ros
    from delta_ros.runner import RunError
    with delta_ros.Pipeline(mode="hardware", port="/dev/no-such-board", nodes=("stepper_bridge",)) as p:
        p.wait_for(p.child_problems, 60.0, "the bridge's configure to fail")
        with pytest.raises(RunError, match=r"timed out after 0.1 s waiting for nothing \(the child nodes "
                           r"logged: stepper_bridge: .*no-such-board"):
            p.wait_for(lambda: False, 0.1, "nothing")


def test_the_stepper_bridge_gets_a_long_sim_clock_path_in_one_message():
    # windows would be separate moves on the board, each stopping at its end
    from delta_ros.runner import node_parameters
    gen = {m: node_parameters(RunOptions(mode=m, robot="3rus", duration_s=6.0))["trajectory_generator"]
           for m in ("sim", "emulated")}
    assert gen["sim"]["window_s"] == 1.0 and gen["emulated"]["window_s"] == 0.0
    long = node_parameters(RunOptions(mode="emulated", robot="3rus", duration_s=61.0))
    assert long["trajectory_generator"]["window_s"] == 1.0          # past 60 000 samples: windows
