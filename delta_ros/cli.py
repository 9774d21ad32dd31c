"""``delta-ros``: run one node, or the whole pipeline without a launch file.

    delta-ros node NAME [--ros-args -p key:=value --params-file FILE ...]
    delta-ros nodes
    delta-ros run sim|emulated|hardware [options]   (see ``delta-ros run -h``)

Errors: exit status 2 with one clear line on stderr, no traceback.
"""
from __future__ import annotations

import importlib
import sys

from . import NODE_NAMES


def _node_main(name: str):
    return importlib.import_module(f"delta_ros.nodes.{name}").main


def _fail(msg: str) -> int:
    print(f"delta-ros: {msg}", file=sys.stderr)
    return 2


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    cmd, rest = argv[0], argv[1:]
    if cmd == "nodes":
        print("\n".join(NODE_NAMES))
        return 0
    if cmd == "node":
        if not rest or rest[0].startswith("-"):
            return _fail(f"node: give a node name, one of {', '.join(NODE_NAMES)}")
        name, ros_args = rest[0], rest[1:]
        if name not in NODE_NAMES:
            return _fail(f"node: unknown node '{name}' (known: {', '.join(NODE_NAMES)})")
        if ros_args and ros_args[0] != "--ros-args":
            return _fail(f"node: unexpected argument '{ros_args[0]}' (node options go after --ros-args)")
        return _node_main(name)([f"delta-ros-{name}", *ros_args])
    if cmd == "run":
        from .runner import main as run_main
        return run_main(rest)
    return _fail(f"unknown command '{cmd}' (use node, nodes or run)")


if __name__ == "__main__":
    sys.exit(main())
