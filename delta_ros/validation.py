"""Checking incoming messages, and refusing bad ones with throttled error logs.

The checks raise ``MessageError`` (what was wrong, in which field, and a
``kind`` used to throttle each sort of fault separately); ``Refusals`` logs a
refusal at most once per ``throttle_s`` per (topic, kind) through rclpy's
``throttle_duration_sec`` and counts every refusal, so a flood of bad
messages neither floods the log nor hides a different fault.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from delta_core.errors import DeltaError

NS_PER_S = 1_000_000_000


class MessageError(DeltaError, ValueError):
    """An incoming message is refused; ``kind`` is one of names, length,
    finite, stamp, order, content."""

    def __init__(self, field: str, reason: str, kind: str = "content"):
        self.field = field
        self.reason = reason
        self.kind = kind
        super().__init__(f"{field}: {reason}")


def joint_indices(names, expected, field: str = "name", exact: bool = False) -> np.ndarray:
    """Indices of ``expected`` joint names in a message's ``names``.

    Every expected joint must appear exactly once; extra joints (e.g. passive
    joints in a JointState) are allowed unless ``exact``.
    """
    names = list(names)
    seen = Counter(names)
    dup = [n for n, c in seen.items() if c > 1]
    if dup:
        raise MessageError(field, f"duplicate joint name(s) {dup}", "names")
    missing = [n for n in expected if n not in seen]
    if missing:
        raise MessageError(field, f"missing joint(s) {missing}: expected {list(expected)}, got {names}",
                           "names")
    if exact and len(names) != len(expected):
        extra = [n for n in names if n not in expected]
        raise MessageError(field, f"unexpected joint(s) {extra}: expected exactly {list(expected)}",
                           "names")
    return np.array([names.index(n) for n in expected], dtype=int)


def float_array(values, length: int, field: str, allow_empty: bool = False) -> np.ndarray | None:
    """``values`` as a finite float array of ``length`` (None if empty and allowed)."""
    a = np.asarray(values, dtype=float)
    if length and a.ndim == 1 and a.size == length and math.isfinite(a.sum()):
        return a                     # the common case in one reduction (per-cycle messages)
    if a.size == 0 and allow_empty:
        return None
    if a.ndim != 1 or a.size != length:
        raise MessageError(field, f"must have {length} values, got {a.size}", "length")
    if not np.all(np.isfinite(a)):
        i = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise MessageError(field, f"value {i} is not finite ({a[i]!r})", "finite")
    return a


def within_joint_limits(x, desc, field: str = "points") -> None:
    """Refuse joint positions ``x`` (N, 3) or (3,) outside the robot's joint limits.

    A target the arm must never chase is refused where it enters, before a
    controller holds torque against it or a board is asked to move.
    """
    x = np.atleast_2d(np.asarray(x, dtype=float))
    lo, hi = desc.joint_limits
    bad = (x < lo) | (x > hi)
    if bad.any():
        k, j = map(int, np.argwhere(bad)[0])
        where = f"{field}[{k}].positions[{j}]" if field == "points" else f"{field}[{j}]"
        raise MessageError(where, f"{x[k, j]:.6g} {desc.joint_unit} is outside the joint limits "
                           f"[{lo:g}, {hi:g}] of {desc.joint_names[j]}", "content")


def finite_vector(vec, field: str) -> np.ndarray:
    """A geometry_msgs Vector3/Point as a finite (3,) array."""
    a = np.array((vec.x, vec.y, vec.z), dtype=float)
    if not np.all(np.isfinite(a)):
        raise MessageError(field, f"is not finite ({a.tolist()})", "finite")
    return a


def stamp_ns(stamp) -> int:
    """builtin_interfaces/Time as integer nanoseconds (exact)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def check_age(msg_ns: int, now_ns: int, max_age_s: float, field: str = "header.stamp") -> None:
    """Refuse a stamp older than ``max_age_s`` before ``now_ns`` (0 disables)."""
    if max_age_s <= 0:
        return
    age = (now_ns - msg_ns) / NS_PER_S
    if age > max_age_s:
        # days old: a simulated-time stamp read against a wall clock
        hint = ("; the sender runs on a sim clock: set use_sim_time:=true on this node"
                if age > 86_400 and msg_ns < 86_400 * NS_PER_S else "")
        raise MessageError(field, f"is stale: {age:.6g} s old (limit {max_age_s:g} s){hint}", "stamp")


class Refusals:
    """Throttled error logs and counts of refused messages, per (topic, kind)."""

    def __init__(self, node, throttle_s: float = 1.0):
        if not (throttle_s >= 0 and math.isfinite(throttle_s)):
            raise ValueError(f"throttle_s must be >= 0, got {throttle_s!r}")
        self._node = node
        self.throttle_s = float(throttle_s)
        # rclpy keeps throttle state per logger object and call site: one child
        # logger per (topic, kind) throttles each fault separately.
        self._loggers: dict = {}
        self.counts: Counter = Counter()
        self.last: dict = {}

    def _logger(self, topic: str, kind: str):
        key = (topic, kind)
        lg = self._loggers.get(key)
        if lg is None:
            safe = "".join(c if c.isalnum() or c == "_" else "_" for c in topic.strip("/~")) or "topic"
            lg = self._node.get_logger().get_child(safe).get_child(kind)
            self._loggers[key] = lg
        return lg

    def refuse(self, topic: str, error: Exception | str, kind: str | None = None) -> None:
        """Count and (throttled) log one refused message on ``topic``."""
        kind = kind or getattr(error, "kind", "content")
        self.counts[topic] += 1
        self.last[topic] = str(error)
        self._logger(topic, kind).error(f"refused a message on '{topic}': {error}",
                                        throttle_duration_sec=self.throttle_s)

    @property
    def total(self) -> int:
        return sum(self.counts.values())
