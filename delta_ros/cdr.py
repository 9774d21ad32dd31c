"""The per-cycle messages as serialized bytes: written and read without Python message objects.

Measured on the one-process pipeline, turning a ROS message into Python
objects costs 25–55 µs (``JointState``, ``PoseStamped``: a Header, a Time,
lists and arrays built through the generated classes' properties) and
turning one into C for ``publish`` 10–20 µs — per message, about half of a
1 kHz cycle over the pipeline's eight message deliveries.  rclpy hands a
``raw=True`` subscription the serialized bytes (~5 µs) and publishes bytes
as they are, so the per-cycle nodes read and write the CDR (XCDR1,
little-endian: what Fast DDS and Cyclone DDS use for ROS 2 messages) of the
three per-cycle types directly:

* writers (``JointStateWriter``, ``Float64ArrayWriter``, ``PoseStampedWriter``)
  build a message of a fixed shape (names and array lengths set once) with
  one ``struct.pack``;
* readers (``read_joint_state``, ``read_float64_array``, ``read_pose_stamped``)
  take any message of their type and return its fields, or None where the
  bytes are not plain little-endian CDR (another encapsulation): the caller
  then deserializes with rclpy (``rclpy.serialization.deserialize_message``).

Only the wire format is bypassed: the checks of the values stay the nodes'
(``validation``), and tests/ros/test_cdr_fast_messages.py checks every writer
against rclpy's deserializer and every reader against rclpy's serializer.
"""
from __future__ import annotations

import struct

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"      # CDR, little-endian (XCDR1)
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iII")            # sec, nanosec, then the frame_id's length
_EMPTY = np.zeros(0)


# -- writing --------------------------------------------------------------------------------
class _Layout:
    """A message of fixed shape as constant byte runs and value slots, offsets from the payload start."""

    def __init__(self):
        self.fmt = "<"
        self.off = 0
        self.consts = []          # the constant runs, in order (an 's' field each)
        self._run = bytearray()

    def _pad(self, n: int) -> None:
        pad = (-self.off) % n
        self._run += b"\x00" * pad
        self.off += pad

    def u32(self, v: int) -> None:
        self._pad(4)
        self._run += _U32.pack(v)
        self.off += 4

    def string(self, s: str) -> None:
        b = s.encode("utf-8") + b"\x00"
        self.u32(len(b))
        self._run += b
        self.off += len(b)

    def values(self, code: str, n: int, size: int, align: int = 0) -> None:
        """A slot of n values (struct code) of ``size`` bytes each, aligned to ``align`` (their size)."""
        if n:
            self._pad(align or size)
        self._flush()
        if n:
            self.fmt += code if n == 1 else f"{n}{code}"
            self.off += n * size

    def doubles(self, n: int) -> None:
        """A sequence<double> of n values: its length, then the slot."""
        self.u32(n)
        self.values("d", n, 8)

    def _flush(self) -> None:
        if self._run:
            self.fmt += f"{len(self._run)}s"
            self.consts.append(bytes(self._run))
            self._run = bytearray()

    def finish(self) -> struct.Struct:
        self._flush()
        return struct.Struct(self.fmt)


class JointStateWriter:
    """sensor_msgs/JointState with fixed names and array lengths: ``bytes(sec, nanosec, pos, vel, eff)``."""

    def __init__(self, names, n_position: int, n_velocity: int, n_effort: int, frame_id: str = ""):
        lay = _Layout()
        lay.values("iI", 1, 8, 4)         # the stamp: sec, nanosec
        lay.string(frame_id)
        lay.u32(len(names))
        for n in names:
            lay.string(n)
        lay.doubles(n_position)
        lay.doubles(n_velocity)
        lay.doubles(n_effort)
        self._s = lay.finish()
        self._c = lay.consts
        self.lengths = (n_position, n_velocity, n_effort)

    def bytes(self, sec: int, nanosec: int, position, velocity, effort) -> bytes:
        c = self._c
        args = [sec, nanosec, c[0]]
        i = 1
        for vals in (position, velocity, effort):
            if len(vals):
                # a numpy array as floats in one C call (struct would unpack it element by element)
                args.extend(vals.tolist() if isinstance(vals, np.ndarray) else vals)
            if i < len(c):
                args.append(c[i])
                i += 1
        return ENCAPSULATION + self._s.pack(*args)


class Float64ArrayWriter:
    """std_msgs/Float64MultiArray of n values, empty layout (forward_command_controller's form)."""

    def __init__(self, n: int):
        lay = _Layout()
        lay.u32(0)                        # layout.dim: none
        lay.u32(0)                        # layout.data_offset
        lay.doubles(n)
        self._s = lay.finish()
        self._c = lay.consts[0]

    def bytes(self, data) -> bytes:
        return ENCAPSULATION + self._s.pack(self._c, *(data.tolist() if isinstance(data, np.ndarray) else data))


