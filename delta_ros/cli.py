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


PARAMS_FILE_MAX_BYTES = 1 << 20


def _fail(msg: str) -> int:
    print(f"delta-ros: {' '.join(str(msg).split())}", file=sys.stderr)
    return 2


def _check_params_files(ros_args) -> str | None:
    """Why a ``--params-file`` of ``ros_args`` cannot be used, or None.

    Checked here so that a missing file, a directory or a FIFO is one clear
    line before rcl starts (rcl's own error is a C-level traceback).
    """
    from delta_core.errors import InputError
    from delta_core.loading import read_bytes

    for k, a in enumerate(ros_args):
        if a != "--params-file":
            continue
        if k + 1 >= len(ros_args):
            return "--params-file needs a file name"
        try:
            read_bytes(ros_args[k + 1], PARAMS_FILE_MAX_BYTES)
        except InputError as exc:
            return f"--params-file {exc}"
    return None


def _guarded(fn, args) -> int:
    """``fn(args)`` with whatever escapes it on one line: exit 2 for input-made errors, 1 for bugs."""
    try:
        return fn(args)
    except OSError as exc:
        where = f" '{exc.filename}'" if getattr(exc, "filename", None) else ""
        return _fail(f"error: cannot access{where}: {exc.strerror or type(exc).__name__}")
    except (MemoryError, OverflowError, UnicodeError) as exc:
        return _fail(f"error: the request cannot be handled ({type(exc).__name__})")
    except Exception as exc:  # noqa: BLE001 -- a bug: still one line
        print(f"delta-ros: internal error: {type(exc).__name__}: {' '.join(str(exc).split())[:300]}",
              file=sys.stderr)
        return 1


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
        bad = _check_params_files(ros_args)
        if bad:
            return _fail(f"node: {name}: {bad}")
        return _guarded(_node_main(name), [f"delta-ros-{name}", *ros_args])
    if cmd == "run":
        from .runner import main as run_main
        return _guarded(run_main, rest)
    return _fail(f"unknown command '{cmd}' (use node, nodes or run)")


if __name__ == "__main__":
    sys.exit(main())
