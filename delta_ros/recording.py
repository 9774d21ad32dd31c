"""Recording topics to an MCAP file that Foxglove and rosbag2 open.

Messages are taken as the serialized CDR bytes the subscription receives
(``raw=True``: no decode/encode on the way) and written by a background
thread with ``mcap``'s writer under the ``ros2`` profile; each schema is the
``ros2msg`` text of the type with its dependencies appended, as rosbag2 writes
it.  Definitions come from the installed ``.msg`` files (a sourced system
ROS or the PyPI wheels' ``share/``), else from the Python type's field
introspection.

Each channel carries ``offered_qos_profiles`` in its metadata, as rosbag2
writes it (a YAML list of the QoS profiles the topic's publishers offered,
policies as strings), so ``ros2 bag play`` offers the same QoS again (the
latched trajectories transient local, the rest volatile).  The channel is
registered at its topic's first message, when its publishers are known.
"""
from __future__ import annotations

import importlib
import os
import queue
import re
import sys
import threading
import time
from pathlib import Path

PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}
SEPARATOR = "=" * 80
# rosidl introspection names -> .msg names
_IDL_TO_MSG = {"double": "float64", "float": "float32", "boolean": "bool", "octet": "byte",
               "long": "int32", "unsigned long": "uint32", "long long": "int64",
               "unsigned long long": "uint64", "short": "int16", "unsigned short": "uint16"}


def type_name(msg_type) -> str:
    """'std_msgs/msg/Float64MultiArray' for the Python class."""
    pkg = msg_type.__module__.split(".")[0]
    return f"{pkg}/msg/{msg_type.__name__}"


def _share_dirs():
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    return dirs


def _msg_file_text(pkg: str, name: str) -> str | None:
    for d in _share_dirs():
        f = d / pkg / "msg" / f"{name}.msg"
        if f.is_file():
            return f.read_text()
    return None


def _introspected_text(pkg: str, name: str) -> str:
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    lines = []
    for field, idl in cls.get_fields_and_field_types().items():
        m = re.fullmatch(r"sequence<([^,>]+)(?:,\s*(\d+))?>", idl)
        base, suffix = idl, ""
        if m:
            base, suffix = m.group(1), f"[<={m.group(2)}]" if m.group(2) else "[]"
        else:
            m = re.fullmatch(r"(.+)\[(\d+)\]", idl)
            if m:
                base, suffix = m.group(1), f"[{m.group(2)}]"
        base = _IDL_TO_MSG.get(base, base)
        if "/" in base:
            p, n = base.split("/")[0], base.split("/")[-1]
            base = f"{p}/{n}"
        lines.append(f"{base}{suffix} {field}")
    return "\n".join(lines) + "\n"


def _dependencies(pkg: str, text: str):
    """Package-qualified non-primitive types used by a .msg text, in order."""
    out = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or "=" in parts[1]:
            continue                                   # constants (TYPE NAME=value)
        base = re.sub(r"\[.*\]$", "", parts[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if "/" in base:
            bits = base.split("/")
            out.append((bits[0], bits[-1]))
        elif base == "Header":
            out.append(("std_msgs", "Header"))
        else:
            out.append((pkg, base))
    return out


def message_definition(msg_type) -> str:
    """ros2msg schema text: the type, then each dependency once after a separator."""
    pkg, name = msg_type.__module__.split(".")[0], msg_type.__name__

    def text_of(p, n):
        return _msg_file_text(p, n) or _introspected_text(p, n)

    main = text_of(pkg, name)
    seen, order, stack = {(pkg, name)}, [], list(_dependencies(pkg, main))
    while stack:
        dep = stack.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        t = text_of(*dep)
        order.append((dep, t))
        stack.extend(_dependencies(dep[0], t))
    parts = [main.rstrip("\n")]
    for (p, n), t in order:
        parts.append(f"{SEPARATOR}\nMSG: {p}/{n}\n{t.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


_INFINITE_NS = 9_223_372_036_854_775_807


def _duration(d) -> dict:
    ns = int(getattr(d, "nanoseconds", 0))
    ns = _INFINITE_NS if ns <= 0 or ns >= _INFINITE_NS else ns
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_yaml(profiles) -> str:
    """rosbag2's ``offered_qos_profiles`` text for rclpy QoSProfiles (policies as strings)."""
    import yaml

    def name(policy) -> str:
        return policy.name.lower()
    return yaml.safe_dump([{
        "history": name(q.history), "depth": int(q.depth), "reliability": name(q.reliability),
        "durability": name(q.durability), "deadline": _duration(q.deadline),
        "lifespan": _duration(q.lifespan), "liveliness": name(q.liveliness),
        "liveliness_lease_duration": _duration(q.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(q.avoid_ros_namespace_conventions),
    } for q in profiles], sort_keys=False)


class McapRecorder:
    """Subscribes ``topics`` ({topic: (msg_type, qos)}) on ``node`` and writes them to ``path``.

    ``offered`` ({topic: QoSProfile}): the QoS written for a topic whose
    publishers the graph no longer shows at its first message (default: its
    subscription QoS).
    """

    def __init__(self, node, path, topics: dict, offered: dict | None = None):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # written beside the target and renamed by close(): no half-written recording is ever
        # seen under the name, and an older recording stays until the new one is complete
        self._part = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
        self._file = open(self._part, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="delta_ros")
        self._node = node
        self._schemas = {}
        self._channels = {}
        self._offered = {t: (offered or {}).get(t, qos) for t, (_, qos) in topics.items()}
        self.counts = {}
        for topic, (msg_type, qos) in topics.items():
            self._schemas[topic] = self._writer.register_schema(
                name=type_name(msg_type), encoding="ros2msg", data=message_definition(msg_type).encode())
            self.counts[topic] = 0
            from .qos import hot_sub_events
            node.create_subscription(msg_type, topic, self._callback(topic), qos, raw=True,
                                     event_callbacks=hot_sub_events())
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()
        self._closed = False

    def _callback(self, topic):
        def cb(data: bytes) -> None:
            if self.counts[topic] == 0:
                # the publishers' offered QoS, as the graph shows them now (executor thread)
                infos = self._node.get_publishers_info_by_topic(topic)
                profiles = [i.qos_profile for i in infos] or [self._offered[topic]]
                self._queue.put((topic, None, qos_yaml(profiles)))
            self.counts[topic] += 1
            self._queue.put((topic, time.time_ns(), data))
        return cb

    def _drain(self) -> None:
        seq = 0
        while True:
            item = self._queue.get()
            if item is None:
                return
            topic, t, data = item
            if t is None:                       # the topic's first message comes next
                self._channels[topic] = self._writer.register_channel(
                    topic=topic, message_encoding="cdr", schema_id=self._schemas[topic],
                    metadata={"offered_qos_profiles": data})
                continue
            self._writer.add_message(channel_id=self._channels[topic], log_time=t, publish_time=t,
                                     data=data, sequence=seq)
            seq += 1

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        self._writer.finish()
        self._file.close()
        os.replace(self._part, self.path)