class PoseStampedWriter:
    """geometry_msgs/PoseStamped in ``frame_id``: ``bytes(sec, nanosec, x, y, z, qx, qy, qz, qw)``."""

    def __init__(self, frame_id: str):
        lay = _Layout()
        lay.values("iI", 1, 8, 4)
        lay.string(frame_id)
        lay.values("d", 7, 8)
        self._s = lay.finish()
        self._c = lay.consts[0]

    def bytes(self, sec, nanosec, x, y, z, qx=0.0, qy=0.0, qz=0.0, qw=1.0) -> bytes:
        return ENCAPSULATION + self._s.pack(sec, nanosec, self._c, x, y, z, qx, qy, qz, qw)


# -- reading --------------------------------------------------------------------------------
def _align(p: int, n: int) -> int:
    """p (absolute) aligned to n relative to the payload, which starts after the 4-byte header."""
    return p + (-(p - 4)) % n


def _string(b, p: int):
    """(text, offset after it) of a CDR string at p (aligned to 4)."""
    p = _align(p, 4)
    n = _U32.unpack_from(b, p)[0]
    end = p + 4 + n
    if end > len(b):
        raise ValueError("string past the end")
    # up to the first NUL, as rclpy reads it (a ROS string is a C string)
    return bytes(b[p + 4:end]).split(b"\x00", 1)[0].decode("utf-8"), end


def _doubles(b, p: int):
    """(float64 array (a read-only view), offset after it) of a sequence<double> at p."""
    p = _align(p, 4)
    n = _U32.unpack_from(b, p)[0]
    p += 4
    if not n:
        return _EMPTY, p
    p = _align(p, 8)
    return np.frombuffer(b, "<f8", n, p), p + 8 * n


def _plain(b) -> bool:
    return len(b) >= 8 and b[0] == 0 and b[1] == 1


class NamesCache:
    """The name list of the last JointState layout read (compared as bytes: no decoding per message)."""

    def __init__(self):
        self.blob = None
        self.names = None


def read_joint_state(b, cache: NamesCache):
    """(sec, nanosec, names, position, velocity, effort) of a serialized JointState, or None.

    names is the cache's list (the same object while the layout stays): do not modify it.
    """
    if not _plain(b):
        return None
    try:
        sec, nsec, flen = _STAMP.unpack_from(b, 4)
        p = _align(16 + flen, 4)
        blob = cache.blob
        if blob is not None and b.startswith(blob, p):
            names = cache.names
            p += len(blob)
        else:
            start = p
            n = _U32.unpack_from(b, p)[0]
            if n > len(b):
                raise ValueError("too many names")
            p += 4
            names = []
            for _ in range(n):
                s, p = _string(b, p)
                names.append(s)
            cache.blob, cache.names = bytes(b[start:p]), names
        pos, p = _doubles(b, p)
        vel, p = _doubles(b, p)
        eff, p = _doubles(b, p)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    return sec, nsec, names, pos, vel, eff


def read_float64_array(b):
    """The data (float64 array) of a serialized Float64MultiArray, or None."""
    if not _plain(b):
        return None
    try:
        p = 4
        ndim = _U32.unpack_from(b, p)[0]
        if ndim > len(b):
            raise ValueError("too many dims")
        p += 4
        for _ in range(ndim):
            _, p = _string(b, p)
            p = _align(p, 4) + 8          # size, stride
        p = _align(p, 4) + 4              # data_offset
        data, _ = _doubles(b, p)
    except (struct.error, ValueError, UnicodeDecodeError):
        return None
    return data


def read_pose_stamped(b):
    """(sec, nanosec, x, y, z) of a serialized PoseStamped, or None."""
    if not _plain(b):
        return None
    try:
        sec, nsec, flen = _STAMP.unpack_from(b, 4)
        p = _align(16 + flen, 8)
        x, y, z = struct.unpack_from("<3d", b, p)
    except (struct.error, ValueError):
        return None
    return sec, nsec, x, y, z


# -- a raw subscription's message, whatever form it came in ------------------------------------
def _deserialize(b, msg_type):
    from rclpy.serialization import deserialize_message

    from .validation import MessageError
    try:
        return deserialize_message(b, msg_type)
    except Exception as exc:          # rclpy raises RuntimeError subclasses of its own
        raise MessageError("message", f"cannot be deserialized ({exc})", "content") from None


def joint_state_fields(msg, cache: NamesCache):
    """(sec, nanosec, names, position, velocity, effort) of a JointState given as bytes or object."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        got = read_joint_state(msg, cache)
        if got is not None:
            return got
        from sensor_msgs.msg import JointState
        msg = _deserialize(msg, JointState)
    st = msg.header.stamp
    return st.sec, st.nanosec, msg.name, msg.position, msg.velocity, msg.effort


def float64_array_data(msg):
    """The data of a Float64MultiArray given as bytes or object."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        got = read_float64_array(msg)
        if got is not None:
            return got
        from std_msgs.msg import Float64MultiArray
        msg = _deserialize(msg, Float64MultiArray)
    return msg.data


def pose_stamped_fields(msg):
    """(sec, nanosec, x, y, z) of a PoseStamped given as bytes or object."""
    if isinstance(msg, (bytes, bytearray, memoryview)):
        got = read_pose_stamped(msg)
        if got is not None:
            return got
        from geometry_msgs.msg import PoseStamped
        msg = _deserialize(msg, PoseStamped)
    st, p = msg.header.stamp, msg.pose.position
    return st.sec, st.nanosec, p.x, p.y, p.z
