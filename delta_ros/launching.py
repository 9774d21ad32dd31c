"""Running one node class alone, as the rclpy examples' ``main()`` does."""
from __future__ import annotations

import sys

from delta_core.errors import DeltaError

from .dds import DdsConfigError, ensure_loopback


def run_node(node_cls, args=None) -> int:
    """init → construct → spin until Ctrl-C/shutdown → destroy; returns the exit status.

    A refused parameter (or any other DeltaError at start-up) ends with exit
    status 2 and one line on stderr, no traceback.
    """
    try:
        ensure_loopback()
    except DdsConfigError as exc:
        print(f"delta-ros: {exc}", file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException

    try:
        rclpy.init(args=args)
    except Exception as exc:  # noqa: BLE001 -- e.g. a --params-file rcl cannot read
        print(f"delta-ros: {node_cls.NAME}: cannot start: {' '.join(str(exc).split())[:300]}", file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = node_cls()
        except DeltaError as exc:
            print(f"delta-ros: {node_cls.NAME}: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # Ctrl-C / SIGINT shuts the context down from the signal handler; the executor may
        # then fail on the dead context instead of raising ExternalShutdownException
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
