"""Call a Trigger service once the graph is ready: what the runner does before ~/start.

    python -m delta_ros.start_when_ready SERVICE [--subscribers TOPIC=N ...]
        [--message TOPIC] [--timeout S] [--ros-args ...]

Waits until each TOPIC has at least N subscribers and, with ``--message``, until
one message arrived on that topic (a sensor_msgs/JointState topic such as
``tracking_error``: the controller is holding the robot), then calls SERVICE
(std_srvs/Trigger) and exits 0; exit 2 with one line on stderr on a timeout or
a refused call.  The launch files use it to start the trajectory generator only
when its consumers listen (a volatile subscription started after the trajectory
was published would never get it).  Names resolve in the node's namespace.
"""
from __future__ import annotations

import argparse
import sys
import time

from .dds import DdsConfigError, ensure_loopback


class StartError(RuntimeError):
    """The graph did not become ready, or the service refused."""


def _parse(argv):
    p = argparse.ArgumentParser(prog="python -m delta_ros.start_when_ready")
    p.add_argument("service")
    p.add_argument("--subscribers", nargs="*", default=[], metavar="TOPIC=N")
    p.add_argument("--message", metavar="TOPIC")
    p.add_argument("--timeout", type=float, default=60.0)
    a = p.parse_args(argv)
    wanted = []
    for item in a.subscribers:
        topic, _, n = item.partition("=")
        if not topic or not n.isdigit():
            p.error(f"--subscribers takes TOPIC=N, got {item!r}")
        wanted.append((topic, int(n)))
    return a, tuple(wanted)


def _wait(executor, pred, end: float, what: str) -> None:
    while not pred():
        if time.monotonic() > end:
            raise StartError(f"timed out waiting for {what}")
        executor.spin_once(timeout_sec=0.05)


def start_when_ready(node, executor, service: str, subscribers=(), message: str | None = None,
                     timeout_s: float = 60.0) -> str:
    """Wait for the subscribers (and a message), call ``service``; returns its answer."""
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    end = time.monotonic() + timeout_s
    for topic, n in subscribers:
        _wait(executor, lambda: node.count_subscribers(topic) >= n, end, f"{n} subscriber(s) of {topic}")
    if message:
        seen = []
        sub = node.create_subscription(JointState, message, seen.append, 10)
        _wait(executor, lambda: bool(seen), end, f"a message on {message}")
        node.destroy_subscription(sub)
    client = node.create_client(Trigger, service)
    _wait(executor, client.service_is_ready, end, f"the service {service}")
    future = client.call_async(Trigger.Request())
    _wait(executor, future.done, end, f"the answer of {service}")
    answer = future.result()
    if not answer.success:
        raise StartError(f"{service} refused: {answer.message}")
    return answer.message


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args, subscribers = _parse(argv[:len(argv) - len(ros_args)])
    try:
        ensure_loopback()
    except DdsConfigError as exc:
        print(f"start_when_ready: {exc}", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init(args=["start_when_ready", *ros_args])
    node = rclpy.create_node("start_when_ready")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        start_when_ready(node, executor, args.service, subscribers, args.message, args.timeout)
        return 0
    except StartError as exc:
        print(f"start_when_ready: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
